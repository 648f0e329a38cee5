"""The rules of [graph], [formation] and [[leaders]], built into a CommGraph and a FormationPlan.

The shorthand ``graph.topology`` and ``formation.shape`` expands here, into the same edges, theta
and offsets that the explicit keys give, before the same checks
(:func:`uavform.controller.graph.topology_edges`, :func:`uavform.controller.formation_shapes.shape_offsets`)."""

from __future__ import annotations

import re
from typing import Any

from uavform.controller.formation_shapes import DEFAULT_SPACING, ShapeError, shape_offsets
from uavform.controller.graph import CommGraph, Edge, GraphError, topology_edges, topology_theta
from uavform.controller.law import FormationPlan, LeaderPlan, PlanError

from uavform.orchestrator.scenario.bounds import MAX_POSITION
from uavform.orchestrator.scenario.checker import Checker
from uavform.orchestrator.scenario.errors import bound, toml_literal


def check_graph(c: Checker, raw: dict[str, Any]) -> CommGraph:
    """``[graph]`` as the :class:`CommGraph` it describes: the explicit edges and theta, or those
    of ``graph.topology`` (theta given or the topology's); the graph checks theta, the edges and
    that every UAV is reached from a leader-informed one."""
    topology = raw["topology"]
    if topology is None:
        if "weight" in raw:
            raise c.fail("graph.weight", "applies to the edges of graph.topology only; without it, give each "
                                         "of graph.edges its weight")
        if "theta" not in raw:
            raise c.fail("graph.theta", "required key is missing (or give graph.topology, whose UAV 1 then "
                                        "receives the leader)")
        edges = [Edge(e["receiver"], e["sender"], e["weight"]) for e in raw.get("edges", ())]
        theta = raw["theta"]
        key = _graph_key
    else:
        if "edges" in raw:
            raise c.fail("graph.edges", f"give graph.topology or graph.edges, not both (graph.topology = "
                                        f"{toml_literal(topology)} defines the edges)")
        try:
            edges = list(topology_edges(topology, raw["uavs"], raw.get("weight")))
            theta = raw["theta"] if "theta" in raw else topology_theta(topology, raw["uavs"])
        except GraphError as exc:
            raise c.keyed(exc, _graph_key) from exc

        def key(path: str) -> str:  # every generated edge has graph.weight
            return "graph.weight" if path.endswith(".weight") else _graph_key(path)
    try:
        return CommGraph(raw["uavs"], edges, theta)
    except GraphError as exc:
        raise c.keyed(exc, key) from exc


def _graph_key(path: str) -> str:
    """The scenario key of a :class:`CommGraph` input: ``edges[1].sender`` ->
    ``graph.edges[1].sender``, ``n_uavs`` -> ``graph.uavs``, "" -> ``graph``."""
    path = re.sub(r"^n_uavs\b", "uavs", path)
    return f"graph.{path}" if path else "graph"


def check_formation(c: Checker, formation: dict[str, Any], leaders: tuple[dict[str, Any], ...],
                    n_uavs: int) -> FormationPlan:
    """``[formation]`` and ``[[leaders]]`` as the :class:`FormationPlan` they describe: a group
    and an offset (m, ENU) per UAV, at least one leader and each used by a group; the plan
    checks the dimension of every vector and that each group names a leader."""
    if not leaders:
        raise c.fail("leaders", "at least one [[leaders]] table is required, got none")
    n: int = formation["dimension"]
    groups: tuple[int, ...] = formation.get("groups", (1,) * n_uavs)
    c.per_uav(groups, "formation.groups", n_uavs)
    offsets = _offsets(c, formation, groups, n)
    c.per_uav(offsets, "formation.offsets", n_uavs)
    plans = tuple(LeaderPlan(leader["position"], leader.get("velocity", (0.0,) * n)) for leader in leaders)
    try:
        plan = FormationPlan(offsets, groups, plans, n)
    except PlanError as exc:
        raise c.keyed(exc, _plan_key, _who(exc.key)) from exc
    for k in range(1, len(plans) + 1):
        if k not in groups:
            raise c.fail(f"leaders[{k - 1}]", f"not used by any group (formation.groups = "
                                              f"{toml_literal(groups)})", f"leader {k}")
    return plan


def _offsets(c: Checker, formation: dict[str, Any], groups: tuple[int, ...], n: int) -> tuple[tuple[float, ...], ...]:
    """The offsets h_i (m, ENU): ``formation.offsets``, or those of ``formation.shape`` at
    ``formation.spacing`` for ``groups``, each coordinate within :data:`MAX_POSITION`."""
    shape = formation["shape"]
    if shape is None:
        if "spacing" in formation:
            raise c.fail("formation.spacing", "applies to formation.shape only; without it, give formation.offsets")
        if "offsets" not in formation:
            raise c.fail("formation.offsets", "required key is missing (or give formation.shape)")
        return formation["offsets"]
    if "offsets" in formation:
        raise c.fail("formation.offsets", f"give formation.shape or formation.offsets, not both "
                                          f"(formation.shape = {toml_literal(shape)} places the UAVs)")
    spacing = formation.get("spacing", DEFAULT_SPACING)
    try:
        offsets = shape_offsets(shape, groups, spacing, n)
    except ShapeError as exc:
        raise c.keyed(exc, lambda path: f"formation.{path}" if path else "formation") from exc
    for i, offset in enumerate(offsets):
        if not all(abs(x) <= MAX_POSITION for x in offset):
            raise c.fail("formation.spacing", f"{spacing!r} m places UAV {i + 1} of the {toml_literal(shape)} at "
                                              f"{toml_literal(list(offset))} m from its leader; every offset "
                                              f"must be within [-{bound(MAX_POSITION)}, {bound(MAX_POSITION)}] m")
    return offsets


def _plan_key(path: str) -> str:
    """The scenario key of a :class:`FormationPlan` input: ``offsets[2]`` ->
    ``formation.offsets[2]``, ``leaders[1].position`` as it is, "" -> ``formation``."""
    if path.startswith("leaders"):
        return path
    return f"formation.{path}" if path else "formation"


def _who(path: str) -> str:
    """The UAV or leader a :class:`FormationPlan` input belongs to (``offsets[2]``: UAV 3)."""
    match = re.match(r"(offsets|groups|leaders)\[(\d+)\]", path)
    if match is None:
        return ""
    number = int(match.group(2)) + 1
    return f"leader {number}" if match.group(1) == "leaders" else f"UAV {number}"
