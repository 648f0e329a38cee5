"""The verdict's categories (orchestrator/runs/verdict.py): each judged on a synthetic per-UAV
summary whose numbers are set by hand, and a steady offset on a real flight against the
prediction of the linear model (orchestrator/analysis/steady_offset.py); the exit code of
each category (``uavform run``)."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from uavform.orchestrator.analysis.steady_offset import SteadyPrediction, steady_prediction
from uavform.orchestrator.cli.exit_codes import FLIGHT_EXITS
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.runs.verdict import CATEGORIES, Criterion, category_of, verdict, verdict_line
from uavform.orchestrator.scenario import load_scenario

CRITERION = Criterion(window=10.0, tolerance=0.05, oscillation_tolerance=0.1)


def summary(**columns: list[float]) -> pd.DataFrame:
    """Two UAVs' summary rows: steady, converged numbers unless ``columns`` say otherwise."""
    rows = {"uav": [1, 2], "max_position_error_window": [0.01, 0.02], "command_std_window": [0.001, 0.002],
            "command_peak_share_window": [0.1, 0.1], "command_peak_frequency_window": [0.5, 0.5],
            "steady_offset_window": [0.005, 0.01], "position_error_drift_window": [0.0001, 0.0002],
            "mean_ex_window": [0.005, 0.01], "mean_ey_window": [0.0, 0.0], "messages_lost_by_os": [0, 0]}
    rows.update(columns)
    return pd.DataFrame(rows)


def test_converged() -> None:
    v = verdict(summary(), "completed", "", CRITERION)
    assert (v.category, v.converged, v.reason) == ("converged", True, "")
    assert v.line("completed") == "completed, converged"


def test_a_constant_error_is_a_steady_offset_with_its_prediction_and_residual() -> None:
    s = summary(max_position_error_window=[0.26, 0.16], steady_offset_window=[0.25, 0.15],
                mean_ex_window=[-0.24, -0.15], mean_ey_window=[-0.07, 0.0], position_error_drift_window=[0.004, 0.015])
    predicted = np.array([[-0.23, -0.05], [-0.15, 0.01]])
    v = verdict(s, "completed", "", CRITERION, SteadyPrediction(predicted, ("delay 0.1 s",)))
    assert v.category == "steady offset" and not v.converged
    assert (v.steady_offset, v.steady_offset_uav) == (0.25, 1)
    assert v.predicted_offset == pytest.approx(math.hypot(0.23, 0.05))
    assert v.offset_residual == pytest.approx(max(math.hypot(0.01, 0.02), 0.01))  # UAV 1's, UAV 2's
    assert "a steady offset of 0.25 m" in v.reason and "predicted 0.235 m from delay 0.1 s" in v.reason
    assert v.as_dict()["prediction"]["offsets"] == predicted.tolist()
    assert verdict(s, "completed", "", CRITERION).predicted_offset is None  # no prediction given
    none = verdict(s, "completed", "", CRITERION, SteadyPrediction(np.zeros((2, 2)), (), ("links differ",)))
    assert none.predicted_offset == 0.0 and "none predicted (links differ)" in none.reason


def test_an_error_still_moving_is_not_settled_also_with_the_transient_s_large_commands() -> None:
    # a tenth of the offset is the bound of the drift: 0.026 m of a 0.25 m offset is beyond it
    s = summary(max_position_error_window=[0.3, 0.02], steady_offset_window=[0.25, 0.01],
                position_error_drift_window=[0.026, 0.0001], command_std_window=[0.8, 0.001],
                command_peak_share_window=[0.3, 0.1])
    v = verdict(s, "completed", "", CRITERION)
    assert v.category == "not settled" and "still drifting 0.026 m (not settled)" in v.reason
    steady = verdict(summary(max_position_error_window=[0.3, 0.02], steady_offset_window=[0.25, 0.01],
                             position_error_drift_window=[0.024, 0.0001]), "completed", "", CRITERION)
    assert steady.category == "steady offset"


def test_a_periodic_command_is_oscillating_whatever_the_errors() -> None:
    s = summary(max_position_error_window=[0.3, 0.02], position_error_drift_window=[0.2, 0.0001],
                command_std_window=[2.0, 0.001], command_peak_share_window=[0.9, 0.1],
                command_peak_frequency_window=[1.8, 0.5])
    v = verdict(s, "completed", "", CRITERION)
    assert (v.category, v.limit_cycle_hz) == ("oscillating", 1.8) and "a limit cycle at 1.8 Hz" in v.reason
    assert "2 of 2" not in v.reason and "; 1 of 2" not in v.reason


def test_a_broadband_fluctuation_with_steady_errors_is_oscillating_without_a_frequency() -> None:
    s = summary(command_std_window=[0.3, 0.001], command_peak_share_window=[0.1, 0.1])
    v = verdict(s, "completed", "", CRITERION)
    assert v.category == "oscillating" and v.limit_cycle_hz is None and "aperiodic command fluctuation" in v.reason


@pytest.mark.parametrize("status", ["diverged", "interrupted"])
def test_a_flight_that_stopped_is_its_status(status: str) -> None:
    v = verdict(summary(), status, "UAV 3: below the ground at t = 2 s", CRITERION)
    assert v.category == status and not v.converged
    assert v.line(status) == f"{status} (UAV 3: below the ground at t = 2 s)"


def test_every_category_has_an_exit_code_and_an_old_verdict_reads() -> None:
    assert set(FLIGHT_EXITS) == set(CATEGORIES) - {"interrupted"}
    assert len(set(FLIGHT_EXITS.values())) == len(FLIGHT_EXITS) and FLIGHT_EXITS["converged"] == 0
    assert category_of({"converged": False, "reason": "x"}) == "not converged"  # a run.json before categories
    assert verdict_line("completed", {"converged": False, "reason": "x"}) == "completed, not converged (x)"
    assert verdict_line("completed", None) == "completed, no verdict"


@pytest.mark.slow  # an 8 s flight
def test_a_steady_wind_is_a_steady_offset_as_predicted_in_flight(tmp_path, cli) -> None:
    """Static leaders in a 4 m/s east wind, every UAV started at its planned position plus the
    offset the model predicts for it: the flight holds it, the verdict is a steady offset
    whose prediction comes from the steady wind, residual within 2 % of the offset, exit 4."""
    static = {"wind.steady": "[4, 0, 0]", "leaders[0].velocity": "[0, 0]", "leaders[1].velocity": "[0, 0]",
              "run.initial_spread": "0", "run.duration": "8", "run.verdict_window": "4"}
    base = load_scenario(None, static)
    Kr, Kc, _ = flight_gains(base)
    prediction = steady_prediction(base, Kr, Kc)
    assert prediction.causes == ("steady wind",) and prediction.unpredicted == ()
    plan = base.formation
    starts = [list(np.asarray(plan.leaders[plan.groups[i - 1] - 1].position) + plan.offset(i) + prediction.offset(i))
              for i in range(1, 7)]
    code, out, err = cli("run", *(a for k, v in static.items() for a in ("--set", f"{k}={v}")),
                         "--set", f"run.initial_positions={json.dumps(starts)}", "--quiet", "--no-figures",
                         "--out", str(tmp_path))
    assert code == 4, err
    assert out.startswith("completed, steady offset (UAV ") and "from steady wind" in out
    judged = json.loads((tmp_path / "paper-seed0" / "run.json").read_text())["verdict"]
    worst = float(np.linalg.norm(prediction.offsets, axis=1).max())
    assert judged["category"] == "steady offset" and judged["steady_offset"] == pytest.approx(worst, rel=0.02)
    assert judged["offset_residual"] < 0.02 * worst
    assert judged["prediction"]["causes"] == ["steady wind"]


def test_the_delay_lag_is_predicted_for_uniform_links_only() -> None:
    base = load_scenario(None, {"comms.default.delay": "0.1"})
    Kr, Kc, _ = flight_gains(base)
    p = steady_prediction(base, Kr, Kc)
    assert p.causes == ("delay 0.1 s",)
    lag = np.linalg.norm(p.offsets, axis=1)
    assert lag.max() == pytest.approx(0.244, abs=2e-3)  # 2.44 m per s of delay (docs/sweeps.md)
    assert np.allclose(steady_prediction(load_scenario(None, {"comms.default.delay": "0.2"}), Kr, Kc).offsets,
                       2 * p.offsets)  # linear in the delay
    predicted = steady_prediction(load_scenario(None, {"comms.default.delay": "0.1",
                                                        "controller.compensation": '"predict"'}), Kr, Kc)
    assert not predicted.causes and not predicted.offsets.any()
    mixed = load_scenario(None, {"comms.default.delay": "0.1",
                                 "comms.links": '[{sender = 1, receiver = 2, delay = 0.3}]'})
    unequal = steady_prediction(mixed, Kr, Kc)
    assert not unequal.causes and "links' mean ages differ (0.1 to 0.3 s)" in unequal.unpredicted[0]
