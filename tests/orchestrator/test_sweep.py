"""Sweeps flown for real (short flights): the same summary.csv on 1 or 2 local workers and on
a Dask LocalCluster, and with the runs' trajectories at 10 Hz (the default) or at every step,
resume after an interrupt (a failed run as a row: test_sweep_failed_runs.py, a file of its own
so that pytest-xdist runs it beside this one).

Three 4-run sweeps: the reference on two local workers (its figures as SVG), the same on a Dask
LocalCluster, and an interrupted sweep on one worker, its trajectories at every step, resumed
(its summary.csv compared with the reference's: one worker and two, 100 Hz and 10 Hz give the
same bytes)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uavform.orchestrator.sweeps.rows import sweep_columns

pytestmark = pytest.mark.slow  # every test here sweeps (real flights)

# 4 runs of 1 s with the paper's gains (no synthesis): 2 delays x 2 seeds.
GRID = ["--grid", "comms.default.delay=0,0.05", "--grid", "run.duration=1", "--grid", 'synthesis.gains="paper"',
        "--seeds", "2", "--quiet"]


#: ``uavform ARGS`` in a process of its own.
MAIN = "import sys; from uavform.orchestrator.cli import main; sys.exit(main(sys.argv[1:]))"


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The 4-run sweep on two local workers, its figures as SVG (the interrupted sweep's one
    worker gives its bytes: test_an_interrupted_sweep_resumes_without_repeating_a_run)."""
    from uavform.orchestrator.cli import main

    out = tmp_path_factory.mktemp("sweep2")
    assert main(["sweep", *GRID, "--workers", "2", "--out", str(out), "--figure-format", "svg"]) == 0
    return out / "paper-sweep"


def test_the_sweep_directory(reference: Path) -> None:
    summary = pd.read_csv(reference / "summary.csv")
    assert list(summary.columns) == sweep_columns(["comms.default.delay", "run.duration", "synthesis.gains"])
    assert summary["run"].tolist() == [0, 1, 2, 3] and summary["seed"].tolist() == [0, 1, 0, 1]
    assert summary["comms.default.delay"].tolist() == [0, 0, 0.05, 0.05]
    assert (summary["status"] == "completed").all()
    # a delay drops nothing but delivers fewer messages within the 1 s flight
    assert (summary["messages_delivered"][2:] < summary["messages_delivered"][:2].values).all()
    meta = json.loads((reference / "sweep.json").read_text())
    assert meta["runs"] == 4 and meta["seeds"] == [0, 1] and meta["backend"] == "processes"
    assert meta["axes"][0] == {"keys": ["comms.default.delay"], "values": [[0], [0.05]]}
    assert meta["points"][3] == {"run": 3, "overrides": {"comms.default.delay": 0.05, "run.duration": 1,
                                                         "synthesis.gains": "paper"}, "seed": 1}
    runs = sorted(p.name for p in (reference / "runs").iterdir() if not p.name.startswith("."))
    assert runs == ["00000", "00001", "00002", "00003"]
    assert sorted(p.name for p in (reference / "runs" / "00002").iterdir()) == ["datapackage.json", "run.json",
                                                                                 "summary.csv", "timing.json",
                                                                                 "trajectories.csv"]
    # a delay is swept: the prediction of `uavform margin` (paper gains: delay-independent) and the figures
    prediction = json.loads((reference / "prediction.json").read_text())
    assert prediction["margin_s"] == {} and prediction["lag_per_s"] == pytest.approx(2.392 * np.hypot(1.0, 0.2), rel=5e-3)
    figure = (reference / "max_position_error_window_vs_comms.default.delay.svg").read_text(encoding="utf-8")
    assert figure.startswith("<?xml") and "<svg" in figure and "communication delay [s]" in figure
    assert not list(reference.glob("*.png"))
    timings = pd.read_csv(reference / "timings.csv")
    assert list(timings.columns) == ["run", "wall_seconds", "flight_wall_seconds", "worker"]
    assert (timings["wall_seconds"] > timings["flight_wall_seconds"]).all()


def test_the_sweep_datapackage_validates(reference: Path) -> None:
    """datapackage.json describes summary.csv, its swept keys typed as written (a delay of 0
    and 0.05: number; run.duration = 1: integer; a string), and timings.csv; frictionless
    validates them, and a run's own package."""
    import frictionless  # the test extra's: never skipped
    from uavform.orchestrator.runs.datapackage import csv_header

    for package in (reference / "datapackage.json", reference / "runs" / "00003" / "datapackage.json"):
        report = frictionless.validate(package)
        assert report.valid, (package, report.flatten(["type", "rowNumber", "fieldName", "note"]))
    described = {r["path"]: r["schema"] for r in json.loads((reference / "datapackage.json").read_text())["resources"]}
    assert sorted(described) == ["summary.csv", "timings.csv"]
    for name, schema in described.items():
        assert [f["name"] for f in schema["fields"]] == csv_header(reference / name)
    fields = {f["name"]: f for f in described["summary.csv"]["fields"]}
    assert [fields[k]["type"] for k in ("comms.default.delay", "run.duration", "synthesis.gains")] == [
        "number", "integer", "string"]
    assert fields["comms.default.delay"]["unit"] == "s" and "one-way latency" in fields["comms.default.delay"]["description"]
    assert fields["max_settling_time"]["unit"] == "s" and fields["messages_sent"]["type"] == "integer"
    assert fields["status"]["constraints"] == {"enum": ["completed", "diverged", "interrupted", "failed"]}
def test_the_runs_keep_a_10_hz_trajectory_that_compare_plots(reference: Path, cli, tmp_path) -> None:
    """No run.log_rate in the scenario, --set or the axes: the sweep sets 10 Hz for every run
    (sweep.json's defaults, run.json's scenario), and `uavform compare` plots two sweep runs."""
    assert json.loads((reference / "sweep.json").read_text())["defaults"] == {"run.log_rate": "10.0"}
    runs = [reference / "runs" / name for name in ("00000", "00002")]
    for run in runs:
        assert json.loads((run / "run.json").read_text())["scenario"]["run"]["log_rate"] == 10.0
        times = pd.read_csv(run / "trajectories.csv", usecols=["time", "uav"])
        assert sorted(times["uav"].unique()) == [1, 2, 3, 4, 5, 6]
        assert np.allclose(np.diff(times["time"].unique()), 0.1) and times["time"].max() == pytest.approx(1.0)
    plot = tmp_path / "errors.png"
    code, out, err = cli("compare", *map(str, runs), "--plot", str(plot))
    assert code == 0, err
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.splitlines()[-1] == f"plot: {plot}"
    assert "delay=0 s" in out.splitlines()[1] and "delay=0.05 s" in out.splitlines()[1]


def test_two_workers_and_dask_give_the_same_summary(reference: Path, tmp_path) -> None:
    """Also: `--dask local` keeps Dask's INFO lines (scheduler, nanny) to itself without -v (a
    process of its own: Dask configures its loggers when first imported). One Dask worker (its
    nanny, its process) is enough here: test_sweep_dask_cluster.py flies on two real workers."""
    # The reference flew on two workers; one worker gives the same bytes (the interrupted and
    # resumed sweep of test_an_interrupted_sweep_resumes_without_repeating_a_run, on one worker).
    assert len(set(pd.read_csv(reference / "timings.csv")["worker"])) == 2  # both workers flew
    pytest.importorskip("distributed")
    argv = [sys.executable, "-c", MAIN, "sweep", *GRID, "--dask", "local", "--workers", "1", "--no-plots",
            "--out", str(tmp_path / "dask")]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=180, check=False)
    assert done.returncode == 0, done.stderr
    assert "INFO" not in done.stderr and "4 of 4 runs" in done.stdout, done.stderr
    dask = tmp_path / "dask" / "paper-sweep"
    assert (dask / "summary.csv").read_bytes() == (reference / "summary.csv").read_bytes()
    assert json.loads((dask / "sweep.json").read_text())["backend"] == "dask"
    # --no-plots: no figure, the prediction all the same (a delay is swept)
    assert not list(dask.glob("*.png")) and (dask / "prediction.json").read_bytes() == (
        reference / "prediction.json").read_bytes()


def test_an_interrupted_sweep_resumes_without_repeating_a_run(reference: Path, tmp_path, cli) -> None:
    """Interrupted (SIGINT to its own process), then resumed by the same command (in this one);
    its trajectories at every step (run.log_rate = 100 Hz), the reference's at 10 Hz."""
    out = tmp_path / "sw"
    argv = [sys.executable, "-c", MAIN, "sweep", *GRID, "--workers", "1", "--out", str(out), "--no-plots",
            "--set", "run.log_rate=100"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = out / "paper-sweep" / "runs"
    deadline = time.monotonic() + 60
    while not (runs / "00000").is_dir():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    stdout, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in stdout
    first = {p.name: (p / "run.json").stat().st_mtime_ns for p in runs.iterdir() if not p.name.startswith(".")}
    assert 1 <= len(first) < 4, first  # stopped midway
    partial = pd.read_csv(out / "paper-sweep" / "summary.csv")
    assert partial["run"].tolist() == sorted(int(r) for r in first)
    code, _, err = cli(*argv[3:])
    assert code == 0, err
    after = {p.name: (p / "run.json").stat().st_mtime_ns for p in runs.iterdir() if not p.name.startswith(".")}
    assert sorted(after) == ["00000", "00001", "00002", "00003"]
    assert all(after[r] == t for r, t in first.items())  # no finished run was flown again
    # one worker (interrupted, then resumed) gives the bytes of the reference's two workers, and
    # a trajectory at every step those of the default 10 Hz: the metrics come from every step
    assert len(pd.read_csv(runs / "00000" / "trajectories.csv")) == 6 * 101  # t = 0 ... 1 s
    assert (out / "paper-sweep" / "summary.csv").read_bytes() == (reference / "summary.csv").read_bytes()


def test_resume_refuses_another_grid(reference: Path, cli) -> None:
    code, _, err = cli("sweep", "--grid", "comms.default.delay=0,0.1", "--grid", "run.duration=1",
                       "--out", str(reference))
    assert code == 2 and "holds another sweep (the grid" in err, err
