"""Delay margin of the formation law (Eq. 4) under a uniform communication delay.

Every received state (neighbour and leader) is ``tau`` seconds old; the own state is not.
Linearised, per formation axis (ENU x, y and, for n = 3, z), with the plant's acceleration
response ``P(s)`` (realised over commanded acceleration; ``P = 1`` is the double integrator
of Eq. 1), UAV i's position error obeys

    s^2 p_i = P(s) u_i,   u_i = (theta_i kr(s) + d_i kc(s)) p_i - e^{-s tau} sum_j w_ij kc(s) p_j

with ``kr(s) = kr_p + kr_v s`` and ``kc(s) = kc_p + kc_v s`` the axis's entries of Kr and Kc
(position 1/s^2, velocity 1/s) and ``d_i = sum_j w_ij``. The axes decouple because Kr and Kc
act on each axis alone (their n x n position and velocity blocks are diagonal, which is
checked). The leader's delayed state enters as a known signal (it shifts the steady state,
:mod:`uavform.controller.delay`), not through the loop, so it does not change stability.

The characteristic matrix is ``Delta(s, tau) = M(s) + e^{-s tau} N(s)`` with the diagonal
``M = s^2 I - P (Theta kr + D kc)`` (own state, undelayed) and ``N = P kc W`` (received).
On ``s = j w`` a root needs ``M + z N`` singular with ``z = e^{-j w tau}``, i.e. ``1/z``
an eigenvalue ``mu`` of ``-M^-1 N`` with ``|mu| = 1``. The exact method (no Pade):

1. crossing frequencies: every ``w_c > 0`` where a modulus ``|mu_k(w)|`` (sorted) passes 1,
   bracketed on a logarithmic grid from 0 to the high-frequency limit (below) and refined by
   :func:`scipy.optimize.brentq`;
2. delays: ``e^{j w_c tau} = mu``, so ``tau = arg(mu) / w_c`` modulo ``2 pi / w_c``, smallest
   positive;
3. direction: ``Re(ds/dtau)`` at the crossing has the sign of ``-d|mu|/dw`` (implicit
   differentiation of ``mu(s) e^{-s tau} = 1``), so a root moves right when ``|mu|`` falls
   through 1 as ``w`` rises;
4. the delay margin is the smallest such ``tau`` when the loop at ``tau = 0`` is stable
   (counted by :func:`unstable_roots`), ``None`` (delay-independent) when no crossing exists,
   and 0 when the loop is unstable without delay. With a stable loop at 0 the first crossing
   must be destabilizing (a root reaching the axis first comes from the left); a crossing
   whose direction says otherwise is logged as an inconsistency.

At ``w = 0`` the double integrator's ``s^2`` vanishes, but ``M(0) = -P(0) (Theta kr_p + D kc_p)``
stays invertible whenever every UAV has position feedback (the eigenvalues are evaluated as a
pencil, so a singular ``M`` gives an infinite ``mu``, not an error). For large ``w`` the
``s^2`` term dominates: with ``|P| <= g``, no crossing and no change of the root count is
possible above :meth:`AxisLoop.high_frequency_limit`, where ``g (||K_own|| + ||K_recv||) <=
w^2 / 2``; that is where the search stops. Tangencies (``|mu|`` touching 1 without passing)
and two crossings closer than the grid spacing (150 points per decade) are not resolved.

With integral action (gains n x 3n ``[K_q, K_p, K_v]``, controller/law.py) the law adds
``kr_q / s`` and ``kc_q / s`` to ``kr(s)`` and ``kc(s)``; the integral of a neighbour's relative
error is formed from its delayed state, so it is delayed with it (``q_ij = (p_i - e^{-s tau}
p_j) / s``). Multiplied through by s, the characteristic matrix keeps its form with

    M = s^3 I - P (Theta kr~ + D kc~),   N = P kc~ W,   kr~(s) = s kr(s) = kr_q + kr_p s + kr_v s^2

(and kc~ alike): ``s^k`` with ``k`` = :attr:`AxisLoop.order` (2, or 3 with integral action)
everywhere below, ``det Delta ~ s^{kN}`` at infinity, and ``M(0) = -P(0) (Theta kr_q + D kc_q)``
(every UAV needs integral feedback there; a loop with zero integral gains has a root at s = 0,
the integrator it does not feed back, and is refused by :func:`unstable_roots`). The high-frequency
limit solves ``g (a + b w + c w^2) = w^3 / 2`` (its one positive root) instead.

Units: s, rad/s; the plant response ``P(j w)`` is given for ``w >= 0`` with
``P(-j w) = conj(P(j w))`` (a real system).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from uavform.controller.graph import CommGraph

__all__ = [
    "IDEAL",
    "AxisLoop",
    "Crossing",
    "DelayMargin",
    "PlantResponse",
    "axis_loops",
    "crossings",
    "delay_margin",
    "tabulated_response",
    "unstable_roots",
]

log = logging.getLogger(__name__)

AXES = ("x", "y", "z")
#: Points per decade of the crossing search's logarithmic grid.
GRID_PER_DECADE = 150
#: The grid spans this many decades below the high-frequency limit (then w = 0).
GRID_DECADES = 5.0
#: The root count's sweep spans this many decades below the high-frequency limit: with very high
#: gains (Theorem 1 alone on a chain of 20: |lambda| up to 26,000 rad/s, the slowest mode at
#: 0.0074 rad/s) five decades start above the slow roots, whose whole turn of phase the first
#: step then skips, and the count comes out wrong (10 for a stable loop).
ROOT_COUNT_DECADES = 9.0
#: Largest phase step (rad) between neighbouring points of the root count's sweep.
MAX_PHASE_STEP = 0.3


@dataclass(frozen=True)
class PlantResponse:
    """A plant acceleration response ``P(j w)`` (realised over commanded acceleration).

    ``at`` maps angular frequencies ``w >= 0`` (rad/s, array) to complex ``P(j w)``;
    ``gain_bound`` is an upper bound of ``|P(j w)|`` at every frequency (for measured data:
    assumed above the measured band). ``info``: how it was obtained (plain JSON).
    """

    name: str
    at: Callable[[np.ndarray], np.ndarray]
    gain_bound: float = 1.0
    info: dict = field(default_factory=dict, compare=False)

    def __call__(self, omega: np.ndarray | float) -> np.ndarray:
        """``P(j omega)`` (complex array shaped like ``omega``)."""
        w = np.asarray(omega, dtype=float)
        return np.broadcast_to(np.asarray(self.at(w), dtype=complex), w.shape)


def _unit(omega: np.ndarray) -> np.ndarray:
    return np.ones(np.shape(omega), dtype=complex)


#: The double integrator of Eq. 1: the realised acceleration is the commanded one.
IDEAL = PlantResponse("ideal", _unit, 1.0, {"model": "P = 1 (double integrator)"})


def tabulated_response(name: str, omega: Sequence[float], gain: Sequence[float],
                       phase_deg: Sequence[float], info: dict | None = None) -> PlantResponse:
    """A response known at frequencies ``omega`` (rad/s, increasing, > 0) by its ``gain`` and
    ``phase_deg`` (negative = lag), for example measured describing functions.

    Between the points: cubic-spline interpolation (not-a-knot) of log-gain and phase over
    log-frequency; the phases are unwrapped in frequency order, so neighbouring points must be
    less than 180 deg apart. Below the lowest point the gain is held and the phase falls
    linearly to 0 at ``w = 0``; above the highest the gain is held and the phase continues
    with the slope of the last two points (a pure delay). ``gain_bound`` is the largest gain,
    at least 1.
    """
    w = np.asarray(omega, dtype=float)
    g = np.asarray(gain, dtype=float)
    ph = np.unwrap(np.radians(np.asarray(phase_deg, dtype=float)))
    if w.ndim != 1 or len(w) < 2 or g.shape != w.shape or ph.shape != w.shape:
        raise ValueError(f"a tabulated response needs at least 2 points with one gain and one phase "
                         f"each, got {np.shape(omega)}, {np.shape(gain)}, {np.shape(phase_deg)}")
    if not (np.all(np.isfinite(w)) and np.all(w > 0) and np.all(np.diff(w) > 0)):
        raise ValueError(f"tabulated frequencies must be finite, > 0 and increasing, got {w.tolist()}")
    if not (np.all(np.isfinite(g)) and np.all(g > 0) and np.all(np.isfinite(ph))):
        raise ValueError("tabulated gains must be finite and > 0, phases finite")
    from scipy.interpolate import CubicSpline  # here: a run's pre-flight check imports this module, rarely this

    log_gain = CubicSpline(np.log(w), np.log(g), extrapolate=False)
    phase = CubicSpline(np.log(w), ph, extrapolate=False)
    slope_top = (ph[-1] - ph[-2]) / (w[-1] - w[-2])

    def at(x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        inside = (x >= w[0]) & (x <= w[-1])
        lx = np.log(np.where(inside, x, w[0]))
        lg = np.where(inside, log_gain(lx), np.where(x < w[0], np.log(g[0]), np.log(g[-1])))
        phi = np.where(inside, phase(lx),
                       np.where(x < w[0], ph[0] * x / w[0], ph[-1] + slope_top * (x - w[-1])))
        return np.exp(lg + 1j * phi)

    data = {"omega": w.tolist(), "gain": g.tolist(), "phase_deg": np.degrees(ph).tolist()}
    return PlantResponse(name, at, max(1.0, float(g.max())), {**(info or {}), "points": data})


@dataclass(frozen=True)
class AxisLoop:
    """The linearised loop of one formation axis (module docstring).

    ``theta`` (N,) 0/1, ``W`` (N x N) the weighted adjacency (``W[i, j] = w_ij``), ``kr`` and
    ``kc`` the axis's (position 1/s^2, velocity 1/s) gains of Kr and Kc; with integral action
    three each, (integral 1/s^3, position, velocity).
    """

    axis: str
    theta: np.ndarray
    W: np.ndarray
    kr: tuple[float, ...]
    kc: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.kr) not in (2, 3) or len(self.kc) != len(self.kr):
            raise ValueError(f"kr and kc must both be (position, velocity) or both (integral, position, velocity), "
                             f"got {self.kr!r} and {self.kc!r}")

    @property
    def size(self) -> int:
        """N, the number of UAVs."""
        return len(self.theta)

    @property
    def integral(self) -> bool:
        """Whether the gains have integral action (three per axis)."""
        return len(self.kr) == 3

    @property
    def order(self) -> int:
        """The power of s of the own-state term: 2 (double integrator), 3 with integral action
        (the equation multiplied through by s)."""
        return len(self.kr)

    @staticmethod
    def _gain(k: tuple[float, ...], s: np.ndarray) -> np.ndarray:
        """``k(s) = k_p + k_v s``, or with integral action ``s k(s) = k_q + k_p s + k_v s^2``."""
        if len(k) == 2:
            return k[0] + k[1] * s
        return k[0] + (k[1] + k[2] * s) * s

    def own(self, s: np.ndarray) -> np.ndarray:
        """``theta_i kr(s) + d_i kc(s)`` (..., N): the undelayed gain of each UAV's own state
        (times s with integral action: ``theta_i kr~(s) + d_i kc~(s)``)."""
        s = np.asarray(s)[..., None]
        d = self.W.sum(axis=1)
        if not self.integral:
            return self.theta * (self.kr[0] + self.kr[1] * s) + d * (self.kc[0] + self.kc[1] * s)
        return self.theta * self._gain(self.kr, s) + d * self._gain(self.kc, s)

    def matrices(self, omega: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(diag M, N)`` at ``s = j omega`` for plant values ``P = P(j omega)``: shapes
        (..., N) and (..., N, N)."""
        s = 1j * np.asarray(omega, dtype=float)
        P = np.asarray(P, dtype=complex)
        if self.integral:
            m = s[..., None] ** 3 - P[..., None] * self.own(s)
            n = (P * self._gain(self.kc, s))[..., None, None] * self.W
            return m, n
        m = s[..., None] ** 2 - P[..., None] * self.own(s)
        n = (P * (self.kc[0] + self.kc[1] * s))[..., None, None] * self.W
        return m, n

    def characteristic(self, omega: np.ndarray, tau: float, P: np.ndarray) -> np.ndarray:
        """``Delta(j omega, tau) = M + e^{-j omega tau} N`` (..., N, N)."""
        m, n = self.matrices(omega, P)
        delay = np.exp(-1j * np.asarray(omega, dtype=float) * tau)[..., None, None]
        return m[..., :, None] * np.eye(self.size) + delay * n

    def eigenvalues(self, omega: np.ndarray, P: np.ndarray) -> np.ndarray:
        """``mu``: the eigenvalues of ``-M^-1 N`` at ``s = j omega`` (..., N); infinite where
        a diagonal entry of ``M`` vanishes."""
        m, n = self.matrices(omega, P)
        with np.errstate(divide="ignore", invalid="ignore"):
            A = -n / m[..., :, None]
        bad = ~np.all(np.isfinite(A), axis=(-2, -1))
        A = np.where(bad[..., None, None], 0.0, A)
        mu = np.linalg.eigvals(A)
        return np.where(bad[..., None], np.inf, mu)

    def high_frequency_limit(self, gain_bound: float) -> float:
        """``w_b`` (rad/s): above it ``g (||K_own(j w)|| + ||K_recv(j w)||) <= w^k / 2`` for
        ``|P| <= g = gain_bound`` (k = :attr:`order`), so ``|mu| < 1`` and ``Delta`` is
        ``s^k (I - Y)`` with ``||Y|| <= 1/2``: no crossing and no root on the axis."""
        d = self.W.sum(axis=1)
        wn = float(np.linalg.norm(self.W, 2)) if self.W.any() else 0.0
        if self.integral:  # g (a + b w + c w^2) <= w^3 / 2 above the cubic's one positive root
            a, b, c = (float(np.max(np.abs(self.theta * self.kr[k] + d * self.kc[k]))) + wn * abs(self.kc[k])
                       for k in range(3))
            g = float(gain_bound)
            roots = np.roots([1.0, -2 * g * c, -2 * g * b, -2 * g * a])
            top = max((r.real for r in roots if abs(r.imag) <= 1e-9 * max(1.0, abs(r))), default=0.0)
            return max(float(top) * (1 + 1e-12), 1e-3)
        a = float(np.max(np.abs(self.theta * self.kr[0] + d * self.kc[0]))) + wn * abs(self.kc[0])
        b = float(np.max(np.abs(self.theta * self.kr[1] + d * self.kc[1]))) + wn * abs(self.kc[1])
        g = float(gain_bound)
        return max(g * b + math.sqrt((g * b) ** 2 + 2 * g * a), 1e-3)


def axis_loops(graph: CommGraph, Kr: np.ndarray, Kc: np.ndarray) -> tuple[AxisLoop, ...]:
    """One :class:`AxisLoop` per formation axis from gains ``Kr``, ``Kc`` (n x 2n each, or n x 3n
    each with integral action: ``[K_q, K_p, K_v]``).

    Raises ValueError when the shapes are wrong or the gains couple the axes (an off-diagonal
    entry of an integral, position or velocity block), which the per-axis analysis does not cover.
    """
    Kr, Kc = np.asarray(Kr, dtype=float), np.asarray(Kc, dtype=float)
    n = Kr.shape[0] if Kr.ndim == 2 else 0
    integral = n in (1, 2, 3) and Kr.shape == (n, 3 * n) and Kc.shape == (n, 3 * n)
    if not integral and (n not in (1, 2, 3) or Kr.shape != (n, 2 * n) or Kc.shape != (n, 2 * n)):
        raise ValueError(f"Kr and Kc must both be n x 2n with n = 1, 2 or 3 (or both n x 3n: integral action), "
                         f"got {Kr.shape} and {Kc.shape}")
    if not (np.all(np.isfinite(Kr)) and np.all(np.isfinite(Kc))):
        raise ValueError("Kr and Kc must be finite")
    scale = max(float(np.abs(Kr).max()), float(np.abs(Kc).max()), 1e-300)
    parts = (("integral", 0), ("position", 1), ("velocity", 2)) if integral else (("position", 0), ("velocity", 1))
    if integral:
        for name, K in (("Kr", Kr), ("Kc", Kc)):
            for part, k in parts:
                block = K[:, k * n:(k + 1) * n]
                off = block - np.diag(np.diag(block))
                if np.abs(off).max() > 1e-9 * scale:
                    raise ValueError(f"{name}'s {part} block couples the axes ({block.tolist()}); the delay "
                                     "margin needs per-axis (diagonal) gains")
        return tuple(AxisLoop(AXES[a] if n > 1 else "x", np.asarray(graph.theta, dtype=float), graph.W,
                              tuple(float(Kr[a, k * n + a]) for _, k in parts),
                              tuple(float(Kc[a, k * n + a]) for _, k in parts))
                     for a in range(n))
    for name, K in (("Kr", Kr), ("Kc", Kc)):
        for part, block in (("position", K[:, :n]), ("velocity", K[:, n:])):
            off = block - np.diag(np.diag(block))
            if np.abs(off).max() > 1e-9 * scale:
                raise ValueError(f"{name}'s {part} block couples the axes ({block.tolist()}); the delay "
                                 "margin needs per-axis (diagonal) gains")
    return tuple(AxisLoop(AXES[a] if n > 1 else "x", np.asarray(graph.theta, dtype=float), graph.W,
                          (float(Kr[a, a]), float(Kr[a, n + a])), (float(Kc[a, a]), float(Kc[a, n + a])))
                 for a in range(n))


@dataclass(frozen=True)
class Crossing:
    """A root on the imaginary axis at ``j omega`` (rad/s) for delay ``tau`` (s, the smallest
    positive; it repeats every ``2 pi / omega``, ``repeats_every`` in the JSON form);
    ``destabilizing``: the root moves into the right half plane as the delay grows; ``axes``:
    where it occurs."""

    omega: float
    tau: float
    destabilizing: bool
    axes: tuple[str, ...]

    def as_dict(self) -> dict:
        """Plain-JSON form."""
        return {"omega": self.omega, "tau": self.tau, "destabilizing": self.destabilizing,
                "repeats_every": 2 * math.pi / self.omega, "axes": list(self.axes)}


def _grid(top: float, decades: float = GRID_DECADES) -> np.ndarray:
    count = int(decades * GRID_PER_DECADE) + 1
    return np.concatenate([[0.0], np.geomspace(top * 10.0 ** -decades, top, count)])


def crossings(loop: AxisLoop, response: PlantResponse = IDEAL) -> list[Crossing]:
    """Every imaginary-axis crossing of ``loop`` with plant ``response`` (module docstring,
    steps 1-3), sorted by delay."""
    top = loop.high_frequency_limit(response.gain_bound)
    w = _grid(top)
    moduli = np.sort(np.abs(loop.eigenvalues(w, response(w))), axis=-1) - 1.0

    def f(x: float, k: int) -> float:
        mu = loop.eigenvalues(np.array([x]), response(np.array([x])))[0]
        return float(np.sort(np.abs(mu))[k] - 1.0)

    from scipy.optimize import brentq  # here: not every importer of this module looks for crossings

    found: list[Crossing] = []
    for k in range(loop.size):
        col = moduli[:, k]
        for i in np.flatnonzero(np.isfinite(col[:-1]) & np.isfinite(col[1:]) & (np.sign(col[:-1]) * np.sign(col[1:]) < 0)):
            wc = float(brentq(f, w[i], w[i + 1], args=(k,), xtol=1e-13, rtol=4 * np.finfo(float).eps))
            if wc <= 0:
                continue
            found.extend(_crossings_at(loop, response, wc))
    unique: dict[tuple[float, float], Crossing] = {}
    for c in found:
        unique.setdefault((round(c.omega, 8), round(c.tau, 10)), c)
    return sorted(unique.values(), key=lambda c: (c.tau, c.omega))


def _crossings_at(loop: AxisLoop, response: PlantResponse, wc: float) -> list[Crossing]:
    """The unit-modulus eigenvalues at ``wc``, their delays and directions."""
    mu = loop.eigenvalues(np.array([wc]), response(np.array([wc])))[0]
    near = mu[np.abs(np.abs(mu) - 1.0) < 1e-7]
    step = 1e-6 * wc
    side = np.array([wc - step, wc + step])
    around = loop.eigenvalues(side, response(side))
    out = []
    for m in near:
        tau = float(np.mod(np.angle(m), 2 * math.pi) / wc)
        below, above = (abs(row[np.argmin(np.abs(row - m))]) for row in around)
        out.append(Crossing(wc, tau, bool(above < below), (loop.axis,)))
    return out


def unstable_roots(loop: AxisLoop, response: PlantResponse = IDEAL, tau: float = 0.0) -> int:
    """Number of roots of ``det Delta(s, tau)`` in the open right half plane, by the argument
    principle along the imaginary axis (no model of ``P`` off the axis needed, only that it is
    stable and bounded there).

    ``det Delta`` behaves like ``s^{kN}`` on a large half circle (k = :attr:`AxisLoop.order`: 2,
    or 3 with integral action), so the count is
    ``k N / 2 - (change of arg det Delta(j w) from w = 0 to infinity) / pi``; the sweep stops at the
    high-frequency limit, above which the remaining change is that of ``det(I - Y)`` with
    ``||Y|| <= 1/2``, taken exactly from its eigenvalues. Raises ValueError when a root lies
    on the axis (within rounding) or the sweep cannot resolve the phase.
    """
    if not (math.isfinite(tau) and tau >= 0):
        raise ValueError(f"the delay must be finite and >= 0 s, got {tau!r}")
    top = loop.high_frequency_limit(response.gain_bound)
    w = _grid(top, ROOT_COUNT_DECADES)

    def phases(x: np.ndarray) -> np.ndarray:
        sign, _ = np.linalg.slogdet(loop.characteristic(x, tau, response(x)))
        if np.any(sign == 0):
            where = x[np.flatnonzero(sign == 0)[0]]
            raise ValueError(f"a root lies on the imaginary axis at {where:.6g} rad/s (tau = {tau:.6g} s)")
        return np.angle(sign)

    phi = phases(w)
    for _ in range(60):
        step = np.angle(np.exp(1j * np.diff(phi)))
        coarse = np.flatnonzero(np.abs(step) > MAX_PHASE_STEP)
        if coarse.size == 0:
            break
        mid = np.where(w[coarse] > 0, np.sqrt(w[coarse] * w[coarse + 1]), w[coarse + 1] / 2)
        w = np.insert(w, coarse + 1, mid)
        phi = np.insert(phi, coarse + 1, phases(mid))
    else:
        raise ValueError(f"the phase of det Delta could not be resolved (tau = {tau:.6g} s)")
    change = float(np.sum(np.angle(np.exp(1j * np.diff(phi)))))
    s = 1j * top
    P = response(np.array([top]))[0]
    Y = np.eye(loop.size) - loop.characteristic(np.array([top]), tau, np.array([P]))[0] / s**loop.order
    change -= float(np.sum(np.angle(np.linalg.eigvals(np.eye(loop.size) - Y))))
    count = (loop.size if loop.order == 2 else loop.size * loop.order / 2) - change / math.pi
    if abs(count - round(count)) > 0.05:
        raise ValueError(f"the root count did not come out whole ({count:.3f}, tau = {tau:.6g} s)")
    return int(round(count))


@dataclass(frozen=True)
class DelayMargin:
    """The delay margin of a formation with one plant response.

    ``margin`` (s): the smallest uniform delay with a root on the imaginary axis; ``None``
    when stability does not depend on the delay (no crossing), 0 when the loop is unstable
    without delay. ``omega`` (rad/s): the crossing frequency at the margin. ``unstable_at_zero``:
    right-half-plane roots at ``tau = 0`` (all axes). ``crossings``: every crossing found (one
    per distinct axis). ``search_limit`` (rad/s): the high-frequency limit of the search.
    """

    response: str
    margin: float | None
    omega: float | None
    unstable_at_zero: int
    crossings: tuple[Crossing, ...]
    search_limit: float

    @property
    def stable_at_zero(self) -> bool:
        """The loop without delay is stable."""
        return self.unstable_at_zero == 0

    @property
    def delay_independent(self) -> bool:
        """Stable for every delay (no crossing and stable at 0)."""
        return self.stable_at_zero and self.margin is None

    def as_dict(self) -> dict:
        """Plain-JSON form."""
        return {"response": self.response, "margin": self.margin, "omega": self.omega,
                "delay_independent": self.delay_independent, "stable_at_zero": self.stable_at_zero,
                "unstable_at_zero": self.unstable_at_zero, "search_limit": self.search_limit,
                "crossings": [c.as_dict() for c in self.crossings]}


def delay_margin(graph: CommGraph, Kr: np.ndarray, Kc: np.ndarray,
                 response: PlantResponse | Sequence[PlantResponse] = IDEAL) -> DelayMargin:
    """The delay margin (module docstring) for gains ``Kr``, ``Kc`` (n x 2n, or n x 3n with
    integral action) on ``graph``.

    ``response``: the plant response of every axis, or one per axis (n of them). Axes with the
    same gains and the same response are analysed once.
    """
    loops = axis_loops(graph, Kr, Kc)
    responses = [response] * len(loops) if isinstance(response, PlantResponse) else list(response)
    if len(responses) != len(loops) or not all(isinstance(r, PlantResponse) for r in responses):
        raise ValueError(f"give one plant response or one per axis ({len(loops)}), got {len(responses)}")
    groups: dict[tuple, list[int]] = {}
    for a, (loop, r) in enumerate(zip(loops, responses)):
        key = (tuple(np.round(loop.kr + loop.kc, 12)), id(r))  # equal to rounding: analysed once
        groups.setdefault(key, []).append(a)
    unstable, found, limit = 0, [], 0.0
    for axes in groups.values():
        loop, r = loops[axes[0]], responses[axes[0]]
        names = tuple(loops[a].axis for a in axes)
        unstable += len(axes) * unstable_roots(loop, r, 0.0)
        found += [Crossing(c.omega, c.tau, c.destabilizing, names) for c in crossings(loop, r)]
        limit = max(limit, loop.high_frequency_limit(r.gain_bound))
    found.sort(key=lambda c: (c.tau, c.omega))
    name = "+".join(dict.fromkeys(r.name for r in responses))
    if unstable:
        return DelayMargin(name, 0.0, None, unstable, tuple(found), limit)
    if not found:
        return DelayMargin(name, None, None, 0, (), limit)
    first = found[0]
    if not first.destabilizing:
        log.warning("%s: the first crossing (%.4g s at %.4g rad/s) moves a root to the left although "
                    "the loop is stable without delay; taking it as the margin", name, first.tau, first.omega)
    return DelayMargin(name, first.tau, first.omega, 0, tuple(found), limit)
