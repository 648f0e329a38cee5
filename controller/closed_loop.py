"""The closed loop of the formation error under the law of Eq. 5 (Eq. 6).

    d/dt xi~ = (I_N (x) A + Theta (x) B Kr + L (x) B Kc) xi~ + (I_N (x) Bd) Omega
    z        = (I_N (x) C + Theta (x) D Kr + L (x) D Kc) xi~ + (I_N (x) Dd) Omega

States are the stacked errors ``xi~ = [xi~_1; ...; xi~_N]`` (2nN), inputs the stacked
disturbances ``Omega`` (nN, m/s^2), outputs the stacked ``z`` (2nN).

With integral action (weights for the integral model, :attr:`DesignWeights.model`) the same
form holds on the augmented model: ``xi~_i = [q~_i; p~_i; v~_i]`` (m = 3n entries, q~ the
integral of the position error), A, B, Bd those of
:func:`uavform.controller.model.integral_error_model` and gains n x 3n ``[K_q, K_p, K_v]``;
states and outputs are then mN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavform.controller.graph import CommGraph
from uavform.controller.model import DesignWeights

__all__ = ["ClosedLoop", "closed_loop", "steady_error"]


@dataclass(frozen=True)
class ClosedLoop:
    """State-space matrices ``(A, B, C, D)`` of Eq. 6 from Omega to z."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def closed_loop(graph: CommGraph, weights: DesignWeights, Kr: np.ndarray, Kc: np.ndarray) -> ClosedLoop:
    """Eq. 6 for gains ``Kr``, ``Kc`` (each n x m: n x 2n, or n x 3n with integral action) on
    ``graph`` with design ``weights`` (whose model, :attr:`DesignWeights.model`, is the loop's)."""
    n, model = weights.n, weights.model
    m = model.m
    Kr, Kc = np.asarray(Kr, dtype=float), np.asarray(Kc, dtype=float)
    for name, K in (("Kr", Kr), ("Kc", Kc)):
        if K.shape != (n, m):
            form = "n x 3n: integral action" if model.integral else "n x 2n"
            raise ValueError(f"{name} must be {n} x {m} ({form}), got {K.shape[0]} x {K.shape[1]}")
    A, B, Bd = model
    I_N, Theta, L = np.eye(graph.N), graph.Theta, graph.L
    C, D, Dd = weights.C, weights.D, weights.Dd
    return ClosedLoop(
        A=np.kron(I_N, A) + np.kron(Theta, B @ Kr) + np.kron(L, B @ Kc),
        B=np.kron(I_N, Bd),
        C=np.kron(I_N, C) + np.kron(Theta, D @ Kr) + np.kron(L, D @ Kc),
        D=np.kron(I_N, Dd),
    )


def steady_error(loop: ClosedLoop, omega: np.ndarray) -> np.ndarray:
    """The error ``xi~`` (2nN: each UAV's [position; velocity] error, m and m/s) at which the
    closed loop of Eq. 6 settles under the constant disturbance ``omega`` (nN, m/s^2, stacked per
    UAV): ``0 = A xi~ + B omega``, so ``xi~ = -A^-1 B omega``. The law of Eq. 4 has no integral
    action, so a constant disturbance (a steady wind: ``(c_d / m) w``) leaves this offset for
    ever. With integral action (a loop of the integral model: 3nN, each UAV's [integral;
    position; velocity] error) the rows ``d/dt q~ = p~ = 0`` force the position errors to zero:
    the integral states settle where they cancel the disturbance, the positions and velocities
    have no offset. ValueError if A is singular (no unique steady state)."""
    try:
        return -np.linalg.solve(loop.A, loop.B @ np.asarray(omega, dtype=float))
    except np.linalg.LinAlgError:
        raise ValueError("the closed loop has no unique steady state (A is singular)") from None
