"""Run directories: the result files of one co-simulation, written completely or not at all.

A run is written into ``<root>/.<name>.partial`` and renamed to ``<root>/<name>`` when every
file is complete; an existing run directory is never overwritten (a suffix ``-2``, ``-3``...
is added to the name). The summary metrics (:func:`summary_table`) and the verdict
(:func:`verdict`: converged or not, and why) are computed here. Columns and units:
``docs/results.md``.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from orchestrator.master import COMMANDS, LOG_COLUMNS
from orchestrator.scenario import RunSpec

__all__ = ["Criterion", "Limits", "RunDirectory", "Verdict", "summary_table", "trajectories_frame", "verdict"]

log = logging.getLogger(__name__)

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


class RunDirectory:
    """A run directory being written; :meth:`finish` renames it into place."""

    def __init__(self, root: Path, name: str) -> None:
        root.mkdir(parents=True, exist_ok=True)
        final = root / name
        k = 2
        while final.exists() or (root / f".{final.name}.partial").exists():
            final = root / f"{name}-{k}"
            k += 1
        self.final = final
        self.path = root / f".{final.name}.partial"
        self.path.mkdir()

    def write_csv(self, name: str, frame: pd.DataFrame) -> Path:
        """Write ``frame`` as ``name`` (deterministic text: same data, same bytes)."""
        target = self.path / name
        frame.to_csv(target, index=False, float_format="%.10g", lineterminator="\n")
        return target

    def write_json(self, name: str, data: Mapping[str, Any]) -> Path:
        target = self.path / name
        target.write_text(json.dumps(data, indent=2, sort_keys=True, default=_json_default) + "\n")
        return target

    def finish(self) -> Path:
        """Rename the complete run into place and return its final path."""
        os.replace(self.path, self.final)
        return self.final

    def abandon(self) -> None:
        """Remove a run that could not be completed."""
        shutil.rmtree(self.path, ignore_errors=True)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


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


def summary_table(traj: pd.DataFrame, link_rows: Sequence[Mapping[str, Any]], *, dimension: int,
                  criterion: Criterion, limits: Limits, completed: bool) -> pd.DataFrame:
    """``summary.csv``: one row per UAV (errors in m and m/s, commands in m/s^2, times in s,
    forces in N, angles in rad); columns in ``docs/results.md``.

    Errors, separations and command deviations use the ``dimension`` formation axes (ENU x, y;
    x, y, z for 3). ``converged`` is False for every UAV unless the flight ``completed``.
    """
    axes = ("x", "y", "z")[:dimension]
    e_cols, ev_cols = [f"e{a}" for a in axes], [f"ev{a}" for a in axes]
    u_cols = list(COMMANDS[:dimension])
    f_cols, tau_cols = [f"f{k}" for k in range(1, 5)], [f"tau{k}" for k in range(1, 5)]
    alpha_cols = [f"alpha{k}" for k in range(1, 5)]
    t_end = float(traj["time"].max())
    in_window = traj["time"].to_numpy() >= t_end - criterion.window - 1e-9
    positions = traj.pivot(index="time", columns="uav", values=list(axes))
    uav_ids = sorted(traj["uav"].unique())
    # Minimum distance to any other UAV over the run (on the formation axes).
    min_sep: dict[int, float] = {}
    for i in uav_ids:
        d = np.inf
        for j in uav_ids:
            if j != i:
                gap = np.sqrt(sum((positions[(a, i)] - positions[(a, j)]) ** 2 for a in axes))
                d = min(d, float(gap.min()))
        min_sep[i] = d
    f_min, f_max = limits.force
    rows = []
    for i in uav_ids:
        mine = (traj["uav"] == i).to_numpy()
        u, w = traj[mine], traj[mine & in_window]
        t = u["time"].to_numpy()
        err = _norm(u, e_cols)
        err_w = _norm(w, e_cols)
        outside = np.flatnonzero(~(err < criterion.tolerance))
        if not outside.size:
            settled = 0.0
        elif outside[-1] + 1 < len(err):
            settled = float(t[outside[-1] + 1])
        else:
            settled = float("nan")
        commands = w[u_cols].to_numpy()
        command_std = float(np.sqrt(np.sum(np.var(commands, axis=0)))) if len(commands) else float("nan")
        wt = w["time"].to_numpy()
        peak_share, peak_hz = command_spectrum_peak(commands, float(np.median(np.diff(wt))) if len(wt) > 1
                                                    else float("nan"))
        forces = u[f_cols].to_numpy()
        force_limited = np.any((np.abs(forces - f_min) <= FORCE_AT_LIMIT) | (np.abs(forces - f_max) <= FORCE_AT_LIMIT),
                               axis=1)
        tilt_limited = np.any(np.abs(u[alpha_cols].to_numpy()) >= TILT_AT_LIMIT * limits.tilt, axis=1)
        late = t >= SATURATION_AFTER
        max_err_w = float(err_w.max())
        sent = [r for r in link_rows if r["sender"] == f"uav{i}"]
        rows.append({
            "uav": i,
            "converged": bool(completed and max_err_w < criterion.tolerance
                              and command_std < criterion.oscillation_tolerance),
            "final_position_error": float(err[-1]),
            "final_velocity_error": float(_norm(u.iloc[[-1]], ev_cols)[0]),
            "max_position_error_window": max_err_w,
            "max_velocity_error_window": float(_norm(w, ev_cols).max()),
            "rms_position_error": float(np.sqrt(np.mean(err**2))),
            "rms_position_error_window": float(np.sqrt(np.mean(err_w**2))),
            "command_std_window": command_std,
            "command_peak_share_window": peak_share,
            "command_peak_frequency_window": peak_hz,
            "settling_time": settled,
            "min_separation": min_sep[i],
            "max_force": float(forces.max()),
            "min_force": float(forces.min()),
            "max_abs_torque": float(np.abs(u[tau_cols].to_numpy()).max()),
            "max_abs_tilt": float(np.abs(u[alpha_cols].to_numpy()).max()),
            "force_saturation_fraction": _fraction(force_limited),
            f"force_saturation_fraction_after_{SATURATION_AFTER:g}s": _fraction(force_limited[late]),
            "tilt_saturation_fraction": _fraction(tilt_limited),
            f"tilt_saturation_fraction_after_{SATURATION_AFTER:g}s": _fraction(tilt_limited[late]),
            "messages_sent": sum(int(r["sent"]) for r in sent),
            "messages_delivered": sum(int(r["delivered"]) for r in sent),
            "messages_dropped": sum(int(r["dropped_bernoulli"]) + int(r["dropped_burst"]) + int(r["dropped_outage"])
                                    + int(r["dropped_receiver_down"]) for r in sent),
            "messages_rejected": sum(int(r[k]) for r in sent for k in r if str(k).startswith("rejected_")),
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
    return Verdict(converged=status == "completed" and not reason, criterion=criterion,
                   worst_position_error=worst_err, worst_position_error_uav=worst_err_uav,
                   worst_command_std=worst_std, worst_command_std_uav=worst_std_uav,
                   limit_cycle_hz=limit_cycle_hz, reason=reason)
