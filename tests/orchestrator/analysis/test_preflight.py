"""orchestrator/analysis/preflight.py: the pre-flight check of a scenario and its flight gains
(stability and delay margin with the model plant, the largest link delay, the predicted settling
time), without flying."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavform.controller.margin import delay_margin
from uavform.orchestrator.analysis.margin_report import model_responses
from uavform.orchestrator.analysis.preflight import (
    JITTER_FACTOR,
    PreflightRefused,
    PreflightReport,
    checked_preflight,
    initial_error,
    largest_link_delay,
    loop_key,
    predict_loop,
    preflight,
    settling_time,
)
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.scenario import load_scenario, resolve_scenario

#: The paper's scenario with the tilt-reference filter at 20 rad/s, flown with the published
#: gains (Eqs. 25-26: fixed, whatever the synthesis makes of the slowed plant): a finite margin
#: with the model plant, 9.41 ms (docs/analysis.md).
SLOW = {"plant.tilt_ref_bandwidth": "20", "synthesis.gains": '"paper"'}


def check(overrides: dict[str, str] | None = None) -> PreflightReport:
    scenario = load_scenario(None, overrides or {})
    Kr, Kc, _ = flight_gains(scenario)
    return preflight(scenario, Kr, Kc)


def model_margin(overrides: dict[str, str]) -> float | None:
    """The margin ``uavform margin --plant model`` reports, computed here on its own."""
    scenario = load_scenario(None, overrides)
    Kr, Kc, _ = flight_gains(scenario)
    return delay_margin(scenario.graph, Kr, Kc, model_responses(scenario)).margin


@pytest.mark.parametrize("gains", ["synthesize", "paper"])
def test_the_paper_scenario_passes_without_a_warning(gains) -> None:
    """Delay-independent with the model plant, ideal links, and 60 s leave the settling time
    (the flights settle in 31-37 s, docs/cosim.md) and the 10 s verdict window."""
    report = check({"synthesis.gains": f'"{gains}"'})
    assert report.ok and report.stable and report.unstable_roots == 0 and report.warnings == ()
    assert report.delay_margin is None and report.largest_delay == 0.0
    assert 30.0 < report.predicted_settling_time < 40.0
    assert report.predicted_settling_time + 10.0 < 60.0
    assert report.seconds < 1.0  # the model plant: no FMU


def test_the_settling_time_is_the_slowest_mode_from_the_largest_start_error() -> None:
    scenario = load_scenario(None, {})
    report = check()
    plan = scenario.formation
    errors = [np.hypot(*(np.asarray(p[:2]) - plan.leaders[plan.groups[i - 1] - 1].position - plan.offsets[i - 1]))
              for i, p in scenario.initial_positions().items()]
    assert report.initial_error == pytest.approx(max(errors)) == pytest.approx(initial_error(scenario))
    assert 2.06 < report.initial_error < 2.06 + 1.0  # the default shift (-2, 0.5) m and a 1 m spread
    assert report.predicted_settling_time == pytest.approx(math.log(report.initial_error / 0.05)
                                                           / -report.spectral_abscissa)
    # the spread moves the starts, so the start error: without it, every UAV is 2.06 m off
    assert initial_error(load_scenario(None, {"run.initial_spread": "0"})) == pytest.approx(np.hypot(2.0, 0.5))
    assert settling_time(-0.1, 0.01, 0.05) == 0.0 and settling_time(0.0, 1.0, 0.05) is None


@pytest.mark.parametrize("duration, warned", [(20, True), (30, True), (60, False)])
def test_a_duration_shorter_than_settling_and_window_warns(duration, warned) -> None:
    report = check({"run.duration": str(duration)})
    assert report.ok  # a warning, never a refusal
    assert bool(report.warnings) is warned
    if warned:
        (warning,) = report.warnings
        assert warning.startswith(f"pre-flight: run.duration {duration} s is shorter than the predicted settling time")
        assert "run.verdict_window 10 s" in warning
    # a longer verdict window needs a longer flight
    assert check({"run.duration": "60", "run.verdict_window": "30"}).warnings


def test_a_delay_above_the_model_margin_is_refused() -> None:
    margin = model_margin(SLOW)
    assert 0.005 < margin < 0.015
    below = check({**SLOW, "comms.default.delay": f"{0.8 * margin:.4f}"})
    assert below.ok and below.delay_margin == pytest.approx(margin)
    above = check({**SLOW, "comms.default.delay": "0.03"})
    assert not above.ok and above.stable and above.largest_delay == 0.03
    assert above.refusal == (f"pre-flight: the delay margin with the plant model is {1e3 * margin:.3g} ms, below "
                             "the largest link delay 30 ms (comms.default.delay)")


def test_jitter_counts_three_times_and_is_named() -> None:
    assert JITTER_FACTOR == 3.0
    report = check({**SLOW, "comms.default.delay": "0.005", "comms.default.jitter": "0.004"})
    assert report.largest_delay == pytest.approx(0.017)
    assert report.largest_delay_source == "comms.default.delay + 3 comms.default.jitter"
    assert not report.ok and "17 ms (comms.default.delay + 3 comms.default.jitter)" in report.refusal


def test_the_largest_delay_is_over_the_links_that_exist_between_uavs() -> None:
    """Per-link and per-sender overrides name their key; a UAV that sends to nobody (UAV 3)
    and the leaders' links (a known signal, no feedback) do not count; a link override that
    changes only the loss keeps the delay it inherits, and its source."""
    def largest(overrides: dict[str, str]) -> tuple[float, str]:
        return largest_link_delay(load_scenario(None, {"comms.default.delay": "0.01", **overrides}))

    assert largest({}) == (0.01, "comms.default.delay")
    assert largest({"comms.links": "[{sender = 1, receiver = 2, delay = 0.05}]"}) == (0.05, "comms.links[0].delay")
    assert largest({"comms.senders": "[{sender = 3, delay = 0.05}, {sender = 2, delay = 0.02}]"}) == \
        (0.02, "comms.senders[1].delay")
    assert largest({"comms.senders": "[{sender_leader = 1, delay = 0.5}]"}) == (0.01, "comms.default.delay")
    assert largest({"comms.links": "[{sender_leader = 1, receiver = 1, delay = 0.5}]"}) == (0.01, "comms.default.delay")
    assert largest({"comms.senders": "[{sender = 1, delay = 0.03}]",
                    "comms.links": "[{sender = 1, receiver = 3, loss = 0.1}]"}) == (0.03, "comms.senders[0].delay")
    assert largest({"comms.senders": "[{sender = 2, jitter = 0.01}]"}) == \
        (pytest.approx(0.04), "comms.default.delay + 3 comms.senders[0].jitter")
    # a leader's delay is never refused, however long
    assert check({**SLOW, "comms.senders": "[{sender_leader = 1, delay = 0.5}]"}).ok


@pytest.mark.parametrize("overrides, roots", [({"synthesis.gain_scale": "-1"}, 12),
                                              ({**SLOW, "plant.tilt_ref_bandwidth": "18"}, 4)])
def test_an_unstable_loop_is_refused_as_unstable(overrides, roots) -> None:
    """gain_scale -1 (Eq. 6 unstable too) and inner loops too slow for the published gains
    (Eq. 6 stable, the model plant not: docs/analysis.md's table)."""
    report = check(overrides)
    assert not report.stable and report.unstable_roots == roots and report.delay_margin == 0.0
    assert report.predicted_settling_time is None and report.warnings == ()
    assert report.refusal.startswith("pre-flight: the loop with the plant model is unstable without delay "
                                     f"({roots} roots")


def test_the_modes() -> None:
    """"refuse" raises with how to fly anyway; "warn" returns the refusal as a warning; "off"
    does not check."""
    refused = {**SLOW, "comms.default.delay": "0.03"}
    scenario = load_scenario(None, refused)
    Kr, Kc, _ = flight_gains(scenario)
    with pytest.raises(PreflightRefused) as info:
        checked_preflight(scenario, Kr, Kc)
    assert str(info.value).endswith('(comms.default.delay); set run.preflight = "warn" to fly anyway')
    assert "\n" not in str(info.value)
    warned = checked_preflight(load_scenario(None, {**refused, "run.preflight": '"warn"'}), Kr, Kc)
    assert warned.mode == "warn" and warned.warnings == (warned.refusal,)
    assert checked_preflight(load_scenario(None, {**refused, "run.preflight": '"off"'}), Kr, Kc) is None
    assert checked_preflight(load_scenario(None, {"run.duration": "20", "run.preflight": '"off"'}), Kr, Kc) is None


def test_run_preflight_is_validated(error_of) -> None:
    assert load_scenario().run.preflight == "refuse"
    message = error_of(None, {"run.preflight": '"on"'})
    assert 'run.preflight' in message and '"refuse", "warn", "off"' in message


def test_the_report_round_trips_and_the_loop_key_ignores_the_delays() -> None:
    """A sweep predicts the loop once per key and hands the report to its workers as JSON."""
    report = check({**SLOW, "run.duration": "20", "run.preflight": '"warn"', "comms.default.delay": "0.03"})
    assert PreflightReport.from_dict(report.as_dict()) == report
    a, b, c = (load_scenario(None, o) for o in ({**SLOW, "comms.default.delay": "0.01"},
                                                 {**SLOW, "comms.default.delay": "0.05", "run.duration": "20"},
                                                 {"comms.default.delay": "0.01"}))
    Kr, Kc, _ = flight_gains(a)
    assert loop_key(a, Kr, Kc) == loop_key(b, Kr, Kc) != loop_key(c, Kr, Kc)
    assert loop_key(a, Kr, Kc) != loop_key(a, 2 * Kr, Kc)
    loop = predict_loop(a, Kr, Kc)
    assert preflight(b, Kr, Kc, loop).delay_margin == loop.delay_margin
    assert not preflight(b, Kr, Kc, loop).ok


def test_without_a_per_axis_margin_stability_is_judged_on_eq6() -> None:
    """Gains that couple the axes have no per-axis margin: a warning, stability from Eq. 6;
    no gains at all (gain_scale 0) leave the double integrators on the imaginary axis: refused."""
    scenario = load_scenario(None, {"comms.default.delay": "0.05"})
    Kr, Kc, _ = flight_gains(scenario)
    coupled = Kr.copy()
    coupled[0, 1] = 0.1
    report = preflight(scenario, coupled, Kc)
    assert report.ok and report.stable and report.unstable_roots is None and report.delay_margin is None
    assert "couples the axes" in report.margin_error
    assert report.warnings[0].startswith("pre-flight: no delay margin with the plant model (Kr's position block")
    zero = check({"synthesis.gain_scale": "0"})
    assert not zero.stable and zero.delay_margin == 0.0 and zero.spectral_abscissa == pytest.approx(0.0, abs=1e-12)
    assert zero.refusal.startswith("pre-flight: the closed loop of Eq. 6 is not stable (spectral abscissa 0 1/s")


@pytest.mark.parametrize("name", ["paper", "paper3d", "ring6", "formation10"])
def test_every_bundled_scenario_passes_with_its_defaults(name) -> None:
    scenario = load_scenario(resolve_scenario(name))
    Kr, Kc, _ = flight_gains(scenario)
    report = preflight(scenario, Kr, Kc)
    assert report.ok and report.warnings == ()
    assert report.predicted_settling_time + scenario.run.verdict_window < scenario.run.duration
