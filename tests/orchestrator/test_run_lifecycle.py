"""Nothing a flight produced is lost: interrupts after or during the flight, SIGTERM, stale
partial directories, concurrent runs, bad --out, an interrupt during synthesis, and a log that
streams to disk. Real `uavform run` processes, real signals."""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from uavform.orchestrator.cli import main
from uavform.orchestrator.cli.exit_codes import FLIGHT_EXITS
from uavform.orchestrator.runs.ownership import OWNER_FILE
from uavform.orchestrator.runs.verdict import Criterion
from uavform.orchestrator.runs.statistics import Limits, summary_table
from uavform.orchestrator.runs.directory import RunDirectory
from uavform.orchestrator.runs.csv_files import read_trajectories
from uavform.orchestrator.scenario import PAPER_SCENARIO

SHORT = ("--set", "run.duration=1")  # the flight's length matters to none of these tests


def start_run(out: Path, *extra: str, env: dict[str, str] | None = None) -> subprocess.Popen:
    """`uavform run` in a child whose SIGINT is not ignored (a background job's would be)."""
    return subprocess.Popen(
        [sys.executable, "-m", "uavform", "run", "--quiet", "--out", str(out), *SHORT, *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def wait_for(predicate, timeout: float = 60.0, poll: float = 0.005) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll)
    return False


def run_dirs(out: Path) -> list[Path]:
    return sorted(p for p in out.iterdir() if p.is_dir() and not p.name.startswith("."))


def logging_steps(out: Path) -> bool:
    """Steps are being logged: the streamed log holds a row past its header (its first block of
    LOG_BLOCK_STEPS steps was flown), whatever the host's speed."""
    for path in out.glob(".*.partial/.trajectories.csv.tmp"):
        try:
            with open(path) as log:
                if log.readline() and log.readline():
                    return True
        except FileNotFoundError:  # renamed meanwhile
            pass
    return False


def writing_results(out: Path) -> bool:
    """The flight is over and the results are being written (leaders.csv exists somewhere)."""
    return any(out.glob("*/leaders.csv")) or any(out.glob(".*.partial/leaders.csv"))


@pytest.mark.slow
def test_ctrl_c_while_writing_the_results_keeps_the_run(tmp_path) -> None:
    # The window (leaders.csv written until the figures are done) is about 1.5 s; on a loaded
    # host the signal can arrive after it, when the run has ended whole: then try again.
    for attempt in range(3):
        out_dir = tmp_path / f"attempt{attempt}"
        out_dir.mkdir()
        proc = start_run(out_dir)
        assert wait_for(lambda: writing_results(out_dir)), "the run never reached its results"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        [run] = run_dirs(out_dir)
        if proc.returncode in FLIGHT_EXITS.values() and not json.loads((run / "run.json").read_text())["files_missing"]:
            continue  # the signal came after the results were all written
        break
    else:
        pytest.fail("three times the signal came after the results were written")
    assert proc.returncode == 130, err
    meta = json.loads((run / "run.json").read_text())
    assert meta["status"] == "completed" and meta["files_missing"], meta["files_missing"]
    traj = pd.read_csv(run / "trajectories.csv")
    assert traj["time"].max() == pytest.approx(1.0)
    assert "missing" in out and "Traceback" not in err


@pytest.mark.slow
def test_two_ctrl_c_during_the_flight_keep_the_interrupted_run(tmp_path) -> None:
    proc = start_run(tmp_path, "--set", "run.duration=60")
    assert wait_for(lambda: logging_steps(tmp_path))  # in the flight, its first steps logged
    proc.send_signal(signal.SIGINT)
    assert wait_for(lambda: writing_results(tmp_path), timeout=30)
    proc.send_signal(signal.SIGINT)  # the second one, while the results are written
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    [run] = run_dirs(tmp_path)
    meta = json.loads((run / "run.json").read_text())
    assert meta["status"] == "interrupted" and "interrupted at t =" in meta["message"]
    assert pd.read_csv(run / "trajectories.csv")["time"].max() > 0.5


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
@pytest.mark.slow
def test_an_interrupted_flight_is_kept_complete(tmp_path, signum, code) -> None:
    """SIGTERM is handled like SIGINT: the flight ends as interrupted, every file is written,
    no partial directory or temporary file is left, exit 128 + the signal number. (Without
    figures: an interrupt while they are drawn is test_ctrl_c_while_writing_the_results_keeps_the_run.)"""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "out"
    proc = start_run(out, "--set", "run.duration=60", "--no-figures", env={**os.environ, "TMPDIR": str(tmp)})
    assert wait_for(lambda: out.exists() and logging_steps(out))
    proc.send_signal(signum)
    stdout, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    [run] = run_dirs(out)
    meta = json.loads((run / "run.json").read_text())
    assert meta["status"] == "interrupted" and meta["files_missing"] == []
    assert stdout.startswith("interrupted (interrupted at t = ")
    assert meta["verdict"]["converged"] is False and meta["verdict"]["reason"].startswith("interrupted at t = ")
    assert 0 < pd.read_csv(run / "trajectories.csv")["time"].max() < 60.0
    assert not list(out.glob(".*.partial")) and not list(tmp.iterdir())  # no temporary files left


def test_stale_partial_directories_are_reported_and_removed(tmp_path, caplog) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / ".old-seed0.partial"
    stale.mkdir()
    (stale / OWNER_FILE).write_text(json.dumps({"pid": dead.pid, "host": os.uname().nodename}))
    (stale / "trajectories.csv").write_text("time\n")
    mine = tmp_path / ".live-seed0.partial"
    mine.mkdir()
    (mine / OWNER_FILE).write_text(json.dumps({"pid": os.getpid(), "host": os.uname().nodename}))
    with caplog.at_level(logging.WARNING, logger="uavform.orchestrator.runs.directory"):
        RunDirectory(tmp_path, "x", keep_partial=True).abandon()
        assert stale.exists()  # --keep-partial: reported only
        RunDirectory(tmp_path, "x").abandon()
    lines = [r.getMessage() for r in caplog.records if "stale partial" in r.getMessage()]
    assert len(lines) == 2 and all(".old-seed0.partial" in line and "\n" not in line for line in lines)
    assert "kept" in lines[0] and lines[1].startswith("removing 1 stale")
    assert not stale.exists() and mine.exists()  # a live process's partial run is left alone


def _create_and_finish(root: str) -> str:
    d = RunDirectory(Path(root), "race")
    d.write_json("run.json", {"pid": os.getpid()})  # a run directory is never empty when it is renamed
    return str(d.finish())


def test_concurrent_runs_get_distinct_directories(tmp_path) -> None:
    with multiprocessing.get_context("fork").Pool(8) as pool:
        finals = pool.map(_create_and_finish, [str(tmp_path)] * 200)
    assert len(set(finals)) == 200 and len(run_dirs(tmp_path)) == 200
    assert not list(tmp_path.glob(".*.partial"))


@pytest.mark.parametrize("out", ["file", "under_file", "/proc/uavform-out"])
def test_bad_out_is_a_one_line_error(tmp_path, capsys, out) -> None:
    """Checked before synthesis and flight: exit 2, one line naming --out, nothing written."""
    (tmp_path / "file").write_text("x")
    target = {"file": str(tmp_path / "file"), "under_file": str(tmp_path / "file" / "sub")}.get(out, out)
    assert main(["run", "--quiet", "--out", target, *SHORT]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("uavform: error: --out ") and target in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.slow
def test_ctrl_c_during_synthesis_stops_the_run(tmp_path) -> None:
    """A 10-UAV synthesis (several seconds of IPOPT): Ctrl-C stops the run with 130 and
    nothing is written (IPOPT would otherwise swallow it and the run go on). The synthesis
    comes before any file (the run directory after the pre-flight check): its cache miss,
    logged with -v, says it has started."""
    text = PAPER_SCENARIO.read_text()
    # 10 UAVs: the synthesis still lasts many seconds (13 s on a busy host), each IPOPT solve
    # less than with 20, and the run stops when the solve under way returns (20: up to 17 s).
    n = 10
    edges = [f"{{ receiver = {i}, sender = {1 + (i - 1) // 3 * 3} }}" for i in range(1, n + 1) if (i - 1) % 3]
    edges += [f"{{ receiver = {i}, sender = {i - 3} }}" for i in range(4, n + 1, 3)]
    body = text.split("[graph]")[0] + (
        f"[graph]\nuavs = {n}\ntheta = [1{', 0' * (n - 1)}]\nedges = [{', '.join(edges)}]\n\n"
        f"[formation]\ngroups = [{', '.join(['1'] * n)}]\noffsets = [{', '.join(['[0.0, 0.0]'] * n)}]\n\n"
        "[[leaders]]\nposition = [0.0, 0.0]\nvelocity = [1.0, 0.0]\n\n[synthesis]\nsolver = \"casadi\"\n")
    scenario = tmp_path / "big.toml"
    scenario.write_text(body)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "uavform", "-v", "run", str(scenario), "--quiet",
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    before = []
    for line in proc.stderr:  # line-buffered: each log line as it is written
        before.append(line)
        if "synthesis cache miss" in line:
            break
    assert before and "synthesis cache miss" in before[-1], "".join(before)
    time.sleep(1.0)  # inside the synthesis
    proc.send_signal(signal.SIGINT)
    stdout, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert not out.exists()


@pytest.mark.slow
def test_a_streamed_log_keeps_no_rows_and_summarises_by_chunks(short_run) -> None:
    """The run streamed its log (flight rows are not kept), and the summary over chunks of
    whole steps, with chunk boundaries anywhere, equals the summary over the whole frame."""
    traj = pd.read_csv(short_run.path / "trajectories.csv")
    meta = json.loads((short_run.path / "run.json").read_text())
    kwargs = dict(dimension=2, criterion=Criterion(5.0, 1.0, 0.1), limits=Limits((0.0, 20.0), 0.6109),
                  completed=True)
    whole = summary_table(traj, [], **kwargs)
    t_end, chunks = read_trajectories(short_run.path / "trajectories.csv", steps_per_chunk=97)
    chunked = summary_table(chunks, [], t_end=t_end, **kwargs)
    pd.testing.assert_frame_equal(whole, chunked)
    assert meta["files_missing"] == []
