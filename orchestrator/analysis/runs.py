"""Run directories as pandas data (docs/analysis.md): one run's metadata, per-UAV table, links and
latencies, and several runs side by side with the scenario keys in which they differ.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from uavform.orchestrator.analysis.reading import read_json, read_table, require_columns, typed
from uavform.orchestrator.runs.csv_files import LATENCY_COLUMNS
from uavform.orchestrator.runs.statistics import NEVER_SETTLED
from uavform.orchestrator.sweeps.rows import METRICS, sweep_row

#: The flight's status in ``run.json``.
RUN_STATUSES = ("completed", "diverged", "interrupted")


RUN_EXPECTED = "a run directory (run.json, as `uavform run` writes)"


SWEEP_EXPECTED = "a sweep directory (sweep.json, as `uavform sweep` writes)"


def directory_kind(path: str | Path) -> Literal["run", "sweep"]:
    """``"run"`` for a run directory (it holds ``run.json``), ``"sweep"`` for a sweep directory
    (``sweep.json``); ValueError naming ``path`` for anything else."""
    path = Path(path)
    expected = f"expected {RUN_EXPECTED} or {SWEEP_EXPECTED}"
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
        raise ValueError(f"{path}: {what} (expected {RUN_EXPECTED})")
    return path


def modified_utc(path: Path) -> str:
    """The file's modification time, UTC, ``YYYY-MM-DD HH:MM:SS``."""
    return datetime.fromtimestamp(path.stat().st_mtime, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S")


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
        from uavform.orchestrator.runs.figures import read_decimated

        path = self.path / "trajectories.csv"
        if not path.is_file():
            raise ValueError(f"{path}: no such file (a sweep keeps trajectories only with --keep-runs or run.log_rate)")
        wanted = None if columns is None else ["uav", *columns]
        return read_decimated(path, ["time", "uav", *(columns or ())], columns=wanted, max_steps=max_steps)

    def comms(self) -> pd.DataFrame:
        """``comms.csv``: one row per directed link (counts, latencies in s)."""
        path = self.path / "comms.csv"
        table = read_table(path)
        require_columns(table, ("sender", "receiver", "delivered"), path)
        return typed(table, path, text=("sender", "receiver"))

    def latencies(self) -> pd.DataFrame:
        """``latencies.csv``: :func:`link_latencies` of this run."""
        return link_latencies(self.path)


def load_run(path: str | Path) -> RunData:
    """The run directory ``path``: ``run.json`` checked (an object with a ``scenario`` object and
    a ``status``), ``summary.csv`` typed (:func:`run_metrics`) if it was written."""
    path = _run_dir(path)
    meta = read_json(path / "run.json")
    if not isinstance(meta.get("scenario"), dict) or meta.get("status") not in RUN_STATUSES:
        raise ValueError(f"{path / 'run.json'}: not a uavform run.json (needs a scenario object and a status "
                         f"in {', '.join(RUN_STATUSES)})")
    summary = run_metrics(path) if (path / "summary.csv").exists() else None
    return RunData(path, meta, summary)


def _run_table(path: str | Path, name: str, if_missing: str) -> tuple[Path, pd.DataFrame]:
    """``(file, table)``: the table ``name`` of the run directory ``path``, read bounded; a
    missing file is a ValueError naming it, with ``if_missing`` as the explanation."""
    csv_path = _run_dir(path) / name
    if not csv_path.exists():
        raise ValueError(f"{csv_path}: no such file ({if_missing})")
    return csv_path, read_table(csv_path)


#: Columns the per-UAV table must have: the UAV, the verdict and what a sweep row reduces.
SUMMARY_REQUIRED = ("uav", "converged", *dict.fromkeys(source for source, _ in METRICS.values()))


def run_metrics(path: str | Path) -> pd.DataFrame:
    """The per-UAV table of a run (``summary.csv``, docs/results.md): ``uav`` and the
    ``messages_*`` counts int, ``converged`` bool, every other column float (m, m/s, m/s^2, s,
    N, rad, fractions); ``settling_time`` inf for a UAV that never settled (NEVER_SETTLED, also
    from the files of earlier versions, which wrote NaN)."""
    csv_path, table = _run_table(path, "summary.csv", "the run's results were not all written: see run.json's "
                                 "files_missing")
    require_columns(table, SUMMARY_REQUIRED, csv_path)
    counts = [c for c in table.columns if c.startswith("messages_")]
    frame = typed(table, csv_path, ints=("uav", *counts), bools=("converged",))
    # Every row is a UAV that flew: an empty settling time (earlier versions) is "never settled".
    frame["settling_time"] = frame["settling_time"].fillna(NEVER_SETTLED)
    return frame


def link_latencies(path: str | Path) -> pd.DataFrame:
    """The full latency distribution of every link of a run (``latencies.csv``): ``sender``,
    ``receiver``, ``latency_s`` (s, simulation time, from sampling to delivery of a packet's
    first copy) and ``count``; per link the counts sum to ``comms.csv``'s ``latency_count``."""
    csv_path, table = _run_table(path, "latencies.csv", "runs write it since uavform records the full latency "
                                 "distribution; see also run.json's files_missing")
    if list(table.columns) != list(LATENCY_COLUMNS):
        raise ValueError(f"{csv_path}: columns {list(table.columns)[:8]}, expected {list(LATENCY_COLUMNS)}")
    frame = typed(table, csv_path, text=("sender", "receiver"), ints=("count",))
    if not np.isfinite(frame["latency_s"]).all() or (frame["count"] < 0).any():
        raise ValueError(f"{csv_path}: latencies must be finite and counts >= 0")
    return frame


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


ABSENT = object()


def scenario_differences(scenarios: Sequence[Mapping[str, Any]]) -> dict[str, list[Any]]:
    """The dotted keys (:func:`scenario_keys`) whose values are not the same in all
    ``scenarios``, each with its value in every scenario (None where a scenario lacks it), in
    the order the keys first appear."""
    flats = [scenario_keys(s) for s in scenarios]
    keys = list(dict.fromkeys(k for flat in flats for k in flat))
    out = {}
    for key in keys:
        values = [flat.get(key, ABSENT) for flat in flats]
        if any(v != values[0] for v in values[1:]):
            out[key] = [None if v is ABSENT else v for v in values]
    return out


def compare_runs(paths: Sequence[str | Path], labels: Sequence[str] | None = None) -> pd.DataFrame:
    """Runs side by side: one row per run (index: the path as given), its ``label`` (``labels``,
    one per run, checked by :func:`~uavform.orchestrator.analysis.labels.checked_labels`;
    default: the values of the keys that differ, ``delay=0.1, loss=0.3``,
    :func:`~uavform.orchestrator.analysis.labels.run_labels`), the scenario keys that differ
    between them (:func:`scenario_differences`; listed in ``attrs["differing"]``), then
    ``status``, ``converged``, ``reason`` and the run's worst-case metrics over its UAVs (the
    columns of a sweep row, :data:`~uavform.orchestrator.sweeps.rows.METRICS`)."""
    from uavform.orchestrator.analysis.labels import checked_labels, run_labels

    if len(paths) < 2:
        raise ValueError(f"compare needs at least two run directories, got {len(paths)}")
    names = None if labels is None else checked_labels(labels, len(paths))  # before any run is read
    runs = [load_run(p) for p in paths]
    differing = scenario_differences([r.scenario for r in runs])
    rows = []
    for i, run in enumerate(runs):
        summary = run.summary if run.summary is not None else pd.DataFrame()
        row = sweep_row(0, {}, 0, summary, run.meta)
        del row["run"], row["seed"]
        rows.append({**{k: v[i] for k, v in differing.items()}, **row})
    frame = pd.DataFrame(rows, index=pd.Index([str(p) for p in paths], name="run"))
    frame.insert(0, "label", names if names is not None else run_labels(differing, len(runs), list(frame.index)))
    frame.attrs["differing"] = list(differing)
    return frame

