"""Who owns a directory being written: the one ownership record of uavform.

A process that writes a run directory (``.<name>.partial/.owner.json``) or runs a sweep
(``<sweep>/.lock``) records its pid and host there. Another process can then tell a live owner
from a dead one (same host, pid gone) and from one it cannot judge (another host, an
unreadable record).
"""

from __future__ import annotations

import json
import os
import socket
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Literal

__all__ = ["LOCK_FILE", "OWNER_FILE", "OwnerState", "alive", "exclusive", "owner_state", "write_owner"]

#: Name of the file that records which process owns a ``.partial`` run directory.
OWNER_FILE = ".owner.json"
#: Name of the lock file of a sweep directory (one sweep at a time in it).
LOCK_FILE = ".lock"

#: ``alive``: the owner runs on this host; ``gone``: it ran on this host and has ended;
#: ``unknown``: another host's, or the record is unreadable (not ours to judge).
OwnerState = Literal["alive", "gone", "unknown"]


def _this_process() -> dict[str, int | str]:
    return {"pid": os.getpid(), "host": socket.gethostname()}


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this host (also when another user owns it)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def write_owner(path: Path) -> None:
    """Record this process (pid, host) as the owner in the new file ``path``."""
    Path(path).write_text(json.dumps(_this_process()) + "\n")


def owner_state(path: Path) -> tuple[OwnerState, int | None]:
    """``(state, pid)`` of the owner recorded in ``path`` (pid None when unreadable)."""
    try:
        owner = json.loads(Path(path).read_text())
        pid, host = int(owner["pid"]), str(owner["host"])
    except (OSError, ValueError, KeyError, TypeError):
        return "unknown", None
    if host != socket.gethostname():
        return "unknown", pid
    return ("alive" if alive(pid) else "gone"), pid


@contextmanager
def exclusive(directory: Path, what: str, error: Callable[[str], Exception]) -> Iterator[None]:
    """Hold ``directory``'s :data:`LOCK_FILE` while the block runs: created exclusively with
    this process as its owner, removed at the end. A lock whose owner is not alive on this host
    is taken over; a live one raises ``error("<directory>: another <what> is running in it (pid N)")``."""
    lock = Path(directory) / LOCK_FILE
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            break
        except FileExistsError:
            state, pid = owner_state(lock)
            if state == "alive":
                raise error(f"{directory}: another {what} is running in it (pid {pid})") from None
            lock.unlink(missing_ok=True)
    else:
        raise error(f"{directory}: cannot take the {what} lock {lock}")
    with os.fdopen(fd, "w") as fh:
        fh.write(json.dumps(_this_process()) + "\n")
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)
