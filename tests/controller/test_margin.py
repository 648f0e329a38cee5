"""The exact delay margin (controller/margin.py): hand-solvable cases, the paper's graph and
gains, and an independent Chen-Gu-Nett matrix-pencil test for the double integrator."""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest
import scipy.linalg

from uavform.controller.paper_gains import PAPER_KC, PAPER_KR
from uavform.controller.closed_loop import closed_loop
from uavform.controller.graph import CommGraph, Edge
from uavform.controller.margin import (
    IDEAL,
    PlantResponse,
    axis_loops,
    crossings,
    delay_margin,
    tabulated_response,
    unstable_roots,
)
from uavform.controller.model import DesignWeights

#: Two UAVs, both leader-informed, each receiving the other (weight 1).
PAIR = CommGraph(2, [Edge(1, 2), Edge(2, 1)], [1, 1])
#: Scalar (n = 1) gains of the hand-solved pair: kr(s) = -(a + b s), kc(s) = -c.
A, B, C = 1.0, 1.0, 2.0


def scalar(kp: float, kv: float) -> np.ndarray:
    return np.array([[kp, kv]])


def pair_margin_by_hand() -> tuple[float, float]:
    """|mu| = c / |a + c - w^2 + j b w| = 1  <=>  w^4 - (2(a + c) - b^2) w^2 + (a + c)^2 - c^2 = 0;
    the eigenvalues of -M^-1 N are +-c / m, so tau = arg(+-c / m) / w (mod 2 pi / w)."""
    p = 2 * (A + C) - B**2
    q = (A + C) ** 2 - C**2
    best = (math.inf, 0.0)
    for x in ((p + math.sqrt(p * p - 4 * q)) / 2, (p - math.sqrt(p * p - 4 * q)) / 2):
        w = math.sqrt(x)
        m = complex(A + C - x, B * w)
        for mu in (C / m, -C / m):
            best = min(best, ((cmath.phase(mu) % (2 * math.pi)) / w, w))
    return best


def per_axis_state_space(graph: CommGraph, kr: tuple[float, float], kc: tuple[float, float]):
    """x' = A0 x + A1 x(t - tau) of one axis, x = [p; v] (2N): the delay sits on W's terms."""
    N, W = graph.N, graph.W
    own_p = graph.theta * kr[0] + W.sum(axis=1) * kc[0]
    own_v = graph.theta * kr[1] + W.sum(axis=1) * kc[1]
    Z, I = np.zeros((N, N)), np.eye(N)
    A0 = np.block([[Z, I], [np.diag(own_p), np.diag(own_v)]])
    A1 = np.block([[Z, Z], [-kc[0] * W, -kc[1] * W]])
    return A0, A1


def chen_gu_nett(A0: np.ndarray, A1: np.ndarray) -> list[tuple[float, float]]:
    """(w, tau) of every imaginary-axis root of det(sI - A0 - A1 e^{-s tau}), w > 0: with
    z = e^{-j w tau} on the unit circle, j w is an eigenvalue of A0 + z A1 and -j w one of
    A0 + z^-1 A1, so the quadratic pencil z^2 (A1 (x) I) + z (A0 (+) A0) + I (x) A1 is singular."""
    n = len(A0)
    I = np.eye(n)
    C2, C1, C0 = np.kron(A1, I), np.kron(A0, I) + np.kron(I, A0), np.kron(I, A1)
    m = n * n
    lhs = np.block([[np.zeros((m, m)), np.eye(m)], [-C0, -C1]])
    rhs = np.block([[np.eye(m), np.zeros((m, m))], [np.zeros((m, m)), C2]])
    out = []
    for z in scipy.linalg.eigvals(lhs, rhs):
        if not np.isfinite(z) or abs(abs(z) - 1) > 1e-6:
            continue
        for lam in np.linalg.eigvals(A0 + z * A1):
            if abs(lam.real) < 1e-6 and lam.imag > 1e-9:
                w = lam.imag
                out.append((w, (-cmath.phase(z)) % (2 * math.pi) / w))
    return sorted(set((round(w, 6), round(t, 6)) for w, t in out), key=lambda wt: wt[1])


def test_one_uav_with_its_leader_is_delay_independent() -> None:
    """No neighbour: the delayed leader state is exogenous, N = 0, so no crossing can exist."""
    graph = CommGraph(1, [], [1])
    result = delay_margin(graph, scalar(-1.0, -0.2), scalar(-3.0, -1.0))
    assert result.delay_independent and result.margin is None and result.crossings == ()
    assert result.stable_at_zero


def test_two_coupled_uavs_match_the_hand_solution() -> None:
    tau, w = pair_margin_by_hand()
    result = delay_margin(PAIR, scalar(-A, -B), scalar(-C, 0.0))
    assert result.margin == pytest.approx(tau, rel=1e-9)
    assert result.omega == pytest.approx(w, rel=1e-9)
    assert result.crossings[0].destabilizing
    loop = axis_loops(PAIR, scalar(-A, -B), scalar(-C, 0.0))[0]
    # at tau = 0.9 and 1.1 margin: no root in the right half plane, then a complex pair
    assert unstable_roots(loop, IDEAL, 0.9 * tau) == 0
    assert unstable_roots(loop, IDEAL, 1.1 * tau) == 2
    # the characteristic matrix is singular at j w_c for tau = margin
    sv = np.linalg.svd(loop.characteristic(np.array([w]), tau, np.ones(1))[0], compute_uv=False)
    assert sv[-1] / sv[0] < 1e-9


def test_the_chen_gu_nett_pencil_finds_the_same_crossings() -> None:
    tau, w = pair_margin_by_hand()
    found = chen_gu_nett(*per_axis_state_space(PAIR, (-A, -B), (-C, 0.0)))
    assert found[0] == (pytest.approx(w, abs=1e-5), pytest.approx(tau, abs=1e-5))
    loop = axis_loops(PAIR, scalar(-A, -B), scalar(-C, 0.0))[0]
    exact = {(round(c.omega, 5), round(c.tau, 5)) for c in crossings(loop)}
    assert {(round(wc, 5), round(t, 5)) for wc, t in found} == exact


@pytest.mark.parametrize("gains", ["synthesized", "paper"])
def test_paper_graph_is_delay_independent_on_the_double_integrator(paper_graph, gains) -> None:
    """The paper's velocity gains dominate: |kc(jw)| < |m(jw)| at every frequency, so no delay
    destabilizes the double integrator; the pencil test agrees (no crossing at all)."""
    if gains == "paper":
        Kr, Kc = PAPER_KR, PAPER_KC
    else:  # the synthesized gains of docs/cosim.md (per axis)
        Kr, Kc = np.kron([[-1.4519, -12.7451]], np.eye(2)), np.kron([[-0.5696, -5.0000]], np.eye(2))
    result = delay_margin(paper_graph, Kr, Kc)
    assert result.delay_independent and result.stable_at_zero
    loop = axis_loops(paper_graph, Kr, Kc)[0]
    assert chen_gu_nett(*per_axis_state_space(paper_graph, loop.kr, loop.kc)) == []
    w = np.geomspace(1e-3, 1e3, 2000)
    assert np.abs(loop.eigenvalues(w, np.ones_like(w))).max() < 0.3  # far from 1: not marginal


def test_a_lagging_plant_gives_the_paper_graph_a_finite_margin(paper_graph) -> None:
    """A slow second-order lag (20 rad/s, damping 0.7) in front of the double integrator: the
    crossing appears near the UAV 1-2 difference mode; at the margin the characteristic matrix
    is singular, and the roots move right through it."""
    wf = 20.0
    lag = PlantResponse("lag", lambda w: wf**2 / ((1j * w) ** 2 + 1.4 * wf * 1j * w + wf**2))
    result = delay_margin(paper_graph, PAPER_KR, PAPER_KC, lag)
    assert result.stable_at_zero and 0 < result.margin < 0.1 and 10 < result.omega < 25
    loop = axis_loops(paper_graph, PAPER_KR, PAPER_KC)[0]
    P = lag(np.array([result.omega]))
    sv = np.linalg.svd(loop.characteristic(np.array([result.omega]), result.margin, P)[0], compute_uv=False)
    assert sv[-1] / sv[0] < 1e-9
    assert unstable_roots(loop, lag, 0.9 * result.margin) == 0
    assert unstable_roots(loop, lag, 1.1 * result.margin) == 2


def test_root_count_equals_the_closed_loop_eigenvalues(paper_graph) -> None:
    """tau = 0, P = 1: the argument-principle count equals the number of unstable eigenvalues
    of Eq. 6's closed-loop matrix, for stable and for unstable gains."""
    cases = [(PAPER_KR, PAPER_KC), (-PAPER_KR, PAPER_KC), (PAPER_KR * [[1, 1, -0.01, -0.01], [1, 1, -0.01, -0.01]], -3 * PAPER_KC)]
    counts = []
    for Kr, Kc in cases:
        A_cl = closed_loop(paper_graph, DesignWeights.default(2), Kr, Kc).A
        expected = int(np.sum(np.linalg.eigvals(A_cl).real > 0))
        counts.append(expected)
        assert sum(unstable_roots(loop) for loop in axis_loops(paper_graph, Kr, Kc)) == expected
    assert counts[0] == 0 and counts[1] > 0 and counts[2] > 0  # both kinds are exercised


def test_unstable_without_delay_reports_zero(paper_graph) -> None:
    result = delay_margin(paper_graph, -PAPER_KR, PAPER_KC)
    assert result.margin == 0.0 and not result.stable_at_zero and result.unstable_at_zero > 0


def test_tabulated_response_interpolates_a_known_response(paper_graph) -> None:
    """Sampled at 20 frequencies, a lag with a delay is recovered between the points within
    0.3 % in gain and 0.3 deg in phase; below the first point the phase tends to 0. With four
    of the points around the crossing (as orchestrator/analysis/margin_report.py measures them), the
    delay margin comes out within 0.1 %, although it is very sensitive to the response there."""
    def exact(w):
        return 20**2 / ((1j * w) ** 2 + 28 * 1j * w + 20**2) * np.exp(-0.0055j * w)

    def table(points):
        return tabulated_response("t", points, np.abs(exact(points)), np.degrees(np.unwrap(np.angle(exact(points)))))

    w = np.geomspace(0.1, 60, 400)
    uniform = table(np.geomspace(0.1, 60, 20))
    assert np.abs(np.abs(uniform(w)) / np.abs(exact(w)) - 1).max() < 3e-3
    assert np.degrees(np.abs(np.angle(uniform(w) / exact(w)))).max() < 0.3
    assert abs(np.angle(uniform(np.array([0.0]))[0])) == 0.0
    result = delay_margin(paper_graph, PAPER_KR, PAPER_KC, PlantResponse("exact", exact))
    assert 0 < result.margin < 0.1
    around = np.sort(np.concatenate([np.geomspace(0.1, 60, 16), result.omega * np.array([0.85, 0.93, 1.07, 1.15])]))
    assert delay_margin(paper_graph, PAPER_KR, PAPER_KC, table(around)).margin == pytest.approx(result.margin, rel=1e-3)
    with pytest.raises(ValueError, match="increasing"):
        tabulated_response("t", [1.0, 0.5], [1, 1], [0, 0])


def test_bad_gains_are_rejected(paper_graph) -> None:
    with pytest.raises(ValueError, match="n x 2n"):
        delay_margin(paper_graph, PAPER_KR[:, :2], PAPER_KC)
    coupled = PAPER_KR.copy()
    coupled[0, 1] = 0.3
    with pytest.raises(ValueError, match="couples the axes"):
        delay_margin(paper_graph, coupled, PAPER_KC)
    with pytest.raises(ValueError, match="one per axis"):
        delay_margin(paper_graph, PAPER_KR, PAPER_KC, [IDEAL])
    with pytest.raises(ValueError, match="delay must be"):
        unstable_roots(axis_loops(paper_graph, PAPER_KR, PAPER_KC)[0], IDEAL, -1.0)


def test_the_root_count_sees_slow_roots_under_very_high_gains() -> None:
    """A chain of 20 with gains of 10^4 (what Theorem 1 alone gives it): its loop is stable, the
    slowest mode at 0.0074 rad/s, seven decades below the fastest; the count must be 0."""
    from uavform.controller.closed_loop import closed_loop
    from uavform.controller.graph import chain_graph
    from uavform.controller.model import DesignWeights

    graph = chain_graph(20)
    Kr = np.kron([[-191.44, -25903.9]], np.eye(2))
    Kc = np.kron([[-95.72, -12951.8]], np.eye(2))
    eigenvalues = np.linalg.eigvals(closed_loop(graph, DesignWeights.default(), Kr, Kc).A)
    assert eigenvalues.real.max() < 0 and np.abs(eigenvalues).min() < 0.01
    assert unstable_roots(axis_loops(graph, Kr, Kc)[0]) == 0
