"""orchestrator/runs/verdict.py on real short flights of the paper's scenario (real FMUs, real
sockets): converged, and a limit cycle that completes with small position errors but is not
converged (the verdict's arithmetic on synthetic trajectories: test_statistics.py)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from uavform.comms.network import CommsNetwork
from uavform.orchestrator.cosim.master import fly
from uavform.orchestrator.runs.verdict import Criterion, verdict
from uavform.orchestrator.runs.statistics import Limits, summary_table
from uavform.orchestrator.runs.csv_files import trajectories_frame
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.scenario import load_scenario

# The conftest's short_run: 20 s, judged over the last 5 s with a 1 m tolerance.
SHORT = {"run.duration": "20", "run.verdict_window": "5", "run.tolerance": "1.0"}


@pytest.fixture(scope="module")
def limit_cycle(tiltrotor_fmu):
    """Six times the designed gains, 20 s judged over the last 5 s: the fast outer loop against
    the inner loops' lag (tilt, attitude) settles into a sustained oscillation of the commands
    within the first seconds. Flown with the master directly (no result files or figures: the
    files of a not converged run are checked by tests/orchestrator/test_run.py)."""
    scenario = load_scenario(None, {**SHORT, "synthesis.gain_scale": "6"})
    graph = scenario.graph
    Kr, Kc, _ = flight_gains(scenario)
    r = scenario.run
    with CommsNetwork(**scenario.network_kwargs()) as net:
        flight = fly(tiltrotor_fmu, graph, Kr, Kc, scenario.formation, net, scenario.initial_positions(),
                     duration=r.duration, step=r.step, altitude=r.altitude, max_distance=r.max_distance,
                     plant_parameters=scenario.plant_parameters())
        records = net.records()
    criterion = Criterion.of(r)
    plant = scenario.plant_parameters()
    summary = summary_table(trajectories_frame(flight.array()), records.link_rows(), dimension=2,
                            criterion=criterion, limits=Limits(scenario.saturation.propeller_force,
                                                               plant["tilt_ref_limit"]),
                            completed=flight.status == "completed")
    return flight, summary, verdict(summary, flight.status, flight.message, criterion)


@pytest.mark.slow
def test_converged_flight(short_run) -> None:
    v = short_run.verdict
    assert short_run.status == "completed" and v.converged and v.reason == "" and v.category == "converged"
    assert short_run.line == f"completed, converged: {short_run.path}"
    meta = json.loads((short_run.path / "run.json").read_text())
    assert meta["status"] == "completed" and meta["verdict"] == v.as_dict()
    assert (meta["verdict"]["window"], meta["verdict"]["tolerance"], meta["verdict"]["oscillation_tolerance"]) \
        == (5.0, 1.0, 0.1)
    summary = pd.read_csv(short_run.path / "summary.csv")
    assert summary["converged"].all()
    worst = summary.loc[summary["max_position_error_window"].idxmax()]
    assert v.worst_position_error == pytest.approx(worst["max_position_error_window"])
    assert v.worst_position_error < 1.0 and v.worst_position_error_uav == worst["uav"]
    assert v.worst_command_std == pytest.approx(summary["command_std_window"].max())
    assert v.worst_command_std < 0.1
    # Errors shrink from the spread starts; the window's maximum is the last 5 s's.
    traj = pd.read_csv(short_run.path / "trajectories.csv")
    uav1 = traj[traj["uav"] == 1]
    err = np.hypot(uav1["ex"], uav1["ey"]).to_numpy()
    assert err[0] > 1.0 > summary.loc[0, "max_position_error_window"]
    in_window = uav1["time"].to_numpy() >= 15.0 - 1e-9
    assert summary.loc[0, "max_position_error_window"] == pytest.approx(err[in_window].max())
    for col in ("force_saturation_fraction", "tilt_saturation_fraction", "force_saturation_fraction_after_5s",
                "tilt_saturation_fraction_after_5s"):
        assert summary[col].between(0.0, 1.0).all(), col


@pytest.mark.slow
def test_limit_cycle_completes_but_is_not_converged(limit_cycle, short_run) -> None:
    flight, summary, v = limit_cycle
    assert flight.status == "completed" and not v.converged and v.category == "oscillating"
    assert v.reason.startswith("UAV ") and "(sustained oscillation: a limit cycle at" in v.reason
    assert v.limit_cycle_hz is not None and v.limit_cycle_hz > 1.0
    assert short_run.verdict.limit_cycle_hz is None
    assert "over the last 5 s >= 0.1 m/s^2" in v.reason
    assert v.worst_command_std > 10 * short_run.verdict.worst_command_std and v.worst_command_std >= 0.1
    assert not summary["converged"].any()
    # The positions alone would pass (within the 1 m tolerance): only the commands' std tells.
    assert (summary["max_position_error_window"] < 1.0).all()
