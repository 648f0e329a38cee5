"""Constraints on Theorem 1's design: a bound on the gains and an LMI pole region for the closed
loop (D-stability, Chilali and Gahinet, IEEE TAC 41(3), 1996), with the same change of
variables and the same common Lyapunov matrix as the bounded-real LMI.

Theorem 1 uses ``X = I_N (x) J`` (the inverse of the Lyapunov matrix ``P = I_N (x) J^-1``) and
``Yr = Kr J``, ``Yc = Kc J`` (Eqs. 12-13), so that the closed loop of Eq. 6 enters as

    W = A_cl X = I_N (x) A J + Theta (x) B Yr + L (x) B Yc          (affine in J, Yr, Yc).

Its eigenvalues lie in a region when, with the *same* X > 0 (Chilali-Gahinet's characteristic
functions, one LMI each; their intersection is an LMI region too):

* decay ``Re(lambda) <= -alpha`` (``min_decay``, 1/s):   ``W + W^T + 2 alpha X < 0``;
* disk ``|lambda| <= r`` (``max_frequency``, rad/s):      ``[[-r X, W], [W^T, -r X]] < 0``;
* sector of half-angle ``theta = acos(zeta)`` about the negative real axis, i.e. damping ratio
  ``>= zeta`` (``min_damping``):
  ``[[sin(theta) (W + W^T), cos(theta) (W - W^T)], [cos(theta) (W^T - W), sin(theta) (W + W^T)]] < 0``.

The gain bound (``max_gain``) is on the induced 2-norm of ``K = [Kr; Kc]`` (2n x m; per axis,
for the diagonal gains Theorem 1 gives, the norm of ``[[kr_p, kr_v], [kc_p, kc_v]]``; mixed units
1/s^2 and 1/s, as the paper's gains; with integral action ``[[kr_q, kr_p, kr_v], [kc_q, kc_p,
kc_v]]``, the integral gains in 1/s^3). With one more scalar unknown ``j``:

    J >= j I   and   [[k j I, Y^T], [Y, k j I]] >= 0,   Y = [Yr; Yc],

so ``||K|| = ||Y J^-1|| <= ||Y|| ||J^-1|| <= k j / j = k``. It is sufficient, not necessary (it
uses the norm's submultiplicativity and the smallest eigenvalue of J), which is the usual price
of keeping the problem an LMI; the certificate checks the gains' norm itself.

Each block is written with its rows grouped by UAV (as the bounded-real LMI,
:attr:`uavform.controller.lmi.Theorem1LMI.permutation`), so it has the graph's block sparsity.
Nothing here depends on the error model's size: m = 2n state entries per UAV for Eq. 2, 3n
with integral action (J is m x m, W and X are mN square).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

from uavform.errors import KeyedError

if TYPE_CHECKING:
    import casadi as ca

__all__ = ["TIMESCALE_SEPARATION", "DesignConstraints", "constraint_blocks", "pole_figures"]

#: The default ``max_frequency`` is the plant's tilt-reference bandwidth over this factor: the
#: formation loop must stay this much slower than the inner loops it assumes ideal (the
#: timescale separation of the paper's double-integrator model; docs/synthesis.md gives the
#: evidence for the factor).
TIMESCALE_SEPARATION = 4.0


@dataclass(frozen=True)
class DesignConstraints:
    """What Theorem 1's design must also satisfy: ``max_gain`` (None: unbounded) on
    ``||[Kr; Kc]||_2``; the pole region ``Re(lambda) <= -min_decay`` (1/s), ``|lambda| <=
    max_frequency`` (rad/s; inf: none) and damping ratio ``>= min_damping`` (0: none)."""

    max_gain: float | None = None
    min_decay: float = 0.0
    max_frequency: float = math.inf
    min_damping: float = 0.0

    def __post_init__(self) -> None:
        if self.max_gain is not None and not (math.isfinite(self.max_gain) and self.max_gain > 0):
            raise KeyedError("constraints", "max_gain", f"must be finite and > 0, got {self.max_gain!r}")
        if not (math.isfinite(self.min_decay) and self.min_decay >= 0):
            raise KeyedError("constraints", "min_decay", f"must be finite and >= 0 (1/s), got {self.min_decay!r}")
        if not (self.max_frequency > 0 and not math.isnan(self.max_frequency)):
            raise KeyedError("constraints", "max_frequency", f"must be > 0 rad/s (inf: none), got {self.max_frequency!r}")
        if not 0 <= self.min_damping < 1:
            raise KeyedError("constraints", "min_damping", f"must be in [0, 1), got {self.min_damping!r}")
        if self.min_decay >= self.max_frequency:
            raise KeyedError("constraints", "min_decay", f"must be below max_frequency ({self.max_frequency!r} "
                                                         f"rad/s): no eigenvalue could lie there, got {self.min_decay!r}")

    @property
    def active(self) -> bool:
        """Any constraint at all."""
        return (self.max_gain is not None or self.min_decay > 0 or math.isfinite(self.max_frequency)
                or self.min_damping > 0)

    def as_dict(self) -> dict:
        """Plain JSON (an absent bound: None)."""
        d = asdict(self)
        d["max_frequency"] = None if math.isinf(self.max_frequency) else self.max_frequency
        return d

    def failures(self, figures: dict[str, float], rtol: float = 1e-6) -> list[str]:
        """What the closed loop's ``figures`` (:func:`pole_figures`) violate, in words."""
        out = []
        if self.min_decay > 0 and not figures["spectral_abscissa"] <= -self.min_decay * (1 - rtol):
            out.append(f"the spectral abscissa {figures['spectral_abscissa']:.6g} 1/s is above -min_decay = "
                       f"{-self.min_decay:g}")
        if math.isfinite(self.max_frequency) and not figures["max_frequency"] <= self.max_frequency * (1 + rtol):
            out.append(f"the largest |lambda| {figures['max_frequency']:.6g} rad/s exceeds max_frequency = "
                       f"{self.max_frequency:g}")
        if self.min_damping > 0 and not figures["min_damping"] >= self.min_damping * (1 - rtol):
            out.append(f"the smallest damping ratio {figures['min_damping']:.6g} is below min_damping = "
                       f"{self.min_damping:g}")
        if self.max_gain is not None and not figures["gain_norm"] <= self.max_gain * (1 + rtol):
            out.append(f"the gain norm ||[Kr; Kc]|| = {figures['gain_norm']:.6g} exceeds max_gain = {self.max_gain:g}")
        return out


def pole_figures(A_cl: np.ndarray, Kr: np.ndarray, Kc: np.ndarray) -> dict[str, float]:
    """The closed loop's spectral abscissa (1/s), largest |lambda| (rad/s), smallest damping
    ratio ``-Re(lambda) / |lambda|`` (1 for real poles; the largest eigenvalue's sign decides
    for lambda = 0) and the gains' norm ``||[Kr; Kc]||_2``."""
    ev = np.linalg.eigvals(np.asarray(A_cl, dtype=float))
    modulus = np.abs(ev)
    damping = np.where(modulus > 0, -ev.real / np.where(modulus > 0, modulus, 1.0), np.where(ev.real < 0, 1.0, 0.0))
    return {"spectral_abscissa": float(ev.real.max()), "max_frequency": float(modulus.max()),
            "min_damping": float(damping.min()),
            "gain_norm": float(np.linalg.norm(np.vstack([np.asarray(Kr), np.asarray(Kc)]), 2))}


def _grouped(size_per_uav: int, N: int, halves: int) -> list[int]:
    """Row order of a block made of ``halves`` x ``halves`` sub-blocks of N groups of
    ``size_per_uav`` rows: each UAV's rows of every half together."""
    half = size_per_uav * N
    return [h * half + i * size_per_uav + r for i in range(N) for h in range(halves) for r in range(size_per_uav)]


def constraint_blocks(W: ca.SX, X: ca.SX, J: ca.SX, Y: ca.SX, j: ca.SX | None, N: int,
                      constraints: DesignConstraints) -> list[tuple[str, ca.SX]]:
    """The constraint LMIs, each as a matrix ``F`` to hold ``F <= -eps I`` (module docstring):
    ``W`` = A_cl X and ``X`` = I_N (x) J (mN square, rows per UAV), ``J`` (m x m: 2n, or 3n with
    integral action), ``Y`` = [Yr; Yc] (2n x m) and the gain bound's scalar ``j`` (None without
    ``max_gain``)."""
    import casadi as ca  # here: the scenario schema reads this module's constants at --help time

    m = J.shape[0]  # state rows per UAV, m = 2n (3n with integral action)
    blocks: list[tuple[str, ca.SX]] = []
    He = W + W.T
    if constraints.min_decay > 0:
        blocks.append(("min_decay", He + 2 * constraints.min_decay * X))
    if math.isfinite(constraints.max_frequency):
        r = constraints.max_frequency
        disk = ca.vertcat(ca.horzcat(-r * X, W), ca.horzcat(W.T, -r * X))
        p = _grouped(m, N, 2)
        blocks.append(("max_frequency", disk[p, p]))
    if constraints.min_damping > 0:
        theta = math.acos(constraints.min_damping)
        s, c = math.sin(theta), math.cos(theta)
        sector = ca.vertcat(ca.horzcat(s * He, c * (W - W.T)), ca.horzcat(c * (W.T - W), s * He))
        p = _grouped(m, N, 2)
        blocks.append(("min_damping", sector[p, p]))
    if constraints.max_gain is not None:
        k = constraints.max_gain
        eye = ca.SX.eye(Y.shape[1])
        norm = ca.vertcat(ca.horzcat(k * j * eye, Y.T), ca.horzcat(Y, k * j * ca.SX.eye(Y.shape[0])))
        blocks.append(("max_gain", -norm))
        blocks.append(("max_gain_J", j * ca.SX.eye(m) - J))
    return blocks
