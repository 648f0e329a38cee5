"""Steady formation lag under communication delay, predicted from the linear model (Eq. 4).

In steady flight every UAV moves at its virtual leader's constant velocity and commands no
acceleration. When the neighbour states and the leader state arrive ``tau`` seconds old, a
received position is short by ``v tau`` (the sender's velocity times the age), and the law of
Eq. 4 balances that with a constant position error ``e_i`` (m, formation plane, ENU) that
solves, per UAV i (position blocks ``Kr_p = Kr[:, :n]``, ``Kc_p = Kc[:, :n]``),

    theta_i Kr_p (e_i + v_i tau_l) + sum_j w_ij Kc_p (e_i - e_j + v_j tau_n) = 0,

i.e. ``(Theta (x) Kr_p + L (x) Kc_p) e = -(Theta (x) Kr_p tau_l + W (x) Kc_p tau_n) V`` with W
the weighted adjacency matrix and ``V`` the stacked velocities. (The relative motion of two
groups' leaders is part of the plan and is not delayed.) The velocity errors are zero, so
the prediction holds whatever the velocity gains; whether that steady state is reached, i.e.
stability under the delay, is a separate question.

For the paper's graph and gains, ``e = -1.39 v tau`` for UAVs 1 and 2 and ``-2.39 v tau`` for
UAVs 3-6 (tau the same on every link): the followers lag by their own link and their
leader-informed UAV's lag.

With integral action (gains n x 3n ``[K_q, K_p, K_v]``, controller/law.py) a delay still
leaves a lag. In steady flight the command is constant, so each UAV's integrator must stand
still: its integrand ``s_i = theta_i Kr_q (e_i + v_i tau_l) + sum_j w_ij Kc_q (e_i - e_j + v_j
tau_n)`` is zero. The integrals see the received (delayed) positions, as the position terms
do. The lag solves the same equation with the integral blocks ``Kr_q``, ``Kc_q`` in place of
the position blocks, and the position and velocity gains do not enter:

    (Theta (x) Kr_q + L (x) Kc_q) e = -(Theta (x) Kr_q tau_l + W (x) Kc_q tau_n) V.

The integrators settle where they cancel the proportional terms' share (``I_i = -(theta_i
Kr_p (e_i + v_i tau_l) + sum_j w_ij Kc_p (e_i - e_j + v_j tau_n))``). On the paper's graph the
integral design has ``kc_q / kr_q = 0.387``, close to ``kc_p / kr_p = 0.392`` of the design
without integral action. Its lag is ``-1.387 v tau`` for UAVs 1-2 and ``-2.387 v tau`` for UAVs
3-6, within 0.4 % of the lag without integral action. Integral action removes the error that
a UAV can measure, and a delayed state measures a lagging formation as a correct one.
``compensation = "predict"`` removes the lag with integral action too: the integrands are then
the true errors.
"""

from __future__ import annotations

import numpy as np

from uavform.controller.graph import CommGraph

__all__ = ["steady_delay_lag"]


def steady_delay_lag(graph: CommGraph, Kr: np.ndarray, Kc: np.ndarray, velocities: np.ndarray,
                     neighbour_delay: float, leader_delay: float | None = None) -> np.ndarray:
    """Steady position errors ``e_i = p_i - p_vl(i) - h_i`` (N x n, m, ENU formation plane) when
    every received state is a uniform age old (module docstring). ``Kr``, ``Kc``: n x 2n, or
    n x 3n with integral action (then only their integral blocks enter).

    ``velocities``: N x n, each UAV's steady velocity (its leader's, m/s); ``neighbour_delay``
    and ``leader_delay`` (s, default the same): age of the received UAV and leader states.
    """
    Kr, Kc = np.asarray(Kr, dtype=float), np.asarray(Kc, dtype=float)
    n = Kr.shape[0]
    integral = Kr.ndim == 2 and Kr.shape == (n, 3 * n) and Kc.shape == (n, 3 * n)
    if not integral and (Kr.shape != (n, 2 * n) or Kc.shape != (n, 2 * n)):
        raise ValueError(f"Kr and Kc must both be n x 2n (or both n x 3n: integral action), got {Kr.shape} and "
                         f"{Kc.shape}")
    V = np.asarray(velocities, dtype=float)
    if V.shape != (graph.N, n):
        raise ValueError(f"velocities must be N x n = {graph.N} x {n}, got {V.shape}")
    tau_n = float(neighbour_delay)
    tau_l = tau_n if leader_delay is None else float(leader_delay)
    if not (np.isfinite(tau_n) and np.isfinite(tau_l) and tau_n >= 0 and tau_l >= 0):
        raise ValueError(f"delays must be finite and >= 0 s, got {neighbour_delay!r}, {leader_delay!r}")
    Krp, Kcp = Kr[:, :n], Kc[:, :n]  # the position blocks; with integral action the integral blocks
    Theta, L, W = graph.Theta, graph.L, graph.W
    M = np.kron(Theta, Krp) + np.kron(L, Kcp)
    rhs = -(np.kron(Theta, Krp) * tau_l + np.kron(W, Kcp) * tau_n) @ V.reshape(-1)
    return np.linalg.solve(M, rhs).reshape(graph.N, n)
