"""Tests of ScenarioVariants: one scenario text parsed once, each variant's overrides on its own
copy of what they change, validated with the rules' results reused (a sweep's points): every
variant must be what a fresh ``load_scenario`` gives, error for error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from uavform.orchestrator.analysis.preflight import initial_error, largest_link_delay, loop_key
from uavform.orchestrator.cosim.gains import synthesis_key
from uavform.orchestrator.runs.metadata import plain_data
from uavform.orchestrator.scenario import ScenarioError, load_scenario
from uavform.orchestrator.scenario.files import ScenarioVariants
from uavform.orchestrator.scenario.overrides import _parse_value

# Overrides of nested tables, of array elements and of top-level keys: each must stay with its variant.
NESTED = {"comms.default.delay": "0.05", "leaders[1].velocity": "[2.0, 0.4]", "graph.edges[0].weight": "2.0",
          "formation.offsets[2]": "[-1.5, -1.0]", "plant.mass": "2.5", "run.initial_positions":
          "[[0, 0], [7, -1], [-1, -1], [1, -1], [6, -2], [8, -2]]", "seed": "7"}


def _fresh(path: Path | None, overrides: dict[str, str]) -> object:
    """What a fresh load gives: the plain data of the scenario, or the error's message."""
    try:
        return plain_data(load_scenario(path, overrides))
    except ScenarioError as exc:
        return f"ScenarioError: {exc}"


def _variant(variants: ScenarioVariants, overrides: dict[str, str]) -> object:
    try:
        return plain_data(variants.load(overrides))
    except ScenarioError as exc:
        return f"ScenarioError: {exc}"


def test_an_override_of_one_variant_does_not_reach_another() -> None:
    variants = ScenarioVariants.read(None)
    base = plain_data(variants.load())
    changed = variants.load(NESTED)
    assert changed.comms.default.delay == 0.05 and changed.formation.leaders[1].velocity == (2.0, 0.4)
    assert changed.graph.edges[0].weight == 2.0 and changed.run.initial_positions is not None
    for key, value in NESTED.items():  # each alone, then none: nothing of an earlier variant is left
        assert _variant(variants, {key: value}) == _fresh(None, {key: value}), key
        assert plain_data(variants.load()) == base, key
    assert plain_data(variants.load()) == plain_data(load_scenario())


LINKS = """
[[comms.links]]
receiver = 3
sender = 1
delay = 0.02
"""


@pytest.mark.parametrize("order", ["forward", "backward"])
def test_every_variant_is_validated_as_a_fresh_load(tmp_path: Path, order: str) -> None:
    # comms.links[0] names the link 1 -> 3, which another graph does not have: the comms rules must
    # be judged on each variant's own graph although its [comms] table is the file's.
    path = tmp_path / "links.toml"
    path.write_text(Path(load_scenario().source).read_text() + LINKS)
    cases = [
        {},
        {"comms.default.delay": "0.01", "seed": "1"},
        {"comms.default.delay": "-1"},  # refused, set by override
        {"comms.default.delay": "0.01", "seed": "2"},  # the same tables as a valid variant before
        {"graph.edges[2].sender": "2"},  # 3 <- 2: no link 1 -> 3 any more
        {"graph.edges[2].sender": "2", "comms.links[0].sender": "2"},
        {"comms.rate": "0"},
        {"run.duration": "100000", "leaders[0].velocity": "[50.0, 0.0]"},  # planned too far
        {"formation.groups": "[1, 2, 1, 1, 2]"},
        {"graph.uavs": "7", "graph.theta": "[1, 1, 0, 0, 0, 0, 0]"},
        {"comms.default.delay": "0.01", "seed": "1"},
    ]
    if order == "backward":
        cases.reverse()
    variants = ScenarioVariants.read(path)
    seen = [_variant(variants, overrides) for overrides in cases]
    assert seen == [_fresh(path, overrides) for overrides in cases]
    errors = [s for s in seen if isinstance(s, str)]
    assert len(errors) == 6 and any("no link UAV 1 -> UAV 3" in e for e in errors), errors
    assert any("comms.default.delay (set by override): must be >= 0" in e for e in errors), errors


def test_variants_share_what_their_overrides_leave_alone() -> None:
    variants = ScenarioVariants.read(None)
    a = variants.load({"comms.default.delay": "0.01", "seed": "1"})
    b = variants.load({"comms.default.delay": "0.02", "seed": "2"})
    assert a.graph is b.graph and a.formation is b.formation and a.plant is b.plant  # validated once
    assert a.comms is not b.comms and a.comms.default.delay == 0.01 and b.comms.default.delay == 0.02
    assert a.seed == 1 and b.seed == 2


def test_a_value_text_parsed_before_gives_each_caller_its_own_array() -> None:
    first = _parse_value("[[1.0, 2.0], {a = [3]}]")
    first[0].append(9.0)
    first[1]["a"].clear()
    assert _parse_value("[[1.0, 2.0], {a = [3]}]") == [[1.0, 2.0], {"a": [3]}]


def test_what_is_made_of_shared_parts_is_each_variants_own() -> None:
    # Keys and values made of a scenario's parts are kept for the next scenario of the very same
    # parts (uavform.caches.LastResult): a variant that changes one part must get its own.
    Kr, Kc = np.eye(2, 4), np.eye(2, 4)  # the same arrays for every scenario, as a sweep's points have them

    def made(scenario) -> tuple:
        return (synthesis_key(scenario), loop_key(scenario, Kr, Kc), initial_error(scenario),
                largest_link_delay(scenario), scenario.base_positions(), plain_data(scenario.network_plan()))

    variants = ScenarioVariants.read(None)
    cases = [{}, {"seed": "5"}, {"comms.default.delay": "0.02"}, {"comms.default.delay": "0.02", "seed": "5"},
             {"run.initial_spread": "0.5"}, {"formation.offsets[2]": "[-2.0, -1.0]"}, {"graph.edges[0].weight": "3.0"},
             {"synthesis.solver": '"clarabel"'}, {"plant.mass": "2.5"}, {"run.step": "0.02"}, {}]
    seen = [made(variants.load(overrides)) for overrides in cases]
    assert seen == [made(load_scenario(None, overrides)) for overrides in cases]
    assert len({s[2] for s in seen}) >= 3 and len({s[0] for s in seen}) >= 3  # they do differ
