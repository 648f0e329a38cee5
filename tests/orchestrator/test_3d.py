"""A three-dimensional formation (uavform/scenarios/paper3d.toml) flown end to end for a few seconds:
the law commands x, y and z, the plant holds no altitude, and the z columns are logged."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from tests import REPO
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import load_scenario

pytestmark = pytest.mark.slow  # every test here flies

PAPER3D = REPO / "uavform" / "scenarios" / "paper3d.toml"


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """paper3d for 3 s from its own starts (planned position shifted, plus a seeded offset in a
    ball of 1 m: every UAV off in all three axes, by different amounts). Clarabel solves the
    n = 3 LMI in a tenth of casadi's time (same gains to 1e-3)."""
    scenario = load_scenario(PAPER3D, {"run.duration": "3", "synthesis.solver": "clarabel"})
    outcome = run_scenario(scenario, tmp_path_factory.mktemp("paper3d"))
    return scenario, outcome, pd.read_csv(outcome.path / "trajectories.csv")


def test_flies_and_logs_three_axes(flight) -> None:
    scenario, outcome, traj = flight
    assert outcome.status == "completed", outcome.message
    assert {"az_cmd", "ez", "evz"} <= set(traj.columns)
    assert traj["time"].max() == pytest.approx(3.0)
    meta = json.loads((outcome.path / "run.json").read_text())
    assert meta["plant_parameters"]["alt_hold"] == 0.0 and len(meta["gains"]["Kr"]) == 3
    assert (outcome.path / "altitude.png").is_file()
    leaders = pd.read_csv(outcome.path / "leaders.csv")
    assert sorted(leaders.groupby("leader")["z"].first()) == [2.0, 4.0]


def test_the_law_commands_the_altitude(flight) -> None:
    """The altitude hold is off: the law commands z (az_cmd, from the altitude errors and the
    consensus with the neighbours), every UAV's altitude error shrinks and the groups keep
    their different altitudes."""
    scenario, _, traj = flight
    first, last = traj[traj["time"] == 0.0].set_index("uav"), traj[traj["time"] == traj["time"].max()].set_index("uav")
    np.testing.assert_allclose(first["ez"], scenario.spread_offsets()[:, 2], atol=1e-9)
    assert np.ptp(first["ez"]) > 0.2  # asymmetric starts, also in z
    assert (traj.groupby("uav")["az_cmd"].apply(lambda u: u.abs().max()) > 0.05).all()
    assert (last["ez"].abs() < first["ez"].abs()).all()
    assert last.loc[2, "z"] - last.loc[1, "z"] > 1.0


def test_summary_uses_the_3d_error(flight) -> None:
    _, outcome, traj = flight
    last = traj[traj["time"] == traj["time"].max()].set_index("uav")
    norm = np.sqrt(last["ex"] ** 2 + last["ey"] ** 2 + last["ez"] ** 2)
    summary = outcome.summary.set_index("uav")
    np.testing.assert_allclose(summary["final_position_error"], norm[summary.index])
    assert not outcome.verdict.converged  # 3 s from 1 to 3 m off: not within 5 cm


def test_the_datapackage_validates_the_3d_run_whole(flight) -> None:
    """frictionless validates every file of the run, every row (trajectories.csv: 1,800), against
    datapackage.json, whose fields are each file's header."""
    import frictionless  # the test extra's: never skipped
    from uavform.orchestrator.runs.datapackage import csv_header

    _, outcome, _ = flight
    report = frictionless.validate(outcome.path / "datapackage.json")
    assert report.valid, report.flatten(["type", "rowNumber", "fieldName", "note"])
    package = json.loads((outcome.path / "datapackage.json").read_text())
    assert sorted(r["path"] for r in package["resources"]) == sorted(p.name for p in outcome.path.glob("*.csv"))
    for resource in package["resources"]:
        assert [f["name"] for f in resource["schema"]["fields"]] == csv_header(outcome.path / resource["path"])
