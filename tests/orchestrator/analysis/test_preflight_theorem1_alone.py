"""orchestrator/analysis/preflight.py on designs without the default pole region (Theorem 1
alone, ``synthesis.max_frequency = inf``) on the bundled formation10 and ring6: refused as
unstable, or for a sliver of margin.

Split from test_preflight.py so that, under ``--dist loadfile``, these syntheses (the slowest of
the pre-flight tests on a cold synthesis cache) run on another worker than the bundled
scenarios' default designs (test_preflight.py's ``test_every_bundled_scenario_passes_with_its_defaults``).
The tests are unchanged."""

from __future__ import annotations

import pytest

from uavform.orchestrator.analysis.preflight import preflight
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.scenario import load_scenario, resolve_scenario


def test_theorem_1_alone_on_formation10_is_refused() -> None:
    """Without the default pole region its design asks 234 rad/s of the plant: certified on the
    model, unstable with the inner loops (the flight diverges at 20 s, docs/synthesis.md)."""
    scenario = load_scenario(resolve_scenario("formation10"), {"synthesis.max_frequency": "inf", "synthesis.depth_weight": "1.0"})
    Kr, Kc, _ = flight_gains(scenario)
    report = preflight(scenario, Kr, Kc)
    assert not report.stable and report.unstable_roots > 0 and "unstable without delay" in report.refusal


def test_a_sliver_of_margin_is_refused_and_a_held_state_counts_as_delay() -> None:
    """Theorem 1 alone on the ring of 6: a model margin of 0.127 ms, not above 0 ms plus a tenth
    of a step (that design limit-cycles with ideal links). A state
    published at 25 Hz is up to 30 ms old at use: that counts, unless the law predicts."""
    from uavform.orchestrator.analysis.preflight import largest_link_delay, preflight
    from uavform.orchestrator.cosim.gains import flight_gains
    from uavform.orchestrator.scenario import load_scenario, resolve_scenario

    free = load_scenario(resolve_scenario("ring6"), {"synthesis.max_frequency": "inf", "synthesis.depth_weight": "1.0"})
    report = preflight(free, *flight_gains(free)[:2])
    assert report.delay_margin == pytest.approx(1.27e-4, rel=0.05)
    assert report.refusal is not None and "0.127 ms, not above the largest link delay 0 ms" in report.refusal
    # (its default design passes: test_preflight.py, test_every_bundled_scenario_passes_with_its_defaults)
    slow = load_scenario(None, {"comms.rate": "25", "comms.default.delay": "0.01"})
    assert largest_link_delay(slow) == (pytest.approx(0.04), "comms.default.delay + the publication interval 1 / comms.rate")
    predicting = load_scenario(None, {"comms.rate": "25", "controller.compensation": '"predict"'})
    assert largest_link_delay(predicting)[0] == 0.0
