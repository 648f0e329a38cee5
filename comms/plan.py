"""The network's plan: what :class:`uavform.comms.network.CommsNetwork` is built from, as a value.

A :class:`NetworkPlan` is everything about a network that follows from its configuration alone,
worked out and validated once, before any socket exists: the nodes (UAVs, then leaders), the
routes (:func:`routes`), each receiver's senders, each link's resolved impairment, each node's
outages, the rates, signing on or off, and the stale-neighbour policy. What it leaves to the
network is the run: the seed of the link streams, the signing key, the sockets, the ``.tlog``
files. Build one with :meth:`NetworkPlan.build`, run it with
:meth:`uavform.comms.network.CommsNetwork.from_plan`.

Routing: UAV ``j``'s state goes to every UAV ``i`` with an edge ``i <- j`` of the
:class:`uavform.controller.graph.CommGraph`; virtual leader ``k``'s state goes only to the UAVs
``i`` with ``leader_of[i] == k`` (theta_i = 1). Nothing else is ever sent.

Impairment of link ``sender -> receiver`` (:func:`impairment_of`, the one home of that rule):
the link's own override if given, else its sender's override, else the default. Overrides
that name no link or node of the routing are refused (``ValueError``).

Nodes are :class:`uavform.comms.messages.NodeId`; wherever a node is expected, a plain int
means a UAV (:data:`NodeLike`, :func:`as_node`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import TypeVar

from uavform.caches import LastResult
from uavform.comms.emulation import LinkImpairment, Outage
from uavform.comms.messages import NodeId, check_system_ids
from uavform.comms.neighbours import DEFAULT_STALE_POLICY, DEFAULT_STALE_TIMEOUT, check_stale
from uavform.controller.graph import CommGraph
from uavform.errors import KeyedError

__all__ = ["DEFAULT_HEARTBEAT_HZ", "DEFAULT_RATE_HZ", "DEFAULT_SIGNING", "Link", "NetworkPlan", "NodeLike",
           "PlannedLink", "as_node", "check_rates", "impairment_of", "routes"]

logger = logging.getLogger(__name__)

_T = TypeVar("_T")

#: A node, or an int for the UAV of that number.
NodeLike = NodeId | int
#: A directed link ``(sender, receiver)``.
Link = tuple[NodeId, NodeId]

#: Hz, state publication rate of every node where none is given (a network's, a scenario's).
DEFAULT_RATE_HZ = 100.0
#: Hz, HEARTBEAT rate of every node where none is given.
DEFAULT_HEARTBEAT_HZ = 1.0
#: MAVLink 2 signing on every link (and rejection of unsigned packets) where not turned off.
DEFAULT_SIGNING = True


def as_node(n: NodeLike) -> NodeId:
    """``n`` as a checked :class:`NodeId` (an int is the UAV of that number)."""
    if isinstance(n, NodeId):
        return NodeId.uav(n.number) if n.kind == "uav" else NodeId.leader(n.number)
    return NodeId.uav(n)


def _order(n: NodeId) -> tuple[int, int]:
    """UAVs by number, then leaders by number."""
    return (0 if n.kind == "uav" else 1, n.number)


def routes(graph: CommGraph, leader_of: Mapping[int, int] | None = None) -> tuple[Link, ...]:
    """Every directed link ``(sender, receiver)`` of the network, senders then receivers in
    node order (UAVs, then leaders): UAV j -> UAV i for each edge ``i <- j`` of ``graph``, and
    leader k -> UAV i for each ``leader_of[i] == k``."""
    links = {(NodeId.uav(e.sender), NodeId.uav(e.receiver)) for e in graph.edges}
    links |= {(NodeId.leader(k), NodeId.uav(i)) for i, k in (leader_of or {}).items()}
    return tuple(sorted(links, key=lambda r: (_order(r[0]), _order(r[1]))))


def impairment_of(
    link: Link,
    default: LinkImpairment,
    by_sender: Mapping[NodeId, LinkImpairment],
    by_link: Mapping[Link, LinkImpairment] | None = None,
) -> LinkImpairment:
    """The impairment of ``link`` = (sender, receiver): ``by_link[link]`` if given, else
    ``by_sender[sender]``, else ``default`` (link over sender over default).

    Without ``by_link``: what the link inherits, on which a (partial) override of the link
    itself applies, as a scenario's ``[[comms.links]]`` entries do.
    """
    if by_link is not None:
        own = by_link.get(link)
        if own is not None:
            return own
    return by_sender.get(link[0], default)


def check_rates(rate_hz: float, heartbeat_hz: float) -> None:
    """Raise :class:`uavform.errors.KeyedError` (keyed ``rate_hz`` or ``heartbeat_hz``) unless
    both rates (Hz) are finite and > 0."""
    for name, hz in (("rate_hz", rate_hz), ("heartbeat_hz", heartbeat_hz)):
        if not math.isfinite(hz):
            raise KeyedError("CommsNetwork", name, f"must be finite, got {hz!r}")
        if not hz > 0.0:
            raise KeyedError("CommsNetwork", name, f"must be > 0 Hz, got {hz!r}")


@dataclass(frozen=True)
class PlannedLink:
    """One directed link of the plan and its resolved impairment."""

    sender: NodeId
    receiver: NodeId
    impairment: LinkImpairment


@dataclass(frozen=True)
class NetworkPlan:
    """A network's nodes, links and settings, resolved and validated (:meth:`build`).

    The mappings are read-only; ``senders`` and ``outages`` have an entry for every node (empty
    tuples where there is none).
    """

    uavs: tuple[NodeId, ...]
    """UAVs 1..N, by system id."""
    leaders: tuple[NodeId, ...]
    """The leaders that send to some UAV, by number."""
    links: tuple[PlannedLink, ...]
    """Every directed link, in :func:`routes` order, with its impairment."""
    senders: Mapping[NodeId, tuple[NodeId, ...]]
    """Per node, the nodes it receives from, in link order (in-neighbours, then its leader)."""
    outages: Mapping[NodeId, tuple[Outage, ...]]
    """Per node, the windows (s) during which it neither publishes nor receives."""
    rate_hz: float = DEFAULT_RATE_HZ
    """Hz, state publication rate (simulation time)."""
    heartbeat_hz: float = DEFAULT_HEARTBEAT_HZ
    """Hz, HEARTBEAT rate (simulation time)."""
    signing: bool = DEFAULT_SIGNING
    """MAVLink 2 signing on every link, and rejection of unauthenticated packets."""
    stale_policy: str = DEFAULT_STALE_POLICY
    """``"hold"`` or ``"drop"``, see :mod:`uavform.comms.neighbours`."""
    stale_timeout: float = DEFAULT_STALE_TIMEOUT
    """s, age after which a neighbour is stale (policy ``"drop"``)."""

    @property
    def nodes(self) -> tuple[NodeId, ...]:
        """Every node: the UAVs, then the leaders."""
        return self.uavs + self.leaders

    @classmethod
    def build(
        cls,
        graph: CommGraph,
        leader_of: Mapping[int, int] | None = None,
        *,
        impairment: LinkImpairment | None = None,
        link_impairments: Mapping[tuple[NodeLike, NodeLike], LinkImpairment] | None = None,
        sender_impairments: Mapping[NodeLike, LinkImpairment] | None = None,
        node_outages: Mapping[NodeLike, Sequence[Outage]] | None = None,
        rate_hz: float = DEFAULT_RATE_HZ,
        heartbeat_hz: float = DEFAULT_HEARTBEAT_HZ,
        signing: bool = DEFAULT_SIGNING,
        stale_policy: str = DEFAULT_STALE_POLICY,
        stale_timeout: float = DEFAULT_STALE_TIMEOUT,
    ) -> NetworkPlan:
        """The plan of the network on ``graph`` (see :class:`uavform.comms.network.CommsNetwork`
        for every argument): routes, nodes, every link's impairment (:func:`impairment_of`).

        Raises TypeError for a graph that is not a CommGraph; ValueError for a ``leader_of`` UAV
        that is not leader-informed, too many system ids
        (:class:`uavform.comms.messages.SystemIdError`), an override of a link or node the
        routing does not have; :class:`uavform.errors.KeyedError` for bad rates or stale
        settings.
        """
        check_rates(rate_hz, heartbeat_hz)
        ordered = _checked_routes(graph, leader_of)
        uavs = tuple(sorted((NodeId.uav(i) for i in range(1, graph.n_uavs + 1)), key=lambda n: n.system_id))
        leaders = tuple(sorted({s for s, _ in ordered if s.kind == "leader"}, key=lambda n: n.number))
        check_system_ids(graph.n_uavs, max((k.number for k in leaders), default=0))
        nodes = uavs + leaders

        default = impairment if impairment is not None else LinkImpairment()
        by_link = {(as_node(s), as_node(r)): imp for (s, r), imp in (link_impairments or {}).items()}
        known = set(ordered)
        for s, r in by_link:
            if (s, r) not in known:
                raise ValueError(f"link_impairments: no link {s.label} -> {r.label}")
        by_sender = _by_node("sender_impairments", sender_impairments, nodes)
        outages = _by_node("node_outages", node_outages, nodes)
        check_stale(stale_policy, stale_timeout)
        senders: dict[NodeId, list[NodeId]] = {n: [] for n in nodes}
        for s, r in ordered:
            senders[r].append(s)
        plan = cls(
            uavs=uavs, leaders=leaders,
            links=tuple(PlannedLink(s, r, impairment_of((s, r), default, by_sender, by_link)) for s, r in ordered),
            senders=MappingProxyType({n: tuple(senders[n]) for n in nodes}),
            outages=MappingProxyType({n: tuple(outages.get(n, ())) for n in nodes}),
            rate_hz=float(rate_hz), heartbeat_hz=float(heartbeat_hz), signing=bool(signing),
            stale_policy=stale_policy, stale_timeout=stale_timeout,
        )
        logger.debug("network plan: %d UAVs, %d leaders, %d links", len(uavs), len(leaders), len(plan.links))
        return plan


def _checked_routes(graph: CommGraph, leader_of: Mapping[int, int] | None) -> tuple[Link, ...]:
    """:func:`routes`, once ``graph`` is a CommGraph and every ``leader_of`` UAV is leader-informed."""
    if not isinstance(graph, CommGraph):
        raise TypeError(f"graph must be a uavform.controller.graph.CommGraph, got {graph!r}")
    informed = graph.leader_informed
    for i in leader_of or {}:
        if i not in informed:
            raise ValueError(f"leader_of: UAV {i!r} is not leader-informed (theta = 1: UAVs "
                             f"{', '.join(map(str, informed))})")
    pairs = repr(sorted((leader_of or {}).items()))  # what routes() reads, with the graph (repr: exact types)
    return _LAST_ROUTES.get((graph, pairs), lambda: routes(graph, leader_of))


#: :func:`_checked_routes`' last routes (a sweep plans one network per point, on one graph).
_LAST_ROUTES: LastResult[tuple[Link, ...]] = LastResult()


def _by_node(name: str, values: Mapping[NodeLike, _T] | None, nodes: Sequence[NodeId]) -> dict[NodeId, _T]:
    """``values`` keyed by :class:`NodeId`; ValueError (``name: unknown node ...``) for a key
    that is not one of ``nodes``."""
    out: dict[NodeId, _T] = {}
    for n, value in (values or {}).items():
        node = as_node(n)
        if node not in nodes:
            raise ValueError(f"{name}: unknown node {node.label}")
        out[node] = value
    return out
