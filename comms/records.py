"""Plain records of a network run: one per directed link, one per node.

All times are simulation time (s). Reason-keyed dicts always hold every reason (zeros
included), so rows of different runs have the same columns. :meth:`LinkRecord.as_row` and
:meth:`NodeRecord.as_row` flatten a record into one CSV-ready dict (``rejected_<reason>``,
``bad_<reason>``, ``sent_by_type_<MESSAGE>``, ``latency_p95``, ...). Link rows all have the same
columns; node rows have one ``seq_gaps_<sender>`` / ``seq_repeats_<sender>`` column per sender of
that node, so write them with the union of the keys (e.g. ``csv.DictWriter(restval="")``).
Records never hold the signing key: only its sha256 fingerprint
(:attr:`CommsRecords.key_fingerprint`). No column depends on the key or on signature bytes, so
runs of the same seed give the same rows whatever their (random) keys.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from uavform.comms.messages import BadPacket
from uavform.comms.signing import Rejection

__all__ = ["MESSAGE_TYPES", "CommsRecords", "LatencyStats", "LinkRecord", "NodeRecord", "latency_stats"]

#: Message names a link can carry.
MESSAGE_TYPES = ("HEARTBEAT", "LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED")


@dataclass(frozen=True)
class LatencyStats:
    """Latency of the delivered packets of one link (s, simulation time; NaN if none)."""

    count: int
    mean: float
    max: float
    p95: float


def latency_stats(samples: Iterable[float] | Mapping[float, int]) -> LatencyStats:
    """Mean, max and 95th percentile of latencies in s, from the samples or from a histogram
    ``{latency: count}`` (what a link keeps, so that its memory does not grow with the run's
    length: in lockstep there are only a few distinct latencies). The percentile is numpy's
    default (linear interpolation between order statistics), computed on the counts."""
    counts = samples if isinstance(samples, Mapping) else Counter(float(v) for v in samples)
    values = sorted(v for v, c in counts.items() if c > 0)
    if not values:
        return LatencyStats(0, math.nan, math.nan, math.nan)
    weights = np.array([counts[v] for v in values], dtype=np.int64)
    x = np.array(values, dtype=float)
    n = int(weights.sum())
    mean = float(np.dot(x, weights) / n)
    return LatencyStats(n, mean, float(x[-1]), _percentile(x, np.cumsum(weights), n, 95.0))


def _percentile(x: np.ndarray, cumulative: np.ndarray, n: int, q: float) -> float:
    """numpy.percentile(method="linear") of a sample given as sorted distinct values ``x``
    and the cumulative counts: the same interpolation formula, so the same bits."""
    position = q / 100.0 * (n - 1)
    lo = int(math.floor(position))
    hi = min(lo + 1, n - 1)
    a = x[int(np.searchsorted(cumulative, lo, side="right"))]
    b = x[int(np.searchsorted(cumulative, hi, side="right"))]
    t = position - lo
    diff = b - a
    return float(b - diff * (1.0 - t) if t >= 0.5 else a + diff * t)


def _zero_reasons(reasons: type[Rejection] | type[BadPacket]) -> dict[str, int]:
    """A dict with every reason of ``reasons`` at 0."""
    return {r.value: 0 for r in reasons}


@dataclass
class LinkRecord:
    """Traffic of one directed link ``sender -> receiver``.

    ``sent`` counts packets handed to the link emulator; ``dropped_*`` its verdicts (plus
    ``dropped_receiver_down``: delivered while the receiving node was down); ``delivered``
    counts datagrams sent to the receiver's socket (a duplicated packet counts twice), of which
    ``lost_by_os`` did not arrive in the ``deliver`` call that sent them (dropped by the OS: the
    results are then not the scenario's); ``accepted`` and ``rejected`` what the receiver made
    of packets claiming this sender. Latency: from sampling to emulated delivery time of each
    delivered packet's first copy.
    """

    sender: str
    receiver: str
    sender_system_id: int
    receiver_system_id: int
    link_id: int
    sent: int = 0
    dropped_bernoulli: int = 0
    dropped_burst: int = 0
    dropped_outage: int = 0
    dropped_receiver_down: int = 0
    duplicated: int = 0
    reordered: int = 0
    delivered: int = 0
    lost_by_os: int = 0
    """Datagrams sent on the wire that did not arrive in their deliver call (should stay 0)."""
    accepted: int = 0
    seq_gaps: int = 0
    """Losses as the receiver sees them from the MAVLink seq field."""
    rejected: dict[str, int] = field(default_factory=lambda: _zero_reasons(Rejection))
    sent_by_type: dict[str, int] = field(default_factory=lambda: dict.fromkeys(MESSAGE_TYPES, 0))
    delivered_by_type: dict[str, int] = field(default_factory=lambda: dict.fromkeys(MESSAGE_TYPES, 0))
    accepted_by_type: dict[str, int] = field(default_factory=lambda: dict.fromkeys(MESSAGE_TYPES, 0))
    latency: LatencyStats = field(default_factory=lambda: latency_stats([]))
    latencies: dict[float, int] = field(default_factory=dict)
    """The full latency histogram behind ``latency``: latency (s) -> count of delivered first
    copies. Not part of :meth:`as_row` (``latencies.csv`` holds it, one row per latency)."""

    @property
    def dropped(self) -> int:
        """Packets the emulator (or a down receiver) dropped, all causes."""
        return self.dropped_bernoulli + self.dropped_burst + self.dropped_outage + self.dropped_receiver_down

    def as_row(self) -> dict[str, Any]:
        """One flat dict (CSV row), without the latency histogram."""
        row = asdict(self)
        del row["latencies"]
        return _flatten(row)


@dataclass
class NodeRecord:
    """Receive-side traffic of one node."""

    node: str
    system_id: int
    component_id: int
    packets_received: int = 0
    """Datagrams read from its socket, hostile ones included."""
    foreign_datagrams: int = 0
    """Datagrams from addresses outside the network (e.g. a rogue sender)."""
    accepted: int = 0
    bad_packets: int = 0
    rejected_packets: int = 0
    bad: dict[str, int] = field(default_factory=lambda: _zero_reasons(BadPacket))
    rejected: dict[str, int] = field(default_factory=lambda: _zero_reasons(Rejection))
    seq_gaps: dict[str, int] = field(default_factory=dict)
    """Per sender label: packets missing from the seq field ((seq - last - 1) mod 256 summed)."""
    seq_repeats: dict[str, int] = field(default_factory=dict)
    states_ignored_old: int = 0
    """State messages older than the neighbour-table entry (reordered)."""
    states_ignored_duplicate: int = 0
    """State messages with the entry's sampling time (duplicates)."""
    lost_by_os: int = 0
    """Datagrams sent to this node that did not arrive in their deliver call (sum over its links)."""
    late_from_os: int = 0
    """Datagrams of the network that arrived after the deliver call that sent them."""
    socket_drops: int | None = None
    """The kernel's drop counter of the socket (receive queue full; foreign datagrams included),
    None where the OS does not tell (:attr:`CommsRecords.socket_drop_counter`)."""
    receive_buffer: int = 0
    """Bytes of receive queue the OS granted (SO_RCVBUF as read back)."""

    def as_row(self) -> dict[str, Any]:
        """One flat dict (CSV row); per-sender dicts become ``seq_gaps_<sender>`` columns."""
        return _flatten(asdict(self))


def _flatten(d: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {}
    for key, value in d.items():
        if isinstance(value, dict):
            for sub, v in value.items():
                row[f"{key}_{sub}"] = v
        else:
            row[key] = value
    return row


@dataclass
class CommsRecords:
    """Everything a run's network recorded."""

    seed: int
    signing: bool
    key_fingerprint: str | None
    """sha256 (hex) of the signing key, None without signing."""
    rate_hz: float
    links: list[LinkRecord]
    nodes: list[NodeRecord]
    max_ahead: float = math.nan
    """s: how far ahead of the receiver's clock a sampling time or signing timestamp may be."""
    socket_drop_counter: str = ""
    """How the sockets' kernel drop counters were read (or why they could not be)."""

    @property
    def lost_by_os(self) -> int:
        """Genuine datagrams lost by the OS, all links."""
        return sum(r.lost_by_os for r in self.links)

    def os_losses(self) -> dict[str, Any]:
        """The ``os_losses`` object of ``run.json``: ``lost_by_os`` (total), ``by_link``
        (``"sender->receiver"``: count, links with losses only), ``late_from_os`` (total),
        ``socket_drops`` (node label: kernel drop count, nodes with drops only; None if not
        readable) and ``socket_drop_counter`` (how it was read)."""
        readable = all(n.socket_drops is not None for n in self.nodes)
        return {
            "lost_by_os": self.lost_by_os,
            "by_link": {f"{r.sender}->{r.receiver}": r.lost_by_os for r in self.links if r.lost_by_os},
            "late_from_os": sum(n.late_from_os for n in self.nodes),
            "socket_drops": {n.node: n.socket_drops for n in self.nodes if n.socket_drops} if readable else None,
            "socket_drop_counter": self.socket_drop_counter,
        }

    def link_rows(self) -> list[dict[str, Any]]:
        """One flat dict per link."""
        return [r.as_row() for r in self.links]

    def latency_rows(self) -> list[dict[str, Any]]:
        """The latency histogram of every link: one dict per (link, latency) with ``sender``,
        ``receiver``, ``latency_s`` (s, simulation time) and ``count``, links in record order,
        latencies ascending; a link that delivered nothing has no row."""
        return [{"sender": r.sender, "receiver": r.receiver, "latency_s": latency, "count": count}
                for r in self.links for latency, count in sorted(r.latencies.items()) if count > 0]

    def node_rows(self) -> list[dict[str, Any]]:
        """One flat dict per node."""
        return [r.as_row() for r in self.nodes]

    def link(self, sender: str, receiver: str) -> LinkRecord:
        """The record of link ``sender -> receiver`` (labels such as ``"uav2"``, ``"leader1"``)."""
        for r in self.links:
            if r.sender == sender and r.receiver == receiver:
                return r
        raise KeyError(f"no link {sender} -> {receiver}")

    def node(self, label: str) -> NodeRecord:
        """The record of node ``label``."""
        for r in self.nodes:
            if r.node == label:
                return r
        raise KeyError(f"no node {label}")
