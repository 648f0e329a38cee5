"""What a sweep runs: its axes (grids and zipped keys), its seeds and the points they make.

A grid value list is written like ``--set`` values, TOML literals separated by commas at the
top level: ``comms.default.delay=0,0.05,0.1``, ``leaders[0].velocity=[1.0, 0.2],[2.0, 0.4]``,
``comms.stale_policy=hold,drop`` (bare text is a string, as for ``--set``). The axes multiply
(cartesian product, in the order given); a zipped axis sets several keys together, its i-th
value of every key at once. Seeds are innermost. A sweep file is TOML with a ``[sweep]`` table
(docs/sweeps.md). Every problem raises :class:`SweepSpecError` with a one-line message; the
values themselves are checked by the scenario's own validation when the sweep is planned.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uavform.orchestrator.scenario.bounds import MAX_SEED
from uavform.orchestrator.scenario.errors import ScenarioError, first_line, toml_literal
from uavform.orchestrator.scenario.files import read_scenario_text
from uavform.orchestrator.scenario.overrides import _parse_value

__all__ = ["MAX_RUNS", "SEED_KEY", "Axis", "Point", "SweepSpec", "SweepSpecError", "check_values", "is_delay_key",
           "parse_assignment", "parse_seeds", "read_sweep_file", "split_option", "split_values", "sweep_spec"]

#: The key a sweep sets from its seeds (not allowed in a grid).
SEED_KEY = "seed"

#: The most runs (points times seeds) a sweep may have. Every run is a full flight (a second or
#: more of wall time each), so 100,000 runs is already days of work on a few cores; planning
#: more (a 1000 x 1000 grid) would spend its time validating, so it is refused up front.
MAX_RUNS = 100_000


def is_delay_key(key: str) -> bool:
    """Whether a swept key is a link delay (s): its last part is ``delay``
    (``comms.default.delay``, ``comms.links[0].delay``); the sweep's figures draw the predicted
    delay margin and lag against it."""
    return key.rsplit(".", 1)[-1] == "delay"


class SweepSpecError(ValueError):
    """A bad grid, zip, seed list or sweep file (one-line message naming the bad value)."""


@dataclass(frozen=True)
class Axis:
    """One axis of the product: ``keys`` (dotted scenario keys, several when zipped or
    sampled) and its value ``rows`` (the i-th row sets every key of the axis); ``sampled``: how
    a sampled axis was drawn (:mod:`uavform.orchestrator.sweeps.sampling`), None for a grid."""

    keys: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]
    sampled: Mapping[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        """The axis as in ``sweep.json``: ``{"keys": [...], "values": [[...], ...]}``, and
        ``"sampled"`` (sampler, samples, seed, distributions) for a sampled axis."""
        out: dict[str, Any] = {"keys": list(self.keys), "values": [list(r) for r in self.rows]}
        if self.sampled is not None:
            out["sampled"] = dict(self.sampled)
        return out


@dataclass(frozen=True)
class Point:
    """Run ``run`` of a sweep: the swept ``overrides`` (dotted key -> value) and the ``seed``."""

    run: int
    overrides: Mapping[str, Any]
    seed: int

    def override_texts(self) -> dict[str, str]:
        """The overrides as :func:`uavform.orchestrator.scenario.load_scenario` takes them (TOML
        literals), the seed included."""
        return {**{k: toml_literal(v) for k, v in self.overrides.items()}, SEED_KEY: str(self.seed)}

    def as_dict(self) -> dict[str, Any]:
        """The point as in ``sweep.json``."""
        return {"run": self.run, "overrides": dict(self.overrides), "seed": self.seed}


@dataclass(frozen=True)
class SweepSpec:
    """The axes and seeds of a sweep; :attr:`points` is their product, seeds innermost."""

    axes: tuple[Axis, ...]
    seeds: tuple[int, ...]

    @property
    def keys(self) -> list[str]:
        """Every swept key, axis by axis (the columns of summary.csv before the seed)."""
        return [k for axis in self.axes for k in axis.keys]

    @property
    def size(self) -> int:
        """The number of runs: the product of the axes' lengths times the seeds (no point built)."""
        return math.prod(len(a.rows) for a in self.axes) * len(self.seeds)

    @property
    def shape(self) -> str:
        """``2 x 3 = 6 points x 5 seeds``: how :attr:`size` comes about, for messages."""
        points = self.size // len(self.seeds)
        values = " x ".join(str(len(a.rows)) for a in self.axes)
        seeds = len(self.seeds)
        return f"{values} = {points} point{'s' * (points != 1)} x {seeds} seed{'s' * (seeds != 1)}"

    @property
    def points(self) -> list[Point]:
        """Every run: the product of the axes' rows, then the seeds, numbered from 0."""
        points = []
        for run, (rows, seed) in enumerate(itertools.product(itertools.product(*(a.rows for a in self.axes)),
                                                             self.seeds)):
            overrides = {k: v for axis, row in zip(self.axes, rows, strict=True)
                         for k, v in zip(axis.keys, row, strict=True)}
            points.append(Point(run, overrides, seed))
        return points


def split_values(text: str) -> list[str]:
    """``text`` split at the commas outside brackets, braces and quotes."""
    items, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    items.append(text[start:])
    return [item.strip() for item in items]


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "array"
    if isinstance(value, dict):
        return "table"
    return type(value).__name__


def check_values(option: str, key: str, values: Sequence[Any]) -> list[Any]:
    """A non-empty list of values of one TOML type (integers and floats are both numbers)."""
    if not values:
        raise SweepSpecError(f"{option} {key}: empty value list; give one or more values, e.g. {key}=0,0.1")
    kinds = sorted({_type_name(v) for v in values})
    if len(kinds) > 1:
        raise SweepSpecError(f"{option} {key}: values of mixed types ({', '.join(kinds)}), got "
                             f"{', '.join(toml_literal(v) for v in values)}; a key's values must all "
                             f"be of one TOML type")
    return list(values)


def _same_key(value: Any) -> Any:
    """A hashable key under which values that fly the same point are equal (``0`` and ``0.0``,
    ``[1, 2]`` and ``[1.0, 2.0]``)."""
    if isinstance(value, list):
        return ("array", tuple(_same_key(v) for v in value))
    if isinstance(value, dict):
        return ("table", tuple(sorted((k, _same_key(v)) for k, v in value.items())))
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def check_distinct(option: str, key: str, values: Sequence[Any]) -> None:
    """Refuse a grid value given twice (the same point would be flown twice)."""
    seen: set[Any] = set()
    for value in values:
        same = _same_key(value)
        if same in seen:
            raise SweepSpecError(f"{option} {key}: the value {toml_literal(value)} is given twice; "
                                 f"give each value once (a grid flies each value once)")
        seen.add(same)


def split_option(text: str, option: str, form: str, role: str) -> tuple[str, str]:
    """``"KEY=REST"`` -> ``(KEY, REST)`` for ``option``, written ``form``; the seed key is refused
    (``role``: how it would be given, in the message)."""
    key, sep, rest = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SweepSpecError(f"{option} expects {form}, got {text!r}")
    if key == SEED_KEY:
        raise SweepSpecError(f"{option} {key}: the seeds are given by --seeds K or --seed-list, not {role}")
    return key, rest


def parse_assignment(text: str, option: str = "--grid") -> tuple[str, list[Any]]:
    """``"KEY=V1,V2,..."`` -> ``(KEY, [V1, V2, ...])``, each value a TOML literal or bare text."""
    key, values = split_option(text, option, "KEY=V1,V2,...", "by a grid")
    if not values.strip():
        return key, check_values(option, key, [])
    items = split_values(values)
    if any(not item for item in items):
        raise SweepSpecError(f"{option} {key}: empty value in {values.strip()!r} (values are separated by commas)")
    return key, check_values(option, key, [_parse_value(item) for item in items])


def _zipped(option: str, pairs: Sequence[tuple[str, Sequence[Any]]]) -> Axis:
    lengths = {key: len(values) for key, values in pairs}
    if len(set(lengths.values())) > 1:
        shown = ", ".join(f"{k} has {n}" for k, n in lengths.items())
        raise SweepSpecError(f"{option}: zipped keys need as many values each, got {shown}")
    rows = tuple(zip(*(v for _, v in pairs), strict=True))
    seen: set[Any] = set()
    for row in rows:
        same = tuple(_same_key(v) for v in row)
        if same in seen:
            shown = ", ".join(f"{k}={toml_literal(v)}" for (k, _), v in zip(pairs, row, strict=True))
            raise SweepSpecError(f"{option}: the zipped values {shown} are given twice; give each "
                                 f"combination once (it would be flown twice)")
        seen.add(same)
    return Axis(tuple(k for k, _ in pairs), rows)


def parse_seeds(count: int | None, seed_list: str | Sequence[int] | None, default: int) -> tuple[int, ...]:
    """The seeds: ``0..count-1``, or ``seed_list`` (``"0,4,7"`` or integers), else ``(default,)``."""
    if count is not None and seed_list is not None:
        raise SweepSpecError("--seeds and --seed-list are alternatives; give one")
    if count is not None:
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= 100_000:
            raise SweepSpecError(f"--seeds: must be an integer in [1, 100000], got {count!r}")
        return tuple(range(count))
    if seed_list is None:
        return (default,)
    items = split_values(seed_list) if isinstance(seed_list, str) else list(seed_list)
    seeds = []
    for item in items:
        seed = item
        if isinstance(item, str):
            try:
                seed = int(item)
            except ValueError:
                seed = None
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
            raise SweepSpecError(f"--seed-list: each seed must be an integer in [0, 2^63 - 1], got {item!r}")
        seeds.append(seed)
    if not seeds:
        raise SweepSpecError("--seed-list: empty; give one or more seeds, e.g. 0,1,2")
    if len(set(seeds)) != len(seeds):
        raise SweepSpecError(f"--seed-list: a seed is given twice, got {', '.join(map(str, seeds))}")
    return tuple(seeds)


def _flatten(table: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """``{"comms": {"default": {"delay": [..]}}}`` -> ``[("comms.default.delay", [..])]``."""
    out = []
    for name, value in table.items():
        key = f"{prefix}.{name}" if prefix else name
        if isinstance(value, dict):
            out.extend(_flatten(value, key))
        else:
            out.append((key, value))
    return out


def _file_pairs(label: str, table: Any, *, grid: bool = False) -> list[tuple[str, list[Any]]]:
    if not isinstance(table, dict):
        raise SweepSpecError(f"{label}: must be a table of KEY = [values], got {toml_literal(table)}")
    pairs = []
    for key, values in _flatten(table):
        if not isinstance(values, list):
            raise SweepSpecError(f"{label}: {key}: must be an array of values, got {toml_literal(values)}")
        if key == SEED_KEY:
            raise SweepSpecError(f"{label}: {key}: the seeds are sweep.seeds, not a grid key")
        pairs.append((key, check_values(label, key, values)))
        if grid:
            check_distinct(label, key, values)
    return pairs


def read_sweep_file(path: str | Path) -> tuple[list[Axis], int | list[int] | None]:
    """The axes and seeds of a sweep file: ``[sweep]`` with ``grid`` (a table KEY = [values],
    one axis per key), ``zip`` (an array of such tables, each one zipped axis) and ``seeds``
    (a count or a list of integers); see docs/sweeps.md."""
    label = str(path)
    try:
        text = read_scenario_text(Path(path), label)
    except ScenarioError as exc:
        raise SweepSpecError(str(exc)) from None
    try:
        doc = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError
        raise SweepSpecError(f"{label}: invalid TOML: {first_line(exc)}") from None
    sweep = doc.get("sweep")
    if not isinstance(sweep, dict):
        raise SweepSpecError(f"{label}: no [sweep] table (give [sweep.grid] and/or [[sweep.zip]])")
    unknown = sorted(set(sweep) - {"grid", "zip", "seeds"})
    if unknown:
        raise SweepSpecError(f"{label}: sweep.{unknown[0]}: unknown key (allowed in [sweep]: grid, zip, seeds)")
    axes = [Axis((k,), tuple((v,) for v in values)) for k, values in _file_pairs(f"{label}: sweep.grid",
                                                                                sweep.get("grid", {}), grid=True)]
    zips = sweep.get("zip", [])
    if not isinstance(zips, list):
        raise SweepSpecError(f"{label}: sweep.zip: must be an array of tables ([[sweep.zip]])")
    for i, table in enumerate(zips):
        where = f"{label}: sweep.zip[{i}]"
        axes.append(_zipped(where, _file_pairs(where, table)))
    return axes, sweep.get("seeds")


def sweep_spec(grids: Iterable[str] = (), zips: Iterable[str] = (), *, file: str | Path | None = None,
               seeds: int | None = None, seed_list: str | None = None, default_seed: int = 0,
               samples: Iterable[str] = (), n_samples: int | None = None, sampler: str = "lhs",
               sample_seed: int = 0) -> SweepSpec:
    """The sweep of ``--grid`` options (one axis each), ``--zip`` options (together one zipped
    axis) or a sweep ``file``, of ``--sample`` options (``samples``: together one sampled axis of
    ``n_samples`` rows, :mod:`uavform.orchestrator.sweeps.sampling`, last), and of the seeds
    (``--seeds``, ``--seed-list``, else the file's, else ``default_seed``, the scenario's). No
    key may be on two axes."""
    grids, zips, samples = list(grids), list(zips), list(samples)
    if bool(samples) != (n_samples is not None):
        raise SweepSpecError("--sample KEY=DIST and --samples K go together: give both"
                             if samples else "--samples K needs at least one --sample KEY=DIST")
    file_seeds = None
    if file is not None:
        if grids or zips:
            raise SweepSpecError("--file and --grid/--zip are alternatives; put every axis in the sweep file")
        axes, file_seeds = read_sweep_file(file)
    else:
        axes = []
        for text in grids:
            key, values = parse_assignment(text, "--grid")
            check_distinct("--grid", key, values)
            axes.append(Axis((key,), tuple((v,) for v in values)))
        if zips:
            axes.append(_zipped("--zip", [parse_assignment(text, "--zip") for text in zips]))
    if samples:
        from uavform.orchestrator.sweeps.sampling import parse_sample, sampled_axis

        axes.append(sampled_axis([parse_sample(text) for text in samples], n_samples, sampler, sample_seed))
    if not axes:
        raise SweepSpecError("nothing to sweep: give --grid KEY=V1,V2,... (or --zip, --file or --sample)")
    seen: set[str] = set()
    for axis in axes:
        for key in axis.keys:
            if key in seen:
                raise SweepSpecError(f"{key}: swept twice (on two axes or twice in one); give each key once")
            seen.add(key)
    if seeds is None and seed_list is None and file_seeds is not None:
        if isinstance(file_seeds, list):
            seed_list = file_seeds  # type: ignore[assignment]
        else:
            seeds = file_seeds
    spec = SweepSpec(tuple(axes), parse_seeds(seeds, seed_list, default_seed))
    if spec.size > MAX_RUNS:
        raise SweepSpecError(f"the sweep has {spec.size} runs ({spec.shape}); a sweep has at most {MAX_RUNS} "
                             f"runs: sweep fewer values or seeds, or split it into several sweeps")
    return spec
