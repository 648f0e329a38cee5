"""Progress lines for work that takes long (a large synthesis): the ``uavform.progress``
logger, which the command line shows on stderr without ``-v`` (and hides with ``--quiet``).

Library code never prints; it logs to :data:`progress` through :class:`Heartbeat`, which says
nothing for work that ends within ``after`` seconds and then one line every ``every`` seconds
(from a daemon thread: the work itself is not interrupted) until it ends.
"""

from __future__ import annotations

import logging
import threading
import time
from types import TracebackType

__all__ = ["Heartbeat", "progress"]

#: The logger of progress lines (``uavform: <message>`` on stderr from the command line).
progress = logging.getLogger("uavform.progress")


class Heartbeat:
    """``with Heartbeat("synthesis of 101 UAVs"): ...``: after ``after`` s (default 5) a line
    "<what>: still running (<t> s<, note>)" every ``every`` s (default 30), and "<what>: done in
    <t> s" at the end when any line was written. :meth:`note` sets what the lines add (the
    current stage)."""

    def __init__(self, what: str, after: float = 5.0, every: float = 30.0) -> None:
        self.what, self.after, self.every = what, after, every
        self._note = ""
        self._stop = threading.Event()
        self._spoke = False
        self._started = 0.0
        self._thread: threading.Thread | None = None

    def note(self, text: str) -> None:
        """What the next line says the work is doing."""
        self._note = text

    def _elapsed(self) -> float:
        return time.monotonic() - self._started

    def _beat(self) -> None:
        wait = self.after
        while not self._stop.wait(wait):
            self._spoke = True
            progress.info("%s: still running (%.0f s%s)", self.what, self._elapsed(),
                          f", {self._note}" if self._note else "")
            wait = self.every

    def __enter__(self) -> Heartbeat:
        self._started = time.monotonic()
        self._thread = threading.Thread(target=self._beat, name="uavform-heartbeat", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self._spoke:
            progress.info("%s: %s after %.0f s", self.what, "done" if kind is None else "stopped", self._elapsed())
