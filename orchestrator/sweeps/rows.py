"""One row of a sweep's ``summary.csv``: a run's per-UAV summary reduced to its worst case.

The sweep engine writes these rows and the analysis reads them, so the columns live here only
(documented in docs/sweeps.md). Metrics are the worst over the run's UAVs (largest error,
smallest separation); message counts are sums over the UAVs. A run that failed before or
during its flight has no summary: its metrics are NaN and ``converged`` is False.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

__all__ = ["METRICS", "METRIC_LABELS", "RUN_COLUMNS", "STATUSES", "failed_row", "sweep_columns", "sweep_row"]

#: The run's status in a sweep: the flight's own status, or ``failed`` when the run raised.
STATUSES = ("completed", "diverged", "interrupted", "failed")

#: Columns before the swept keys and the seed... (``run``) and after them, in order.
RUN_COLUMNS = ("status", "converged", "reason")

#: Sweep column -> (per-UAV summary column, reduction over UAVs). Units as in docs/results.md.
METRICS: dict[str, tuple[str, str]] = {
    "max_final_position_error": ("final_position_error", "max"),               # m
    "max_rms_position_error": ("rms_position_error", "max"),                   # m
    "max_rms_position_error_window": ("rms_position_error_window", "max"),     # m
    "max_position_error_window": ("max_position_error_window", "max"),         # m
    "max_command_std_window": ("command_std_window", "max"),                   # m/s^2
    "max_settling_time": ("settling_time", "max"),                             # s, NaN: never settled
    "max_force_saturation_fraction": ("force_saturation_fraction", "max"),
    "max_force_saturation_fraction_after_5s": ("force_saturation_fraction_after_5s", "max"),
    "max_tilt_saturation_fraction": ("tilt_saturation_fraction", "max"),
    "max_tilt_saturation_fraction_after_5s": ("tilt_saturation_fraction_after_5s", "max"),
    "min_separation": ("min_separation", "min"),                               # m
    "messages_sent": ("messages_sent", "sum"),
    "messages_delivered": ("messages_delivered", "sum"),
    "messages_dropped": ("messages_dropped", "sum"),
    "messages_rejected": ("messages_rejected", "sum"),
    "messages_lost_by_os": ("messages_lost_by_os", "sum"),
    "max_steady_offset_window": ("steady_offset_window", "max"),               # m
    # NaN on a UAV no disturbance reaches: the worst of those it reaches (NaN if none)
    "max_position_error_disturbed": ("max_position_error_disturbed", "nanmax"),  # m
    "max_rms_position_error_disturbed": ("rms_position_error_disturbed", "nanmax"),  # m
    "max_rms_omega_disturbed": ("rms_omega_disturbed", "nanmax"),              # m/s^2
}
_LIMIT_CYCLE = "limit_cycle_hz"  # Hz, from run.json's verdict; empty when none

#: Each metric column (:data:`METRICS`, and ``limit_cycle_hz``) in words and its unit ("" for a
#: fraction or a count), as the figures label their axes (docs/results.md defines the columns).
METRIC_LABELS: dict[str, tuple[str, str]] = {
    "max_final_position_error": ("final position error, worst UAV", "m"),
    "max_rms_position_error": ("RMS position error, worst UAV", "m"),
    "max_rms_position_error_window": ("RMS position error over the verdict window, worst UAV", "m"),
    "max_position_error_window": ("max position error over the verdict window, worst UAV", "m"),
    "max_command_std_window": ("command std. dev. over the verdict window (oscillation), worst UAV", "m/s^2"),
    "max_settling_time": ("settling time, slowest UAV", "s"),
    "max_force_saturation_fraction": ("fraction of steps at a propeller force limit, worst UAV", ""),
    "max_force_saturation_fraction_after_5s": ("fraction of steps at a propeller force limit after 5 s, worst UAV", ""),
    "max_tilt_saturation_fraction": ("fraction of steps at the tilt limit, worst UAV", ""),
    "max_tilt_saturation_fraction_after_5s": ("fraction of steps at the tilt limit after 5 s, worst UAV", ""),
    "min_separation": ("minimum separation between UAVs", "m"),
    "messages_sent": ("messages sent, all UAVs", ""),
    "messages_delivered": ("messages delivered, all UAVs", ""),
    "messages_dropped": ("messages dropped, all UAVs", ""),
    "messages_rejected": ("messages rejected, all UAVs", ""),
    "messages_lost_by_os": ("messages lost by the OS, all UAVs", ""),
    "max_steady_offset_window": ("steady offset over the verdict window, worst UAV", "m"),
    "max_position_error_disturbed": ("max position error while disturbed, worst UAV", "m"),
    "max_rms_position_error_disturbed": ("RMS position error while disturbed, worst UAV", "m"),
    "max_rms_omega_disturbed": ("RMS disturbance Omega, worst UAV", "m/s^2"),
    _LIMIT_CYCLE: ("limit-cycle frequency", "Hz"),
}


def sweep_columns(swept_keys: Sequence[str]) -> list[str]:
    """The columns of ``summary.csv`` for these swept keys (dotted scenario keys), in order."""
    return ["run", *swept_keys, "seed", *RUN_COLUMNS, *METRICS, _LIMIT_CYCLE]


def _reduce(values: pd.Series, how: str) -> float:
    """Worst case over the UAVs; a settling time of NaN (never settled) makes the max NaN;
    ``nanmax`` leaves NaN (not applicable to that UAV) out."""
    values = pd.to_numeric(values, errors="coerce")
    if how == "sum":
        return float(values.sum())
    if how == "nanmax":
        return float(values.max()) if values.notna().any() else math.nan
    if values.isna().any():
        return math.nan
    return float(values.max() if how == "max" else values.min())


def sweep_row(run: int, overrides: Mapping[str, Any], seed: int, summary: pd.DataFrame,
              meta: Mapping[str, Any]) -> dict[str, Any]:
    """The row of run ``run`` (its swept ``overrides``: dotted key -> value, and ``seed``) from the
    run's per-UAV ``summary`` table (summary.csv) and its ``meta`` (run.json)."""
    verdict = meta.get("verdict") or {}
    row: dict[str, Any] = {"run": run, **overrides, "seed": seed, "status": meta["status"],
                           "converged": bool(verdict.get("converged", False)),
                           "reason": verdict.get("reason", meta.get("message", "")) or ""}
    for column, (source, how) in METRICS.items():
        row[column] = _reduce(summary[source], how) if source in summary else math.nan
    cycle = verdict.get(_LIMIT_CYCLE)
    row[_LIMIT_CYCLE] = math.nan if cycle is None else float(cycle)
    return row


def failed_row(run: int, overrides: Mapping[str, Any], seed: int, message: str) -> dict[str, Any]:
    """The row of a run that raised instead of flying to an end (status ``failed``)."""
    first_line = (message.strip().splitlines() or ["failed"])[0]
    return {"run": run, **overrides, "seed": seed, "status": "failed", "converged": False,
            "reason": first_line, **{c: math.nan for c in METRICS}, _LIMIT_CYCLE: math.nan}
