"""Pade models of the delayed formation loop with python-control (the cross-check of
controller/margin.py, used by tests/controller/test_margin_control.py and
docs/experiments/delay_margin.py).

One formation axis: every UAV is ``P(s) / s^2`` from commanded acceleration to position, with
the outputs ``[p_i; v_i]``; ``P`` is 1 or the lag ``w_f^2 / (s^2 + 2 zeta w_f s + w_f^2)`` with a
pure delay ``T`` (s). The law feeds the own state back undelayed and the received states through
a Pade approximation of ``e^{-s tau}`` on each channel. With integral action (an
:class:`AxisLoop` with three gains each) every UAV also outputs ``q_i``, the integral of ``p_i``,
delayed with the rest on the received channels: ``q_ij = q_i - q_j(t - tau)`` is the integral of
the relative error formed from the delayed state.
"""

from __future__ import annotations

import control as ct
import numpy as np

from uavform.controller.margin import AxisLoop


def _gain(K: np.ndarray) -> ct.StateSpace:
    """A static gain as a state-space system without states."""
    p, m = K.shape
    return ct.ss(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), K)


def closed_loop(loop: AxisLoop, tau: float, order: int, lag: tuple[float, float, float] | None = None) -> ct.StateSpace:
    """The closed loop of ``loop`` with delay ``tau`` (s) as a Pade model of ``order``;
    ``lag = (w_f rad/s, zeta, T s)`` or None for the double integrator."""
    N, W, k = loop.size, loop.W, loop.order  # k state outputs per UAV: [p, v] or [q, p, v]
    if k == 3:
        uav = ct.ss([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]], [[0.0], [0.0], [1.0]], np.eye(3),
                    np.zeros((3, 1)))
    else:
        uav = ct.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), np.zeros((2, 1)))
    if lag is not None:
        wf, zeta, T = lag
        front = ct.tf([wf**2], [1.0, 2 * zeta * wf, wf**2])
        if T > 0:
            front = front * ct.tf(*ct.pade(T, order))
        uav = uav * ct.ss(front)
    plant = ct.append(*[uav] * N)  # inputs u_1..u_N, outputs ([q_1,] p_1, v_1, ..., [q_N,] p_N, v_N)
    own = [loop.theta * loop.kr[c] + W.sum(axis=1) * loop.kc[c] for c in range(k)]
    K_own, K_recv = np.zeros((N, k * N)), np.zeros((N, k * N))
    for i in range(N):
        for c in range(k):
            K_own[i, k * i + c] = own[c][i]
            K_recv[i, c::k] = W[i] * loop.kc[c]
    if tau > 0:
        delay = ct.append(*[ct.ss(ct.tf(*ct.pade(tau, order)))] * (k * N))
        law = _gain(K_own) - _gain(K_recv) * delay
    else:
        law = _gain(K_own - K_recv)
    return ct.feedback(plant, law, sign=+1)


def abscissa(loop: AxisLoop, tau: float, order: int, lag: tuple[float, float, float] | None = None) -> float:
    """Largest real part of the Pade model's poles (1/s)."""
    return float(np.max(closed_loop(loop, tau, order, lag).poles().real))


def pade_margin(loop: AxisLoop, order: int, low: float, high: float,
                lag: tuple[float, float, float] | None = None, iterations: int = 40) -> float:
    """The delay (s) in ``[low, high]`` where the Pade model of ``order`` turns unstable, by
    bisection (stable at ``low``, unstable at ``high``: checked)."""
    if abscissa(loop, low, order, lag) >= 0 or abscissa(loop, high, order, lag) < 0:
        raise ValueError(f"order {order}: no stability change in [{low}, {high}] s")
    for _ in range(iterations):
        mid = (low + high) / 2
        low, high = (mid, high) if abscissa(loop, mid, order, lag) < 0 else (low, mid)
    return (low + high) / 2
