"""Fixtures of the whole suite.

The paper's communication graph (Section 4, ``controller.graph.paper_graph()``), the default
design weights, a short real flight, the tilt-rotor FMU built by the project and extracted, the
command line in process. The fixtures of one folder are in that folder's conftest.py
(tests/comms: the paper's network traffic and a rogue socket; tests/orchestrator: ``error_of``;
tests/plant: an FMI 2.0 logger); the checkout's path is ``tests.REPO``.
"""

from __future__ import annotations

import os

# One BLAS thread in the test processes and the `uavform` processes they start (before numpy is
# imported): pytest-xdist already runs a worker per core, and a threaded OpenBLAS stalls on
# thread hand-offs when the other core is busy (controller/hinf.py); on 2 busy cores the
# controller tests took 14 s with 2 threads and 9 s with 1.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from threadpoolctl import threadpool_limits

from uavform.controller import graph
from uavform.controller.graph import CommGraph
from uavform.controller.model import DesignWeights

from tests.session_cache import computed_once, session_dir

if TYPE_CHECKING:
    from uavform.plant.fmu_runner import ExtractedFMU

threadpool_limits(limits=1, user_api="blas")  # also if a plugin imported numpy before this file


#: The slowest test files (5 s or more), slowest first (measured on this 2-core host with the
#: whole suite, pytest --durations=0, 2026-12-22, after the suite's speed-up). pyproject's addopts run the suite with
#: ``--dist loadfile --no-loadscope-reorder``, so pytest-xdist hands out whole files in
#: collection order: these go first (longest processing time first) and the many short files
#: fill in behind them, instead of a long file starting last and leaving the other worker idle (xdist's own reorder sorts files by their number of
#: tests, which puts these near the end). Only the order changes: every file still runs whole on
#: one worker, its tests in their order. A file not listed keeps its place after these.
SLOW_FILES_FIRST = (
    "tests/orchestrator/test_sweep_dask_cluster.py",
    "tests/orchestrator/test_analysis.py",
    "tests/orchestrator/test_sweep.py",
    "tests/orchestrator/test_run_lifecycle.py",
    "tests/test_wheel.py",
    "tests/orchestrator/test_sweep_hardening.py",
    "tests/orchestrator/analysis/test_attenuation_command.py",
    "tests/orchestrator/test_sweep_hardening_processes.py",
    "tests/orchestrator/test_disturbances.py",
    "tests/controller/test_synthesis.py",
    "tests/orchestrator/test_compensation.py",
    "tests/orchestrator/analysis/test_margin_report.py",
    "tests/orchestrator/test_run.py",
    "tests/controller/test_constraints.py",
    "tests/plant/test_plant_fmu.py",
    "tests/orchestrator/runs/test_figures.py",
    "tests/test_doc_snippets.py",
    "tests/orchestrator/test_cli.py",
    "tests/controller/test_synthesis_cache.py",
    "tests/orchestrator/test_wind.py",
    "tests/orchestrator/test_bundled_designs.py",
    "tests/orchestrator/test_cli_synthesize_cache.py",
    "tests/orchestrator/test_cli_broken_pipe.py",
    "tests/comms/test_ground_station.py",
    "tests/orchestrator/test_security_live.py",
    "tests/controller/test_depth_weight.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The files of :data:`SLOW_FILES_FIRST` first, in that order; a stable sort by file, so
    each file's tests stay together and in their order."""
    rank = {name: k for k, name in enumerate(SLOW_FILES_FIRST)}
    first_seen: dict[str, int] = {}
    for item in items:
        first_seen.setdefault(item.nodeid.split("::", 1)[0], len(first_seen))

    def key(item: pytest.Item) -> tuple[int, int]:
        path = item.nodeid.split("::", 1)[0]
        return rank.get(path, len(rank)), first_seen[path]

    items.sort(key=key)


@pytest.fixture(scope="session")
def paper_graph() -> CommGraph:
    """The paper's graph (``controller.graph.paper_graph()``): six UAVs, edges 1<-2, 2<-1, 3<-1,
    4<-1, 5<-2, 6<-2, theta = diag(1, 1, 0, 0, 0, 0). Immutable, so one per session."""
    return graph.paper_graph()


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
    from uavform.orchestrator.runs.run import run_scenario
    from uavform.orchestrator.scenario import load_scenario

    root = session_dir(tmp_path_factory)

    def fly():
        scenario = load_scenario(None, {"run.duration": "20", "run.verdict_window": "5", "run.tolerance": "1.0"})
        return run_scenario(scenario, root / "short_run")

    return computed_once(root, "short_run", fly)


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


@pytest.fixture(scope="session")
def tiltrotor_fmu_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tilt-rotor FMU (``plant.tiltrotor_fmu.tiltrotor_spec()``) built by the project's
    builder (``plant.fmu_build.build_fmu``, which caches the build on disk) into this session's
    temporary directory. Read it, never change it: copy it to alter it."""
    from uavform.plant.fmu_build import build_fmu
    from uavform.plant.tiltrotor_fmu import tiltrotor_spec

    return build_fmu(tiltrotor_spec(), tmp_path_factory.mktemp("fmu") / "TiltRotorUAV.fmu")


@pytest.fixture(scope="session")
def tiltrotor_fmu(tiltrotor_fmu_path: Path) -> Iterator[ExtractedFMU]:
    """The tilt-rotor FMU extracted once (``plant.fmu_runner.ExtractedFMU``): every test module
    of the session instantiates it (``PlantInstance``), none alters the extracted files."""
    from uavform.plant.fmu_runner import ExtractedFMU

    with ExtractedFMU(tiltrotor_fmu_path) as fmu:
        yield fmu
