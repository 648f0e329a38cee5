"""CSV formula injection (issue 21, item 8): a text cell that a spreadsheet would run (starting with
``=``, ``+``, ``-``, ``@``, tab or carriage return) is written with a single quote before it, in
every CSV ``uavform`` writes; numbers (negative ones too) are never touched (docs/results.md)."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pandas as pd
import pytest

from uavform.orchestrator.runs.csv_files import FLOAT_FORMAT, csv_text, safe_cell, safe_cells
from uavform.orchestrator.runs.directory import RunDirectory

HOSTILE = ["=HYPERLINK(\"http://x\",\"y\")", "@SUM(A1)", "+1+cmd|' /C calc'!A0", "-2+3", "\tq=1", "\r=1"]


@pytest.mark.parametrize("text", HOSTILE)
def test_a_formula_gets_a_quote(text: str) -> None:
    assert safe_cell(text) == "'" + text


@pytest.mark.parametrize("value", ["-1.5", "+2e-3", "-inf", "nan", "paper", "a=b", "", -1.5, -3, None, np.float64(-2)])
def test_numbers_and_plain_text_are_untouched(value: object) -> None:
    assert safe_cell(value) is value


def test_a_frame_without_formulas_is_the_same_frame_and_the_same_text() -> None:
    frame = pd.DataFrame({"uav": [1, 2], "x": [-1.25, 3.0], "name": ["uav1", "-0.5"]})
    assert safe_cells(frame) is frame
    assert csv_text(frame) == frame.to_csv(index=False, float_format=FLOAT_FORMAT, lineterminator="\n")


def test_text_cells_headers_and_index_labels_are_neutralised() -> None:
    frame = pd.DataFrame({"=bad": ["=1+1", "ok"], "x": [-1.0, 2.0]}, index=pd.Index(["-run", "run2"], name="run"))
    rows = list(csv.reader(io.StringIO(csv_text(frame, index=True))))
    assert rows == [["run", "'=bad", "x"], ["'-run", "'=1+1", "-1"], ["run2", "ok", "2"]]
    assert list(frame.columns) == ["=bad", "x"] and frame.iloc[0, 0] == "=1+1"  # the caller's frame is kept


def test_run_directory_csv_files_are_neutralised(tmp_path) -> None:
    run = RunDirectory(tmp_path, "r")
    path = run.write_csv("nodes.csv", pd.DataFrame({"node": ["@uav1", "uav2"], "received": [3, -4]}))
    assert path.read_text() == "node,received\n'@uav1,3\nuav2,-4\n"


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory) -> list[str]:
    from uavform.orchestrator.cli import main

    root = tmp_path_factory.mktemp("runs")
    for text in HOSTILE[:2]:
        assert main(["run", "--set", "run.duration=0.3", "--set", 'run.preflight="off"', "--set",
                     'synthesis.gains="paper"', "--set", f"description={json.dumps(text)}", "--quiet", "--no-figures",
                     "--out", str(root)]) == 6  # 0.3 s: not settled
    return sorted(str(p) for p in root.iterdir())


def test_compare_csv_neutralises_the_description(two_runs, cli) -> None:
    code, out, err = cli("compare", *two_runs, "--csv", "--no-plots")
    assert code == 0, err
    table = pd.read_csv(io.StringIO(out), dtype=str, keep_default_na=False)
    assert sorted(table["description"]) == sorted("'" + t for t in HOSTILE[:2])
    assert not any(cell.startswith(("=", "@", "+", "\t", "\r")) for cell in table.to_numpy().ravel())
    assert (table["max_rms_position_error"].astype(float) > 0).all()  # numbers stay numbers


def test_runs_csv_neutralises_text_cells(two_runs, cli, tmp_path) -> None:
    import shutil

    shutil.copytree(two_runs[0], tmp_path / "@evil")  # a run directory renamed by hand
    code, out, err = cli("runs", str(tmp_path), "--csv")
    assert code == 0, err
    table = pd.read_csv(io.StringIO(out), dtype=str, keep_default_na=False)
    assert list(table["name"]) == ["'@evil"]
    assert not any(cell.startswith(("=", "@", "+", "-", "\t", "\r")) for cell in table.to_numpy().ravel())
