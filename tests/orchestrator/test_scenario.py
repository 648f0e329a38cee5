"""Tests of orchestrator.scenario: the paper's scenario, defaults, errors and overrides."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from tests import REPO
from uavform.controller.graph import Edge
from uavform.controller.law import LeaderPlan
from uavform.orchestrator.scenario import (
    PAPER_SCENARIO,
    SCHEMA,
    SaturationSpec,
    load_scenario,
)


# A small valid scenario: 3 UAVs, 2 leaders; each error case edits it (append text and/or
# (old, new) replacements) so that exactly one thing is wrong.
BASE = """\
name = "small"

[graph]
uavs = 3
theta = [1, 1, 0]
edges = [
    { receiver = 2, sender = 1, weight = 2.0 },
    { receiver = 3, sender = 1 },
]

[formation]
groups = [1, 2, 1]
offsets = [[0.0, 0.0], [0.0, 0.0], [-1.0, -1.0]]

[[leaders]]
position = [0.0, 0.0]
velocity = [1.0, 0.0]

[[leaders]]
position = [5.0, 0]
"""


def write(tmp_path: Path, text: str, name: str = "x.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --- the paper's scenario ------------------------------------------------------------------


def test_paper_scenario_values(paper_graph) -> None:
    s = load_scenario()
    assert s.source == PAPER_SCENARIO
    assert PAPER_SCENARIO == REPO / "uavform" / "scenarios" / "paper.toml"
    assert s.name == "paper"
    assert s.graph.n_uavs == 6
    assert s.graph.theta.tolist() == [1, 1, 0, 0, 0, 0]
    pairs = [(e.receiver, e.sender) for e in s.graph.edges]
    assert pairs == [(1, 2), (2, 1), (3, 1), (4, 1), (5, 2), (6, 2)]
    assert all(e.weight == 1.0 for e in s.graph.edges)
    assert s.graph == paper_graph  # the bundled scenario flies controller.graph.paper_graph()
    assert s.formation.dimension == 2
    assert s.formation.groups == (1, 2, 1, 1, 2, 2)
    assert s.formation.offsets == ((0, 0), (0, 0), (-1, -1), (1, -1), (-1, -1), (1, -1))
    assert s.formation.leaders == (LeaderPlan((0.0, 0.0), (1.0, 0.2)), LeaderPlan((7.0, -1.0), (1.0, 0.2)))
    # p_vl2 = [t + 7, 0.2 t - 1]
    np.testing.assert_allclose(s.formation.leaders[1].state(10.0)[0], [17.0, 1.0])
    assert s.saturation == SaturationSpec((0.0, 20.0), (-5.0, 5.0))
    assert s.synthesis.solver == "auto"
    assert s.synthesis.gains == "synthesize"
    assert s.synthesis.C is None and s.synthesis.D is None and s.synthesis.Dd is None


def test_paper_scenario_same_as_explicit_path() -> None:
    assert load_scenario(PAPER_SCENARIO) == load_scenario(None)


def test_paper_comm_graph() -> None:
    graph = load_scenario().graph
    assert graph.n_uavs == 6
    assert graph.leader_informed == [1, 2]
    expected_L = np.array([
        [1, -1, 0, 0, 0, 0],
        [-1, 1, 0, 0, 0, 0],
        [-1, 0, 1, 0, 0, 0],
        [-1, 0, 0, 1, 0, 0],
        [0, -1, 0, 0, 1, 0],
        [0, -1, 0, 0, 0, 1],
    ], dtype=float)
    np.testing.assert_array_equal(graph.L, expected_L)


def test_paper_commented_matrices_are_the_model_defaults(tmp_path: Path) -> None:
    """The commented C, D, Dd lines in paper.toml are valid and equal controller.model's."""
    from uavform.controller.model import DesignWeights

    text = PAPER_SCENARIO.read_text(encoding="utf-8")
    uncommented = re.sub(r"^# (C|D|Dd) = ", r"\1 = ", text, flags=re.MULTILINE)
    assert uncommented.count("\nC = ") == uncommented.count("\nD = ") == 1
    synthesis = load_scenario(write(tmp_path, uncommented)).synthesis
    default = DesignWeights.default(2)
    np.testing.assert_array_equal(synthesis.C, default.C)
    np.testing.assert_array_equal(synthesis.D, default.D)
    np.testing.assert_array_equal(synthesis.Dd, default.Dd)


# --- defaults ------------------------------------------------------------------------------


def test_base_values_and_defaults(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, BASE))
    assert s.name == "small"
    assert s.description == ""
    assert s.graph.edges == (Edge(2, 1, 2.0), Edge(3, 1, 1.0))
    assert s.formation.dimension == 2
    assert s.formation.leaders[1] == LeaderPlan((5.0, 0.0), (0.0, 0.0))
    assert isinstance(s.formation.leaders[1].position[1], float)
    assert s.saturation == SaturationSpec((0.0, 20.0), (-5.0, 5.0))
    assert (s.synthesis.solver, s.synthesis.gains) == ("auto", "synthesize")
    assert s.synthesis.C is None and s.synthesis.D is None and s.synthesis.Dd is None


def test_minimal_defaults(tmp_path: Path) -> None:
    text = """\
[graph]
uavs = 2
theta = [1, 1]

[formation]
offsets = [[0, 0], [1, 0]]

[[leaders]]
position = [0, 0]
"""
    s = load_scenario(write(tmp_path, text, "minimal.toml"))
    assert s.name == "minimal"  # the file name
    assert s.graph.edges == ()
    assert s.formation.groups == (1, 1)
    assert s.formation.offsets == ((0.0, 0.0), (1.0, 0.0))
    assert s.formation.leaders == (LeaderPlan((0.0, 0.0), (0.0, 0.0)),)


def test_partial_tables_keep_other_defaults(tmp_path: Path) -> None:
    text = BASE + """
[saturation]
tilt_torque = [-3, 3]

[synthesis]
gains = "paper"
D = [[1, 0], [0, 1], [0.5, 0], [0, 0.5]]
"""
    s = load_scenario(write(tmp_path, text))
    assert s.saturation == SaturationSpec((0.0, 20.0), (-3.0, 3.0))
    assert s.synthesis.gains == "paper" and s.synthesis.solver == "auto"
    assert s.synthesis.D.shape == (4, 2) and s.synthesis.D[2, 0] == 0.5
    assert s.synthesis.C is None
    with pytest.raises(ValueError):
        s.synthesis.D[0, 0] = 3.0  # read-only


def test_three_dimensional_formation(tmp_path: Path, error_of) -> None:
    text = BASE.replace("[[0.0, 0.0], [0.0, 0.0], [-1.0, -1.0]]",
                        "[[0, 0, 0], [0, 0, 0], [1, 1, 1]]")
    text = text.replace("[formation]", "[formation]\ndimension = 3")
    text = text.replace("[0.0, 0.0]", "[0.0, 0.0, 0.0]").replace("[1.0, 0.0]", "[1.0, 0.0, 0.0]")
    text = text.replace("[5.0, 0]", "[5.0, 0, 10.0]")
    text = text.replace("position = [0.0, 0.0, 0.0]", "position = [0.0, 0.0, 2.0]")  # above the ground
    s = load_scenario(write(tmp_path, text))
    assert s.formation.dimension == 3
    assert s.plant_parameters()["alt_hold"] == 0.0
    assert s.initial_positions() == {1: (-2.0, 0.5, 2.0), 2: (3.0, 0.5, 10.0), 3: (-1.0, 1.5, 3.0)}
    assert s.formation.leaders[1] == LeaderPlan((5.0, 0.0, 10.0), (0.0, 0.0, 0.0))
    bad = text + "\n[synthesis]\nC = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n"
    message = error_of(write(tmp_path, bad, "bad.toml"))
    assert "synthesis.C: expected a 6 x 6 matrix (2n x 2n, n = 3), got 4 x 4" in message


# --- errors --------------------------------------------------------------------------------

ERRORS = {
    "unknown top-level key": (
        ("[plants]\nmass = 1.0\n", None),
        ["plants: unknown key", "allowed at the top level", "did you mean 'plant'"],
    ),
    "unknown nested key": (
        (None, ("[formation]", "[formation]\ndimensions = 2")),
        ["formation.dimensions: unknown key", "did you mean 'dimension'"],
    ),
    "unknown key in an edge": (
        (None, ("{ receiver = 3, sender = 1 }", "{ receiver = 3, sender = 1, w = 1 }")),
        ["graph.edges[1].w: unknown key", "receiver, sender, weight"],
    ),
    "bool as integer": (
        (None, ("uavs = 3", "uavs = true")),
        ["graph.uavs: expected an integer, got boolean true"],
    ),
    "bool as number": (
        (None, ("weight = 2.0", "weight = false")),
        ["graph.edges[0].weight: expected a number, got boolean false"],
    ),
    "float as integer": (
        (None, ("theta = [1, 1, 0]", "theta = [1, 1.0, 0]")),
        ["graph.theta[1]: expected an integer, got float 1.0"],
    ),
    "string as number": (
        (None, ('position = [5.0, 0]', 'position = [5.0, "0"]')),
        ['leaders[1].position[1]: expected a number, got string "0"'],
    ),
    "string as table": (
        (None, ('name = "small"', 'name = "small"\nsynthesis = "x"')),
        ['synthesis: expected a table, got string "x"'],
    ),
    "non-finite number": (
        (None, ("velocity = [1.0, 0.0]", "velocity = [nan, 0.0]")),
        ["leaders[0].velocity[0]: must be a finite number, got nan"],
    ),
    "out of range: uavs": (
        (None, ("uavs = 3", "uavs = 0")),
        ["graph.uavs: must be >= 1, got 0"],
    ),
    "out of range: dimension": (
        (None, ("[formation]", "[formation]\ndimension = 4")),
        ["formation.dimension: must be 2 or 3, got 4"],
    ),
    "out of range: theta value": (
        (None, ("theta = [1, 1, 0]", "theta = [1, 2, 0]")),
        ["graph.theta[1]: must be 0 or 1, got 2"],
    ),
    "out of range: negative propeller force": (
        ("\n[saturation]\npropeller_force = [-1.0, 20.0]\n", None),
        ["saturation.propeller_force: lower bound must be >= 0 N", "got -1.0"],
    ),
    "out of range: lower >= upper": (
        ("\n[saturation]\ntilt_torque = [5.0, -5.0]\n", None),
        ["saturation.tilt_torque: lower bound must be < upper bound, got [5.0, -5.0]"],
    ),
    "saturation not a pair": (
        ("\n[saturation]\ntilt_torque = [-5.0, 0.0, 5.0]\n", None),
        ["saturation.tilt_torque: expected [lower, upper] (N.m), got 3 numbers"],
    ),
    "wrong matrix shape": (
        ("\n[synthesis]\nD = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n", None),
        ["synthesis.D: expected a 4 x 2 matrix (2n x n, n = 2), got 4 x 4"],
    ),
    "ragged matrix": (
        ("\n[synthesis]\nC = [[1, 0, 0, 0], [0, 1, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n", None),
        ["synthesis.C: ragged matrix: row 1 has 3 entries but row 0 has 4"],
    ),
    "matrix not an array of rows": (
        ("\n[synthesis]\nDd = [0, 0, 0, 0]\n", None),
        ["synthesis.Dd: expected an array of arrays of numbers, got array [0, 0, 0, 0]"],
    ),
    "non-finite matrix entry": (
        ("\n[synthesis]\nDd = [[0, 0], [0, inf], [0, 0], [0, 0]]\n", None),
        ["synthesis.Dd[1][1]: must be a finite number, got inf"],
    ),
    "bad solver name": (
        ('\n[synthesis]\nsolver = "mosek"\n', None),
        ['synthesis.solver: must be one of "auto", "casadi", "clarabel", got "mosek"'],
    ),
    "bad gains": (
        ('\n[synthesis]\ngains = "published"\n', None),
        ['synthesis.gains: must be "synthesize" or "paper", got "published"'],
    ),
    "theta wrong length": (
        (None, ("theta = [1, 1, 0]", "theta = [1, 1]")),
        ["graph.theta: expected 3 entries (one per UAV, graph.uavs = 3), got 2"],
    ),
    "edge id out of range": (
        (None, ("{ receiver = 3, sender = 1 }", "{ receiver = 3, sender = 4 }")),
        ["graph.edges[1].sender: must be a UAV id in 1..3 (graph.uavs = 3), got 4"],
    ),
    "edge id zero": (
        (None, ("{ receiver = 3, sender = 1 }", "{ receiver = 0, sender = 1 }")),
        ["graph.edges[1].receiver: must be a UAV id in 1..3", "got 0"],
    ),
    "self-loop": (
        (None, ("{ receiver = 3, sender = 1 }", "{ receiver = 3, sender = 3 }")),
        ["graph.edges[1]: self-loop 3 <- 3 is not allowed"],
    ),
    "duplicate edge": (
        (None, ("{ receiver = 3, sender = 1 }", "{ receiver = 2, sender = 1 }")),
        ["graph.edges[1]: duplicate edge 2 <- 1 (also graph.edges[0])"],
    ),
    "non-positive weight": (
        (None, ("weight = 2.0", "weight = -1.0")),
        ["graph.edges[0].weight: must be > 0, got -1.0 (edge 2 <- 1)"],
    ),
    "zero weight": (
        (None, ("weight = 2.0", "weight = 0")),
        ["graph.edges[0].weight: must be > 0, got 0.0 (edge 2 <- 1)"],
    ),
    "group names a nonexistent leader": (
        (None, ("groups = [1, 2, 1]", "groups = [1, 2, 3]")),
        ["formation.groups[2] (UAV 3): leader 3 does not exist", "numbered 1..2"],
    ),
    "group zero": (
        (None, ("groups = [1, 2, 1]", "groups = [1, 2, 0]")),
        ["formation.groups[2]: must be >= 1, got 0"],
    ),
    "unused leader": (
        (None, ("groups = [1, 2, 1]", "groups = [1, 1, 1]")),
        ["leaders[1] (leader 2): not used by any group", "formation.groups = [1, 1, 1]"],
    ),
    "groups wrong length": (
        (None, ("groups = [1, 2, 1]", "groups = [1, 2]")),
        ["formation.groups: expected 3 entries (one per UAV, graph.uavs = 3), got 2"],
    ),
    "offset of wrong length": (
        (None, ("[-1.0, -1.0]]", "[-1.0, -1.0, 0.0]]")),
        ["formation.offsets[2] (UAV 3): expected 2 numbers (formation.dimension = 2), got 3"],
    ),
    "offsets wrong count": (
        (None, ("[[0.0, 0.0], [0.0, 0.0], [-1.0, -1.0]]", "[[0.0, 0.0], [0.0, 0.0]]")),
        ["formation.offsets: expected 3 entries (one per UAV, graph.uavs = 3), got 2"],
    ),
    "leader position of wrong length": (
        (None, ("position = [5.0, 0]", "position = [5.0]")),
        ["leaders[1].position (leader 2): expected 2 numbers", "got 1"],
    ),
    "missing required key": (
        (None, ("uavs = 3\n", "")),
        ["graph.uavs: required key is missing"],
    ),
    "missing required table": (
        (None, ("[[leaders]]\nposition = [0.0, 0.0]\nvelocity = [1.0, 0.0]\n\n[[leaders]]\n"
                "position = [5.0, 0]\n", "")),
        ["leaders: required table is missing"],
    ),
    "empty leaders": (
        (None, ("[[leaders]]\nposition = [0.0, 0.0]\nvelocity = [1.0, 0.0]\n\n[[leaders]]\n"
                "position = [5.0, 0]\n", ""), ('name = "small"', 'name = "small"\nleaders = []')),
        ["leaders: at least one [[leaders]] table is required"],
    ),
    "empty name": (
        (None, ('name = "small"', 'name = "  "')),
        ["name: must not be empty"],
    ),
    "unreachable UAV (controller.graph)": (
        (None, ("{ receiver = 3, sender = 1 }", "{ receiver = 1, sender = 3 }")),
        ["x.toml: graph: ", "UAV(s) 3 cannot be reached"],
    ),
    "TOML syntax error": (
        (None, ("[formation]", "[formation")),
        ["x.toml: invalid TOML: ", "line 11"],
    ),
}


@pytest.mark.parametrize("case", list(ERRORS), ids=list(ERRORS))
def test_errors_name_the_key(tmp_path: Path, case: str, error_of) -> None:
    (append, *replacements), fragments = ERRORS[case]
    text = BASE
    for replacement in replacements:
        if replacement is None:
            continue
        old, new = replacement
        assert old in text, f"test bug: {old!r} not in the scenario text"
        text = text.replace(old, new, 1)
    if append is not None:
        text += append
    path = write(tmp_path, text)
    message = error_of(path)
    assert message.startswith(f"{path}: ")
    for fragment in fragments:
        assert fragment in message, message


def test_missing_file(tmp_path: Path, error_of) -> None:
    path = tmp_path / "nope.toml"
    message = error_of(path)
    assert message.startswith(f"{path}: cannot read scenario file")
    assert "No such file" in message


def test_error_is_a_value_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError):
        load_scenario(tmp_path / "nope.toml")


# --- overrides -----------------------------------------------------------------------------


def test_overrides_change_values() -> None:
    s = load_scenario(overrides={
        "synthesis.solver": "clarabel",  # bare string
        "synthesis.gains": '"paper"',  # TOML string
        "graph.edges[2].weight": "2.5",
        "leaders[1].velocity": "[0.5, 0]",
        "formation.offsets[3]": "[2, -2]",
        "saturation.tilt_torque": "[-1, 1]",
        "description": "overridden text",
    })
    assert s.synthesis.solver == "clarabel"
    assert s.synthesis.gains == "paper"
    assert s.graph.edges[2] == Edge(3, 1, 2.5)
    assert s.formation.leaders[1].velocity == (0.5, 0.0)
    assert s.formation.offsets[3] == (2.0, -2.0)
    assert s.saturation.tilt_torque == (-1.0, 1.0)
    assert s.description == "overridden text"
    # the file itself is untouched
    assert load_scenario().synthesis.solver == "auto"


def test_override_creates_absent_table(tmp_path: Path) -> None:
    path = write(tmp_path, BASE)
    C = "[[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]"
    s = load_scenario(path, {"synthesis.C": C})
    np.testing.assert_array_equal(np.diag(s.synthesis.C), [2, 2, 1, 1])


def test_override_replaces_whole_array_of_tables() -> None:
    s = load_scenario(overrides={"leaders": "[{position = [1.0, 2.0]}]",
                                 "formation.groups": "[1, 1, 1, 1, 1, 1]"})
    assert s.formation.leaders == (LeaderPlan((1.0, 2.0), (0.0, 0.0)),)


@pytest.mark.parametrize(
    ("key", "value", "fragments"),
    [
        ("synthesis.solverr", "casadi",
         ["override 'synthesis.solverr': unknown key synthesis.solverr", "did you mean 'solver'"]),
        ("plant.mas", "1.0", ["override 'plant.mas': unknown key plant.mas", "did you mean 'mass'"]),
        ("graph.edges[0].w", "1.0", ["unknown key graph.edges[0].w"]),
        ("graph.edges[9].weight", "1.0", ["graph.edges has 6 element(s)", "got index 9"]),
        ("leaders.position", "[0, 0]", ["leaders is an array of tables"]),
        ("graph.uavs[0]", "1", ["graph.uavs is not an array"]),
        ("synthesis.C[0][0]", "1.0", ["synthesis.C is not set"]),
        ("graph..uavs", "1", ["override 'graph..uavs': not a key path"]),
    ],
)
def test_override_of_unknown_or_bad_key(key: str, value: str, fragments: list[str], error_of) -> None:
    message = error_of(None, {key: value})
    for fragment in fragments:
        assert fragment in message, message


@pytest.mark.parametrize(
    ("key", "value", "fragment"),
    [
        ("synthesis.solver", "mosek", 'synthesis.solver (set by override): must be one of'),
        ("graph.uavs", "true", "graph.uavs (set by override): expected an integer, got boolean"),
        ("graph.edges[2].weight", "-1.0",
         "graph.edges[2].weight (set by override): must be > 0, got -1.0"),
        ("graph.uavs", "5", "graph.theta: expected 5 entries"),
        ("formation.offsets[2]", "[1, 2, 3]",
         "formation.offsets[2] (UAV 3, set by override): expected 2 numbers"),
        ("synthesis.D", "[[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]",
         "synthesis.D (set by override): expected a 4 x 2 matrix (2n x n, n = 2), got 4 x 4"),
        ("graph.theta", "[0, 0, 0, 0, 0, 0]", "graph (set by override): theta is all zero"),
        ("synthesis.max_gamma", "-1", "synthesis.max_gamma (set by override): must be > 0, got -1.0"),
    ],
)
def test_overrides_are_validated(key: str, value: str, fragment: str, error_of) -> None:
    message = error_of(None, {key: value})
    assert message.startswith(f"{PAPER_SCENARIO}: ")
    assert fragment in message, message


# --- docs and schema stay in step -----------------------------------------------------------


def test_docs_list_every_schema_key() -> None:
    docs = (REPO / "docs" / "scenario.md").read_text(encoding="utf-8")
    rows = {m.group(1): m.group(0) for m in re.finditer(r"^\| `([^`]+)` \|.*$", docs, re.MULTILINE)}
    assert set(rows) == {spec.path for spec in SCHEMA}
    for spec in SCHEMA:
        cells = [c.strip() for c in rows[spec.path].strip("|").split("|")]
        assert cells[1] == spec.kind.value, spec.path
        assert spec.unit in cells[2], spec.path
        assert cells[3] == spec.default_repr, spec.path
        assert cells[4] == (spec.allowed or "-"), spec.path


def test_docs_example_loads(tmp_path: Path) -> None:
    docs = (REPO / "docs" / "scenario.md").read_text(encoding="utf-8")
    example = re.search(r"```toml\n(name = \"chain3\".*?)```", docs, re.DOTALL)
    assert example is not None
    s = load_scenario(write(tmp_path, example.group(1), "chain3.toml"))
    assert s.name == "chain3" and s.graph.n_uavs == 3 and s.formation.groups == (1, 1, 1)
