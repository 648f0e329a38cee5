"""Wall time of the phases of a command (``run.json``'s ``timings_seconds``, docs/results.md).

A :class:`PhaseTimer` adds up ``time.perf_counter`` intervals by phase name, in the order the
phases first ran; it logs each interval at DEBUG.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["PhaseTimer"]

log = logging.getLogger(__name__)


class PhaseTimer:
    """Seconds (wall clock) spent per phase; a phase timed twice adds up."""

    def __init__(self) -> None:
        self._seconds: dict[str, float] = {}
        self._open: tuple[str, float] | None = None

    def add(self, phase: str, seconds: float) -> None:
        """Add ``seconds`` (s) to ``phase``."""
        self._seconds[phase] = self._seconds.get(phase, 0.0) + seconds
        log.debug("%s: %.4f s", phase, seconds)

    def start(self, phase: str) -> None:
        """Start timing ``phase``, ending the phase started before (if any)."""
        self.stop()
        self._open = (phase, time.perf_counter())

    def stop(self) -> None:
        """End the phase started by :meth:`start` (nothing if none is running)."""
        if self._open is not None:
            phase, started = self._open
            self._open = None
            self.add(phase, time.perf_counter() - started)

    @contextmanager
    def __call__(self, phase: str) -> Iterator[None]:
        """Time the ``with`` block as ``phase`` (also when it raises)."""
        started = time.perf_counter()
        try:
            yield
        finally:
            self.add(phase, time.perf_counter() - started)

    @property
    def seconds(self) -> dict[str, float]:
        """Phase -> seconds so far (a copy), in the order the phases first ran."""
        return dict(self._seconds)
