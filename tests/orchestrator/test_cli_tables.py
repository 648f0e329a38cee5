"""``--format text|csv|md|latex`` (issue 22): the one renderer of the commands' tables
(orchestrator/cli/tables.py) parsed back, and the tables of ``uavform run``, ``analyze``, ``compare``
and ``runs`` on real runs (the ``short_run`` fixture; one 1-s flight for ``run``)."""

from __future__ import annotations

import io
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uavform.orchestrator.cli.tables import Estimate, Spread, format_cell, latex_escape, render_table

#: Every character LaTeX treats specially in text, and a cell holding all of them.
SPECIAL = "& % $ # _ { } ~ ^ \\ < >"
HOSTILE = f"a|b {SPECIAL} =1+1"


def md_rows(text: str) -> tuple[list[str], list[str], list[list[str]]]:
    """(header, alignment row, body rows) of a Markdown pipe table, cells unescaped."""
    lines = text.rstrip("\n").split("\n")

    def cells(line: str) -> list[str]:
        assert line.startswith("| ") and line.endswith(" |"), line
        return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line[1:-1])]

    return cells(lines[0]), cells(lines[1]), [cells(line) for line in lines[2:]]


_UNESCAPE = {r"\textasciitilde{}": "~", r"\textasciicircum{}": "^", r"\textbackslash{}": "\\",
             r"\textless{}": "<", r"\textgreater{}": ">", **{f"\\{c}": c for c in "&%$#_{}"}}


def latex_rows(text: str) -> tuple[str, list[str], list[list[str]]]:
    """(column spec, header, body rows) of a booktabs tabular; cells as written (escaped)."""
    lines = text.rstrip("\n").split("\n")
    assert lines[0] == "% \\usepackage{booktabs}" and lines[-2:] == ["\\bottomrule", "\\end{tabular}"], text
    spec = re.fullmatch(r"\\begin\{tabular\}\{([lr]*)\}", lines[1]).group(1)
    assert lines[2] == "\\toprule" and lines[4] == "\\midrule"

    def cells(line: str) -> list[str]:
        assert line.endswith(" \\\\"), line
        return [c.strip() for c in re.split(r"(?<!\\)&", line[:-3])]

    return spec, cells(lines[3]), [cells(line) for line in lines[5:-2]]


def unescape(cell: str) -> str:
    return re.sub("|".join(re.escape(k) for k in sorted(_UNESCAPE, key=len, reverse=True)),
                  lambda m: _UNESCAPE[m.group(0)], cell)


def no_bare_special(cell: str) -> bool:
    """No LaTeX special character is left unescaped (the math we write, $\\pm$ and
    $\\infty$, aside)."""
    bare = re.sub(r"\$-?\\(pm|infty)\$", "", cell)
    bare = re.sub("|".join(re.escape(k) for k in _UNESCAPE), "", bare)
    return not re.search(r"[&%$#_{}~^\\]", bare)


@pytest.fixture
def table() -> pd.DataFrame:
    return pd.DataFrame({
        "name_x": ["plain", HOSTILE, "line\nend"],
        "count": [1, 20, 300],
        "value": [0.123456, math.inf, math.nan],
        "cell": [Spread(1.0, 0.5, 2.0), Spread(31.0, 30.0, math.inf), Spread(2.0, 2.0, 2.0)],
        "mean": [Estimate(0.123456, 0.00346, 4), Estimate(12.0, math.nan, 1), Estimate(math.inf, math.nan, 0)],
        "flag": [True, False, np.True_],
    })


def test_cells() -> None:
    assert format_cell(0.123456) == "0.1235" and format_cell(2.0) == "2" and format_cell(np.int64(7)) == "7"
    assert (format_cell(math.inf), format_cell(-math.inf), format_cell(math.nan)) == ("inf", "-inf", "nan")
    assert (format_cell(math.inf, "latex"), format_cell(math.nan, "latex")) == ("$\\infty$", "--")
    assert format_cell(Spread(1.0, 0.5, 2.0)) == "1 [0.5, 2]" and format_cell(Spread(3.0, 3.0, 3.0)) == "3"
    # mean +- half-width: the half-width to 2 significant digits, the mean to the same place
    assert format_cell(Estimate(0.123456, 0.00346, 4)) == "0.1235 +- 0.0035 (4)"
    assert format_cell(Estimate(0.123456, 0.00346, 4), "md") == "0.1235 \u00b1 0.0035 (4)"
    assert format_cell(Estimate(31.24, 4.6, 3), "latex") == "31.2 $\\pm$ 4.6 (3)"
    assert format_cell(Estimate(2.5, 0.0, 3)) == "2.5 +- 0 (3)" and format_cell(Estimate(12.0, math.nan, 1)) == "12 (1)"
    assert format_cell(Estimate(12345.6, 345.0, 9)) == "12346 +- 345 (9)"
    assert format_cell(Estimate(2.6e-5, 1.1e-7, 5)) == "2.6e-05 +- 1.1e-07 (5)"
    assert format_cell(Estimate(math.inf, math.nan, 0)) == "inf" and format_cell(Estimate(math.nan, math.nan, 0)) == "nan"
    assert latex_escape(SPECIAL) == ("\\& \\% \\$ \\# \\_ \\{ \\} \\textasciitilde{} \\textasciicircum{} "
                                     "\\textbackslash{} \\textless{} \\textgreater{}")


def test_markdown_parses_back(table) -> None:
    header, align, rows = md_rows(render_table(table, "md"))
    assert header == list(table.columns) and len(rows) == len(table)
    assert align == ["---", "---:", "---:", "---:", "---:", "---"]  # numbers right, text and flags left
    assert [r[0] for r in rows] == ["plain", HOSTILE, "line end"]  # the pipe escaped, the line end a space
    assert rows[1][2:5] == ["inf", "31 [30, inf]", "12 (1)"] and rows[2][2] == "nan"
    assert rows[0][4] == "0.1235 \u00b1 0.0035 (4)" and rows[2][4] == "inf" and rows[2][5] == "True"


def test_latex_escapes_and_parses_back(table) -> None:
    spec, header, rows = latex_rows(render_table(table, "latex"))
    assert spec == "lrrrrl" and len(rows) == len(table)
    assert header == ["name\\_x", "count", "value", "cell", "mean", "flag"]
    assert all(no_bare_special(c) for row in [header, *rows] for c in row), rows
    assert unescape(rows[1][0]) == HOSTILE and rows[2][0] == "line end"
    assert rows[1][2:5] == ["$\\infty$", "31 [30, $\\infty$]", "12 (1)"] and rows[2][2] == "--"
    assert rows[0][4] == "0.1235 $\\pm$ 0.0035 (4)"


def test_an_index_is_the_first_column_and_an_empty_table_has_a_header() -> None:
    frame = pd.DataFrame({"a": [1.5], "b": ["x"]}, index=pd.Index(["r_1"], name="run"))
    header, _, rows = md_rows(render_table(frame, "md", index=True))
    assert header == ["run", "a", "b"] and rows == [["r_1", "1.5", "x"]]
    _, header, rows = latex_rows(render_table(frame, "latex", index=True))
    assert header == ["run", "a", "b"] and rows == [["r\\_1", "1.5", "x"]]
    assert md_rows(render_table(frame.iloc[:0], "md"))[2] == []
    assert latex_rows(render_table(frame.iloc[:0], "latex"))[2] == []
    with pytest.raises(ValueError, match="table format must be text, md or latex, got 'csv'"):
        render_table(frame, "csv")


# ------------------------------------------------------------------------------ the commands

@pytest.fixture
def results(short_run, tmp_path) -> Path:
    """An output root holding two copies of the short run, one named like a formula."""
    root = tmp_path / "results"
    shutil.copytree(short_run.path, root / short_run.path.name)
    shutil.copytree(short_run.path, root / "=1+1")
    return root


@pytest.mark.slow
def test_analyze_a_run_in_every_format(cli, results, short_run) -> None:
    run = str(results / short_run.path.name)
    uavs = len(short_run.summary)
    code, md, err = cli("analyze", run, "--no-plots", "--format", "md")
    assert code == 0, err
    header, _, rows = md_rows(md)
    assert len(rows) == uavs and header[:6] == ["uav", "converged", "final_m", "rms_m", "max_W_m", "settle_s"]
    assert [r[0] for r in rows] == [str(u) for u in short_run.summary["uav"]]
    summary = pd.read_csv(results / short_run.path.name / "summary.csv")
    assert [float(r[5]) for r in rows] == pytest.approx(summary["settling_time"].tolist(), rel=1e-3)
    code, tex, err = cli("analyze", run, "--no-plots", "--format", "latex")
    assert code == 0, err
    _, header, rows = latex_rows(tex)
    assert len(rows) == uavs and header[2] == "final\\_m"
    code, csv, err = cli("analyze", run, "--no-plots", "--format", "csv")
    assert code == 0, err
    assert csv == cli("analyze", run, "--no-plots", "--csv")[1] == (results / short_run.path.name / "summary.csv").read_text()


@pytest.mark.slow
def test_compare_and_runs_in_every_format(cli, results, short_run) -> None:
    runs = [str(p) for p in sorted(results.iterdir())]
    code, md, err = cli("compare", *runs, "--no-plots", "--format", "md")
    assert code == 0, err
    header, _, rows = md_rows(md)
    assert header == ["", *runs] and "max_settling_time" in [r[0] for r in rows]
    code, tex, err = cli("compare", *runs, "--no-plots", "--format", "latex")
    assert code == 0, err
    assert len(latex_rows(tex)[2]) == len(rows)
    code, csv, err = cli("compare", *runs, "--no-plots", "--format", "csv")
    assert code == 0 and csv == cli("compare", *runs, "--no-plots", "--csv")[1], err
    assert pd.read_csv(io.StringIO(csv))["run"].tolist() == runs
    code, md, err = cli("runs", str(results), "--format", "md")
    assert code == 0, err
    header, _, rows = md_rows(md)
    assert header == ["name", "kind", "date", "scenario", "overrides", "status", "verdict"]
    assert sorted(r[0] for r in rows) == ["=1+1", short_run.path.name]  # Markdown is no spreadsheet
    code, csv, err = cli("runs", str(results), "--format", "csv")
    assert code == 0 and csv == cli("runs", str(results), "--csv")[1], err
    names = pd.read_csv(io.StringIO(csv))["name"].tolist()
    assert sorted(names) == ["'=1+1", short_run.path.name]  # csv_text: no cell read as a formula
    code, tex, err = cli("runs", str(results), "--format", "latex")
    assert code == 0 and len(latex_rows(tex)[2]) == 2, err


@pytest.mark.slow
def test_run_prints_its_table_alone_on_stdout(cli, tmp_path) -> None:
    code, out, err = cli("run", "--set", "run.duration=1", "--set", 'synthesis.gains="paper"', "--no-figures",
                         "--out", str(tmp_path), "--format", "md")
    assert code == 6, err  # 1 s: not settled
    header, _, rows = md_rows(out)
    assert len(rows) == 6 and header[5] == "settle_s"
    assert {r[5] for r in rows} == {"inf"}  # 1 s from the spread starts: no UAV settles into 5 cm
    assert "completed, not settled (" in err.strip().splitlines()[-1]  # the line on stderr
    (run,) = tmp_path.iterdir()
    code, out, err = cli("analyze", str(run), "--no-plots", "--format", "md")
    assert code == 0 and md_rows(out)[2] == rows, err  # the same table as analyze prints
