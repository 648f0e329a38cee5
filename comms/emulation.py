"""Per-link network impairments in simulation time, reproducible from a seed.

Every directed link ``sender -> receiver`` owns a :class:`LinkEmulator` fed by its own random
stream (:func:`link_rng`), so the settings or traffic of one link never change the random draws
of another. All times are in seconds of SIMULATION time; nothing here reads a wall clock.

:meth:`LinkEmulator.transmit` decides the fate of one packet, in this order:

1. outage: a packet SENT inside an outage ``[start, end)`` is lost (``LOST_OUTAGE``);
2. Gilbert-Elliott: the two-state chain steps once, then the packet is lost with the loss
   probability of the new state (``LOST_BURST``);
3. Bernoulli: the packet is lost with probability ``loss`` (``LOST_BERNOULLI``);
4. if delivered: latency = ``delay + |N(0, jitter)|``, plus ``reorder_delay`` with probability
   ``reorder``; with probability ``duplicate`` a copy arrives ``duplicate_delay`` after it.

The first cause that applies is the verdict. Every call draws exactly :data:`DRAWS_PER_PACKET`
uniform numbers, whatever the outcome, and the Gilbert-Elliott chain steps for every packet,
including packets lost to an outage. Packet ``k`` therefore always gets the same draws: changing
the loss probability or the outages of a link does not shift the jitter, reordering or burst
draws of its later packets. Latencies are non-negative, so a delivery is never before ``t_send``.
"""

from __future__ import annotations

import logging
import math
import operator
from dataclasses import dataclass, fields
from enum import Enum

import numpy as np

from uavform.errors import KeyedError

def _erfinv(u: float) -> float:
    """scipy.special.erfinv(u), imported at the first jittered packet: scipy.special costs a
    `uavform run` about 0.3 s of start-up, and only links with jitter need it."""
    from scipy.special import erfinv

    return float(erfinv(u))


__all__ = [
    "DRAWS_PER_PACKET",
    "GilbertElliott",
    "ImpairmentError",
    "LinkCounters",
    "LinkEmulator",
    "LinkImpairment",
    "Outage",
    "Transmission",
    "Verdict",
    "link_rng",
    "node_down",
]

logger = logging.getLogger(__name__)

#: Uniform draws per packet: GE step, GE loss, Bernoulli loss, jitter, reorder, duplicate.
DRAWS_PER_PACKET = 6

_UINT32_LIMIT = 2**32


class ImpairmentError(KeyedError):
    """An impairment setting out of its range, keyed by the field (``loss``, ``p_bad_to_good``;
    "" for an :class:`Outage` as a whole)."""


def _check_probability(owner: str, name: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:  # also rejects NaN
        raise ImpairmentError(owner, name, f"must be in [0, 1], got {value!r}")


def _check_duration(owner: str, name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ImpairmentError(owner, name, f"must be finite, got {value!r}")
    if not value >= 0.0:
        raise ImpairmentError(owner, name, f"must be >= 0 s, got {value!r}")


@dataclass(frozen=True)
class GilbertElliott:
    """Bursty loss: a good/bad Markov chain stepped once per packet (starts in the good state).

    With ``p_good_to_bad + p_bad_to_good == 0`` the chain never leaves the good state, so its
    long-run values are those of the good state.
    """

    p_good_to_bad: float
    """Probability per packet of moving good -> bad."""
    p_bad_to_good: float
    """Probability per packet of moving bad -> good."""
    loss_good: float = 0.0
    """Loss probability in the good state."""
    loss_bad: float = 1.0
    """Loss probability in the bad state."""

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_probability("GilbertElliott", f.name, getattr(self, f.name))

    def stationary_bad(self) -> float:
        """Long-run fraction of packets sent in the bad state: p_gb / (p_gb + p_bg)."""
        total = self.p_good_to_bad + self.p_bad_to_good
        return 0.0 if total == 0.0 else self.p_good_to_bad / total

    def mean_loss(self) -> float:
        """Long-run loss probability per packet due to this model alone."""
        pi_bad = self.stationary_bad()
        return (1.0 - pi_bad) * self.loss_good + pi_bad * self.loss_bad

    def mean_burst_length(self) -> float:
        """Mean number of consecutive packets spent in the bad state: 1 / p_bg (inf if p_bg = 0)."""
        return math.inf if self.p_bad_to_good == 0.0 else 1.0 / self.p_bad_to_good

    def mean_loss_burst_length(self) -> float:
        """Long-run mean number of consecutive LOST packets (this model alone), any parameters.

        It is (lost packets) / (loss runs) = P(lost) / P(previous delivered, this one lost),
        with P(prev delivered, lost) = sum over states s, s' of
        pi_s (1 - loss_s) P(s -> s') loss_s'. For ``loss_good = 0, loss_bad = 1`` this equals
        :meth:`mean_burst_length` = 1 / p_bg. Returns 0.0 if the model never loses a packet
        and inf if a loss run never ends.
        """
        p_gb, p_bg = self.p_good_to_bad, self.p_bad_to_good
        l_good, l_bad = self.loss_good, self.loss_bad
        pi_bad = self.stationary_bad()
        pi_good = 1.0 - pi_bad
        from_good = pi_good * (1.0 - l_good) * ((1.0 - p_gb) * l_good + p_gb * l_bad)
        from_bad = pi_bad * (1.0 - l_bad) * (p_bg * l_good + (1.0 - p_bg) * l_bad)
        run_starts = from_good + from_bad  # P(previous packet delivered, this one lost)
        loss = self.mean_loss()
        if loss == 0.0:
            return 0.0
        return math.inf if run_starts == 0.0 else loss / run_starts


@dataclass(frozen=True)
class Outage:
    """A time window ``[start, end)`` (s, simulation time); bounds may be +-inf."""

    start: float
    """s, simulation time: first instant of the outage."""
    end: float
    """s, simulation time: packets SENT in [start, end) are dropped."""

    def __post_init__(self) -> None:
        if not self.start < self.end:  # also rejects NaN
            raise ImpairmentError("Outage", "", f"start must be < end, got start = {self.start!r} s, "
                                                f"end = {self.end!r} s")


@dataclass(frozen=True)
class LinkImpairment:
    """Impairments of one directed link; the defaults describe an ideal link."""

    delay: float = 0.0
    """s, constant one-way latency."""
    jitter: float = 0.0
    """s, scale sigma of the extra latency |N(0, sigma)| (half-normal: mean sigma*sqrt(2/pi),
    std. dev. sigma*sqrt(1 - 2/pi)); sigma is the std. dev. of the underlying normal."""
    loss: float = 0.0
    """Bernoulli loss probability per packet (applies on top of the Gilbert-Elliott model)."""
    gilbert_elliott: GilbertElliott | None = None
    """Bursty loss model, or None for none."""
    outages: tuple[Outage, ...] = ()
    """Windows during which packets sent on this link are dropped (a sequence is made a tuple)."""
    duplicate: float = 0.0
    """Probability that a delivered packet is delivered twice."""
    duplicate_delay: float = 0.001
    """s, delay of the duplicate copy after the original."""
    reorder: float = 0.0
    """Probability that a delivered packet gets the extra latency ``reorder_delay``."""
    reorder_delay: float = 0.02
    """s, extra latency of a reordered packet (later packets can overtake it)."""

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            _check_probability("LinkImpairment", name, getattr(self, name))
        for name in ("delay", "jitter", "duplicate_delay", "reorder_delay"):
            _check_duration("LinkImpairment", name, getattr(self, name))
        if not isinstance(self.gilbert_elliott, GilbertElliott | None):
            raise TypeError(
                f"LinkImpairment.gilbert_elliott must be GilbertElliott or None, "
                f"got {self.gilbert_elliott!r}"
            )
        object.__setattr__(self, "outages", tuple(self.outages))
        for outage in self.outages:
            if not isinstance(outage, Outage):
                raise TypeError(f"LinkImpairment.outages must hold Outage objects, got {outage!r}")

    @property
    def ideal(self) -> bool:
        """True when every packet is surely delivered exactly once, at its send time."""
        ge = self.gilbert_elliott
        ge_lossless = ge is None or (
            ge.loss_good == 0.0 and (ge.loss_bad == 0.0 or ge.p_good_to_bad == 0.0)
        )
        return (
            self.delay == 0.0
            and self.jitter == 0.0
            and self.loss == 0.0
            and ge_lossless
            and not self.outages
            and self.duplicate == 0.0
            and (self.reorder == 0.0 or self.reorder_delay == 0.0)
        )


class Verdict(Enum):
    """Fate of one packet; a lost packet carries the first cause that applied."""

    DELIVERED = "delivered"
    LOST_BERNOULLI = "lost_bernoulli"
    LOST_BURST = "lost_burst"
    LOST_OUTAGE = "lost_outage"


@dataclass(frozen=True)
class Transmission:
    """Outcome of one :meth:`LinkEmulator.transmit` call."""

    verdict: Verdict
    delivery_times: tuple[float, ...]
    """s, simulation time: empty when lost, one entry normally, two when duplicated."""


@dataclass
class LinkCounters:
    """Packet counts of one link since its emulator was created."""

    sent: int = 0
    lost_bernoulli: int = 0
    lost_burst: int = 0
    lost_outage: int = 0
    duplicated: int = 0
    """Delivered packets that were delivered twice."""
    reordered: int = 0
    """Delivered packets that got the extra ``reorder_delay``."""

    @property
    def dropped(self) -> int:
        """Packets lost for any reason."""
        return self.lost_bernoulli + self.lost_burst + self.lost_outage


class LinkEmulator:
    """Applies a :class:`LinkImpairment` to the packets of one directed link.

    ``rng`` must be this link's own stream (see :func:`link_rng`); the emulator is its only user.
    """

    def __init__(self, impairment: LinkImpairment, rng: np.random.Generator) -> None:
        if not isinstance(impairment, LinkImpairment):
            raise TypeError(f"impairment must be a LinkImpairment, got {impairment!r}")
        self.impairment = impairment
        self.counters = LinkCounters()
        self._rng = rng
        self._bad = False  # Gilbert-Elliott state; the chain starts in the good state
        logger.debug("link emulator created: %s", impairment)

    def transmit(self, t_send: float) -> Transmission:
        """Decide the fate of one packet sent at ``t_send`` (s, simulation time).

        Draws exactly :data:`DRAWS_PER_PACKET` uniforms and updates :attr:`counters`; see the
        module docstring for the order of decisions.
        """
        if not math.isfinite(t_send):
            raise ValueError(f"t_send must be finite, got {t_send!r}")
        imp = self.impairment
        draws = self._rng.random(DRAWS_PER_PACKET).tolist()
        u_step, u_burst, u_loss, u_jitter, u_reorder, u_dup = draws
        self.counters.sent += 1

        in_outage = node_down(imp.outages, t_send)
        burst_lost = self._step_burst(u_step, u_burst)  # steps even in an outage
        if in_outage:
            self.counters.lost_outage += 1
            return Transmission(Verdict.LOST_OUTAGE, ())
        if burst_lost:
            self.counters.lost_burst += 1
            return Transmission(Verdict.LOST_BURST, ())
        if u_loss < imp.loss:
            self.counters.lost_bernoulli += 1
            return Transmission(Verdict.LOST_BERNOULLI, ())

        latency = imp.delay
        if imp.jitter > 0.0:
            # Inverse CDF of |N(0, 1)|: P(|Z| <= x) = erf(x / sqrt 2); finite because u < 1.
            latency += imp.jitter * math.sqrt(2.0) * _erfinv(u_jitter)
        if u_reorder < imp.reorder:
            latency += imp.reorder_delay
            self.counters.reordered += 1
        t_arrival = t_send + latency
        if u_dup < imp.duplicate:
            self.counters.duplicated += 1
            return Transmission(Verdict.DELIVERED, (t_arrival, t_arrival + imp.duplicate_delay))
        return Transmission(Verdict.DELIVERED, (t_arrival,))

    def _step_burst(self, u_step: float, u_loss: float) -> bool:
        """Step the Gilbert-Elliott chain once; True if the packet is lost in the new state."""
        ge = self.impairment.gilbert_elliott
        if ge is None:
            return False
        if self._bad:
            self._bad = not u_step < ge.p_bad_to_good
        else:
            self._bad = u_step < ge.p_good_to_bad
        return u_loss < (ge.loss_bad if self._bad else ge.loss_good)


def link_rng(seed: int, sender: int, receiver: int) -> np.random.Generator:
    """Independent random stream of the directed link ``sender -> receiver``.

    ``numpy.random.default_rng(numpy.random.SeedSequence([seed, sender, receiver]))``: the same
    (seed, sender, receiver) always gives the same stream; any other triple an unrelated one.
    ``seed >= 0``; ids in ``[0, 2**32)`` so that distinct triples give distinct entropy.
    """
    seed, sender, receiver = (operator.index(x) for x in (seed, sender, receiver))
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    for name, node in (("sender", sender), ("receiver", receiver)):
        if not 0 <= node < _UINT32_LIMIT:
            raise ValueError(f"{name} must be in [0, 2**32), got {node}")
    return np.random.default_rng(np.random.SeedSequence([seed, sender, receiver]))


def node_down(outages: tuple[Outage, ...], t: float) -> bool:
    """True when time ``t`` (s, simulation time) lies in ``[start, end)`` of any outage.

    For node-level outages: a node that is down at ``t`` neither sends nor receives.
    """
    return any(o.start <= t < o.end for o in outages)
