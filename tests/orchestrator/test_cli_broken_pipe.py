"""``uavform analyze ... | head`` (issue 21, item 12): when stdout's reader has gone, every command
ends quietly, as Unix tools do: no traceback, no message, exit code 141."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from uavform.orchestrator.cli.exit_codes import EXIT_BROKEN_PIPE


@pytest.mark.parametrize("command", [["runs"], ["runs", "--csv"], ["scenarios"]])
def test_a_closed_pipe_ends_quietly(tmp_path, command) -> None:
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "run.json").write_text(json.dumps({"scenario": {"name": "x"}, "status": "completed"}))
    read, write = os.pipe()
    os.close(read)  # the reader is gone before anything is written: every write is EPIPE
    try:
        proc = subprocess.run([sys.executable, "-m", "uavform", *command, *([str(tmp_path)] if command[0] == "runs"
                                                                            else [])],
                              check=False, stdout=write, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write)
    assert proc.stderr == "" and proc.returncode == EXIT_BROKEN_PIPE
