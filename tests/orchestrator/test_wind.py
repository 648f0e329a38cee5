"""The steady wind ([wind] steady): validated, on the FMUs' wind inputs, and the offset it leaves
equal to the linear prediction of Eq. 6 (controller/closed_loop.steady_error)."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from uavform.controller.closed_loop import closed_loop, steady_error
from uavform.orchestrator.cosim.disturbances import DisturbanceField
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import ScenarioError, load_scenario

#: The files the flights below write: the trajectory (and run.json, summary.csv) is all they read;
#: the tlogs, the ground-station stream and the other files would cost ~15 % of a flight's CPU
#: and leave the flight as it is, bit for bit (lockstep; those files: tests/orchestrator/test_run.py).
TRAJECTORY = ("trajectories.csv",)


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
    outcome = run_scenario(scenario, tmp_path, figures=False, keep=TRAJECTORY)
    assert outcome.status == "completed"
    traj = pd.read_csv(outcome.path / "trajectories.csv", usecols=["time", "uav", "ex", "ey"])
    held = traj[traj["time"] >= 6.0].groupby("uav")[["ex", "ey"]].mean().to_numpy()
    assert held[:, 0] == pytest.approx(predicted[:, 0], rel=0.02)
    assert np.all(np.abs(held[:, 1]) < 0.02 * np.abs(predicted[:, 0]))
    if plants:
        return
    # calm, the same start drifts back to the formation: the offset is the wind's
    calm = load_scenario(None, {**static, "wind.steady": "[0, 0, 0]", "run.initial_positions": json.dumps(starts)})
    back = pd.read_csv(run_scenario(calm, tmp_path / "calm", figures=False, keep=TRAJECTORY).path / "trajectories.csv",
                       usecols=["time", "uav", "ex"])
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
    traj = pd.read_csv(run_scenario(scenario, tmp_path, figures=False, keep=TRAJECTORY).path / "trajectories.csv",
                       usecols=["time", "uav", "ex", "ey"])
    traj["e"] = np.hypot(traj["ex"], traj["ey"])
    peak = traj[(traj["time"] >= 1) & (traj["time"] < 4)].groupby("uav")["e"].max()
    assert peak[5] > 0.05 and peak[5] > 10 * peak[3], peak.to_dict()
    assert traj[traj["time"] >= 7.5].groupby("uav")["e"].max()[5] < 0.7 * peak[5]


def _turbulence(text: str, **more: str):
    return load_scenario(None, {"wind.turbulence": text, **more})


def test_turbulence_keys_resolve_to_dryden_parameters() -> None:
    from uavform.orchestrator.cosim.turbulence import INTENSITIES, DrydenParameters
    from uavform.orchestrator.scenario.model import TURBULENCE_INTENSITIES

    assert TURBULENCE_INTENSITIES == tuple(INTENSITIES)
    spec = _turbulence('{intensity = "moderate"}').wind.turbulence
    expected = DrydenParameters.low_altitude("moderate", 1.0)  # run.altitude of the paper scenario
    assert (spec.sigma, spec.length_scale, spec.altitude) == (expected.sigma, expected.length_scale, 1.0)
    # the paper's leaders fly (1, 0.2) m/s in calm air: u along it, V its speed
    assert spec.airspeed == pytest.approx(math.hypot(1.0, 0.2)) and spec.direction == pytest.approx((0.98058, 0.19612), abs=1e-5)
    assert spec.correlated and spec.start == 0.0
    into = _turbulence('{intensity = "light", altitude = 50, airspeed = 8, correlated = false, start = 3}',
                       **{"wind.steady": "[1, 0.2, 0]"}).wind.turbulence
    assert into.sigma == DrydenParameters.low_altitude("light", 50.0).sigma and into.airspeed == 8.0
    assert into.direction == (1.0, 0.0) and not into.correlated and into.start == 3.0  # no relative airflow: east
    given = _turbulence('{sigma = [1, 1, 0.5], length_scale = [30, 30, 5]}', **{
        "leaders[0].velocity": "[0, 0]", "leaders[1].velocity": "[0, 0]"}).wind.turbulence
    assert (given.sigma, given.length_scale, given.intensity) == ((1, 1, 0.5), (30, 30, 5), None)
    assert given.airspeed == 1.0  # hovering: the floor
    assert not _turbulence('{intensity = "severe"}').wind.calm


@pytest.mark.parametrize("text, message", [
    ('{intensity = "strong"}', 'must be one of "light", "moderate", "severe", got "strong"'),
    ('{}', 'needs an intensity ("light", "moderate" or "severe") or both sigma and length_scale'),
    ('{sigma = [1, 1, 1]}', "or both sigma and length_scale"),
    ('{intensity = "light", sigma = [1, 1, 1]}', "give an intensity or sigma and length_scale, not both"),
    ('{intensity = "light", altitude = 400}', "altitude in (0, 304.8] m, got 400"),
    ('{intensity = "light", altitude = 0}', "altitude in (0, 304.8] m, got 0"),
    ('{sigma = [1, 1, 1], length_scale = [5, 5, 5], altitude = 10}', "sets the scales of an intensity"),
    ('{sigma = [-1, 1, 1], length_scale = [5, 5, 5]}', "wind.turbulence.sigma[0]"),
    ('{sigma = [1, 1, 1], length_scale = [5, 0, 5]}', "wind.turbulence.length_scale[1] (set by override): must be > 0 m"),
    ('{sigma = [1, 1], length_scale = [5, 5, 5]}', "expected 3 numbers"),
    ('{intensity = "light", airspeed = 0}', "wind.turbulence.airspeed (set by override): must be > 0 m/s"),
    ('{intensity = "light", start = -1}', "wind.turbulence.start"),
    ('{intensity = "light", correlated = 1}', "expected a boolean"),
    ('{intensity = "light", seed = 3}', "unknown key"),
])
def test_bad_turbulence_is_a_one_line_error(text: str, message: str) -> None:
    with pytest.raises(ScenarioError) as raised:
        _turbulence(text)
    assert message in str(raised.value) and "\n" not in str(raised.value), str(raised.value)


def test_the_field_adds_the_turbulence_from_the_seed_s_own_stream() -> None:
    def winds(text: str, seed: int = 0, steps: int = 400) -> np.ndarray:
        scenario = _turbulence(text, **{"wind.steady": "[2, 0, 0]"})
        field = DisturbanceField((), list(range(1, 7)), 2, (), scenario.wind.steady,
                                 turbulence=scenario.wind.turbulence, seed=seed, step=0.01)
        out = []
        for k in range(steps):
            field.at(k * 0.01)
            out.append((field.wind.copy(), field.acting.copy()))
        return np.array([w for w, _ in out]), np.array([a for _, a in out])

    shared, acting = winds('{intensity = "moderate", start = 1}')
    assert np.all(shared[:100] == [2, 0, 0]) and not acting[:100].any() and acting[100:].all()
    assert np.all(shared[100:] == shared[100:, :1])  # one field: every UAV the same wind
    assert np.abs(shared[100:] - [2, 0, 0]).max() > 0.05
    again, _ = winds('{intensity = "moderate", start = 1}')
    assert again.tobytes() == shared.tobytes()  # the same seed, the same bytes
    other, _ = winds('{intensity = "moderate", start = 1}', seed=1)
    assert not np.array_equal(other, shared)
    apart, _ = winds('{intensity = "moderate", correlated = false}')
    assert not np.array_equal(apart[:, 0], apart[:, 1])  # a field per UAV
