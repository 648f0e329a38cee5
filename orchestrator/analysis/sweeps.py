"""Sweep directories as pandas data (docs/analysis.md): the per-run table and its metrics per grid
point over the seeds (the sweep format: :mod:`uavform.orchestrator.sweeps.rows`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavform.orchestrator.analysis.reading import MAX_JSON_BYTES, MAX_TABLE_ROWS, as_text, read_json, read_table, typed
from uavform.orchestrator.analysis.runs import SWEEP_EXPECTED, directory_kind, load_run
from uavform.orchestrator.runs.statistics import NEVER_SETTLED
from uavform.orchestrator.sweeps.plan import SWEEP_JSON_BYTES_PER_RUN
from uavform.orchestrator.sweeps.rows import (
    METRICS,
    STATUSES,
    VERDICT_COLUMNS,
    VERDICTS,
    sweep_columns,
    sweep_columns_before_categories,
    sweep_row,
)
from uavform.orchestrator.sweeps.spec import MAX_RUNS

log = logging.getLogger(__name__)

def read_sweep_meta(path: Path) -> dict[str, Any]:
    """``sweep.json`` checked: axes (keys, value rows), seeds, runs and points agree."""
    where = path / "sweep.json"
    meta = read_json(where, MAX_JSON_BYTES + SWEEP_JSON_BYTES_PER_RUN * MAX_RUNS)  # as large as a sweep writes
    axes, seeds, runs, points = meta.get("axes"), meta.get("seeds"), meta.get("runs"), meta.get("points")
    if not isinstance(axes, list) or not all(
            isinstance(a, dict) and isinstance(a.get("keys"), list) and a["keys"]
            and all(isinstance(k, str) and k for k in a["keys"]) and isinstance(a.get("values"), list)
            and all(isinstance(row, list) and len(row) == len(a["keys"]) for row in a["values"]) for a in axes):
        raise ValueError(f"{where}: 'axes' must be a list of {{keys: [dotted keys], values: [[one value per key], "
                         f"...]}}")
    keys = [k for a in axes for k in a["keys"]]
    if len(set(keys)) != len(keys) or "seed" in keys or set(keys) & {"run", "status", "converged", "reason"}:
        raise ValueError(f"{where}: the swept keys must be distinct and not seed, run, status, converged or "
                         f"reason, got {keys}")
    if not isinstance(seeds, list) or not seeds or not all(isinstance(s, int) and not isinstance(s, bool)
                                                           for s in seeds):
        raise ValueError(f"{where}: 'seeds' must be a non-empty list of integers")
    if not isinstance(runs, int) or isinstance(runs, bool) or not 0 <= runs <= MAX_TABLE_ROWS:
        raise ValueError(f"{where}: 'runs' must be an integer from 0 to {MAX_TABLE_ROWS}, got {runs!r}")
    if not isinstance(points, list) or len(points) != runs or not all(
            isinstance(p, dict) and p.get("run") == i and isinstance(p.get("overrides"), dict)
            and isinstance(p.get("seed"), int) for i, p in enumerate(points)):
        raise ValueError(f"{where}: 'points' must list runs 0..{runs - 1} in order, each with overrides and a seed")
    return meta


def _sweep_rows_from_runs(path: Path, meta: Mapping[str, Any], swept: Sequence[str]) -> pd.DataFrame:
    """The sweep's rows rebuilt from the finished runs' directories (``runs/<run:05d>/``), for a
    sweep whose ``summary.csv`` is not (yet) written."""
    rows = []
    for point in meta["points"]:
        run_path = path / "runs" / f"{point['run']:05d}"
        if not (run_path / "run.json").exists():
            continue
        run = load_run(run_path)
        overrides = {k: point["overrides"].get(k) for k in swept}
        overrides = {k: v if isinstance(v, (int, float, str, bool)) else str(v) for k, v in overrides.items()}
        summary = run.summary if run.summary is not None else pd.DataFrame()
        rows.append(sweep_row(point["run"], overrides, point["seed"], summary, run.meta))
    frame = pd.DataFrame(rows, columns=sweep_columns(swept), dtype=object)
    return frame.apply(as_text)  # as the CSV's text, typed by the caller


def _with_categories(table: pd.DataFrame) -> pd.DataFrame:
    """A summary.csv of a sweep made before the verdict categories, with the columns
    :data:`~uavform.orchestrator.sweeps.rows.VERDICT_COLUMNS` as its run.json verdicts give them
    (``converged``, ``not converged`` or the status: those verdicts had no category), as text."""
    table = table.copy()
    converged = table["converged"].astype(str).str.strip().str.lower().eq("true")
    table["verdict"] = np.where(table["status"].eq("completed"),
                                np.where(converged, "converged", "not converged"), table["status"])
    for column in VERDICT_COLUMNS[1:]:
        table[column] = ""
    return table


def _key_column(values: pd.Series) -> pd.Series:
    """A swept key's column: numbers if every value is one, else the text."""
    text = as_text(values)
    numbers = pd.to_numeric(text, errors="coerce")
    if numbers.notna().all():
        return numbers
    return text


def load_sweep(path: str | Path) -> pd.DataFrame:
    """A sweep's ``summary.csv`` (one row per run, :mod:`uavform.orchestrator.sweeps.rows`),
    typed: ``run`` and ``seed`` int, ``converged`` bool, ``status`` and ``reason`` text, the
    metrics float (``max_settling_time`` inf when a UAV never settled, also in the files of
    earlier versions, which wrote NaN), each swept key numbers when all its values are. ``attrs``: ``swept`` (the
    swept keys), ``axes`` (sweep.json's), ``seeds``, ``runs`` (the sweep's count; the frame may
    have fewer rows while the sweep runs), ``label``, ``path``. Without ``summary.csv`` (a sweep
    still running or stopped) the rows are rebuilt from the finished runs in ``runs/``."""
    path = Path(path)
    if directory_kind(path) != "sweep":
        raise ValueError(f"{path}: a run directory, not a sweep directory (expected {SWEEP_EXPECTED})")
    meta = read_sweep_meta(path)
    swept = [k for a in meta["axes"] for k in a["keys"]]
    csv_path = path / "summary.csv"
    if csv_path.exists():
        table = read_table(csv_path)
        if list(table.columns) == sweep_columns_before_categories(swept):  # written before the categories
            table = _with_categories(table)
        if list(table.columns) != sweep_columns(swept):
            expected = sweep_columns(swept)
            first = next((i for i, (a, b) in enumerate(zip(table.columns, expected)) if a != b),
                         min(len(table.columns), len(expected)))
            raise ValueError(f"{csv_path}: column {first + 1} is "
                             f"{table.columns[first] if first < len(table.columns) else 'missing'!r}, expected "
                             f"{expected[first] if first < len(expected) else 'none'!r} (sweep.json's keys: "
                             f"{', '.join(swept) or 'none'})")
    else:
        log.info("%s: no summary.csv; rows rebuilt from the finished runs in runs/", path)
        table = _sweep_rows_from_runs(path, meta, swept)
        csv_path = path / "runs"
    frame = typed(table, csv_path, text=("status", "reason", "verdict", *swept), ints=("run", "seed"),
                  bools=("converged",))
    for key in swept:
        frame[key] = _key_column(frame[key])
    # Earlier versions wrote "never settled" as an empty max_settling_time: in a run whose summary
    # was read (its message counts, sums, are numbers; a failed run's are empty) it is inf.
    never = frame["messages_sent"].notna() & frame["max_settling_time"].isna()
    frame.loc[never, "max_settling_time"] = NEVER_SETTLED
    bad_status = ~frame["status"].isin(STATUSES)
    if bad_status.any():
        raise ValueError(f"{csv_path}: status {frame['status'][bad_status].iloc[0][:40]!r}, expected one of "
                         f"{', '.join(STATUSES)}")
    bad_verdict = ~frame["verdict"].isin(VERDICTS)
    if bad_verdict.any():
        raise ValueError(f"{csv_path}: verdict {frame['verdict'][bad_verdict].iloc[0][:40]!r}, expected one of "
                         f"{', '.join(VERDICTS)}")
    runs = frame["run"].to_numpy()
    if len(runs) and (runs.min() < 0 or runs.max() >= meta["runs"] or np.any(np.diff(runs) <= 0)):
        raise ValueError(f"{csv_path}: runs must be distinct, ascending and in 0..{meta['runs'] - 1}")
    seeds = np.array([meta["points"][r]["seed"] for r in runs], dtype=np.int64)
    if not np.array_equal(seeds, frame["seed"].to_numpy()):
        raise ValueError(f"{csv_path}: seeds differ from sweep.json's points")
    frame.attrs.update(swept=swept, axes=meta["axes"], seeds=list(meta["seeds"]), runs=meta["runs"],
                       label=str(meta.get("label", path.name)), path=str(path))
    if (path / PREDICTION_FILE).is_file():  # what the linear model predicts, drawn on the plots
        frame.attrs["prediction"] = read_json(path / PREDICTION_FILE)
    return frame


#: A sweep's prediction (``uavform margin`` of its base scenario, when a delay is swept):
#: ``{"margin_s": {label: s}, "lag_per_s": m/s}``, written by ``uavform sweep``.
PREDICTION_FILE = "prediction.json"


def _as_sweep(sweep: pd.DataFrame | str | Path) -> pd.DataFrame:
    return sweep if isinstance(sweep, pd.DataFrame) else load_sweep(sweep)


#: What ``sweep_metrics(stat=...)`` may lead with: the median (with min and max) or the mean
#: (with its t-interval).
STATS = ("median", "mean")

#: The statistics ``sweep_metrics`` gives of each metric, in their columns' order: ``<metric>_median``
#: ... (the first three before the others: the columns of earlier versions come first).
METRIC_STATS = ("median", "min", "max", "mean", "std", "n", "ci_low", "ci_high")


def check_stat(stat: Any) -> str:
    """``stat`` if it is one of :data:`STATS`; ValueError naming it otherwise."""
    if not isinstance(stat, str) or stat not in STATS:
        raise ValueError(f"stat must be one of {', '.join(STATS)}, got {stat!r}")
    return stat


def check_level(ci: Any) -> float:
    """``ci`` as a confidence level: a number strictly between 0 and 1 (0.95 for 95 %);
    ValueError naming it otherwise."""
    if isinstance(ci, bool) or not isinstance(ci, (int, float, np.integer, np.floating)) or not 0.0 < ci < 1.0:
        raise ValueError(f"ci must be a confidence level strictly between 0 and 1 (e.g. 0.95), got {ci!r}")
    return float(ci)


def mean_interval(values: np.ndarray, level: float) -> tuple[float, float, int, float, float]:
    """``(mean, std, n, low, high)`` of the finite ``values``: the mean, the sample standard
    deviation (ddof 1), their count and the two-sided Student-t interval of the mean at
    ``level`` (``mean -+ t_{(1 + level) / 2, n - 1} std / sqrt(n)``, as
    ``scipy.stats.t.interval``). n = 1: std and the interval NaN; n = 0: all NaN, but the mean
    inf when every value is inf (no run settled); values that are all equal: std 0 exactly and
    an interval of zero width."""
    values = np.asarray(values, dtype=float)
    finite = values[np.isfinite(values)]
    n = int(finite.size)
    if n == 0:
        mean = math.inf if values.size and np.all(np.isposinf(values)) else math.nan
        return mean, math.nan, 0, math.nan, math.nan
    if np.all(finite == finite[0]):  # no round-off: a zero std, a zero-width interval
        mean, std = float(finite[0]), 0.0 if n > 1 else math.nan
    else:
        with np.errstate(over="ignore", invalid="ignore"):  # hostile magnitudes: inf, not a warning
            mean, std = float(finite.mean()), float(finite.std(ddof=1))
    if n == 1:
        return mean, std, n, math.nan, math.nan
    # Student's t quantile: scipy.stats.t.ppf's own function, without importing scipy.stats (1 s).
    from scipy.special import stdtrit

    half = float(stdtrit(n - 1, 0.5 + level / 2.0)) * std / math.sqrt(n)
    return mean, std, n, mean - half, mean + half


def verdict_of(verdicts: pd.Series) -> tuple[str, str]:
    """``(verdict, verdicts)`` of a grid point's runs: the most frequent of their ``verdict``
    column (on a tie the later of :data:`~uavform.orchestrator.sweeps.rows.VERDICTS`: the worse),
    and every verdict with its count, most frequent first (``2 steady offset, 1 oscillating``)."""
    counts = verdicts.value_counts()
    rank = {v: k for k, v in enumerate(VERDICTS)}
    ordered = sorted(counts.items(), key=lambda item: (-item[1], -rank.get(item[0], len(rank))))
    return (ordered[0][0] if ordered else ""), ", ".join(f"{n} {v}" for v, n in ordered)


def sweep_metrics(sweep: pd.DataFrame | str | Path, by: Sequence[str] | None = None,
                  metrics: Sequence[str] | None = None, stat: str = "median", ci: float = 0.95) -> pd.DataFrame:
    """One row per grid point of a sweep (:func:`load_sweep`, or its path), over the seeds:
    the keys ``by`` (default: every swept key; fewer aggregates over the others too), ``runs``,
    ``converged`` (count), ``failed`` (count), ``non_convergence_rate`` (1 - converged / runs),
    ``<metric>_median``, ``_min``, ``_max`` of each of ``metrics`` (default: every column of
    :data:`~uavform.orchestrator.sweeps.rows.METRICS`) over the runs that have it (failed
    runs have none), then ``never_settled`` (runs whose ``max_settling_time`` is inf: a UAV
    never settled), ``<metric>_mean`` ... below, and last ``verdict`` (the runs' most frequent
    verdict category, the worse on a tie) and ``verdicts`` (each with its count, :func:`verdict_of`);
    the statistics: ``<metric>_mean``, ``_std`` (sample, ddof 1), ``_n``, ``_ci_low``,
    ``_ci_high`` (the Student-t interval of the mean at level ``ci``, 0 < ci < 1) over the
    runs whose value is finite (:func:`mean_interval`): a settling time's mean is over the runs
    that settled (inf when none did), its median, min and max over all that flew (the median
    inf when half of them or more never settled).
    ``stat`` (:data:`STATS`): the statistic the readable table leads with (``uavform analyze
    --stat``); every column is there whatever it is. ``attrs``: the sweep's, ``by``, ``stat``,
    ``ci``."""
    stat, ci = check_stat(stat), check_level(ci)
    frame = _as_sweep(sweep)
    keys = list(frame.attrs.get("swept", []) if by is None else by)
    metrics = list(METRICS if metrics is None else metrics)
    unknown = [k for k in [*keys, *metrics] if k not in frame.columns]
    if unknown:
        raise ValueError(f"sweep_metrics: unknown column(s) {', '.join(unknown)} (swept keys: "
                         f"{', '.join(frame.attrs.get('swept', [])) or 'none'}; metrics: {', '.join(METRICS)})")
    groups = frame.groupby(keys, sort=False) if keys else [((), frame)]
    rows = []
    for key, group in groups:
        values = key if isinstance(key, tuple) else (key,)
        runs, converged = len(group), int(group["converged"].sum())
        row: dict[str, Any] = {**dict(zip(keys, values)), "runs": runs, "converged": converged,
                               "failed": int(group["status"].eq("failed").sum()),
                               "non_convergence_rate": 1.0 - converged / runs}
        if "max_settling_time" in group:
            row["never_settled"] = int(np.isposinf(group["max_settling_time"].to_numpy(dtype=float)).sum())
        if "verdict" in group:
            row["verdict"], row["verdicts"] = verdict_of(group["verdict"])
        for metric in metrics:
            present = group[metric].dropna().to_numpy(dtype=float)
            row[f"{metric}_median"] = float(np.median(present)) if present.size else math.nan
            row[f"{metric}_min"] = float(present.min()) if present.size else math.nan
            row[f"{metric}_max"] = float(present.max()) if present.size else math.nan
            estimate = mean_interval(present, ci)
            for name, value in zip(METRIC_STATS[3:], estimate, strict=True):
                row[f"{metric}_{name}"] = value
        rows.append(row)
    columns = [*keys, "runs", "converged", "failed", "non_convergence_rate",
               *(f"{m}_{s}" for m in metrics for s in METRIC_STATS[:3]),
               *(["never_settled"] if "max_settling_time" in frame else []),
               *(f"{m}_{s}" for m in metrics for s in METRIC_STATS[3:]),
               *(["verdict", "verdicts"] if "verdict" in frame else [])]
    out = pd.DataFrame(rows, columns=columns)
    out = out.astype({f"{m}_n": np.int64 for m in metrics} | ({"never_settled": np.int64} if "never_settled" in out
                                                              else {}))
    out.attrs.update(frame.attrs, by=keys, stat=stat, ci=ci)
    return out
