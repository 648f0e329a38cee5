"""``uavform runs DIR`` with entries that cannot even be looked at (issue 21, item 6): a
self-symlink (ELOOP) is skipped with a warning and counted; the rest of the index is listed."""

from __future__ import annotations

import json
import os

from uavform.orchestrator.analysis import run_index


def _fake_run(path) -> None:
    path.mkdir()
    (path / "run.json").write_text(json.dumps({"scenario": {"name": "paper"}, "status": "completed"}))


def test_a_symlink_loop_is_skipped_and_counted(tmp_path, cli, caplog) -> None:
    _fake_run(tmp_path / "run-a")
    _fake_run(tmp_path / "run-b")
    os.symlink("loop", tmp_path / "loop")  # loop -> loop: ELOOP on every stat
    index = run_index(tmp_path)
    assert list(index["name"]) == ["run-a", "run-b"] and index.attrs["skipped"] == ["loop"]
    assert "1 entry skipped, cannot be read: loop (Too many levels of symbolic links)" in caplog.text
    code, out, err = cli("runs", str(tmp_path))
    assert code == 0 and "Traceback" not in err
    assert "run-a" in out and "run-b" in out
    assert out.rstrip().splitlines()[-1] == "1 entry skipped (cannot be read): loop"
    code, out, _ = cli("runs", str(tmp_path), "--csv")
    assert code == 0 and len(out.splitlines()) == 3  # the header and both runs; the warning is on stderr
