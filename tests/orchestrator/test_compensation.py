"""Delay compensation on a real flight (FMUs, signed MAVLink over UDP): with a uniform 0.1 s
delay the paper's law keeps a steady lag (controller/delay.py); "predict" removes most of it."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from uavform.controller.delay import steady_delay_lag
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import load_scenario

DELAY = 0.1  # s, on every link


def steady_errors(tmp_path, compensation: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(mean position error (ex, ey) over the last 5 s of a 30 s flight, the predicted steady
    lag), N x 2 each, m, ENU."""
    scenario = load_scenario(None, {"run.duration": "30", "comms.default.delay": str(DELAY), "seed": str(seed),
                                    "controller.compensation": f'"{compensation}"'})
    # The trajectory alone: the tlogs, the ground-station stream and the other files are not
    # read here (the flight is the same, bit for bit: lockstep); ~15 % of a 30 s flight's CPU.
    run = run_scenario(scenario, tmp_path / compensation, figures=False, keep=("trajectories.csv",))
    assert run.status == "completed"
    traj = pd.read_csv(run.path / "trajectories.csv", usecols=["time", "uav", "ex", "ey"])
    last = traj[traj["time"] >= 25.0].groupby("uav")[["ex", "ey"]].mean()
    Kr, Kc, _ = flight_gains(scenario)
    velocities = np.array([scenario.formation.leaders[g - 1].velocity for g in scenario.formation.groups])
    lag = steady_delay_lag(scenario.graph, Kr, Kc, velocities, DELAY)
    return last[["ex", "ey"]].to_numpy(), lag


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3])
def test_predict_removes_most_of_the_steady_lag(tmp_path, seed: int) -> None:
    """30 s from the spread starts leave a transient of several cm in both flights; it is
    nearly the same in both, so their difference is the lag that compensation removed."""
    lagging, predicted = steady_errors(tmp_path, "none", seed)
    compensated, _ = steady_errors(tmp_path, "predict", seed)
    removed = lagging - compensated
    assert np.linalg.norm(removed - predicted, axis=1) == pytest.approx(0.0, abs=0.25 * np.linalg.norm(predicted, axis=1).min())
    assert np.all(np.linalg.norm(compensated, axis=1) < 0.5 * np.linalg.norm(lagging, axis=1))
