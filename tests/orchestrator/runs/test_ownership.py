"""The one ownership record (orchestrator/runs/ownership.py): run directories and the sweep lock."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from uavform.orchestrator.runs.ownership import LOCK_FILE, alive, exclusive, owner_state, write_owner


def _dead_pid() -> int:
    """The pid of a process that has ended (reaped)."""
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True,
                          check=True)
    return int(proc.stdout)


def test_alive_tells_a_live_process_from_an_ended_one() -> None:
    assert alive(os.getpid())
    assert not alive(_dead_pid())


def test_owner_state(tmp_path: Path) -> None:
    record = tmp_path / "owner.json"
    write_owner(record)
    assert owner_state(record) == ("alive", os.getpid())
    record.write_text(json.dumps({"pid": _dead_pid(), "host": socket.gethostname()}))
    assert owner_state(record)[0] == "gone"
    record.write_text(json.dumps({"pid": os.getpid(), "host": socket.gethostname() + "-elsewhere"}))
    assert owner_state(record) == ("unknown", os.getpid())  # another host's: not ours to judge
    for text in ("{", "[]", '{"pid": "x", "host": "h"}', '{"host": "h"}'):
        record.write_text(text)
        assert owner_state(record) == ("unknown", None)
    assert owner_state(tmp_path / "absent.json") == ("unknown", None)


class Busy(ValueError):
    pass


def test_exclusive_holds_the_lock_and_refuses_a_live_owner(tmp_path: Path) -> None:
    with exclusive(tmp_path, "sweep", Busy):
        assert json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == os.getpid()
        with pytest.raises(Busy, match=rf"{tmp_path}: another sweep is running in it \(pid {os.getpid()}\)"):
            with exclusive(tmp_path, "sweep", Busy):
                pass
        assert (tmp_path / LOCK_FILE).exists()  # the refused attempt left the owner's lock alone
    assert not (tmp_path / LOCK_FILE).exists()


@pytest.mark.parametrize("record", ["{", json.dumps({"pid": 1, "host": "another-host"}), None])
def test_exclusive_takes_over_a_lock_whose_owner_is_not_alive_here(tmp_path: Path, record: str | None) -> None:
    lock = tmp_path / LOCK_FILE
    lock.write_text(record if record is not None else json.dumps({"pid": _dead_pid(), "host": socket.gethostname()}))
    with exclusive(tmp_path, "sweep", Busy):
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    assert not lock.exists()
