"""The bundled scenarios for graphs that Theorem 1 alone designs unflyable (ring6, formation10):
with the default pole region their designs stay within the plant's reach, and they fly."""

from __future__ import annotations

import pytest

from uavform.controller.closed_loop import closed_loop
from uavform.controller.constraints import TIMESCALE_SEPARATION, pole_figures
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import load_scenario, resolve_scenario


@pytest.mark.parametrize("name, unconstrained_frequency", [("ring6", 60.0), ("formation10", 200.0)])
def test_the_default_design_is_within_the_inner_loops_reach(name: str, unconstrained_frequency: float) -> None:
    scenario = load_scenario(resolve_scenario(name))
    bandwidth = scenario.plant["tilt_ref_bandwidth"]
    assert scenario.synthesis.max_frequency == bandwidth / TIMESCALE_SEPARATION == 25.0
    Kr, Kc, info = flight_gains(scenario)
    figures = pole_figures(closed_loop(scenario.graph, scenario.design_weights(), Kr, Kc).A, Kr, Kc)
    assert info["constrained"] and figures["max_frequency"] <= 25.0 and info["certificate"]["max_frequency"] <= 25.0
    free = load_scenario(resolve_scenario(name), {"synthesis.max_frequency": "inf", "synthesis.depth_weight": "1.0"})
    Kr0, Kc0, info0 = flight_gains(free)  # Theorem 1 as the paper states it
    assert pole_figures(closed_loop(free.graph, free.design_weights(), Kr0, Kc0).A, Kr0, Kc0)[
        "max_frequency"] > unconstrained_frequency  # what Theorem 1 alone asks of the plant
    assert info["gamma"] < 1.1 * info0["gamma"]


@pytest.mark.slow  # a 30 s flight of 10 UAVs
def test_formation10_flies_with_its_defaults(tmp_path) -> None:
    """Unconstrained it saturates the propellers and crashes (docs/synthesis.md); with the
    defaults it settles: every UAV within 0.3 m at 30 s and no saturation after 5 s."""
    scenario = load_scenario(resolve_scenario("formation10"), {"run.duration": "30"})
    outcome = run_scenario(scenario, tmp_path, figures=False, keep=())  # the summary is all it reads
    assert outcome.status == "completed"
    summary = outcome.summary
    assert summary["final_position_error"].max() < 0.3
    assert summary["force_saturation_fraction_after_5s"].max() == 0.0
