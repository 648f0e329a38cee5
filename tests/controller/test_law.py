"""The per-UAV formation law (Eq. 4) against the stacked law of Eq. 5 with ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from uavform.controller.paper_gains import PAPER_KC, PAPER_KR
from uavform.controller.law import FormationLaw, FormationLaws, FormationPlan, LeaderPlan, _products

PLAN = FormationPlan(
    offsets=((0, 0), (0, 0), (-1, -1), (1, -1), (-1, -1), (1, -1)),
    groups=(1, 2, 1, 1, 2, 2),
    leaders=(LeaderPlan((0.0, 0.0), (1.0, 0.2)), LeaderPlan((7.0, -1.0), (1.0, 0.2))),
    dimension=2,
)


def stacked_errors(t: float, P: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Ground-truth xi~ (2n per UAV, stacked) using the leaders' absolute states."""
    rows = []
    for i in range(6):
        p_vl, v_vl = PLAN.leaders[PLAN.groups[i] - 1].state(t)
        rows.append(np.concatenate([P[i] - p_vl - PLAN.offset(i + 1), V[i] - v_vl]))
    return np.concatenate(rows)


def test_per_uav_law_equals_eq5(paper_graph) -> None:
    rng = np.random.default_rng(3)
    t = 4.2
    P, V = rng.normal(size=(6, 2)) * 3, rng.normal(size=(6, 2))
    u_stacked = (np.kron(paper_graph.Theta, PAPER_KR) + np.kron(paper_graph.L, PAPER_KC)) @ stacked_errors(t, P, V)
    for i in range(1, 7):
        law = FormationLaw(i, paper_graph, PAPER_KR, PAPER_KC, PLAN)
        neighbours = {j: (P[j - 1], V[j - 1]) for j in law.weights}
        leader = PLAN.leaders[PLAN.groups[i - 1] - 1].state(t) if law.theta else None
        u = law.command(t, (P[i - 1], V[i - 1]), neighbours, leader)
        assert u == pytest.approx(u_stacked[2 * (i - 1): 2 * i], abs=1e-12)


def test_information_structure(paper_graph) -> None:
    """UAV 3 uses only UAV 1; UAVs without theta ignore a leader state even if given one."""
    law3 = FormationLaw(3, paper_graph, PAPER_KR, PAPER_KC, PLAN)
    assert list(law3.weights) == [1] and not law3.theta
    own = (np.array([-1.0, -1.0]), np.zeros(2))
    u1 = law3.command(0.0, own, {1: (np.zeros(2), np.zeros(2))}, None)
    u2 = law3.command(0.0, own, {1: (np.zeros(2), np.zeros(2)), 5: (np.ones(2), np.ones(2))},
                      (np.full(2, 100.0), np.zeros(2)))
    assert np.array_equal(u1, u2)


def test_formation_at_rest_in_the_plan_needs_no_command(paper_graph) -> None:
    """Every UAV exactly at leader + offset with the leader's velocity: all commands zero."""
    t = 10.0
    for i in range(1, 7):
        law = FormationLaw(i, paper_graph, PAPER_KR, PAPER_KC, PLAN)

        def state(k: int) -> tuple[np.ndarray, np.ndarray]:
            p, v = PLAN.leaders[PLAN.groups[k - 1] - 1].state(t)
            return p + PLAN.offset(k), v

        leader = PLAN.leaders[PLAN.groups[i - 1] - 1].state(t)
        u = law.command(t, state(i), {j: state(j) for j in law.weights}, leader)
        assert np.allclose(u, 0.0, atol=1e-12)


def test_missing_neighbour_contributes_nothing(paper_graph) -> None:
    law = FormationLaw(1, paper_graph, PAPER_KR, PAPER_KC, PLAN)
    own = (np.array([0.5, 0.0]), np.zeros(2))
    leader = PLAN.leaders[0].state(0.0)
    only_leader = law.command(0.0, own, {}, leader)
    assert only_leader == pytest.approx(PAPER_KR @ np.array([0.5, 0.0, -1.0, -0.2]))


def test_gain_shape_checked(paper_graph) -> None:
    with pytest.raises(ValueError, match="n x 2n"):
        FormationLaw(1, paper_graph, PAPER_KR[:, :3], PAPER_KC, PLAN)


@pytest.mark.parametrize(("change", "key", "problem"), [
    ({"dimension": 3}, "leaders[0].position", "expected 3 numbers (dimension = 3), got 2"),
    ({"offsets": PLAN.offsets[:5] + ((1.0, 2.0, 3.0),)}, "offsets[5]", "expected 2 numbers (dimension = 2), got 3"),
    ({"groups": (1, 2, 1, 1, 3, 2)}, "groups[4]", "leader 3 does not exist (there are 2 leaders, numbered 1..2)"),
    ({"groups": (1, 2)}, "groups", "expected 6 entries (one per offset), got 2"),
    ({"dimension": 4}, "dimension", "must be 2 or 3, got 4"),
])
def test_plan_errors_are_keyed(change: dict, key: str, problem: str) -> None:
    import dataclasses

    from uavform.controller.law import PlanError

    with pytest.raises(PlanError) as info:
        dataclasses.replace(PLAN, **change)
    assert (info.value.key, info.value.problem()) == (key, problem)


def test_predict_uses_states_extrapolated_by_their_age(paper_graph) -> None:
    """compensation = "predict" equals the paper's law fed the states at the time of use, for
    neighbours and leaders moving at constant velocity; "none" ignores the ages."""
    rng = np.random.default_rng(11)
    t, tau = 6.0, 0.15
    P, V = rng.normal(size=(6, 2)) * 2, rng.normal(size=(6, 2))
    for i in range(1, 7):
        exact = FormationLaw(i, paper_graph, PAPER_KR, PAPER_KC, PLAN)
        predict = FormationLaw(i, paper_graph, PAPER_KR, PAPER_KC, PLAN, compensation="predict")
        none = FormationLaw(i, paper_graph, PAPER_KR, PAPER_KC, PLAN, compensation="none")
        own = (P[i - 1], V[i - 1])
        now = {j: (P[j - 1], V[j - 1]) for j in exact.weights}
        old = {j: (P[j - 1] - V[j - 1] * tau, V[j - 1]) for j in exact.weights}  # sampled tau ago
        leader_now = PLAN.leaders[PLAN.groups[i - 1] - 1].state(t) if exact.theta else None
        leader_old = PLAN.leaders[PLAN.groups[i - 1] - 1].state(t - tau) if exact.theta else None
        ages = dict.fromkeys(exact.weights, tau)
        u_exact = exact.command(t, own, now, leader_now)
        assert predict.command(t, own, old, leader_old, ages=ages, leader_age=tau) == pytest.approx(u_exact, abs=1e-12)
        lagging = none.command(t, own, old, leader_old, ages=ages, leader_age=tau)
        assert lagging == pytest.approx(exact.command(t, own, old, leader_old), abs=0)
        assert np.abs(lagging - u_exact).max() > 1e-3  # the delay matters without compensation


def test_unknown_compensation_is_refused(paper_graph) -> None:
    with pytest.raises(ValueError, match="compensation must be one of none, predict, got 'smith'"):
        FormationLaw(1, paper_graph, PAPER_KR, PAPER_KC, PLAN, compensation="smith")


def test_stacked_products_have_the_bits_of_single_products() -> None:
    """The formation's law evaluates every gain-vector product of a step in one stacked matmul;
    each must be bit for bit the product of one gain and one vector (what a per-UAV law
    computes), else a UAV's command would depend on the size of the formation."""
    rng = np.random.default_rng(5)
    for n in (2, 3):
        K, d = rng.normal(size=(n, 2 * n)), rng.normal(size=(500, 2 * n)) * 10.0 ** rng.integers(-8, 4, size=(500, 1))
        single = np.array([K @ row for row in d])
        assert np.array_equal(_products(K, d), single)
        assert np.array_equal(_products(K, d[:1]), single[:1])


@pytest.mark.parametrize("compensation", ["none", "predict"])
def test_the_formation_law_is_every_uav_law_at_once(paper_graph, compensation) -> None:
    """FormationLaws (all UAVs, one evaluation) gives every UAV's FormationLaw command bit for
    bit, with neighbours and the leader missing at random and random ages."""
    rng = np.random.default_rng(17)
    laws = FormationLaws(paper_graph, PAPER_KR, PAPER_KC, PLAN, compensation)
    single = {i: FormationLaw(i, paper_graph, PAPER_KR, PAPER_KC, PLAN, compensation) for i in range(1, 7)}
    assert laws.slots == tuple((i, j) for i in range(1, 7) for j in single[i].weights)
    for trial in range(20):
        t = float(rng.uniform(0.0, 30.0))
        own = rng.normal(size=(6, 4)) * 3
        received, ages = rng.normal(size=(len(laws.slots), 4)) * 3, rng.uniform(0.0, 0.3, len(laws.slots))
        present = rng.random(len(laws.slots)) < 0.7
        leader, leader_ages = rng.normal(size=(6, 4)) * 3, rng.uniform(0.0, 0.3, 6)
        leader_present = rng.random(6) < 0.7
        u = laws.commands(t, own, received, present, leader, leader_present, ages=ages, leader_ages=leader_ages)
        for row, i in enumerate(laws.uavs):
            slots = [k for k, (r, _) in enumerate(laws.slots) if r == i]
            neighbours = {laws.slots[k][1]: (received[k, :2], received[k, 2:]) for k in slots if present[k]}
            expected = single[i].command(t, (own[row, :2], own[row, 2:]), neighbours,
                                         (leader[row, :2], leader[row, 2:]) if leader_present[row] else None,
                                         ages={laws.slots[k][1]: ages[k] for k in slots},
                                         leader_age=float(leader_ages[row]))
            assert np.array_equal(u[row], expected), (trial, i)
