"""The formation shorthand (issue 22, item 7): ``graph.topology``, ``formation.shape`` with
``formation.spacing``, and ``uavform init NAME --uavs N --topology T --shape S``.

The expected edges and offsets are built here by hand from the definitions in docs/scenario.md
("Formation shorthand"), not with the code under test; a shorthand scenario must load into the
same objects as the explicit file, and fly."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uavform.controller.formation_shapes import DEFAULT_SPACING, MIN_SHAPE_UAVS, SHAPES, shape_offsets
from uavform.controller.graph import TOPOLOGIES, CommGraph, Edge, GraphError, topology_edges, topology_theta
from uavform.orchestrator.cli.scenarios import TOPOLOGY_NAMES
from uavform.orchestrator.scenario import ScenarioError, bundled_scenarios, load_scenario

LEADER = '[[leaders]]\nposition = [0.0, 0.0]\nvelocity = [1.0, 0.2]\n'


def expected_pairs(topology: str, n: int) -> list[tuple[int, int]]:
    """(receiver, sender) of each topology, from its definition, in the documented order."""
    pairs: list[tuple[int, int]] = []
    for i in range(1, n + 1):
        before, after = (i - 2) % n + 1, i % n + 1  # UAV i - 1 and UAV i + 1 on the ring
        if topology == "ring":
            pairs.append((i, before))
        elif topology == "bidirectional-ring":
            pairs += sorted({(i, before), (i, after)})
        elif topology == "chain" and i >= 2:
            pairs.append((i, i - 1))
        elif topology == "complete":
            pairs += [(i, j) for j in range(1, n + 1) if j != i]
        elif topology == "star" and i >= 2:
            pairs.append((i, 1))
    if topology == "paper":
        pairs = [(1, 2), (2, 1), (3, 1), (4, 1), (5, 2), (6, 2)]
    return pairs


def laplacian(n: int, pairs: list[tuple[int, int]], weight: float = 1.0) -> np.ndarray:
    """The paper's Laplacian, l_ii = sum_j w_ij and l_ij = -w_ij, entry by entry."""
    L = np.zeros((n, n))
    for i, j in pairs:
        L[i - 1, j - 1] -= weight
        L[i - 1, i - 1] += weight
    return L


def expected_offsets(shape: str, m: int, s: float) -> list[tuple[float, float]]:
    """The places of a group of m UAVs, from the table of docs/scenario.md."""
    out = []
    for k in range(m):
        if shape == "line":
            out.append((0.0, ((m - 1) / 2 - k) * s))
        elif shape == "grid":
            columns = math.ceil(math.sqrt(m))
            rows = math.ceil(m / columns)
            out.append((((rows - 1) / 2 - k // columns) * s, ((columns - 1) / 2 - k % columns) * s))
        elif shape == "circle":
            rho = s / (2 * np.sin(np.pi / m))
            out.append((rho * np.cos(2 * np.pi * k / m), rho * np.sin(2 * np.pi * k / m)))
        else:  # v
            q = math.ceil(k / 2)
            out.append((-q * s / np.sqrt(2), (-1 if k % 2 else 1) * q * s / np.sqrt(2)))
    return out


def edges_toml(pairs: list[tuple[int, int]]) -> str:
    return "edges = [" + ", ".join(f"{{ receiver = {i}, sender = {j} }}" for i, j in pairs) + "]\n"


def rows_toml(rows) -> str:
    return "offsets = [" + ", ".join("[" + ", ".join(repr(float(x)) for x in row) + "]" for row in rows) + "]\n"


def write(tmp_path: Path, name: str, text: str) -> Path:
    """``name.toml`` holding ``text`` (the name is the file's)."""
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


# --- the definitions ------------------------------------------------------------------------


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_each_topology_has_the_documented_edges_laplacian_and_theta(topology: str) -> None:
    sizes = [6] if topology == "paper" else [3, 4, 7, 10]
    for n in sizes:
        pairs = expected_pairs(topology, n)
        edges = topology_edges(topology, n, weight=0.5)
        assert [(e.receiver, e.sender) for e in edges] == pairs
        assert all(e.weight == 0.5 for e in edges)
        theta = topology_theta(topology, n)
        assert theta == ((1, 1, 0, 0, 0, 0) if topology == "paper" else (1,) + (0,) * (n - 1))
        graph = CommGraph(n, edges, theta)  # every UAV is reached from the leader-informed ones
        np.testing.assert_array_equal(graph.L, laplacian(n, pairs, 0.5))
        np.testing.assert_array_equal(graph.L.sum(axis=1), np.zeros(n))
    counts = {"ring": 10, "bidirectional-ring": 20, "chain": 9, "complete": 90, "star": 9}
    if topology in counts:
        assert len(topology_edges(topology, 10)) == counts[topology]


def test_topologies_refuse_too_few_uavs_and_unknown_names() -> None:
    for topology, fewest in (("ring", 3), ("bidirectional-ring", 3), ("chain", 2), ("complete", 2), ("star", 2)):
        topology_edges(topology, fewest)
        with pytest.raises(GraphError, match=rf'"{topology}" needs n_uavs >= {fewest}, got {fewest - 1}'):
            topology_edges(topology, fewest - 1)
    with pytest.raises(GraphError, match="needs n_uavs = 6, got 7"):
        topology_theta("paper", 7)
    with pytest.raises(GraphError, match="must be one of .*, got 'hex'"):
        topology_edges("hex", 6)


@pytest.mark.parametrize("shape", SHAPES)
def test_each_shape_has_the_documented_offsets_and_spacing(shape: str) -> None:
    s = 1.7
    for m in range(MIN_SHAPE_UAVS[shape], 13):
        offsets = shape_offsets(shape, [1] * m, s)
        np.testing.assert_allclose(offsets, expected_offsets(shape, m, s), rtol=0, atol=1e-12)
        if m >= 2:  # no two UAVs closer than the spacing, and some exactly at it
            distances = [math.dist(a, b) for a, b in itertools.combinations(offsets, 2)]
            assert min(distances) == pytest.approx(s, abs=1e-12), (shape, m)
    # n = 3: the same places at the leader's altitude
    assert shape_offsets(shape, [1] * 5, s, 3) == tuple((x, y, 0.0) for x, y in shape_offsets(shape, [1] * 5, s))


def test_a_shape_is_laid_out_per_group_in_id_order() -> None:
    groups = [1, 2, 1, 1, 2, 2]
    offsets = shape_offsets("v", groups)
    v = expected_offsets("v", 3, DEFAULT_SPACING)
    np.testing.assert_allclose([offsets[i] for i in (0, 2, 3)], v, atol=1e-12)  # group 1: UAVs 1, 3, 4
    np.testing.assert_allclose([offsets[i] for i in (1, 4, 5)], v, atol=1e-12)  # group 2: UAVs 2, 5, 6


# --- shorthand and explicit scenarios load into the same objects ------------------------------


def same_except_source(a, b) -> None:
    assert dataclasses.replace(a, source=None) == dataclasses.replace(b, source=None)


def test_ring_of_6_is_the_bundled_ring6_graph(tmp_path: Path) -> None:
    ring6 = load_scenario(bundled_scenarios()["ring6"])
    text = bundled_scenarios()["ring6"].read_text(encoding="utf-8")
    start, end = text.index("edges = ["), text.index("]\n\n[formation]") + 2
    short = load_scenario(write(tmp_path, "ring6", text[:start] + 'topology = "bidirectional-ring"\n' + text[end:]))
    explicit = load_scenario(write(tmp_path, "ring6", text[:start] + edges_toml(expected_pairs("bidirectional-ring", 6))
                                   + text[end:]))
    same_except_source(short, explicit)
    # the bundled file lists the same 12 edges in another order
    assert set(short.graph.edges) == set(ring6.graph.edges) and len(short.graph.edges) == 12
    np.testing.assert_array_equal(short.graph.L, ring6.graph.L)
    np.testing.assert_array_equal(short.graph.Theta, ring6.graph.Theta)
    same_except_source(dataclasses.replace(short, graph=ring6.graph), ring6)


@pytest.mark.parametrize(("topology", "shape", "n", "spacing"), [
    ("bidirectional-ring", "v", 6, None),
    ("star", "circle", 10, 2.5),
    ("complete", "grid", 9, 2.0),
    ("chain", "line", 4, 3.0),
])
def test_shorthand_loads_into_the_objects_of_the_explicit_file(tmp_path: Path, topology, shape, n, spacing) -> None:
    s = DEFAULT_SPACING if spacing is None else spacing
    spacing_key = "" if spacing is None else f"spacing = {spacing!r}\n"
    short = load_scenario(write(tmp_path, "s", f'[graph]\nuavs = {n}\ntopology = "{topology}"\n'
                                           f'[formation]\nshape = "{shape}"\n{spacing_key}{LEADER}'))
    pairs = expected_pairs(topology, n)
    explicit = load_scenario(write(tmp_path, "s", f"[graph]\nuavs = {n}\ntheta = {[1] + [0] * (n - 1)}\n"
                                              f"{edges_toml(pairs)}[formation]\n"
                                              f"{rows_toml(expected_offsets(shape, n, s))}{LEADER}"))
    assert short.graph == explicit.graph
    np.testing.assert_array_equal(short.graph.L, laplacian(n, pairs))
    np.testing.assert_allclose(short.formation.offsets, explicit.formation.offsets, rtol=0, atol=1e-12)
    same_except_source(dataclasses.replace(short, formation=explicit.formation), explicit)
    if shape in ("grid", "line"):  # exact binary fractions: the very same objects
        same_except_source(short, explicit)


def test_a_given_theta_weight_and_groups_are_used(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, "w", '[graph]\nuavs = 6\ntopology = "ring"\ntheta = [1, 0, 0, 1, 0, 0]\n'
                                       'weight = 2.5\n[formation]\ngroups = [1, 1, 1, 2, 2, 2]\nshape = "line"\n'
                                       f"{LEADER}{LEADER}"))
    assert s.graph.leader_informed == [1, 4] and {e.weight for e in s.graph.edges} == {2.5}
    assert s.formation.offsets == ((0.0, 2.0), (0.0, 0.0), (0.0, -2.0)) * 2
    # the 3-D formation: z = 0, the leader's altitude
    s3 = load_scenario(write(tmp_path, "z", '[graph]\nuavs = 3\ntopology = "star"\n[formation]\ndimension = 3\n'
                                        'shape = "circle"\n[[leaders]]\nposition = [0.0, 0.0, 2.0]\n'))
    assert all(len(h) == 3 and h[2] == 0.0 for h in s3.formation.offsets)


SHORT = f'[graph]\nuavs = 6\ntopology = "ring"\n[formation]\nshape = "circle"\n{LEADER}'


@pytest.mark.parametrize(("overrides", "fragments"), [
    ({"graph.topology": '"hex"'},
     [('graph.topology (set by override): must be one of "ring", "bidirectional-ring", "chain", "complete", '
       '"star", "paper", got "hex"')]),
    ({"graph.uavs": "2"}, ['graph.topology: "ring" needs graph.uavs >= 3, got 2']),
    ({"graph.topology": '"paper"', "graph.uavs": "5"}, ['graph.topology (set by override): "paper" is Section 4',
                                                        "needs graph.uavs = 6, got 5"]),
    ({"graph.uavs": "254"}, ["graph.uavs (set by override): must be <= 253 (MAVLink system ids"]),
    ({"graph.edges": "[{ receiver = 2, sender = 1 }]"},
     ['graph.edges (set by override): give graph.topology or graph.edges, not both (graph.topology = "ring"']),
    ({"graph.weight": "0"}, ["graph.weight (set by override): must be > 0, got 0.0"]),
    ({"graph.weight": "2000"}, ["graph.weight (set by override): must be <= 1000, got 2000.0"]),
    ({"graph.theta": "[1, 0]"}, ["graph.theta (set by override): expected 6 entries"]),
    ({"formation.shape": '"hex"'},
     ['formation.shape (set by override): must be one of "line", "circle", "grid", "v", got "hex"']),
    ({"formation.spacing": "0"}, ["formation.spacing (set by override): must be a finite number > 0 (m), got 0.0"]),
    ({"formation.spacing": "-2"}, ["formation.spacing (set by override): must be a finite number > 0 (m), got -2.0"]),
    ({"formation.spacing": "inf"}, ["formation.spacing (set by override): must be a finite number, got inf"]),
    ({"formation.spacing": "nan"}, ["formation.spacing (set by override): must be a finite number, got nan"]),
    ({"formation.spacing": "true"}, ["formation.spacing (set by override): expected a number, got boolean true"]),
    ({"formation.spacing": "1e5"}, ['formation.spacing (set by override): 100000.0 m places UAV 1 of the "circle" at',
                                    "every offset must be within [-1e5, 1e5] m"]),
    ({"formation.offsets": "[[0.0, 0.0]]"},
     [('formation.offsets (set by override): give formation.shape or formation.offsets, not both '
       '(formation.shape = "circle" places the UAVs)')]),
    ({"formation.groups": "[1, 1, 1, 1, 2, 2]"},
     ['formation.shape: "circle" needs at least 3 UAVs per group; group 2 has 2 (UAV 5, 6)']),
])
def test_bad_shorthand_is_one_line_naming_the_value(tmp_path: Path, overrides, fragments) -> None:
    with pytest.raises(ScenarioError) as error:
        load_scenario(write(tmp_path, "bad", SHORT + (LEADER if "formation.groups" in overrides else "")), overrides)
    message = str(error.value)
    assert "\n" not in message and message.startswith(str(tmp_path / "bad.toml"))
    for fragment in fragments:
        assert fragment in message, message


@pytest.mark.parametrize(("text", "fragment"), [
    (f"[graph]\nuavs = 3\nweight = 2.0\ntheta = [1, 0, 0]\n[formation]\nshape = \"line\"\n{LEADER}",
     "graph.weight: applies to the edges of graph.topology only"),
    (f"[graph]\nuavs = 3\n[formation]\nshape = \"line\"\n{LEADER}",
     "graph.theta: required key is missing (or give graph.topology"),
    (f"[graph]\nuavs = 3\ntopology = \"star\"\n[formation]\nspacing = 2.0\noffsets = [[0, 0], [1, 0], [2, 0]]\n{LEADER}",
     "formation.spacing: applies to formation.shape only"),
    (f"[graph]\nuavs = 3\ntopology = \"star\"\n[formation]\n{LEADER}",
     "formation.offsets: required key is missing (or give formation.shape)"),
])
def test_shorthand_keys_without_their_partner(tmp_path: Path, text: str, fragment: str) -> None:
    with pytest.raises(ScenarioError, match=re.escape(fragment)):
        load_scenario(write(tmp_path, "bad", text))


# --- uavform init -----------------------------------------------------------------------------


def test_init_help_lists_every_topology_and_shape(capsys) -> None:
    from uavform.orchestrator.cli import main

    assert TOPOLOGY_NAMES == TOPOLOGIES  # written out in the CLI, which imports no numpy for --help
    with pytest.raises(SystemExit):
        main(["init", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert f"graph.topology: {', '.join(TOPOLOGIES)}" in out and f"formation.shape: {', '.join(SHAPES)}" in out


@pytest.mark.parametrize("source", sorted(bundled_scenarios()))
def test_init_writes_the_shorthand_from_every_bundled_scenario(source, cli, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, out, err = cli("init", "mine", "--from", source, "--uavs", "7", "--topology", "chain", "--shape", "v",
                         "--spacing", "1.5")
    assert code == 0, err
    assert "wrote mine.toml (7 UAVs, chain graph, v formation" in out
    raw = tomllib.loads((tmp_path / "mine.toml").read_text(encoding="utf-8"))
    assert raw["graph"] == {"uavs": 7, "topology": "chain"} and len(raw["leaders"]) == 1
    base = tomllib.loads(bundled_scenarios()[source].read_text(encoding="utf-8"))
    dimension = base["formation"].get("dimension", 2)
    assert raw["formation"] == {"dimension": dimension, "shape": "v", "spacing": 1.5}
    assert raw["leaders"][0] == base["leaders"][0] and raw.get("run") == base.get("run")
    s = load_scenario(tmp_path / "mine.toml")
    assert s.name == "mine" and s.graph.edges == tuple(Edge(i, i - 1) for i in range(2, 8))
    np.testing.assert_allclose(s.formation.offsets, [(*h, 0.0)[:dimension] for h in expected_offsets("v", 7, 1.5)],
                               atol=1e-12)


@pytest.mark.parametrize(("argv", "fragment"), [
    (["--uavs", "6", "--shape", "circle"],
     "init: --uavs, --topology and --shape go together (--uavs, --shape without --topology)"),
    (["--spacing", "3"], "init: --spacing needs --uavs, --topology and --shape"),
    (["--uavs", "2", "--topology", "ring", "--shape", "line"], 'graph.topology: "ring" needs graph.uavs >= 3, got 2'),
    (["--uavs", "6", "--topology", "rung", "--shape", "line"], 'graph.topology: must be one of "ring"'),
    (["--uavs", "6", "--topology", "ring", "--shape", "square"], 'formation.shape: must be one of "line"'),
    (["--uavs", "6", "--topology", "ring", "--shape", "line", "--spacing", "0"],
     "formation.spacing: must be a finite number > 0 (m), got 0.0"),
    (["--uavs", "6", "--topology", "ring", "--shape", "line", "--spacing", "nan"],
     "formation.spacing: must be a finite number, got nan"),
    (["--uavs", "six", "--topology", "ring", "--shape", "line"], "argument --uavs: invalid int value: 'six'"),
])
def test_init_refuses_bad_options_in_one_line_and_writes_nothing(argv, fragment, cli, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    if argv[0] == "--uavs" and argv[1] == "six":
        with pytest.raises(SystemExit) as exit_info:
            cli("init", "x", *argv)
        assert exit_info.value.code == 2
    else:
        code, out, err = cli("init", "x", *argv)
        assert code == 2 and out == ""
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("uavform: error: init: ") and fragment in lines[0], err
    assert list(tmp_path.iterdir()) == []


def test_init_never_overwrites(cli, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.toml").write_text("# mine\n")
    code, _, err = cli("init", "mine", "--uavs", "6", "--topology", "ring", "--shape", "line")
    assert code == 2 and "mine.toml already exists (not overwritten)" in err
    assert (tmp_path / "mine.toml").read_text() == "# mine\n"


# --- shorthand scenarios fly ------------------------------------------------------------------


def check_flight(outcome, n: int) -> None:
    assert outcome.status == "completed", outcome.line
    summary = outcome.summary
    assert list(summary["uav"]) == list(range(1, n + 1))
    for column in ("final_position_error", "max_position_error_window", "rms_position_error", "min_separation"):
        assert np.isfinite(summary[column].to_numpy(dtype=float)).all(), column
    assert (summary["min_separation"] > 0).all()


#: The plumbing of a real flight, not the formation's accuracy: 2 s (200 steps of every FMU, link
#: and law) give the summary every figure check_flight reads.
SHORT_FLIGHT = {"run.duration": "2"}


@pytest.mark.slow  # a flight (its synthesis is cached after the first)
def test_a_ring_of_6_in_two_vs_flies(tmp_path: Path) -> None:
    from uavform.orchestrator.runs.run import run_scenario

    # The bundled ring6's leaders, theta and groups, each group a V.
    ring = load_scenario(write(tmp_path, "ring6v", (
        '[graph]\nuavs = 6\ntopology = "bidirectional-ring"\ntheta = [1, 1, 0, 0, 0, 0]\n'
        '[formation]\ngroups = [1, 2, 1, 1, 2, 2]\nshape = "v"\n'
        f"{LEADER}[[leaders]]\nposition = [7.0, -1.0]\nvelocity = [1.0, 0.2]\n[run]\ninitial_spread = 1.0\n")),
        SHORT_FLIGHT)
    check_flight(run_scenario(ring, tmp_path / "out", figures=False, keep=()), 6)  # the summary is all it reads


@pytest.mark.slow
def test_a_circle_of_10_flies(tmp_path: Path) -> None:
    from uavform.orchestrator.runs.run import run_scenario

    circle = load_scenario(write(tmp_path, "circle10", (
        f'[graph]\nuavs = 10\ntopology = "star"\n[formation]\nshape = "circle"\n{LEADER}')), SHORT_FLIGHT)
    assert min(math.dist(a, b) for a, b in itertools.combinations(circle.formation.offsets, 2)) == pytest.approx(2.0)
    check_flight(run_scenario(circle, tmp_path / "out", figures=False, keep=()), 10)


@pytest.mark.slow
def test_a_grid_of_9_from_uavform_init_flies(cli, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert cli("init", "grid9", "--uavs", "9", "--topology", "star", "--shape", "grid")[0] == 0
    code, _, err = cli("run", "grid9.toml", "--set", "run.duration=2", "--out", "out", "--no-figures", "--quiet")
    assert code == 6, err  # 2 s: completed, not settled yet
    run = json.loads((tmp_path / "out" / "grid9-seed0" / "run.json").read_text(encoding="utf-8"))
    assert run["status"] == "completed"
    summary = pd.read_csv(tmp_path / "out" / "grid9-seed0" / "summary.csv")
    assert list(summary["uav"]) == list(range(1, 10))
    assert np.isfinite(summary[["final_position_error", "max_position_error_window", "min_separation"]]).all().all()
