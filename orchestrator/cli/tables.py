"""How the commands print: titled key/value tables, gain matrices, table cells and the per-UAV
summary of a run (``uavform run`` and ``analyze``)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd

__all__ = ["MAX_CELL", "SUMMARY_COLUMNS", "cell", "frequency", "matrix_rows", "print_run_table", "print_table",
           "spread"]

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


def cell(value: Any) -> str:
    """A table cell: whole floats (counts) as integers, other floats to 4 significant digits,
    long text cut to :data:`MAX_CELL`."""
    if isinstance(value, float):
        text = f"{value:.0f}" if value.is_integer() and abs(value) < 1e15 else f"{value:.4g}"
    else:
        text = str(value)
    return text if len(text) <= MAX_CELL else text[:MAX_CELL - 3] + "..."


def spread(median: float, low: float, high: float) -> str:
    """``median [min, max]`` (just the median when they are all one value)."""
    if low == high or math.isnan(median):
        return f"{median:.3g}"
    return f"{median:.3g} [{low:.3g}, {high:.3g}]"


def print_run_table(summary: pd.DataFrame, verdict: dict[str, Any]) -> None:
    """The per-UAV table with short headers (:data:`SUMMARY_COLUMNS`), after a line with the
    verdict's criterion (``verdict``: run.json's)."""
    print(f"W = the last {verdict['window']:g} s; converged: max_W_m < {verdict['tolerance']:g} m and u_std_W < "
          f"{verdict['oscillation_tolerance']:g} m/s^2 (columns: docs/results.md)")
    table = summary[[c for c in SUMMARY_COLUMNS if c in summary]].rename(columns=SUMMARY_COLUMNS)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
