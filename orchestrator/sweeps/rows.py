"""One row of a sweep's ``summary.csv``: a run's per-UAV summary reduced to its worst case; and
the columns of its ``timings.csv``.

The sweep engine writes these rows and the analysis reads them, so the columns live here only
(documented in docs/sweeps.md), described (type, unit, definition) for ``datapackage.json`` by
:func:`summary_table` and :data:`TIMINGS`. Metrics are the worst over the run's UAVs (largest
error, smallest separation); message counts are sums over the UAVs. A run that failed before
or during its flight has no summary: its metrics are NaN and ``converged`` is False.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from uavform.orchestrator.runs.fields import NO_UNIT, SUMMARY, ColumnSpec, CsvTable
from uavform.orchestrator.runs.fields import column as described  # not `column`: a loop name below
from uavform.orchestrator.runs.verdict import CATEGORIES, category_of

__all__ = ["METRICS", "METRIC_LABELS", "RUN_COLUMNS", "STATUSES", "TIMINGS", "TIMING_COLUMNS", "VERDICTS",
           "VERDICT_COLUMNS", "failed_row", "summary_table", "sweep_columns", "sweep_columns_before_categories",
           "sweep_row"]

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
    "max_settling_time": ("settling_time", "max"),                             # s, inf: never settled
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

#: The verdict's category (:data:`uavform.orchestrator.runs.verdict.CATEGORIES`, ``failed`` for
#: a run that raised) and, for a steady offset, the worst UAV's predicted offset and the
#: largest residual (m, from run.json's verdict; empty otherwise). Written after the columns of
#: sweeps made before the categories, which are still read (:func:`sweep_columns_before_categories`).
VERDICT_COLUMNS = ("verdict", "predicted_offset", "offset_residual")
#: What the ``verdict`` column holds: a category, ``failed`` (the run raised), or ``not
#: converged`` (a run judged before the categories).
VERDICTS = (*CATEGORIES, "failed", "not converged")

#: Each metric column (:data:`METRICS`, and ``limit_cycle_hz``) in words, as the figures label
#: their axes; the units are the columns' own (:func:`summary_table`, from runs/fields.py).
METRIC_WORDS: dict[str, str] = {
    "max_final_position_error": "final position error, worst UAV",
    "max_rms_position_error": "RMS position error, worst UAV",
    "max_rms_position_error_window": "RMS position error over the verdict window, worst UAV",
    "max_position_error_window": "max position error over the verdict window, worst UAV",
    "max_command_std_window": "command std. dev. over the verdict window (oscillation), worst UAV",
    "max_settling_time": "settling time, slowest UAV",
    "max_force_saturation_fraction": "fraction of steps at a propeller force limit, worst UAV",
    "max_force_saturation_fraction_after_5s": "fraction of steps at a propeller force limit after 5 s, worst UAV",
    "max_tilt_saturation_fraction": "fraction of steps at the tilt limit, worst UAV",
    "max_tilt_saturation_fraction_after_5s": "fraction of steps at the tilt limit after 5 s, worst UAV",
    "min_separation": "minimum separation between UAVs",
    "messages_sent": "messages sent, all UAVs",
    "messages_delivered": "messages delivered, all UAVs",
    "messages_dropped": "messages dropped, all UAVs",
    "messages_rejected": "messages rejected, all UAVs",
    "messages_lost_by_os": "messages lost by the OS, all UAVs",
    "max_steady_offset_window": "steady offset over the verdict window, worst UAV",
    "max_position_error_disturbed": "max position error while disturbed, worst UAV",
    "max_rms_position_error_disturbed": "RMS position error while disturbed, worst UAV",
    "max_rms_omega_disturbed": "RMS disturbance Omega, worst UAV",
    _LIMIT_CYCLE: "limit-cycle frequency",
}


def sweep_columns(swept_keys: Sequence[str]) -> list[str]:
    """The columns of ``summary.csv`` for these swept keys (dotted scenario keys), in order."""
    return [*sweep_columns_before_categories(swept_keys), *VERDICT_COLUMNS]


def sweep_columns_before_categories(swept_keys: Sequence[str]) -> list[str]:
    """The columns of a ``summary.csv`` written before :data:`VERDICT_COLUMNS` were added."""
    return ["run", *swept_keys, "seed", *RUN_COLUMNS, *METRICS, _LIMIT_CYCLE]


#: How each reduction of :data:`METRICS` reads in a column's definition.
_REDUCED = {"max": "The largest over the run's UAVs (empty when one UAV's is empty, e.g. never settled)",
            "min": "The smallest over the run's UAVs", "sum": "The sum over the run's UAVs",
            "nanmax": "The largest over the UAVs a disturbance reaches (empty when it reaches none)"}
_HOME = "uavform.orchestrator.sweeps.rows"


def _metric(name: str, source: str, how: str) -> ColumnSpec:
    """The description of metric ``name``: the type and unit of the run's ``source`` column."""
    spec = SUMMARY.spec(source)
    return ColumnSpec((name,), spec.type, spec.unit,
                      f"{_REDUCED[how]} of `{source}` in the run's summary.csv: {spec.description} "
                      "Empty for a failed run.")


def summary_table(swept: Sequence[ColumnSpec]) -> CsvTable:
    """``summary.csv`` of a sweep described, its swept keys' columns described by ``swept`` (in
    order; :func:`uavform.orchestrator.sweeps.datapackage.swept_column`)."""
    return CsvTable("summary.csv", "One row per run of the sweep, in run order: its swept values, seed, status, "
                    "verdict and metrics reduced over its UAVs (the worst case; message counts summed).", (
        described("run", "integer", NO_UNIT, "The run's number: its directory is `runs/<run:05d>`."),
        *swept,
        described("seed", "integer", NO_UNIT, "The run's random seed."),
        described("status", "string", NO_UNIT,
               "How the run ended: the flight's status, or `failed` when the run raised (a synthesis that failed, "
               "an FMU that refused; `reason` holds its message).", enum=STATUSES),
        described("converged", "boolean", NO_UNIT, "The run's verdict (`verdict.converged` of its run.json); `False` "
               "for a failed run."),
        described("reason", "string", NO_UNIT, "Why the run is not converged, one line (empty when it is); a failed "
               "run's message."),
        *(_metric(name, source, how) for name, (source, how) in METRICS.items()),
        described(_LIMIT_CYCLE, "number", "Hz", "The frequency of the limit cycle of the run's verdict "
               "(`verdict.limit_cycle_hz` of its run.json); empty when there is none."),
        described("verdict", "string", NO_UNIT, "What the run did: its verdict's category (`verdict.category` of its "
                  "run.json, docs/results.md \"Status and verdict\"), `failed` for a run that raised, `not converged` "
                  "for a run judged before the categories.", enum=VERDICTS),
        described("predicted_offset", "number", "m", "For a steady offset: the worst UAV's predicted steady error "
                  "(`verdict.predicted_offset`); empty otherwise."),
        described("offset_residual", "number", "m", "For a steady offset: the largest |mean error - predicted| over "
                  "the UAVs (`verdict.offset_residual`); empty otherwise."),
    ), primary_key=("run",), home=_HOME)


def _axis_unit(unit: str) -> str:
    """A column's unit as a figure's axis shows it: none for a fraction or a count."""
    return "" if unit in ("1", "count", NO_UNIT) else unit


#: Each metric column in words and its unit ("" for a fraction or a count), as the figures
#: label their axes.
METRIC_LABELS: dict[str, tuple[str, str]] = {
    name: (words, "Hz" if name == _LIMIT_CYCLE else _axis_unit(SUMMARY.spec(METRICS[name][0]).unit))
    for name, words in METRIC_WORDS.items()}


#: ``timings.csv`` described: one row per run, its wall times (not reproducible: not in summary.csv).
TIMINGS = CsvTable("timings.csv", "Wall times of every run of the sweep: one row per run, in run order.", (
    described("run", "integer", NO_UNIT, "The run's number, as in summary.csv."),
    described("wall_seconds", "number", "s", "Wall time of the whole run in its worker (empty if not recorded)."),
    described("flight_wall_seconds", "number", "s", "Wall time of the flight alone (`flight_wall_seconds` of its "
           "run.json; empty for a failed run)."),
    described("worker", "string", NO_UNIT, "Who flew it: the worker's process id, or the Dask worker's name."),
), primary_key=("run",), home=_HOME)

#: The columns of ``timings.csv``, in order.
TIMING_COLUMNS: tuple[str, ...] = tuple(name for spec in TIMINGS.columns for name in spec.names)


def _numbers(values: list[Any]) -> np.ndarray:
    """A column's cells as floats; a cell that is no number is NaN (as ``pd.to_numeric(...,
    errors="coerce")``, which only such a column is given to: it costs ten times more)."""
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        return pd.to_numeric(pd.Series(values), errors="coerce").to_numpy(dtype=float)


def _reduce(values: np.ndarray, how: str) -> float:
    """Worst case over the UAVs (a settling time of inf, never settled, makes the max inf); a
    NaN (no value) makes it NaN, but ``nanmax`` leaves NaN (not applicable to that UAV) out; a
    sum leaves NaN out."""
    missing = np.isnan(values)
    if how == "sum":
        return float(values[~missing].sum())
    if how == "nanmax":
        return float(values[~missing].max()) if not missing.all() else math.nan
    if missing.any() or not len(values):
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
    columns = summary.to_dict("list")  # per-UAV cells, read once (a Series per metric costs more than the run's read)
    for column, (source, how) in METRICS.items():
        row[column] = _reduce(_numbers(columns[source]), how) if source in columns else math.nan
    cycle = verdict.get(_LIMIT_CYCLE)
    row[_LIMIT_CYCLE] = math.nan if cycle is None else float(cycle)
    row["verdict"] = category_of(verdict) if verdict else meta["status"]
    for column in VERDICT_COLUMNS[1:]:
        value = verdict.get(column)
        row[column] = math.nan if value is None else float(value)
    return row


def failed_row(run: int, overrides: Mapping[str, Any], seed: int, message: str) -> dict[str, Any]:
    """The row of a run that raised instead of flying to an end (status ``failed``)."""
    first_line = (message.strip().splitlines() or ["failed"])[0]
    return {"run": run, **overrides, "seed": seed, "status": "failed", "converged": False,
            "reason": first_line, **{c: math.nan for c in METRICS}, _LIMIT_CYCLE: math.nan,
            "verdict": "failed", **{c: math.nan for c in VERDICT_COLUMNS[1:]}}
