"""Validation of a parsed scenario document: the schema pass (:class:`Checker`), then the rules
that involve several keys, table by table (the ``check_*`` modules), into a :class:`Scenario`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from uavform.comms.ground_station import GeoOrigin
from uavform.orchestrator.scenario.bounds import MAX_PLANNED_DISTANCE
from uavform.orchestrator.scenario.check_comms import check_comms
from uavform.orchestrator.scenario.check_flight import (
    check_disturbances,
    check_plant,
    check_run,
    check_saturation,
    check_synthesis,
    check_wind,
)
from uavform.orchestrator.scenario.check_formation import check_formation, check_graph
from uavform.orchestrator.scenario.checker import Checker
from uavform.orchestrator.scenario.errors import bound
from uavform.orchestrator.scenario.model import ControllerSpec, Scenario
from uavform.orchestrator.scenario.schema import NAME, NAME_RULE


def validate(raw: Any, label: str, overridden: list[str], default_name: str, source: Path | None) -> Scenario:
    """The scenario of the parsed document ``raw`` (``label`` names it in errors; ``overridden``
    lists the keys set by override): the schema pass, then the rules of each table."""
    c = Checker(label, overridden)
    doc = c.table(raw, "", "")
    name = _name(c, doc.get("name"), default_name)
    graph = check_graph(c, doc["graph"])
    n_uavs = graph.n_uavs
    formation = check_formation(c, doc["formation"], doc["leaders"], n_uavs)
    n = formation.dimension
    comms = check_comms(c, doc["comms"], graph, formation)
    saturation = check_saturation(c, doc["saturation"])
    run = check_run(c, doc["run"], n_uavs, n)
    plant, plant_uav = check_plant(c, doc["plant"], saturation, n_uavs)
    scenario = Scenario(
        name=name,
        description=doc["description"],
        graph=graph,
        formation=formation,
        saturation=saturation,
        synthesis=check_synthesis(c, doc["synthesis"], n, plant),
        source=source,
        comms=comms,
        seed=doc["seed"],
        run=run,
        plant=plant,
        plant_uav=plant_uav,
        origin=GeoOrigin(**doc["origin"]),  # its ranges are the schema's (checked above)
        controller=ControllerSpec(**doc["controller"]),  # its choices are the schema's
        wind=check_wind(c, doc["wind"], n_uavs, formation, run),
        disturbances=check_disturbances(c, doc["disturbances"], n_uavs, n),
    )
    _planned_extent(c, scenario)
    if n == 3:
        for i, (_, _, z) in scenario.initial_positions().items():
            if not z > 0:
                key = "run.initial_spread" if run.initial_spread > 0 else "run.initial_positions"
                raise c.fail(key, f"UAV {i} would start at or below the ground (z = {z:.3g} m, "
                                  f"planned or given start plus the spread); raise the start or "
                                  f"lower run.initial_spread")
    return scenario


def _planned_extent(c: Checker, scenario: Scenario) -> None:
    """Every UAV's planned position (m, ENU; z = run.altitude for n = 2) stays within
    :data:`MAX_PLANNED_DISTANCE` of the origin over the flight. The plan moves linearly in
    t, so its largest norm is at t = 0 or t = run.duration."""
    run, n = scenario.run, scenario.formation.dimension
    for i, (group, offset) in enumerate(zip(scenario.formation.groups,
                                            scenario.formation.offsets, strict=True)):
        leader = scenario.formation.leaders[group - 1]
        for t in (0.0, run.duration):
            planned = leader.state(t)[0] + np.asarray(offset)
            distance = float(np.linalg.norm(planned if n == 3 else (*planned, run.altitude)))
            if distance > MAX_PLANNED_DISTANCE:
                raise c.fail("run.duration", f"UAV {i + 1}'s planned position (leader "
                                             f"{group}'s, plus its offset) is {distance:.3g} m "
                                             f"from the origin at t = {t:g} s; planned "
                                             f"positions must stay within "
                                             f"{bound(MAX_PLANNED_DISTANCE)} m over the "
                                             f"flight (MAVLink receivers drop states beyond)")


def _name(c: Checker, given: str | None, default_name: str) -> str:
    """The scenario's name: ``given``, or the file's stem; one plain path component
    (:data:`NAME_RULE`), since the run directory ``<out>/<name>-seed<seed>`` is made from it
    (first as ``.<name>-seed<seed>.partial``)."""
    name = default_name if given is None else given
    if given is not None and not name.strip():
        raise c.fail("name", "must not be empty")
    if NAME.fullmatch(name) is not None and not name.startswith("."):
        return name
    shown = repr(name) if len(name) <= 70 else f"{name[:67]!r}... ({len(name)} characters)"
    if given is None:
        raise c.fail("name", f"the scenario has no name key and its file name gives "
                             f"{shown}, which is not a valid name: {NAME_RULE}; add a "
                             f'key name = "..." or rename the file')
    raise c.fail("name", f"must be {NAME_RULE} (it names the run directory), got {shown}")
