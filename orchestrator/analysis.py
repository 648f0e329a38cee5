"""Result analysis: run directories, sweep directories and the index of an output root, as
pandas DataFrames (docs/analysis.md; the files: docs/results.md and the sweep format of
:mod:`uavform.orchestrator.sweep_format`).

Every path is checked first: one that is not the directory expected gives a one-line
:class:`ValueError` naming it and what was expected. Files are read as text (CSV, JSON; never
pickle, never eval), bounded: at most :data:`MAX_JSON_BYTES` of JSON, :data:`MAX_TABLE_BYTES`
and :data:`MAX_TABLE_ROWS` of a table, regular files only; a table that does not end with a
line end, or a row with too few or too many fields, is truncated or corrupt and refused.
``trajectories.csv`` is streamed in chunks (:meth:`RunData.trajectories`).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import stat
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from uavform.orchestrator.results import LATENCY_COLUMNS
from uavform.orchestrator.sweep_format import METRICS, STATUSES, sweep_columns, sweep_row

__all__ = ["MAX_JSON_BYTES", "MAX_TABLE_BYTES", "MAX_TABLE_ROWS", "RunData", "compare_runs", "directory_kind",
           "link_latencies", "load_run", "load_sweep", "run_index", "run_metrics", "scenario_differences",
           "scenario_keys", "sweep_metrics"]

log = logging.getLogger(__name__)

#: At most this many bytes of a ``run.json`` or ``sweep.json`` are read.
MAX_JSON_BYTES = 16 * 2**20
#: At most this many bytes of a table (``summary.csv``, ``comms.csv``, ``latencies.csv``, ...).
MAX_TABLE_BYTES = 64 * 2**20
#: At most this many rows of a table.
MAX_TABLE_ROWS = 2_000_000
#: ``run_index`` looks at no more than this many entries of the output root.
MAX_INDEX_ENTRIES = 10_000

#: The flight's status in ``run.json``.
RUN_STATUSES = ("completed", "diverged", "interrupted")
_RUN = "a run directory (run.json, as `uavform run` writes)"
_SWEEP = "a sweep directory (sweep.json, as `uavform sweep` writes)"


# ------------------------------------------------------------------------------ bounded reading

def _read_bytes(path: Path, limit: int) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them (ValueError otherwise)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ValueError(f"{path}: not a regular file")
        if info.st_size > limit:
            raise ValueError(f"{path}: {info.st_size} bytes, more than the {limit} read")
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if size > limit:
        raise ValueError(f"{path}: more than the {limit} bytes read")
    return b"".join(chunks)


def _read_json(path: Path) -> dict[str, Any]:
    """The JSON object in ``path`` (bounded; ValueError naming the path otherwise)."""
    data = _read_bytes(path, MAX_JSON_BYTES)
    try:
        value = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        first = (str(exc).splitlines() or [type(exc).__name__])[0][:200]
        raise ValueError(f"{path}: not valid JSON ({first})") from None
    if not isinstance(value, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(value).__name__}")
    return value


def _read_table(path: Path) -> pd.DataFrame:
    """The CSV table in ``path`` as text columns ("" where empty), checked whole: a header of
    distinct names, every row as many fields as the header, a final line end, bounded."""
    data = _read_bytes(path, MAX_TABLE_BYTES)
    if not data:
        raise ValueError(f"{path}: empty file (truncated?)")
    if not data.endswith(b"\n"):
        raise ValueError(f"{path}: does not end with a line end (truncated?)")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    try:
        reader = csv.reader(io.StringIO(text, newline=""), strict=True)
        header = next(reader)
        if not header or len(set(header)) != len(header) or "" in header:
            raise ValueError(f"{path}: the header needs distinct non-empty column names, got {header[:8]}")
        rows = []
        for row in reader:
            if len(row) != len(header):
                raise ValueError(f"{path}: line {reader.line_num} has {len(row)} fields, the header "
                                 f"{len(header)} (truncated or corrupt)")
            if len(rows) >= MAX_TABLE_ROWS:
                raise ValueError(f"{path}: more than {MAX_TABLE_ROWS} rows")
            rows.append(row)
    except csv.Error as exc:
        raise ValueError(f"{path}: not a CSV table ({exc})") from None
    return pd.DataFrame(rows, columns=header, dtype=object)


def _require(frame: pd.DataFrame, columns: Iterable[str], path: Path) -> None:
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")


def _text(values: pd.Series) -> pd.Series:
    """A column as text: NaN and None as "" (as a CSV writes them)."""
    return values.map(lambda v: "" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v)).astype(object)


def _floats(frame: pd.DataFrame, column: str, path: Path) -> pd.Series:
    """A text column as floats ("" is NaN); ValueError naming the first value that is not a number."""
    text = _text(frame[column])
    values = pd.to_numeric(text.where(text != "", "nan"), errors="coerce")
    bad = values.isna() & ~text.str.lower().isin(("", "nan"))
    if bad.any():
        raise ValueError(f"{path}: column {column!r}: not a number: {text[bad].iloc[0][:40]!r}")
    return values.astype(float)


def _ints(frame: pd.DataFrame, column: str, path: Path) -> pd.Series:
    values = _floats(frame, column, path)
    if not (np.isfinite(values) & (values == np.round(values))).all():
        bad = frame[column][~(np.isfinite(values) & (values == np.round(values)))].iloc[0]
        raise ValueError(f"{path}: column {column!r}: not an integer: {str(bad)[:40]!r}")
    return values.astype(np.int64)


def _bools(frame: pd.DataFrame, column: str, path: Path) -> pd.Series:
    text = _text(frame[column])
    bad = ~text.isin(("True", "False"))
    if bad.any():
        raise ValueError(f"{path}: column {column!r}: expected True or False, got {text[bad].iloc[0][:40]!r}")
    return text == "True"


def _typed(frame: pd.DataFrame, path: Path, *, text: Sequence[str] = (), ints: Sequence[str] = (),
           bools: Sequence[str] = ()) -> pd.DataFrame:
    """``frame`` (text columns) typed: ``text`` stays text, ``ints``, ``bools``, the rest floats."""
    out = {}
    for column in frame.columns:
        if column in text:
            out[column] = _text(frame[column])
        elif column in ints:
            out[column] = _ints(frame, column, path)
        elif column in bools:
            out[column] = _bools(frame, column, path)
        else:
            out[column] = _floats(frame, column, path)
    return pd.DataFrame(out, index=frame.index)


# ------------------------------------------------------------------------------ directories

def directory_kind(path: str | Path) -> Literal["run", "sweep"]:
    """``"run"`` for a run directory (it holds ``run.json``), ``"sweep"`` for a sweep directory
    (``sweep.json``); ValueError naming ``path`` for anything else."""
    path = Path(path)
    expected = f"expected {_RUN} or {_SWEEP}"
    if not path.exists():
        raise ValueError(f"{path}: no such directory ({expected})")
    if not path.is_dir():
        raise ValueError(f"{path}: not a directory ({expected})")
    if (path / "sweep.json").exists():
        return "sweep"
    if (path / "run.json").exists():
        return "run"
    raise ValueError(f"{path}: neither a run nor a sweep directory ({expected})")


def _run_dir(path: str | Path) -> Path:
    path = Path(path)
    if not path.is_dir() or not (path / "run.json").exists():
        what = "no such directory" if not path.exists() else "not a directory" if not path.is_dir() \
            else "not a run directory"
        raise ValueError(f"{path}: {what} (expected {_RUN})")
    return path


def _mtime(path: Path) -> str:
    """The file's modification time, UTC, ``YYYY-MM-DD HH:MM:SS``."""
    return datetime.fromtimestamp(path.stat().st_mtime, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S")


# ------------------------------------------------------------------------------ runs

@dataclass(frozen=True)
class RunData:
    """A run directory: ``meta`` (``run.json``), ``summary`` (the per-UAV table of
    ``summary.csv``, None if it was not written); the rest is read when asked for."""

    path: Path
    meta: dict[str, Any]
    summary: pd.DataFrame | None

    @property
    def name(self) -> str:
        """The directory's name, e.g. ``paper-seed0``."""
        return self.path.name

    @property
    def scenario(self) -> dict[str, Any]:
        """The resolved scenario as plain data (``run.json``'s ``scenario``)."""
        return self.meta["scenario"]

    @property
    def status(self) -> str:
        """How the flight ended: ``completed``, ``diverged`` or ``interrupted``."""
        return self.meta["status"]

    @property
    def verdict(self) -> dict[str, Any] | None:
        """``run.json``'s verdict (None if the results were not written that far)."""
        return self.meta.get("verdict")

    @property
    def converged(self) -> bool:
        """The verdict: converged or not (False without a verdict)."""
        return bool((self.verdict or {}).get("converged", False))

    def trajectories(self, columns: Sequence[str] | None = None, max_steps: int | None = None) -> pd.DataFrame:
        """``trajectories.csv`` (docs/results.md): only ``columns`` (plus ``time`` and ``uav``;
        default all, in the file's order), every k-th logged step so that at most ``max_steps``
        are left (None: every step), streamed in chunks."""
        from uavform.orchestrator.plots import read_decimated

        path = self.path / "trajectories.csv"
        if not path.is_file():
            raise ValueError(f"{path}: no such file (a sweep keeps trajectories only with --keep-runs or run.log_rate)")
        wanted = None if columns is None else ["uav", *columns]
        return read_decimated(path, ["time", "uav", *(columns or ())], columns=wanted, max_steps=max_steps)

    def comms(self) -> pd.DataFrame:
        """``comms.csv``: one row per directed link (counts, latencies in s)."""
        path = self.path / "comms.csv"
        table = _read_table(path)
        _require(table, ("sender", "receiver", "delivered"), path)
        return _typed(table, path, text=("sender", "receiver"))

    def latencies(self) -> pd.DataFrame:
        """``latencies.csv``: :func:`link_latencies` of this run."""
        return link_latencies(self.path)


def load_run(path: str | Path) -> RunData:
    """The run directory ``path``: ``run.json`` checked (an object with a ``scenario`` object and
    a ``status``), ``summary.csv`` typed (:func:`run_metrics`) if it was written."""
    path = _run_dir(path)
    meta = _read_json(path / "run.json")
    if not isinstance(meta.get("scenario"), dict) or meta.get("status") not in RUN_STATUSES:
        raise ValueError(f"{path / 'run.json'}: not a uavform run.json (needs a scenario object and a status "
                         f"in {', '.join(RUN_STATUSES)})")
    summary = run_metrics(path) if (path / "summary.csv").exists() else None
    return RunData(path, meta, summary)


#: Columns the per-UAV table must have: the UAV, the verdict and what a sweep row reduces.
SUMMARY_REQUIRED = ("uav", "converged", *dict.fromkeys(source for source, _ in METRICS.values()))


def run_metrics(path: str | Path) -> pd.DataFrame:
    """The per-UAV table of a run (``summary.csv``, docs/results.md): ``uav`` and the
    ``messages_*`` counts int, ``converged`` bool, every other column float (m, m/s, m/s^2, s,
    N, rad, fractions)."""
    path = _run_dir(path)
    csv_path = path / "summary.csv"
    if not csv_path.exists():
        raise ValueError(f"{csv_path}: no such file (the run's results were not all written: see run.json's "
                         "files_missing)")
    table = _read_table(csv_path)
    _require(table, SUMMARY_REQUIRED, csv_path)
    counts = [c for c in table.columns if c.startswith("messages_")]
    return _typed(table, csv_path, ints=("uav", *counts), bools=("converged",))


def link_latencies(path: str | Path) -> pd.DataFrame:
    """The full latency distribution of every link of a run (``latencies.csv``): ``sender``,
    ``receiver``, ``latency_s`` (s, simulation time, from sampling to delivery of a packet's
    first copy) and ``count``; per link the counts sum to ``comms.csv``'s ``latency_count``."""
    path = _run_dir(path)
    csv_path = path / "latencies.csv"
    if not csv_path.exists():
        raise ValueError(f"{csv_path}: no such file (runs write it since uavform records the full latency "
                         "distribution; see also run.json's files_missing)")
    table = _read_table(csv_path)
    if list(table.columns) != list(LATENCY_COLUMNS):
        raise ValueError(f"{csv_path}: columns {list(table.columns)[:8]}, expected {list(LATENCY_COLUMNS)}")
    frame = _typed(table, csv_path, text=("sender", "receiver"), ints=("count",))
    if not np.isfinite(frame["latency_s"]).all() or (frame["count"] < 0).any():
        raise ValueError(f"{csv_path}: latencies must be finite and counts >= 0")
    return frame


# ------------------------------------------------------------------------------ scenarios

def scenario_keys(scenario: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A plain scenario (``run.json``'s ``scenario``) flattened to dotted keys as ``--set``
    spells them: ``comms.default.delay``, ``graph.edges[0].weight`` (arrays of tables indexed
    from 0); other values (numbers, strings, arrays of numbers) as they are."""
    flat: dict[str, Any] = {}
    for key, value in scenario.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            flat.update(scenario_keys(value, f"{name}."))
        elif isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
            for i, item in enumerate(value):
                flat.update(scenario_keys(item, f"{name}[{i}]."))
        else:
            flat[name] = value
    return flat


_ABSENT = object()


def scenario_differences(scenarios: Sequence[Mapping[str, Any]]) -> dict[str, list[Any]]:
    """The dotted keys (:func:`scenario_keys`) whose values are not the same in all
    ``scenarios``, each with its value in every scenario (None where a scenario lacks it), in
    the order the keys first appear."""
    flats = [scenario_keys(s) for s in scenarios]
    keys = list(dict.fromkeys(k for flat in flats for k in flat))
    out = {}
    for key in keys:
        values = [flat.get(key, _ABSENT) for flat in flats]
        if any(v != values[0] for v in values[1:]):
            out[key] = [None if v is _ABSENT else v for v in values]
    return out


def _source_keys(source: str, cache: dict[str, dict[str, Any] | None]) -> dict[str, Any] | None:
    """The flattened plain form of the scenario file ``source`` as it loads now (None if it
    does not), as ``run.json`` would hold it."""
    if source not in cache:
        from uavform.orchestrator.run import plain_data  # run.json's own conversion of a scenario
        from uavform.orchestrator.scenario import ScenarioError, load_scenario

        try:
            cache[source] = scenario_keys(json.loads(json.dumps(plain_data(load_scenario(source)))))
        except (ScenarioError, OSError, TypeError, ValueError) as exc:
            log.info("%s: not loadable (%s); its runs' overrides are unknown", source, exc)
            cache[source] = None
    return cache[source]


def _value_text(value: Any) -> str:
    return json.dumps(value) if isinstance(value, (list, dict, bool)) or value is None else str(value)


def _run_overrides(meta: Mapping[str, Any], cache: dict[str, dict[str, Any] | None]) -> str:
    """``key=value, ...``: where the run's scenario differs from its source file as it loads now."""
    source = meta["scenario"].get("source")
    if not source:
        return ""
    base = _source_keys(str(source), cache)
    if base is None:
        return f"? ({source} does not load)"
    flat = scenario_keys(meta["scenario"])
    keys = [k for k in dict.fromkeys([*flat, *base]) if k != "source"]
    return ", ".join(f"{k}={_value_text(flat.get(k))}" for k in keys if flat.get(k, _ABSENT) != base.get(k, _ABSENT))


# ------------------------------------------------------------------------------ sweeps

def _sweep_meta(path: Path) -> dict[str, Any]:
    """``sweep.json`` checked: axes (keys, value rows), seeds, runs and points agree."""
    where = path / "sweep.json"
    meta = _read_json(where)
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
    return frame.apply(_text)  # as the CSV's text, typed by the caller


def _key_column(values: pd.Series) -> pd.Series:
    """A swept key's column: numbers if every value is one, else the text."""
    text = _text(values)
    numbers = pd.to_numeric(text, errors="coerce")
    if numbers.notna().all():
        return numbers
    return text


def load_sweep(path: str | Path) -> pd.DataFrame:
    """A sweep's ``summary.csv`` (one row per run, :mod:`uavform.orchestrator.sweep_format`),
    typed: ``run`` and ``seed`` int, ``converged`` bool, ``status`` and ``reason`` text, the
    metrics float, each swept key numbers when all its values are. ``attrs``: ``swept`` (the
    swept keys), ``axes`` (sweep.json's), ``seeds``, ``runs`` (the sweep's count; the frame may
    have fewer rows while the sweep runs), ``label``, ``path``. Without ``summary.csv`` (a sweep
    still running or stopped) the rows are rebuilt from the finished runs in ``runs/``."""
    path = Path(path)
    if directory_kind(path) != "sweep":
        raise ValueError(f"{path}: a run directory, not a sweep directory (expected {_SWEEP})")
    meta = _sweep_meta(path)
    swept = [k for a in meta["axes"] for k in a["keys"]]
    csv_path = path / "summary.csv"
    if csv_path.exists():
        table = _read_table(csv_path)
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
    frame = _typed(table, csv_path, text=("status", "reason", *swept), ints=("run", "seed"), bools=("converged",))
    for key in swept:
        frame[key] = _key_column(frame[key])
    bad_status = ~frame["status"].isin(STATUSES)
    if bad_status.any():
        raise ValueError(f"{csv_path}: status {frame['status'][bad_status].iloc[0][:40]!r}, expected one of "
                         f"{', '.join(STATUSES)}")
    runs = frame["run"].to_numpy()
    if len(runs) and (runs.min() < 0 or runs.max() >= meta["runs"] or np.any(np.diff(runs) <= 0)):
        raise ValueError(f"{csv_path}: runs must be distinct, ascending and in 0..{meta['runs'] - 1}")
    seeds = np.array([meta["points"][r]["seed"] for r in runs], dtype=np.int64)
    if not np.array_equal(seeds, frame["seed"].to_numpy()):
        raise ValueError(f"{csv_path}: seeds differ from sweep.json's points")
    frame.attrs.update(swept=swept, axes=meta["axes"], seeds=list(meta["seeds"]), runs=meta["runs"],
                       label=str(meta.get("label", path.name)), path=str(path))
    if (path / PREDICTION_FILE).is_file():  # what the linear model predicts, drawn on the plots
        frame.attrs["prediction"] = _read_json(path / PREDICTION_FILE)
    return frame


#: A sweep's prediction (``uavform margin`` of its base scenario, when a delay is swept):
#: ``{"margin_s": {label: s}, "lag_per_s": m/s}``, written by ``uavform sweep``.
PREDICTION_FILE = "prediction.json"


def _as_sweep(sweep: pd.DataFrame | str | Path) -> pd.DataFrame:
    return sweep if isinstance(sweep, pd.DataFrame) else load_sweep(sweep)


def sweep_metrics(sweep: pd.DataFrame | str | Path, by: Sequence[str] | None = None,
                  metrics: Sequence[str] | None = None) -> pd.DataFrame:
    """One row per grid point of a sweep (:func:`load_sweep`, or its path), over the seeds:
    the keys ``by`` (default: every swept key; fewer aggregates over the others too), ``runs``,
    ``converged`` (count), ``failed`` (count), ``non_convergence_rate`` (1 - converged / runs),
    and ``<metric>_median``, ``_min``, ``_max`` of each of ``metrics`` (default: every column of
    :data:`~uavform.orchestrator.sweep_format.METRICS`) over the runs that have it (failed
    runs have none). A settling time of NaN in a run that flew (never settled) counts as inf."""
    frame = _as_sweep(sweep)
    keys = list(frame.attrs.get("swept", []) if by is None else by)
    metrics = list(METRICS if metrics is None else metrics)
    unknown = [k for k in [*keys, *metrics] if k not in frame.columns]
    if unknown:
        raise ValueError(f"sweep_metrics: unknown column(s) {', '.join(unknown)} (swept keys: "
                         f"{', '.join(frame.attrs.get('swept', [])) or 'none'}; metrics: {', '.join(METRICS)})")
    work = frame.copy()
    if "max_settling_time" in work:
        never = work["status"].ne("failed") & work["max_settling_time"].isna()
        work.loc[never, "max_settling_time"] = math.inf
    groups = work.groupby(keys, sort=False) if keys else [((), work)]
    rows = []
    for key, group in groups:
        values = key if isinstance(key, tuple) else (key,)
        runs, converged = len(group), int(group["converged"].sum())
        row: dict[str, Any] = {**dict(zip(keys, values)), "runs": runs, "converged": converged,
                               "failed": int(group["status"].eq("failed").sum()),
                               "non_convergence_rate": 1.0 - converged / runs}
        for metric in metrics:
            present = group[metric].dropna().to_numpy(dtype=float)
            row[f"{metric}_median"] = float(np.median(present)) if present.size else math.nan
            row[f"{metric}_min"] = float(present.min()) if present.size else math.nan
            row[f"{metric}_max"] = float(present.max()) if present.size else math.nan
        rows.append(row)
    columns = [*keys, "runs", "converged", "failed", "non_convergence_rate",
               *(f"{m}_{s}" for m in metrics for s in ("median", "min", "max"))]
    out = pd.DataFrame(rows, columns=columns)
    out.attrs.update(frame.attrs, by=keys)
    return out


# ------------------------------------------------------------------------------ compare, index

def compare_runs(paths: Sequence[str | Path]) -> pd.DataFrame:
    """Runs side by side: one row per run (index: the path as given), the scenario keys that
    differ between them (:func:`scenario_differences`; listed in ``attrs["differing"]``), then
    ``status``, ``converged``, ``reason`` and the run's worst-case metrics over its UAVs (the
    columns of a sweep row, :data:`~uavform.orchestrator.sweep_format.METRICS`)."""
    if len(paths) < 2:
        raise ValueError(f"compare needs at least two run directories, got {len(paths)}")
    runs = [load_run(p) for p in paths]
    differing = scenario_differences([r.scenario for r in runs])
    rows = []
    for i, run in enumerate(runs):
        summary = run.summary if run.summary is not None else pd.DataFrame()
        row = sweep_row(0, {}, 0, summary, run.meta)
        del row["run"], row["seed"]
        rows.append({**{k: v[i] for k, v in differing.items()}, **row})
    frame = pd.DataFrame(rows, index=pd.Index([str(p) for p in paths], name="run"))
    frame.attrs["differing"] = list(differing)
    return frame


#: Columns of :func:`run_index`.
INDEX_COLUMNS = ("name", "kind", "date", "scenario", "overrides", "status", "verdict", "path")


def _run_entry(path: Path, cache: dict[str, dict[str, Any] | None]) -> dict[str, Any]:
    run = load_run(path)
    missing = run.meta.get("files_missing") or []
    status = run.status + (f" (missing: {', '.join(map(str, missing))})" if missing else "")
    verdict = run.verdict
    judged = ("no verdict" if verdict is None else "converged" if verdict.get("converged")
              else f"NOT converged ({verdict.get('reason', '')})")
    return {"kind": "run", "date": _mtime(path / "run.json"), "scenario": str(run.scenario.get("name", "")),
            "overrides": _run_overrides(run.meta, cache), "status": status, "verdict": judged}


def _sweep_entry(path: Path) -> dict[str, Any]:
    meta = _sweep_meta(path)
    axes = "; ".join(f"{'+'.join(a['keys'])} ({len(a['values'])} values)" for a in meta["axes"])
    frame = load_sweep(path)
    counts = frame["status"].value_counts()
    done = ", ".join(f"{int(counts[s])} {s}" for s in STATUSES if s in counts)
    scenario = meta.get("scenario") if isinstance(meta.get("scenario"), dict) else {}
    return {"kind": "sweep", "date": _mtime(path / "sweep.json"), "scenario": str(scenario.get("name", "")),
            "overrides": f"{axes + '; ' if axes else ''}seeds ({len(meta['seeds'])})",
            "status": f"{len(frame)}/{meta['runs']} runs" + (f": {done}" if done else ""),
            "verdict": f"{int(frame['converged'].sum())} of {len(frame)} converged"}


def run_index(root: str | Path = "results") -> pd.DataFrame:
    """The run and sweep directories directly under ``root`` (default ``results``), oldest
    first: ``name``, ``kind`` (run, sweep), ``date`` (UTC, of run.json / sweep.json),
    ``scenario`` (name), ``overrides`` (a run: the keys where its scenario differs from its
    source file as that loads now; a sweep: its axes and seeds), ``status``, ``verdict``,
    ``path``. An entry that cannot be read is listed with status ``unreadable`` and why;
    hidden entries (``.*``, e.g. partial runs) and other directories are left out."""
    root = Path(root)
    if not root.is_dir():
        what = "no such directory" if not root.exists() else "not a directory"
        raise ValueError(f"{root}: {what} (expected an output root holding run or sweep directories, e.g. results)")
    entries = []
    with os.scandir(root) as scan:
        for n, entry in enumerate(scan):
            if n >= MAX_INDEX_ENTRIES:
                log.warning("%s: more than %d entries; the index lists the first %d read", root, MAX_INDEX_ENTRIES,
                            MAX_INDEX_ENTRIES)
                break
            if not entry.name.startswith(".") and entry.is_dir():
                entries.append(Path(entry.path))
    cache: dict[str, dict[str, Any] | None] = {}
    rows = []
    for path in sorted(entries):
        try:
            kind = directory_kind(path)
        except ValueError:
            continue
        try:
            row = _sweep_entry(path) if kind == "sweep" else _run_entry(path, cache)
        except ValueError as exc:
            row = {"kind": kind, "date": "", "scenario": "", "overrides": "", "status": "unreadable",
                   "verdict": str(exc)}
        rows.append({"name": path.name, **row, "path": str(path)})
    frame = pd.DataFrame(rows, columns=list(INDEX_COLUMNS))
    return frame.sort_values(["date", "name"], kind="stable", ignore_index=True)
