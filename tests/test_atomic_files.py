"""uavform.atomic_files: a file appears complete or not at all."""

from __future__ import annotations

import os

import pytest

from uavform.atomic_files import write_atomically


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path) -> None:
    target = tmp_path / "summary.csv"
    target.write_text("old\n")

    def fail(tmp) -> None:
        tmp.write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_atomically(target, fail)
    assert target.read_text() == "old\n" and sorted(p.name for p in tmp_path.iterdir()) == ["summary.csv"]


def test_a_complete_write_replaces_with_the_usual_permissions(tmp_path) -> None:
    target = write_atomically(tmp_path / "run.json", lambda tmp: tmp.write_text("{}\n"))
    mask = os.umask(0o022)
    os.umask(mask)
    assert target.read_text() == "{}\n" and (target.stat().st_mode & 0o777) == 0o666 & ~mask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.json"]
