"""The schema pass of the validation (keys, types, simple ranges, defaults) and the keyed
errors every rule raises (:class:`Checker`)."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, TypeVar

from uavform.errors import KeyedError
from uavform.orchestrator.scenario.errors import ScenarioError, bound, given, short, toml_literal
from uavform.orchestrator.scenario.schema import (
    DERIVED,
    REQUIRED,
    UAV_ID,
    Kind,
    KeySpec,
    child,
    set_elsewhere,
    suggestion,
    table_keys,
)

T = TypeVar("T")


def is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


#: ``reuse(key, raw, check)``: a top-level table's checked value, ``check()`` or the value an
#: earlier check of an equal ``raw`` (TOML data; None when the table is absent) gave
#: (:class:`~uavform.orchestrator.scenario.validation.ValidationMemo`).
Reuse = Callable[[str, Any, Callable[[], Any]], Any]

#: What :meth:`Checker.table` leaves out of its result: a key whose default is derived.
_LEFT_OUT = object()


class Checker:
    """Checks values against :data:`SCHEMA` and makes the keyed errors of every rule; ``reuse``
    (optional) checks each top-level table (:data:`Reuse`)."""

    def __init__(self, label: str, overridden: list[str], reuse: Reuse | None = None) -> None:
        self.label = label
        self.overridden = overridden
        self.reuse = reuse

    def fail(self, key: str, problem: str, who: str = "") -> ScenarioError:
        """The error for ``key``; ``who`` names the UAV or leader of a per-UAV/leader entry."""
        notes = [who] if who else []
        if any(key == o or key.startswith((f"{o}.", f"{o}["))
               or o.startswith((f"{key}.", f"{key}[")) for o in self.overridden):
            notes.append("set by override")
        note = f" ({', '.join(notes)})" if notes else ""
        return ScenarioError(f"{self.label}: {key}{note}: {problem}")

    def keyed(self, exc: KeyedError, key: Callable[[str], str], who: str = "") -> ScenarioError:
        """A domain object's refusal ``exc`` as the error of a scenario key: ``key(path)`` is
        the scenario key of the object's input ``path`` ("" for the whole object)."""
        where, problem = exc.under(key)
        return self.fail(where, problem, who)

    def build(self, key: str, factory: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """``factory(*args, **kwargs)``: a domain object, which checks its inputs itself; its
        :class:`KeyedError` becomes the error of the scenario key ``key`` (inputs below it)."""
        try:
            return factory(*args, **kwargs)
        except KeyedError as exc:
            raise self.keyed(exc, lambda path: f"{key}.{path}" if path else key) from exc

    # -- generic pass: keys, types, simple ranges -----------------------------------------

    def table(self, raw: Any, key: str, pattern: str) -> dict[str, Any]:
        """Check one table: unknown keys, required keys, types; fill plain defaults."""
        if not isinstance(raw, dict):
            raise self.fail(key or "<top level>", f"expected a table, got {given(raw)}")
        keys = table_keys(pattern)
        for name in raw:
            if child(pattern, name) is None:
                where = f"{key}.{name}" if key else name
                elsewhere = set_elsewhere(pattern, name)
                if elsewhere:
                    raise self.fail(where, elsewhere)
                if UAV_ID in keys:
                    raise self.fail(where, f"expected a table named by a UAV id (1, 2, ...), got the name {name!r}")
                raise self.fail(where, f"unknown key{suggestion(name, keys, pattern)}")
        out: dict[str, Any] = {}
        if UAV_ID in keys:  # a table of tables named by UAV id: every entry its own
            return {name: self.value(value, f"{key}.{name}", keys[UAV_ID]) for name, value in raw.items()}
        for name, spec in keys.items():
            where = f"{key}.{name}" if key else name
            if key or self.reuse is None or spec.kind not in (Kind.TABLE, Kind.TABLES):
                value = self._entry(raw, name, where, spec)
            else:  # a top-level table: checked once per distinct table (its check reads nothing else)
                value = self.reuse(where, raw.get(name), functools.partial(self._entry, raw, name, where, spec))
            if value is not _LEFT_OUT:
                out[name] = value
        return out

    def _entry(self, raw: dict[str, Any], name: str, where: str, spec: KeySpec) -> Any:
        """The checked value of the key ``name`` of the table ``raw``: its default when absent."""
        if name not in raw:
            if spec.default is REQUIRED:
                what = "table" if spec.kind in (Kind.TABLE, Kind.TABLES) else "key"
                raise self.fail(where, f"required {what} is missing")
            if spec.default is DERIVED:
                return _LEFT_OUT
            if spec.kind is Kind.TABLE and spec.default is not None:
                return self.table({}, where, spec.path)
            return spec.default
        return self.value(raw[name], where, spec)

    def value(self, raw: Any, key: str, spec: KeySpec) -> Any:
        kind = spec.kind
        if kind is Kind.TABLE:
            return self.table(raw, key, spec.path)
        if kind is Kind.TABLES:
            if not isinstance(raw, list):
                raise self.fail(key, f"expected an array of tables, got {given(raw)}")
            return tuple(self.table(item, f"{key}[{i}]", f"{spec.path}[]")
                         for i, item in enumerate(raw))
        if kind is Kind.BOOLEAN:
            if not isinstance(raw, bool):
                raise self.fail(key, f"expected a boolean (true or false), got {given(raw)}")
            return raw
        if kind is Kind.STRING:
            if not isinstance(raw, str):
                raise self.fail(key, f"expected a string, got {given(raw)}")
            self.range(raw, key, spec)
            return raw
        if kind in (Kind.INTEGER, Kind.NUMBER):
            if isinstance(raw, str) and spec.words:
                if raw in spec.words:
                    return raw
                raise self.fail(key, f"expected a number or {' or '.join(repr(w) for w in spec.words)}, got {given(raw)}")
            return self.scalar(raw, key, spec)
        if kind in (Kind.INTEGERS, Kind.NUMBERS):
            if not isinstance(raw, list):
                raise self.fail(key, f"expected an {kind.value}, got {given(raw)}")
            return tuple(self.scalar(item, f"{key}[{i}]", spec) for i, item in enumerate(raw))
        # ROWS and MATRIX
        if not isinstance(raw, list) or not all(isinstance(row, list) for row in raw):
            raise self.fail(key, f"expected an {Kind.ROWS.value}, got {given(raw)}")
        rows = tuple(tuple(self.scalar(x, f"{key}[{i}][{j}]", spec) for j, x in enumerate(row))
                     for i, row in enumerate(raw))
        if kind is Kind.MATRIX:
            if not rows or not rows[0]:
                raise self.fail(key, f"expected a non-empty matrix, got {given(raw)}")
            for i, row in enumerate(rows):
                if len(row) != len(rows[0]):
                    raise self.fail(key, f"ragged matrix: row {i} has {len(row)} entries but row 0 "
                                         f"has {len(rows[0])}")
        return rows

    def scalar(self, raw: Any, key: str, spec: KeySpec) -> int | float:
        integer = spec.kind in (Kind.INTEGER, Kind.INTEGERS)
        if integer and not is_integer(raw):
            raise self.fail(key, f"expected an integer, got {given(raw)}")
        if not integer and not is_number(raw):
            raise self.fail(key, f"expected a number, got {given(raw)}")
        if not integer:
            raw = float(raw)
            if not math.isfinite(raw) and not (spec.unbounded and raw == math.inf):
                raise self.fail(key, f"must be a finite number{' or inf' if spec.unbounded else ''}, got {raw!r}")
        self.range(raw, key, spec)
        return raw

    def range(self, value: Any, key: str, spec: KeySpec) -> None:
        if spec.choices is not None and value not in spec.choices:
            literals = [toml_literal(c) for c in spec.choices]
            allowed = (" or ".join(literals) if len(literals) == 2
                       else f"one of {', '.join(literals)}")
            raise self.fail(key, f"must be {allowed}, got {toml_literal(value)}")
        if spec.minimum is not None and value < spec.minimum:
            raise self.fail(key, f"must be >= {spec.minimum}, got {value!r}")
        unit = f" {spec.unit}" if spec.unit else ""
        if spec.magnitude is not None and not abs(value) <= spec.magnitude:
            limit = bound(spec.magnitude)
            raise self.fail(key, f"must be in [-{limit}, {limit}]{unit}, got {value!r}")
        if spec.maximum is not None and not value <= spec.maximum:
            reason = f" ({spec.reason})" if spec.reason else ""
            raise self.fail(key, f"must be <= {bound(spec.maximum)}{unit}{reason}, got "
                                 f"{short(value)}")

    def per_uav(self, values: tuple[Any, ...], key: str, n_uavs: int) -> None:
        if len(values) != n_uavs:
            raise self.fail(key, f"expected {n_uavs} entries (one per UAV, graph.uavs = {n_uavs}), "
                                 f"got {len(values)}")

    def vector(self, values: tuple[float, ...], key: str, n: int, who: str) -> tuple[float, ...]:
        if len(values) != n:
            raise self.fail(key, f"expected {n} numbers (formation.dimension = {n}), "
                                 f"got {len(values)}", who)
        return values
