"""The per-UAV figures of ``summary.csv`` (docs/results.md), folded in as the flight's log
streams (:class:`StreamingSummary`) or from a ``trajectories.csv`` (:func:`summary_table`).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from uavform.orchestrator.cosim.columns import COMMANDS, LOG_COLUMNS
from uavform.orchestrator.runs.csv_files import trajectories_frame
from uavform.orchestrator.runs.verdict import Criterion

#: The saturation fractions are also given from this time on (s), past the initial transient.
SATURATION_AFTER = 5.0


#: A propeller force within this of f_min or f_max is at its limit (N).
FORCE_AT_LIMIT = 1e-3


#: A tilt angle with abs(alpha_i) >= this fraction of the plant's tilt_ref_limit is at its limit.
TILT_AT_LIMIT = 0.99


#: The settling time (s) of a UAV that never settled (its position error still at or above
#: ``run.tolerance`` at the end of the flight): the one representation of "never settled" in
#: ``summary.csv`` (written ``inf``), a sweep's rows and every table and API of the analysis.
#: NaN (an empty cell) is "no value" (a run that failed has none). Files of earlier versions
#: wrote NaN for "never settled": the analysis reads them as this (docs/results.md).
NEVER_SETTLED = float("inf")


@dataclass(frozen=True)
class Limits:
    """Actuator limits the saturation fractions count against: ``force`` (f_min, f_max) in N and
    the plant's ``tilt_ref_limit`` in rad."""

    force: tuple[float, float]
    tilt: float


def _drift(times: np.ndarray, errors: np.ndarray) -> float:
    """``|mean e over the last quarter - mean e over the first quarter|`` (m) of the error
    vectors ``errors`` (rows: samples at ``times``, s; columns: axes) over their time span:
    how far the error still moves, with the noise of the samples averaged out; NaN with fewer
    than two samples."""
    if len(times) < 2:
        return float("nan")
    quarter = (times[-1] - times[0]) / 4.0
    first, last = times <= times[0] + quarter + 1e-9, times >= times[-1] - quarter - 1e-9
    return float(np.linalg.norm(errors[last].mean(axis=0) - errors[first].mean(axis=0)))


def _norm(frame: pd.DataFrame, columns: Sequence[str]) -> np.ndarray:
    """Row-wise Euclidean norm of ``columns``."""
    return np.sqrt(np.sum(frame[list(columns)].to_numpy() ** 2, axis=1))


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
        self.disturbance: list[int] | None = None  # the Omega columns, once a chunk shows them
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
        if "disturbed" in column:  # absent in the logs of older versions: never disturbed
            self.disturbance = [column[c] for c in ("omega_x", "omega_y", "omega_z")]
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
            acc = self.uav.setdefault(i, _new_accumulator())
            if self.disturbance is not None:  # rows where a disturbance acts; the peak from the first on
                acting = u[:, column["disturbed"]] > 0
                omega2 = np.sum(u[:, self.disturbance] ** 2, axis=1)
                acc["disturbed"] += int(acting.sum())
                acc["disturbed_err2"] += float(np.sum(err[acting] ** 2))
                acc["disturbed_omega2"] += float(np.sum(omega2[acting]))
                since = np.flatnonzero(acting)
                if since.size or not np.isnan(acc["peak_disturbed"]):
                    first = since[0] if np.isnan(acc["peak_disturbed"]) else 0
                    acc["peak_disturbed"] = float(np.nanmax([acc["peak_disturbed"], err[first:].max()]))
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


def _new_accumulator() -> dict[str, float]:
    """One UAV's running sums and extremes before its first logged step."""
    return {"n": 0, "late": 0, "sum_err2": 0.0, "settled": 0.0, "min_separation": np.inf,
            "max_force": -np.inf, "min_force": np.inf, "max_abs_torque": 0.0, "max_abs_tilt": 0.0,
            "force_limited": 0, "force_limited_late": 0, "tilt_limited": 0, "tilt_limited_late": 0,
            "disturbed": 0, "disturbed_err2": 0.0, "disturbed_omega2": 0.0, "peak_disturbed": np.nan,
            "final_position_error": np.nan, "final_velocity_error": np.nan}


def _rms(sum_of_squares: float, count: int) -> float:
    return float(np.sqrt(sum_of_squares / count)) if count else float("nan")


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
    :func:`uavform.orchestrator.cosim.master.fly`): every step counts, whatever part of them is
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
    # No step logged (interrupted before the first): no row, but the columns of one (a UAV 0
    # that flew nothing), so that summary.csv has its header and the verdict its columns.
    for i, acc in sorted(stats.uav.items()) or [(0, _new_accumulator())]:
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
            "rms_position_error": _rms(acc["sum_err2"], acc["n"]),
            "rms_position_error_window": float(np.sqrt(np.mean(err_w**2))) if len(err_w) else float("nan"),
            "command_std_window": command_std,
            "command_peak_share_window": peak_share,
            "command_peak_frequency_window": peak_hz,
            "settling_time": NEVER_SETTLED if np.isnan(acc["settled"]) else acc["settled"],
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
            # The disturbance's effect: the constant error left over the verdict window (the norm of
            # the mean error), and from the first step a disturbance acts (NaN: none ever did).
            "steady_offset_window": float(np.linalg.norm(w[stats.e_cols].to_numpy().mean(axis=0)))
                                    if len(w) else float("nan"),
            "max_position_error_disturbed": acc["peak_disturbed"],
            "rms_position_error_disturbed": _rms(acc["disturbed_err2"], acc["disturbed"]),
            "rms_omega_disturbed": _rms(acc["disturbed_omega2"], acc["disturbed"]),
            # Whether the error is steady over the verdict window: how far its mean moved from the
            # window's first quarter to its last, and the mean error per axis (what a predicted
            # steady offset is checked against, docs/results.md "Status and verdict").
            "position_error_drift_window": _drift(wt, w[stats.e_cols].to_numpy()),
            **{f"mean_{c}_window": float(w[c].mean()) if len(w) else float("nan") for c in stats.e_cols},
        })
    return pd.DataFrame(rows) if stats.uav else pd.DataFrame(columns=list(rows[0]))

