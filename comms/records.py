"""Plain records of a network run: one per directed link, one per node.

All times are simulation time (s). Reason-keyed dicts always hold every reason (zeros
included), so rows of different runs have the same columns. :meth:`LinkRecord.as_row` and
:meth:`NodeRecord.as_row` flatten a record into one CSV-ready dict (``rejected_<reason>``,
``bad_<reason>``, ``sent_by_type_<MESSAGE>``, ``latency_p95``, ...). Link rows all have the same
columns; node rows have one ``seq_gaps_<sender>`` / ``seq_repeats_<sender>`` column per sender of
that node, so write them with the union of the keys (e.g. ``csv.DictWriter(restval="")``).
Records never hold the signing key: only its sha256 fingerprint
(:attr:`CommsRecords.key_fingerprint`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from comms.messages import BadPacket
from comms.signing import Rejection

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


def latency_stats(samples: list[float]) -> LatencyStats:
    """Mean, max and 95th percentile (linear interpolation) of latencies in s."""
    if not samples:
        return LatencyStats(0, math.nan, math.nan, math.nan)
    a = np.asarray(samples, dtype=float)
    return LatencyStats(int(a.size), float(a.mean()), float(a.max()), float(np.percentile(a, 95.0)))


def _zero_reasons(reasons: type[Rejection] | type[BadPacket]) -> dict[str, int]:
    """A dict with every reason of ``reasons`` at 0."""
    return {r.value: 0 for r in reasons}


@dataclass
class LinkRecord:
    """Traffic of one directed link ``sender -> receiver``.

    ``sent`` counts packets handed to the link emulator; ``dropped_*`` its verdicts (plus
    ``dropped_receiver_down``: delivered while the receiving node was down); ``delivered``
    counts datagrams that crossed a socket (a duplicated packet counts twice); ``accepted`` and
    ``rejected`` what the receiver made of packets claiming this sender. Latency: from sampling
    to emulated delivery time of each delivered packet's first copy.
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
    accepted: int = 0
    seq_gaps: int = 0
    """Losses as the receiver sees them from the MAVLink seq field."""
    rejected: dict[str, int] = field(default_factory=lambda: _zero_reasons(Rejection))
    sent_by_type: dict[str, int] = field(default_factory=lambda: dict.fromkeys(MESSAGE_TYPES, 0))
    delivered_by_type: dict[str, int] = field(default_factory=lambda: dict.fromkeys(MESSAGE_TYPES, 0))
    accepted_by_type: dict[str, int] = field(default_factory=lambda: dict.fromkeys(MESSAGE_TYPES, 0))
    latency: LatencyStats = field(default_factory=lambda: latency_stats([]))

    @property
    def dropped(self) -> int:
        """Packets the emulator (or a down receiver) dropped, all causes."""
        return self.dropped_bernoulli + self.dropped_burst + self.dropped_outage + self.dropped_receiver_down

    def as_row(self) -> dict[str, Any]:
        """One flat dict (CSV row)."""
        return _flatten(asdict(self))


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
    missing_from_os: int = 0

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

    def link_rows(self) -> list[dict[str, Any]]:
        """One flat dict per link."""
        return [r.as_row() for r in self.links]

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
