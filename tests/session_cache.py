"""What the suite computes once per test session and shares between pytest-xdist's workers:
the first worker to need a value computes it under a lock and pickles it into the directory
every worker's basetemp is in; the others read it (a pickle keeps every float's bits). An
exception is not stored: the next worker computes it again."""

from __future__ import annotations

import fcntl
import os
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import pytest

T = TypeVar("T")


def session_dir(factory: pytest.TempPathFactory) -> Path:
    """The directory this session's workers share: the basetemp, or under xdist the directory
    that every worker's basetemp is in."""
    root = factory.getbasetemp()
    return root.parent if os.environ.get("PYTEST_XDIST_WORKER") else root


def computed_once(folder: Path, name: str, compute: Callable[[], T]) -> T:
    """``compute()``, once per session for ``name``: ``folder/<name>.pickle`` under
    ``folder/<name>.lock``."""
    folder.mkdir(parents=True, exist_ok=True)
    stored = folder / f"{name}.pickle"
    with open(folder / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if stored.exists():
            return pickle.loads(stored.read_bytes())
        value = compute()
        stored.write_bytes(pickle.dumps(value))
        return value
