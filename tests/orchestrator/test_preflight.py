"""The pre-flight check in ``uavform run`` and ``uavform sweep`` (run.preflight): a refused loop
exits 2 with one line and writes nothing; "warn" flies with the warning in run.json and the
printed line; "off" skips it. The flights are 1 s long."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

#: The paper's scenario with inner loops slowed to 20 rad/s, flown with the published gains
#: (model-plant margin 9.41 ms), and 30 ms on every link: refused.
SLOW = ("--set", "plant.tilt_ref_bandwidth=20", "--set", 'synthesis.gains="paper"')
REFUSED = (*SLOW, "--set", "comms.default.delay=0.03")
SHORT = ("--set", "run.duration=1", "--no-figures", "--quiet")


def one_error_line(code: int, out: str, err: str) -> str:
    lines = err.strip().splitlines()
    assert code == 2 and out == "" and len(lines) == 1 and lines[0].startswith("uavform: error: "), err
    assert "pre-flight: " in lines[0]
    return lines[0]


def test_a_delay_above_the_margin_is_refused_and_nothing_is_written(tmp_path, cli) -> None:
    out = tmp_path / "out"
    line = one_error_line(*cli("run", *REFUSED, "--out", str(out)))
    assert "the delay margin with the plant model is 9.41 ms, below the largest link delay 30 ms " \
           "(comms.default.delay)" in line and line.endswith('set run.preflight = "warn" to fly anyway')
    assert not out.exists()


@pytest.mark.parametrize("overrides", [("--set", "synthesis.gain_scale=-1"),
                                       (*SLOW, "--set", "plant.tilt_ref_bandwidth=18")])
def test_an_unstable_loop_is_refused_as_unstable(tmp_path, cli, overrides) -> None:
    out = tmp_path / "out"
    line = one_error_line(*cli("run", *overrides, "--out", str(out)))
    assert "the loop with the plant model is unstable without delay" in line
    assert not out.exists()


@pytest.mark.slow
def test_warn_flies_with_the_warnings_in_run_json_and_the_line(tmp_path, cli) -> None:
    code, stdout, err = cli("run", *REFUSED, *SHORT, "--set", 'run.preflight="warn"', "--out", str(tmp_path))
    assert code == 6, err  # flown: 1 s does not settle
    meta = json.loads((tmp_path / "paper-seed0" / "run.json").read_text())
    check = meta["preflight"]
    assert check["mode"] == "warn" and check["stable"] is True
    assert check["delay_margin"] == pytest.approx(0.0094, abs=5e-4) and check["largest_delay"] == 0.03
    margin, duration = check["warnings"]
    assert margin == check["refusal"] and "below the largest link delay 30 ms" in margin
    assert duration.startswith("pre-flight: run.duration 1 s is shorter than the predicted settling time")
    (line,) = stdout.splitlines()
    assert f"[{margin}] [{duration}]: {tmp_path / 'paper-seed0'}" in line
    assert meta["timings_seconds"]["preflight"] < 1.0


@pytest.mark.slow
def test_off_skips_the_check(tmp_path, cli, caplog) -> None:
    code, stdout, err = cli("run", *REFUSED, *SHORT, "--set", 'run.preflight="off"', "--out", str(tmp_path))
    assert code == 6, err  # not settled
    meta = json.loads((tmp_path / "paper-seed0" / "run.json").read_text())
    assert meta["preflight"] is None
    assert "pre-flight" not in stdout + err + caplog.text


def test_a_sweep_with_a_refused_point_is_refused_before_any_run(tmp_path, cli) -> None:
    out = tmp_path / "sweep"
    line = one_error_line(*cli("sweep", *SLOW, "--set", "run.duration=1",
                               "--grid", "comms.default.delay=0,0.005,0.03,0.05", "--quiet", "--out", str(out)))
    assert line.startswith("uavform: error: sweep run 2 (comms.default.delay=0.03, seed 0): pre-flight: the delay "
                           "margin with the plant model is 9.41 ms, below the largest link delay 30 ms")
    assert "(1 more point(s) refused)" in line
    assert not out.exists()


@pytest.mark.slow
def test_a_warned_sweep_flies_with_the_warnings_in_each_run_json(tmp_path, cli, caplog) -> None:
    code, stdout, err = cli("sweep", *SLOW, "--set", "run.duration=1",
                            "--set", 'run.preflight="warn"', "--grid", "comms.default.delay=0,0.03",
                            "--quiet", "--no-plots", "--workers", "1", "--out", str(tmp_path))
    assert code == 0 and "2 of 2 runs" in stdout, err
    runs = Path(tmp_path, "paper-sweep", "runs")
    first, second = (json.loads((runs / f"{k:05d}" / "run.json").read_text())["preflight"] for k in (0, 1))
    assert first["refusal"] is None and second["refusal"] in second["warnings"]
    assert all(w.startswith("pre-flight: run.duration 1 s") for w in first["warnings"])
    logged = [r.getMessage() for r in caplog.records if "pre-flight" in r.getMessage()]
    assert len(logged) == 1 and logged[0].startswith("2 of 2 sweep runs fly with pre-flight warnings"), logged
