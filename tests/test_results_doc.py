"""docs/results.md documents every column of trajectories.csv, leaders.csv and summary.csv and
every field of run.json (and of its verdict)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from uavform.orchestrator.columns import LOG_COLUMNS

DOC = Path(__file__).resolve().parents[1] / "docs" / "results.md"


def test_every_column_and_field_is_documented(short_run) -> None:
    text = DOC.read_text()
    summary = pd.read_csv(short_run.path / "summary.csv")
    leaders = pd.read_csv(short_run.path / "leaders.csv")
    meta = json.loads((short_run.path / "run.json").read_text())
    names = [*LOG_COLUMNS, *summary.columns, *leaders.columns, *meta, *meta["verdict"]]
    missing = [c for c in names if f"`{c}`" not in text]
    assert not missing, f"missing from docs/results.md: {missing}"
