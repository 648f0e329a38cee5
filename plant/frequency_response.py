"""Describing functions of the plant's acceleration tracking, measured on the FMU.

The formation law (Eq. 4) treats every UAV as a double integrator (Eq. 1): the realised
horizontal acceleration must follow the commanded one much faster than the formation loop
moves. This module measures how well the FMU does that, by sinusoidal commands and a fitted
first harmonic (a describing function, since the inner loops are nonlinear and the result
depends on the amplitude).

Measurement of one point (axis x or y, amplitude A in m/s^2, frequency w in rad/s): the FMU
starts in hover and is stepped at the communication step ``h`` (10 ms by default) with the
command ``A cos(w t_k)`` sampled at ``t_k = k h`` and held over each step, exactly as the
co-simulation master drives it. (A cosine from rest makes the velocity swing about zero, so
drag does not pile up a mean speed.) After ``settle`` seconds (the inner loops settle in well
under one), the velocity of the same axis (ENU world frame) sampled at the communication
points over whole periods (at least one, and at least 2 s) is fitted by least squares with
``c0 + c1 t + a cos(w t) + b sin(w t)`` (the constant and the trend take up the velocity
offset that the start leaves); the realised
acceleration's first harmonic is ``j w (a - j b)``. The describing function is its ratio to
the phasor of the continuous command ``A cos(w t)``, so the sample-and-hold's half-step delay
counts as lag.

Limit cycles: after the sinusoid the command is held at zero for ``rest`` seconds; the
standard deviation of the realised acceleration (finite differences of the velocity) over
the last half of that rest is ``residual``, which must be tiny if the loops settle. The
harmonic distortion (RMS of the fit residual of the velocity, relative to the fundamental's
RMS) shows how far the response is from a sinusoid.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from uavform.plant.fmu_runner import ExtractedFMU, PlantInstance
from uavform.plant.responses import AMPLITUDES, FREQUENCIES  # the acceptance table's grid
from uavform.plant.tiltrotor import INNER_STEP, PARAMETERS

__all__ = [
    "AMPLITUDES",
    "FREQUENCIES",
    "TARGETS",
    "ResponsePoint",
    "TrackingTargets",
    "describing_function",
    "linear_response",
    "measure_point",
]


@dataclass(frozen=True)
class TrackingTargets:
    """What "fast enough for the formation law" means, for every amplitude.

    ``max_lag_deg`` at ``lag_omega`` (rad/s); the gain within ``[gain_min, gain_max]`` at
    every measured frequency; the acceleration std after the command stops below
    ``max_residual`` (m/s^2, no limit cycle).
    """

    lag_omega: float = 20.0
    max_lag_deg: float = 30.0
    gain_min: float = 0.8
    gain_max: float = 1.25
    max_residual: float = 1e-3


TARGETS = TrackingTargets()


@dataclass(frozen=True)
class ResponsePoint:
    """One describing-function point: command ``amplitude`` (m/s^2) at ``omega`` (rad/s).

    ``gain`` and ``phase_deg`` (negative = lag) of the realised acceleration's first harmonic
    relative to the continuous command; ``distortion`` relative; ``residual`` (m/s^2) the
    acceleration std once the command is back at zero; ``peak_tilt`` (rad) the largest tilt
    angle reached.
    """

    axis: str
    amplitude: float
    omega: float
    gain: float
    phase_deg: float
    distortion: float
    residual: float
    peak_tilt: float

    @property
    def lag_deg(self) -> float:
        """Phase lag in degrees (positive = the response is late)."""
        return -self.phase_deg


def measure_point(fmu: ExtractedFMU, axis: str, amplitude: float, omega: float, *, h: float = 0.01,
                  settle: float = 2.0, periods: int = 1, rest: float = 2.0, min_fit: float = 2.0,
                  parameters: Mapping[str, float] | None = None) -> ResponsePoint:
    """Measure one point (see the module docstring); ``axis`` is ``"x"`` or ``"y"`` (ENU).

    ``settle`` (s) before the fit, which covers whole periods, at least ``periods`` and at
    least ``min_fit`` seconds; ``rest`` (s) of zero command after it (the limit-cycle test).
    """
    if axis not in ("x", "y"):
        raise ValueError(f"axis must be 'x' or 'y', got {axis!r}")
    if not (amplitude > 0 and omega > 0 and h > 0):
        raise ValueError(f"amplitude, omega and h must be > 0, got {amplitude}, {omega}, {h}")
    period = 2 * math.pi / omega
    n_fit_periods = max(periods, math.ceil(min_fit / period))
    t_fit0 = settle
    t_end = t_fit0 + n_fit_periods * period
    n_drive = int(math.ceil(t_end / h))
    n_rest = int(round(rest / h))
    command, speed = f"a{axis}_cmd", f"v{axis}"
    names = [speed, "alpha1", "alpha2", "alpha3", "alpha4"]
    uav = PlantInstance(fmu, "frequency-response", parameters, {command: amplitude})
    try:
        rows = np.empty((n_drive + n_rest + 1, len(names)))
        # Calls bound once (as the master's): a point is thousands of steps (62.8 s at 0.1 rad/s),
        # and a lookup by name per step cost a third of the step.
        sample, u = np.empty(len(names)), np.zeros(1)
        read, write = uav.output_reader(names, sample), uav.input_writer((command,), u)
        read()
        rows[0] = sample
        for k in range(n_drive + n_rest):
            u[0] = amplitude * math.cos(omega * k * h) if k < n_drive else 0.0
            write()
            uav.step(h)
            read()
            rows[k + 1] = sample
    finally:
        uav.close()
    t = np.arange(len(rows)) * h
    v = rows[:, 0]
    fit = (t >= t_fit0) & (t <= t_end + 1e-12)
    tf = t[fit]
    basis = np.column_stack([np.ones_like(tf), tf - tf[0], np.cos(omega * tf), np.sin(omega * tf)])
    coef, *_ = np.linalg.lstsq(basis, v[fit], rcond=None)
    a, b = coef[2], coef[3]
    harmonic = 1j * omega * complex(a, -b)   # phasor of the realised acceleration
    G = harmonic / amplitude                  # command A cos(w t) has the phasor A
    fundamental_rms = abs(complex(a, -b)) / math.sqrt(2)
    residual_rms = float(np.sqrt(np.mean((v[fit] - basis @ coef) ** 2)))
    accel = np.diff(v) / h
    tail = accel[-max(2, n_rest // 2):]
    return ResponsePoint(
        axis=axis, amplitude=amplitude, omega=omega, gain=abs(G),
        phase_deg=math.degrees(math.atan2(G.imag, G.real)),
        distortion=residual_rms / fundamental_rms if fundamental_rms > 0 else math.inf,
        residual=float(np.std(tail)), peak_tilt=float(np.max(np.abs(rows[:, 1:]))),
    )


def describing_function(fmu: ExtractedFMU, *, axes: Iterable[str] = ("x", "y"),
                        amplitudes: Iterable[float] = AMPLITUDES,
                        frequencies: Iterable[float] = FREQUENCIES,
                        parameters: Mapping[str, float] | None = None,
                        h: float = 0.01) -> list[ResponsePoint]:
    """Every point of the table: axes x amplitudes x frequencies (see :func:`measure_point`)."""
    return [measure_point(fmu, axis, A, w, parameters=parameters, h=h)
            for axis in axes for A in amplitudes for w in frequencies]


def linear_response(omega: np.ndarray | float, parameters: Mapping[str, float] | None = None, *,
                    h: float = 0.01, axis: str = "x") -> np.ndarray:
    """Small-signal prediction of the describing function at ``omega`` (rad/s, >= 0): complex
    ``P(j omega)``, realised over commanded acceleration, as :func:`measure_point` defines it.

    Horizontal axes (``"x"``, ``"y"``): the tilt-reference filter
    ``w_f^2 / (s^2 + 2 zeta_f w_f s + w_f^2)`` (``tilt_ref_bandwidth``, ``tilt_ref_damping``
    from ``parameters``, else the model's defaults) times the hold of the communication step
    ``h`` (s), ``e^{-s h/2} sin(w h/2) / (w h/2)``, times half an inner step of delay (the inner
    loop's own sample-and-hold); the tilt loop tracks its filtered reference. Vertical axis
    (``"z"``, with ``alt_hold`` = 0, as a 3-D formation flies): the thrust follows at once, so
    only the two holds remain.
    """
    if axis not in ("x", "y", "z"):
        raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")
    if not h > 0:
        raise ValueError(f"the communication step h must be > 0 s, got {h!r}")
    w = np.asarray(omega, dtype=float)
    s = 1j * w
    hold = np.exp(-s * h / 2) * np.sinc(w * h / (2 * math.pi)) * np.exp(-s * INNER_STEP / 2)
    if axis == "z":
        return hold
    values = {p.name: p.default for p in PARAMETERS} | dict(parameters or {})
    wf, zeta = float(values["tilt_ref_bandwidth"]), float(values["tilt_ref_damping"])
    return wf**2 / (s**2 + 2 * zeta * wf * s + wf**2) * hold
