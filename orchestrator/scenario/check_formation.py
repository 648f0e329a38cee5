"""The rules of [graph], [formation] and [[leaders]]."""

from __future__ import annotations

from typing import Any

from uavform.orchestrator.scenario.errors import toml_literal
from uavform.orchestrator.scenario.model import EdgeSpec, FormationSpec, GraphSpec, LeaderSpec
from uavform.orchestrator.scenario.checker import Checker


def check_graph(c: Checker, raw: dict[str, Any]) -> GraphSpec:
    """``[graph]``: theta per UAV, edges between known UAVs, no self-loop or duplicate."""
    n_uavs: int = raw["uavs"]
    theta: tuple[int, ...] = raw["theta"]
    c.per_uav(theta, "graph.theta", n_uavs)
    edges: list[EdgeSpec] = []
    seen: dict[tuple[int, int], int] = {}
    for k, edge in enumerate(raw["edges"]):
        key = f"graph.edges[{k}]"
        for role in ("receiver", "sender"):
            if not 1 <= edge[role] <= n_uavs:
                raise c.fail(f"{key}.{role}", f"must be a UAV id in 1..{n_uavs} "
                                              f"(graph.uavs = {n_uavs}), got {edge[role]}")
        pair = (edge["receiver"], edge["sender"])
        if pair[0] == pair[1]:
            raise c.fail(key, f"self-loop {pair[0]} <- {pair[1]} is not allowed "
                              "(receiver and sender must differ)")
        if pair in seen:
            raise c.fail(key, f"duplicate edge {pair[0]} <- {pair[1]} "
                              f"(also graph.edges[{seen[pair]}])")
        seen[pair] = k
        if not edge["weight"] > 0:
            raise c.fail(f"{key}.weight", f"must be > 0, got {edge['weight']!r}")
        edges.append(EdgeSpec(edge["receiver"], edge["sender"], edge["weight"]))
    return GraphSpec(uavs=n_uavs, theta=theta, edges=tuple(edges))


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
