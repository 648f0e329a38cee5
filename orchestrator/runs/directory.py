"""Run directories: the result files of one co-simulation, written completely or not at all.

A run is written into ``<root>/.<name>.partial`` and renamed to ``<root>/<name>`` when every
file is complete; an existing run directory is never overwritten (a suffix ``-2``, ``-3``...
is added to the name). Who owns a partial directory: :mod:`uavform.orchestrator.runs.ownership`.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavform.atomic_files import write_atomically
from uavform.orchestrator.runs.csv_files import FLOAT_FORMAT, safe_cells
from uavform.orchestrator.runs.ownership import OWNER_FILE, owner_state, write_owner

log = logging.getLogger(__name__)

class RunDirectoryError(ValueError):
    """The output root cannot hold a run directory (one-line message naming the path)."""


class RunWriteError(OSError):
    """A run's files could not be written (a full disk, an I/O error): one-line message naming
    the path and what was kept (exit code 3, ``EXIT_IO``)."""


def write_error_text(exc: OSError) -> str:
    """An OSError of a write as one short line: its reason (``No space left on device``)."""
    text = str(exc.strerror or exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def check_root(root: str | Path) -> Path:
    """``root`` as a path, or :class:`RunDirectoryError` when it visibly cannot hold a run or
    sweep directory: the empty string (``Path("")`` would silently be the current directory),
    a file, not writable (a read-only mount), under a file or an unwritable directory. Creates
    nothing: the early check of ``uavform run`` and ``uavform sweep`` ``--out``, before any
    synthesis. :class:`RunDirectory` (and the sweep) check again when they create."""
    if isinstance(root, str) and not root.strip():
        raise RunDirectoryError(f"{root!r}: an empty path names no directory; give a directory "
                                f"(or leave --out out for the default)")
    root = Path(root)
    if root.exists():
        if not root.is_dir():
            raise RunDirectoryError(f"{root}: not a directory")
        if not os.access(root, os.W_OK | os.X_OK):
            raise RunDirectoryError(f"{root}: the output directory is not writable")
        return root
    parent = root.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise RunDirectoryError(f"{root}: cannot create the output directory: {os.strerror(errno.ENOTDIR)}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RunDirectoryError(f"{root}: cannot create the output directory: {os.strerror(errno.EACCES)}")
    return root


class RunDirectory:
    """A run directory being written into ``<root>/.<name>.partial``.

    Creation is atomic (``mkdir`` of the partial directory, retried with the next suffix when
    another run holds the name), the owner's pid is recorded so that a later run can tell a
    stale partial directory (its process is gone) from a live one, and :meth:`finish` renames
    it into place, again with the next suffix if another run took the name meanwhile: an
    existing run directory is never overwritten. Every file is written to a temporary name
    and renamed when complete.
    """

    def __init__(self, root: Path, name: str, *, keep_partial: bool = False) -> None:
        self.root, self.name = Path(root), name
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunDirectoryError(f"{root}: cannot create the output directory: {exc.strerror or exc}") from None
        if not self.root.is_dir():
            raise RunDirectoryError(f"{root}: not a directory")
        if not os.access(self.root, os.W_OK | os.X_OK):
            raise RunDirectoryError(f"{root}: the output directory is not writable")
        self._clear_stale(keep_partial)
        for k in range(1, 10_000):
            final = self.root / (name if k == 1 else f"{name}-{k}")
            partial = self.root / f".{final.name}.partial"
            if final.exists():
                continue
            try:
                partial.mkdir()
            except FileExistsError:
                continue
            except OSError as exc:
                raise RunDirectoryError(f"{root}: cannot create a run directory: {exc.strerror or exc}") from None
            break
        else:
            raise RunDirectoryError(f"{root}: no free run directory name for {name!r}")
        self.final, self.path = final, partial
        try:
            write_owner(partial / OWNER_FILE)
        except OSError as exc:
            shutil.rmtree(partial, ignore_errors=True)
            raise RunWriteError(f"{partial}: cannot write a run directory: {write_error_text(exc)}") from None

    def _clear_stale(self, keep: bool) -> None:
        """Report (and unless ``keep``, remove) partial run directories whose process is gone."""
        stale = [entry for entry in sorted(self.root.glob(".*.partial"))
                 if owner_state(entry / OWNER_FILE)[0] == "gone"]  # "unknown": not ours to judge
        if not stale:
            return
        names = ", ".join(e.name for e in stale)
        if keep:
            log.warning("%d stale partial run director%s (their process is gone), kept: %s", len(stale),
                        "y" if len(stale) == 1 else "ies", names)
            return
        log.warning("removing %d stale partial run director%s (their process is gone): %s", len(stale),
                    "y" if len(stale) == 1 else "ies", names)
        for entry in stale:
            shutil.rmtree(entry, ignore_errors=True)

    def _atomic(self, name: str, write: Any) -> Path:
        return write_atomically(self.path / name, write)

    def write_csv(self, name: str, frame: pd.DataFrame) -> Path:
        """Write ``frame`` as ``name`` (deterministic text: same data, same bytes; text cells
        through :func:`~uavform.orchestrator.runs.csv_files.safe_cells`)."""
        safe = safe_cells(frame)  # no text cell read as a formula (docs/results.md)
        return self._atomic(name, lambda tmp: safe.to_csv(tmp, index=False, float_format=FLOAT_FORMAT,
                                                          lineterminator="\n"))

    def write_json(self, name: str, data: Mapping[str, Any]) -> Path:
        """Write ``data`` as indented, key-sorted JSON."""
        text = json.dumps(data, indent=2, sort_keys=True, default=_json_default) + "\n"
        return self._atomic(name, lambda tmp: tmp.write_text(text))

    def finish(self) -> Path:
        """Rename the run into place and return its final path (the next free suffix if another
        run took the name meanwhile). Later writes go to the final directory."""
        # The owner file stays until after the rename: a directory rename replaces an existing
        # *empty* directory, so ours must not be empty while it can clash with another run's.
        final = self.final
        for k in range(2, 10_000):
            try:
                os.rename(self.path, final)
                break
            except OSError as exc:
                if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise
                final = self.root / f"{self.name}-{k}"
        self.final = self.path = final
        (final / OWNER_FILE).unlink(missing_ok=True)
        return final

    def abandon(self) -> None:
        """Remove a run that flew nothing worth keeping."""
        shutil.rmtree(self.path, ignore_errors=True)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")

