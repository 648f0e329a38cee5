"""Shared fixtures: the paper's communication graph (Section 4) and default design weights."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from uavform.controller.graph import CommGraph, Edge
from uavform.controller.model import DesignWeights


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
    """
    from uavform.orchestrator.run import run_scenario
    from uavform.orchestrator.scenario import load_scenario

    scenario = load_scenario(None, {"run.duration": "20", "run.verdict_window": "5", "run.tolerance": "1.0"})
    return run_scenario(scenario, tmp_path_factory.mktemp("short_run"))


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
