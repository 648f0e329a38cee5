"""A sweep flown for real in which runs fail (an infeasible synthesis) and diverge: each is a
row of summary.csv with its status and reason. (Split from test_sweep.py, whose shared sweeps it
does not use, so that pytest-xdist runs the two files side by side.)"""

from __future__ import annotations

import pandas as pd
import pytest

pytestmark = pytest.mark.slow  # every test here sweeps (real flights)


def test_a_failed_and_a_diverged_run_are_rows(tmp_path, cli) -> None:
    code, stdout, err = cli("sweep", "--grid", "synthesis.max_gamma=1e-6,1000", "--grid", "run.duration=1",
                            "--grid", "run.max_distance=2,1000",
                            "--quiet", "--no-plots", "--workers", "2", "--out", str(tmp_path))
    assert code == 1, err  # a run failed
    summary = pd.read_csv(tmp_path / "paper-sweep" / "summary.csv")
    assert summary["status"].tolist()[:2] == ["failed", "failed"]
    assert summary["reason"][0].startswith("synthesis failed: InfeasibleSynthesis")
    assert summary["max_rms_position_error"][:2].isna().all()
    assert summary["status"][2] == "diverged" and "planned position" in summary["reason"][2]
    assert summary["status"][3] == "completed"
    assert summary["verdict"].tolist() == ["failed", "failed", "diverged", "not settled"]
    assert "0 converged, 1 not settled, 1 diverged, 2 failed" in stdout
