"""Margin, delay and lag analysis with integral action (controller/margin.py, margin_pade.py,
delay.py) against independent computations: the roots of the characteristic polynomial, the
closed loop of Eq. 6 on the integral model, Pade models, the Chen-Gu-Nett pencil, and a
simulation of the law with delayed states."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from tests.controller.test_margin import chen_gu_nett
from uavform.controller.closed_loop import closed_loop
from uavform.controller.delay import steady_delay_lag
from uavform.controller.graph import CommGraph, Edge, paper_graph
from uavform.controller.law import FormationLaws, FormationPlan, LeaderPlan
from uavform.controller.margin import PlantResponse, axis_loops, delay_margin, unstable_roots
from uavform.controller.margin_pade import closed_loop as pade_loop
from uavform.controller.margin_pade import pade_margin
from uavform.controller.model import DesignWeights

PAPER = paper_graph()
#: Two UAVs, both leader-informed, each receiving the other.
PAIR = CommGraph(2, [Edge(1, 2), Edge(2, 1)], [1, 1])
#: The integral design of the paper graph (25 rad/s disk, docs/synthesis.md), rounded, [K_q, K_p, K_v].
KR = np.kron([[-1.0435, -4.7157, -13.6051]], np.eye(2))
KC = np.kron([[-0.4040, -1.8256, -5.2670]], np.eye(2))
PLAN = FormationPlan(
    offsets=((0, 0), (0, 0), (-1, -1), (1, -1), (-1, -1), (1, -1)),
    groups=(1, 2, 1, 1, 2, 2),
    leaders=(LeaderPlan((0.0, 0.0), (1.0, 0.2)), LeaderPlan((7.0, -1.0), (1.0, 0.2))),
    dimension=2,
)


def _same_roots(a: np.ndarray, b: np.ndarray, tol: float) -> bool:
    D = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    rows, cols = linear_sum_assignment(D)
    return len(a) == len(b) and float(D[rows, cols].max()) < tol


def _pair_polynomial(kr: tuple, kc: tuple) -> np.ndarray:
    """det Delta(s, 0) of the pair, multiplied through by s: (s^3 - own(s))^2 - kc~(s)^2, with
    own = kr~ + kc~ (each UAV: its leader and one neighbour), kr~(s) = kr_q + kr_p s + kr_v s^2."""
    kr_t, kc_t = np.array(kr[::-1]), np.array(kc[::-1])  # numpy order: s^2, s, 1
    m = np.polysub([1.0, 0.0, 0.0, 0.0], np.polyadd(kr_t, kc_t))
    return np.polysub(np.polymul(m, m), np.polymul(kc_t, kc_t))


@pytest.mark.parametrize(("kr", "kc"), [
    ((-0.5, -1.0, -1.0), (-0.3, -1.0, -0.2)),   # stable
    ((-2.0, -1.0, -1.0), (-0.3, -1.0, -0.2)),   # too much integral gain: unstable
    ((-1.0, -2.0, 0.5), (-0.2, -0.5, 0.1)),     # velocity feedback of the wrong sign
    ((0.3, -2.0, -2.0), (-0.1, -1.0, -1.0)),    # an integral gain of the wrong sign
])
def test_the_root_count_is_that_of_the_characteristic_polynomial(kr, kc) -> None:
    """At tau = 0 the argument-principle count with s^3 equals the right-half-plane roots of the
    pair's degree-6 polynomial (numpy.roots), for stable and unstable gains."""
    loop = axis_loops(PAIR, np.array([kr]), np.array([kc]))[0]
    assert loop.order == 3
    roots = np.roots(_pair_polynomial(kr, kc))
    assert unstable_roots(loop) == int(np.sum(roots.real > 0))


def test_the_root_count_of_the_integral_design_on_the_paper_graph() -> None:
    """The closed loop of Eq. 6 on the integral model (numpy) has python-control's poles of the
    interconnection, and no root in the right half plane, as the count says; with a 20 rad/s
    inner loop the count finds the two unstable pairs the Pade model has."""
    loop = axis_loops(PAPER, KR, KC)[0]
    eigs = np.linalg.eigvals(closed_loop(PAPER, DesignWeights.default_integral(), KR, KC).A)
    poles = pade_loop(loop, 0.0, 1).poles()
    assert _same_roots(np.concatenate([poles, poles]), eigs, 1e-8)
    assert eigs.real.max() < 0 and unstable_roots(loop) == 0
    wf, zeta, T = 20.0, 0.7, 0.0055
    lag = PlantResponse("lag", lambda w: wf**2 / ((1j * w) ** 2 + 2 * zeta * wf * 1j * w + wf**2) * np.exp(-1j * w * T))
    lagged = pade_loop(loop, 0.0, 8, (wf, zeta, T)).poles()
    assert unstable_roots(loop, lag) == int(np.sum(lagged.real > 0)) == 2
    margin = delay_margin(PAPER, KR, KC, lag)
    assert margin.margin == 0.0 and margin.unstable_at_zero == 4  # both axes
    assert delay_margin(PAPER, KR, KC).delay_independent  # on the double integrator


def _cgn_integral(loop) -> list[tuple[float, float]]:
    """Imaginary-axis roots (w, tau) of x' = A0 x + A1 x(t - tau), x = [q; p; v] (3N) of one
    axis, by the Chen-Gu-Nett pencil of tests/controller/test_margin.py."""
    N, W = loop.size, loop.W
    own = [loop.theta * loop.kr[c] + W.sum(axis=1) * loop.kc[c] for c in range(3)]
    Z, I = np.zeros((N, N)), np.eye(N)
    A0 = np.block([[Z, I, Z], [Z, Z, I], [np.diag(own[0]), np.diag(own[1]), np.diag(own[2])]])
    A1 = np.block([[Z, Z, Z], [Z, Z, Z], [-loop.kc[0] * W, -loop.kc[1] * W, -loop.kc[2] * W]])
    return chen_gu_nett(A0, A1)


def test_the_delay_margin_with_integral_gains_against_pade_and_the_pencil() -> None:
    """A pair with a finite margin (1.45 s at 1.31 rad/s): the exact method, Pade models of rising
    order (to 1e-6 at order 6) and the Chen-Gu-Nett pencil on the [q; p; v] state agree."""
    Kr, Kc = np.array([[-0.5, -1.0, -1.0]]), np.array([[-0.3, -1.0, -0.2]])
    exact = delay_margin(PAIR, Kr, Kc)
    assert exact.stable_at_zero and exact.margin == pytest.approx(1.4502, abs=1e-4)
    loop = axis_loops(PAIR, Kr, Kc)[0]
    errors = [abs(pade_margin(loop, k, 0.5 * exact.margin, 1.5 * exact.margin) / exact.margin - 1) for k in (1, 2, 6)]
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-6
    w, tau = _cgn_integral(loop)[0]
    assert tau == pytest.approx(exact.margin, rel=1e-6) and w == pytest.approx(exact.omega, rel=1e-6)


def test_integral_loops_are_checked() -> None:
    with pytest.raises(ValueError, match="couples the axes"):
        axis_loops(PAPER, KR + np.kron([[0.1, 0, 0]], [[0, 1], [0, 0]]), KC)
    with pytest.raises(ValueError, match="n x 3n: integral action"):
        axis_loops(PAPER, KR, KC[:, :4])
    with pytest.raises(ValueError, match="imaginary axis at 0"):  # no integral feedback: a root at s = 0
        unstable_roots(axis_loops(PAIR, np.array([[0.0, -1.0, -1.0]]), np.array([[0.0, -1.0, -0.2]]))[0])


def _flown_lag(compensation: str, tau: float) -> np.ndarray:
    """The paper's formation under the law with integral action on double integrators (Euler,
    20 ms: tau = 0.1 s is 5 steps; the settled errors do not depend on the step, measured 4.36e-6
    and 4.22e-6 off the prediction at 10 and 20 ms, 1.04e-5 and 1.02e-5 from 0 with "predict"),
    every received state (neighbours' and leaders') tau old: the errors after 60 s (about ten
    times the slowest time constant)."""
    dt = 0.02
    lag = round(tau / dt)
    laws = FormationLaws(PAPER, KR, KC, PLAN, compensation)
    h = np.array([PLAN.offset(i) for i in range(1, 7)])

    def lead(t: float) -> np.ndarray:
        return np.array([PLAN.leaders[g - 1].state(t)[0] for g in PLAN.groups])

    P = lead(0.0) + h + np.linspace(-0.5, 0.5, 12).reshape(6, 2)
    V = np.tile([1.0, 0.2], (6, 1))
    history = [np.hstack([P, V])] * (lag + 1)
    ages = np.full(len(laws.slots) + len(laws.informed), tau)
    steps = int(60 / dt)
    for k in range(steps):
        t = k * dt
        old = history[-1 - lag]
        received = [old[j - 1] for _, j in laws.slots]
        received += [np.concatenate(PLAN.leaders[PLAN.groups[i - 1] - 1].state(max(t - tau, 0.0))) for i in laws.informed]
        u = laws.commands(t, np.hstack([P, V]), np.array(received), np.ones(len(ages), dtype=bool), ages)
        P, V = P + dt * V, V + dt * u
        history = history[-lag:] + [np.hstack([P, V])] if lag else [np.hstack([P, V])]
    return P - lead(steps * dt) - h


def test_the_steady_lag_with_integral_action_matches_a_delayed_flight() -> None:
    """Integral action does not remove the lag a delay causes (delay.py, derived there): the law
    flown with 0.1 s old states settles at the predicted errors (-1.39 and -2.39 v tau), and with
    compensation = "predict" at none."""
    tau, v = 0.1, np.tile([1.0, 0.2], (6, 1))
    predicted = steady_delay_lag(PAPER, KR, KC, v, tau)
    ratio = 1 + KC[0, 0] / KR[0, 0]
    assert predicted[:2] == pytest.approx(-ratio * tau * v[:2]) and predicted[2:] == pytest.approx(-(ratio + 1) * tau * v[2:])
    flown = _flown_lag("none", tau)
    assert flown == pytest.approx(predicted, abs=1e-4)
    assert np.abs(_flown_lag("predict", tau)).max() < 1e-4
