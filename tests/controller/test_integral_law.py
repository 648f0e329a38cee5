"""The formation law with integral action (controller/law.py): the stacked model's closed loop
reproduced, only received information used, the per-UAV law bit for bit the formation's, and
the anti-windup at the command limit."""

from __future__ import annotations

import numpy as np
import pytest

from uavform.controller.graph import CommGraph, paper_graph
from uavform.controller.law import FormationLaw, FormationLaws, FormationPlan, LeaderPlan
from uavform.controller.model import integral_error_model
from uavform.controller.paper_gains import PAPER_KC, PAPER_KR

PAPER = paper_graph()
PLAN = FormationPlan(
    offsets=((0, 0), (0, 0), (-1, -1), (1, -1), (-1, -1), (1, -1)),
    groups=(1, 2, 1, 1, 2, 2),
    leaders=(LeaderPlan((0.0, 0.0), (1.0, 0.2)), LeaderPlan((7.0, -1.0), (1.0, 0.2))),
    dimension=2,
)
#: The integral design of the paper graph with the 25 rad/s disk (docs/synthesis.md), rounded:
#: [K_q, K_p, K_v] per axis, as n x 3n on [q_x, q_y, p_x, p_y, v_x, v_y]; Fortran order as synthesized.
KR = np.asfortranarray(np.kron([[-1.0435, -4.7157, -13.6051]], np.eye(2)) + 0.0)
KC = np.asfortranarray(np.kron([[-0.4040, -1.8256, -5.2670]], np.eye(2)) + 0.0)
#: One UAV that receives its leader (at rest at the origin), for the anti-windup.
ALONE = CommGraph(1, [], [1])
ALONE_PLAN = FormationPlan(offsets=((0.0, 0.0),), groups=(1,), leaders=(LeaderPlan((0.0, 0.0), (0.0, 0.0)),),
                           dimension=2)


def _received(laws: FormationLaws, P: np.ndarray, V: np.ndarray, t: float) -> np.ndarray:
    """What every term receives now, without delay: the sender's state, or the leader's."""
    rows = [np.concatenate([P[j - 1], V[j - 1]]) for _, j in laws.slots]
    rows += [np.concatenate(PLAN.leaders[PLAN.groups[i - 1] - 1].state(t)) for i in laws.informed]
    return np.array(rows)


def test_the_law_flies_the_stacked_integral_model() -> None:
    """Double integrators under the law (its own integrators, formed from received states) and
    the closed loop of Eq. 6 on the integral model (q~ the integral of each UAV's absolute error,
    u = (Theta (x) Kr + L (x) Kc) [q~; p~; v~]), the same Euler steps: the same trajectories, as
    I_i = theta_i Kr_q q~_i + sum_j w_ij Kc_q (q~_i - q~_j). Under a constant disturbance both
    settle without position error."""
    rng = np.random.default_rng(2)
    laws = FormationLaws(PAPER, KR, KC, PLAN)
    P, V = np.array([PLAN.offset(i) for i in range(1, 7)]) + rng.normal(size=(6, 2)), rng.normal(size=(6, 2))
    P[1] += (7.0, -1.0)
    P2, V2, q = P.copy(), V.copy(), np.zeros((6, 2))
    K = np.kron(PAPER.Theta, KR) + np.kron(PAPER.L, KC)
    dt, omega = 0.02, rng.normal(size=(6, 2)) * 0.3
    for k in range(2500):
        t = k * dt
        u = laws.commands(t, np.hstack([P, V]), _received(laws, P, V, t), np.ones(8, dtype=bool))
        lead = np.array([PLAN.leaders[g - 1].state(t)[0] for g in PLAN.groups])
        p_err = P2 - lead - np.array([PLAN.offset(i) for i in range(1, 7)])
        v_err = V2 - np.array([PLAN.leaders[g - 1].velocity for g in PLAN.groups])
        if k:
            q += dt * p_err
        u2 = (K @ np.hstack([q, p_err, v_err]).reshape(-1)).reshape(6, 2)
        # pytest.approx(u2, abs=1e-9) without its per-element objects at each of 2500 steps
        # (abs alone: no relative tolerance either way)
        assert u.shape == u2.shape and np.abs(u - u2).max() <= 1e-9, (k, u, u2)
        P, V = P + dt * V, V + dt * (u + omega)
        P2, V2 = P2 + dt * V2, V2 + dt * (u2 + omega)
    assert np.abs(p_err).max() < 0.01 and np.abs(q).max() > 0.05  # converged, the integrals holding Omega


def test_a_follower_uses_only_what_it_receives() -> None:
    """UAV 3 receives only UAV 1: over a history of calls its command (and integrator) is bit for
    bit the same whatever the other UAVs' own states, the other slots and the leaders' rows."""
    histories = []
    for trial in range(2):
        other = np.random.default_rng(100 + trial)
        laws = FormationLaws(PAPER, KR, KC, PLAN)
        slot = laws.slots.index((3, 1))
        out = []
        for k in range(60):
            mine = np.random.default_rng(k)  # what UAV 3 has: its own state, its slot
            own = other.normal(size=(6, 4)) * 5
            received = other.normal(size=(8, 4)) * 5
            present = other.random(8) < 0.5
            own[2], received[slot], present[slot] = mine.normal(size=4), mine.normal(size=4), mine.random() < 0.8
            out.append((laws.commands(0.01 * k, own, received, present)[2], laws.integrators[2]))
        histories.append(out)
    for (u_a, i_a), (u_b, i_b) in zip(*histories):
        assert u_a.tobytes() == u_b.tobytes() and i_a.tobytes() == i_b.tobytes()
    assert np.abs(histories[0][-1][1]).max() > 0  # the integrator ran
    law3 = FormationLaw(3, PAPER, KR, KC, PLAN)  # a leader state or a non-neighbour given to it: ignored
    own = (np.array([-1.0, -1.0]), np.zeros(2))
    for t in (0.0, 0.5, 1.0):
        u1 = law3.command(t, own, {1: (np.full(2, 0.3), np.zeros(2))}, None)
    law3b = FormationLaw(3, PAPER, KR, KC, PLAN)
    for t in (0.0, 0.5, 1.0):
        u2 = law3b.command(t, own, {1: (np.full(2, 0.3), np.zeros(2)), 5: (np.ones(2), np.ones(2))},
                           (np.full(2, 100.0), np.zeros(2)))
    assert u1.tobytes() == u2.tobytes() and law3.integrator.tobytes() == law3b.integrator.tobytes()


@pytest.mark.parametrize("limit", [None, 3.0])
@pytest.mark.parametrize("compensation", ["none", "predict"])
def test_every_uav_law_is_the_formation_law_bit_for_bit(compensation, limit) -> None:
    """Integrators and all: FormationLaw per UAV equals its row of FormationLaws over a history
    with terms missing at random and random ages."""
    rng = np.random.default_rng(4)
    laws = FormationLaws(PAPER, KR, KC, PLAN, compensation, command_limit=limit)
    single = {i: FormationLaw(i, PAPER, KR, KC, PLAN, compensation, command_limit=limit) for i in range(1, 7)}
    terms = len(laws.slots) + len(laws.informed)
    for k in range(80):
        t = 0.02 * k
        own, received = rng.normal(size=(6, 4)) * 2, rng.normal(size=(terms, 4)) * 2
        present, ages = rng.random(terms) < 0.8, rng.uniform(0, 0.2, terms)
        u = laws.commands(t, own, received, present, ages)
        for row, i in enumerate(laws.uavs):
            slots = [s for s, (r, _) in enumerate(laws.slots) if r == i]
            neighbours = {laws.slots[s][1]: (received[s, :2], received[s, 2:]) for s in slots if present[s]}
            lk = len(laws.slots) + laws.informed.index(i) if i in laws.informed else None
            leader = (received[lk, :2], received[lk, 2:]) if lk is not None and present[lk] else None
            alone = single[i].command(t, (own[row, :2], own[row, 2:]), neighbours, leader,
                                      ages={laws.slots[s][1]: ages[s] for s in slots},
                                      leader_age=float(ages[lk]) if lk is not None else 0.0)
            assert alone.tobytes() == u[row].tobytes(), (k, i)
            assert single[i].integrator.tobytes() == laws.integrators[row].tobytes()
    if limit is not None:
        assert np.abs(u).max() <= limit


def test_a_missing_term_holds_its_share_and_the_plan_needs_nothing() -> None:
    law = FormationLaw(1, PAPER, KR, KC, PLAN)
    own = (np.array([0.5, 0.0]), np.zeros(2))
    leader = PLAN.leaders[0].state(0.0)
    law.command(0.0, own, {}, leader)
    law.command(0.1, own, {}, leader)  # only the leader's term: s = Kr_q p~
    assert law.integrator == pytest.approx(0.1 * KR[:, :2] @ np.array([0.5 - 0.0, 0.0]))
    held = law.integrator
    law.command(0.3, own, {}, None)  # nothing received: the integrator holds
    assert law.integrator.tobytes() == held.tobytes()
    laws = FormationLaws(PAPER, KR, KC, PLAN)  # every UAV in its planned place: no command, no integral
    for k in range(5):
        t = 3.0 + 0.1 * k
        P = np.array([PLAN.leaders[g - 1].state(t)[0] + PLAN.offset(i) for i, g in enumerate(PLAN.groups, 1)])
        V = np.array([PLAN.leaders[g - 1].velocity for g in PLAN.groups])
        u = laws.commands(t, np.hstack([P, V]), _received(laws, P, V, t), np.ones(8, dtype=bool))
        assert np.abs(u).max() < 1e-12 and np.abs(laws.integrators).max() < 1e-12


def test_anti_windup_stops_the_integrator_at_the_limit() -> None:
    """A UAV 10 m from its leader: with a 2 m/s^2 limit the command stays on the limit and the
    integrator stops where the command reached it; without, it grows all the while. It runs
    again once the error turns the increment inwards."""
    Kr, Kc = KR, KC
    limited = FormationLaw(1, ALONE, Kr, Kc, ALONE_PLAN, command_limit=2.0)
    free = FormationLaw(1, ALONE, Kr, Kc, ALONE_PLAN)
    own, leader = (np.array([10.0, 0.0]), np.zeros(2)), (np.zeros(2), np.zeros(2))
    history = []
    for k in range(100):
        u = limited.command(0.01 * k, own, {}, leader)
        free.command(0.01 * k, own, {}, leader)
        history.append(limited.integrator.copy())
        assert u[0] == -2.0 and u[1] == 0.0
    assert np.all(np.array(history) == 0.0)  # the proportional part alone exceeds the limit: never integrated
    assert free.integrator[0] == pytest.approx(0.99 * Kr[0, 0] * 10.0)
    # close to the leader the proportional command is inside the limit: the integrator runs until
    # the command reaches it, then holds
    near = FormationLaw(1, ALONE, Kr, Kc, ALONE_PLAN, command_limit=2.0)
    own = (np.array([0.4, 0.0]), np.zeros(2))  # proportional part -1.89 m/s^2
    values = [near.command(0.01 * k, own, {}, leader)[0] for k in range(300)]
    stopped = near.integrator.copy()
    assert values[1] > -2.0 and values[-1] == -2.0
    step = 0.01 * 1.0435 * 0.4
    assert -2.0 - (-4.7157 * 0.4) - step <= stopped[0] < -2.0 - (-4.7157 * 0.4)  # past the limit by one step at most
    near.command(3.5, own, {}, leader)
    assert near.integrator.tobytes() == stopped.tobytes()
    # an error on the other side: the increment points inwards and the integrator runs again
    near.command(3.6, (np.array([-0.1, 0.0]), np.zeros(2)), {}, leader)
    assert near.integrator[0] > stopped[0]


def test_the_limit_is_per_axis() -> None:
    """Each axis saturates and holds its integrator on its own: x at its limit, y inside."""
    law = FormationLaw(1, ALONE, KR, KC, ALONE_PLAN, command_limit=(2.0, 3.0))
    own, leader = (np.array([10.0, 0.1]), np.zeros(2)), (np.zeros(2), np.zeros(2))
    for k in range(50):
        u = law.command(0.01 * k, own, {}, leader)
    assert u[0] == -2.0 and -3.0 < u[1] < 0
    assert law.integrator[0] == 0.0 and law.integrator[1] < 0
    assert law._laws.frozen.tolist() == [[True, False]]


def test_anti_windup_cuts_the_overshoot_of_a_saturated_flight() -> None:
    """One UAV, 20 m off, its acceleration saturated at 1 m/s^2 (Euler, 10 ms): told the limit the
    law settles in 40 s with an overshoot of under 3 m; when the saturation is the plant's alone
    the integrator winds up and the UAV swings more than 10 m past its place."""
    def fly(limit_in_law: bool) -> tuple[float, float]:
        law = FormationLaw(1, ALONE, KR, KC, ALONE_PLAN, command_limit=1.0 if limit_in_law else None)
        p, v, overshoot, dt = np.array([20.0, 0.0]), np.zeros(2), 0.0, 0.01
        for k in range(4000):
            u = law.command(k * dt, (p, v), {}, (np.zeros(2), np.zeros(2)))
            u = np.clip(u, -1.0, 1.0)  # the plant's saturation
            p, v = p + dt * v, v + dt * u
            overshoot = max(overshoot, -p[0])
        return overshoot, float(abs(p[0]))

    (overshoot, error), (wound_up, _) = fly(True), fly(False)
    assert overshoot < 3.0 and error < 0.05
    assert wound_up > 10.0


def test_arguments_are_checked() -> None:
    with pytest.raises(ValueError, match="n x 2n"):
        FormationLaws(PAPER, KR, KC[:, :4], PLAN)
    with pytest.raises(ValueError, match="needs n x 3n gains"):
        FormationLaws(PAPER, PAPER_KR, PAPER_KC, PLAN, command_limit=2.0)
    for bad in (0.0, -1.0, float("inf"), float("nan"), True, (1.0, 2.0, 3.0), (1.0, 0.0)):
        with pytest.raises(ValueError, match="command_limit must be None, a finite number > 0"):
            FormationLaws(PAPER, KR, KC, PLAN, command_limit=bad)
    laws = FormationLaws(PAPER, KR, KC, PLAN)
    laws.commands(1.0, np.zeros((6, 4)), np.zeros((8, 4)), np.ones(8, dtype=bool))
    with pytest.raises(ValueError, match="time must not decrease"):
        laws.commands(0.5, np.zeros((6, 4)), np.zeros((8, 4)), np.ones(8, dtype=bool))
    laws.reset()
    laws.commands(0.5, np.zeros((6, 4)), np.zeros((8, 4)), np.ones(8, dtype=bool))  # after a reset: fine
    with pytest.raises(AttributeError, match="no integral action"):
        _ = FormationLaws(PAPER, PAPER_KR, PAPER_KC, PLAN).integrators
    assert integral_error_model(2).block("q") == slice(0, 2)  # the gains' layout: [K_q, K_p, K_v]
