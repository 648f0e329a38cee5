"""SIGINT and SIGTERM for the command line: both interrupt a run the same way.

:func:`handle_termination` makes SIGTERM raise :class:`KeyboardInterrupt`, as SIGINT does, so
that a terminated run takes the same path as a Ctrl-C (the flight ends as ``interrupted``,
what was flown is kept, temporary files are removed by their context managers) and
:func:`exit_code` gives the conventional 128 + signal number (130 for SIGINT, 143 for
SIGTERM). :func:`deferred` holds both signals back over a short critical section (writing
``run.json``, renaming the run directory into place) and delivers a signal that arrived
there when the section ends. Main thread only; elsewhere both are no-ops.
"""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

__all__ = ["deferred", "exit_code", "handle_termination"]

log = logging.getLogger(__name__)

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_last: list[int] = []  # the last interrupting signal received, if any


def _interrupt(signum: int, frame: FrameType | None) -> None:
    _last[:] = [signum]
    raise KeyboardInterrupt(f"{signal.Signals(signum).name} received")


@contextmanager
def _installed(handler: Callable[[int, FrameType | None], None]) -> Iterator[dict[int, Any]]:
    """``handler`` for SIGINT and SIGTERM inside the block; yields the previous handlers and
    restores them after it."""
    previous = {signum: signal.getsignal(signum) for signum in _SIGNALS}
    for signum in _SIGNALS:
        signal.signal(signum, handler)
    try:
        yield previous
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def handle_termination() -> Iterator[None]:
    """Inside the block, SIGINT and SIGTERM both raise KeyboardInterrupt (main thread only);
    the previous handlers are restored after it."""
    _last.clear()
    if not _main_thread():
        yield
        return
    with _installed(_interrupt):
        yield


def exit_code(default: int = 130) -> int:
    """128 + the number of the last interrupting signal (``default`` if none was seen)."""
    return 128 + _last[0] if _last else default


@contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back inside the block; one that arrived is delivered after it."""
    if not _main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        pending.append(signum)
        log.info("%s received: finishing a step that must not be cut first", signal.Signals(signum).name)

    try:
        with _installed(hold) as previous:
            yield
    finally:
        if pending:
            handler = previous[pending[0]]
            if callable(handler):
                handler(pending[0], None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(pending[0])
