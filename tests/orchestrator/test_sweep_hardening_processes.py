"""`uavform sweep` against what it finds and where it writes (issue 21, items 5 and 12), the part
that needs no finished sweep: a sweep on a full disk (a 64 kB tmpfs), the interrupt's count,
workers that die with their sweep. Real sweeps of 1 s runs with the paper's
gains. (Split from test_sweep_hardening.py, unchanged, so that pytest-xdist runs the two files on
its two workers.)"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest

from tests.orchestrator.test_sweep_hardening import AXES, _one_line, tmpfs
from uavform.orchestrator.sweeps.spec import sweep_spec

pytestmark = pytest.mark.slow  # most tests here sweep (real flights)

MAIN = "import sys; from uavform.orchestrator.cli import main; sys.exit(main(sys.argv[1:]))"


# -- 5: a full disk ---------------------------------------------------------------------------


@pytest.fixture()
def tiny_disk(tmp_path: Path) -> Iterator[Path]:
    """A 64 kB tmpfs."""
    yield from tmpfs(tmp_path / "tiny", "size=64k")


def test_a_sweep_on_a_full_disk_never_exits_0_without_every_row(cli, tiny_disk: Path) -> None:
    axes = ["--grid", "run.duration=1,2,3", "--grid", 'synthesis.gains="paper"', "--workers", "1", "--quiet"]
    code, stdout, err = cli("sweep", *axes, "--out", str(tiny_disk))
    assert code == 3, (stdout, err)
    assert "No space left on device" in _one_line(err) and "Traceback" not in err
    summary = tiny_disk / "paper-sweep" / "summary.csv"
    if summary.exists():  # what is there is whole: the rows of the runs kept
        rows = pd.read_csv(summary)
        kept = sorted(int(p.name) for p in (tiny_disk / "paper-sweep" / "runs").iterdir() if p.name.isdigit())
        assert rows["run"].tolist() == kept and len(kept) < 3


# -- 12: the interrupt's count, Dask's log, workers that die with the sweep ---------------------


def test_the_interrupt_message_counts_the_runs_kept(tmp_path, monkeypatch, caplog) -> None:
    """A worker finished run 0 (renamed into runs/) but the interrupt came before its result
    was collected: run 0 is kept, and the message says so."""
    from uavform.orchestrator.sweeps import engine
    from uavform.orchestrator.sweeps.plan import plan_sweep
    from uavform.orchestrator.sweeps.worker import execute_run

    def interrupted_after_one(plan, tasks, finished):
        execute_run(next(iter(tasks)))  # a real flight, not reported: the interrupt comes first
        raise KeyboardInterrupt

    monkeypatch.setattr(engine, "run_on_processes", interrupted_after_one)
    spec = sweep_spec(AXES[1::2])
    plan = plan_sweep(None, spec, out=tmp_path, workers=1)
    with caplog.at_level("WARNING", logger="uavform.orchestrator.sweeps.engine"):
        result = engine.run_sweep(plan)
    assert result.interrupted and result.done == 1
    assert "sweep interrupted: 1 of 2 runs done" in caplog.text


def _group(pgid: int) -> list[int]:
    """The live (not zombie) processes of process group ``pgid``."""
    members = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            members.append(int(entry.name))
    return members


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_workers_die_with_a_killed_sweep(tmp_path) -> None:
    argv = [sys.executable, "-c", MAIN, "sweep", "--grid", "run.duration=20,21", "--grid", 'synthesis.gains="paper"',
            "--workers", "2", "--quiet", "--out", str(tmp_path)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        work = tmp_path / "paper-sweep" / "runs" / ".work"
        limit = time.monotonic() + 90
        while not (work.is_dir() and len(list(work.glob(".*.partial"))) == 2):  # both workers are flying
            assert proc.poll() is None and time.monotonic() < limit
            time.sleep(0.05)
        assert len(_group(proc.pid)) >= 3  # the sweep, its forkserver and workers
        proc.send_signal(signal.SIGKILL)  # the sweep's process alone (kill -9 PID, the OOM killer)
        proc.wait(timeout=10)
        limit = time.monotonic() + 5
        while _group(proc.pid) and time.monotonic() < limit:
            time.sleep(0.05)
        assert _group(proc.pid) == []  # today: the workers fly on, then wait forever
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


# -- issue 23, item 3: a local worker process killed mid-run ----------------------------------


class _Killer(threading.Thread):
    """Kills the worker process flying run ``run`` (its ``runs/.work/<run>.pid`` marker), once
    its flight has started (its partial run directory exists), ``times`` times, each time a new
    process; ``killed``: the pids killed."""

    def __init__(self, work: Path, run: int, times: int) -> None:
        super().__init__(daemon=True)
        self.work, self.name_, self.times = work, f"{run:05d}", times
        self.killed: list[int] = []
        self.stop = threading.Event()

    def run(self) -> None:
        from uavform.orchestrator.sweeps.worker import flying_pid

        while len(self.killed) < self.times and not self.stop.wait(0.02):
            pid = flying_pid(self.work, self.name_)
            if pid is None or pid in self.killed or not (self.work / f".{self.name_}.partial").exists():
                continue
            time.sleep(0.2)  # mid-flight
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
                self.killed.append(pid)


def _sweep_killing(tmp_path: Path, run: int, times: int, caplog) -> tuple[object, _Killer, Path]:
    from uavform.orchestrator.sweeps.engine import run_sweep
    from uavform.orchestrator.sweeps.plan import plan_sweep

    spec = sweep_spec(["run.duration=1,1.5,2", 'synthesis.gains="paper"'])
    plan = plan_sweep(None, spec, out=tmp_path, workers=2)
    killer = _Killer(plan.runs_dir / ".work", run, times)
    killer.start()
    try:
        with caplog.at_level("WARNING", logger="uavform.orchestrator.sweeps.executors"):
            result = run_sweep(plan)
    finally:
        killer.stop.set()
        killer.join()
    return result, killer, plan.runs_dir


def test_a_killed_worker_s_run_is_flown_again_on_a_new_worker(tmp_path, caplog) -> None:
    """SIGKILL to the worker flying run 1 breaks the process pool (its other worker is stopped
    too): both runs go to a new pool, run 1 counted once; none lost, each kept once."""
    result, killer, runs = _sweep_killing(tmp_path, 1, 1, caplog)
    assert len(killer.killed) == 1
    assert result.done == 3 and not result.lost and result.statuses == {"completed": 3}, result
    assert "sweep run 1: its worker process died flying it (signal SIGKILL); flown again" in caplog.text
    assert sorted(p.name for p in runs.iterdir()) == [".work", "00000", "00001", "00002"]
    assert list((runs / ".work").iterdir()) == []
    rows = pd.read_csv(runs.parent / "summary.csv")
    assert rows["run"].tolist() == [0, 1, 2] and set(rows["status"]) == {"completed"}


def test_a_run_whose_worker_dies_every_time_is_lost_after_three(tmp_path, caplog) -> None:
    result, killer, runs = _sweep_killing(tmp_path, 0, 3, caplog)
    assert len(killer.killed) == 3
    assert result.done == 2 and set(result.lost) == {0}, result
    assert result.lost[0] == "its worker process died flying it 3 times (the last by signal SIGKILL)"
    assert sorted(p.name for p in runs.iterdir()) == [".work", "00001", "00002"]
    assert list((runs / ".work").iterdir()) == []


def test_a_sweep_flies_the_text_it_validated(tmp_path) -> None:
    """The scenario file edited after the plan: every run flies the text the plan validated
    (the workers get it in their task), so its runs are the plan's points, none lost."""
    import json

    from uavform.orchestrator.scenario.files import PAPER_SCENARIO
    from uavform.orchestrator.sweeps.engine import run_sweep
    from uavform.orchestrator.sweeps.plan import plan_sweep

    source = tmp_path / "mine.toml"
    text = PAPER_SCENARIO.read_text()
    source.write_text(text)
    plan = plan_sweep(source, sweep_spec(["run.duration=0.5", 'synthesis.gains="paper"']), out=tmp_path / "out",
                      workers=1)
    source.write_text(text.replace('seed = 0 ', 'seed = 7 ').replace('description = "', 'description = "edited: '))
    result = run_sweep(plan)
    assert result.done == 1 and not result.lost, result
    meta = json.loads((plan.runs_dir / "00000" / "run.json").read_text())
    assert meta["scenario"]["description"].startswith("Section 4") and meta["seed"] == 0
