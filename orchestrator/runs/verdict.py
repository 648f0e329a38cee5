"""The verdict of a run: what happened, by the scenario's criterion, and why (docs/results.md,
"Verdict"). One of :data:`CATEGORIES`:

* ``converged``: every UAV's position error below ``run.tolerance`` and its command std. dev.
  below ``run.oscillation_tolerance`` over the verdict window;
* ``oscillating``: a UAV's commands fluctuate beyond ``run.oscillation_tolerance``: a limit
  cycle (periodic: its frequency, :func:`command_spectrum_peak`), or an aperiodic fluctuation
  (lost or late packets) while every error outside the tolerance is steady;
* ``steady offset``: the commands are steady and every UAV outside the tolerance holds its
  error: its mean over the window's last quarter is within :data:`DRIFT_SHARE` of its size of
  its mean over the first quarter: a constant offset, its size, and what the model predicts for
  it (:mod:`uavform.orchestrator.analysis.steady_offset`) with the residual;
* ``not settled``: no limit cycle, but an error outside the tolerance still drifting more than
  that: the transient had not ended when the run did (its commands may still be large: they
  are the transient's);
* ``diverged``: the flight stopped on an error bound (status ``diverged``);
* ``interrupted``: the flight was stopped (Ctrl-C, SIGTERM) before its end: no verdict on the
  physics.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from uavform.orchestrator.scenario import RunSpec

if TYPE_CHECKING:
    from uavform.orchestrator.analysis.steady_offset import SteadyPrediction

#: The verdict categories (module docstring), in the order of the sweep figures' legend.
CATEGORIES = ("converged", "steady offset", "oscillating", "not settled", "diverged", "interrupted")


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


#: A command whose strongest spectral line holds at least this share of its variance, at a
#: frequency of at least MIN_CYCLES periods in the window, is periodic: a limit cycle. Fewer
#: periods are a trend (a transient's smooth commands put their variance in the lowest lines:
#: measured on the paper's scenario flown 3 s, a share of 0.5 or more at 1/3-2/3 Hz).
PERIODIC_SHARE = 0.5
MIN_CYCLES = 3.0
#: An error is steady over the window when its mean moved by at most this share of its size
#: (``position_error_drift_window`` <= DRIFT_SHARE * ``steady_offset_window``). Measured on the
#: paper's scenario with a 0.1 s delay (offset 0.25 m once settled): at 60 s the UAVs' errors
#: drift 1.1-3.5 % of their offsets over the last 10 s; at 40 s (still 20 % above it) 11-26 %;
#: with no delay at 45 s (the tail of the transient) 84-87 %.
DRIFT_SHARE = 0.1


@dataclass(frozen=True)
class Verdict:
    """What a run did (``category``, one of :data:`CATEGORIES`), by :class:`Criterion`, with
    the worst UAV's numbers, the frequency (Hz) of a limit cycle when one UAV's command
    oscillates periodically beyond the oscillation tolerance (:func:`command_spectrum_peak`),
    and, when not converged, a one-line reason. A steady offset carries its size (the largest
    UAV's mean error over the window, m), that UAV's predicted offset (m; None: no prediction)
    and the largest residual between the measured mean errors and the predicted ones (m), with
    the causes the prediction counts."""

    converged: bool
    criterion: Criterion
    worst_position_error: float | None
    worst_position_error_uav: int | None
    worst_command_std: float | None
    worst_command_std_uav: int | None
    limit_cycle_hz: float | None
    reason: str
    category: str = "converged"
    steady_offset: float | None = None
    steady_offset_uav: int | None = None
    predicted_offset: float | None = None
    offset_residual: float | None = None
    prediction: dict[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        """The ``verdict`` object of ``run.json`` (m, m/s^2, s, Hz)."""
        return {
            "converged": self.converged, "category": self.category, "window": self.criterion.window,
            "tolerance": self.criterion.tolerance,
            "oscillation_tolerance": self.criterion.oscillation_tolerance,
            "worst_position_error": self.worst_position_error,
            "worst_position_error_uav": self.worst_position_error_uav,
            "worst_command_std": self.worst_command_std,
            "worst_command_std_uav": self.worst_command_std_uav,
            "limit_cycle_hz": self.limit_cycle_hz,
            "steady_offset": self.steady_offset, "steady_offset_uav": self.steady_offset_uav,
            "predicted_offset": self.predicted_offset, "offset_residual": self.offset_residual,
            "prediction": self.prediction,
            "reason": self.reason,
        }

    def line(self, status: str) -> str:
        """How a flight of ``status`` ended, in words (:func:`verdict_line`)."""
        return verdict_line(status, self.as_dict())


def category_of(judged: Mapping[str, Any]) -> str:
    """The category of a ``run.json`` verdict; a verdict written before the categories (no
    ``category``) is ``converged`` or ``not converged``."""
    category = judged.get("category")
    if isinstance(category, str) and category in CATEGORIES:
        return category
    return "converged" if judged.get("converged") else "not converged"


def verdict_line(status: str, judged: Mapping[str, Any] | None) -> str:
    """How a flight of ``status`` ended, from its ``run.json`` verdict: ``completed,
    converged``, ``completed, <category> (<reason>)``, or ``<status> (<reason>)`` when the
    category is the status (diverged, interrupted); ``<status>, no verdict`` without one."""
    if judged is None:
        return f"{status}, no verdict"
    category, reason = category_of(judged), str(judged.get("reason") or "")
    head = status if category == status else f"{status}, {category}"
    return f"{head} ({reason})" if reason else head


def verdict(summary: pd.DataFrame, status: str, message: str, criterion: Criterion,
            prediction: SteadyPrediction | None = None) -> Verdict:
    """The run's verdict from its ``summary`` (:func:`summary_table`), how the flight ended and
    the ``prediction`` of its steady offsets (None: not predicted).

    The category (module docstring) from the flight's status and, for a completed flight, every
    UAV's ``max_position_error_window`` against ``criterion.tolerance``, ``command_std_window``
    against ``criterion.oscillation_tolerance`` and ``position_error_drift_window`` (how far the
    error's mean moves over the window) against :data:`DRIFT_SHARE` of ``steady_offset_window``. The reason
    names the worst violation of the category (largest ratio to its bound) or why the flight
    stopped.
    """
    if summary.empty:  # no step was logged (interrupted before the first): nothing to judge but how it ended
        category = "diverged" if status == "diverged" else "interrupted"
        return Verdict(converged=False, criterion=criterion, worst_position_error=None, worst_position_error_uav=None,
                       worst_command_std=None, worst_command_std_uav=None, limit_cycle_hz=None,
                       reason=f"{message or status}; no step was logged", category=category)
    by_uav = summary.set_index("uav")
    err, std = by_uav["max_position_error_window"], by_uav["command_std_window"]
    peak_share, peak_hz = by_uav["command_peak_share_window"], by_uav["command_peak_frequency_window"]
    periodic_line = (peak_share >= PERIODIC_SHARE) & (peak_hz * criterion.window >= MIN_CYCLES)
    cycling = (std >= criterion.oscillation_tolerance) & periodic_line
    limit_cycle_hz = float(peak_hz[std[cycling].idxmax()]) if cycling.any() else None

    def worst(values: pd.Series) -> tuple[float | None, int | None]:
        finite = values[np.isfinite(values)]
        if finite.empty:
            return None, None
        uav = int(finite.idxmax())
        return float(finite[uav]), uav

    worst_err, worst_err_uav = worst(err)
    worst_std, worst_std_uav = worst(std)
    offset: dict[str, Any] = {}
    w = f"{criterion.window:g}"
    if status != "completed":
        category = "diverged" if status == "diverged" else "interrupted"
        reason = message or status
    else:
        outside = [u for u in err.index if not err[u] < criterion.tolerance]
        wobbling = [u for u in std.index if not std[u] < criterion.oscillation_tolerance]
        drift = by_uav.get("position_error_drift_window", pd.Series(np.nan, index=by_uav.index))
        moving = [u for u in outside if not drift[u] <= DRIFT_SHARE * by_uav["steady_offset_window"][u]]
        periodic = [u for u in wobbling if periodic_line[u]]
        if periodic:
            category, reason = "oscillating", _worst_oscillation(periodic, std, peak_share, peak_hz, periodic_line,
                                                                 criterion)
        elif moving:
            u = max(moving, key=lambda u: err[u] if np.isfinite(err[u]) else np.inf)
            category = "not settled"
            reason = (f"UAV {u}: position error up to {err[u]:.3g} m over the last {w} s >= {criterion.tolerance:g} m, "
                      f"still drifting {drift[u]:.3g} m (not settled)")
        elif wobbling:
            category, reason = "oscillating", _worst_oscillation(wobbling, std, peak_share, peak_hz, periodic_line,
                                                                 criterion)
        elif outside:
            category = "steady offset"
            offset = _steady_offset(by_uav, outside, prediction)
            reason = _offset_reason(offset, w)
        else:
            category, reason = "converged", ""
        failing = set(outside) | set(wobbling)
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
                   limit_cycle_hz=limit_cycle_hz, reason=reason, category=category,
                   steady_offset=offset.get("size"), steady_offset_uav=offset.get("uav"),
                   predicted_offset=offset.get("predicted"), offset_residual=offset.get("residual"),
                   prediction=offset.get("prediction"))


def _worst_oscillation(uavs: list[Any], std: pd.Series, peak_share: pd.Series, peak_hz: pd.Series,
                       periodic: pd.Series, criterion: Criterion) -> str:
    """The reason of an oscillating run: the UAV whose command std exceeds its bound the most
    (``periodic``: whose command is a limit cycle, by UAV)."""
    u = max(uavs, key=lambda u: std[u] if np.isfinite(std[u]) else np.inf)
    share, hz, w = peak_share[u], peak_hz[u], f"{criterion.window:g}"
    kind = (f"sustained oscillation: a limit cycle at {hz:.3g} Hz, {share:.0%} of the command's variance in one "
            f"spectral line" if periodic[u] else
            f"aperiodic command fluctuation, {share:.0%} of its variance in the strongest spectral line")
    return (f"UAV {u}: command std {std[u]:.3g} m/s^2 over the last {w} s >= {criterion.oscillation_tolerance:g} "
            f"m/s^2 ({kind})")


def _steady_offset(by_uav: pd.DataFrame, outside: list[Any], prediction: SteadyPrediction | None) -> dict[str, Any]:
    """The steady offset of a run: the largest mean error over the window among the UAVs
    ``outside`` the tolerance (``size`` m, its ``uav``), that UAV's ``predicted`` offset (m) and
    the largest ``residual`` |mean error - predicted| over every UAV (m), when ``prediction``
    is given and the summary has the mean errors per axis."""
    size = by_uav["steady_offset_window"]
    uav = max(outside, key=lambda u: size[u] if np.isfinite(size[u]) else np.inf)
    found: dict[str, Any] = {"size": float(size[uav]), "uav": int(uav)}
    axes = [c for c in ("mean_ex_window", "mean_ey_window", "mean_ez_window") if c in by_uav]
    if prediction is None or not axes:
        return found
    predicted = {int(u): np.asarray(prediction.offset(int(u)), dtype=float)[:len(axes)] for u in by_uav.index}
    residuals = [float(np.linalg.norm(by_uav.loc[u, axes].to_numpy(dtype=float) - predicted[int(u)]))
                 for u in by_uav.index]
    return {**found, "predicted": float(np.linalg.norm(predicted[int(uav)])), "residual": max(residuals),
            "prediction": prediction.as_dict()}


def _offset_reason(offset: dict[str, Any], window: str) -> str:
    """The reason of a steady offset: its size, and the prediction with its residual."""
    text = f"UAV {offset['uav']}: a steady offset of {offset['size']:.3g} m over the last {window} s"
    if offset.get("predicted") is None:
        return text
    causes = offset["prediction"]["causes"]
    why = "; ".join(offset["prediction"]["unpredicted"])
    if causes:
        text += (f", predicted {offset['predicted']:.3g} m from {' and '.join(causes)} (largest residual "
                 f"{offset['residual']:.3g} m)")
    else:
        text += f", none predicted{f' ({why})' if why else ''}"
    return text
