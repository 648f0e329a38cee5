"""MAVLink system ids: UAVs 1..N, virtual leaders 254, 253, ... downward; N + leaders <= 254.

Issue 9, item 4: with leaders at 100 + k, more than 100 UAVs made UAV and leader ids collide and
``load_scenario`` raised an uncaught ValueError from comms.messages.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from uavform.comms.messages import MAX_SYSTEM_ID, NodeId, SystemIdError, check_system_ids
from uavform.comms.network import CommsNetwork
from uavform.controller.graph import CommGraph, chain_graph
from uavform.orchestrator.scenario import ScenarioError, load_scenario


def test_leader_ids_count_down_from_254() -> None:
    assert [NodeId.leader(k).system_id for k in (1, 2, 3)] == [254, 253, 252]
    assert NodeId.uav(150).system_id == 150 and MAX_SYSTEM_ID == 254
    assert NodeId.leader(1).component_id == 190 and NodeId.leader(1).mav_type == mavlink.MAV_TYPE_GCS
    check_system_ids(252, 2)  # 252 UAVs and 2 leaders: ids 1..252, 253, 254
    with pytest.raises(SystemIdError, match=r"253 UAVs and 2 virtual leaders need 255 MAVLink system ids"):
        check_system_ids(253, 2)


def test_150_uavs_and_two_leaders_fly_on_distinct_ids(tmp_path: Path) -> None:
    n = 150
    edges = [(i, i - 1) for i in range(2, n + 1)] + [(1, n)]  # a ring: i <- i - 1
    tlogs = tmp_path / "big"
    graph = CommGraph(n, edges, [1 if i in (1, 76) else 0 for i in range(1, n + 1)])
    with CommsNetwork(graph, {1: 1, 76: 2}, seed=0, tlog_dir=tlogs) as net:
        ids = [node.system_id for node in net.nodes]
        assert len(set(ids)) == len(ids) == n + 2 and max(ids) == 254
        for k in range(3):
            t = 0.01 * k
            for i in range(1, n + 1):
                net.publish_uav_state(t, i, (float(i), 0.0, 1.0), (0.0, 0.0, 0.0))
            for leader in (1, 2):
                net.publish_leader_state(t, leader, (float(leader), 0.0, 0.0), (1.0, 0.0, 0.0))
            net.deliver(t)
        assert set(net.view(76, t)) == {NodeId.uav(75), NodeId.leader(2)}
        assert set(net.view(150, t)) == {NodeId.uav(149)}
        rec = net.records()
    assert all(link.accepted == link.sent == 4 for link in rec.links)  # 3 states + 1 heartbeat
    assert len(list(tlogs.glob("*.tlog"))) == n  # one per receiving node: every UAV, no leader
    gcs = set()
    for tlog in ("uav1.tlog", "uav76.tlog"):  # the two UAVs that receive a leader
        log = mavutil.mavlink_connection(str(tlogs / tlog))
        while (m := log.recv_match(type="HEARTBEAT")) is not None:
            if m.type == mavlink.MAV_TYPE_GCS:
                gcs.add((m.get_srcSystem(), m.get_srcComponent()))
        log.close()
    assert gcs == {(254, 190), (253, 190)}


def test_too_many_nodes_are_refused_by_the_network() -> None:
    with pytest.raises(SystemIdError, match="N \\+ leaders <= 254"):
        CommsNetwork(CommGraph(253, [(i, i - 1) for i in range(3, 254)], [1, 1] + [0] * 251), {1: 1, 2: 2}, seed=0)
    with pytest.raises(SystemIdError):
        CommsNetwork(chain_graph(250), {1: 5}, seed=0)  # leader 5 would be 250, UAV 250's id
    assert issubclass(SystemIdError, ValueError)


def overrides(n: int) -> dict[str, str]:
    """The paper's scenario (2 leaders) with n UAVs, all following a leader (theta = 1)."""
    return {
        "graph.uavs": str(n),
        "graph.theta": str([1] * n),
        "graph.edges": "[]",
        "formation.groups": str([1 + i % 2 for i in range(n)]),
        "formation.offsets": str([[float(i), 0.0] for i in range(n)]),
    }


def test_scenarios_beyond_100_uavs_load_and_beyond_254_ids_fail_in_one_line() -> None:
    s = load_scenario(None, overrides(150))
    assert s.graph.n_uavs == 150 and s.network_kwargs()["graph"] is s.graph
    with pytest.raises(ScenarioError) as err:
        load_scenario(None, overrides(253))
    message = str(err.value)
    assert "\n" not in message and "graph.uavs" in message and "N + leaders <= 254" in message
    assert "253 UAVs and 2 virtual leaders" in message
