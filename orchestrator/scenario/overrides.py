"""``--set KEY=VALUE`` overrides: checked against :data:`SCHEMA`, applied to the parsed TOML."""

from __future__ import annotations

import copy
import functools
import re
import tomllib
from typing import Any

from uavform.orchestrator.scenario.errors import ScenarioError, key_path
from uavform.orchestrator.scenario.schema import Kind, KeySpec, child, children, set_elsewhere, suggestion

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_-]*|[1-9][0-9]*)((?:\[\d+\])*)")  # a number: a UAV id table
_INDEX = re.compile(r"\[(\d+)\]")


def _parse_key(key: str, label: str) -> list[str | int]:
    """``"graph.edges[2].weight"`` -> ``["graph", "edges", 2, "weight"]``."""
    return list(_key_parts(key, label))


@functools.lru_cache(maxsize=1024)
def _key_parts(key: str, label: str) -> tuple[str | int, ...]:
    # Cached: a sweep sets the same few keys on every point (an error is not cached: it is
    # raised again, naming the label).
    parts: list[str | int] = []
    for segment in key.strip().split("."):
        match = _SEGMENT.fullmatch(segment)
        if match is None:
            raise ScenarioError(
                f"{label}: override {key!r}: not a key path (expected e.g. synthesis.solver or "
                "graph.edges[0].weight)"
            )
        parts.append(match.group(1))
        parts.extend(int(i) for i in _INDEX.findall(match.group(2)))
    return tuple(parts)


def _parse_value(text: str) -> Any:
    """A TOML literal (``3``, ``[1.0, 2.0]``, ``"x"``, ``true``) or, failing that, the bare text."""
    value = _cached_literal(text) if len(text) <= _CACHED_TEXT else _literal(text)
    return copy.deepcopy(value) if isinstance(value, (list, dict)) else value  # each caller its own array


#: The longest value text whose parsed value is cached (a sweep sets the same values again and again).
_CACHED_TEXT = 256


def _literal(text: str) -> Any:
    try:
        parsed = tomllib.loads(f"v = {text}")
    except ValueError:  # TOMLDecodeError, or an integer of more than 4300 digits
        return text.strip()
    if set(parsed) != {"v"}:
        return text.strip()
    return parsed["v"]


_cached_literal = functools.lru_cache(maxsize=4096)(_literal)


def key_spec(key: str, label: str = "--set") -> KeySpec:
    """The :data:`SCHEMA` entry of the dotted ``key`` (``"graph.edges[0].weight"``: the spec of
    ``graph.edges[].weight``; an index into an array-valued key: that key's spec);
    :class:`ScenarioError` naming ``label`` when it is no key."""
    return _checked_path(_parse_key(key, label), key, label)


def _checked_path(parts: list[str | int], key: str, label: str) -> KeySpec:
    """The spec at the end of ``parts``, checked against the schema: names must be keys; an
    index may follow an array of tables (then a key), or an array-valued key (then only more
    indices)."""
    pattern = ""
    spec: KeySpec | None = None
    for k, part in enumerate(parts):
        if isinstance(part, int):
            if spec is None or spec.kind not in (Kind.TABLES, Kind.INTEGERS, Kind.NUMBERS,
                                                 Kind.ROWS, Kind.MATRIX):
                raise ScenarioError(
                    f"{label}: override {key!r}: {key_path(parts[:k])} is not an array"
                )
            if spec.kind is Kind.TABLES:
                pattern += "[]"
            continue
        if spec is not None and spec.kind is Kind.TABLES and not pattern.endswith("[]"):
            raise ScenarioError(
                f"{label}: override {key!r}: {key_path(parts[:k])} is an array of tables; index it, "
                f"e.g. {key_path(parts[:k])}[0].{part}"
            )
        if spec is not None and spec.kind not in (Kind.TABLE, Kind.TABLES):
            raise ScenarioError(f"{label}: override {key!r}: {key_path(parts[:k])} has no keys")
        candidates = children(pattern)
        found = child(pattern, part)
        if found is None and set_elsewhere(pattern, part):
            raise ScenarioError(f"{label}: override {key!r}: {key_path(parts[:k + 1])}: "
                                f"{set_elsewhere(pattern, part)}")
        if found is None:
            raise ScenarioError(
                f"{label}: override {key!r}: unknown key {key_path(parts[:k + 1])}"
                f"{suggestion(part, candidates, pattern)}"
            )
        spec = found
        pattern = spec.path
    assert spec is not None  # a key path has at least one name
    return spec


@functools.lru_cache(maxsize=1024)
def _checked_parts(key: str, label: str) -> tuple[str | int, ...]:
    """The parts of ``key``, checked against the schema (cached: see :func:`_key_parts`)."""
    parts = list(_key_parts(key, label))
    _checked_path(parts, key, label)
    return tuple(parts)


def apply_override(raw: dict[str, Any], key: str, value_text: str, label: str, *, copy_path: bool = False) -> None:
    """Set ``key`` in the parsed TOML ``raw``; the key must be in :data:`SCHEMA`. With
    ``copy_path``, each table and array on the key's path below ``raw`` is replaced by a copy
    (shallow) before it is changed: ``raw`` (the caller's own) shares every other table with the
    document it was copied from, and that document does not change."""
    parts = list(_checked_parts(key, label))
    # Walk the parsed document, creating missing tables on the way.
    node: Any = raw
    for k, part in enumerate(parts):
        here = parts[:k]
        last = k == len(parts) - 1
        if isinstance(part, int):
            _index(node, part, here, key, label)
        elif not isinstance(node, dict):
            raise ScenarioError(f"{label}: override {key!r}: {key_path(here)} is not a table")
        if last:
            node[part] = _parse_value(value_text)
            return
        if isinstance(part, str) and part not in node:
            nxt = parts[k + 1]
            if isinstance(nxt, int):
                raise ScenarioError(
                    f"{label}: override {key!r}: {key_path(parts[:k + 1])} is not set, so it has no "
                    f"element [{nxt}]"
                )
            node[part] = {}
        elif copy_path and isinstance(node[part], dict):
            node[part] = dict(node[part])
        elif copy_path and isinstance(node[part], list):
            node[part] = list(node[part])
        node = node[part]


def _index(node: Any, i: int, parts: list[str | int], key: str, label: str) -> Any:
    if not isinstance(node, list):
        raise ScenarioError(f"{label}: override {key!r}: {key_path(parts)} is not an array")
    if not node:
        raise ScenarioError(f"{label}: override {key!r}: {key_path(parts)} is empty, got index {i}")
    if i >= len(node):
        raise ScenarioError(
            f"{label}: override {key!r}: {key_path(parts)} has {len(node)} element(s) "
            f"(indices 0..{len(node) - 1}), got index {i}"
        )
    return node[i]
