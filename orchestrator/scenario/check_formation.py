"""The rules of [graph], [formation] and [[leaders]]."""

from __future__ import annotations

import re
from typing import Any

from uavform.controller.graph import CommGraph, Edge, GraphError

from uavform.orchestrator.scenario.errors import toml_literal
from uavform.orchestrator.scenario.model import FormationSpec, LeaderSpec
from uavform.orchestrator.scenario.checker import Checker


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


def check_leaders(c: Checker, raw: tuple[dict[str, Any], ...], n: int) -> tuple[LeaderSpec, ...]:
    """``[[leaders]]``: at least one, positions (m) and velocities (m/s) of ``n`` numbers."""
    if not raw:
        raise c.fail("leaders", "at least one [[leaders]] table is required, got none")
    out = []
    for k, leader in enumerate(raw):
        key, who = f"leaders[{k}]", f"leader {k + 1}"
        position = c.vector(leader["position"], f"{key}.position", n, who)
        velocity = c.vector(leader.get("velocity", (0.0,) * n), f"{key}.velocity", n, who)
        out.append(LeaderSpec(position=position, velocity=velocity))
    return tuple(out)


def check_formation(c: Checker, raw: dict[str, Any], n_uavs: int, n_leaders: int) -> FormationSpec:
    """``[formation]``: a group per UAV naming a leader, every leader used, offsets (m, ENU)."""
    n: int = raw["dimension"]
    groups: tuple[int, ...] = raw.get("groups", (1,) * n_uavs)
    c.per_uav(groups, "formation.groups", n_uavs)
    for i, group in enumerate(groups):
        if group > n_leaders:
            raise c.fail(f"formation.groups[{i}]",
                         f"leader {group} does not exist (there are {n_leaders} "
                         f"[[leaders]], numbered 1..{n_leaders})", f"UAV {i + 1}")
    for k in range(1, n_leaders + 1):
        if k not in groups:
            raise c.fail(f"leaders[{k - 1}]",
                         f"not used by any group (formation.groups = "
                         f"{toml_literal(groups)})", f"leader {k}")
    offsets: tuple[tuple[float, ...], ...] = raw["offsets"]
    c.per_uav(offsets, "formation.offsets", n_uavs)
    for i, offset in enumerate(offsets):
        c.vector(offset, f"formation.offsets[{i}]", n, f"UAV {i + 1}")
    return FormationSpec(dimension=n, groups=groups, offsets=offsets)
