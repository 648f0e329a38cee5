"""run.json's provenance: package versions and the git revision of a checkout (real git)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from uavform.orchestrator.runs.provenance import source_revision, versions

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")


def _git(root: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True, text=True,
                          env={"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@example.org", "GIT_COMMITTER_NAME": "t",
                               "GIT_COMMITTER_EMAIL": "t@example.org", "PATH": "/usr/bin:/bin",
                               "HOME": str(root)}).stdout.strip()


def test_commit_and_dirty_flag_of_a_checkout(tmp_path: Path) -> None:
    _git(tmp_path, "init", "-q")
    (tmp_path / "model.py").write_text("x = 1\n")
    _git(tmp_path, "add", "model.py")
    _git(tmp_path, "commit", "-qm", "first")
    head = _git(tmp_path, "rev-parse", "HEAD")
    assert source_revision(tmp_path) == {"commit": head, "dirty": False}
    (tmp_path / "notes.txt").write_text("untracked files do not make it dirty\n")
    assert source_revision(tmp_path) == {"commit": head, "dirty": False}
    (tmp_path / "model.py").write_text("x = 2\n")
    assert source_revision(tmp_path) == {"commit": head, "dirty": True}


def test_no_checkout_no_revision(tmp_path: Path) -> None:
    assert source_revision(tmp_path) is None
    (tmp_path / ".git").mkdir()  # not a repository: git fails, no traceback
    assert source_revision(tmp_path) is None


def test_versions_name_python_and_uavform() -> None:
    v = versions()
    assert v["python"].count(".") == 2 and v["uavform"] != "not installed" and "numpy" in v
