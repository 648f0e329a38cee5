"""Every ``[plant]`` parameter flies at both ends of the range a scenario accepts (issue 21,
item 10): ``uavform.plant.tiltrotor.FLIGHT_RANGES``, through the scenario's ``PLANT_KEYS``.

With one parameter at its smallest or largest allowed value and every other at its default
(the inner loops' model exact, as a scenario's ``[plant]`` sets it), the real FMU (the suite's
``tiltrotor_fmu``) holds its hover within 0.1 m for 5 s and then follows a 1 m/s^2 ``ax_cmd``
step: the realised acceleration within 0.1 m/s^2 of it over 1-2 s after the step, altitude and
y within 0.1 m. Before, most ranges were ``> 0`` without an upper end (mass 25 kg cannot hover,
k_tau = 0 drifts 66 m in hover) and ``tilt_ref_bandwidth`` reached 400 rad/s, at which the
paper's scenario started at its planned positions went below the ground at 5.09 s (last test).
"""

from __future__ import annotations

import numpy as np
import pytest

from uavform.orchestrator.scenario import PLANT_KEYS, load_scenario
from uavform.plant.fmu_runner import PlantInstance
from uavform.plant.tiltrotor import MODELLED

H = 0.02  # communication step, s (the inner step stays 1 ms)
HOVER, STEP = 5.0, 2.0  # s

CASES = [pytest.param(name, end, id=f"{name}-{end}") for name in PLANT_KEYS for end in ("min", "max")]


def _value(name: str, end: str) -> float:
    parameter = PLANT_KEYS[name]
    value = parameter.min if end == "min" else parameter.max
    assert value is not None and not parameter.min_exclusive, f"{name}: the range has no {end}imum"
    return value


@pytest.mark.parametrize(("name", "end"), CASES)
def test_the_plant_hovers_and_follows_a_step_at_each_end_of_its_range(tiltrotor_fmu, name: str, end: str) -> None:
    value = _value(name, end)
    parameters = {name: value, **({f"assumed_{name}": value} if name in MODELLED else {})}
    uav = PlantInstance(tiltrotor_fmu, f"{name}-{end}", parameters)
    columns = ("x", "y", "z", "vx")  # the outputs read, by name, at every step
    rows = [uav.get(columns)]
    try:
        n_hover, n_step = round(HOVER / H), round(STEP / H)
        for k in range(n_hover + n_step):
            if k == n_hover:
                uav.set({"ax_cmd": 1.0})
            uav.step(H)
            rows.append(uav.get(columns))
    finally:
        uav.close()
    Y = np.array(rows)
    assert np.all(np.isfinite(Y)), f"{name} = {value:g}: non-finite outputs"
    hover, step = Y[: n_hover + 1], Y[n_hover:]
    drift = float(np.max(np.linalg.norm(hover[:, :3] - [0.0, 0.0, 1.0], axis=1)))
    assert drift < 0.1, f"{name} = {value:g}: hover drifts {drift:.3g} m in {HOVER:g} s"
    k1, dk = round(1.0 / H), round(0.1 / H)
    acceleration = (step[k1 + dk:, 3] - step[k1:-dk, 3]) / (dk * H)  # over 1-2 s after the step
    error = float(np.max(np.abs(acceleration - 1.0)))
    off = float(np.max(np.abs(step[:, [1, 2]] - [0.0, 1.0])))
    assert error < 0.1 and off < 0.1, (f"{name} = {value:g}: 1 m/s^2 step realised within {error:.3g} m/s^2, "
                                       f"y and z within {off:.3g} m")


def test_the_fastest_tilt_reference_flies_the_paper_from_its_planned_positions(tmp_path) -> None:
    """The largest ``tilt_ref_bandwidth`` on the paper's scenario started at the planned
    positions (UAV 2 commanded 12.7 m/s^2 at t = 0): no UAV falls, every body stays level
    within 5 deg. At the former largest value, 400 rad/s, UAV 2 went below the ground at 5.09 s."""
    import pandas as pd

    from uavform.orchestrator.runs.run import run_scenario

    largest = PLANT_KEYS["tilt_ref_bandwidth"].max
    scenario = load_scenario(None, {
        "plant.tilt_ref_bandwidth": repr(largest), "run.duration": "6", "run.initial_spread": "0",
        "run.initial_positions": "[[0, 0], [7, -1], [-1, -1], [1, -1], [6, -2], [8, -2]]"})
    outcome = run_scenario(scenario, tmp_path, keep=("trajectories.csv",), figures=False)
    assert outcome.status == "completed", outcome.line
    flight = pd.read_csv(outcome.path / "trajectories.csv", usecols=["roll", "pitch"])
    tilt = float(np.degrees(np.abs(flight.to_numpy()).max()))
    assert tilt < 5.0, f"tilt_ref_bandwidth = {largest:g}: the body tilts {tilt:.2f} deg"
