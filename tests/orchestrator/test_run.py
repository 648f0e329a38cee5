"""``uavform run``: a short flight of the paper's scenario end to end (real FMUs, real sockets)."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from uavform.orchestrator.cli import main

FILES = ("trajectories.csv", "leaders.csv", "comms.csv", "nodes.csv", "summary.csv", "run.json",
         "gcs.tlog", *(f"tlogs/uav{i}.tlog" for i in range(1, 7)),
         "fig4_trajectories.png", "fig5_errors.png", "fig6_forces.png", "fig7_torques.png")


def uavform(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "uavform", *args], capture_output=True, text=True,
                          timeout=600)


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


SHORT = ("--set", "run.duration=2")


@pytest.mark.slow
def test_two_runs_same_seed_identical_and_never_overwritten(tmp_path, cli) -> None:
    """Also the verdict of a flight that completes but does not converge: 2 s from the spread
    starts leave errors far above the 5 cm tolerance and still moving: not settled, exit code 6. The first run is
    a real process, the second this one (without figures): the same files from two processes."""
    args = ("run", *SHORT, "--quiet", "--out", str(tmp_path))
    first = uavform(*args)
    second = subprocess.CompletedProcess(args, *cli(*args, "--no-figures"))
    assert first.returncode == 6, first.stderr
    assert second.returncode == 6, second.stderr
    a, b = tmp_path / "paper-seed0", tmp_path / "paper-seed0-2"
    assert first.stdout.startswith("completed, not settled (UAV ") and "(not settled)" in first.stdout
    assert len(first.stdout.splitlines()) == 1
    # 2 s are far below the predicted settling time: the pre-flight warning, in brackets, before the path
    assert first.stdout.rstrip().endswith(f" 0.05 m)]: {a}") and " [pre-flight: run.duration 2 s " in first.stdout
    for name in FILES:
        assert (a / name).is_file() and (b / name).is_file() is not name.endswith(".png"), name
    for name in ("trajectories.csv", "comms.csv", "summary.csv", "gcs.tlog"):  # gcs.tlog: unsigned
        assert sha(a / name) == sha(b / name), name
    # A fresh random signing key per run: the .tlogs' signatures differ (identical only with comms.key).
    assert sha(a / "tlogs" / "uav1.tlog") != sha(b / "tlogs" / "uav1.tlog")
    assert sorted(p.name for p in (a / "tlogs").iterdir()) == [f"uav{i}.tlog" for i in range(1, 7)]
    traj = pd.read_csv(a / "trajectories.csv")
    assert traj["time"].max() == pytest.approx(2.0) and sorted(traj["uav"].unique()) == [1, 2, 3, 4, 5, 6]
    meta = json.loads((a / "run.json").read_text())
    assert meta["status"] == "completed" and meta["seed"] == 0 and len(meta["fmu_sha256"]) == 64
    verdict = meta["verdict"]
    assert verdict["converged"] is False and verdict["reason"] in first.stdout
    assert verdict["worst_position_error"] >= verdict["tolerance"] == 0.05 and verdict["window"] == 2.0
    assert meta["scenario"]["comms"]["key"] is None and meta["gains"]["backend"] == "casadi"
    assert not list(tmp_path.glob(".*partial"))


@pytest.mark.parametrize("setting, needle", [
    ("run.duration=-1", "run.duration (set by override): must be > 0"),
    ("run.step=0", "run.step (set by override): must be > 0"),
    ("run.durationn=3", "run.durationn"),
])
def test_bad_scenarios_fail_before_anything_starts(tmp_path, capsys, setting, needle) -> None:
    assert main(["run", "--set", setting, "--out", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0]
    assert not any(tmp_path.iterdir())


def test_bad_set_syntax(tmp_path, cli) -> None:
    code, _, err = cli("run", "--set", "run.duration", "--out", str(tmp_path))
    assert code == 2 and "KEY=VALUE" in err


@pytest.mark.slow
def test_realtime_run_with_live_mavlink_output(tmp_path, cli) -> None:
    """--realtime takes about its duration in wall time; a plain pymavlink listener on
    --mavlink-out receives every UAV's HEARTBEAT, positions and attitude while it runs."""
    import threading
    from collections import Counter

    from pymavlink import mavutil

    listener = mavutil.mavlink_connection("udpin:127.0.0.1:0")
    port = listener.port.getsockname()[1]
    counts: Counter = Counter()
    systems: set[int] = set()
    done = threading.Event()

    def listen() -> None:
        while not done.is_set():
            msg = listener.recv_match(blocking=True, timeout=0.2)
            if msg is not None:
                counts[msg.get_type()] += 1
                if msg.get_type() == "GLOBAL_POSITION_INT":
                    systems.add(msg.get_srcSystem())

    thread = threading.Thread(target=listen, daemon=True)
    thread.start()
    # --no-figures: drawn after the flight (not paced, not streamed), they are not checked here
    # (test_two_runs_same_seed_identical_and_never_overwritten checks them).
    code, stdout, err = cli("run", "--realtime", "--mavlink-out", f"127.0.0.1:{port}", *SHORT,
                            "--quiet", "--no-figures", "--out", str(tmp_path))
    done.set()
    thread.join(timeout=5)
    listener.close()
    assert code == 6 and stdout.startswith("completed, not settled"), err
    meta = json.loads((tmp_path / "paper-seed0" / "run.json").read_text())
    assert meta["mode"] == "realtime"
    assert 1.95 <= meta["flight_wall_seconds"] < 3.5  # paced to the wall clock, within a step
    assert counts["HEARTBEAT"] >= 6 and counts["GPS_GLOBAL_ORIGIN"] >= 6 and counts["HOME_POSITION"] >= 6
    assert counts["LOCAL_POSITION_NED"] == counts["GLOBAL_POSITION_INT"] == counts["ATTITUDE"] == 6 * 21  # 10 Hz
    assert systems == {1, 2, 3, 4, 5, 6}


def test_bad_mavlink_out(tmp_path, capsys) -> None:
    assert main(["run", "--mavlink-out", "nowhere", "--out", str(tmp_path)]) == 2
    assert "HOST:PORT" in capsys.readouterr().err and not any(tmp_path.iterdir())


@pytest.mark.slow
def test_diverging_run_stops_with_its_status(tmp_path, cli) -> None:
    # A 20 m bound (instead of 1000 m) catches the diverging formation within seconds (2.71 s); the
    # pre-flight check, which refuses these gains (tests/orchestrator/test_preflight.py), is off.
    # --no-figures: they would cost three times the flight and do not depend on its status
    # (test_two_runs_same_seed_identical_and_never_overwritten checks them).
    code, stdout, err = cli("run", "--set", "synthesis.gain_scale=-1", "--set", "run.max_distance=20", "--quiet",
                            "--set", 'run.preflight="off"', "--no-figures", "--out", str(tmp_path))
    assert code == 1, err
    assert stdout.startswith("diverged (UAV ")
    meta = json.loads((tmp_path / "paper-seed0" / "run.json").read_text())
    assert meta["status"] == "diverged" and "UAV" in meta["message"]
    assert meta["verdict"]["converged"] is False and meta["verdict"]["reason"] == meta["message"]
    traj = pd.read_csv(tmp_path / "paper-seed0" / "trajectories.csv")
    assert 0 < traj["time"].max() < 60.0


def test_unreachable_graph_is_rejected_before_flight(tmp_path, capsys) -> None:
    assert main(["run", "--set", "graph.theta=[1, 0, 0, 0, 0, 0]", "--set",
                 'graph.edges=[{receiver = 3, sender = 1}, {receiver = 4, sender = 1}, '
                 '{receiver = 5, sender = 2}, {receiver = 6, sender = 2}]', "--out", str(tmp_path)]) == 2
    assert "cannot be reached" in capsys.readouterr().err and not any(tmp_path.iterdir())
