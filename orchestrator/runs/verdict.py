"""The verdict of a run: converged or not by the scenario's criterion, and why (docs/results.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from uavform.orchestrator.scenario import RunSpec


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


#: A command whose strongest spectral line holds at least this share of its variance is periodic.
PERIODIC_SHARE = 0.5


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

