"""docs/results.md documents every column of trajectories.csv and summary.csv."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from orchestrator.master import LOG_COLUMNS
from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario

DOC = Path(__file__).resolve().parents[1] / "docs" / "results.md"


def test_every_column_is_documented(tmp_path: Path) -> None:
    text = DOC.read_text()
    outcome = run_scenario(load_scenario(None, {"run.duration": "1"}), tmp_path)
    summary = pd.read_csv(outcome.path / "summary.csv")
    columns = [*LOG_COLUMNS, *summary.columns]
    missing = [c for c in columns if f"`{c}`" not in text]
    assert not missing, f"columns missing from docs/results.md: {missing}"
