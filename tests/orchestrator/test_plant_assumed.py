"""[plant] is the airframe, [plant.assumed] what its inner loops believe (default: the same)."""

from __future__ import annotations

import pytest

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
    ({"plant.assumed.mass": "0"}, "plant.assumed.mass (set by override): must be > 0 (kg), got 0.0"),
    ({"plant.assumed.drag": "-1"}, "plant.assumed.drag (set by override): must be >= 0"),
    ({"plant.assumed.gravity": "9"}, "unknown key plant.assumed.gravity"),
    ({"plant.assumed_mass": "2"}, "what the inner loops assume is plant.assumed.mass"),
    ({"plant.assumed.mass": '"heavy"'}, "plant.assumed.mass (set by override): expected a number"),
])
def test_bad_assumed_values_are_one_line_errors(overrides: dict[str, str], message: str) -> None:
    with pytest.raises(ScenarioError) as raised:
        load_scenario(None, overrides)
    assert message in str(raised.value) and "\n" not in str(raised.value), str(raised.value)
