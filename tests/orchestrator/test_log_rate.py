"""``run.log_rate``: the trajectory is logged every k-th step, the metrics still use every step."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import ScenarioError, load_scenario

#: 2 s judged with a 2.2 m tolerance: some UAVs settle within it mid-flight, at a time between
#: two 10 Hz samples (the second test), so the summaries compared in the first carry settling
#: times of 10 ms resolution as well as the other metrics.
SHORT = {"run.duration": "2", "run.verdict_window": "1", "run.tolerance": "2.2"}
#: What the tests read: the files that log_rate decimates (and run.json, summary.csv).
KEEP = ("trajectories.csv", "leaders.csv")


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """The same flight logged at every step and at 10 Hz (run.log_rate = 10), flown once for
    both tests (they only read the run directories)."""
    root = tmp_path_factory.mktemp("log_rate")
    full = run_scenario(load_scenario(None, SHORT), root / "full", figures=False, keep=KEEP)
    thin = run_scenario(load_scenario(None, {**SHORT, "run.log_rate": "10"}), root / "thin", figures=False, keep=KEEP)
    return full, thin


@pytest.mark.slow
def test_log_rate_decimates_the_files_not_the_metrics(flights) -> None:
    full, thin = flights
    rows_full = pd.read_csv(full.path / "trajectories.csv")
    rows_thin = pd.read_csv(thin.path / "trajectories.csv")
    assert sorted(rows_full["time"].unique())[:3] == pytest.approx([0.0, 0.01, 0.02])
    times = sorted(rows_thin["time"].unique())
    assert times == pytest.approx([0.1 * k for k in range(21)])  # 10 Hz from t = 0 to 2 s
    # the decimated rows are exactly the full log's rows at those times
    same = rows_full[rows_full["time"].round(6).isin([round(t, 6) for t in times])].reset_index(drop=True)
    pd.testing.assert_frame_equal(same, rows_thin)
    leaders = pd.read_csv(thin.path / "leaders.csv")
    assert sorted(leaders["time"].unique()) == pytest.approx(times)
    # metrics and verdict from every step: identical whatever the rate
    assert (full.path / "summary.csv").read_bytes() == (thin.path / "summary.csv").read_bytes()
    verdicts = [json.loads((o.path / "run.json").read_text())["verdict"] for o in (full, thin)]
    assert verdicts[0] == verdicts[1]


@pytest.mark.slow
def test_a_decimated_summary_differs_from_one_of_the_decimated_file(flights) -> None:
    """The summary is not recomputed from the 10 Hz file: its settling time has 10 ms
    resolution, which a 10 Hz log cannot give."""
    _, thin = flights
    settle = pd.read_csv(thin.path / "summary.csv")["settling_time"]
    settle = settle[np.isfinite(settle)]  # inf: never settled
    assert not settle.empty
    assert any(abs(s * 10 - round(s * 10)) > 1e-6 for s in settle), settle.tolist()


@pytest.mark.parametrize("value", ["3", "0", "-10", "200", "1000"])
def test_log_rate_must_divide_the_step_rate(value: str) -> None:
    with pytest.raises(ScenarioError, match=r"run\.log_rate .*divide the step rate 1 / run\.step = 100 Hz"):
        load_scenario(None, {"run.log_rate": value})


def test_log_rate_default_logs_every_step() -> None:
    s = load_scenario(None)
    assert s.run.log_rate is None and s.run.log_every == 1
    assert load_scenario(None, {"run.log_rate": "25"}).run.log_every == 4
