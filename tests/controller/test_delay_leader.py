"""``steady_delay_lag`` with a leader delay different from the neighbour delay (issue 21, item
13): against an independent delayed simulation of Eq. 4 on the paper's graph.

The paper's gains (per axis: position and velocity gains of Kr and Kc) on double integrators,
one axis; the leaders move at a constant velocity; every UAV receives its leader's state
``tau_l`` old and its neighbours' states ``tau_n`` old (a delay line of whole steps). In steady
flight the commands vanish, so the explicit-Euler simulation settles on exactly the continuous
steady state: the settled errors must equal the prediction to 1e-5 m. With the two delays
swapped in the prediction, UAVs 1 and 2 would lag by ``tau_n + r tau_l`` instead of
``tau_l + r tau_n`` (r = kc / kr), 30 mm more here.
"""

from __future__ import annotations

import numpy as np
import pytest

from uavform.controller.delay import steady_delay_lag
from uavform.controller.paper_gains import PAPER_KC, PAPER_KR


def _settled_errors(graph, tau_l: float, tau_n: float, v: float, dt: float = 5e-3,
                    duration: float = 120.0) -> np.ndarray:
    """Errors p_i - p_vl(t) (m) at the end of a delayed simulation of Eq. 4 (one axis, every
    planned offset 0: the groups' leaders move alike, so their relative plan is constant).
    The UAVs start spread around the leaders' position, at the leaders' velocity; before t = 0
    a neighbour's received state is its initial one."""
    (krp, krv), (kcp, kcv) = PAPER_KR[0, [0, 2]], PAPER_KC[0, [0, 2]]
    theta, W = np.asarray(graph.theta, dtype=float), graph.W
    deg = W.sum(axis=1)
    lag_n, steps = round(tau_n / dt), round(duration / dt)
    p, vel = np.zeros((steps + 1, graph.N)), np.full((steps + 1, graph.N), v)
    p[0] = np.linspace(-0.3, 0.4, graph.N)
    for k in range(steps):
        kn = max(k - lag_n, 0)
        leader = v * (k * dt - tau_l)  # the leader's position as received, tau_l old
        u = theta * (krp * (p[k] - leader) + krv * (vel[k] - v))
        u += kcp * (deg * p[k] - W @ p[kn]) + kcv * (deg * vel[k] - W @ vel[kn])
        vel[k + 1] = vel[k] + dt * u
        p[k + 1] = p[k] + dt * vel[k]
    return p[-1] - v * steps * dt


@pytest.mark.parametrize(("tau_l", "tau_n"), [(0.02, 0.08), (0.08, 0.02)])
def test_the_leader_and_neighbour_delays_each_lag_as_predicted(paper_graph, tau_l: float, tau_n: float) -> None:
    v = 1.5  # m/s, along the axis
    # 10 ms steps (the delays 2 and 8 steps): the settled errors are the continuous steady
    # state whatever the step (measured 7.67e-7 and 7.64e-7 off at 5 and 10 ms; 120 s to settle)
    simulated = _settled_errors(paper_graph, tau_l, tau_n, v, dt=1e-2)
    predicted = steady_delay_lag(paper_graph, PAPER_KR[:1, [0, 2]], PAPER_KC[:1, [0, 2]],
                                 np.full((paper_graph.N, 1), v), tau_n, leader_delay=tau_l)[:, 0]
    assert simulated == pytest.approx(predicted, abs=1e-5), (simulated, predicted)
    swapped = steady_delay_lag(paper_graph, PAPER_KR[:1, [0, 2]], PAPER_KC[:1, [0, 2]],
                               np.full((paper_graph.N, 1), v), tau_l, leader_delay=tau_n)[:, 0]
    assert np.max(np.abs(swapped - predicted)) > 0.02  # the two delays are told apart
