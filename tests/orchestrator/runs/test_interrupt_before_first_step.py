"""A run interrupted before its first step was logged (Ctrl-C while the first states are being
published): it is kept as an interrupted run with its verdict, no traceback. Seen in the suite
on a loaded host: the signal fell between the FMUs' instantiation and the first logged step,
and the verdict raised KeyError on the empty summary."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from uavform.comms.network import CommsNetwork


def test_a_run_interrupted_before_its_first_logged_step_is_kept(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                cli) -> None:
    def interrupted(*args, **kwargs):  # the first state published: Ctrl-C arrives
        raise KeyboardInterrupt

    monkeypatch.setattr(CommsNetwork, "publish_uav_state", interrupted)
    code, out, err = cli("run", "--set", "run.duration=1", "--set", 'synthesis.gains="paper"', "--no-figures",
                         "--quiet", "--out", str(tmp_path))
    assert code == 130, err
    assert "Traceback" not in err and "interrupted (interrupted at t = 0.00 s; no step was logged)" in out, out
    (run,) = [p for p in tmp_path.iterdir() if not p.name.startswith(".")]
    meta = json.loads((run / "run.json").read_text())
    assert meta["status"] == "interrupted" and meta["verdict"]["category"] == "interrupted"
    assert meta["files_missing"] == []
    summary = pd.read_csv(run / "summary.csv")
    assert summary.empty and "max_position_error_window" in summary.columns
    assert pd.read_csv(run / "trajectories.csv").empty
