"""What one UAV's controller knows of its neighbours: the latest state per sender.

A neighbour's entry is replaced only by a message with a LATER sampling time; older messages
(reordered) and messages with the same sampling time (duplicates) are ignored and counted. The
age of an entry at time ``t`` is ``t - sampling_time`` (s, simulation time), so it includes the
link latency.

Stale-neighbour policy, chosen per network:

* ``"hold"`` (default): the last value is kept and reported, however old; the controller sees
  its age and may decide itself (zero-order hold, as a sampled-data controller would do).
* ``"drop"``: a neighbour whose age exceeds ``timeout`` (s; up to 1 ns of rounding) is left out of the view until a
  newer message arrives; the controller then acts as if that link were absent.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from uavform.comms.messages import NodeId, StateSample
from uavform.errors import KeyedError

__all__ = ["DEFAULT_STALE_POLICY", "DEFAULT_STALE_TIMEOUT", "NeighbourState", "NeighbourTable", "ReceivedStates",
           "STALE_POLICIES", "check_stale"]

_TIME_TOL = 1e-9  # s: an age equal to the timeout (up to rounding) is still usable


def _stale(age: float | np.ndarray, timeout: float) -> bool | np.ndarray:
    """Whether an entry of ``age`` s (a number or an array) is too old under policy "drop"."""
    return age > timeout + _TIME_TOL


#: Accepted values of the stale-neighbour policy.
STALE_POLICIES = ("hold", "drop")
#: The stale-neighbour policy where none is given (a network's, a scenario's).
DEFAULT_STALE_POLICY = "hold"
#: s, age after which a neighbour is stale (policy ``"drop"``) where none is given.
DEFAULT_STALE_TIMEOUT = 0.5


class NeighbourState(NamedTuple):
    """A neighbour's latest state as one controller may use it (ENU world frame)."""

    sampling_time: float
    """s, simulation time at which the neighbour sampled it."""
    position_enu: np.ndarray
    """m, shape (3,), ENU (a copy; float32-rounded by the MAVLink field type)."""
    velocity_enu: np.ndarray
    """m/s, shape (3,), ENU."""
    age: float
    """s, query time minus sampling time."""


def check_stale(policy: str, timeout: float) -> None:
    """Raise :class:`uavform.errors.KeyedError` (keyed ``policy`` or ``timeout``) unless
    ``policy`` is one of :data:`STALE_POLICIES` and ``timeout`` (s) is finite and > 0."""
    if policy not in STALE_POLICIES:
        raise KeyedError("NeighbourTable", "policy", f"must be {' or '.join(repr(p) for p in STALE_POLICIES)}, "
                                                     f"got {policy!r}")
    if not math.isfinite(timeout):
        raise KeyedError("NeighbourTable", "timeout", f"must be finite, got {timeout!r}")
    if not timeout > 0.0:
        raise KeyedError("NeighbourTable", "timeout", f"must be > 0 s, got {timeout!r}")


class ReceivedStates:
    """The latest states received on chosen links, as arrays kept up to date by the receivers'
    :class:`NeighbourTable` (:meth:`NeighbourTable.attach`) as each state is accepted: what a
    controller evaluated for the whole formation at once reads every step, without a view.

    Row k is link ``pairs[k]`` = (receiver, sender): :attr:`states` ``[p, v]`` (m, m/s, ENU) of
    the sender's latest accepted state there, :attr:`sampling_time` its sampling time (s;
    -inf while nothing was received).
    """

    def __init__(self, pairs: Sequence[tuple[NodeId, NodeId]], policy: str = DEFAULT_STALE_POLICY,
                 timeout: float = DEFAULT_STALE_TIMEOUT) -> None:
        check_stale(policy, timeout)
        self.pairs = tuple(pairs)
        self.policy, self.timeout = policy, timeout
        self.states = np.zeros((len(self.pairs), 6))
        self.sampling_time = np.full(len(self.pairs), -np.inf)

    def usable(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(present, ages)`` per row at sim time ``t`` (s): whether the row may be used under
        the stale policy (as :meth:`NeighbourTable.view` decides), and its age (s)."""
        ages = t - self.sampling_time
        present = self.sampling_time > -np.inf
        if self.policy == "drop":
            present &= ~_stale(ages, self.timeout)
        return present, ages


class NeighbourTable:
    """Latest state per neighbour, with the stale policy applied on every :meth:`view`."""

    def __init__(self, policy: str = DEFAULT_STALE_POLICY, timeout: float = DEFAULT_STALE_TIMEOUT) -> None:
        check_stale(policy, timeout)
        self.policy = policy
        self.timeout = timeout
        self._latest: dict[NodeId, StateSample] = {}
        self._rows: dict[NodeId, list[tuple[ReceivedStates, int]]] = {}  # sender -> rows it fills
        self.updates = 0
        """Messages that replaced an entry (or created one)."""
        self.ignored_old = 0
        """Messages older than the entry they would replace (reordered)."""
        self.ignored_duplicate = 0
        """Messages with the same sampling time as the entry."""

    def update(self, sender: NodeId, sample: StateSample) -> bool:
        """Offer a decoded state; True if it became ``sender``'s entry."""
        current = self._latest.get(sender)
        if current is not None:
            if sample.sampling_time < current.sampling_time:
                self.ignored_old += 1
                return False
            if sample.sampling_time == current.sampling_time:
                self.ignored_duplicate += 1
                return False
        self._latest[sender] = sample
        self.updates += 1
        rows = self._rows.get(sender)
        if rows is not None:
            for store, k in rows:
                store.states[k] = (*sample.position_enu, *sample.velocity_enu)
                store.sampling_time[k] = sample.sampling_time
        return True

    def attach(self, sender: NodeId, store: ReceivedStates, row: int) -> None:
        """Keep ``store``'s row ``row`` equal to ``sender``'s entry from now on (filled now if
        there is one)."""
        self._rows.setdefault(sender, []).append((store, row))
        sample = self._latest.get(sender)
        if sample is not None:
            store.states[row] = (*sample.position_enu, *sample.velocity_enu)
            store.sampling_time[row] = sample.sampling_time

    def age(self, sender: NodeId, t: float) -> float:
        """Age (s) of ``sender``'s entry at sim time ``t``; inf if nothing was received."""
        sample = self._latest.get(sender)
        return math.inf if sample is None else t - sample.sampling_time

    def view(self, t: float) -> dict[NodeId, NeighbourState]:
        """The entries usable at sim time ``t`` (s) under the stale policy, by sender."""
        out: dict[NodeId, NeighbourState] = {}
        drop = self.policy == "drop"
        for sender, s in self._latest.items():
            age = t - s.sampling_time
            if drop and _stale(age, self.timeout):
                continue
            out[sender] = NeighbourState(s.sampling_time, np.array(s.position_enu), np.array(s.velocity_enu), age)
        return out
