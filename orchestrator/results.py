"""Run directories: the result files of one co-simulation, written completely or not at all.

A run is written into ``<root>/.<name>.partial`` and renamed to ``<root>/<name>`` when every
file is complete; an existing run directory is never overwritten (a suffix ``-2``, ``-3``...
is added to the name). The summary metrics (:func:`summary_table`) and the verdict
(:func:`verdict`: converged or not, and why) are computed here. Columns and units:
``docs/results.md``.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import shutil
import socket
import warnings
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavform.atomic_files import write_atomically
from uavform.orchestrator.columns import COMMANDS, LOG_COLUMNS
from uavform.orchestrator.scenario import RunSpec

__all__ = ["LATENCY_COLUMNS", "CsvStreamWriter", "Criterion", "Limits", "RunDirectory", "RunDirectoryError",
           "StreamingSummary", "TrajectoryWriter", "Verdict", "latency_table", "read_trajectories", "summary_table",
           "trajectories_frame", "verdict"]

log = logging.getLogger(__name__)

#: How floats are written in every CSV (enough digits to round-trip the log's precision).
FLOAT_FORMAT = "%.10g"
#: The saturation fractions are also given from this time on (s), past the initial transient.
SATURATION_AFTER = 5.0
#: A propeller force within this of f_min or f_max is at its limit (N).
FORCE_AT_LIMIT = 1e-3
#: A tilt angle with abs(alpha_i) >= this fraction of the plant's tilt_ref_limit is at its limit.
TILT_AT_LIMIT = 0.99


@dataclass(frozen=True)
class Criterion:
    """The convergence criterion: over the last ``window`` s, every UAV's position error below
    ``tolerance`` (m) and its command std. dev. below ``oscillation_tolerance`` (m/s^2)."""

    window: float
    tolerance: float
    oscillation_tolerance: float

    @classmethod
    def of(cls, run: RunSpec) -> Criterion:
        """The criterion of a scenario's ``[run]`` table; the window is at most the flight."""
        return cls(min(run.verdict_window, run.duration), run.tolerance, run.oscillation_tolerance)


@dataclass(frozen=True)
class Limits:
    """Actuator limits the saturation fractions count against: ``force`` (f_min, f_max) in N and
    the plant's ``tilt_ref_limit`` in rad."""

    force: tuple[float, float]
    tilt: float


@dataclass(frozen=True)
class Verdict:
    """Whether a run converged, by :class:`Criterion`, with the worst UAV's numbers, the
    frequency (Hz) of a limit cycle when one UAV's command oscillates periodically beyond the
    oscillation tolerance (:func:`command_spectrum_peak`), and, when not converged, a one-line
    reason."""

    converged: bool
    criterion: Criterion
    worst_position_error: float | None
    worst_position_error_uav: int | None
    worst_command_std: float | None
    worst_command_std_uav: int | None
    limit_cycle_hz: float | None
    reason: str

    def as_dict(self) -> dict[str, Any]:
        """The ``verdict`` object of ``run.json`` (m, m/s^2, s)."""
        return {
            "converged": self.converged, "window": self.criterion.window,
            "tolerance": self.criterion.tolerance,
            "oscillation_tolerance": self.criterion.oscillation_tolerance,
            "worst_position_error": self.worst_position_error,
            "worst_position_error_uav": self.worst_position_error_uav,
            "worst_command_std": self.worst_command_std,
            "worst_command_std_uav": self.worst_command_std_uav,
            "limit_cycle_hz": self.limit_cycle_hz,
            "reason": self.reason,
        }


class RunDirectoryError(ValueError):
    """The output root cannot hold a run directory (one-line message naming the path)."""


#: Name of the file that records which process owns a ``.partial`` directory.
OWNER_FILE = ".owner.json"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


class RunDirectory:
    """A run directory being written into ``<root>/.<name>.partial``.

    Creation is atomic (``mkdir`` of the partial directory, retried with the next suffix when
    another run holds the name), the owner's pid is recorded so that a later run can tell a
    stale partial directory (its process is gone) from a live one, and :meth:`finish` renames
    it into place, again with the next suffix if another run took the name meanwhile: an
    existing run directory is never overwritten. Every file is written to a temporary name
    and renamed when complete.
    """

    def __init__(self, root: Path, name: str, *, keep_partial: bool = False) -> None:
        self.root, self.name = Path(root), name
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunDirectoryError(f"{root}: cannot create the output directory: {exc.strerror or exc}") from None
        if not self.root.is_dir():
            raise RunDirectoryError(f"{root}: not a directory")
        if not os.access(self.root, os.W_OK | os.X_OK):
            raise RunDirectoryError(f"{root}: the output directory is not writable")
        self._clear_stale(keep_partial)
        for k in range(1, 10_000):
            final = self.root / (name if k == 1 else f"{name}-{k}")
            partial = self.root / f".{final.name}.partial"
            if final.exists():
                continue
            try:
                partial.mkdir()
            except FileExistsError:
                continue
            except OSError as exc:
                raise RunDirectoryError(f"{root}: cannot create a run directory: {exc.strerror or exc}") from None
            break
        else:
            raise RunDirectoryError(f"{root}: no free run directory name for {name!r}")
        self.final, self.path = final, partial
        owner = {"pid": os.getpid(), "host": socket.gethostname()}
        (partial / OWNER_FILE).write_text(json.dumps(owner) + "\n")

    def _clear_stale(self, keep: bool) -> None:
        """Report (and unless ``keep``, remove) partial run directories whose process is gone."""
        host = socket.gethostname()
        stale = []
        for entry in sorted(self.root.glob(".*.partial")):
            try:
                owner = json.loads((entry / OWNER_FILE).read_text())
                pid, owner_host = int(owner["pid"]), str(owner["host"])
            except (OSError, ValueError, KeyError, TypeError):
                continue  # not ours to judge
            if owner_host == host and pid != os.getpid() and not _alive(pid):
                stale.append(entry)
        if not stale:
            return
        names = ", ".join(e.name for e in stale)
        if keep:
            log.warning("%d stale partial run director%s (their process is gone), kept: %s", len(stale),
                        "y" if len(stale) == 1 else "ies", names)
            return
        log.warning("removing %d stale partial run director%s (their process is gone): %s", len(stale),
                    "y" if len(stale) == 1 else "ies", names)
        for entry in stale:
            shutil.rmtree(entry, ignore_errors=True)

    def _atomic(self, name: str, write: Any) -> Path:
        return write_atomically(self.path / name, write)

    def write_csv(self, name: str, frame: pd.DataFrame) -> Path:
        """Write ``frame`` as ``name`` (deterministic text: same data, same bytes)."""
        return self._atomic(name, lambda tmp: frame.to_csv(tmp, index=False, float_format=FLOAT_FORMAT,
                                                           lineterminator="\n"))

    def write_json(self, name: str, data: Mapping[str, Any]) -> Path:
        """Write ``data`` as indented, key-sorted JSON."""
        text = json.dumps(data, indent=2, sort_keys=True, default=_json_default) + "\n"
        return self._atomic(name, lambda tmp: tmp.write_text(text))

    def finish(self) -> Path:
        """Rename the run into place and return its final path (the next free suffix if another
        run took the name meanwhile). Later writes go to the final directory."""
        # The owner file stays until after the rename: a directory rename replaces an existing
        # *empty* directory, so ours must not be empty while it can clash with another run's.
        final = self.final
        for k in range(2, 10_000):
            try:
                os.rename(self.path, final)
                break
            except OSError as exc:
                if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise
                final = self.root / f"{self.name}-{k}"
        self.final = self.path = final
        (final / OWNER_FILE).unlink(missing_ok=True)
        return final

    def abandon(self) -> None:
        """Remove a run that flew nothing worth keeping."""
        shutil.rmtree(self.path, ignore_errors=True)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


class CsvStreamWriter:
    """Streams rows into a CSV file as they come, so that they never all live in memory. The
    text is what ``DataFrame.to_csv(float_format=FLOAT_FORMAT)`` writes for the same rows
    (``int_columns`` as integers, NaN as an empty field). Written to a temporary name;
    :meth:`close` renames it into place."""

    def __init__(self, path: Path, columns: Sequence[str], int_columns: Sequence[str] = ()) -> None:
        self.path = Path(path)
        self._tmp = self.path.with_name(f".{self.path.name}.tmp")
        self._ints = frozenset(columns.index(c) for c in int_columns)
        # One %-format per row ("%d" is str(int(v)) for the integer columns) instead of one per
        # cell: the same text, a third of the time. A row with NaN (which "%.10g" writes as
        # "nan", the only way the text can hold "nan") is written cell by cell.
        self._row_format = ",".join("%d" if c in self._ints else FLOAT_FORMAT for c in range(len(columns))) + "\n"
        self._file = self._tmp.open("w", encoding="ascii", newline="\n")
        self._file.write(",".join(columns) + "\n")

    def __call__(self, rows: Iterable[Sequence[float]] | np.ndarray) -> None:
        """Append rows (a sequence of rows, or a 2-D array of them)."""
        fmt = self._row_format
        if isinstance(rows, np.ndarray):  # a block (rows, columns): one format for all of it
            text = (fmt * len(rows)) % tuple(rows.ravel().tolist())
        else:
            rows = rows if isinstance(rows, list) else list(rows)
            text = "".join([fmt % tuple(row) for row in rows])
        if "nan" in text:
            ints = self._ints
            text = "".join(",".join(str(int(v)) if c in ints else ("" if v != v else FLOAT_FORMAT % v)
                                    for c, v in enumerate(row)) + "\n" for row in rows)
        self._file.write(text)

    def close(self) -> Path:
        """Flush and rename the file into place; returns its path."""
        if not self._file.closed:
            self._file.close()
            os.replace(self._tmp, self.path)
        return self.path

    def discard(self) -> None:
        """Close and remove the temporary file."""
        if not self._file.closed:
            self._file.close()
        self._tmp.unlink(missing_ok=True)


class TrajectoryWriter(CsvStreamWriter):
    """``trajectories.csv`` streamed from the master's log rows (:data:`LOG_COLUMNS`)."""

    def __init__(self, path: Path) -> None:
        super().__init__(path, LOG_COLUMNS, ("uav",))


def read_trajectories(path: Path, steps_per_chunk: int = 2000) -> tuple[float, Iterator[pd.DataFrame]]:
    """``(t_end, chunks)`` of a ``trajectories.csv``: the last logged time (s) and an iterator
    over frames of whole logged steps (``steps_per_chunk`` of them), in time order, so that a
    long run's rows are never all in memory."""
    t_end = -np.inf
    n_uavs = 0
    for part in pd.read_csv(path, usecols=["time", "uav"], chunksize=200_000):
        t_end = max(t_end, float(part["time"].max()))
        n_uavs = max(n_uavs, int(part["uav"].max()))

    def chunks() -> Iterator[pd.DataFrame]:
        for part in pd.read_csv(path, chunksize=max(1, steps_per_chunk) * max(n_uavs, 1)):
            yield part

    return float(t_end), chunks()


#: Columns of ``latencies.csv``: link, latency (s, simulation time), delivered first copies.
LATENCY_COLUMNS = ("sender", "receiver", "latency_s", "count")


def latency_table(rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """``latencies.csv`` from the links' latency histograms
    (:meth:`uavform.comms.records.CommsRecords.latency_rows`): one row per link and latency, in
    link order and ascending latency. Latencies that print alike at the CSV's precision
    (:data:`FLOAT_FORMAT`; arrival minus sampling time carries float noise) are one row, their
    counts summed, so that each link's counts still sum to its ``latency_count``."""
    frame = pd.DataFrame(list(rows), columns=list(LATENCY_COLUMNS))
    if frame.empty:
        return frame
    frame["latency_s"] = [float(FLOAT_FORMAT % v) for v in frame["latency_s"]]
    frame["count"] = frame["count"].astype(np.int64)
    return frame.groupby(["sender", "receiver", "latency_s"], sort=False, as_index=False)["count"].sum()


def trajectories_frame(rows: np.ndarray) -> pd.DataFrame:
    """``trajectories.csv``: the master's log rows with their column names."""
    frame = pd.DataFrame(rows, columns=list(LOG_COLUMNS))
    frame["uav"] = frame["uav"].astype(int)
    return frame


def _norm(frame: pd.DataFrame, columns: Sequence[str]) -> np.ndarray:
    """Row-wise Euclidean norm of ``columns``."""
    return np.sqrt(np.sum(frame[list(columns)].to_numpy() ** 2, axis=1))


#: A command whose strongest spectral line holds at least this share of its variance is periodic.
PERIODIC_SHARE = 0.5


def command_spectrum_peak(commands: np.ndarray, step: float) -> tuple[float, float]:
    """``(share, frequency)``: the share of the commands' variance (rows: samples every ``step``
    s, columns: axes, m/s^2) in their strongest spectral line, and its frequency (Hz).

    A limit cycle puts nearly all its variance in one line (share near 1); the fluctuation
    that lost or late packets cause is broadband (share well below :data:`PERIODIC_SHARE`).
    Hann-windowed periodogram summed over the axes, mean removed, the zero-frequency bin left
    out; "one line" is the peak bin and two bins either side (the window's main lobe).
    """
    u = np.asarray(commands, dtype=float)
    if u.shape[0] < 8:
        return float("nan"), float("nan")
    u = u - u.mean(axis=0)
    power = (np.abs(np.fft.rfft(u * np.hanning(len(u))[:, None], axis=0)) ** 2).sum(axis=1)
    power[0] = 0.0
    total = power.sum()
    if not total > 0:
        return float("nan"), float("nan")
    k = int(np.argmax(power))
    return float(power[max(k - 2, 0):k + 3].sum() / total), k / (len(u) * step)


def _fraction(mask: np.ndarray) -> float:
    """Fraction of True entries (NaN if empty)."""
    return float(np.mean(mask)) if mask.size else float("nan")


class _RunStatistics:
    """The per-UAV figures of ``summary.csv``, accumulated over chunks of whole logged steps in
    time order, so that a long run never has all its rows in memory: whole-run sums, extremes,
    counts and the settling time as the chunks pass, the last ``window`` seconds (the verdict's)
    kept whole."""

    def __init__(self, dimension: int, criterion: Criterion, limits: Limits) -> None:
        axes = ("x", "y", "z")[:dimension]
        self.axes = axes
        self.e_cols, self.ev_cols = [f"e{a}" for a in axes], [f"ev{a}" for a in axes]
        self.u_cols = list(COMMANDS[:dimension])
        self.f_cols, self.tau_cols = [f"f{k}" for k in range(1, 5)], [f"tau{k}" for k in range(1, 5)]
        self.alpha_cols = [f"alpha{k}" for k in range(1, 5)]
        self.criterion, self.limits = criterion, limits
        self.window: list[pd.DataFrame] = []  # the last ``window`` s seen so far (trailing)
        self.t_end = -np.inf
        self.uav: dict[int, dict[str, float]] = {}

    def add(self, chunk: pd.DataFrame) -> None:
        """Fold in ``chunk``: rows of :data:`LOG_COLUMNS` covering whole steps, later than any
        chunk before."""
        if chunk.empty:
            return
        self.t_end = max(self.t_end, float(chunk["time"].to_numpy().max()))
        start = self.t_end - self.criterion.window - 1e-9
        self.window = [w[w["time"].to_numpy() >= start] for w in self.window]
        self.window.append(chunk[chunk["time"].to_numpy() >= start])
        positions = chunk.pivot(index="time", columns="uav", values=list(self.axes))
        ids = sorted(chunk["uav"].unique())
        grid = np.stack([positions[a][ids].to_numpy() for a in self.axes])  # (axes, steps, UAVs)
        f_min, f_max = self.limits.force
        # Per UAV on one array (pandas' column selections cost 5x the arithmetic here); the
        # same values, and the same order of every sum, as on the frame.
        values = chunk.to_numpy(dtype=float)
        column = {name: k for k, name in enumerate(chunk.columns)}
        e, ev, f = ([column[c] for c in cols] for cols in (self.e_cols, self.ev_cols, self.f_cols))
        tau, alpha = [column[c] for c in self.tau_cols], [column[c] for c in self.alpha_cols]
        uav_of_row = values[:, column["uav"]]
        for i in ids:
            u = values[uav_of_row == i]
            t = u[:, column["time"]]
            err = np.sqrt(np.sum(u[:, e] ** 2, axis=1))
            forces = u[:, f]
            force_limited = np.any((np.abs(forces - f_min) <= FORCE_AT_LIMIT)
                                   | (np.abs(forces - f_max) <= FORCE_AT_LIMIT), axis=1)
            tilt_limited = np.any(np.abs(u[:, alpha]) >= TILT_AT_LIMIT * self.limits.tilt, axis=1)
            late = t >= SATURATION_AFTER
            gaps = _min_gaps(grid, ids.index(i))
            acc = self.uav.setdefault(i, {
                "n": 0, "late": 0, "sum_err2": 0.0, "settled": 0.0, "min_separation": np.inf,
                "max_force": -np.inf, "min_force": np.inf, "max_abs_torque": 0.0, "max_abs_tilt": 0.0,
                "force_limited": 0, "force_limited_late": 0, "tilt_limited": 0, "tilt_limited_late": 0})
            outside = np.flatnonzero(~(err < self.criterion.tolerance))
            if outside.size:  # settled: the first step after the last one outside the tolerance
                acc["settled"] = float(t[outside[-1] + 1]) if outside[-1] + 1 < len(t) else float("nan")
            elif np.isnan(acc["settled"]):
                acc["settled"] = float(t[0])
            acc["n"] += len(t)
            acc["late"] += int(late.sum())
            acc["sum_err2"] += float(np.sum(err**2))
            acc["min_separation"] = min(acc["min_separation"], float(min(gaps, default=np.inf)))
            acc["max_force"] = max(acc["max_force"], float(forces.max()))
            acc["min_force"] = min(acc["min_force"], float(forces.min()))
            acc["max_abs_torque"] = max(acc["max_abs_torque"], float(np.abs(u[:, tau]).max()))
            acc["max_abs_tilt"] = max(acc["max_abs_tilt"], float(np.abs(u[:, alpha]).max()))
            acc["force_limited"] += int(force_limited.sum())
            acc["force_limited_late"] += int(force_limited[late].sum())
            acc["tilt_limited"] += int(tilt_limited.sum())
            acc["tilt_limited_late"] += int(tilt_limited[late].sum())
            acc["final_position_error"] = float(err[-1])
            acc["final_velocity_error"] = float(np.sqrt(np.sum(u[-1:, ev] ** 2, axis=1))[0])


def _min_gaps(grid: np.ndarray, k: int) -> list[float]:
    """Per other UAV (in order), the smallest distance (m) of UAV ``k`` to it over the steps of
    ``grid`` (axes, steps, UAVs), steps where either is unknown (NaN) skipped (NaN if all are):
    ``sqrt(sum over axes of d**2).min()`` of pandas, in numpy for all the others at once."""
    d2 = sum((grid[a, :, k:k + 1] - grid[a]) ** 2 for a in range(grid.shape[0]))
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: NaN, as pandas gives
        gaps = np.nanmin(np.sqrt(d2), axis=0)
    return [float(g) for m, g in enumerate(gaps) if m != k]


def _ratio(count: float, total: float) -> float:
    return float(count / total) if total else float("nan")


def summary_table(traj: pd.DataFrame | Iterable[pd.DataFrame], link_rows: Sequence[Mapping[str, Any]], *,
                  dimension: int, criterion: Criterion, limits: Limits, completed: bool,
                  t_end: float | None = None) -> pd.DataFrame:
    """``summary.csv``: one row per UAV (errors in m and m/s, commands in m/s^2, times in s,
    forces in N, angles in rad); columns in ``docs/results.md``.

    ``traj``: the trajectory frame, or chunks of it covering whole logged steps in time order,
    as :func:`read_trajectories` gives; ``t_end`` (s) defaults to the last logged time. Errors, separations and command deviations use the ``dimension`` formation axes
    (ENU x, y; x, y, z for 3). ``converged`` is False for every UAV unless the flight
    ``completed``.
    """
    chunks: Iterable[pd.DataFrame] = (traj,) if isinstance(traj, pd.DataFrame) else traj
    stats = _RunStatistics(dimension, criterion, limits)
    for chunk in chunks:
        stats.add(chunk)
    return _summary_rows(stats, link_rows, completed, stats.t_end if t_end is None else t_end)


class StreamingSummary:
    """The :func:`summary_table` of a flight, fed with the master's log rows (a ``log_sink`` of
    :func:`uavform.orchestrator.master.fly`): every step counts, whatever part of them is
    written to ``trajectories.csv`` (``run.log_rate``). Rows are folded in by chunks of
    ``steps_per_chunk`` steps, whatever blocks they come in, so that a long flight's memory
    stays flat and the figures do not depend on the blocks."""

    def __init__(self, *, dimension: int, criterion: Criterion, limits: Limits, steps_per_chunk: int = 2000) -> None:
        self._stats = _RunStatistics(dimension, criterion, limits)
        self._blocks: list[np.ndarray] = []
        self._rows, self._per_chunk = 0, max(1, steps_per_chunk)
        self._uavs = 0  # rows per step, from the first rows seen

    def __call__(self, rows: Sequence[Sequence[float]] | np.ndarray) -> None:
        """Take whole logged steps' rows (:data:`LOG_COLUMNS`, in time order; a list of rows or
        an array)."""
        block = np.asarray(rows, dtype=float).reshape(-1, len(LOG_COLUMNS))
        if not len(block):
            return
        if not self._uavs:
            self._uavs = int(np.count_nonzero(block[:, 0] == block[0, 0]))
        chunk_rows = self._per_chunk * self._uavs
        while len(block):
            take = min(len(block), chunk_rows - self._rows)
            self._blocks.append(block[:take])
            self._rows += take
            block = block[take:]
            if self._rows == chunk_rows:
                self._flush()

    def _flush(self) -> None:
        if self._blocks:
            self._stats.add(trajectories_frame(np.concatenate(self._blocks)))
            self._blocks, self._rows = [], 0

    def table(self, link_rows: Sequence[Mapping[str, Any]], *, completed: bool) -> pd.DataFrame:
        """``summary.csv`` of the steps taken so far (columns as :func:`summary_table`)."""
        self._flush()
        return _summary_rows(self._stats, link_rows, completed, self._stats.t_end)


def _summary_rows(stats: _RunStatistics, link_rows: Sequence[Mapping[str, Any]], completed: bool,
                  t_end: float) -> pd.DataFrame:
    """The per-UAV rows of ``summary.csv`` from the accumulated ``stats``; the verdict window
    is the last ``criterion.window`` s before ``t_end`` (s)."""
    criterion = stats.criterion
    window = pd.concat(stats.window, ignore_index=True) if stats.window else pd.DataFrame(columns=list(LOG_COLUMNS))
    window = window[window["time"].to_numpy() >= t_end - criterion.window - 1e-9]
    rows = []
    for i, acc in sorted(stats.uav.items()):
        w = window[window["uav"].to_numpy() == i]
        err_w = _norm(w, stats.e_cols)
        commands = w[stats.u_cols].to_numpy()
        command_std = float(np.sqrt(np.sum(np.var(commands, axis=0)))) if len(commands) else float("nan")
        wt = w["time"].to_numpy()
        peak_share, peak_hz = command_spectrum_peak(commands, float(np.median(np.diff(wt))) if len(wt) > 1
                                                    else float("nan"))
        max_err_w = float(err_w.max()) if len(err_w) else float("nan")
        sent = [r for r in link_rows if r["sender"] == f"uav{i}"]
        rows.append({
            "uav": i,
            "converged": bool(completed and max_err_w < criterion.tolerance
                              and command_std < criterion.oscillation_tolerance),
            "final_position_error": acc["final_position_error"],
            "final_velocity_error": acc["final_velocity_error"],
            "max_position_error_window": max_err_w,
            "max_velocity_error_window": float(_norm(w, stats.ev_cols).max()) if len(w) else float("nan"),
            "rms_position_error": float(np.sqrt(acc["sum_err2"] / acc["n"])),
            "rms_position_error_window": float(np.sqrt(np.mean(err_w**2))) if len(err_w) else float("nan"),
            "command_std_window": command_std,
            "command_peak_share_window": peak_share,
            "command_peak_frequency_window": peak_hz,
            "settling_time": acc["settled"],
            "min_separation": acc["min_separation"],
            "max_force": acc["max_force"],
            "min_force": acc["min_force"],
            "max_abs_torque": acc["max_abs_torque"],
            "max_abs_tilt": acc["max_abs_tilt"],
            "force_saturation_fraction": _ratio(acc["force_limited"], acc["n"]),
            f"force_saturation_fraction_after_{SATURATION_AFTER:g}s": _ratio(acc["force_limited_late"], acc["late"]),
            "tilt_saturation_fraction": _ratio(acc["tilt_limited"], acc["n"]),
            f"tilt_saturation_fraction_after_{SATURATION_AFTER:g}s": _ratio(acc["tilt_limited_late"], acc["late"]),
            "messages_sent": sum(int(r["sent"]) for r in sent),
            "messages_delivered": sum(int(r["delivered"]) for r in sent),
            "messages_dropped": sum(int(r["dropped_bernoulli"]) + int(r["dropped_burst"]) + int(r["dropped_outage"])
                                    + int(r["dropped_receiver_down"]) for r in sent),
            "messages_rejected": sum(int(r[k]) for r in sent for k in r if str(k).startswith("rejected_")),
            # As receiver: genuine datagrams sent to this UAV that the OS dropped (comms.csv lost_by_os).
            "messages_lost_by_os": sum(int(r.get("lost_by_os", 0)) for r in link_rows if r["receiver"] == f"uav{i}"),
        })
    return pd.DataFrame(rows)


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def verdict(summary: pd.DataFrame, status: str, message: str, criterion: Criterion) -> Verdict:
    """The run's verdict from its ``summary`` (:func:`summary_table`) and how the flight ended.

    Converged: the flight ``completed`` and every UAV's ``max_position_error_window`` is below
    ``criterion.tolerance`` and its ``command_std_window`` below ``criterion.oscillation_tolerance``.
    The reason names the worst violation (largest ratio to its bound) or why the flight stopped.
    """
    by_uav = summary.set_index("uav")
    err, std = by_uav["max_position_error_window"], by_uav["command_std_window"]
    peak_share, peak_hz = by_uav["command_peak_share_window"], by_uav["command_peak_frequency_window"]
    cycling = (std >= criterion.oscillation_tolerance) & (peak_share >= PERIODIC_SHARE)
    limit_cycle_hz = float(peak_hz[std[cycling].idxmax()]) if cycling.any() else None

    def worst(values: pd.Series) -> tuple[float | None, int | None]:
        finite = values[np.isfinite(values)]
        if finite.empty:
            return None, None
        uav = int(finite.idxmax())
        return float(finite[uav]), uav

    worst_err, worst_err_uav = worst(err)
    worst_std, worst_std_uav = worst(std)
    if status != "completed":
        reason = message or status
    else:
        w = f"{criterion.window:g}"
        failures: list[tuple[float, str]] = []
        for uav in err.index:
            e, sd = err[uav], std[uav]
            if not e < criterion.tolerance:
                failures.append((e / criterion.tolerance if np.isfinite(e) else np.inf,
                                 f"UAV {uav}: position error up to {e:.3g} m over the last {w} s "
                                 f">= {criterion.tolerance:g} m (not settled)"))
            if not sd < criterion.oscillation_tolerance:
                share, hz = peak_share[uav], peak_hz[uav]
                kind = (f"sustained oscillation: a limit cycle at {hz:.3g} Hz, {share:.0%} of the "
                        f"command's variance in one spectral line" if share >= PERIODIC_SHARE else
                        f"aperiodic command fluctuation, {share:.0%} of its variance in the "
                        f"strongest spectral line")
                failures.append((sd / criterion.oscillation_tolerance if np.isfinite(sd) else np.inf,
                                 f"UAV {uav}: command std {sd:.3g} m/s^2 over the last {w} s "
                                 f">= {criterion.oscillation_tolerance:g} m/s^2 ({kind})"))
        reason = ""
        if failures:
            reason = max(failures, key=lambda f: f[0])[1]
            failing = {int(u) for u in err.index if not (err[u] < criterion.tolerance
                                                         and std[u] < criterion.oscillation_tolerance)}
            if len(failing) > 1:
                reason += f"; {len(failing)} of {len(err)} UAVs not converged"
    lost = int(by_uav["messages_lost_by_os"].sum()) if "messages_lost_by_os" in by_uav else 0
    if lost:  # the controllers did not get what the scenario's links delivered
        note = (f"{lost} genuine datagrams were lost by the OS (not by the emulated links): the results are "
                f"not the scenario's")
        reason = f"{reason}; {note}" if reason else note
    return Verdict(converged=status == "completed" and not reason, criterion=criterion,
                   worst_position_error=worst_err, worst_position_error_uav=worst_err_uav,
                   worst_command_std=worst_std, worst_command_std_uav=worst_std_uav,
                   limit_cycle_hz=limit_cycle_hz, reason=reason)
