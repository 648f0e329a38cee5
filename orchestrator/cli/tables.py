"""How the commands print: titled key/value tables, gain matrices, and every table of ``uavform
run``, ``analyze``, ``compare`` and ``runs`` in the formats of ``--format`` (:data:`TABLE_FORMATS`):
the one home of their cells (numbers, ``median [min, max]``, ``mean +- half-width (n)``) and of
their text, Markdown and LaTeX rendering (docs/analysis.md, "Table formats")."""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd

__all__ = ["MAX_CELL", "SUMMARY_COLUMNS", "TABLE_FORMATS", "Estimate", "Spread", "cell", "format_cell", "frequency",
           "latex_escape", "matrix_rows", "print_run_table", "print_table", "render_table", "run_table", "spread",
           "write_table"]

#: What ``--format`` prints: ``text`` for reading (short headers, 4 significant digits, long cells
#: cut), ``csv`` the full table (every column under its full name, as the result files:
#: :func:`~uavform.orchestrator.runs.csv_files.csv_text`), ``md`` the text table as a Markdown
#: pipe table, ``latex`` as a booktabs tabular.
TABLE_FORMATS = ("text", "csv", "md", "latex")

#: Columns of summary.csv that ``uavform run`` prints, and their short headers (docs/results.md).
SUMMARY_COLUMNS = {
    "uav": "uav", "converged": "converged", "final_position_error": "final_m", "rms_position_error": "rms_m",
    "max_position_error_window": "max_W_m", "settling_time": "settle_s", "command_std_window": "u_std_W",
    "force_saturation_fraction": "f_sat", "force_saturation_fraction_after_5s": "f_sat_5s",
    "tilt_saturation_fraction": "tilt_sat", "tilt_saturation_fraction_after_5s": "tilt_sat_5s",
    "min_separation": "min_sep_m", "max_force": "max_f_N", "max_abs_torque": "max_tau_Nm",
    "messages_delivered": "delivered", "messages_dropped": "dropped", "messages_rejected": "rejected",
}
#: Longest cell ``uavform runs`` and ``compare`` print (``--csv`` prints them whole).
MAX_CELL = 60


def print_table(title: str, rows: list[tuple[str, str]]) -> None:
    """``title``, then one indented ``key  value`` line per row, the keys in one column."""
    width = max(len(k) for k, _ in rows)
    print(title)
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")


def matrix_rows(K: np.ndarray) -> list[str]:
    """The rows of a gain matrix, ``[ v  v ... ]`` with 4 decimals (solver round-off as 0)."""
    import numpy as np

    K = np.where(np.abs(K) < 5e-5, 0.0, K)  # print solver round-off as 0, not -0.0000
    return ["[" + "  ".join(f"{v:9.4f}" for v in row) + " ]" for row in K]


def frequency(omega: float | None) -> str:
    """A frequency in rad/s, ``0 rad/s (DC)`` for none or (almost) zero."""
    if omega is None or omega < 1e-6:
        return "0 rad/s (DC)"
    return f"{omega:.4g} rad/s"


@dataclass(frozen=True)
class Spread:
    """A cell ``median [min, max]`` (just the median when they are one value)."""

    median: float
    low: float
    high: float


@dataclass(frozen=True)
class Estimate:
    """A cell ``mean +- half-width (n)``: a mean, the half-width of its interval (NaN when there
    is none, n = 1) and the count it is over (n = 0: just the mean, NaN or inf)."""

    mean: float
    half_width: float
    n: int


#: The plus-minus sign of an :class:`Estimate` cell, per format (text stays ASCII).
_PLUS_MINUS = {"text": "+-", "md": "\u00b1", "latex": "$\\pm$"}


#: LaTeX's special characters in text, and what prints them.
_LATEX_SPECIAL = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{", "}": r"\}",
                  "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "\\": r"\textbackslash{}",
                  "<": r"\textless{}", ">": r"\textgreater{}", "\n": " ", "\r": " "}


def latex_escape(text: str) -> str:
    """``text`` as LaTeX prints it: ``& % $ # _ { } ~ ^ \\ < >`` escaped, line ends as spaces."""
    return "".join(_LATEX_SPECIAL.get(c, c) for c in text)


def _number(value: float, fmt: str, digits: int = 4) -> str:
    """A float: whole ones (counts) as integers, others to ``digits`` significant digits; inf
    (a UAV that never settled) ``inf``, in LaTeX ``$\\infty$``; NaN (no value) ``nan``, in
    LaTeX ``--``."""
    if math.isnan(value):
        return "--" if fmt == "latex" else "nan"
    if math.isinf(value):
        sign = "-" if value < 0 else ""
        return f"${sign}\\infty$" if fmt == "latex" else f"{sign}inf"
    if value.is_integer() and abs(value) < 1e15:
        return f"{value:.0f}"
    return f"{value:.{digits}g}"


def _plus_minus(mean: float, half: float, fmt: str) -> str:
    """``mean +- half``: the half-width to two significant digits and the mean to the same
    decimal place (just the mean when there is no half-width)."""
    if not (math.isfinite(mean) and math.isfinite(half)):
        return _number(mean, fmt)
    sign = _PLUS_MINUS[fmt]
    if half == 0:
        return f"{_number(mean, fmt)} {sign} 0"
    decimals = max(0, 1 - math.floor(math.log10(half)))
    if decimals > 6 or abs(mean) >= 1e7:
        return f"{mean:.4g} {sign} {half:.2g}"
    return f"{mean:.{decimals}f} {sign} {half:.{decimals}f}"


def format_cell(value: Any, fmt: str = "text") -> str:
    """A table cell in format ``fmt`` (``text``, ``md``, ``latex``): numbers by :func:`_number`,
    :class:`Spread` and :class:`Estimate` cells, text as it is (escaped for LaTeX, ``|`` for
    Markdown), never cut."""
    import numpy as np

    if isinstance(value, Spread):
        median = _number(float(value.median), fmt, 3)
        if value.low == value.high or math.isnan(value.median):
            return median
        return f"{median} [{_number(float(value.low), fmt, 3)}, {_number(float(value.high), fmt, 3)}]"
    if isinstance(value, Estimate):
        if value.n == 0:  # no value (nan), or inf: every run never settled
            return _number(float(value.mean), fmt)
        return f"{_plus_minus(float(value.mean), float(value.half_width), fmt)} ({value.n})"
    if isinstance(value, (bool, np.bool_)):
        text = str(bool(value))
    elif isinstance(value, (float, np.floating)):
        text = _number(float(value), fmt)
    else:
        text = str(value)
        if fmt == "latex":
            return latex_escape(text)
        if fmt == "md":
            return text.replace("|", "\\|").replace("\r", " ").replace("\n", " ")
    return text


def cell(value: Any) -> str:
    """A text table cell (:func:`format_cell`), long text cut to :data:`MAX_CELL`."""
    text = format_cell(value)
    return text if len(text) <= MAX_CELL else text[:MAX_CELL - 3] + "..."


def spread(median: float, low: float, high: float) -> str:
    """``median [min, max]`` (just the median when they are all one value)."""
    return format_cell(Spread(median, low, high))


def _is_number(value: Any) -> bool:
    import numpy as np

    return isinstance(value, (Spread, Estimate, int, float, np.integer, np.floating)) \
        and not isinstance(value, (bool, np.bool_))


def render_table(table: pd.DataFrame, fmt: str, *, index: bool = False) -> str:
    """``table`` (cells: values, :class:`Spread`, :class:`Estimate`) as ``text`` (pandas'
    aligned columns, :func:`cell`), ``md`` (a pipe table) or ``latex`` (a booktabs tabular:
    ``\\usepackage{booktabs}``); with ``index``, its index is the first column. Markdown and
    LaTeX are written here, not by pandas' ``to_markdown`` / ``Styler.to_latex``: those need
    ``tabulate`` and ``jinja2``, which uavform does not depend on, and LaTeX cells need their
    own escaping (``$\\pm$`` and ``$\\infty$`` are LaTeX, the text in them is not)."""
    if fmt == "text":
        return table.map(cell).to_string(index=index) + "\n"
    if fmt not in ("md", "latex"):
        raise ValueError(f"table format must be text, md or latex, got {fmt!r}")
    header = [str(c) for c in table.columns]
    rows = [[format_cell(v, fmt) for v in row] for row in table.itertuples(index=False, name=None)]
    right = [len(table) > 0 and all(_is_number(v) for v in table[c]) for c in table.columns]
    if index:
        header.insert(0, "" if table.index.name is None else str(table.index.name))
        for row, label in zip(rows, table.index, strict=True):
            row.insert(0, format_cell(label, fmt))
        right.insert(0, False)
    if fmt == "md":
        lines = ["| " + " | ".join(h.replace("|", "\\|") for h in header) + " |",
                 "| " + " | ".join("---:" if r else "---" for r in right) + " |"]
        lines += ["| " + " | ".join(row) + " |" for row in rows]
    else:
        lines = ["% \\usepackage{booktabs}", "\\begin{tabular}{" + "".join("r" if r else "l" for r in right) + "}",
                 "\\toprule", " & ".join(latex_escape(h) for h in header) + " \\\\", "\\midrule"]
        lines += [" & ".join(row) + " \\\\" for row in rows]
        lines += ["\\bottomrule", "\\end{tabular}"]
    return "\n".join(lines) + "\n"


def write_table(full: pd.DataFrame, readable: pd.DataFrame, fmt: str, *, index: bool = False) -> None:
    """Print a table in format ``fmt`` on stdout: ``csv`` the ``full`` table
    (:func:`~uavform.orchestrator.runs.csv_files.csv_text`: text cells never read as formulas),
    otherwise the ``readable`` one (:func:`render_table`)."""
    if fmt == "csv":
        from uavform.orchestrator.runs.csv_files import csv_text

        sys.stdout.write(csv_text(full, index=index))
    else:
        sys.stdout.write(render_table(readable, fmt, index=index))


def run_table(summary: pd.DataFrame) -> pd.DataFrame:
    """The per-UAV table of ``summary.csv`` with the short headers of :data:`SUMMARY_COLUMNS`."""
    return summary[[c for c in SUMMARY_COLUMNS if c in summary]].rename(columns=SUMMARY_COLUMNS)


def print_run_table(summary: pd.DataFrame, verdict: dict[str, Any] | None, fmt: str = "text") -> None:
    """The per-UAV table (:func:`run_table`); as text after a line with the verdict's criterion
    (``verdict``: run.json's; no line without one), as csv every column of ``summary``."""
    if fmt == "text" and verdict is not None:
        print(f"W = the last {verdict['window']:g} s; converged: max_W_m < {verdict['tolerance']:g} m and u_std_W < "
              f"{verdict['oscillation_tolerance']:g} m/s^2 (columns: docs/results.md)")
    write_table(summary, run_table(summary), fmt)
