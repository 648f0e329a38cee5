"""Where a result came from: the Python and package versions, and the source revision.

Written into ``run.json`` (and any other result's metadata) so that a result can be traced back
to the code that made it.
"""

from __future__ import annotations

import logging
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

import uavform

__all__ = ["PACKAGES", "source_revision", "versions"]

log = logging.getLogger(__name__)

#: The packages whose versions decide a result (besides Python and uavform itself).
PACKAGES = ("numpy", "scipy", "pandas", "casadi", "fmpy", "pymavlink", "pymap3d", "clarabel", "control", "matplotlib")

_GIT_TIMEOUT_S = 5.0


def versions() -> dict[str, str]:
    """Python's version and each of ``uavform``, :data:`PACKAGES` ("not installed" if absent)."""
    out = {"python": platform.python_version()}
    for name in ("uavform", *PACKAGES):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def source_revision(package_root: Path | None = None) -> dict[str, Any] | None:
    """``{"commit": <40 hex>, "dirty": bool}`` of the git checkout uavform runs from, or None.

    None when uavform is installed from a wheel (no checkout above the package), when git is
    missing or fails, or when it takes longer than a few seconds. ``dirty``: tracked files differ
    from the commit (untracked files are ignored), so the commit alone does not give the code.
    """
    root = package_root if package_root is not None else Path(uavform.__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return None

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, check=True,
                              timeout=_GIT_TIMEOUT_S).stdout.strip()

    try:
        commit = git("rev-parse", "--verify", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError) as exc:
        log.info("no source revision: git in %s failed: %s", root, exc)
        return None
    if len(commit) != 40 or any(c not in "0123456789abcdef" for c in commit):
        return None
    return {"commit": commit, "dirty": dirty}
