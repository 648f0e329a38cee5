"""The paper's network for the attack tests: its routes, one step of genuine traffic, and
delivering until the rogue's datagrams have been read (shared by the comms security tests)."""

from __future__ import annotations

import time

from uavform.comms.network import CommsNetwork
from uavform.comms.records import CommsRecords
from uavform.controller.graph import CommGraph

EDGES = [(1, 2), (2, 1), (3, 1), (4, 1), (5, 2), (6, 2)]
LEADERS = {1: 1, 2: 2}
GRAPH = CommGraph(6, EDGES, [1, 1, 0, 0, 0, 0])  # UAVs 1 and 2 receive their leaders
H = 0.01  # s, the step of the traffic


def publish_all(net: CommsNetwork, k: int) -> float:
    """Step k's genuine states of every UAV and leader (ENU), delivered; returns t (s)."""
    t = k * H
    for i in range(1, 7):
        net.publish_uav_state(t, i, (float(i), float(k), 1.0), (0.5, 0.0, 0.0))
    for leader in (1, 2):
        net.publish_leader_state(t, leader, (float(k), 0.0, 0.0), (1.0, 0.0, 0.0))
    net.deliver(t)
    return t


def settle(net: CommsNetwork, t: float, uav: str, received: int) -> CommsRecords:
    """Deliver at t until ``uav`` has read ``received`` datagrams (the rogue's are in flight)."""
    deadline = time.monotonic() + 2.0
    while True:
        net.deliver(t)
        rec = net.records()
        if rec.node(uav).packets_received >= received or time.monotonic() > deadline:
            return rec
