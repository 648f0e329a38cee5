"""``ScenarioError``, and how keys, values and bounds are written in its one-line messages."""

from __future__ import annotations

import math
from typing import Any

from uavform.orchestrator.scenario.bounds import MAX_SEED


class ScenarioError(ValueError):
    """An unreadable or invalid scenario; the one-line message names the file and the key."""


def bound(value: float) -> str:
    """A bound as written in messages and in the allowed text: ``1e5``, ``100``, ``2^63 - 1``."""
    if value == MAX_SEED:
        return "2^63 - 1"
    if value >= 1e4 and math.log10(value).is_integer():
        return f"1e{int(math.log10(value))}"
    return f"{value:g}"


def key_path(parts: list[str | int] | tuple[str | int, ...]) -> str:
    """``["graph", "edges", 2, "weight"]`` -> ``"graph.edges[2].weight"``."""
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def toml_literal(value: Any) -> str:
    """``value`` as written in TOML (``true``, ``"x"``, ``[1, 2]``, ``{a = 1}``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_literal(v)}" for k, v in value.items()) + "}"
    return repr(value)


def given(value: Any) -> str:
    """How a wrong value is shown in a message: its TOML type and (short) literal."""
    if isinstance(value, bool):
        kind = "boolean"
    elif isinstance(value, int):
        kind = "integer"
    elif isinstance(value, float):
        kind = "float"
    elif isinstance(value, str):
        kind = "string"
    elif isinstance(value, list):
        kind = "array"
    elif isinstance(value, dict):
        kind = "table"
    else:
        kind = type(value).__name__
    text = toml_literal(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{kind} {text}"


def short(value: Any) -> str:
    """``repr(value)``, shortened to 60 characters (a 4000-digit integer stays one short line)."""
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:57]}..."


def first_line(exc: BaseException) -> str:
    """The first line of ``exc``'s message, at most 200 characters."""
    text = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
    return text if len(text) <= 200 else f"{text[:197]}..."
