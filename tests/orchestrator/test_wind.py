"""The steady wind ([wind] steady): validated, on the FMUs' wind inputs, and the offset it leaves
equal to the linear prediction of Eq. 6 (controller/closed_loop.steady_error)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from uavform.controller.closed_loop import closed_loop, steady_error
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import ScenarioError, load_scenario


def test_calm_by_default_and_three_components() -> None:
    assert load_scenario(None).wind.steady == (0.0, 0.0, 0.0) and load_scenario(None).wind.calm
    wind = load_scenario(None, {"wind.steady": "[5, -1.5, 0.25]"}).wind
    assert wind.steady == (5.0, -1.5, 0.25) and not wind.calm


@pytest.mark.parametrize("value, message", [
    ("[5, 0]", "wind.steady (set by override): expected 3 numbers [east, north, up] (m/s, ENU), got 2"),
    ("[5, 0, 0, 0]", "expected 3 numbers [east, north, up]"),
    ("[500, 0, 0]", "wind.steady[0] (set by override): must be in [-100, 100] m/s"),
    ("[0, -101, 0]", "wind.steady[1] (set by override): must be in [-100, 100] m/s"),
    ("[nan, 0, 0]", "wind.steady[0]"),
    ('"east"', "wind.steady (set by override): expected an array of numbers"),
    ("[1, 2, true]", "wind.steady[2]"),
])
def test_bad_winds_are_one_line_errors(value: str, message: str) -> None:
    with pytest.raises(ScenarioError) as raised:
        load_scenario(None, {"wind.steady": value})
    assert message in str(raised.value) and "\n" not in str(raised.value), str(raised.value)


def test_an_unknown_wind_key_is_refused() -> None:
    with pytest.raises(ScenarioError, match="wind.gust"):
        load_scenario(None, {"wind.gust": "1"})


@pytest.mark.slow  # a 12 s flight (and a calm one)
@pytest.mark.parametrize("plants", [{}, {"plant.uav.3.drag": "0.5", "plant.uav.3.assumed.drag": "0.25"}],
                         ids=["common", "UAV 3 draggier"])
def test_a_steady_wind_leaves_the_predicted_offset(plants: dict[str, str], tmp_path) -> None:
    """5 m/s east with static leaders, every UAV started at its planned position plus the
    predicted offset: the position errors hold at xi~ = -A^-1 B Omega, Omega_i = (c_d,i / m_i) w per
    UAV, within 2 % (common plant: 0.34 m on the leader-informed UAVs 1-2, 1.22 m on their
    followers); a per-UAV drag ([plant.uav.3]) acts on that UAV alone, whatever its inner loop assumes."""
    wind = (5.0, 0.0, 0.0)
    static = {"wind.steady": "[5, 0, 0]", "leaders[0].velocity": "[0, 0]", "leaders[1].velocity": "[0, 0]",
              "run.initial_spread": "0", "run.duration": "12", **plants}
    base = load_scenario(None, static)
    Kr, Kc, _ = flight_gains(base)
    loop = closed_loop(base.graph, base.design_weights(), Kr, Kc)
    uavs = range(1, base.graph.N + 1)
    omega = np.concatenate([[base.plant_parameters(i)["drag"] / base.plant_parameters(i)["mass"] * wind[0], 0.0]
                            for i in uavs])
    predicted = steady_error(loop, omega).reshape(base.graph.N, 4)[:, :2]
    if not plants:
        assert predicted[0, 0] == pytest.approx(0.344, abs=2e-3) and predicted[2, 0] == pytest.approx(1.222, abs=2e-3)
    plan = base.formation
    planned = {i: np.asarray(plan.leaders[plan.groups[i - 1] - 1].position) + plan.offset(i)
               for i in uavs}  # static leaders: the planned positions at any t
    starts = [list(planned[i] + predicted[i - 1]) for i in uavs]
    scenario = load_scenario(None, {**static, "run.initial_positions": json.dumps(starts)})
    outcome = run_scenario(scenario, tmp_path, figures=False)
    assert outcome.status == "completed"
    traj = pd.read_csv(outcome.path / "trajectories.csv")
    held = traj[traj["time"] >= 6.0].groupby("uav")[["ex", "ey"]].mean().to_numpy()
    assert held[:, 0] == pytest.approx(predicted[:, 0], rel=0.02)
    assert np.all(np.abs(held[:, 1]) < 0.02 * np.abs(predicted[:, 0]))
    if plants:
        return
    # calm, the same start drifts back to the formation: the offset is the wind's
    calm = load_scenario(None, {**static, "wind.steady": "[0, 0, 0]", "run.initial_positions": json.dumps(starts)})
    back = pd.read_csv(run_scenario(calm, tmp_path / "calm", figures=False).path / "trajectories.csv")
    assert np.all(np.abs(back[back["time"] >= 11.0].groupby("uav")["ex"].mean().to_numpy()) < 0.3 * predicted[:, 0])


def test_a_gust_profile_and_its_errors() -> None:
    gust = load_scenario(None, {"wind.gusts": '[{start = 2, duration = 4, amplitude = [0, 4, 0], uavs = [5]}]'}
                         ).wind.gusts[0]
    assert [gust.profile(t) for t in (1.99, 2.0, 4.0, 6.0)] == [0.0, 0.0, pytest.approx(1.0), 0.0]
    assert gust.profile(3.0) == pytest.approx(0.5) and gust.uavs == (5,)
    for text, message in [('{start = 2, duration = 0, amplitude = [0, 4, 0]}', "must be > 0 s"),
                          ('{start = 2, duration = 4, amplitude = [0, 4]}', "expected 3 numbers"),
                          ('{start = 2, duration = 4, amplitude = [0, 4, 0], uavs = [9]}', "UAV 9 does not exist"),
                          ('{duration = 4, amplitude = [0, 4, 0]}', "start (set by override): required key"),
                          ('{start = 2, duration = 4, amplitude = [0, 400, 0]}', "must be in [-100, 100] m/s")]:
        with pytest.raises(ScenarioError) as raised:
            load_scenario(None, {"wind.gusts": f"[{text}]"})
        assert message in str(raised.value) and "\n" not in str(raised.value), str(raised.value)


def test_the_field_adds_the_gusts_to_the_steady_wind() -> None:
    from uavform.orchestrator.cosim.disturbances import DisturbanceField

    wind = load_scenario(None, {"wind.steady": "[1, 0, 0]", "wind.gusts": '[{start = 0, duration = 2, '
                                'amplitude = [0, 4, 0], uavs = [2]}, {start = 0, duration = 2, amplitude = [2, 0, 0]}]'}
                         ).wind
    field = DisturbanceField((), [1, 2, 3, 4, 5, 6], 2, wind.gusts, wind.steady)
    field.at(1.0)  # both gusts at their peak
    assert field.wind.tolist() == [[3, 0, 0], [3, 4, 0]] + [[3, 0, 0]] * 4 and field.has_gusts
    field.at(2.0)  # over: the steady wind alone
    assert field.wind.tolist() == [[1, 0, 0]] * 6


@pytest.mark.slow  # an 8 s flight
def test_a_gust_on_one_uav_pushes_it_and_its_followers_less(tmp_path) -> None:
    """Static leaders, every UAV started at its planned position: a 4 m/s gust of 2 s on UAV 5
    moves UAV 5 (its drag, (c_d/m) w = 0.4 m/s^2 at the peak) far more than UAV 3, which it does
    not reach; after it, UAV 5 comes back (slowly: the slowest closed-loop mode is about 9 s)."""
    base = {"leaders[0].velocity": "[0, 0]", "leaders[1].velocity": "[0, 0]", "run.initial_spread": "0",
            "run.duration": "8"}
    plan = load_scenario(None, base).formation
    starts = [list(np.asarray(plan.leaders[plan.groups[i - 1] - 1].position) + plan.offset(i)) for i in range(1, 7)]
    scenario = load_scenario(None, {**base, "run.initial_positions": json.dumps(starts),
                                    "wind.gusts": '[{start = 1, duration = 2, amplitude = [0, 4, 0], uavs = [5]}]'})
    traj = pd.read_csv(run_scenario(scenario, tmp_path, figures=False).path / "trajectories.csv")
    traj["e"] = np.hypot(traj["ex"], traj["ey"])
    peak = traj[(traj["time"] >= 1) & (traj["time"] < 4)].groupby("uav")["e"].max()
    assert peak[5] > 0.05 and peak[5] > 10 * peak[3], peak.to_dict()
    assert traj[traj["time"] >= 7.5].groupby("uav")["e"].max()[5] < 0.7 * peak[5]
