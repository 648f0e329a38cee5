"""``uavform margin`` and orchestrator/analysis/margin_report.py: the paper's scenario, the measured plant
(real FMUs built from the scenario's [plant] parameters) against the ideal, and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uavform.controller.margin import axis_loops, delay_margin, unstable_roots
from uavform.orchestrator.analysis.margin_report import margin_report, measured_response
from uavform.orchestrator.scenario import PAPER_SCENARIO, load_scenario

#: Position-heavy gains (per axis) with which even the double integrator has a finite margin.
KR = np.kron([[-1.0, -0.5]], np.eye(2))
KC = np.kron([[-2.0, -1.0]], np.eye(2))


#: The paper's design as Theorem 1 alone makes it: the default pole region follows the plant's
#: tilt-reference bandwidth and would redesign the gains for a slowed plant (tested below).
FREE = {"synthesis.max_frequency": "inf"}


def slowed(bandwidth: float, overrides: dict[str, str] = FREE):
    """The paper's scenario with the tilt-reference filter at ``bandwidth`` rad/s ([plant])."""
    return load_scenario(None, {"plant.tilt_ref_bandwidth": str(bandwidth), **overrides})


def assert_one_line_error(code: int, out: str, err: str, *needles: str) -> None:
    lines = err.strip().splitlines()
    assert code == 2 and out == "" and len(lines) == 1 and lines[0].startswith("uavform: error: "), err
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.mark.parametrize("gains", ["synthesize", "paper"])
def test_paper_scenario_is_delay_independent_with_its_steady_lag(gains) -> None:
    """Synthesized and published gains: no delay destabilizes the loop, on the double integrator,
    the model or the measured plant; the lag per second of delay is 1.392 v (UAVs 1-2) and
    2.392 v (UAVs 3-6) at the leaders' speed v = 1.02 m/s (docs/cosim.md)."""
    report = margin_report(load_scenario(None, {"synthesis.gains": f'"{gains}"'}))
    assert [m.response for m in report.margins] == ["ideal", "model", "measured"]
    assert all(m.delay_independent for m in report.margins)
    v = np.hypot(1.0, 0.2)
    assert report.lag_magnitude() == pytest.approx([1.392 * v] * 2 + [2.392 * v] * 4, rel=2e-3)
    assert report.lag[:, 0] == pytest.approx([-1.392] * 2 + [-2.392] * 4, rel=2e-3)  # behind, along x
    measurement = report.responses[2]["measurement"]
    assert measurement["amplitude"] == 0.05 and len(measurement["points"]["omega"]) <= 20
    assert measurement["band"][1] >= 0.99 * report.margins[2].search_limit  # up to where no crossing can be


@pytest.mark.slow
def test_measured_plant_gives_a_smaller_margin_and_a_slowed_one_smaller_still(paper_graph) -> None:
    """Gains with a finite margin on the double integrator: the measured plant (default inner
    loops) lags, so its margin is smaller; slowing the tilt-reference filter to 30 rad/s makes
    it smaller still. The measured margins are within 1 % of the linear model's, and the
    measured loop is stable at 0.9 margin and unstable at 1.1 margin."""
    ideal = delay_margin(paper_graph, KR, KC).margin
    margins = []
    for scenario in (load_scenario(), slowed(30.0)):
        response = measured_response(scenario, paper_graph, KR, KC)
        result = delay_margin(paper_graph, KR, KC, response)
        model = margin_report_model(scenario)
        assert result.margin == pytest.approx(model, rel=0.01)
        loop = axis_loops(paper_graph, KR, KC)[0]
        assert unstable_roots(loop, response, 0.9 * result.margin) == 0
        assert unstable_roots(loop, response, 1.1 * result.margin) == 2  # a complex pair
        margins.append(result.margin)
    assert ideal > margins[0] > margins[1] > 0
    assert ideal - margins[0] > 0.05 and margins[0] - margins[1] > 0.05  # not rounding


def margin_report_model(scenario) -> float:
    """The linear model's margin for KR, KC on the scenario's plant."""
    from uavform.controller.margin import PlantResponse
    from uavform.plant.frequency_response import linear_response

    parameters = scenario.plant_parameters()
    model = PlantResponse("model", lambda w: linear_response(w, parameters, h=scenario.run.step))
    return delay_margin(scenario.graph, KR, KC, model).margin


@pytest.mark.slow
def test_slowed_inner_loops_give_the_paper_scenario_a_finite_margin() -> None:
    """With the synthesized gains the double integrator is delay-independent; at 20 rad/s the
    measured plant has a margin of about 19 ms near the UAV 1-2 mode's crossover (18 rad/s),
    with measured points on both sides of the crossing; at 19 rad/s it is smaller still, and at
    18 rad/s the loop is unstable without delay (margin 0)."""
    report = margin_report(slowed(20.0), ("ideal", "measured"))
    ideal, measured = report.margins
    assert ideal.delay_independent
    assert measured.stable_at_zero and 0.01 < measured.margin < 0.03 and 16 < measured.omega < 20
    assert measured.crossings[0].destabilizing
    omegas = np.array(report.responses[1]["measurement"]["points"]["omega"])
    assert np.any((omegas < measured.omega) & (omegas > measured.omega / 1.1))
    assert np.any((omegas > measured.omega) & (omegas < measured.omega * 1.1))
    slower = margin_report(slowed(19.0), ("measured",)).margins[0]
    assert 0 < slower.margin < measured.margin - 0.005
    slowest = margin_report(slowed(18.0), ("measured",)).margins[0]
    assert slowest.margin == 0.0 and slowest.unstable_at_zero == 4  # a complex pair per axis


def test_cli_json_is_one_object(cli) -> None:
    code, out, err = cli("margin", "--plant", "ideal", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["scenario"] == "paper" and data["gains"]["source"] == "synthesized"
    (ideal,) = data["responses"]
    assert ideal["response"] == "ideal" and ideal["margin"] is None and ideal["delay_independent"]
    assert [row["uav"] for row in data["lag_per_second"]] == [1, 2, 3, 4, 5, 6]
    assert data["lag_per_second"][2]["lag_m_per_s"] == pytest.approx(2.392 * np.hypot(1.0, 0.2), rel=2e-3)


@pytest.mark.slow
def test_cli_table_with_a_slowed_plant(cli, tmp_path) -> None:
    path = tmp_path / "slow.toml"
    path.write_text(PAPER_SCENARIO.read_text() + "\n[plant]\ntilt_ref_bandwidth = 20.0\n")
    code, out, err = cli("margin", str(path), "--set", "synthesis.max_frequency=inf")
    assert code == 0, err
    rows = {line.split()[0]: line for line in out.splitlines() if line.startswith("  ")}
    assert "none (delay-independent)" in rows["ideal"]
    assert "rad/s" in rows["measured"] and " s " in rows["measured"]
    assert "amplitude 0.05 m/s^2" in out and "Steady lag per second of delay" in out


def test_cli_bad_input_is_one_line_exit_2(cli, tmp_path) -> None:
    assert_one_line_error(*cli("margin", str(tmp_path / "nope.toml")), "nope.toml")
    assert_one_line_error(*cli("margin", "--amplitude", "0"), "--amplitude", "> 0 m/s^2")
    assert_one_line_error(*cli("margin", "--amplitude", "inf"), "--amplitude")
    path = tmp_path / "infeasible.toml"
    path.write_text(PAPER_SCENARIO.read_text().replace('gains = "synthesize"', 'gains = "synthesize"\nmax_gamma = 2.0\ndepth_weight = 1.0'))
    assert_one_line_error(*cli("margin", str(path), "--plant", "ideal"), "infeasible")
    with pytest.raises(SystemExit) as exc:
        cli("margin", "--plant", "bogus")
    assert exc.value.code == 2
    assert_one_line_error(*cli("margin", "--set", "plant.tilt_ref_bandwidth"), "--set expects KEY=VALUE")
    assert_one_line_error(*cli("margin", "--set", "plant.tilt_ref_bandwidth=-1"), "plant.tilt_ref_bandwidth")


def test_cli_set_overrides_like_run(cli) -> None:
    """--set slows the plant as a [plant] table would: the same finite model margin."""
    code, out, err = cli("margin", "--plant", "model", "--json", "--set", "plant.tilt_ref_bandwidth=20",
                         "--set", "synthesis.max_frequency=inf")
    assert code == 0, err
    (model,) = json.loads(out)["responses"]
    assert model["margin"] == pytest.approx(0.01472, rel=2e-3)


def test_the_default_design_follows_a_slowed_plant() -> None:
    """With the default pole region (|lambda| <= tilt_ref_bandwidth / 4) a plant slowed to
    20 rad/s gets a design within 5 rad/s, which has no delay margin problem where the paper's
    design had 14.7 ms (the model plant)."""
    report = margin_report(slowed(20.0, {}), ("model",))
    (model,) = report.margins
    assert model.margin is None or model.margin > 0.1
    assert load_scenario(None, {"plant.tilt_ref_bandwidth": "20"}).synthesis.max_frequency == 5.0


def test_library_rejects_unknown_plant_responses() -> None:
    with pytest.raises(ValueError, match="allowed: ideal, model, measured"):
        margin_report(load_scenario(), ("ideal", "fast"))
