"""The rules of [graph], [formation] and [[leaders]], built into a CommGraph and a FormationPlan."""

from __future__ import annotations

import re
from typing import Any

from uavform.controller.graph import CommGraph, Edge, GraphError
from uavform.controller.law import FormationPlan, LeaderPlan, PlanError

from uavform.orchestrator.scenario.checker import Checker
from uavform.orchestrator.scenario.errors import toml_literal


def check_graph(c: Checker, raw: dict[str, Any]) -> CommGraph:
    """``[graph]`` as the :class:`CommGraph` it describes; the graph checks theta, the edges
    and that every UAV is reached from a leader-informed one."""
    edges = [Edge(e["receiver"], e["sender"], e["weight"]) for e in raw["edges"]]
    try:
        return CommGraph(raw["uavs"], edges, raw["theta"])
    except GraphError as exc:
        raise c.keyed(exc, _graph_key) from exc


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
    offsets: tuple[tuple[float, ...], ...] = formation["offsets"]
    c.per_uav(groups, "formation.groups", n_uavs)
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
