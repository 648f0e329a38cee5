"""orchestrator/sweeps/rows.py: a sweep row is the worst case of a run's per-UAV summary (real
run: the short_run fixture)."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from uavform.orchestrator.sweeps.rows import METRICS, failed_row, sweep_columns, sweep_row


@pytest.mark.slow
def test_row_from_a_real_run(short_run) -> None:
    summary = pd.read_csv(short_run.path / "summary.csv")
    meta = json.loads((short_run.path / "run.json").read_text())
    row = sweep_row(3, {"comms.default.delay": 0.05}, 7, summary, meta)
    assert list(row) == sweep_columns(["comms.default.delay"])
    assert row["run"] == 3 and row["seed"] == 7 and row["comms.default.delay"] == 0.05
    assert row["status"] == "completed" and row["converged"] == meta["verdict"]["converged"]
    assert row["max_rms_position_error"] == summary["rms_position_error"].max()
    assert row["min_separation"] == summary["min_separation"].min()
    assert row["messages_sent"] == summary["messages_sent"].sum()
    assert all(source in summary for source, _ in METRICS.values()), "a metric names no summary column"


@pytest.mark.slow
def test_a_uav_that_never_settles_makes_the_settling_time_inf(short_run) -> None:
    """inf (never settled) is the worst; NaN (no value) leaves the run without one."""
    summary = pd.read_csv(short_run.path / "summary.csv")
    meta = json.loads((short_run.path / "run.json").read_text())
    summary.loc[0, "settling_time"] = math.inf
    assert sweep_row(0, {}, 0, summary, meta)["max_settling_time"] == math.inf
    summary.loc[0, "settling_time"] = math.nan
    assert math.isnan(sweep_row(0, {}, 0, summary, meta)["max_settling_time"])


def test_failed_row() -> None:
    row = failed_row(1, {"a.b": 2}, 0, "FMU refused the step\ntraceback...")
    assert list(row) == sweep_columns(["a.b"])
    assert row["status"] == "failed" and row["converged"] is False and row["reason"] == "FMU refused the step"
    assert all(math.isnan(row[c]) for c in METRICS)
