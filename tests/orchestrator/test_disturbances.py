"""External disturbances ([[disturbances]]): their profiles, where they enter (the command or
the airframe), and the offset a constant one leaves equal to the linear prediction of Eq. 6."""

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
from uavform.orchestrator.scenario import DisturbanceSpec, ScenarioError, load_scenario

#: The files the flights below write: the trajectory (and run.json, summary.csv) is all they read;
#: the tlogs, the ground-station stream and the other files would cost ~15 % of a flight's CPU
#: and leave the flight as it is, bit for bit (lockstep; those files: tests/orchestrator/test_run.py).
TRAJECTORY = ("trajectories.csv",)


def _one(text: str) -> DisturbanceSpec:
    return load_scenario(None, {"disturbances": f"[{text}]"}).disturbances[0]


def test_profiles() -> None:
    step = _one('{kind = "command", amplitude = [1, 0, 0], start = 2, stop = 5}')
    assert [step.profile(t) for t in (1.99, 2.0, 4.99, 5.0)] == [0.0, 1.0, 1.0, 0.0]
    sine = _one('{kind = "force", shape = "sine", frequency = 3.0, amplitude = [0, 1, 0], start = 1}')
    assert sine.profile(1.5) == pytest.approx(math.sin(1.5)) and sine.stop == math.inf
    chirp = _one('{kind = "force", shape = "chirp", frequencies = [1.0, 5.0], amplitude = [0, 0, 1], stop = 10}')
    # instantaneous frequency d(phase)/dt = w0 + (w1 - w0) t / T: 1 rad/s at the start, 5 at the stop
    phase = lambda t: math.asin(chirp.profile(t))  # noqa: E731 - small angles only
    assert (phase(0.002) - phase(0.001)) / 0.001 == pytest.approx(1.0, rel=1e-3)
    assert chirp.profile(10.0) == 0.0 and chirp.uavs == (1, 2, 3, 4, 5, 6)


def test_the_field_adds_up_where_they_act() -> None:
    specs = load_scenario(None, {"disturbances": '[{kind = "command", amplitude = [1, 2, 0], uavs = [1, 3]}, '
                                                 '{kind = "command", amplitude = [0.5, 0, 0], uavs = [3]}, '
                                                 '{kind = "force", amplitude = [0, 0, 4], uavs = [2], start = 1}]'}
                          ).disturbances
    field = DisturbanceField(specs, [1, 2, 3, 4, 5, 6], 2)
    field.at(0.5)
    assert field.command.tolist() == [[1, 2], [0, 0], [1.5, 2], [0, 0], [0, 0], [0, 0]]
    assert not field.force.any() and field.has_command and field.has_force
    field.at(1.0)
    assert field.force[1].tolist() == [0, 0, 4] and field.force.sum() == 4


@pytest.mark.parametrize("text, message", [
    ('{kind = "command", amplitude = [1, 0, 1]}', "up must be 0"),
    ('{kind = "gust", amplitude = [1, 0, 0]}', 'must be "command" or "force"'),
    ('{kind = "force", amplitude = [1, 0]}', "expected 3 numbers"),
    ('{kind = "force", amplitude = [1, 0, 0], shape = "sine"}', 'shape "sine" needs frequency'),
    ('{kind = "force", amplitude = [1, 0, 0], frequency = 2}', 'shape "step" takes no frequency'),
    ('{kind = "force", amplitude = [1, 0, 0], shape = "chirp", frequencies = [1, 2]}', "needs a stop"),
    ('{kind = "force", amplitude = [1, 0, 0], shape = "chirp", frequencies = [1], stop = 3}', "expected [w0, w1]"),
    ('{kind = "force", amplitude = [1, 0, 0], shape = "sine", frequency = 0}', "must be in (0, 300] rad/s"),
    ('{kind = "force", amplitude = [1, 0, 0], uavs = [7]}', "UAV 7 does not exist"),
    ('{kind = "force", amplitude = [1, 0, 0], uavs = [1, 1]}', "each once"),
    ('{kind = "force", amplitude = [1, 0, 0], start = 5, stop = 4}', "must be > start"),
    ('{kind = "force", amplitude = [1e9, 0, 0]}', "amplitude[0]"),
    ('{amplitude = [1, 0, 0]}', "disturbances[0].kind (set by override): required key is missing"),
    ('{kind = "force", amplitude = [1, 0, 0], colour = 1}', "unknown key"),
])
def test_bad_disturbances_are_one_line_errors(text: str, message: str) -> None:
    with pytest.raises(ScenarioError) as raised:
        load_scenario(None, {"disturbances": f"[{text}]"})
    assert message in str(raised.value) and "\n" not in str(raised.value), str(raised.value)


@pytest.mark.slow  # two 12 s flights
@pytest.mark.parametrize("kind", ["command", "force"])
def test_a_constant_disturbance_leaves_the_predicted_offset(kind: str, tmp_path) -> None:
    """1 m/s^2 east, static leaders, every UAV started at its planned position plus the
    predicted offset -A^-1 B Omega: the errors hold there within 2 % (0.689 m on UAVs 1-2, 2.444 m
    on UAVs 3-6), and the logged command is the law's, -Omega, which cancels the disturbance."""
    static = {"leaders[0].velocity": "[0, 0]", "leaders[1].velocity": "[0, 0]", "run.initial_spread": "0",
              "run.duration": "12", "disturbances": f'[{{kind = "{kind}", amplitude = [1, 0, 0]}}]'}
    base = load_scenario(None, static)
    Kr, Kc, _ = flight_gains(base)
    predicted = steady_error(closed_loop(base.graph, base.design_weights(), Kr, Kc),
                             np.tile([1.0, 0.0], base.graph.N)).reshape(base.graph.N, 4)[:, :2]
    assert predicted[0, 0] == pytest.approx(0.689, abs=2e-3) and predicted[2, 0] == pytest.approx(2.444, abs=2e-3)
    plan = base.formation
    starts = [list(np.asarray(plan.leaders[plan.groups[i - 1] - 1].position) + plan.offset(i) + predicted[i - 1])
              for i in range(1, base.graph.N + 1)]
    scenario = load_scenario(None, {**static, "run.initial_positions": json.dumps(starts)})
    outcome = run_scenario(scenario, tmp_path, figures=False, keep=TRAJECTORY)
    assert outcome.status == "completed"
    traj = pd.read_csv(outcome.path / "trajectories.csv", usecols=["time", "uav", "ex", "ey", "ax_cmd"])
    held = traj[traj["time"] >= 6.0].groupby("uav")[["ex", "ey", "ax_cmd"]].mean().to_numpy()
    assert held[:, 0] == pytest.approx(predicted[:, 0], rel=0.02)
    assert np.all(np.abs(held[:, 1]) < 0.02 * predicted[:, 0])
    assert held[:, 2] == pytest.approx(-1.0, abs=0.02)  # the law's command, without Omega


def test_run_json_holds_strict_json(tmp_path) -> None:
    """A disturbance without a stop is written as null (strict JSON has no Infinity)."""
    scenario = load_scenario(None, {"run.duration": "0.1", "synthesis.gains": '"paper"',
                                    "disturbances": '[{kind = "force", amplitude = [0, 0, 1]}]'})
    text = (run_scenario(scenario, tmp_path, figures=False).path / "run.json").read_text()
    meta = json.loads(text, parse_constant=lambda name: pytest.fail(f"run.json holds {name}"))
    assert meta["scenario"]["disturbances"][0]["stop"] is None


def test_the_log_holds_wind_omega_and_z_and_the_summary_their_effect(tmp_path) -> None:
    """A command step on UAV 3 over [1, 2) s in a 2 m/s wind, paper gains, weights of our own: the
    log's Omega, wind and flag are the scenario's, z = C xi~ + D u + Dd Omega row by row (Eq. 2),
    and the summary's disturbance figures are those of the log."""
    C = [[1, 0, 0.5, 0], [0, 2, 0, 0], [0, 0, 3, 0], [0, 1, 0, 4]]
    D = [[1, 0], [0, 0], [0.5, 0], [0, 1.5]]
    Dd = [[0, 0], [0.25, 0], [0, 0], [0, 0]]
    scenario = load_scenario(None, {
        "run.duration": "3", "synthesis.gains": '"paper"', "wind.steady": "[2, -1, 0]",
        "synthesis.C": json.dumps(C), "synthesis.D": json.dumps(D), "synthesis.Dd": json.dumps(Dd),
        "disturbances": '[{kind = "command", amplitude = [1, -2, 0], uavs = [3], start = 1, stop = 2}]'})
    outcome = run_scenario(scenario, tmp_path, figures=False, keep=TRAJECTORY)
    traj = pd.read_csv(outcome.path / "trajectories.csv")
    on = (traj["uav"] == 3) & (traj["time"] >= 1.0) & (traj["time"] < 2.0 - 1e-9)
    assert traj.loc[on, ["omega_x", "omega_y", "omega_z"]].drop_duplicates().to_numpy().tolist() == [[1, -2, 0]]
    assert (traj["disturbed"] == on.astype(int)).all() and traj.loc[~on, ["omega_x", "omega_y"]].eq(0).all().all()
    assert traj[["wind_x", "wind_y", "wind_z"]].drop_duplicates().to_numpy().tolist() == [[2, -1, 0]]
    xi = traj[["ex", "ey", "evx", "evy"]].to_numpy()
    z = xi @ np.array(C).T + traj[["ax_cmd", "ay_cmd"]].to_numpy() @ np.array(D).T \
        + traj[["omega_x", "omega_y"]].to_numpy() @ np.array(Dd).T
    assert np.allclose(traj[["z1", "z2", "z3", "z4"]].to_numpy(), z, rtol=1e-8, atol=1e-8)
    assert traj[["z5", "z6"]].eq(0).all().all()
    summary = pd.read_csv(outcome.path / "summary.csv").set_index("uav")
    err = np.hypot(traj["ex"], traj["ey"])
    three = traj["uav"] == 3
    assert summary.loc[3, "rms_omega_disturbed"] == pytest.approx(math.sqrt(5))
    assert summary.loc[3, "max_position_error_disturbed"] == pytest.approx(err[three & (traj["time"] >= 1.0)].max())
    assert summary.loc[3, "rms_position_error_disturbed"] == pytest.approx(np.sqrt(np.mean(err[on] ** 2)))
    others = summary.drop(index=3)
    assert others[["max_position_error_disturbed", "rms_position_error_disturbed", "rms_omega_disturbed"]].isna().all().all()
    window = traj[traj["time"] >= 3.0 - scenario.run.verdict_window - 1e-9]
    mean = window.groupby("uav")[["ex", "ey"]].mean().to_numpy()
    assert summary["steady_offset_window"].to_numpy() == pytest.approx(np.linalg.norm(mean, axis=1))


def test_a_sine_with_a_phase_per_axis() -> None:
    sine = _one('{kind = "command", shape = "sine", frequency = 2.0, amplitude = [1, 0.5, 0], '
                'phase = [0.3, -1.2, 0], start = 1, uavs = [2]}')
    for t in (0.5, 1.0, 1.7, 4.2):
        expected = [0.0, 0.0] if t < 1 else [math.sin(2 * (t - 1) + 0.3), 0.5 * math.sin(2 * (t - 1) - 1.2)]
        assert sine.vector(t)[:2] == pytest.approx(expected, abs=1e-15)
        field = DisturbanceField([sine], [1, 2, 3], 2)
        field.at(t)
        assert field.command[1] == pytest.approx(expected, abs=1e-15) and not field.command[[0, 2]].any()
        assert field.omega[1, :2] == pytest.approx(expected, abs=1e-15) and field.acting.tolist() == [0, t >= 1, 0]
    for text, message in [('{kind = "command", amplitude = [1, 0, 0], phase = [1, 0, 0]}', 'shape "step" takes no phase'),
                          ('{kind = "force", shape = "sine", frequency = 1, amplitude = [1, 0, 0], phase = [7, 0, 0]}',
                           "phase[0]"),
                          ('{kind = "force", shape = "sine", frequency = 1, amplitude = [1, 0, 0], phase = [1, 0]}',
                           "expected 3 numbers")]:
        with pytest.raises(ScenarioError) as raised:
            load_scenario(None, {"disturbances": f"[{text}]"})
        assert message in str(raised.value) and "\n" not in str(raised.value), str(raised.value)


@pytest.mark.slow  # a 40 s flight
def test_integral_action_removes_a_constant_disturbance_in_flight(tmp_path) -> None:
    """controller.integral = true on the paper scenario with 1 m/s^2 east on every UAV: every UAV
    within 1 cm at the end (without integral action: 0.69 m and 2.44 m for ever); the logged
    integral part of the command cancels the disturbance; z is C [q~; p~; v~] + D u with the
    integral model's weights."""
    scenario = load_scenario(None, {"controller.integral": "true", "run.duration": "40",
                                    "disturbances": '[{kind = "command", amplitude = [1, 0, 0]}]'})
    Kr, Kc, info = flight_gains(scenario)
    assert Kr.shape == (2, 6) and info["constrained"] and info["certificate"]["max_frequency"] <= 25.0
    outcome = run_scenario(scenario, tmp_path, figures=False, keep=TRAJECTORY)
    traj = pd.read_csv(outcome.path / "trajectories.csv")
    end = traj[traj["time"] >= 38.0]
    assert np.hypot(end["ex"], end["ey"]).max() < 0.01
    assert end["ax_int"].mean() == pytest.approx(-1.0, abs=0.01) and traj["az_int"].eq(0).all()
    assert end["ax_int"].to_numpy() == pytest.approx(-1.0, abs=0.03)
    weights = scenario.design_weights()
    assert weights.integral and weights.C.shape == (6, 6)
    one = traj[traj["uav"] == 3]
    dt = np.diff(one["time"].to_numpy())
    # q~ by the rectangle rule with the current sample, as the master and the law integrate
    q = [np.concatenate([[0.0], np.cumsum(dt * one[axis].to_numpy()[1:])]) for axis in ("ex", "ey")]
    xi = np.column_stack([*q, one["ex"], one["ey"], one["evx"], one["evy"]])
    z = xi @ weights.C.T + one[["ax_cmd", "ay_cmd"]].to_numpy() @ weights.D.T
    assert np.allclose(one[["z1", "z2", "z3", "z4", "z5", "z6"]].to_numpy(), z, atol=1e-6)


def test_integral_action_refuses_the_paper_gains() -> None:
    with pytest.raises(ScenarioError, match="the paper's gains have no integral action"):
        flight_gains(load_scenario(None, {"controller.integral": "true", "synthesis.gains": '"paper"'}))
