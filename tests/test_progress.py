"""Progress lines of long work (uavform/progress.py): nothing for short work, a line at the
start of every period and one at the end for long work, shown by the command line without -v
and hidden by --quiet."""

from __future__ import annotations

import logging
import time

import pytest

from uavform.progress import Heartbeat, progress


def test_short_work_says_nothing(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger="uavform.progress"), Heartbeat("quick", after=5.0):
        pass
    assert caplog.records == []


def test_long_work_says_it_is_running_and_when_it_ends(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger="uavform.progress"):
        with Heartbeat("synthesis of 101 UAVs", after=0.05, every=0.05) as beat:
            beat.note("depth weight 0.9")
            time.sleep(0.3)
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) >= 3 and all(line.startswith("synthesis of 101 UAVs: ") for line in lines)
    assert "still running" in lines[0] and "depth weight 0.9" in lines[0]
    assert lines[-1].startswith("synthesis of 101 UAVs: done after")


def test_an_error_is_reported_as_stopped(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger="uavform.progress"), pytest.raises(ValueError):
        with Heartbeat("work", after=0.01, every=10.0):
            time.sleep(0.1)
            raise ValueError("bad")
    assert "work: stopped after" in caplog.records[-1].getMessage()


@pytest.mark.parametrize("quiet", [False, True])
def test_the_command_line_shows_progress_unless_quiet(quiet: bool, capfd: pytest.CaptureFixture[str]) -> None:
    from uavform.orchestrator.cli import _show_progress

    saved = (progress.handlers[:], progress.level, progress.propagate)
    try:
        _show_progress(quiet=quiet)
        progress.info("synthesis: still running (6 s)")
        err = capfd.readouterr().err
    finally:
        progress.handlers[:], progress.propagate = saved[0], saved[2]
        progress.setLevel(saved[1])
    assert err == ("" if quiet else "uavform: synthesis: still running (6 s)\n")
