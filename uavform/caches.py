"""Where uavform keeps what it computes once and reuses: the FMU builds and the syntheses (on
disk, under :func:`cache_root`), and in memory the last value of a function of frozen parts
(:class:`LastResult`)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, Generic, TypeVar

__all__ = ["LastResult", "cache_root"]


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/uavform``, or ``~/.cache/uavform`` if XDG_CACHE_HOME is unset or empty."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "uavform"


_T = TypeVar("_T")


class LastResult(Generic[_T]):
    """The last value a function made of ``parts``, kept with them: asked again with the very
    same part objects (``is``; integers and strings: equal), it is that value again. For
    functions of frozen values (a scenario's parts, a graph) that are called again and again
    with the same ones: the scenarios of a sweep's points share every part their overrides
    leave as it is (:class:`~uavform.orchestrator.scenario.validation.ValidationMemo`), so a
    function of parts alone (its caller lists what it reads) is made once, not once per
    point. The parts are kept alive with the value (no other object takes their ids)."""

    def __init__(self) -> None:
        self._last: tuple[tuple[Any, ...], _T] | None = None

    def get(self, parts: tuple[Any, ...], make: Callable[[], _T]) -> _T:
        """The value of ``parts``: the last one if they are the last call's, else ``make()``."""
        last = self._last
        if last is not None and len(last[0]) == len(parts):
            for a, b in zip(last[0], parts, strict=True):
                if a is not b and not (type(a) in (int, str) and type(a) is type(b) and a == b):
                    break
            else:
                return last[1]
        value = make()
        self._last = (parts, value)
        return value
