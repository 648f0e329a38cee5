"""Fixtures of the comms tests: the paper's network for the attack tests (its leaders, one step
of genuine traffic, delivering until a rogue's datagrams have been read) and a rogue UDP socket.
The paper's graph itself is the suite's ``paper_graph`` fixture (tests/conftest.py)."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterator

import pytest

from uavform.comms.network import CommsNetwork
from uavform.comms.records import CommsRecords
from uavform.controller.graph import CommGraph


@pytest.fixture(scope="session")
def paper_leaders(paper_graph: CommGraph) -> dict[int, int]:
    """UAV -> its virtual leader in the paper's network: UAV 1 receives leader 1, UAV 2 leader 2
    (the leader-informed UAVs of ``paper_graph``, in order)."""
    return {uav: k for k, uav in enumerate(paper_graph.leader_informed, start=1)}


@pytest.fixture(scope="session")
def traffic_step() -> float:
    """s, the step of the genuine traffic that ``publish_all`` sends (the master's 100 Hz)."""
    return 0.01


@pytest.fixture(scope="session")
def publish_all(paper_graph: CommGraph, paper_leaders: dict[int, int],
                traffic_step: float) -> Callable[..., float]:
    """``publish_all(net, k, deliver=True)``: step k's genuine states of every UAV and leader of
    the paper's network (ENU), delivered unless ``deliver`` is false; returns t (s)."""

    def publish(net: CommsNetwork, k: int, deliver: bool = True) -> float:
        t = k * traffic_step
        for i in range(1, paper_graph.n_uavs + 1):
            net.publish_uav_state(t, i, (float(i), float(k), 1.0), (0.5, 0.0, 0.0))
        for leader in sorted(set(paper_leaders.values())):
            net.publish_leader_state(t, leader, (float(k), 0.0, 0.0), (1.0, 0.0, 0.0))
        if deliver:
            net.deliver(t)
        return t

    return publish


@pytest.fixture(scope="session")
def settle() -> Callable[[CommsNetwork, float, str, int], CommsRecords]:
    """``settle(net, t, uav, received)``: deliver at t until ``uav`` has read ``received``
    datagrams (the rogue's are in flight), at most 2 s; returns the records."""

    def deliver_until(net: CommsNetwork, t: float, uav: str, received: int) -> CommsRecords:
        deadline = time.monotonic() + 2.0
        while True:
            net.deliver(t)
            rec = net.records()
            if rec.node(uav).packets_received >= received or time.monotonic() > deadline:
                return rec

    return deliver_until


@pytest.fixture
def rogue() -> Iterator[socket.socket]:
    """A rogue sender's UDP socket on 127.0.0.1 (the attack tests)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    yield sock
    sock.close()
