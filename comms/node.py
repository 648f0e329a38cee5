"""One MAVLink 2 node: its UDP socket, its per-link sequence and signing streams, its receive path.

Sending: the node keeps, per outgoing directed link, its own sequence number (the receiver's
seq gaps then measure that link's loss) and its own signing stream (link id = receiver's system
id, see :mod:`comms.signing`). :meth:`MavlinkNode.pack` frames and signs a payload for one link;
:meth:`MavlinkNode.send` puts a datagram on the wire. WHEN a datagram is sent is the
network's business (:mod:`comms.network`), not the node's.

Receiving (:meth:`MavlinkNode.receive`): the socket is drained without blocking; every datagram
goes through, in this order, and stops at the first failure, which is counted:

1. framing and CRC (:func:`comms.messages.parse_datagram`) -> ``bad[reason]``;
2. the source: a (system, component) of one of this node's senders, else ``bad`` with
   ``unknown_system`` or ``not_neighbour``;
3. authentication, when signing is on (:class:`comms.signing.SignatureVerifier`) ->
   ``rejected[sender][reason]``;
4. sequence accounting (gaps per sender, as ``mavutil`` counts them);
5. content: HEARTBEAT from anyone; LOCAL_POSITION_NED only from UAVs; POSITION_TARGET_LOCAL_NED
   only from leaders -> else ``bad[unexpected_message]``.

Nothing raises on hostile input; the node keeps working.
"""

from __future__ import annotations

import logging
import select
import socket
import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

from comms.messages import (
    MAX_PACKET_LEN,
    BadPacket,
    NodeId,
    PacketError,
    Payload,
    StateSample,
    frame_packet,
    parse_datagram,
    state_from_frame,
)
from comms.signing import SignatureVerifier, link_id, next_timestamp, sign_packet

__all__ = ["HOST", "Accepted", "MavlinkNode", "NodeCounters"]

logger = logging.getLogger(__name__)

#: Every socket is bound to the loopback interface.
HOST = "127.0.0.1"
_RECEIVE_BUFFER = 1 << 20  # bytes requested for SO_RCVBUF (the kernel may cap it)
_RECV_SIZE = MAX_PACKET_LEN + 1
_STATE_MESSAGE = {"uav": "LOCAL_POSITION_NED", "leader": "POSITION_TARGET_LOCAL_NED"}


@dataclass
class _OutLink:
    """Sending state of one outgoing link."""

    link_id: int
    seq: int = 0
    timestamp: int = -1
    """Last signing timestamp used (10 us units; -1: none yet)."""


class Accepted(NamedTuple):
    """A message that passed every check."""

    sender: NodeId
    msg_type: str
    """MAVLink message name, e.g. ``"HEARTBEAT"``."""
    sample: StateSample | None
    """The state for LOCAL_POSITION_NED / POSITION_TARGET_LOCAL_NED, None for HEARTBEAT."""


@dataclass
class NodeCounters:
    """Receive-side counts of one node (keys: sender system ids, reasons as strings)."""

    datagrams: int = 0
    """Datagrams read from the socket (all of them, hostile ones included)."""
    foreign_datagrams: int = 0
    """Datagrams from addresses that are not nodes of this network."""
    accepted: int = 0
    bad: Counter[str] = field(default_factory=Counter)
    rejected: dict[int, Counter[str]] = field(default_factory=dict)
    accepted_by_type: dict[int, Counter[str]] = field(default_factory=dict)
    seq_gaps: dict[int, int] = field(default_factory=dict)
    """Packets missing per sender, from the seq field: sum of (seq - last - 1) mod 256."""
    seq_repeats: dict[int, int] = field(default_factory=dict)
    """Authentic packets repeating the previous seq (duplicates; only possible unsigned)."""
    missing_from_os: int = 0
    """Datagrams the network sent that did not show up in the socket in time (should stay 0)."""


class MavlinkNode:
    """A MAVLink 2 endpoint on ``127.0.0.1:<OS-assigned port>``.

    Parameters
    ----------
    node:
        This node's identity (system/component ids from :class:`comms.messages.NodeId`).
    key:
        The run's 32-byte signing key, or None to neither sign nor verify.
    senders:
        The nodes allowed to send to this one (its in-neighbours, and its leader).
    known_system_ids:
        System ids of every node of the network (to tell ``not_neighbour`` from
        ``unknown_system``).
    """

    def __init__(
        self,
        node: NodeId,
        *,
        key: bytes | None,
        senders: Iterable[NodeId],
        known_system_ids: Iterable[int],
    ) -> None:
        self.node = node
        self._key = key
        self._senders = {s.system_id: s for s in senders}
        self._known = frozenset(known_system_ids)
        self._verifier = SignatureVerifier(key, link_id(node.system_id)) if key is not None else None
        self._sysid, self._compid = node.system_id, node.component_id
        self._out: dict[int, _OutLink] = {}
        self._last_seq: dict[int, int] = {}
        self.counters = NodeCounters()
        for sysid in self._senders:
            self.counters.rejected[sysid] = Counter()
            self.counters.accepted_by_type[sysid] = Counter()
            self.counters.seq_gaps[sysid] = 0
            self.counters.seq_repeats[sysid] = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RECEIVE_BUFFER)
            self._sock.bind((HOST, 0))
            self._sock.setblocking(False)
        except OSError:
            self._sock.close()
            raise
        self.address: tuple[str, int] = self._sock.getsockname()
        """(host, port) this node receives on; the port is chosen by the OS."""
        logger.debug("%s (sysid %d) bound to %s:%d", node.label, node.system_id, *self.address)

    # ---------------------------------------------------------------- sending
    def add_link(self, receiver: NodeId) -> None:
        """Open the outgoing link to ``receiver``: seq 0, its own signing stream."""
        self._out[receiver.system_id] = _OutLink(link_id(receiver.system_id))

    def pack(self, payload: Payload, receiver_system_id: int, t: float) -> bytes:
        """Frame (and sign) ``payload`` for the link to ``receiver_system_id``, sampled at ``t`` (s)."""
        out = self._out[receiver_system_id]
        frame = frame_packet(payload, out.seq, self._sysid, self._compid, self._key is not None)
        out.seq = (out.seq + 1) & 0xFF
        if self._key is None:
            return frame
        out.timestamp = next_timestamp(out.timestamp, t)
        return sign_packet(frame, self._key, out.link_id, out.timestamp)

    def send(self, datagram: bytes, address: tuple[str, int]) -> None:
        """Send one datagram from this node's socket."""
        self._sock.sendto(datagram, address)

    # -------------------------------------------------------------- receiving
    def receive(
        self, now: float, expected: int = 0, network: frozenset[tuple[str, int]] = frozenset(), timeout: float = 1.0
    ) -> list[Accepted]:
        """Read datagrams from the socket and return the accepted messages in arrival order.

        ``now``: the receiver's simulation time (s). ``expected``: datagrams the network has just
        sent here from the addresses in ``network``. With ``expected > 0`` the call reads until
        that many came from the network (waiting up to ``timeout`` s of wall time if the OS is
        slow), so that delivery never depends on OS timing; with ``expected == 0`` it drains
        the socket. Datagrams from other addresses are processed (and counted as foreign) too.
        """
        out: list[Accepted] = []
        sock, process = self._sock, self._process
        from_network = 0
        deadline: float | None = None
        while expected == 0 or from_network < expected:
            try:
                # One byte more than the largest packet: a longer datagram is cut, still oversized.
                data, addr = sock.recvfrom(_RECV_SIZE)
            except BlockingIOError:
                if from_network >= expected:
                    break
                if deadline is None:
                    deadline = time.monotonic() + timeout
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    self.counters.missing_from_os += expected - from_network
                    logger.warning("%s: %d datagram(s) did not arrive within %.1f s",
                                   self.node.label, expected - from_network, timeout)
                    break
                select.select([sock], [], [], remaining)
                continue
            except OSError as err:  # e.g. an ICMP error surfaced on the socket
                logger.debug("%s: recv error %s", self.node.label, err)
                continue
            if addr in network:
                from_network += 1
            else:
                self.counters.foreign_datagrams += 1
            accepted = process(data, now)
            if accepted is not None:
                out.append(accepted)
        return out

    def _process(self, data: bytes, now: float) -> Accepted | None:
        c = self.counters
        c.datagrams += 1
        try:
            frame = parse_datagram(data)
        except PacketError as err:
            c.bad[err.reason.value] += 1
            logger.debug("%s: dropped a datagram: %s", self.node.label, err.reason.value)
            return None
        sysid = frame.system_id
        sender = self._senders.get(sysid)
        if sender is None or frame.component_id != sender.component_id:
            reason = BadPacket.NOT_NEIGHBOUR if sysid in self._known and sender is None else BadPacket.UNKNOWN_SYSTEM
            c.bad[reason.value] += 1
            logger.debug("%s: dropped a packet from %d/%d: %s", self.node.label, sysid,
                         frame.component_id, reason.value)
            return None
        if self._verifier is not None:
            rejection = self._verifier.check(data, frame.signed, sysid, frame.component_id, now)
            if rejection is not None:
                c.rejected[sysid][rejection.value] += 1
                logger.debug("%s: rejected a packet claiming %s: %s", self.node.label, sender.label,
                             rejection.value)
                return None
        last = self._last_seq.get(sysid)
        if last is not None:
            if frame.seq == last:
                c.seq_repeats[sysid] += 1
            else:
                c.seq_gaps[sysid] += (frame.seq - last - 1) & 0xFF
        self._last_seq[sysid] = frame.seq
        name = frame.name
        if name == "HEARTBEAT":
            sample = None
        elif name == _STATE_MESSAGE[sender.kind]:
            try:
                sample = state_from_frame(frame)
            except PacketError as err:
                c.bad[err.reason.value] += 1
                return None
        else:
            c.bad[BadPacket.UNEXPECTED_MESSAGE.value] += 1
            return None
        c.accepted += 1
        c.accepted_by_type[sysid][name] += 1
        return Accepted(sender, name, sample)

    def fileno(self) -> int:
        """The socket's file descriptor (so that nodes can be passed to ``select``)."""
        return self._sock.fileno()

    def close(self) -> None:
        """Close the socket (idempotent)."""
        self._sock.close()
