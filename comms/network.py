"""The formation's MAVLink network: nodes, links routed from the graph, emulation, delivery.

Lockstep use by the co-simulation master, at every step ``t`` (s, simulation time)::

    with CommsNetwork(graph, leader_of, seed=seed) as net:
        for t in steps:
            for i in uavs:    net.publish_uav_state(t, i, p_enu[i], v_enu[i])
            for k in leaders: net.publish_leader_state(t, k, p_vl[k], v_vl[k])
            net.deliver(t)
            for i in uavs:    neighbours = net.view(i, t)   # what controller i may use
        records = net.records()

Construction: the configuration (graph, leaders, impairments, outages, rates, signing, stale
policy) is first worked out and validated as a value, a :class:`uavform.comms.plan.NetworkPlan`
(routes, nodes, each link's resolved impairment, each receiver's senders); the network is the
runtime of a plan: sockets, link emulators seeded by ``seed``, the delivery queue, neighbour
tables, tlogs, counters. ``CommsNetwork(graph, leader_of, ...)`` builds the plan itself;
:meth:`CommsNetwork.from_plan` runs a given one (:attr:`CommsNetwork.plan` is the plan).

Routing (:func:`uavform.comms.plan.routes`): UAV ``j``'s state goes to every UAV ``i`` with an
edge ``i <- j`` of the :class:`uavform.controller.graph.CommGraph`; virtual leader ``k``'s state
goes only to the UAVs ``i`` with ``leader_of[i] == k`` (theta_i = 1). Nothing else is ever
sent, and a receiver accepts only from its own senders, so a view holds only in-neighbours
(and the UAV's leader).

Publishing: the master may call ``publish_*`` every step; a state sample is taken when one is
due at ``rate_hz`` (sample k is due at ``k / rate_hz``), a HEARTBEAT when one is due at
``heartbeat_hz``. Each message is packed and signed once per outgoing link, then its fate is
decided by the link's emulator (:mod:`uavform.comms.emulation`) in simulation time; delivered copies
wait in a time-ordered queue ``(delivery_time, seq, ...)``. ``deliver(t)`` sends every datagram
due by ``t`` through the OS's UDP stack (loopback) from the sender's socket to the receiver's,
then drains the receivers' sockets and updates their neighbour tables. A datagram due at
``t_d`` is therefore usable from the first ``deliver(t)`` with ``t >= t_d``.

Losses in the OS: on loopback every datagram ``deliver`` sends arrives within that call, so
whatever does not is counted per link (``lost_by_os``, e.g. a receive queue filled by a local
flood) and logged as a warning: such a run's results are not the scenario's. Each ``deliver``
first reads whatever is waiting (a bounded amount per socket), so that foreign datagrams queued
since the last step do not take the room of genuine ones; receive buffers are sized for the
traffic (:func:`receive_buffer_bytes`).

Signing key: a fresh random key per network (:func:`uavform.comms.signing.new_key`) unless ``key`` is
given; only its sha256 fingerprint is ever recorded.

Impairment of link ``sender -> receiver``: ``link_impairments[(sender, receiver)]`` if given,
else ``sender_impairments[sender]``, else ``impairment``
(:func:`uavform.comms.plan.impairment_of`, applied once, by the plan). Each link draws from its own stream
``link_rng(seed, sender_system_id, receiver_system_id)``. ``node_outages[node]``: a node that is
down at ``t`` neither publishes nor receives (datagrams due while it is down are dropped).

Nodes are :class:`uavform.comms.messages.NodeId`; wherever a node is expected, a plain int means a UAV.
"""

from __future__ import annotations

import heapq
import logging
import math
import os
import selectors
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import TracebackType

from numpy.typing import ArrayLike

from uavform.comms.emulation import (
    LinkEmulator,
    LinkImpairment,
    Outage,
    Verdict,
    link_rng,
    node_down,
)
from uavform.comms.messages import (
    BadPacket,
    NodeId,
    Payload,
    heartbeat_message,
    leader_state_payload,
    payload_of,
    uav_state_payload,
)
from uavform.comms.neighbours import (
    DEFAULT_STALE_POLICY,
    DEFAULT_STALE_TIMEOUT,
    NeighbourState,
    NeighbourTable,
    ReceivedStates,
)
from uavform.comms.node import KERNEL_BYTES_PER_DATAGRAM, MavlinkNode
from uavform.comms.plan import (
    DEFAULT_HEARTBEAT_HZ,
    DEFAULT_RATE_HZ,
    DEFAULT_SIGNING,
    NetworkPlan,
    NodeLike,
    as_node,
)
from uavform.comms.records import (
    MESSAGE_TYPES,
    CommsRecords,
    LinkRecord,
    NodeRecord,
    latency_stats,
)
from uavform.comms.signing import Rejection, key_fingerprint, link_id, new_key
from uavform.comms.tlog import TlogWriter, receiver_tlogs
from uavform.controller.graph import CommGraph

# The defaults and NodeLike are uavform.comms.plan's, named here too (the constructor's defaults).
__all__ = ["DEFAULT_HEARTBEAT_HZ", "DEFAULT_RATE_HZ", "DEFAULT_SIGNING", "CommsNetwork", "NodeLike",
           "receive_buffer_bytes"]

logger = logging.getLogger(__name__)

_TIME_TOL = 1e-9  # s: "due by t" and time monotonicity tolerance
_DUE_TOL = 1e-6  # samples: sample k is due when t * rate >= k - 1e-6
_DRAIN_EVERY = 64  # datagrams queued to one receiver before its socket is drained mid-delivery
#: Margin on a receiver's expected burst of genuine datagrams (master steps longer than the
#: publication period, jitter bunching several samples into one deliver call).
RECEIVE_MARGIN = 4
#: Receive buffer requested at least (bytes), so that foreign bursts between two reads find room.
MIN_RECEIVE_BUFFER = 1 << 20
#: s: quantisation of time_boot_ms (rounded to the nearest ms) added to the sampling-time check.
_MS_QUANTUM = 0.0005
_LOSS_WARNINGS = 5  # deliver calls with OS losses that are logged one by one


def receive_buffer_bytes(n_senders: int, rate_hz: float, heartbeat_hz: float, duplicates: bool) -> int:
    """Kernel bytes of receive queue one node needs for its genuine traffic, margin included.

    Per publication period (1 / ``rate_hz`` s) each of its ``n_senders`` sends one state and at
    most ``ceil(heartbeat_hz / rate_hz)`` HEARTBEATs (each twice with ``duplicates``); the
    network reads the socket in every ``deliver`` call, and mid-delivery after every 64
    datagrams. Needed: :data:`RECEIVE_MARGIN` times that burst (at most 64 datagrams), each
    charged :data:`uavform.comms.node.KERNEL_BYTES_PER_DATAGRAM` by the kernel.
    """
    per_period = max(1, n_senders) * (1 + math.ceil(heartbeat_hz / rate_hz)) * (2 if duplicates else 1)
    return RECEIVE_MARGIN * min(_DRAIN_EVERY, per_period) * KERNEL_BYTES_PER_DATAGRAM


def _check_run(seed: int, receive_buffer: int | None) -> None:
    """ValueError unless ``seed`` is an int >= 0 and ``receive_buffer`` None or an int >= 1 (bytes)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    if receive_buffer is not None and (isinstance(receive_buffer, bool) or not isinstance(receive_buffer, int)
                                       or receive_buffer < 1):
        raise ValueError(f"receive_buffer must be an int >= 1 (bytes), got {receive_buffer!r}")


@dataclass(eq=False, slots=True)
class _Link:
    """One directed link and its sender-side counts (receive-side counts live in the node)."""

    sender: NodeId
    receiver: NodeId
    emulator: LinkEmulator
    sender_mav: MavlinkNode
    receiver_mav: MavlinkNode
    receiver_outages: tuple[Outage, ...]
    ideal: bool
    """The impairment is ideal: the emulator is bypassed (nothing to draw)."""
    sender_sid: int = 0
    """The sender's system id (as the receiver counts arrivals)."""
    lost_by_os: int = 0
    """Datagrams sent that did not arrive in the deliver call that sent them."""
    sent: int = 0
    delivered: int = 0
    dropped_receiver_down: int = 0
    sent_by_type: dict[str, int] = field(default_factory=lambda: dict.fromkeys(MESSAGE_TYPES, 0))
    delivered_by_type: dict[str, int] = field(default_factory=lambda: dict.fromkeys(MESSAGE_TYPES, 0))
    latencies: Counter[float] = field(default_factory=Counter)  # latency (s) -> count: bounded memory
    """s: delivery minus sampling time of each delivered packet's first copy."""
    tlog: TlogWriter | None = None
    """The receiver's .tlog, if any."""
    sendto: Callable[[bytes, tuple[str, int]], int] = field(init=False)
    """The sender's socket's ``sendto``, bound once (a method call less per datagram)."""
    address: tuple[str, int] = field(init=False)
    """The receiver's (host, port)."""

    def __post_init__(self) -> None:
        self.sendto = self.sender_mav.sendto
        self.address = self.receiver_mav.address


#: Per kind of node, its state message: name, and the function that packs its payload.
_STATE_MESSAGES: dict[str, tuple[str, Callable[[float, ArrayLike, ArrayLike], Payload]]] = {
    "uav": ("LOCAL_POSITION_NED", uav_state_payload),
    "leader": ("POSITION_TARGET_LOCAL_NED", leader_state_payload),
}


@dataclass(eq=False, slots=True)
class _Sender:
    """Publication state of one node: its out-links, next due indices, last publish time."""

    node: NodeId
    mav: MavlinkNode
    outages: tuple[Outage, ...]
    links: list[_Link] = field(default_factory=list)
    heartbeat: Payload = field(init=False)
    """Its HEARTBEAT's payload (constant: packed once)."""
    state_message: str = field(init=False)
    """The name of its state message (a UAV's state, a leader's set-point)."""
    state_payload: Callable[[float, ArrayLike, ArrayLike], Payload] = field(init=False)
    """Packs its state message's payload: (sampling time s, position m, velocity m/s), ENU."""
    next_sample: int = 0
    next_heartbeat: int = 0
    last_t: float = -math.inf

    def __post_init__(self) -> None:
        self.heartbeat = payload_of(heartbeat_message(self.node))
        self.state_message, self.state_payload = _STATE_MESSAGES[self.node.kind]


class CommsNetwork:
    """MAVLink 2 nodes for the UAVs and virtual leaders, with per-link emulation.

    Parameters
    ----------
    graph:
        The communication graph, validated by :class:`uavform.controller.graph.CommGraph`: UAVs
        1..N (UAV i has system id i; with the leaders, at most 254 ids:
        :func:`uavform.comms.messages.check_system_ids`, else
        :class:`uavform.comms.messages.SystemIdError`), and its edges ``receiver <- sender``:
        ``receiver`` receives ``sender``'s state.
    leader_of:
        ``uav -> leader number`` for leader-informed UAVs (theta_i = 1 in ``graph``); leader k
        has system id 255 - k. A leader-informed UAV left out receives no leader; None: no
        leader nodes at all.
    seed:
        Seeds every link's random stream (never the signing key).
    impairment, link_impairments, sender_impairments:
        Default link impairment, overrides per ``(sender, receiver)`` and per sender.
    node_outages:
        Per node, time windows (s) during which it neither publishes nor receives.
    rate_hz, heartbeat_hz:
        State publication rate and HEARTBEAT rate (Hz, simulation time).
    signing:
        MAVLink 2 signing on every link (default) and rejection of unauthenticated packets.
    key:
        The 32-byte secret key; default: a fresh random one (:func:`uavform.comms.signing.new_key`),
        held in memory only. Give one only for byte-identical ``.tlog`` files: whoever knows it
        can sign packets.
    tlog_dir:
        A directory (created if absent) for one .tlog per receiving node,
        ``<tlog_dir>/<label>.tlog`` (``uav3.tlog``, ``leader1.tlog`` if a leader received
        anything): every datagram that crossed a socket to that node, in delivery order
        (:mod:`uavform.comms.tlog`); or None for no logs.
    stale_policy, stale_timeout:
        ``"hold"`` or ``"drop"`` (after ``stale_timeout`` s), see :mod:`uavform.comms.neighbours`.
    trace:
        Keep :attr:`events`, one tuple per packet fate (for tests and debugging).
    receive_buffer:
        Bytes of SO_RCVBUF to request per socket; default: :func:`receive_buffer_bytes` of the
        node's traffic, at least :data:`MIN_RECEIVE_BUFFER`. A warning is logged when the OS
        grants less than the traffic needs.

    Everything but ``seed``, ``key``, ``tlog_dir``, ``trace`` and ``receive_buffer`` goes into
    the network's :class:`uavform.comms.plan.NetworkPlan` (:meth:`from_plan` takes one).
    """

    def __init__(
        self,
        graph: CommGraph,
        leader_of: Mapping[int, int] | None = None,
        *,
        seed: int,
        impairment: LinkImpairment | None = None,
        link_impairments: Mapping[tuple[NodeLike, NodeLike], LinkImpairment] | None = None,
        sender_impairments: Mapping[NodeLike, LinkImpairment] | None = None,
        node_outages: Mapping[NodeLike, Sequence[Outage]] | None = None,
        rate_hz: float = DEFAULT_RATE_HZ,
        heartbeat_hz: float = DEFAULT_HEARTBEAT_HZ,
        signing: bool = DEFAULT_SIGNING,
        key: bytes | None = None,
        tlog_dir: str | os.PathLike[str] | None = None,
        stale_policy: str = DEFAULT_STALE_POLICY,
        stale_timeout: float = DEFAULT_STALE_TIMEOUT,
        trace: bool = False,
        receive_buffer: int | None = None,
    ) -> None:
        _check_run(seed, receive_buffer)
        plan = NetworkPlan.build(
            graph, leader_of, impairment=impairment, link_impairments=link_impairments,
            sender_impairments=sender_impairments, node_outages=node_outages, rate_hz=rate_hz,
            heartbeat_hz=heartbeat_hz, signing=signing, stale_policy=stale_policy, stale_timeout=stale_timeout,
        )
        self._open(plan, seed, key, tlog_dir, trace, receive_buffer)

    @classmethod
    def from_plan(
        cls,
        plan: NetworkPlan,
        *,
        seed: int,
        key: bytes | None = None,
        tlog_dir: str | os.PathLike[str] | None = None,
        trace: bool = False,
        receive_buffer: int | None = None,
    ) -> CommsNetwork:
        """The network that runs ``plan`` (:meth:`uavform.comms.plan.NetworkPlan.build`); the
        other arguments are the constructor's."""
        _check_run(seed, receive_buffer)
        net = cls.__new__(cls)
        net._open(plan, seed, key, tlog_dir, trace, receive_buffer)
        return net

    def _open(self, plan: NetworkPlan, seed: int, key: bytes | None, tlog_dir: str | os.PathLike[str] | None,
              trace: bool, receive_buffer: int | None) -> None:
        """Set up the runtime of ``plan``: the key, then sockets, links and tlogs (all closed
        again if one fails), then the empty delivery queue."""
        self.plan: NetworkPlan = plan
        """What the network was built from: nodes, links and their impairments, settings."""
        self.seed = seed
        self.rate_hz = plan.rate_hz
        self.heartbeat_hz = plan.heartbeat_hz
        self.signing = plan.signing
        self._key = (key if key is not None else new_key()) if plan.signing else None
        self.key_fingerprint: str | None = key_fingerprint(self._key) if self._key is not None else None
        """sha256 (hex) of the signing key; None without signing."""
        self.max_ahead: float = 1.0 / self.rate_hz + _MS_QUANTUM
        """s: a packet whose sampling time (time_boot_ms) or signing timestamp is further ahead of
        the receiver's simulation time is refused: one publication period, plus the 0.5 ms
        quantisation of time_boot_ms. Nothing genuine is ever ahead."""
        self.uavs: tuple[NodeId, ...] = plan.uavs
        self.leaders: tuple[NodeId, ...] = plan.leaders
        self.nodes: tuple[NodeId, ...] = plan.nodes
        self._mav: dict[NodeId, MavlinkNode] = {}
        self._tables: dict[NodeId, NeighbourTable] = {}
        self._tlogs: dict[MavlinkNode, TlogWriter] = {}  # per receiving node
        self._closed = True  # until construction succeeds
        try:
            self._open_nodes(receive_buffer)
            self._open_links(seed)
            self._connect()
            if tlog_dir is not None:
                self._open_tlogs(tlog_dir)
        except BaseException:
            self.close()
            raise
        self._closed = False
        self._start_queue(trace)
        logger.info(
            "comms network: %d UAVs, %d leaders, %d links, %.0f Hz, signing %s, seed %d",
            len(self.uavs), len(self.leaders), len(self._links), self.rate_hz,
            "on" if self.signing else "off", seed,
        )

    def _open_nodes(self, receive_buffer: int | None) -> None:
        """One MAVLink node (socket) per node and a neighbour table per UAV; receive buffers
        (bytes) sized for each node's traffic unless ``receive_buffer`` is given."""
        plan = self.plan
        known = [n.system_id for n in self.nodes]
        duplicated = {lk.receiver for lk in plan.links if lk.impairment.duplicate > 0}  # receive duplicates
        for n in self.nodes:
            senders = plan.senders[n]
            needed = receive_buffer_bytes(len(senders), self.rate_hz, self.heartbeat_hz, n in duplicated)
            if n.kind == "uav":
                self._tables[n] = NeighbourTable(plan.stale_policy, plan.stale_timeout)
            mav = MavlinkNode(n, key=self._key, senders=senders, known_system_ids=known,
                              max_ahead=self.max_ahead,
                              receive_buffer=receive_buffer or max(needed, MIN_RECEIVE_BUFFER),
                              table=self._tables.get(n))
            self._mav[n] = mav
            if senders and mav.receive_buffer < needed:
                logger.warning("%s: the OS granted %d bytes of receive buffer, less than the %d bytes its "
                               "traffic needs (raise net.core.rmem_max); genuine datagrams may be lost by the "
                               "OS (counted as lost_by_os)", n.label, mav.receive_buffer, needed)

    def _open_links(self, seed: int) -> None:
        """Each planned link with its emulator (its own stream of ``seed``), in link order, and
        every node's publication state."""
        plan = self.plan
        self._links: list[_Link] = []
        self._senders: dict[NodeId, _Sender] = {n: _Sender(n, self._mav[n], plan.outages[n]) for n in self.nodes}
        for planned in plan.links:
            s, r, imp = planned.sender, planned.receiver, planned.impairment
            emulator = LinkEmulator(imp, link_rng(seed, s.system_id, r.system_id))
            link = _Link(s, r, emulator, self._mav[s], self._mav[r],
                         plan.outages[r], imp.ideal and imp.reorder == 0.0, s.system_id)
            self._links.append(link)
            self._senders[s].links.append(link)
            self._mav[s].add_link(r)
        self._in_links: dict[NodeId, list[_Link]] = {n: [lk for lk in self._links if lk.receiver == n]
                                                     for n in self.nodes}
        self._by_uav = {n.number: self._senders[n] for n in self.uavs}
        self._by_leader = {n.number: self._senders[n] for n in self.leaders}

    def _connect(self) -> None:
        """Tell every node the network's addresses, and watch every socket for reading."""
        by_address = {m.address: m.node.system_id for m in self._mav.values()}
        for m in self._mav.values():
            m.set_network(by_address)
        self._selector = selectors.DefaultSelector()
        for m in self._mav.values():
            self._selector.register(m, selectors.EVENT_READ, m)

    def _open_tlogs(self, tlog_dir: str | os.PathLike[str]) -> None:
        """One .tlog in ``tlog_dir`` per node with in-links, written by each of its links."""
        self._tlogs = receiver_tlogs(tlog_dir, {self._mav[n]: n.label for n in self.nodes if self._in_links[n]})
        for link in self._links:
            link.tlog = self._tlogs[link.receiver_mav]

    def _start_queue(self, trace: bool) -> None:
        """The empty delivery queue and the counters (``trace``: keep :attr:`events`)."""
        # (delivery time s, queue seq, link, message name, datagram, first copy?, sampling time s),
        # delivered in (time, queue seq) order: a heap, and for ideal links (delivered at their
        # send time, which rarely goes down) a FIFO in that order, merged by deliver().
        self._queue: list[tuple[float, int, _Link, str, bytes, bool, float]] = []
        self._fifo: list[tuple[float, int, _Link, str, bytes, bool, float]] = []
        self._qseq = 0
        self._last_deliver = -math.inf
        self.events: list[tuple[str, float, str, str, str]] = []
        """With ``trace``: (event, t, sender, receiver, message) for every packet fate, event in
        ``sent``, ``lost_bernoulli``, ``lost_burst``, ``lost_outage``, ``receiver_down``,
        ``delivered``; t is the send or the (emulated) delivery time."""
        self._trace = trace
        self._lost_by_os = 0  # datagrams sent that did not arrive in their deliver call, so far
        self._loss_warnings = 0

    # ------------------------------------------------------------------ queries
    @property
    def links(self) -> tuple[tuple[NodeId, NodeId], ...]:
        """Every directed link as (sender, receiver), in link order."""
        return tuple((lk.sender, lk.receiver) for lk in self._links)

    def senders_of(self, receiver: NodeLike) -> tuple[NodeId, ...]:
        """The nodes whose states ``receiver`` is sent (in-neighbours, then its leader)."""
        return self.plan.senders.get(as_node(receiver), ())

    def address(self, node: NodeLike) -> tuple[str, int]:
        """(host, port) on which ``node`` receives (127.0.0.1, OS-assigned port)."""
        return self._mav[as_node(node)].address

    @property
    def pending(self) -> int:
        """Datagrams queued for a future delivery."""
        return len(self._queue) + len(self._fifo)

    # --------------------------------------------------------------- publishing
    def publish_uav_state(self, t: float, uav: int, position_enu: ArrayLike, velocity_enu: ArrayLike) -> bool:
        """Offer UAV ``uav``'s state at sim time ``t`` (s): position (m), velocity (m/s), ENU.

        Sent (as LOCAL_POSITION_NED) only when a sample is due; returns True if it was.
        """
        return self._publish(self._by_uav, "UAV", uav, t, position_enu, velocity_enu)

    def publish_leader_state(self, t: float, leader: int, position_enu: ArrayLike, velocity_enu: ArrayLike) -> bool:
        """Offer virtual leader ``leader``'s reference at sim time ``t`` (s), ENU (m, m/s).

        Sent (as POSITION_TARGET_LOCAL_NED) only when a sample is due; returns True if it was.
        """
        return self._publish(self._by_leader, "leader", leader, t, position_enu, velocity_enu)

    def _publish(self, senders: dict[int, _Sender], kind: str, number: int, t: float, position_enu: ArrayLike,
                 velocity_enu: ArrayLike) -> bool:
        """Offer node ``number`` of ``senders`` (``kind``: its name in errors) at sim time ``t``
        (s): its HEARTBEAT when one is due, its state (m, m/s, ENU) when a sample is due."""
        sender = senders.get(number)
        if sender is None:
            raise KeyError(f"{kind} {number!r} is not a node of this network")
        if not self._heartbeat_and_due(sender, t):
            return False
        if sender.links:
            self._send_all(sender, t, sender.state_message, sender.state_payload(t, position_enu, velocity_enu))
        return True

    def _heartbeat_and_due(self, sender: _Sender, t: float) -> bool:
        if self._closed:
            raise RuntimeError("the network is closed")
        if not (t >= 0.0 and t < math.inf):  # also rejects NaN
            raise ValueError(f"t must be finite and >= 0 s, got {t!r}")
        if t < sender.last_t - _TIME_TOL:
            raise ValueError(f"{sender.node.label}: time went backwards ({t} s after {sender.last_t} s)")
        sender.last_t = t
        if sender.outages and node_down(sender.outages, t):
            return False
        if t * self.heartbeat_hz + _DUE_TOL >= sender.next_heartbeat:
            sender.next_heartbeat = math.floor(t * self.heartbeat_hz + _DUE_TOL) + 1
            if sender.links:
                self._send_all(sender, t, "HEARTBEAT", sender.heartbeat)
        if t * self.rate_hz + _DUE_TOL >= sender.next_sample:
            sender.next_sample = math.floor(t * self.rate_hz + _DUE_TOL) + 1
            return True
        return False

    def _send_all(self, sender: _Sender, t: float, msg_type: str, payload: Payload) -> None:
        queue, fifo = self._queue, self._fifo
        trace = self._trace
        # The node's out-links were added in the order of sender.links (construction).
        for link, data in zip(sender.links, sender.mav.pack_all(payload, t), strict=True):
            link.sent += 1
            link.sent_by_type[msg_type] += 1
            if trace:
                self.events.append(("sent", t, link.sender.label, link.receiver.label, msg_type))
            if link.ideal:  # surely delivered once at t: no random draws needed
                self._qseq += 1
                item = (t, self._qseq, link, msg_type, data, True, t)
                if not fifo or t >= fifo[-1][0]:  # keeps the FIFO in (time, queue seq) order
                    fifo.append(item)
                else:
                    heapq.heappush(queue, item)
                continue
            tx = link.emulator.transmit(t)
            if tx.verdict is not Verdict.DELIVERED:
                if trace:
                    self.events.append((tx.verdict.value, t, link.sender.label, link.receiver.label, msg_type))
                continue
            first = True
            for t_arrival in tx.delivery_times:
                self._qseq += 1
                heapq.heappush(queue, (t_arrival, self._qseq, link, msg_type, data, first, t))
                first = False

    # ----------------------------------------------------------------- delivery
    def deliver(self, t: float) -> int:
        """Read what is waiting on the sockets, send every queued datagram due by sim time
        ``t`` (s), and read them.

        Returns the number of datagrams sent through the OS. Neighbour tables are up to date
        for ``view(uav, t)`` when it returns. Datagrams sent that did not arrive in this call
        are counted per link (``lost_by_os``) and logged as a warning.
        """
        if self._closed:
            raise RuntimeError("the network is closed")
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        if t < self._last_deliver - _TIME_TOL:
            raise ValueError(f"deliver: time went backwards ({t} s after {self._last_deliver} s)")
        self._last_deliver = t
        queue, fifo, trace = self._queue, self._fifo, self._trace
        lost_before = self._lost_by_os
        # First, whatever is readable (foreign traffic, or late datagrams) since the last call,
        # at most one receive queue's worth per socket: it must not take the room of the
        # genuine datagrams about to be sent. (Reading more, or right before each socket's
        # first send, measured no better against a flood: docs/comms.md.)
        for key, _ in self._selector.select(0):
            self._drain(key.data, t, 0)
        pending: dict[MavlinkNode, int] = {}  # datagrams sent since the receiver was last read
        sent = 0
        horizon = t + _TIME_TOL
        heappop = heapq.heappop
        n_fifo = len(fifo)
        taken = 0  # FIFO items taken
        try:
            while True:
                # The next item in (time, queue seq) order of the heap and the FIFO, if due.
                if taken < n_fifo and fifo[taken][0] <= horizon and not (queue and queue[0] < fifo[taken]):
                    item = fifo[taken]
                    taken += 1
                elif queue and queue[0][0] <= horizon:
                    item = heappop(queue)
                else:
                    break
                t_arrival, _, link, msg_type, data, first, t_sample = item
                if link.receiver_outages and node_down(link.receiver_outages, t_arrival):
                    link.dropped_receiver_down += 1
                    if trace:
                        self.events.append(("receiver_down", t_arrival, link.sender.label, link.receiver.label,
                                            msg_type))
                    continue
                link.sendto(data, link.address)
                sent += 1
                if link.tlog is not None:
                    link.tlog.write(t_arrival, data)
                link.delivered += 1
                link.delivered_by_type[msg_type] += 1
                if first:
                    link.latencies[t_arrival - t_sample] += 1
                if trace:
                    self.events.append(("delivered", t_arrival, link.sender.label, link.receiver.label, msg_type))
                receiver = link.receiver_mav
                count = pending.get(receiver, 0) + 1
                if count >= _DRAIN_EVERY:
                    self._drain(receiver, t, count)
                    count = 0
                pending[receiver] = count
        finally:
            del fifo[:taken]
        for receiver, expected in pending.items():
            if expected:  # self._drain(receiver, t, expected), written out: it runs per node per step
                receiver.receive(t, expected)
                if receiver.missing:
                    self._count_lost(receiver)
        if self._lost_by_os > lost_before:
            self._warn_lost(t, self._lost_by_os - lost_before)
        return sent

    def _drain(self, mav: MavlinkNode, t: float, expected: int) -> None:
        """Read ``mav``'s socket (its accepted states go into its neighbour table), then book
        what did not arrive."""
        mav.receive(t, expected)
        if mav.missing:
            self._count_lost(mav)

    def _count_lost(self, mav: MavlinkNode) -> None:
        """After a receive call that missed datagrams: book, per link into ``mav``, what was
        sent on it and has not arrived (nor been booked as lost before)."""
        arrived = mav.counters.arrived
        for link in self._in_links[mav.node]:
            outstanding = link.delivered - arrived[link.sender_sid] - link.lost_by_os
            if outstanding > 0:
                link.lost_by_os += outstanding
                self._lost_by_os += outstanding

    def _warn_lost(self, t: float, n: int) -> None:
        """Log genuine datagrams lost by the OS (the first few deliver calls, then only the total)."""
        self._loss_warnings += 1
        if self._loss_warnings <= _LOSS_WARNINGS:
            links = ", ".join(f"{r.sender} -> {r.receiver}: {r.lost_by_os}" for r in self._link_records()
                              if r.lost_by_os)
            logger.warning("t = %.3f s: %d genuine datagram(s) sent were lost by the OS (not by the emulated "
                           "links; e.g. a receive queue filled by a local flood); %d so far (%s): the results "
                           "are not the scenario's%s", t, n, self._lost_by_os, links,
                           "; further losses are counted, not logged" if self._loss_warnings == _LOSS_WARNINGS
                           else "")

    # --------------------------------------------------------------------- view
    def view(self, uav: NodeLike, t: float) -> dict[NodeId, NeighbourState]:
        """The neighbour states UAV ``uav``'s controller may use at sim time ``t`` (s).

        Keys are the senders (in-neighbour UAVs, and the UAV's leader when theta_i = 1); values
        ``(sampling_time s, position_enu m, velocity_enu m/s, age s)``, the stale policy applied.
        """
        node = as_node(uav)
        table = self._tables.get(node)
        if table is None:
            raise KeyError(f"{node.label} is not a UAV of this network")
        return table.view(t)

    def received_states(self, pairs: Sequence[tuple[NodeLike, NodeLike]]) -> ReceivedStates:
        """Arrays of the latest states received on the links ``pairs`` = (receiver UAV,
        sender), kept up to date from now on as states are accepted (see
        :class:`uavform.comms.neighbours.ReceivedStates`; the network's stale policy). Each
        pair must be a link of the network."""
        nodes = [(as_node(r), as_node(s)) for r, s in pairs]
        for r, s in nodes:
            if r not in self._tables or s not in set(self.senders_of(r)):
                raise ValueError(f"received_states: no link {s.label} -> {r.label}")
        any_table = self._tables[self.uavs[0]]  # every UAV's table has the network's stale policy
        store = ReceivedStates(nodes, any_table.policy, any_table.timeout)
        for k, (r, s) in enumerate(nodes):
            self._tables[r].attach(s, store, k)
        return store

    # ------------------------------------------------------------------ records
    def records(self) -> CommsRecords:
        """Per-link and per-node records so far (plain dataclasses; see :mod:`uavform.comms.records`)."""
        links = self._link_records()
        nodes: list[NodeRecord] = []
        for n in self.nodes:
            mav = self._mav[n]
            c = mav.counters
            rejected: Counter[str] = Counter()
            for counts in c.rejected.values():
                rejected.update(counts)
            labels = {s.system_id: s.label for s in self.senders_of(n)}
            table = self._tables.get(n)
            nodes.append(NodeRecord(
                node=n.label, system_id=n.system_id, component_id=n.component_id,
                packets_received=c.datagrams, foreign_datagrams=c.foreign_datagrams,
                accepted=c.accepted, bad_packets=sum(c.bad.values()),
                rejected_packets=sum(rejected.values()),
                bad={b.value: c.bad.get(b.value, 0) for b in BadPacket},
                rejected={r.value: rejected.get(r.value, 0) for r in Rejection},
                seq_gaps={labels[s]: g for s, g in c.seq_gaps.items()},
                seq_repeats={labels[s]: g for s, g in c.seq_repeats.items()},
                states_ignored_old=table.ignored_old if table is not None else 0,
                states_ignored_duplicate=table.ignored_duplicate if table is not None else 0,
                lost_by_os=sum(lk.lost_by_os for lk in self._in_links[n]),
                late_from_os=sum(max(0, c.arrived[lk.sender_sid] - (lk.delivered - lk.lost_by_os))
                                 for lk in self._in_links[n]),
                socket_drops=mav.socket_drops, receive_buffer=mav.receive_buffer,
            ))
        counter = sorted({m.drop_counter for m in self._mav.values()})
        return CommsRecords(self.seed, self.signing, self.key_fingerprint, self.rate_hz, links, nodes,
                            max_ahead=self.max_ahead, socket_drop_counter="; ".join(counter))

    def _link_records(self) -> list[LinkRecord]:
        links: list[LinkRecord] = []
        for link in self._links:
            c = link.emulator.counters
            rc = self._mav[link.receiver].counters
            sid = link.sender.system_id
            accepted = rc.accepted_by_type[sid]
            links.append(LinkRecord(
                sender=link.sender.label, receiver=link.receiver.label,
                sender_system_id=sid, receiver_system_id=link.receiver.system_id,
                link_id=link_id(link.receiver.system_id),
                sent=link.sent, dropped_bernoulli=c.lost_bernoulli, dropped_burst=c.lost_burst,
                dropped_outage=c.lost_outage, dropped_receiver_down=link.dropped_receiver_down,
                duplicated=c.duplicated, reordered=c.reordered, delivered=link.delivered,
                lost_by_os=link.lost_by_os, accepted=sum(accepted.values()), seq_gaps=rc.seq_gaps[sid],
                rejected={r.value: rc.rejected[sid].get(r.value, 0) for r in Rejection},
                sent_by_type=dict(link.sent_by_type), delivered_by_type=dict(link.delivered_by_type),
                accepted_by_type={k: accepted.get(k, 0) for k in MESSAGE_TYPES},
                latency=latency_stats(link.latencies), latencies=dict(link.latencies),
            ))
        return links

    # ------------------------------------------------------------------ closing
    def close(self) -> None:
        """Close every socket and the tlogs (idempotent); records stay readable. Logs a warning
        with the total when genuine datagrams were lost by the OS."""
        if not self._closed and getattr(self, "_lost_by_os", 0):
            logger.warning("%d genuine datagram(s) were lost by the OS during this network's run (lost_by_os "
                           "in comms.csv): the results are not the scenario's", self._lost_by_os)
        self._closed = True
        selector = getattr(self, "_selector", None)
        if selector is not None:
            selector.close()
        for m in self._mav.values():
            m.close()
        for tlog in self._tlogs.values():
            tlog.close()

    def __enter__(self) -> CommsNetwork:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
