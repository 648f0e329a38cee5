"""One MAVLink 2 node: its UDP socket, its per-link sequence and signing streams, its receive path.

Sending: the node keeps, per outgoing directed link, its own sequence number (the receiver's
seq gaps then measure that link's loss) and its own signing stream (link id = receiver's system
id, see :mod:`uavform.comms.signing`). :meth:`MavlinkNode.pack` frames and signs a payload for one link;
:meth:`MavlinkNode.send` puts a datagram on the wire. WHEN a datagram is sent is the
network's business (:mod:`uavform.comms.network`), not the node's.

Receiving (:meth:`MavlinkNode.receive`): the socket is read without blocking, at most a bounded
number of datagrams per call; every datagram goes through, in this order, and stops at the first
failure, which is counted:

1. framing and CRC (:func:`uavform.comms.messages.parse_datagram`; empty datagrams and datagrams without
   a MAVLink start byte are counted before any parsing) -> ``bad[reason]``;
2. the source: a (system, component) of one of this node's senders, else ``bad`` with
   ``unknown_system`` or ``not_neighbour``;
3. authentication, when signing is on (:meth:`uavform.comms.signing.SignatureVerifier.verify`, which
   records nothing) -> ``rejected[sender][reason]``;
4. content: HEARTBEAT from anyone; LOCAL_POSITION_NED only from UAVs; POSITION_TARGET_LOCAL_NED
   only from leaders -> else ``bad[unexpected_message]``; a state must be finite, within
   :data:`uavform.comms.messages.MAX_POSITION_M` and :data:`uavform.comms.messages.MAX_SPEED_M_S`, and sampled
   no later than ``max_ahead`` s after the receiver's simulation time -> else
   ``rejected[sender]`` with ``non_finite``, ``implausible`` or ``future_sample``;
5. only then: the signing timestamp is recorded in its stream
   (:meth:`uavform.comms.signing.SignatureVerifier.record`) and the sequence accounted (gaps per
   sender, as ``mavutil`` counts them).

A refused packet therefore changes no stream and no neighbour table. Nothing raises on hostile
input; the node keeps working.

Losses in the OS: the network tells :meth:`MavlinkNode.receive` how many datagrams it has just
sent here; the node counts what arrives from each sender's address (``counters.arrived``) and
how many did not arrive in that call (:attr:`MavlinkNode.missing`), which the network books per
link (``lost_by_os``). The kernel's own drop counter of the socket (``sk_drops``: datagrams
refused because the receive queue was full, foreign ones included) is read from the
``SO_RXQ_OVFL`` ancillary data of the datagrams read while draining foreign traffic and, when
genuine datagrams are missing (and for the records), directly with ``SO_MEMINFO``: ``SO_RXQ_OVFL``
alone reports it only with a datagram queued after the drop. Both are Linux-only (elsewhere
:attr:`MavlinkNode.socket_drops` is None and a missing datagram is waited for up to ``timeout``).
"""

from __future__ import annotations

import logging
import math
import select
import socket
import struct
import sys
import time
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink

from uavform.comms.messages import (
    MAX_PACKET_LEN,
    MAX_POSITION_M,
    MAX_SPEED_M_S,
    BadPacket,
    MessageSpec,
    NodeId,
    PacketError,
    Payload,
    StateSample,
    crc16,
    frame_packet,
    frame_packets,
    message_spec,
    parse_datagram,
    state_from_frame,
    state_from_values,
)
from uavform.comms.neighbours import NeighbourTable
from uavform.comms.signing import (
    Rejection,
    SignatureVerifier,
    link_id,
    next_timestamp,
    sign_packet,
    signing_timestamp,
)

__all__ = ["HOST", "KERNEL_BYTES_PER_DATAGRAM", "MavlinkNode", "NodeCounters"]

logger = logging.getLogger(__name__)

#: Every socket is bound to the loopback interface.
HOST = "127.0.0.1"
#: Kernel memory one queued datagram of up to MAX_PACKET_LEN bytes is charged against SO_RCVBUF
#: (the skb's truesize): 832 bytes for up to ~200 bytes and 1,280 for 280 bytes, measured on
#: Linux 6.18; 1,536 leaves room for other kernels.
KERNEL_BYTES_PER_DATAGRAM = 1536
#: The smallest a queued datagram can be charged (bytes): bounds how many one receive queue holds.
_MIN_DATAGRAM_CHARGE = 512
_RECV_SIZE = MAX_PACKET_LEN + 1
#: The state message each kind of node sends (msg id): UAVs their state, leaders their set-point.
_STATE_MESSAGE = {"uav": mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, "leader": mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED}
_MAGIC = (0xFD, 0xFE)  # MAVLink 2 and 1 start bytes
_MARKER_V2 = 0xFD
_HEARTBEAT_ID = 0
_HEADER_LEN = 10  # MAVLink 2
_SIGNATURE_LEN = 13
_ZEROS = tuple(bytes(k) for k in range(256))  # the trailing zeros a truncated payload lost
_MAX_POSITION2 = MAX_POSITION_M * MAX_POSITION_M
_MAX_SPEED2 = MAX_SPEED_M_S * MAX_SPEED_M_S
#: Once the kernel's drop counter rose, a missing datagram is waited for this long at most (s).
_DROP_GRACE = 0.02
_LINUX = sys.platform.startswith("linux")
#: Linux socket options Python does not name: the drop counter as ancillary data, and sk_meminfo.
_SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40 if _LINUX else None)
_SO_MEMINFO = getattr(socket, "SO_MEMINFO", 55 if _LINUX else None)
_MEMINFO = struct.Struct("9I")  # sk_meminfo: ..., SK_MEMINFO_DROPS is the 9th (Linux >= 4.12)
_ANC_SIZE = socket.CMSG_SPACE(4)
_SOL_SOCKET = socket.SOL_SOCKET


@dataclass(slots=True)
class _OutLink:
    """Sending state of one outgoing link."""

    link_id: int
    seq: int = 0
    timestamp: int = -1
    """Last signing timestamp used (10 us units; -1: none yet)."""


class _Source(NamedTuple):
    """What the receive path needs of one allowed sender, looked up once per datagram by system
    id (NodeId's properties cost ~0.5 us per packet)."""

    node: NodeId
    component_id: int
    state_message: str
    """The state message it may send (LOCAL_POSITION_NED from UAVs, POSITION_TARGET_LOCAL_NED from leaders)."""
    messages: dict[int, MessageSpec]
    """msg id (< 256) -> spec of the messages it may send: HEARTBEAT and its state message."""
    stream: tuple[int, int, int]
    """Its signing stream at this receiver: (link id, system id, component id)."""


@dataclass(slots=True)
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
    arrived: Counter[int] = field(default_factory=Counter)
    """Per sender system id: datagrams read from that node's socket address (the network
    compares them with what it sent to count losses in the OS)."""


class MavlinkNode:
    """A MAVLink 2 endpoint on ``127.0.0.1:<OS-assigned port>``.

    Parameters
    ----------
    node:
        This node's identity (system/component ids from :class:`uavform.comms.messages.NodeId`).
    key:
        The run's 32-byte signing key, or None to neither sign nor verify.
    senders:
        The nodes allowed to send to this one (its in-neighbours, and its leader).
    known_system_ids:
        System ids of every node of the network (to tell ``not_neighbour`` from
        ``unknown_system``).
    max_ahead:
        s: how far a signing timestamp or a sampling time may lie ahead of the receiver's
        simulation time (the network: one publication period plus 0.5 ms).
    table:
        The neighbour table that accepted states go into, or None (states are then only counted).
    receive_buffer:
        Bytes of SO_RCVBUF to request (the OS may grant less, or, as Linux does, twice as much
        for its bookkeeping); :attr:`receive_buffer` is what it granted.
    """

    def __init__(
        self,
        node: NodeId,
        *,
        key: bytes | None,
        senders: Iterable[NodeId],
        known_system_ids: Iterable[int],
        max_ahead: float,
        receive_buffer: int,
        table: NeighbourTable | None = None,
    ) -> None:
        if not (math.isfinite(max_ahead) and max_ahead >= 0.0):
            raise ValueError(f"max_ahead must be finite and >= 0 s, got {max_ahead!r}")
        self.node = node
        self._key = key
        self._senders = {s.system_id: s for s in senders}
        self._sources: dict[int, _Source] = {}
        for sysid, s in self._senders.items():
            heartbeat, state = message_spec(_HEARTBEAT_ID), message_spec(_STATE_MESSAGE[s.kind])
            assert heartbeat is not None and state is not None  # both are in the common dialect
            self._sources[sysid] = _Source(s, s.component_id, state.name,
                                           {heartbeat.msg_id: heartbeat, state.msg_id: state},
                                           (link_id(node.system_id), sysid, s.component_id))
        # (system id, component id, msg id: 3 bytes) of what the senders may send -> (sender, spec).
        self._expected: dict[bytes, tuple[_Source, MessageSpec]] = {
            bytes((sysid, src.component_id)) + spec.msg_id.to_bytes(3, "little"): (src, spec)
            for sysid, src in self._sources.items() for spec in src.messages.values()
        }
        self._table = table
        # The fast path's frame shape: incompat flags and the bytes after the payload (CRC, signature).
        self._iflags = 1 if key is not None else 0
        self._trailer = 2 + (_SIGNATURE_LEN if key is not None else 0)
        self._known = frozenset(known_system_ids)
        self._max_ahead = float(max_ahead)
        self._verifier = (SignatureVerifier(key, link_id(node.system_id), max_ahead=max_ahead)
                          if key is not None else None)
        self._sysid, self._compid = node.system_id, node.component_id
        self._out: dict[int, _OutLink] = {}
        self._out_links: list[_OutLink] = []  # in the order they were added
        self._last_seq: dict[int, int] = {}
        self._network: Mapping[tuple[str, int], int] = {}
        self.counters = NodeCounters()
        self.missing = 0
        """Datagrams the last :meth:`receive` call expected that did not arrive."""
        for sysid in self._senders:
            self.counters.rejected[sysid] = Counter()
            self.counters.accepted_by_type[sysid] = Counter()
            self.counters.seq_gaps[sysid] = 0
            self.counters.seq_repeats[sysid] = 0
            self.counters.arrived[sysid] = 0
        self._rxq_ovfl = False
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(_SOL_SOCKET, socket.SO_RCVBUF, max(1, int(receive_buffer)))
            self.drop_counter: str = self._enable_drop_counter()
            """How the kernel's drop counter of the socket is read, or why it cannot be."""
            self._sock.bind((HOST, 0))
            self._sock.setblocking(False)
        except OSError:
            self._sock.close()
            raise
        self.sendto = self._sock.sendto
        self._recvfrom = self._sock.recvfrom  # bound once: receive() runs per node per step
        """``sendto(datagram, address)`` of this node's socket (what :meth:`send` calls)."""
        self.receive_buffer: int = self._sock.getsockopt(_SOL_SOCKET, socket.SO_RCVBUF)
        """Bytes of receive queue the OS granted (queued datagrams are charged their kernel size)."""
        self.capacity: int = max(1, self.receive_buffer // _MIN_DATAGRAM_CHARGE)
        """At most this many datagrams fit the receive queue at once."""
        self._drops_seen = 0
        meminfo = self._kernel_drops() is not None
        self._counts_drops = self._rxq_ovfl or meminfo
        if self._rxq_ovfl and not meminfo:
            self.drop_counter = "SO_RXQ_OVFL (SO_MEMINFO unavailable: drops seen with later datagrams only)"
        elif meminfo and not self._rxq_ovfl:
            self.drop_counter = f"SO_MEMINFO ({self.drop_counter})"
        self.address: tuple[str, int] = self._sock.getsockname()
        """(host, port) this node receives on; the port is chosen by the OS."""
        logger.debug("%s (sysid %d) bound to %s:%d, receive buffer %d bytes", node.label, node.system_id,
                     *self.address, self.receive_buffer)

    def _enable_drop_counter(self) -> str:
        """Ask for the kernel's drop counter with every datagram; how drops are read, or why not."""
        if _SO_RXQ_OVFL is None:
            return f"unavailable: SO_RXQ_OVFL is Linux-only (platform {sys.platform})"
        try:
            self._sock.setsockopt(_SOL_SOCKET, _SO_RXQ_OVFL, 1)
        except OSError as err:
            return f"unavailable: setsockopt(SO_RXQ_OVFL) failed: {err}"
        self._rxq_ovfl = True
        return "SO_RXQ_OVFL, SO_MEMINFO"

    def set_network(self, senders_by_address: Mapping[tuple[str, int], int]) -> None:
        """The network's own sockets: (host, port) -> system id of the node sending from it."""
        self._network = dict(senders_by_address)

    @property
    def socket_drops(self) -> int | None:
        """Datagrams the kernel refused for this socket so far (its receive queue was full),
        foreign ones included; None if the OS does not tell."""
        if not self._counts_drops:
            return None
        direct = self._kernel_drops()
        if direct is not None:
            self._drops_seen = max(self._drops_seen, direct)
        return self._drops_seen

    def _kernel_drops(self) -> int | None:
        """sk_drops through SO_MEMINFO (Linux >= 4.12), None if unavailable."""
        if _SO_MEMINFO is None or self._sock.fileno() < 0:
            return None
        try:
            raw = self._sock.getsockopt(_SOL_SOCKET, _SO_MEMINFO, _MEMINFO.size)
        except OSError:
            return None
        if len(raw) < _MEMINFO.size:
            return None
        return _MEMINFO.unpack(raw)[8]

    # ---------------------------------------------------------------- sending
    def add_link(self, receiver: NodeId) -> None:
        """Open the outgoing link to ``receiver``: seq 0, its own signing stream."""
        out = self._out[receiver.system_id] = _OutLink(link_id(receiver.system_id))
        self._out_links.append(out)

    def pack(self, payload: Payload, receiver_system_id: int, t: float) -> bytes:
        """Frame (and sign) ``payload`` for the link to ``receiver_system_id``, sampled at ``t`` (s)."""
        out = self._out[receiver_system_id]
        frame = frame_packet(payload, out.seq, self._sysid, self._compid, self._key is not None)
        out.seq = (out.seq + 1) & 0xFF
        if self._key is None:
            return frame
        out.timestamp = next_timestamp(out.timestamp, t)
        return sign_packet(frame, self._key, out.link_id, out.timestamp)

    def pack_all(self, payload: Payload, t: float) -> list[bytes]:
        """:meth:`pack` for every outgoing link, in the order they were added: the frame's common
        bytes and the signing timestamp of ``t`` (s) computed once (measured with 3 links:
        1.7 us per link against 2.25 us through :meth:`pack`)."""
        outs = self._out_links
        key = self._key
        frames = frame_packets(payload, [out.seq for out in outs], self._sysid, self._compid, key is not None)
        for out in outs:
            out.seq = (out.seq + 1) & 0xFF
        if key is None:
            return frames
        stamp = signing_timestamp(t)
        signed = []
        for out, frame in zip(outs, frames, strict=True):
            last = out.timestamp
            out.timestamp = timestamp = stamp if stamp > last else last + 1  # = next_timestamp(last, t)
            signed.append(sign_packet(frame, key, out.link_id, timestamp))
        return signed

    def send(self, datagram: bytes, address: tuple[str, int]) -> None:
        """Send one datagram from this node's socket."""
        self._sock.sendto(datagram, address)

    # -------------------------------------------------------------- receiving
    def receive(self, now: float, expected: int = 0, timeout: float = 1.0) -> int:
        """Read datagrams from the socket, check each, put the accepted states into the neighbour
        table (in arrival order) and return how many messages were accepted.

        ``now``: the receiver's simulation time (s). ``expected``: datagrams the network has
        just sent here. With ``expected > 0`` the call reads until that many came from the
        network's addresses, so that delivery never depends on OS timing; it gives up on the
        rest (:attr:`missing`) when the socket is empty and the kernel's drop counter rose
        (after at most 20 ms more), after ``timeout`` s of wall time otherwise, or after
        :attr:`capacity` datagrams more than expected (the queue is first in, first out, so by
        then everything sent before the call has been read). With ``expected == 0`` it drains
        the socket, at most :attr:`capacity` datagrams. Datagrams from addresses outside the
        network are processed (and counted as foreign) too; arrivals from the network's
        addresses are counted per sender (``counters.arrived``).
        """
        counters = self.counters
        accepted_before = counters.accepted
        process, network, arrived = self._process, self._network, counters.arrived
        missing = expected
        limit = expected + self.capacity
        reads = 0
        deadline: list[float] = []
        # Announced (genuine) traffic is read with recvfrom; a drain, which reads what nobody
        # announced (foreign traffic), with recvmsg and the kernel's drop counter (SO_RXQ_OVFL).
        draining = not expected and self._rxq_ovfl
        recvfrom = self._recvfrom
        while reads < limit:
            try:
                # One byte more than the largest packet: a longer datagram is cut, still oversized.
                if draining:
                    data, ancdata, _, addr = self._sock.recvmsg(_RECV_SIZE, _ANC_SIZE)
                    if ancdata:
                        self._note_drops(ancdata)
                else:
                    data, addr = recvfrom(_RECV_SIZE)
            except BlockingIOError:
                if missing > 0 and self._wait(deadline, timeout):
                    continue
                break
            except OSError as err:  # e.g. an ICMP error surfaced on the socket
                reads += 1
                logger.debug("%s: recv error %s", self.node.label, err)
                continue
            reads += 1
            sender = network.get(addr)
            if sender is None:
                counters.foreign_datagrams += 1
            else:
                arrived[sender] += 1
                missing -= 1
            process(data, now)
            if expected and missing <= 0:
                break
        if missing > 0:
            self.missing = missing
            logger.debug("%s: %d datagram(s) sent here did not arrive", self.node.label, missing)
        else:
            self.missing = 0
        return counters.accepted - accepted_before

    def _wait(self, deadline: list[float], timeout: float) -> bool:
        """The socket is empty but datagrams are missing: wait for more (True) or give up
        (False). ``deadline`` holds the wall-clock deadline of the call once set."""
        wall = time.monotonic()
        if not deadline:
            deadline.append(wall + timeout)
        drops = self._kernel_drops()
        if drops is not None and drops > self._drops_seen:  # the kernel dropped some: lost
            self._drops_seen = drops
            deadline[0] = min(deadline[0], wall + _DROP_GRACE)
        if wall >= deadline[0]:
            return False
        select.select([self._sock], [], [], deadline[0] - wall)
        return True

    def _note_drops(self, ancdata: list[tuple[int, int, bytes]]) -> None:
        """The kernel's drop counter from SO_RXQ_OVFL ancillary data (sent only once nonzero)."""
        for level, kind, value in ancdata:
            if level == _SOL_SOCKET and kind == _SO_RXQ_OVFL and len(value) >= 4:
                self._drops_seen = max(self._drops_seen, int.from_bytes(value[:4], sys.byteorder))

    def _process(self, data: bytes, now: float) -> None:
        """Check one datagram; accept it (:meth:`_book`) or count why not.

        One pass for a packet shaped as this network's own: MAVLink 2 with the flags this node
        expects, from an allowed sender, its HEARTBEAT or state message, of exact length, with a
        valid CRC, signature and timestamps and plausible content: accepted without building a
        Frame. Anything else (hostile, foreign, damaged, MAVLink 1, ...) goes to :meth:`_classify`,
        the full check in the documented order, which alone decides the reason a datagram is
        refused. This path refuses nothing itself and accepts only what :meth:`_classify` would
        accept, with the same effects (tests/comms/test_comms_receive.py checks both on the
        same datagrams). Measured per genuine signed state, table update included: 3.8 us against 5.5 us
        through :func:`uavform.comms.messages.parse_datagram`, its Frame and a returned record.
        """
        self.counters.datagrams += 1
        n = len(data)
        if n < _HEADER_LEN + 2 or data[0] != _MARKER_V2 or data[2] != self._iflags:
            return self._classify(data, now)
        expected = self._expected.get(data[5:10])  # system, component and message ids at once
        if expected is None:
            return self._classify(data, now)
        source, spec = expected
        mlen = data[1]
        end = _HEADER_LEN + mlen
        if (n != end + self._trailer or mlen > spec.size
                or crc16(data[1:end] + spec.crc_extra) != data[end] | data[end + 1] << 8):
            return self._classify(data, now)
        verifier = self._verifier
        if verifier is not None:
            timestamp = verifier.fresh_timestamp(data, source.stream, now)
            if timestamp < 0:
                return self._classify(data, now)
        if spec.msg_id == _HEARTBEAT_ID:
            sample = None
        else:
            try:
                sample = state_from_values(spec.msg_id, spec.unpack(data[_HEADER_LEN:end] + _ZEROS[spec.size - mlen]))
            except PacketError:
                return self._classify(data, now)
            (x, y, z), (vx, vy, vz) = sample[1], sample[2]
            if not (x * x + y * y + z * z <= _MAX_POSITION2 and vx * vx + vy * vy + vz * vz <= _MAX_SPEED2
                    and sample[0] <= now + self._max_ahead):  # as _content_problem; NaN compares false
                return self._classify(data, now)
        if verifier is not None:
            verifier.commit(source.stream, timestamp)
        self._book(source, data[4], spec.name, sample)

    def _classify(self, data: bytes, now: float) -> None:
        """The full receive check of the module docstring: count the first failure, or accept."""
        c = self.counters
        if not data or data[0] not in _MAGIC and len(data) <= MAX_PACKET_LEN:  # garbage: no parsing
            c.bad[BadPacket.MALFORMED.value if data else BadPacket.TRUNCATED.value] += 1
            return
        try:
            frame = parse_datagram(data)
        except PacketError as err:
            c.bad[err.reason.value] += 1
            logger.debug("%s: dropped a datagram: %s", self.node.label, err.reason.value)
            return
        sysid, compid = frame.system_id, frame.component_id
        source = self._sources.get(sysid)
        if source is None or compid != source.component_id:
            reason = BadPacket.NOT_NEIGHBOUR if sysid in self._known and source is None else BadPacket.UNKNOWN_SYSTEM
            c.bad[reason.value] += 1
            logger.debug("%s: dropped a packet from %d/%d: %s", self.node.label, sysid, compid, reason.value)
            return
        sender = source.node
        verifier = self._verifier
        if verifier is not None:
            rejection = verifier.verify(data, frame.signed, sysid, compid, now)
            if rejection is not None:
                c.rejected[sysid][rejection.value] += 1
                logger.debug("%s: rejected a packet claiming %s: %s", self.node.label, sender.label,
                             rejection.value)
                return
        name = frame.name
        if name == "HEARTBEAT":
            sample = None
        elif name == source.state_message:
            try:
                sample = state_from_frame(frame)
            except PacketError as err:
                c.bad[err.reason.value] += 1
                return
            problem = self._content_problem(sample, now)
            if problem is not None:
                c.rejected[sysid][problem.value] += 1
                logger.debug("%s: rejected a state claiming %s: %s", self.node.label, sender.label, problem.value)
                return
        else:
            c.bad[BadPacket.UNEXPECTED_MESSAGE.value] += 1
            return
        if verifier is not None:
            verifier.record(data, sysid, compid)
        self._book(source, frame.seq, name, sample)

    def _book(self, source: _Source, seq: int, name: str, sample: StateSample | None) -> None:
        """Book a packet that passed every check (its signing timestamp already recorded): its
        seq, the counters, and its state (if any) into the neighbour table."""
        c = self.counters
        sysid = source.stream[1]
        last_seq = self._last_seq
        last = last_seq.get(sysid)
        if last is not None:
            if seq == last:
                c.seq_repeats[sysid] += 1
            elif seq != (last + 1) & 0xFF:
                c.seq_gaps[sysid] += (seq - last - 1) & 0xFF
        last_seq[sysid] = seq
        c.accepted += 1
        c.accepted_by_type[sysid][name] += 1
        if sample is not None and self._table is not None:
            self._table.update(source.node, sample)

    def _content_problem(self, sample: StateSample, now: float) -> Rejection | None:
        """Content no receiver can trust, signed or not: non-finite, absurd, from the future (None: fine)."""
        x, y, z = sample.position_enu
        vx, vy, vz = sample.velocity_enu
        if (x * x + y * y + z * z <= _MAX_POSITION2 and vx * vx + vy * vy + vz * vz <= _MAX_SPEED2
                and sample.sampling_time <= now + self._max_ahead):  # NaN compares false
            return None
        return self._implausible(sample, now)

    def _implausible(self, sample: StateSample, now: float) -> Rejection:
        """Why a state failed the content check of :meth:`_process`."""
        p2 = sum(c * c for c in sample.position_enu)
        v2 = sum(c * c for c in sample.velocity_enu)
        if not (math.isfinite(p2) and math.isfinite(v2)):
            return Rejection.NON_FINITE
        if p2 > _MAX_POSITION2 or v2 > _MAX_SPEED2:
            return Rejection.IMPLAUSIBLE
        return Rejection.FUTURE_SAMPLE

    def fileno(self) -> int:
        """The socket's file descriptor (so that nodes can be passed to ``select``)."""
        return self._sock.fileno()

    def close(self) -> None:
        """Close the socket (idempotent); :attr:`socket_drops` keeps its last value."""
        if self._sock.fileno() >= 0:
            _ = self.socket_drops
        self._sock.close()
