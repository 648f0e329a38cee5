"""The [plant] table, the starts (run.initial_positions, run.initial_spread, 3-D) and the
verdict keys of scenario files (orchestrator.scenario)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from tests import REPO
from uavform.orchestrator.runs.verdict import Criterion
from uavform.orchestrator.scenario import (
    INITIAL_SPREAD_STREAM,
    PAPER_SCENARIO,
    PLANT_KEYS,
    PLANT_SET_ELSEWHERE,
    SCENARIO_DOCS,
    SCHEMA,
    load_scenario,
    plant_docs_table,
)
from uavform.orchestrator.scenario.schema import UAV_ID
from uavform.plant.tiltrotor import MODELLED, PARAMETERS

PAPER3D = REPO / "uavform" / "scenarios" / "paper3d.toml"
DEFAULTS = {p.name: p.default for p in PARAMETERS}


def paper_with(tmp_path: Path, extra: str, source: Path = PAPER_SCENARIO) -> Path:
    """The scenario ``source`` with TOML text appended (new tables only)."""
    path = tmp_path / "x.toml"
    path.write_text(source.read_text(encoding="utf-8") + "\n" + extra, encoding="utf-8")
    return path


# --- [plant] -------------------------------------------------------------------------------


def test_plant_keys_are_the_model_parameters() -> None:
    """One key per model parameter not set elsewhere, with the model's default and unit."""
    names = {p.name for p in PARAMETERS}
    assert set(PLANT_KEYS) | (set(PLANT_SET_ELSEWHERE) & names) == names
    assert not set(PLANT_KEYS) & set(PLANT_SET_ELSEWHERE)
    specs = {s.path: s for s in SCHEMA if s.path.startswith("plant.")}
    per_uav = {f"plant.uav.{UAV_ID}.{name}" for name in PLANT_KEYS} | {
        f"plant.uav.{UAV_ID}.assumed.{name}" for name in MODELLED}  # [plant.uav.N]: both again, UAV N alone
    assert set(specs) == {f"plant.{name}" for name in PLANT_KEYS} | {"plant.assumed"} | {
        f"plant.assumed.{name}" for name in MODELLED} | {  # the inner loops' model of the airframe
        "plant.uav", f"plant.uav.{UAV_ID}", f"plant.uav.{UAV_ID}.assumed"} | per_uav
    for name, parameter in PLANT_KEYS.items():
        assert specs[f"plant.{name}"].default == parameter.default
        assert specs[f"plant.{name}"].unit == parameter.unit


def test_plant_defaults_and_derived_parameters() -> None:
    s = load_scenario()
    params = s.plant_parameters()
    assert {k: params[k] for k in PLANT_KEYS} == {k: DEFAULTS[k] for k in PLANT_KEYS}
    assert (params["f_min"], params["f_max"], params["tau_max"]) == (0.0, 20.0, 5.0)
    assert (params["f_min"], params["f_max"], params["tau_max"]) == tuple(DEFAULTS[k] for k in ("f_min", "f_max", "tau_max"))
    assert params["alt_hold"] == 1.0
    assert not set(params) & {"x0", "y0", "z0", "yaw0"}
    assert load_scenario(PAPER3D).plant_parameters()["alt_hold"] == 0.0


def test_plant_override_reaches_the_fmu(tmp_path: Path, tiltrotor_fmu) -> None:
    """A [plant] value is in plant_parameters() and is what a real FMU instance holds."""
    from uavform.plant.fmu_runner import PlantInstance

    mass = DEFAULTS["mass"] * 0.8
    s = load_scenario(paper_with(tmp_path, f"[plant]\nmass = {mass!r}\n"))
    assert s.plant["mass"] == mass and s.plant_parameters()["mass"] == mass
    assert load_scenario(overrides={"plant.mass": repr(mass)}).plant_parameters()["mass"] == mass
    uav = PlantInstance(tiltrotor_fmu, "uav1", s.plant_parameters())
    try:
        assert uav.get(["mass", "alt_hold", "f_max"]).tolist() == [mass, 1.0, 20.0]
    finally:
        uav.close()


def test_out_of_range_plant_value(tmp_path: Path, error_of) -> None:
    message = error_of(paper_with(tmp_path, "[plant]\nmass = -1\n"))
    assert message == f"{tmp_path / 'x.toml'}: plant.mass: must be in [0.5, 7] (kg), got -1.0"
    # A parameter with an upper bound (whichever the model has): its max is exceeded.
    bounded = next(p for p in PLANT_KEYS.values() if p.max is not None)
    message = error_of(None, {f"plant.{bounded.name}": repr(bounded.max + 1.0)})
    assert f"plant.{bounded.name} (set by override): must be in " in message
    assert f"{bounded.max:g}]" in message and f"got {bounded.max + 1.0!r}" in message
    assert "expected a number" in error_of(None, {"plant.mass": '"heavy"'})
    assert "must be a finite number, got inf" in error_of(None, {"plant.drag": "inf"})


@pytest.mark.parametrize("name", sorted(PLANT_SET_ELSEWHERE))
def test_plant_parameters_set_elsewhere_are_rejected(tmp_path: Path, name: str, error_of) -> None:
    where = {"x0": "run.initial_positions", "y0": "run.initial_positions", "z0": "run.initial_positions",
             "yaw0": "master", "f_min": "saturation.propeller_force", "f_max": "saturation.propeller_force",
             "tau_max": "saturation.tilt_torque", "alt_hold": "formation.dimension",
             **{f"assumed_{m}": f"plant.assumed.{m}" for m in MODELLED}}[name]
    in_file = error_of(paper_with(tmp_path, f"[plant]\n{name} = 1.0\n"))
    assert in_file.startswith(f"{tmp_path / 'x.toml'}: plant.{name}: not a [plant] key: ")
    assert where in in_file
    by_override = error_of(None, {f"plant.{name}": "1.0"})
    assert f"override 'plant.{name}': plant.{name}: not a [plant] key" in by_override and where in by_override


def test_plant_that_cannot_hover(tmp_path: Path, error_of) -> None:
    g = DEFAULTS["gravity"]
    # Both in their flight ranges (each alone flies), together 7 kg * 12 m/s^2 / 4 = 21 N per propeller.
    message = error_of(paper_with(tmp_path, "[plant]\nmass = 7.0\ngravity = 12.0\n"))
    assert "plant.mass: the plant cannot hover" in message
    assert "21 N per propeller" in message and "limit 20 N" in message
    light_limit = DEFAULTS["mass"] * g / 4 * 0.9
    message = error_of(None, {"saturation.propeller_force": f"[0.0, {light_limit!r}]"})
    assert "saturation.propeller_force (set by override): the plant cannot hover" in message
    assert f"{light_limit:g} N" in message


def test_plant_rows_in_docs_are_generated_from_the_model() -> None:
    text = SCENARIO_DOCS.read_text(encoding="utf-8")
    assert plant_docs_table() in text, "docs/scenario.md is stale: run python -m uavform.orchestrator.scenario"


def test_cli_rejects_bad_plant_values(tmp_path: Path, cli) -> None:
    code, _, err = cli("run", "--set", "plant.mass=-1", "--out", str(tmp_path))
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0] == (f"uavform: error: {PAPER_SCENARIO}: plant.mass (set by override): "
                                            "must be in [0.5, 7] (kg), got -1.0"), err
    assert not any(tmp_path.iterdir())


# --- starts: run.initial_positions and run.initial_spread -----------------------------------


def starts(overrides: dict[str, str], path: Path | None = None) -> np.ndarray:
    """The starts as an (N, 3) array, UAV order."""
    positions = load_scenario(path, overrides).initial_positions()
    return np.array([positions[i] for i in sorted(positions)])


def test_default_starts_without_spread() -> None:
    s = load_scenario(None, {"run.initial_spread": "0"})
    assert s.initial_positions() == {1: (-2.0, 0.5, 1.0), 2: (5.0, -0.5, 1.0), 3: (-3.0, -0.5, 1.0),
                                     4: (-1.0, -0.5, 1.0), 5: (4.0, -1.5, 1.0), 6: (6.0, -1.5, 1.0)}


def test_paper_scenario_spreads_its_starts() -> None:
    s = load_scenario()
    assert s.run.initial_spread == 1.0
    shift = starts({}) - starts({"run.initial_spread": "0"})
    assert np.all(shift[:, 2] == 0.0)  # altitudes are not spread
    radius = np.hypot(shift[:, 0], shift[:, 1])
    assert np.all(radius <= 1.0) and np.all(radius > 0.0)
    assert len({tuple(row) for row in shift.round(9)}) == 6  # every UAV its own offset


def test_spread_is_the_documented_draw() -> None:
    rng = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(INITIAL_SPREAD_STREAM,)))
    u = rng.random((6, 2))
    r, phi = 2.5 * np.sqrt(u[:, 0]), 2 * np.pi * u[:, 1]
    shift = starts({"seed": "7", "run.initial_spread": "2.5"}) - starts({"run.initial_spread": "0"})
    np.testing.assert_allclose(shift[:, :2], np.column_stack([r * np.cos(phi), r * np.sin(phi)]), atol=1e-12)


def test_spread_is_reproducible_and_seeded() -> None:
    a, b = starts({}), starts({})
    assert np.array_equal(a, b)
    assert not np.allclose(a, starts({"seed": "1"}))
    # Its own stream: link impairments (which draw from the seed's link streams) change nothing.
    assert np.array_equal(a, starts({"comms.default.loss": "0.3", "comms.default.jitter": "0.01"}))


def test_spread_fills_the_disc() -> None:
    """Uniform in the disc: over 100 UAVs every offset is inside, the mean radius is 2R/3
    (standard error R / (sqrt(18) sqrt(100)) = 0.07 m for R = 3 m) and every quadrant occurs."""
    n = 100  # the largest MAVLink network of comms.messages
    overrides = {"graph.uavs": str(n), "graph.theta": str([1] * n), "graph.edges": "[]",
                 "formation.groups": str([1] * n), "formation.offsets": str([[0.0, 0.0]] * n),
                 "leaders": "[{position = [0.0, 0.0]}]", "run.initial_spread": "3.0"}
    shift = starts(overrides)[:, :2] - np.array([-2.0, 0.5])
    radius = np.hypot(shift[:, 0], shift[:, 1])
    assert radius.max() <= 3.0 and radius.mean() == pytest.approx(2.0, abs=0.25)
    quadrants = np.histogram(np.arctan2(shift[:, 1], shift[:, 0]), bins=4, range=(-np.pi, np.pi))[0]
    assert quadrants.min() >= 10


def test_explicit_starts(tmp_path: Path, error_of) -> None:
    rows = [[0.0, 0.0], [8.0, -1.0], [-1.0, -1.0], [1.0, -1.0], [6.0, -2.0], [8.0, -2.0]]
    explicit = {"run.initial_positions": str(rows)}
    exact = starts({**explicit, "run.initial_spread": "0"})
    assert exact.tolist() == [[*r, 1.0] for r in rows]  # exactly, at run.altitude
    spread = starts(explicit) - exact  # the same offsets as on the default starts
    np.testing.assert_allclose(spread, starts({}) - starts({"run.initial_spread": "0"}), atol=1e-12)
    message = error_of(None, {"run.initial_positions": str([[0.0, 0.0, 1.0]] * 6)})
    assert "run.initial_positions[0] (UAV 1, set by override): expected 2 numbers (x, y)" in message


@pytest.mark.parametrize("setting, needle", [
    ("run.initial_spread=-1", "run.initial_spread (set by override): must be >= 0, got -1.0"),
    ("run.initial_spread=nan", "run.initial_spread (set by override): must be a finite number"),
    ("run.verdict_window=0", "run.verdict_window (set by override): must be > 0"),
    ("run.tolerance=0", "run.tolerance (set by override): must be > 0, got 0.0"),
    ("run.oscillation_tolerance=-0.1", "run.oscillation_tolerance (set by override): must be > 0"),
])
def test_bad_run_keys(setting: str, needle: str, error_of) -> None:
    key, value = setting.split("=")
    assert needle in error_of(None, {key: value})


def test_run_defaults() -> None:
    run = load_scenario(None, {"run.initial_spread": "0"}).run
    assert (run.verdict_window, run.tolerance, run.oscillation_tolerance) == (10.0, 0.05, 0.1)
    short = load_scenario(None, {"run.duration": "2"})  # the window clips to a shorter flight
    assert Criterion.of(short.run).window == 2.0
    assert run.initial_spread == 0.0 and run.initial_positions is None


# --- three-dimensional formations -----------------------------------------------------------


def test_paper3d_scenario() -> None:
    s = load_scenario(PAPER3D)
    assert s.formation.dimension == 3 and s.run.initial_spread == 1.0
    plan = s.formation
    assert plan.dimension == 3
    base = load_scenario(PAPER3D, {"run.initial_spread": "0"}).initial_positions()
    for i, (x, y, z) in base.items():
        p, _ = plan.leaders[plan.groups[i - 1] - 1].state(0.0)
        assert (x, y, z) == pytest.approx(tuple(p + plan.offset(i) + np.array([-2.0, 0.5, 0.0])))
    # the two groups fly at different altitudes; followers below their group leader
    z = {i: plan.leaders[plan.groups[i - 1] - 1].state(0.0)[0][2] + plan.offset(i)[2] for i in base}
    assert z[1] != z[2] and z[3] < z[1] and z[5] < z[2]
    spread = starts({}, PAPER3D) - starts({"run.initial_spread": "0"}, PAPER3D)
    assert np.all(np.linalg.norm(spread, axis=1) <= 1.0) and np.all(spread[:, 2] != 0.0)  # a ball


def test_3d_spread_fills_the_ball() -> None:
    """Uniform in the ball: over 100 UAVs (the largest network) (r/R)^3 is uniform in [0, 1]
    (mean 1/2, standard error 0.029) and the offsets point up and down alike."""
    n = 100
    overrides = {"graph.uavs": str(n), "graph.theta": str([1] * n), "graph.edges": "[]",
                 "formation.groups": str([1] * n), "formation.offsets": str([[0.0, 0.0, 0.0]] * n),
                 "leaders": "[{position = [0.0, 0.0, 5.0]}]", "run.initial_spread": "2.0"}
    offsets = load_scenario(PAPER3D, overrides).spread_offsets()
    r = np.linalg.norm(offsets, axis=1)
    assert r.max() <= 2.0 and np.mean((r / 2.0) ** 3) == pytest.approx(0.5, abs=0.12)
    assert 30 <= np.sum(offsets[:, 2] > 0) <= 70


def test_3d_spread_below_the_ground_is_rejected(error_of) -> None:
    message = error_of(PAPER3D, {"run.initial_spread": "20.0"})  # seed 0: UAV 1 ends under
    assert "run.initial_spread (set by override): UAV" in message and "at or below the ground" in message


def test_3d_starts_must_be_above_the_ground(tmp_path: Path, error_of) -> None:
    rows = [[0.0, 0.0, 2.0]] * 5 + [[1.0, 1.0, 0.0]]
    message = error_of(PAPER3D, {"run.initial_positions": str(rows)})
    assert "run.initial_positions[5] (UAV 6, set by override): start at or below the ground" in message
    assert "got 0.0" in message
    message = error_of(PAPER3D, {"run.initial_positions": str([[0.0, 0.0]] * 6)})
    assert "expected 3 numbers (x, y, z) (formation.dimension = 3), got 2" in message
    explicit = starts({"run.initial_positions": str([[0.0, 0.0, 2.0]] * 6), "run.initial_spread": "0"},
                      PAPER3D)
    assert explicit.tolist() == [[0.0, 0.0, 2.0]] * 6
    low = PAPER3D.read_text(encoding="utf-8").replace("position = [0.0, 0.0, 2.0]", "position = [0.0, 0.0, 0.3]")
    path = tmp_path / "low.toml"
    path.write_text(low, encoding="utf-8")
    message = error_of(path, {"run.initial_spread": "0"})  # planned at -0.2 m: rejected as is
    assert re.search(r"run.initial_positions: UAV 3 would start at or below the ground "
                     r"\(z = -0.2 m", message), message
    message = error_of(path)  # with the scenario's spread
    assert "run.initial_spread: UAV 3 would start at or below the ground" in message
