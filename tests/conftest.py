"""Shared fixtures and helpers of the test suite (import the helpers with ``from conftest import ...``).

Fixtures: the paper's communication graph (Section 4), the default design weights, a short real
flight, a rogue UDP socket, the command line in process. Helpers: ``REPO`` (the checkout),
``error_of`` (the one-line ScenarioError of a rejected scenario) and the paper's network for
the attack tests (``GRAPH``, ``LEADERS``, ``H``, ``publish_all``, ``settle``)."""

from __future__ import annotations

import os

# One BLAS thread in the test processes and the `uavform` processes they start (before numpy is
# imported): pytest-xdist already runs a worker per core, and a threaded OpenBLAS stalls on
# thread hand-offs when the other core is busy (controller/hinf.py); on 2 busy cores the
# controller tests took 14 s with 2 threads and 9 s with 1.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from threadpoolctl import threadpool_limits

from uavform.comms.network import CommsNetwork
from uavform.comms.records import CommsRecords
from uavform.controller.graph import CommGraph, Edge
from uavform.controller.model import DesignWeights
from uavform.orchestrator.scenario import ScenarioError, load_scenario

threadpool_limits(limits=1, user_api="blas")  # also if a plugin imported numpy before this file

#: The repository checkout the tests run from.
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def paper_graph() -> CommGraph:
    """Six UAVs, edges 1<-2, 2<-1, 3<-1, 4<-1, 5<-2, 6<-2, theta = diag(1, 1, 0, 0, 0, 0)."""
    edges = [Edge(1, 2), Edge(2, 1), Edge(3, 1), Edge(4, 1), Edge(5, 2), Edge(6, 2)]
    return CommGraph(6, edges, [1, 1, 0, 0, 0, 0])


@pytest.fixture(scope="session")
def default_weights() -> DesignWeights:
    """The documented default weights for n = 2."""
    return DesignWeights.default(2)


@pytest.fixture(scope="session")
def short_run(tmp_path_factory):
    """The paper's scenario (spread starts) flown for 20 s and judged over its last 5 s with a
    1 m tolerance: a real flight whose verdict is "converged".

    20 s, not the 60 s of the paper's run, keeps the suite fast: the slowest closed-loop mode has
    a time constant near 9 s (docs/cosim.md), so 20 s from starts 1 to 3 m off the plan leave
    errors of about 0.5 m, inside 1 m but not inside the default 5 cm. The tests check the
    verdict's plumbing on a real flight, not the formation's accuracy.

    Flown once per test session: under pytest-xdist the first worker to need it flies it into
    the session's shared temporary directory and the others read its outcome (read-only).
    """
    import fcntl
    import pickle

    from uavform.orchestrator.runs.run import run_scenario
    from uavform.orchestrator.scenario import load_scenario

    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the directory that every worker's basetemp is in
    outcome_file = root / "short_run.pickle"
    with open(root / "short_run.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if outcome_file.exists():
            return pickle.loads(outcome_file.read_bytes())
        scenario = load_scenario(None, {"run.duration": "20", "run.verdict_window": "5", "run.tolerance": "1.0"})
        outcome = run_scenario(scenario, root / "short_run")
        outcome_file.write_bytes(pickle.dumps(outcome))
        return outcome


@pytest.fixture
def rogue() -> Iterator[socket.socket]:
    """A rogue sender's UDP socket on 127.0.0.1 (the attack tests)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    yield sock
    sock.close()


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]):
    """``uavform ARGS`` in this process: a function returning (exit code, stdout, stderr).
    ``main`` restores the signal handlers it installs, so nothing leaks into the test process."""
    from uavform.orchestrator.cli import main

    def call(*argv: str) -> tuple[int, str, str]:
        capsys.readouterr()
        code = main(list(argv))
        out, err = capsys.readouterr()
        return code, out, err

    return call


def error_of(path: Path | None, overrides: dict[str, str] | None = None) -> str:
    """The message of the ScenarioError that loading ``path`` with ``overrides`` raises; it
    must be one line."""
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, overrides)
    message = str(info.value)
    assert "\n" not in message
    return message


# The paper's network for the attack tests: its routes, one step of genuine traffic, and
# delivering until the rogue's datagrams have been read.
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
