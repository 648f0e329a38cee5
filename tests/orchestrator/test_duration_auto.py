"""``run.duration = "auto"`` (orchestrator/analysis/preflight.py ``auto_duration``): a flight as
long as the predicted settling time needs, recorded in run.json; refused on a loop that does not
settle; a duration shorter than the settling time warns (tests/orchestrator/analysis/test_preflight.py)."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from uavform.orchestrator.scenario import ScenarioError, load_scenario
from uavform.orchestrator.scenario.bounds import AUTO_DURATION_LIMIT, AUTO_DURATION_MARGIN

AUTO = ("--set", 'run.duration="auto"')


@pytest.mark.slow  # a 14 s flight
def test_auto_flies_the_predicted_settling_time_and_the_window(tmp_path, cli) -> None:
    code, out, err = cli("run", *AUTO, "--set", "run.tolerance=1.0", "--set", "run.verdict_window=2", "--quiet",
                         "--no-figures", "--out", str(tmp_path))
    assert code == 0 and out.startswith("completed, converged: "), err
    meta = json.loads((tmp_path / "paper-seed0" / "run.json").read_text())
    settle = meta["preflight"]["predicted_settling_time"]
    assert 5.0 < settle < 15.0  # ln(e0 / 1 m) / |alpha|: e0 about 2.8 m, |alpha| about 0.11 1/s
    expected = math.ceil(AUTO_DURATION_MARGIN * settle + 2.0)
    assert meta["duration"] == {"seconds": pytest.approx(expected), "auto": True}
    assert meta["scenario"]["run"]["duration_auto"] is True  # the scenario as requested
    times = pd.read_csv(tmp_path / "paper-seed0" / "trajectories.csv", usecols=["time"])["time"]
    assert times.iloc[-1] == pytest.approx(expected, abs=0.011)
    assert meta["verdict"]["window"] == 2.0 and not meta["preflight"]["warnings"]


def test_auto_needs_a_loop_that_settles(tmp_path, cli) -> None:
    code, out, err = cli("run", *AUTO, "--set", "synthesis.gain_scale=-1", "--set", 'run.preflight="off"',
                         "--out", str(tmp_path / "out"))
    assert code == 2 and out == "", err
    (line,) = err.strip().splitlines()
    assert line.startswith("uavform: error: ") and 'run.duration = "auto": the closed loop is not stable' in line
    assert not (tmp_path / "out").exists()


def test_the_word_is_auto_and_it_is_checked_as_the_longest_flight() -> None:
    with pytest.raises(ScenarioError, match='run.duration.*expected a number or \'auto\', got string "long"'):
        load_scenario(None, {"run.duration": '"long"'})
    run = load_scenario(None, {"run.duration": '"auto"'}).run
    assert run.duration_auto and run.duration == AUTO_DURATION_LIMIT
    assert not load_scenario(None, {}).run.duration_auto
