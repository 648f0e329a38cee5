"""Link impairment emulation: exact behaviour, statistics within stated tolerances, streams."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy import stats

from uavform.comms.emulation import (
    GilbertElliott,
    ImpairmentError,
    LinkEmulator,
    LinkImpairment,
    Outage,
    Transmission,
    Verdict,
    link_rng,
    node_down,
)

PERIOD = 0.01  # s between packets


def send_times(n: int, period: float = PERIOD) -> list[float]:
    return [k * period for k in range(n)]


def run(
    impairment: LinkImpairment, n: int, seed: int = 1, receiver: int = 2
) -> tuple[LinkEmulator, list[Transmission]]:
    """Send n packets, one every PERIOD, on link 1 -> receiver."""
    link = LinkEmulator(impairment, link_rng(seed, 1, receiver))
    return link, [link.transmit(t) for t in send_times(n)]


def loss_runs(lost: list[bool]) -> list[int]:
    """Lengths of the runs of consecutive lost packets."""
    runs, length = [], 0
    for is_lost in lost:
        if is_lost:
            length += 1
        elif length:
            runs.append(length)
            length = 0
    if length:
        runs.append(length)
    return runs


def test_ideal_link_delivers_every_packet_once_at_send_time() -> None:
    assert LinkImpairment().ideal
    link, out = run(LinkImpairment(), 1000)
    assert out == [Transmission(Verdict.DELIVERED, (t,)) for t in send_times(1000)]
    assert link.counters.sent == 1000 and link.counters.dropped == 0


@pytest.mark.parametrize(
    "impairment",
    [
        LinkImpairment(delay=1e-3),
        LinkImpairment(jitter=1e-3),
        LinkImpairment(loss=1e-6),
        LinkImpairment(gilbert_elliott=GilbertElliott(0.01, 0.5)),
        LinkImpairment(outages=(Outage(5.0, 6.0),)),
        LinkImpairment(duplicate=0.1),
        LinkImpairment(reorder=0.1),
    ],
)
def test_any_impairment_makes_link_not_ideal(impairment: LinkImpairment) -> None:
    assert not impairment.ideal


def test_constant_delay_is_exact() -> None:
    d = 0.037
    _, out = run(LinkImpairment(delay=d), 1000)
    assert [tr.delivery_times for tr in out] == [(t + d,) for t in send_times(1000)]


def test_bernoulli_loss_rate_within_3_sigma() -> None:
    p, n = 0.1, 10_000
    link, out = run(LinkImpairment(loss=p), n)
    lost = sum(tr.verdict is Verdict.LOST_BERNOULLI for tr in out)
    assert all(tr.delivery_times == () for tr in out if tr.verdict is not Verdict.DELIVERED)
    assert abs(lost / n - p) <= 3 * math.sqrt(p * (1 - p) / n)
    assert link.counters.lost_bernoulli == link.counters.dropped == lost


def test_links_have_independent_streams() -> None:
    """Link 1 -> 3 sees the same draws whatever link 1 -> 2 does, interleaved or not."""
    imp_b = LinkImpairment(delay=0.02, jitter=0.005, loss=0.2)
    outputs_b = []
    for loss_a in (0.0, 0.5):
        link_a = LinkEmulator(LinkImpairment(jitter=0.005, loss=loss_a), link_rng(3, 1, 2))
        link_b = LinkEmulator(imp_b, link_rng(3, 1, 3))
        out_b = []
        for t in send_times(2000):
            link_a.transmit(t)
            out_b.append(link_b.transmit(t))
        outputs_b.append(out_b)
    assert outputs_b[0] == outputs_b[1]
    # ... and the two links' streams really differ (different receiver id).
    assert run(imp_b, 2000, seed=3, receiver=2)[1] != outputs_b[0]


@pytest.mark.parametrize(
    "changed",
    [
        {"loss": 0.3},
        {"gilbert_elliott": GilbertElliott(0.05, 0.25)},
        {"outages": (Outage(3.0, 7.0),)},
    ],
)
def test_loss_settings_do_not_shift_latency_draws(changed: dict[str, object]) -> None:
    """A fixed number of draws per packet: packets delivered in both runs arrive alike."""
    base = {"delay": 0.01, "jitter": 0.004, "reorder": 0.1, "duplicate": 0.1}
    _, clean = run(LinkImpairment(**base), 2000)
    _, lossy = run(LinkImpairment(**base, **changed), 2000)
    both = [(a, b) for a, b in zip(clean, lossy, strict=True) if b.verdict is Verdict.DELIVERED]
    assert 500 < len(both) < 2000
    assert all(a == b for a, b in both)


@pytest.mark.slow
def test_gilbert_elliott_bursts_and_mean_loss() -> None:
    p_gb, p_bg, n = 0.05, 0.25, 100_000
    ge = GilbertElliott(p_gb, p_bg)  # loss_good = 0, loss_bad = 1
    assert ge.stationary_bad() == pytest.approx(p_gb / (p_gb + p_bg))
    assert ge.mean_loss() == pytest.approx(ge.stationary_bad())
    assert ge.mean_burst_length() == pytest.approx(1 / p_bg)
    assert ge.mean_loss_burst_length() == pytest.approx(1 / p_bg)

    link, out = run(LinkImpairment(gilbert_elliott=ge), n)
    lost = [tr.verdict is Verdict.LOST_BURST for tr in out]
    runs = loss_runs(lost)
    assert link.counters.lost_burst == sum(lost) == sum(runs)

    # Bad-state sojourns are independent geometric(p_bg) lengths: variance (1 - p_bg) / p_bg^2,
    # so the mean of ~4,200 runs has a standard error of ~1.3 %; allow 4 standard errors.
    sem_run = math.sqrt((1 - p_bg) / p_bg**2 / len(runs))
    assert abs(np.mean(runs) - 1 / p_bg) <= 4 * sem_run
    # The loss indicator is a two-state Markov chain with eigenvalue lam = 1 - p_gb - p_bg; its
    # sample mean has variance pi_b (1 - pi_b) (1 + lam) / (1 - lam) / n (~1.7 % here): 4 sigma.
    pi_b, lam = ge.stationary_bad(), 1 - p_gb - p_bg
    sem_loss = math.sqrt(pi_b * (1 - pi_b) * (1 + lam) / (1 - lam) / n)
    assert abs(np.mean(lost) - pi_b) <= 4 * sem_loss


def test_gilbert_elliott_general_loss_burst_length() -> None:
    """The derived mean loss-run length holds for 0 < loss_good and loss_bad < 1 too."""
    ge = GilbertElliott(0.05, 0.25, loss_good=0.02, loss_bad=0.7)
    _, out = run(LinkImpairment(gilbert_elliott=ge), 100_000, seed=5)
    lost = [tr.verdict is Verdict.LOST_BURST for tr in out]
    runs = loss_runs(lost)
    # Runs are only weakly dependent (the hidden state forgets at rate 0.3 per packet), so the
    # empirical standard error is close to right; allow 5 of them.
    sem = np.std(runs, ddof=1) / math.sqrt(len(runs))
    assert abs(np.mean(runs) - ge.mean_loss_burst_length()) <= 5 * sem
    # Loss indicators: variance m (1 - m) per packet, lag-k covariance
    # pi_b (1 - pi_b) (loss_bad - loss_good)^2 lam^k (lam = 1 - p_gb - p_bg); 4 sigma (~0.8 %).
    m, pi_b, lam = ge.mean_loss(), ge.stationary_bad(), 1 - 0.05 - 0.25
    cov = pi_b * (1 - pi_b) * (ge.loss_bad - ge.loss_good) ** 2
    sem_loss = math.sqrt((m * (1 - m) + 2 * cov * lam / (1 - lam)) / len(lost))
    assert abs(np.mean(lost) - m) <= 4 * sem_loss


def test_gilbert_elliott_degenerate_cases() -> None:
    never = GilbertElliott(0.0, 0.0)
    assert never.stationary_bad() == 0.0 and never.mean_loss_burst_length() == 0.0
    stuck = GilbertElliott(0.1, 0.0)
    assert stuck.stationary_bad() == 1.0 and stuck.mean_burst_length() == math.inf
    assert stuck.mean_loss_burst_length() == math.inf
    bernoulli_like = GilbertElliott(0.3, 0.6, loss_good=0.2, loss_bad=0.2)
    assert bernoulli_like.mean_loss_burst_length() == pytest.approx(1 / (1 - 0.2))


def test_outages_drop_packets_sent_inside_start_end() -> None:
    outages = (Outage(1.0, 2.0), Outage(3.0, 3.5))
    link = LinkEmulator(LinkImpairment(delay=0.5, outages=outages), link_rng(1, 1, 2))
    for k in range(50):
        t = k / 10
        inside = 1.0 <= t < 2.0 or 3.0 <= t < 3.5
        expected = Transmission(Verdict.DELIVERED, (t + 0.5,))
        assert link.transmit(t) == (Transmission(Verdict.LOST_OUTAGE, ()) if inside else expected)
    assert link.counters.lost_outage == link.counters.dropped == 15
    # Boundaries: start is inside, end is outside.
    assert link.transmit(math.nextafter(1.0, 0.0)).verdict is Verdict.DELIVERED
    assert link.transmit(1.0).verdict is Verdict.LOST_OUTAGE
    assert link.transmit(math.nextafter(2.0, 0.0)).verdict is Verdict.LOST_OUTAGE
    assert link.transmit(2.0).verdict is Verdict.DELIVERED


def test_verdict_order_outage_then_burst_then_bernoulli() -> None:
    always_bad = GilbertElliott(1.0, 0.0)
    imp = LinkImpairment(loss=1.0, gilbert_elliott=always_bad, outages=(Outage(0.0, 1.0),))
    link = LinkEmulator(imp, link_rng(1, 1, 2))
    assert link.transmit(0.5).verdict is Verdict.LOST_OUTAGE
    assert link.transmit(1.5).verdict is Verdict.LOST_BURST
    link = LinkEmulator(LinkImpairment(loss=1.0), link_rng(1, 1, 2))
    assert link.transmit(1.5).verdict is Verdict.LOST_BERNOULLI


def test_gilbert_elliott_steps_before_its_loss_draw() -> None:
    """The chain steps first, then the packet is lost with the loss of the NEW state."""
    alternating = GilbertElliott(1.0, 1.0)  # starts good, so packets 1, 3, 5, ... are sent bad
    _, out = run(LinkImpairment(gilbert_elliott=alternating), 6)
    assert [tr.verdict for tr in out] == [Verdict.LOST_BURST, Verdict.DELIVERED] * 3


def test_gilbert_elliott_chain_steps_during_outages() -> None:
    """Outages don't shift the burst pattern: outside them the verdicts are unchanged."""
    ge = GilbertElliott(0.05, 0.25)
    _, plain = run(LinkImpairment(gilbert_elliott=ge), 2000)
    _, cut = run(LinkImpairment(gilbert_elliott=ge, outages=(Outage(3.0, 7.0),)), 2000)
    pairs = zip(plain, cut, send_times(2000), strict=True)
    outside = [(a, b) for a, b, t in pairs if not 3.0 <= t < 7.0]
    assert len(outside) == 1600 and all(a == b for a, b in outside)


def test_node_down() -> None:
    outages = (Outage(1.0, 2.0), Outage(5.0, math.inf))
    assert [node_down(outages, t) for t in (0.0, 1.0, 1.999, 2.0, 4.9, 5.0, 1e9)] == [
        False, True, True, False, False, True, True,
    ]
    assert not node_down((), 1.0)


def test_duplication_and_reordering() -> None:
    n, p_dup, p_reo, delay = 10_000, 0.2, 0.1, 0.05
    imp = LinkImpairment(delay=delay, duplicate=p_dup, reorder=p_reo, reorder_delay=0.02)
    link, out = run(imp, n)  # packets every 0.01 s < reorder_delay: the next one overtakes
    assert all(tr.verdict is Verdict.DELIVERED for tr in out)

    dups = [tr.delivery_times for tr in out if len(tr.delivery_times) == 2]
    assert len(dups) == link.counters.duplicated
    assert abs(len(dups) / n - p_dup) <= 3 * math.sqrt(p_dup * (1 - p_dup) / n)
    assert all(copy > first for first, copy in dups)
    assert all(copy - first == pytest.approx(imp.duplicate_delay) for first, copy in dups)

    arrivals = [tr.delivery_times[0] for tr in out]
    extra = [a - t - delay for a, t in zip(arrivals, send_times(n), strict=True)]
    reordered = [e == pytest.approx(imp.reorder_delay) for e in extra]
    assert sum(reordered) == link.counters.reordered
    assert abs(sum(reordered) / n - p_reo) <= 3 * math.sqrt(p_reo * (1 - p_reo) / n)
    overtaken = [arrivals[k] > arrivals[k + 1] for k in range(n - 1)]
    assert overtaken == [r and not r_next for r, r_next in zip(reordered, reordered[1:])]
    assert sum(overtaken) > 0


def test_jitter_is_half_normal_on_top_of_delay() -> None:
    n, delay, jitter = 20_000, 0.05, 0.01
    _, out = run(LinkImpairment(delay=delay, jitter=jitter), n)
    times = send_times(n)
    arrivals = [tr.delivery_times[0] for tr in out]
    assert all(a >= t + delay for a, t in zip(arrivals, times, strict=True))
    extra = np.array(arrivals) - np.array(times) - delay
    mean, sem = jitter * math.sqrt(2 / math.pi), jitter * math.sqrt(1 - 2 / math.pi) / math.sqrt(n)
    assert abs(extra.mean() - mean) <= 3 * sem
    # The whole distribution, not just its mean, is half-normal with scale `jitter`.
    assert stats.kstest(np.maximum(extra, 0.0), stats.halfnorm(scale=jitter).cdf).pvalue > 1e-3


def test_seed_reproducibility() -> None:
    imp = LinkImpairment(
        delay=0.01, jitter=0.003, loss=0.05, gilbert_elliott=GilbertElliott(0.02, 0.3),
        duplicate=0.05, reorder=0.05,
    )
    assert run(imp, 3000, seed=11)[1] == run(imp, 3000, seed=11)[1]
    assert run(imp, 3000, seed=11)[1] != run(imp, 3000, seed=12)[1]


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: LinkImpairment(loss=1.5), "loss"),
        (lambda: LinkImpairment(delay=-0.01), "delay"),
        (lambda: LinkImpairment(jitter=math.nan), "jitter"),
        (lambda: LinkImpairment(reorder_delay=math.inf), "reorder_delay"),
        (lambda: LinkImpairment(outages=(Outage(2.0, 2.0),)), "start"),
        (lambda: Outage(3.0, 1.0), "start"),
        (lambda: GilbertElliott(p_good_to_bad=-0.1, p_bad_to_good=0.5), "p_good_to_bad"),
    ],
)
def test_validation_errors_name_the_field(build: Callable[[], object], field: str) -> None:
    with pytest.raises(ValueError, match=rf"\b{field}\b") as info:
        build()
    assert "\n" not in str(info.value)


def test_validation_errors_are_keyed_by_the_field() -> None:
    with pytest.raises(ImpairmentError) as info:
        LinkImpairment(reorder_delay=-0.5)
    assert (info.value.key, str(info.value)) == ("reorder_delay", "LinkImpairment.reorder_delay: must be >= 0 s, got -0.5")
    with pytest.raises(ImpairmentError) as info:
        Outage(3.0, 1.0)
    assert info.value.under(lambda path: f"x.outages[0]{'.' + path if path else ''}") == (
        "x.outages[0]", "start must be < end, got start = 3.0 s, end = 1.0 s")


def test_transmit_rejects_non_finite_send_time() -> None:
    with pytest.raises(ValueError, match="t_send"):
        LinkEmulator(LinkImpairment(), link_rng(1, 1, 2)).transmit(math.nan)
