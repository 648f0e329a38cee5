"""Files written completely or not at all: a temporary name next to the target, then a rename.

The one home of the pattern for every result, cache entry and figure (a reader never sees a
half-written file, and two writers never share a temporary name).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["write_atomically", "write_text_atomically"]


def _umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomically(path: Path, write: Callable[[Path], object], mode: int | None = None) -> Path:
    """Write ``path`` through ``write(tmp)``, which fills the temporary file ``tmp`` (a unique
    hidden name in the same directory), then rename it into place. On any error or interrupt
    the temporary file is removed and ``path`` is left as it was. The file gets the usual
    ``0o666 & ~umask`` permissions (mkstemp alone would leave 0o600), or ``mode``."""
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask() if mode is None else mode)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def write_text_atomically(path: Path, text: str) -> Path:
    """Write the UTF-8 ``text`` as ``path`` through :func:`write_atomically`."""
    return write_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
