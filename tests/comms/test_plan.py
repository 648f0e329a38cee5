"""comms.plan: the network's plan as a value: routes, nodes, the impairment inheritance (link
over sender over default) and its errors, and a network run from a plan."""

from __future__ import annotations

import dataclasses
import inspect

import pytest

from uavform.comms.emulation import LinkImpairment, Outage
from uavform.comms.messages import NodeId
from uavform.comms.neighbours import DEFAULT_STALE_POLICY, DEFAULT_STALE_TIMEOUT
from uavform.comms.network import CommsNetwork
from uavform.comms.plan import (
    DEFAULT_HEARTBEAT_HZ,
    DEFAULT_RATE_HZ,
    DEFAULT_SIGNING,
    NetworkPlan,
    PlannedLink,
    impairment_of,
    routes,
)
from uavform.controller.graph import CommGraph

U, L = NodeId.uav, NodeId.leader
DEFAULT = LinkImpairment(delay=0.01)
SENDER = LinkImpairment(loss=0.2)
LINK = LinkImpairment(jitter=0.003)


# ------------------------------------------------------------------------------ inheritance
def test_impairment_of_is_link_over_sender_over_default() -> None:
    by_sender = {U(1): SENDER}
    by_link = {(U(1), U(3)): LINK}
    assert impairment_of((U(1), U(3)), DEFAULT, by_sender, by_link) is LINK  # link over sender
    assert impairment_of((U(1), U(4)), DEFAULT, by_sender, by_link) is SENDER  # sender over default
    assert impairment_of((U(2), U(5)), DEFAULT, by_sender, by_link) is DEFAULT
    assert impairment_of((U(1), U(3)), DEFAULT, by_sender) is SENDER  # what the link inherits
    assert impairment_of((U(2), U(1)), DEFAULT, {}, {(U(2), U(1)): LINK}) is LINK  # link over default


def test_the_plan_resolves_every_link_once(paper_graph, paper_leaders) -> None:
    plan = NetworkPlan.build(paper_graph, paper_leaders, impairment=DEFAULT,
                             sender_impairments={1: SENDER, L(2): SENDER},
                             link_impairments={(1, 3): LINK, (L(2), 2): LINK})
    got = {(lk.sender, lk.receiver): lk.impairment for lk in plan.links}
    assert got == {
        (U(1), U(2)): SENDER, (U(1), U(3)): LINK, (U(1), U(4)): SENDER,  # UAV 1's override, and 1 -> 3's
        (U(2), U(1)): DEFAULT, (U(2), U(5)): DEFAULT, (U(2), U(6)): DEFAULT,  # no override for UAV 2
        (L(1), U(1)): DEFAULT, (L(2), U(2)): LINK,
    }
    assert NetworkPlan.build(PAIR).links == (PlannedLink(U(1), U(2), LinkImpairment()),)  # default: ideal


# ------------------------------------------------------------------------------- routing
PAIR = CommGraph(2, [(2, 1)], [1, 0])  # 1 -> 2


def test_routes_are_senders_then_receivers_in_node_order(paper_graph, paper_leaders) -> None:
    assert routes(paper_graph, paper_leaders) == (
        (U(1), U(2)), (U(1), U(3)), (U(1), U(4)),
        (U(2), U(1)), (U(2), U(5)), (U(2), U(6)),
        (L(1), U(1)), (L(2), U(2)),
    )
    assert routes(paper_graph) == routes(paper_graph, {}) == routes(paper_graph, paper_leaders)[:6]
    # The order is the nodes', not the graph's nor leader_of's: UAV 10 after UAV 9, leaders last.
    graph = CommGraph(10, [(1, 10)] + [(i, 1) for i in range(10, 1, -1)], [1] + [0] * 9)
    assert routes(graph, {1: 2}) == (*((U(1), U(i)) for i in range(2, 11)), (U(10), U(1)), (L(2), U(1)))


def test_nodes_senders_and_outages_of_every_node(paper_graph) -> None:
    plan = NetworkPlan.build(paper_graph, {2: 2}, node_outages={3: [Outage(1.0, 2.0)], L(2): (Outage(0.0, 1.0),)})
    assert plan.uavs == tuple(U(i) for i in range(1, 7))
    assert plan.leaders == (L(2),)  # only the leaders some UAV follows
    assert plan.nodes == plan.uavs + plan.leaders
    assert [lk.sender for lk in plan.links if lk.receiver == U(2)] == list(plan.senders[U(2)]) == [U(1), L(2)]
    assert plan.senders[U(3)] == (U(1),) and plan.senders[L(2)] == ()
    assert set(plan.senders) == set(plan.outages) == set(plan.nodes)
    assert plan.outages[U(3)] == (Outage(1.0, 2.0),) and plan.outages[L(2)] == (Outage(0.0, 1.0),)
    assert plan.outages[U(1)] == ()


def test_the_plan_is_a_value(paper_graph, paper_leaders) -> None:
    plan = NetworkPlan.build(paper_graph, paper_leaders, rate_hz=50, heartbeat_hz=2, signing=False,
                             stale_policy="drop", stale_timeout=0.2)
    assert (plan.rate_hz, plan.heartbeat_hz, plan.signing, plan.stale_policy, plan.stale_timeout) == (
        50.0, 2.0, False, "drop", 0.2)
    assert isinstance(plan.rate_hz, float)
    assert plan == NetworkPlan.build(paper_graph, paper_leaders, rate_hz=50.0, heartbeat_hz=2.0, signing=False,
                                     stale_policy="drop", stale_timeout=0.2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.rate_hz = 10.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        plan.senders[U(1)] = ()  # type: ignore[index]


def test_the_defaults_are_the_networks() -> None:
    """One home per default: the plan's, the network's signature and the dataclass agree."""
    build = inspect.signature(NetworkPlan.build).parameters
    network = inspect.signature(CommsNetwork).parameters
    fields = {f.name: f.default for f in dataclasses.fields(NetworkPlan)}
    expected = {"rate_hz": DEFAULT_RATE_HZ, "heartbeat_hz": DEFAULT_HEARTBEAT_HZ, "signing": DEFAULT_SIGNING,
                "stale_policy": DEFAULT_STALE_POLICY, "stale_timeout": DEFAULT_STALE_TIMEOUT}
    for name, value in expected.items():
        assert build[name].default is network[name].default is fields[name] is value, name


# -------------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"link_impairments": {(2, 1): LINK}}, ValueError, r"^link_impairments: no link uav2 -> uav1$"),
        ({"link_impairments": {(L(1), 2): LINK}}, ValueError, r"^link_impairments: no link leader1 -> uav2$"),
        ({"sender_impairments": {3: SENDER}}, ValueError, r"^sender_impairments: unknown node uav3$"),
        ({"sender_impairments": {L(1): SENDER}}, ValueError, r"^sender_impairments: unknown node leader1$"),
        ({"node_outages": {3: [Outage(0.0, 1.0)]}}, ValueError, r"^node_outages: unknown node uav3$"),
        ({"leader_of": {2: 1}}, ValueError, r"^leader_of: UAV 2 is not leader-informed \(theta = 1: UAVs 1\)$"),
        ({"rate_hz": 0.0}, ValueError, r"^CommsNetwork\.rate_hz: must be > 0 Hz, got 0\.0$"),
        ({"heartbeat_hz": float("nan")}, ValueError, r"^CommsNetwork\.heartbeat_hz: must be finite"),
        ({"stale_policy": "maybe"}, ValueError, r"^NeighbourTable\.policy: must be 'hold' or 'drop'"),
    ],
)
def test_bad_plans_are_refused(kwargs: dict, error: type[Exception], message: str) -> None:
    leader_of = kwargs.pop("leader_of", None)
    with pytest.raises(error, match=message):
        NetworkPlan.build(PAIR, leader_of, **kwargs)
    with pytest.raises(error, match=message):  # the network's errors are the plan's
        CommsNetwork(PAIR, leader_of, seed=0, **kwargs)


def test_a_graph_that_is_not_a_comm_graph_is_refused() -> None:
    with pytest.raises(TypeError, match="graph must be a uavform.controller.graph.CommGraph, got range"):
        NetworkPlan.build(range(1, 3))  # type: ignore[arg-type]


# ------------------------------------------------------------------- a network from a plan
def test_a_network_from_a_plan_is_the_constructors(paper_graph, paper_leaders) -> None:
    """Same plan, seed and key: the same links, senders and records as the keyword constructor."""
    settings = {"impairment": DEFAULT, "sender_impairments": {1: LinkImpairment(loss=0.3)},
                "link_impairments": {(2, 5): LinkImpairment(delay=0.02, duplicate=0.5)}, "rate_hz": 50.0}
    key = bytes(range(32))
    plan = NetworkPlan.build(paper_graph, paper_leaders, **settings)
    nets = [CommsNetwork(paper_graph, paper_leaders, seed=3, key=key, **settings),
            CommsNetwork.from_plan(plan, seed=3, key=key)]
    try:
        for net in nets:
            assert net.plan == plan
            for k in range(40):
                t = k * 0.01
                for u in net.uavs:
                    net.publish_uav_state(t, u.number, (float(u.number), t, 0.0), (1.0, 0.0, 0.0))
                for leader in net.leaders:
                    net.publish_leader_state(t, leader.number, (t, 0.0, 0.0), (1.0, 0.0, 0.0))
                net.deliver(t)
        first, second = nets
        assert first.links == second.links == routes(paper_graph, paper_leaders)
        assert all(first.senders_of(n) == second.senders_of(n) == plan.senders[n] for n in plan.nodes)
        assert first.records() == second.records()
        assert first.records().link("uav1", "uav3").dropped_bernoulli > 0  # the sender's loss
        assert first.records().link("uav2", "uav5").duplicated > 0  # the link's own impairment
    finally:
        for net in nets:
            net.close()


def test_from_plan_checks_the_run_settings() -> None:
    plan = NetworkPlan.build(PAIR)
    with pytest.raises(ValueError, match="seed must be an int >= 0"):
        CommsNetwork.from_plan(plan, seed=-1)
    with pytest.raises(ValueError, match="receive_buffer must be an int >= 1"):
        CommsNetwork.from_plan(plan, seed=0, receive_buffer=0)
