"""[plant] is the airframe, [plant.assumed] what its inner loops believe (default: the same)."""

from __future__ import annotations

import pytest

from tests import REPO
from uavform.orchestrator.scenario import ScenarioError, load_scenario
from uavform.plant.tiltrotor import MODELLED


def test_the_model_is_exact_by_default_and_follows_the_airframe() -> None:
    for overrides in ({}, {"plant.mass": "3.0", "plant.drag": "0.3"}):
        parameters = load_scenario(None, overrides).plant_parameters()
        assert all(parameters[f"assumed_{name}"] == parameters[name] for name in MODELLED)
    assert load_scenario(None, {"plant.mass": "3.0"}).plant_parameters()["assumed_mass"] == 3.0


def test_an_assumed_value_makes_the_model_wrong_in_that_one_parameter() -> None:
    parameters = load_scenario(None, {"plant.mass": "3.0", "plant.assumed.mass": "2.5",
                                      "plant.assumed.drag": "0.2"}).plant_parameters()
    assert (parameters["mass"], parameters["assumed_mass"]) == (3.0, 2.5)
    assert (parameters["drag"], parameters["assumed_drag"]) == (0.25, 0.2)
    assert parameters["assumed_Ixx"] == parameters["Ixx"]


@pytest.mark.parametrize("overrides, message", [
    ({"plant.assumed.mass": "0"}, "plant.assumed.mass (set by override): must be in [0.5, 7] (kg), got 0.0"),
    ({"plant.assumed.drag": "-1"}, "plant.assumed.drag (set by override): must be in [0, 1]"),
    ({"plant.assumed.gravity": "9"}, "unknown key plant.assumed.gravity"),
    ({"plant.assumed_mass": "2"}, "what the inner loops assume is plant.assumed.mass"),
    ({"plant.assumed.mass": '"heavy"'}, "plant.assumed.mass (set by override): expected a number"),
])
def test_bad_assumed_values_are_one_line_errors(overrides: dict[str, str], message: str) -> None:
    with pytest.raises(ScenarioError) as raised:
        load_scenario(None, overrides)
    assert message in str(raised.value) and "\n" not in str(raised.value), str(raised.value)


def test_a_uav_table_overrides_both_tables_for_that_uav_alone() -> None:
    scenario = load_scenario(None, {"plant.assumed.drag": "0.2", "plant.uav.3.mass": "3.0",
                                    "plant.uav.3.assumed.Ixx": "0.04", "plant.uav.5.assumed.mass": "2.0"})
    common, three, five = (scenario.plant_parameters(i) for i in (None, 3, 5))
    assert scenario.plant_parameters(1) == common == scenario.plant_parameters(2)
    # UAV 3: heavier, and its inner loops know it (absent assumed keys: its own true values) ...
    assert (three["mass"], three["assumed_mass"], three["assumed_Ixx"], three["Ixx"]) == (3.0, 3.0, 0.04, 0.03)
    assert three["assumed_drag"] == 0.2  # ... but [plant.assumed] still applies to it
    assert (five["mass"], five["assumed_mass"]) == (2.5, 2.0)
    assert dict(scenario.plant_uav[3]) == {"mass": 3.0, "assumed_mass": 3.0, "assumed_Ixx": 0.04}
    assert set(scenario.plant_uav) == {3, 5}
    same = load_scenario(None, {"plant.uav.2.mass": "2.5"})  # equal to [plant]: nothing differs
    assert not same.plant_uav


def test_a_uav_table_in_a_file(tmp_path) -> None:
    path = tmp_path / "s.toml"
    path.write_text((REPO / "uavform" / "scenarios" / "paper.toml").read_text()
                    + "\n[plant.uav.4]\nmass = 2.8\n[plant.uav.4.assumed]\nmass = 2.5\n")
    parameters = load_scenario(path).plant_parameters(4)
    assert (parameters["mass"], parameters["assumed_mass"]) == (2.8, 2.5)


@pytest.mark.parametrize("overrides, message", [
    ({"plant.uav.7.mass": "3"}, "plant.uav.7 (set by override): no such UAV: the graph has UAVs 1..6, got 7"),
    ({"plant.uav.x.mass": "3"}, "unknown key plant.uav.x"),
    ({"plant.uav.03.mass": "3"}, "not a key path"),
    ({"plant.uav.3.mas": "3"}, "did you mean 'mass'?"),
    ({"plant.uav.3.assumed.gravity": "9"}, "unknown key plant.uav.3.assumed.gravity"),
    ({"plant.uav.3.mass": "7", "plant.uav.3.gravity": "12"}, "plant.uav.3.mass (UAV 3, set by override): the plant cannot hover"),
    ({"plant.uav.3.x0": "1"}, "not a [plant] key: each UAV's start is run.initial_positions"),
    ({"plant.uav.3": "3"}, "plant.uav.3 (set by override): expected a table"),
    ({"plant.uav.3.assumed.mass": "0"}, "plant.uav.3.assumed.mass (set by override): must be in [0.5, 7] (kg), got 0.0"),
    ({"plant.uav": '{ "three" = { mass = 3.0 } }'},
     "expected a table named by a UAV id (1, 2, ...), got the name 'three'"),
])
def test_bad_uav_tables_are_one_line_errors(overrides: dict[str, str], message: str) -> None:
    with pytest.raises(ScenarioError) as raised:
        load_scenario(None, overrides)
    assert message in str(raised.value) and "\n" not in str(raised.value), str(raised.value)
