"""The linear prediction of the disturbance attenuation: the gain from Omega to z (Eq. 6 with a
plant response), its worst case, and the first-harmonic fit that measures it in a flight.

Per formation axis ``a`` (ENU world axes x, y and, for n = 3, z) UAV i's position error
``p~_i`` obeys, with the disturbance entering with the command (the paper's ``Bd = B``) and the
plant's acceleration response ``P_a(s)`` (realised over commanded acceleration, see
:class:`uavform.controller.margin.PlantResponse`; ``P_a = 1`` is the double integrator of Eq. 1),

    s^2 p~_i = P_a(s) (u_i + Omega_i),        xi~_i = [p~_i; v~_i] = [p~_i; s p~_i],

and the law of Eq. 5 (undelayed states) commands

    u = (Theta_N (x) Kr + L (x) Kc) xi~ = K(s) p~,
    K(s) = Theta_N (x) (Kr_p + s Kr_v) + L (x) (Kc_p + s Kc_v)          (nN x nN),

with ``Kr = [Kr_p, Kr_v]``, ``Kc = [Kc_p, Kc_v]`` (n x n position blocks in 1/s^2, velocity
blocks in 1/s). Stacking ``P(s) = I_N (x) diag(P_1, ..., P_n)``:

    p~ = (s^2 I - P K)^-1 P Omega,
    z  = (I_N (x) C) xi~ + (I_N (x) D) u + (I_N (x) Dd) Omega
       = [I_N (x) (C_p + s C_v) + (I_N (x) D) K] p~ + (I_N (x) Dd) Omega  =: G(s) Omega,

where ``C = [C_p, C_v]`` (2n x n each) and ``u`` is the law's command (without Omega). Nothing
assumes that the weights or the gains decouple the axes. With ``P = 1`` this is the transfer
function ``C_cl (s I - A_cl)^-1 B_cl + D_cl`` of the closed loop of Eq. 6
(:func:`uavform.controller.closed_loop.closed_loop`), whose H-infinity norm the LMI of
Theorem 1 bounds by gamma.

A sinusoidal disturbance ``Omega(t) = Re(W e^{j w t})`` (W complex, nN) leaves, once the
transients have died out, ``z(t) = Re(G(j w) W e^{j w t})``; the worst direction at ``w`` is the
right singular vector of ``sigma_max(G(j w))`` (:func:`worst_case`). Phasor convention here and
in :func:`first_harmonic`: ``Re(X e^{j w t}) = |X| cos(w t + arg X) = |X| sin(w t + arg X + pi/2)``.

Vectors are stacked per UAV (UAV 1 first), each UAV's entries in axis order: Omega is nN
(m/s^2), z is 2nN (UAV i's ``z_i`` is 2n, in the units of the weights). Frequencies in rad/s,
time in s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar
from uavform.controller.closed_loop import closed_loop
from uavform.controller.graph import CommGraph
from uavform.controller.margin import IDEAL, PlantResponse
from uavform.controller.model import DesignWeights

__all__ = [
    "MIN_SAMPLES_PER_PERIOD",
    "WorstCase",
    "disturbance_response",
    "first_harmonic",
    "measured_gain",
    "peak_gain",
    "sine_terms",
    "worst_case",
]

#: :func:`first_harmonic` refuses fewer samples per period (and, at w = 0, fewer samples).
MIN_SAMPLES_PER_PERIOD = 8
#: :func:`peak_gain`'s grid: points per decade and decades below ``top``.
PEAK_GRID_PER_DECADE = 100
PEAK_GRID_DECADES = 5.0
#: A matrix ``s^2 I - P K`` with a larger condition number counts as singular.
_SINGULAR_COND = 1e13


def _gains(weights: DesignWeights, Kr: np.ndarray, Kc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n, m = weights.n, weights.m
    out = []
    for name, K in (("Kr", Kr), ("Kc", Kc)):
        K = np.asarray(K, dtype=float)
        if K.shape != (n, m):
            raise ValueError(f"{name} must be {n} x {m} (n x {m // n}n with n = {n} from the weights), got shape {K.shape}")
        if not np.all(np.isfinite(K)):
            raise ValueError(f"{name} has non-finite entries")
        out.append(K)
    return out[0], out[1]


def _responses(responses: Sequence[PlantResponse] | PlantResponse, n: int) -> list[PlantResponse]:
    listed = [responses] * n if isinstance(responses, PlantResponse) else list(responses)
    if len(listed) != n or not all(isinstance(r, PlantResponse) for r in listed):
        raise ValueError(f"give one plant response or one per axis ({n}), got {len(listed)}")
    return listed


def disturbance_response(graph: CommGraph, weights: DesignWeights, Kr: np.ndarray, Kc: np.ndarray,
                         omega: np.ndarray, responses: Sequence[PlantResponse] | PlantResponse = IDEAL,
                         ) -> np.ndarray:
    """Frequency response ``G(j w)`` from Omega (nN, m/s^2, stacked per UAV, n ENU axes each) to
    z (2nN), shape ``(len(omega), 2nN, nN)``, complex (module docstring).

    ``omega``: rad/s, finite, >= 0 (w = 0 allowed); ``Kr``, ``Kc``: n x 2n on ``[p~; v~]``;
    ``responses``: the plant response of every axis, or one per axis (n). ValueError for bad
    shapes or when ``s^2 I - P K`` is singular at a frequency (a closed-loop pole on the axis,
    or at w = 0 no position feedback)."""
    n, N = weights.n, graph.N
    Kr, Kc = _gains(weights, Kr, Kc)
    per_axis = _responses(responses, n)
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    if w.ndim != 1 or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"omega must be a 1-D array of finite frequencies >= 0 rad/s, got {np.asarray(omega)!r}")
    if weights.integral:
        return _integral_response(graph, weights, Kr, Kc, w, per_axis)
    I_N, Theta, L = np.eye(N), graph.Theta, graph.L
    Kp = np.kron(Theta, Kr[:, :n]) + np.kron(L, Kc[:, :n])   # nN x nN, 1/s^2
    Kv = np.kron(Theta, Kr[:, n:]) + np.kron(L, Kc[:, n:])   # nN x nN, 1/s
    Cp, Cv = np.kron(I_N, weights.C[:, :n]), np.kron(I_N, weights.C[:, n:])   # 2nN x nN
    Dk, Ddk = np.kron(I_N, weights.D), np.kron(I_N, weights.Dd)
    s = (1j * w)[:, None, None]
    K = Kp + s * Kv                                           # (F, nN, nN)
    T = _positions(w, s, K, per_axis, N)                     # p~ = T Omega
    return (Cp + s * Cv + Dk @ K) @ T + Ddk


def _positions(w: np.ndarray, s: np.ndarray, K: np.ndarray, per_axis: list[PlantResponse], N: int) -> np.ndarray:
    """``T(j w) = (s^2 I - P K)^-1 P`` (F, nN, nN) with ``p~ = T Omega``: ``K`` (F, nN, nN) the
    law's K(s), ``P`` the plant response of each axis repeated per UAV (UAV-major, axes inside).
    ValueError when ``s^2 I - P K`` is singular at a frequency of ``w`` (rad/s)."""
    nN = K.shape[-1]
    P = np.tile(np.stack([r(w) for r in per_axis], axis=-1), (1, N))   # (F, nN)
    M = s**2 * np.eye(nN) - P[:, :, None] * K
    cond = np.linalg.cond(M)
    bad = ~(np.isfinite(cond) & (cond < _SINGULAR_COND))
    if np.any(bad):
        where = float(w[np.flatnonzero(bad)[0]])
        raise ValueError(f"s^2 I - P K is singular at w = {where:.6g} rad/s (condition number "
                         f"{cond[np.flatnonzero(bad)[0]]:.3g}): no unique response to Omega there")
    return np.linalg.solve(M, P[:, None, :] * np.eye(nN))


def _integral_response(graph: CommGraph, weights: DesignWeights, Kr: np.ndarray, Kc: np.ndarray, w: np.ndarray,
                       per_axis: list[PlantResponse]) -> np.ndarray:
    """:func:`disturbance_response` with integral action: gains ``[K_q, K_p, K_v]`` (n x 3n) and
    the state ``[q~; p~; v~]`` with ``q~ = p~ / s``, so ``K(s) = Theta (x) (Kr_q / s + Kr_p + s Kr_v)
    + L (x) (...)`` and ``z = (C_q / s + C_p + s C_v + D K) p~``. At w = 0, where ``p~ -> 0`` but
    ``q~`` does not, the closed loop of Eq. 6 on the integral model gives ``G(0) = -C A^-1 B + D``
    (the plant's DC gain must be 1, as every response here has: checked)."""
    n, N = weights.n, graph.N
    I_N, Theta, L = np.eye(N), graph.Theta, graph.L

    def block(k: int) -> np.ndarray:
        return np.kron(Theta, Kr[:, k * n:(k + 1) * n]) + np.kron(L, Kc[:, k * n:(k + 1) * n])

    Kq, Kp, Kv = block(0), block(1), block(2)
    Cq, Cp, Cv = (np.kron(I_N, weights.C[:, k * n:(k + 1) * n]) for k in range(3))
    Dk, Ddk = np.kron(I_N, weights.D), np.kron(I_N, weights.Dd)
    out = np.zeros((len(w), weights.m * N, n * N), dtype=complex)
    dc = w == 0
    if dc.any():
        if not all(abs(complex(r(np.array([0.0]))[0]) - 1.0) < 1e-9 for r in per_axis):
            raise ValueError("with integral action the DC response needs plant responses of unit DC gain")
        loop = closed_loop(graph, weights, Kr, Kc)
        try:
            out[dc] = -loop.C @ np.linalg.solve(loop.A, loop.B) + loop.D
        except np.linalg.LinAlgError:
            raise ValueError("the closed loop with integral action has no DC response (A is singular)") from None
    if (~dc).any():
        wf = w[~dc]
        s = (1j * wf)[:, None, None]
        K = Kq / s + Kp + s * Kv
        out[~dc] = (Cq / s + Cp + s * Cv + Dk @ K) @ _positions(wf, s, K, per_axis, N) + Ddk
    return out


@dataclass(frozen=True)
class WorstCase:
    """The worst disturbance direction at one frequency.

    ``omega`` (rad/s); ``gain`` = sigma_max(G(j w)); ``direction`` (nN, complex, unit 2-norm):
    the right singular vector of sigma_max, its phase normalised so that its largest-magnitude
    entry is real and positive (at w = 0 the vector is real: zero imaginary parts); ``output``
    (2nN, complex): ``G(j w) direction``, the phasor of z for ``Omega(t) = Re(direction e^{j w t})``,
    of 2-norm ``gain``. When sigma_max is repeated (for example x and y with the same gains and
    weights) the worst directions form a subspace; this is the one the SVD returns."""

    omega: float
    gain: float
    direction: np.ndarray
    output: np.ndarray


def _normalised(v: np.ndarray) -> np.ndarray:
    k = int(np.argmax(np.abs(v)))
    return v * (np.conj(v[k]) / abs(v[k]))


def worst_case(graph: CommGraph, weights: DesignWeights, Kr: np.ndarray, Kc: np.ndarray,
               omega: Sequence[float], responses: Sequence[PlantResponse] | PlantResponse = IDEAL,
               ) -> list[WorstCase]:
    """:class:`WorstCase` at each frequency of ``omega`` (rad/s, >= 0); arguments as for
    :func:`disturbance_response`. At w = 0 the real part of ``G(0)`` is used (a real plant has
    a real ``P(0)``)."""
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    G = disturbance_response(graph, weights, Kr, Kc, w, responses)
    cases = []
    for wk, Gk in zip(w, G):
        if wk == 0:
            Gk = Gk.real.astype(complex)
        _, sv, Vh = np.linalg.svd(Gk)
        v = _normalised(Vh[0].conj())
        if wk == 0:
            v = (v.real + 0.0).astype(complex)   # + 0.0: no negative zeros
            v /= np.linalg.norm(v)
        v.setflags(write=False)
        out = Gk @ v
        out.setflags(write=False)
        cases.append(WorstCase(float(wk), float(sv[0]), v, out))
    return cases


def peak_gain(graph: CommGraph, weights: DesignWeights, Kr: np.ndarray, Kc: np.ndarray,
              responses: Sequence[PlantResponse] | PlantResponse = IDEAL, *, top: float = 100.0,
              ) -> tuple[float, float]:
    """``(sup_w sigma_max(G(j w)), the w where it is reached)`` (rad/s) over ``[0, top]``.

    A logarithmic grid (:data:`PEAK_GRID_PER_DECADE` points per decade over
    :data:`PEAK_GRID_DECADES` decades below ``top``, and w = 0); each of the three largest
    local maxima is refined by a bounded scalar maximisation over log w between its grid
    neighbours. With the ideal plant this is the H-infinity norm of Eq. 6 when the peak lies
    below ``top``; past ``top`` the gain tends to ``sigma_max(I_N (x) Dd)``."""
    if not (math.isfinite(top) and top > 0):
        raise ValueError(f"top must be a finite frequency > 0 rad/s, got {top!r}")
    count = int(PEAK_GRID_DECADES * PEAK_GRID_PER_DECADE) + 1
    grid = np.concatenate([[0.0], np.geomspace(top * 10.0 ** -PEAK_GRID_DECADES, top, count)])
    gains = np.linalg.norm(disturbance_response(graph, weights, Kr, Kc, grid, responses), ord=2, axis=(1, 2))

    def smax(log_w: float) -> float:
        G = disturbance_response(graph, weights, Kr, Kc, np.array([math.exp(log_w)]), responses)[0]
        return float(np.linalg.norm(G, 2))

    best = (float(gains[0]), 0.0)
    padded = np.concatenate([[-np.inf], gains, [-np.inf]])
    peaks = np.flatnonzero((padded[1:-1] >= padded[:-2]) & (padded[1:-1] >= padded[2:]))
    for i in peaks[np.argsort(gains[peaks])[::-1][:3]]:
        if gains[i] > best[0]:
            best = (float(gains[i]), float(grid[i]))
        if i == 0:
            continue
        lo = grid[max(i - 1, 1)]
        hi = grid[min(i + 1, len(grid) - 1)]
        if hi <= lo:
            continue
        res = minimize_scalar(lambda x: -smax(x), bounds=(math.log(lo), math.log(hi)), method="bounded",
                              options={"xatol": 1e-10})
        if -res.fun > best[0]:
            best = (float(-res.fun), float(math.exp(res.x)))
    return best


def _window(t: np.ndarray, x: np.ndarray, omega: float, settle: float) -> tuple[np.ndarray, np.ndarray, int]:
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.ndim != 1 or len(t) < 2 or x.shape[:1] != t.shape or x.ndim > 2:
        raise ValueError(f"t must be 1-D (length >= 2) and x shaped (len(t),) or (len(t), m), "
                         f"got {t.shape} and {x.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
        raise ValueError("t must be finite and strictly increasing")
    if not (math.isfinite(omega) and omega >= 0 and math.isfinite(settle)):
        raise ValueError(f"omega must be finite and >= 0 rad/s and settle finite, got {omega!r}, {settle!r}")
    t_end = float(t[-1])
    span = t_end - settle
    if omega == 0:
        keep = t >= settle - 1e-9 * max(1.0, abs(settle))
        if keep.sum() < MIN_SAMPLES_PER_PERIOD:
            raise ValueError(f"only {int(keep.sum())} samples in [settle, t_end] = [{settle:.6g}, {t_end:.6g}] s, "
                             f"need {MIN_SAMPLES_PER_PERIOD} for a mean")
        return t[keep], x[keep], 0
    period = 2 * math.pi / omega
    periods = math.floor(span / period + 1e-9)
    if periods < 1:
        raise ValueError(f"not one whole period ({period:.6g} s at {omega:.6g} rad/s) fits in "
                         f"[settle, t_end] = [{settle:.6g}, {t_end:.6g}] s")
    start = t_end - periods * period
    keep = t >= start - 1e-9 * max(1.0, abs(start))
    per_period = (int(keep.sum()) - 1) / periods
    if per_period < MIN_SAMPLES_PER_PERIOD:
        raise ValueError(f"{per_period:.3g} samples per period ({period:.6g} s at {omega:.6g} rad/s) in "
                         f"[{start:.6g}, {t_end:.6g}] s, need {MIN_SAMPLES_PER_PERIOD}")
    return t[keep], x[keep], periods


def first_harmonic(t: np.ndarray, x: np.ndarray, omega: float, *, settle: float) -> np.ndarray:
    """The phasor X (complex, one per column of ``x``; 0-d for 1-D ``x``) with
    ``x(t) ~ c + Re(X e^{j omega t})``: linear least squares (numpy.linalg.lstsq) on
    ``[1, cos(omega t), sin(omega t)]``, ``X = a - j b`` for ``a cos + b sin``, over the largest
    whole number of periods ``2 pi / omega`` that fits in ``[settle, t_end]``, the window
    ending at the last sample. ``omega = 0``: the mean over ``[settle, t_end]`` (real).

    ``t`` (s, increasing), ``x`` shaped ``(len(t),)`` or ``(len(t), m)``, ``omega`` rad/s.
    ValueError when not one whole period fits or a period has fewer than
    :data:`MIN_SAMPLES_PER_PERIOD` samples."""
    tw, xw, periods = _window(t, x, omega, settle)
    if periods == 0:
        return np.asarray(xw.mean(axis=0))
    basis = np.column_stack([np.ones_like(tw), np.cos(omega * tw), np.sin(omega * tw)])
    coef, *_ = np.linalg.lstsq(basis, xw, rcond=None)
    return np.asarray(coef[1] - 1j * coef[2])


def measured_gain(t: np.ndarray, z: np.ndarray, omega_signal: np.ndarray, omega: float, *,
                  settle: float) -> float:
    """``||Z|| / ||W||``: the 2-norms of the fitted phasor vectors (:func:`first_harmonic`) of
    ``z`` (columns, e.g. the 2nN outputs) and of the applied disturbance ``omega_signal``
    (columns, nN, m/s^2), both sampled at ``t`` (s); ``omega`` (rad/s) = 0: the ratio of the
    mean vectors' norms. ValueError when the disturbance's phasor is zero."""
    Z = np.atleast_1d(first_harmonic(t, z, omega, settle=settle))
    W = np.atleast_1d(first_harmonic(t, omega_signal, omega, settle=settle))
    w_norm = float(np.linalg.norm(W))
    if not w_norm > 0:
        raise ValueError(f"the applied disturbance has no component at {omega:.6g} rad/s in the window")
    return float(np.linalg.norm(Z)) / w_norm


def sine_terms(case: WorstCase, amplitude: float, n: int) -> list[tuple[int, tuple[float, ...], tuple[float, ...]]]:
    """Per UAV (1-based id): the amplitudes ``A_a`` (m/s^2, >= 0) and phases ``phi_a`` (rad, in
    [-pi, pi]) per ENU axis for which ``A_a sin(w t + phi_a)`` realises
    ``Omega(t) = Re(amplitude * v e^{j w t})`` with ``v = case.direction`` and ``w = case.omega``:
    since ``Re(v e^{j w t}) = |v| cos(w t + arg v) = |v| sin(w t + arg v + pi/2)``,
    ``A_a = amplitude |v_a|`` and ``phi_a = arg v_a + pi/2``. ``t`` is the time origin of the
    phasors (for a disturbance ``sin(w (t - start))`` shift the phases by ``w start``).

    At w = 0 (DC) the phases are 0 and the amplitudes carry the sign: the step form
    ``A_a = amplitude v_a`` (v real). ``amplitude`` (m/s^2) finite and > 0; ``n``: axes per UAV."""
    if not (math.isfinite(amplitude) and amplitude > 0):
        raise ValueError(f"amplitude must be finite and > 0 m/s^2, got {amplitude!r}")
    v = np.asarray(case.direction)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1 or v.ndim != 1 or len(v) % n:
        raise ValueError(f"n must be a positive integer dividing the direction's length {v.shape}, got {n!r}")
    terms = []
    for i in range(len(v) // n):
        vi = v[i * n:(i + 1) * n]
        if case.omega == 0:
            amps = tuple(float(amplitude * x) for x in vi.real)
            phases = (0.0,) * n
        else:
            amps = tuple(float(amplitude * abs(x)) for x in vi)
            phases = tuple(float(math.remainder(np.angle(x) + math.pi / 2, 2 * math.pi)) for x in vi)
        terms.append((i + 1, amps, phases))
    return terms
