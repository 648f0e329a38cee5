"""docs/results.md documents every column of trajectories.csv, leaders.csv, latencies.csv and summary.csv and
every field of run.json (and of its verdict)."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from tests import REPO
from uavform.orchestrator.cosim.columns import LOG_COLUMNS

DOC = REPO / "docs" / "results.md"


@pytest.mark.slow
def test_every_column_and_field_is_documented(short_run) -> None:
    text = DOC.read_text()
    summary = pd.read_csv(short_run.path / "summary.csv")
    leaders = pd.read_csv(short_run.path / "leaders.csv")
    latencies = pd.read_csv(short_run.path / "latencies.csv")
    meta = json.loads((short_run.path / "run.json").read_text())
    names = [*LOG_COLUMNS, *summary.columns, *leaders.columns, *latencies.columns, *meta, *meta["verdict"]]
    missing = [c for c in names if f"`{c}`" not in text]
    assert not missing, f"missing from docs/results.md: {missing}"


@pytest.mark.slow
def test_run_json_section_has_a_bullet_per_key(short_run) -> None:
    """Every top-level key of run.json is a bullet of the run.json section, and every nested key
    (gains, verdict, os_losses, preflight, git, versions) is named in that section."""
    text = DOC.read_text()
    section = text[text.index("## `run.json`"):]
    section = section[:section.index("\n## ", 1)]
    meta = json.loads((short_run.path / "run.json").read_text())
    missing = [k for k in meta if f"\n* `{k}`" not in section]
    nested = [f"{k}.{sub}" for k in ("gains", "verdict", "os_losses", "preflight", "git", "versions")
              if isinstance(meta.get(k), dict) for sub in meta[k] if f"`{sub}`" not in section]
    assert not missing and not nested, f"undocumented in docs/results.md's run.json section: {missing + nested}"
    assert meta["git"] is None or len(meta["git"]["commit"]) == 40  # a checkout here; None from a wheel


def _table_rows(text: str, header: str) -> list[tuple[str, str]]:
    """The (first cell, second cell) rows of the Markdown table under the line ``header``."""
    lines = text[text.index(header):].splitlines()[2:]
    rows = []
    for line in lines:
        if not line.startswith("| "):
            break
        first, second = (c.strip() for c in line.strip("|").split(" | ", 1))
        rows.append((first, second))
    return rows


def test_the_files_table_is_the_result_files_table() -> None:
    """docs/results.md's Files table lists RESULT_FILES, in order and in the same words, and its
    figures table every figure plot_run draws."""
    from uavform.orchestrator.runs.figures import figure_names
    from uavform.orchestrator.runs.files import RESULT_FILES

    text = DOC.read_text()
    assert _table_rows(text, "| File | Purpose |") == [(f"`{f.name}`", f.what) for f in RESULT_FILES]
    assert [name for name, _ in _table_rows(text, "| Figure | What it shows |")] == [f"`{n}`" for n in figure_names(3)]
