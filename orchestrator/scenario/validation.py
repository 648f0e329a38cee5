"""Validation of a parsed scenario document: the schema pass (:class:`Checker`), then the rules
that involve several keys, table by table (the ``check_*`` modules), into a :class:`Scenario`."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from uavform.comms.ground_station import GeoOrigin
from uavform.controller.law import FormationPlan
from uavform.orchestrator.scenario.bounds import MAX_PLANNED_DISTANCE
from uavform.orchestrator.scenario.check_comms import check_comms, check_comms_settings, network_routing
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
from uavform.orchestrator.scenario.model import ControllerSpec, RunSpec, Scenario
from uavform.orchestrator.scenario.schema import NAME, NAME_RULE

T = TypeVar("T")


def validate(raw: Any, label: str, overridden: list[str], default_name: str, source: Path | None,
             memo: ValidationMemo | None = None) -> Scenario:
    """The scenario of the parsed document ``raw`` (``label`` names it in errors; ``overridden``
    lists the keys set by override): the schema pass, then the rules of each table. With
    ``memo``, a rule whose inputs equal those of an earlier validation through the same memo
    gives that validation's result (the variants of one scenario: :class:`ValidationMemo`)."""
    c = Checker(label, overridden)
    rules = _Rules(c, memo)
    doc = rules.document(raw)
    name = _name(c, doc.get("name"), default_name)
    graph = rules(check_graph, doc["graph"])
    n_uavs = graph.n_uavs
    formation = rules(check_formation, doc["formation"], doc["leaders"], n_uavs)
    n = formation.dimension
    key = rules(check_comms_settings, doc["comms"], graph, formation)
    comms = rules(check_comms, doc["comms"], graph, formation, key, rules(network_routing, graph, formation))
    saturation = rules(check_saturation, doc["saturation"])
    run = rules(check_run, doc["run"], n_uavs, n)
    plant, plant_uav = rules(check_plant, doc["plant"], saturation, n_uavs)
    scenario = Scenario(
        name=name,
        description=doc["description"],
        graph=graph,
        formation=formation,
        saturation=saturation,
        synthesis=rules(check_synthesis, doc["synthesis"], n, plant),
        source=source,
        comms=comms,
        seed=doc["seed"],
        run=run,
        plant=plant,
        plant_uav=plant_uav,
        origin=GeoOrigin(**doc["origin"]),  # its ranges are the schema's (checked above)
        controller=ControllerSpec(**doc["controller"]),  # its choices are the schema's
        wind=rules(check_wind, doc["wind"], n_uavs, formation, run),
        disturbances=rules(check_disturbances, doc["disturbances"], n_uavs, n),
    )
    rules(_planned_extent, formation, run)
    if n == 3:
        for i, (_, _, z) in scenario.initial_positions().items():
            if not z > 0:
                key = "run.initial_spread" if run.initial_spread > 0 else "run.initial_positions"
                raise c.fail(key, f"UAV {i} would start at or below the ground (z = {z:.3g} m, "
                                  f"planned or given start plus the spread); raise the start or "
                                  f"lower run.initial_spread")
    return scenario


class ValidationMemo:
    """What the rules of :func:`validate` gave, by their inputs, for the variants of one scenario
    ``document`` (the parsed file, never changed; a sweep's points are its variants, with other
    overrides). Every rule is a function of its inputs alone (the tables it checks, the objects
    earlier rules built from them): it reads and changes nothing else. So a rule whose inputs
    equal an earlier validation's gives that result, and a point's validation redoes only the
    rules of the tables its overrides change: the same checks as a fresh :func:`validate`, each
    distinct input checked once. The variants share those results (frozen objects, never
    changed). A rule that fails is not remembered: its error is made again, naming the point's
    own file and overrides. At most ``size`` results are kept (then all are dropped, to be
    made again as asked)."""

    def __init__(self, document: dict[str, Any] | None = None, size: int = 1024) -> None:
        self.document = {} if document is None else document
        self.size = size
        self._results: dict[Hashable, tuple[Any, int]] = {}
        self._serial = itertools.count()

    def through(self, key: Hashable, make: Callable[[], Any]) -> tuple[Any, int]:
        """``(value, token)``: the result remembered under ``key``, else ``make()``'s (then
        remembered), and a number of its own (never given to another result)."""
        results = self._results
        found = results.get(key)
        if found is None:
            if len(results) >= self.size:  # made again when asked again
                results.clear()
            found = results[key] = (make(), next(self._serial))
        return found

    def __len__(self) -> int:
        return len(self._results)


class _Rules:
    """The rules of one validation, applied through ``memo`` (None: each applied afresh).

    An input is known by a key: a top-level table by its name when it is the memo's document's
    own (no override changed it), else by its TOML data (``repr`` of the parsed data: ``1``,
    ``1.0``, ``true`` and ``-0.0`` differ); a plain value (an integer, a string) by its type and
    ``repr``; an object a rule of this validation made by that result's token. A rule with an
    input of no key (an object made elsewhere) is applied afresh."""

    _PLAIN = frozenset({int, float, str, bool, type(None)})

    def __init__(self, c: Checker, memo: ValidationMemo | None) -> None:
        self.c, self.memo = c, memo
        self.made: dict[int, tuple[Any, Hashable]] = {}
        """id(value) -> (value, its key): what this validation's rules made, kept alive (so no
        other object takes its id while the validation lasts)."""

    def document(self, raw: Any) -> dict[str, Any]:
        """The schema pass over the whole document (:meth:`Checker.table`), each top-level table
        through the memo."""
        if self.memo is None:
            return self.c.table(raw, "", "")
        return Checker(self.c.label, self.c.overridden, reuse=self._table).table(raw, "", "")

    def _table(self, name: str, raw: Any, check: Callable[[], Any]) -> Any:
        assert self.memo is not None
        own = self.memo.document.get(name) is raw  # also both absent (None)
        return self._through(("table", name) if own else ("table", name, repr(raw)), check)

    def __call__(self, rule: Callable[..., T], *args: Any) -> T:
        """``rule(c, *args)``, or the result of an earlier call with equal inputs."""
        if self.memo is None:
            return rule(self.c, *args)
        key: list[Hashable] = [rule]
        for arg in args:
            known = self._key(arg)
            if known is None:
                return rule(self.c, *args)
            key.append(known)
        return self._through(tuple(key), lambda: rule(self.c, *args))

    def _through(self, key: Hashable, make: Callable[[], Any]) -> Any:
        assert self.memo is not None
        value, token = self.memo.through(key, make)
        self.made[id(value)] = (value, token)
        if type(value) is tuple:  # a rule's several results (check_plant's): each known by its place
            for i, part in enumerate(value):
                self.made.setdefault(id(part), (part, (token, i)))
        return value

    def _key(self, value: Any) -> Hashable | None:
        made = self.made.get(id(value))
        if made is not None and made[0] is value:
            return made[1]
        kind = type(value)
        if kind in self._PLAIN:
            return (kind.__name__, repr(value))
        return None


def _planned_extent(c: Checker, formation: FormationPlan, run: RunSpec) -> None:
    """Every UAV's planned position (m, ENU; z = run.altitude for n = 2) stays within
    :data:`MAX_PLANNED_DISTANCE` of the origin over the flight. The plan moves linearly in
    t, so its largest norm is at t = 0 or t = run.duration."""
    n = formation.dimension
    for i, (group, offset) in enumerate(zip(formation.groups, formation.offsets, strict=True)):
        leader = formation.leaders[group - 1]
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
