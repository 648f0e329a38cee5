"""Steady formation lag under delay (controller/delay.py) against an independent simulation."""

from __future__ import annotations

import numpy as np
import pytest

from uavform.controller.paper_gains import PAPER_KC, PAPER_KR
from uavform.controller.delay import steady_delay_lag
from uavform.controller.graph import CommGraph, formation_graph
from uavform.orchestrator.scenario import load_scenario


def paper_graph() -> CommGraph:
    return load_scenario().graph


def test_paper_ratios() -> None:
    """With the paper's gains: 1.39 v tau for UAVs 1-2, 2.39 v tau for UAVs 3-6 (per axis)."""
    v = np.tile([1.0, 0.2], (6, 1))
    e = steady_delay_lag(paper_graph(), PAPER_KR, PAPER_KC, v, 0.1)
    ratio = 1 + PAPER_KC[0, 0] / PAPER_KR[0, 0]
    assert e[:2] == pytest.approx(-ratio * 0.1 * v[:2])
    assert e[2:] == pytest.approx(-(ratio + 1) * 0.1 * v[2:])
    assert steady_delay_lag(paper_graph(), PAPER_KR, PAPER_KC, v, 0.0) == pytest.approx(np.zeros((6, 2)))


def test_matches_a_delayed_double_integrator_simulation() -> None:
    """Independent check: integrate Eq. 4 on double integrators with delayed neighbour and
    leader states (method of steps on a fine grid) and compare the settled errors."""
    graph = formation_graph(6)
    # dt = 5 ms (tau = 40 steps; Euler's dt |lambda| about 0.1): the settled errors do not depend
    # on the step (measured: 4.69e-4 from the formula's at 1, 2, 5 and 10 ms); 60 s to settle
    tau, dt = 0.2, 5e-3
    (krp, krv), (kcp, kcv) = PAPER_KR[0, [0, 2]], PAPER_KC[0, [0, 2]]
    theta, W = np.asarray(graph.theta, dtype=float), graph.W
    deg = W.sum(axis=1)
    v_leader, steps, lag = 1.0, int(60 / dt), int(round(tau / dt))
    p, vel = np.zeros((steps + 1, 6)), np.zeros((steps + 1, 6))
    p[0] = np.linspace(-0.5, 0.5, 6)
    for k in range(steps):
        kd = max(k - lag, 0)  # the received samples are tau old
        u = theta * (krp * (p[k] - v_leader * kd * dt) + krv * (vel[k] - v_leader))
        u += kcp * (deg * p[k] - W @ p[kd]) + kcv * (deg * vel[k] - W @ vel[kd])
        vel[k + 1] = vel[k] + dt * u
        p[k + 1] = p[k] + dt * vel[k]
    e_sim = p[-1] - v_leader * steps * dt
    e = steady_delay_lag(graph, PAPER_KR[:1, [0, 2]], PAPER_KC[:1, [0, 2]], np.full((6, 1), v_leader), tau)
    assert e_sim == pytest.approx(e[:, 0], abs=0.01)
    assert np.ptp(e[:, 0]) > 0.1  # the UAVs lag by different amounts: the check is not trivial


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="n x 2n"):
        steady_delay_lag(paper_graph(), PAPER_KR[:, :2], PAPER_KC, np.zeros((6, 2)), 0.1)
    with pytest.raises(ValueError, match="velocities"):
        steady_delay_lag(paper_graph(), PAPER_KR, PAPER_KC, np.zeros((5, 2)), 0.1)
    with pytest.raises(ValueError, match="delays"):
        steady_delay_lag(paper_graph(), PAPER_KR, PAPER_KC, np.zeros((6, 2)), -0.1)
