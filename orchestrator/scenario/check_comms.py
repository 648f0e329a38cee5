"""The rules of [comms]: rates, signing key, and the link impairments with their inheritance.

The routing and the inheritance (link over sender over default) are the network's own
(:mod:`uavform.comms.plan`); what is here is the scenario's keys and messages, and its partial
overrides: an entry replaces only the keys it gives of what its link or sender inherits."""

from __future__ import annotations

import dataclasses
import re
from typing import Any

from uavform.comms.emulation import GilbertElliott, LinkImpairment, Outage
from uavform.comms.messages import NodeId, SystemIdError, check_system_ids
from uavform.comms.neighbours import check_stale
from uavform.comms.plan import NetworkPlan, check_rates, impairment_of
from uavform.controller.graph import CommGraph
from uavform.controller.law import FormationPlan
from uavform.errors import KeyedError
from uavform.orchestrator.scenario.checker import Checker
from uavform.orchestrator.scenario.model import CommsSpec, leaders_of


#: The scenario keys of the network settings that comms.network and comms.neighbours check.
_SETTING_KEYS = {"rate_hz": "comms.rate", "heartbeat_hz": "comms.heartbeat_rate",
                 "policy": "comms.stale_policy", "timeout": "comms.stale_timeout"}


def check_comms_settings(c: Checker, raw: dict[str, Any], graph: CommGraph, formation: FormationPlan) -> bytes | None:
    """``[comms]``'s settings: the rates, the stale policy, the signing key (its bytes, None: a
    fresh key per run), and system ids for every UAV and leader."""
    try:  # the rules of the network and of its neighbour tables
        check_rates(raw["rate"], raw["heartbeat_rate"])
        check_stale(raw["stale_policy"], raw["stale_timeout"])
    except KeyedError as exc:
        raise c.keyed(exc, _SETTING_KEYS.__getitem__) from exc
    key: bytes | None = None
    if raw["key"] is not None:
        text = raw["key"]
        if re.fullmatch(r"[0-9A-Fa-f]{64}", text) is None:
            # The value is a secret (or nearly one): never echo it.
            raise c.fail("comms.key", f"expected 64 hex digits (a 32-byte key), got a "
                                      f"string of {len(text)} characters (not shown)")
        key = bytes.fromhex(text)

    n_uavs, n_leaders = graph.n_uavs, len(formation.leaders)
    try:  # UAVs 1..N and leaders 254 downward must not share a MAVLink system id
        check_system_ids(n_uavs, n_leaders)
    except SystemIdError as exc:
        raise c.fail("graph.uavs", str(exc)) from exc
    return key


def network_routing(c: Checker, graph: CommGraph, formation: FormationPlan) -> NetworkPlan:
    """The network's routing, with no override: its nodes, each receiver's senders (once the
    system ids are checked, :func:`check_comms_settings`)."""
    return NetworkPlan.build(graph, leaders_of(graph, formation))


def check_comms(c: Checker, raw: dict[str, Any], graph: CommGraph, formation: FormationPlan, key: bytes | None,
                routing: NetworkPlan) -> CommsSpec:
    """``[comms]`` with its settings checked (``key``: :func:`check_comms_settings`) on the
    network's ``routing`` (:func:`network_routing`): every override resolved (link over sender
    over default)."""
    n_uavs, n_leaders = graph.n_uavs, len(formation.leaders)
    default = _impairment(c, raw["default"], "comms.default", LinkImpairment())

    senders: dict[NodeId, LinkImpairment] = {}
    where_sender: dict[NodeId, str] = {}
    for k, entry in enumerate(raw["senders"]):
        key_k = f"comms.senders[{k}]"
        node = _node(c, entry, key_k, "sender", "sender_leader", n_uavs, n_leaders, routing.nodes)
        if node in senders:
            raise c.fail(key_k, f"{node.label} already has an override "
                                f"({where_sender[node]})")
        where_sender[node] = key_k
        senders[node] = _impairment(c, entry, key_k, default)

    links: dict[tuple[NodeId, NodeId], LinkImpairment] = {}
    where_link: dict[tuple[NodeId, NodeId], str] = {}
    for k, entry in enumerate(raw["links"]):
        key_k = f"comms.links[{k}]"
        receiver_id = entry["receiver"]
        if not 1 <= receiver_id <= n_uavs:
            raise c.fail(f"{key_k}.receiver", f"must be a UAV id in 1..{n_uavs} "
                                              f"(graph.uavs = {n_uavs}), got {receiver_id}")
        sender = _node(c, entry, key_k, "sender", "sender_leader", n_uavs, n_leaders, None)
        receiver = NodeId.uav(receiver_id)
        if sender not in routing.senders[receiver]:
            existing = ", ".join(f"{_describe(s)} -> UAV {receiver_id}"
                                 for s in routing.senders[receiver]) or "none"
            raise c.fail(key_k, f"no link {_describe(sender)} -> UAV {receiver_id} in the "
                                f"routing (graph.edges, graph.theta, formation.groups); "
                                f"links to UAV {receiver_id}: {existing}")
        pair = (sender, receiver)
        if pair in links:
            raise c.fail(key_k, f"link {_describe(sender)} -> UAV {receiver_id} already has "
                                f"an override ({where_link[pair]})")
        where_link[pair] = key_k
        links[pair] = _impairment(c, entry, key_k, impairment_of(pair, default, senders))

    outages: dict[NodeId, list[Outage]] = {}
    for k, entry in enumerate(raw["node_outages"]):
        key_k = f"comms.node_outages[{k}]"
        node = _node(c, entry, key_k, "node", "leader", n_uavs, n_leaders, routing.nodes)
        outages.setdefault(node, []).append(_outage(c, entry, key_k))

    return CommsSpec(
        rate=raw["rate"], heartbeat_rate=raw["heartbeat_rate"], signing=raw["signing"],
        key=key, stale_policy=raw["stale_policy"], stale_timeout=raw["stale_timeout"],
        default=default,
        links=tuple((s, r, imp) for (s, r), imp in links.items()),
        senders=tuple(senders.items()),
        node_outages=tuple((n, tuple(o)) for n, o in outages.items()),
    )


def _node(c: Checker, entry: dict[str, Any], key: str, uav_key: str, leader_key: str, n_uavs: int,
          n_leaders: int, nodes: tuple[NodeId, ...] | None) -> NodeId:
    """The node named by exactly one of ``entry[uav_key]`` (UAV id), ``entry[leader_key]``.

    With ``nodes`` (the network's), a leader must be one of them: followed by a UAV with
    theta = 1.
    """
    uav, leader = entry[uav_key], entry[leader_key]
    if (uav is None) == (leader is None):
        given = "both" if uav is not None else "neither"
        raise c.fail(key, f"give exactly one of {uav_key} (UAV id) and {leader_key} "
                          f"(leader number), got {given}")
    if uav is not None:
        if not 1 <= uav <= n_uavs:
            raise c.fail(f"{key}.{uav_key}", f"must be a UAV id in 1..{n_uavs} "
                                             f"(graph.uavs = {n_uavs}), got {uav}")
        return NodeId.uav(uav)
    if not 1 <= leader <= n_leaders:
        raise c.fail(f"{key}.{leader_key}", f"leader {leader} does not exist (there are "
                                            f"{n_leaders} [[leaders]], numbered "
                                            f"1..{n_leaders})")
    if nodes is not None and NodeId.leader(leader) not in nodes:
        raise c.fail(f"{key}.{leader_key}", f"leader {leader} sends to no UAV (no UAV with "
                                            f"theta = 1 follows it), so it is not a node "
                                            f"of the network")
    return NodeId.leader(leader)


def _outage(c: Checker, entry: dict[str, Any], key: str) -> Outage:
    """The outage ``[start, end)`` (s) of ``entry`` (:class:`Outage` checks start < end)."""
    return c.build(key, Outage, entry["start"], entry["end"])


#: The keys of an impairment table that are plain :class:`LinkImpairment` fields.
_SCALARS = ("delay", "jitter", "loss", "duplicate", "duplicate_delay", "reorder", "reorder_delay")


def _impairment(c: Checker, entry: dict[str, Any], key: str, base: LinkImpairment) -> LinkImpairment:
    """``base`` with the impairment keys given in ``entry`` replaced; the
    :class:`LinkImpairment` (and its :class:`GilbertElliott`, :class:`Outage` s) check them."""
    changes: dict[str, Any] = {name: entry[name] for name in _SCALARS if name in entry}
    if entry.get("gilbert_elliott") is not None:
        changes["gilbert_elliott"] = c.build(f"{key}.gilbert_elliott", GilbertElliott,
                                             **entry["gilbert_elliott"])
    if "outages" in entry:
        changes["outages"] = tuple(_outage(c, o, f"{key}.outages[{k}]")
                                   for k, o in enumerate(entry["outages"]))
    return c.build(key, dataclasses.replace, base, **changes)


def _describe(node: NodeId) -> str:
    """``"UAV 3"`` or ``"leader 1"``, as in messages."""
    return f"UAV {node.number}" if node.kind == "uav" else f"leader {node.number}"
