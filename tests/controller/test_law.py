"""The per-UAV formation law (Eq. 4) against the stacked law of Eq. 5 with ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from uavform.controller.graph import CommGraph, Edge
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
        for K in (rng.normal(size=(n, 2 * n)), np.asfortranarray(rng.normal(size=(n, 2 * n)))):  # synthesized: F order
            d = rng.normal(size=(500, 2 * n)) * 10.0 ** rng.integers(-8, 4, size=(500, 1))
            single = np.array([K @ row for row in d])
            assert np.array_equal(_products(K, d), single)
            assert np.array_equal(_products(K, d[:1]), single[:1])


def _eq4_in_order(laws: FormationLaws, plan: FormationPlan, row: int, t: float, own: np.ndarray,
                  received: np.ndarray, present: np.ndarray, ages: np.ndarray, predict: bool) -> np.ndarray:
    """Eq. 4 for UAV ``laws.uavs[row]`` written out term by term in the documented order (0,
    then its leader's term, then its neighbours' in edge order), each product ``K @ d``."""
    i, n = laws.uavs[row], laws.n
    h = np.concatenate([plan.offset(i), np.zeros(n)])
    e = own[row] - h
    u = np.zeros(n)

    def state(k: int) -> np.ndarray:
        x = received[k].copy()
        if predict:
            x[:n] = received[k, :n] + received[k, n:] * ages[k]
        return x

    if i in laws.informed:
        k = len(laws.slots) + laws.informed.index(i)
        if present[k]:
            u = u + laws.Kr @ (e - state(k))
    for k, (receiver, j) in enumerate(laws.slots):
        if receiver != i or not present[k]:
            continue
        rel = state(k) - np.concatenate([plan.offset(j), np.zeros(n)])
        if plan.groups[i - 1] != plan.groups[j - 1]:
            rel = rel + np.hstack(plan.leader_relative(i, j, t))
        u = u + laws.weights[k, 0] * (laws.Kc @ (e - rel))
    return u


#: Every UAV hears 3 to 5 others, weights not 1: sums of up to 6 terms, whose order shows in their bits.
DENSE = CommGraph(6, [Edge(i, j, 0.5 + 0.25 * ((i * j) % 5)) for i in range(1, 7) for j in range(1, 7)
                      if i != j and (i + j) % 4 != 1], [1, 0, 1, 0, 0, 1])


#: PLAN in 3-D: the same offsets at zero height, the leaders climbing.
PLAN3 = FormationPlan(offsets=tuple((*h, 0.0) for h in PLAN.offsets), groups=PLAN.groups,
                      leaders=(LeaderPlan((0.0, 0.0, 10.0), (1.0, 0.2, 0.1)), LeaderPlan((7.0, -1.0, 12.0), (1.0, 0.2, -0.1))),
                      dimension=3)


def _gains(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The paper's gains (n = 2), or n x 2n gains of the same size; Fortran-ordered, as synthesized gains are."""
    if n == 2:
        return np.asfortranarray(PAPER_KR), np.asfortranarray(PAPER_KC)
    rng = np.random.default_rng(3)
    return np.asfortranarray(rng.normal(size=(3, 6))), np.asfortranarray(rng.normal(size=(3, 6)))


@pytest.mark.parametrize("compensation", ["none", "predict"])
@pytest.mark.parametrize("dense", [False, True], ids=["paper graph", "dense graph"])
@pytest.mark.parametrize("n", [2, 3])
def test_the_formation_law_is_every_uav_law_at_once(paper_graph, compensation, dense, n) -> None:
    """FormationLaws (all UAVs, one evaluation) gives bit for bit Eq. 4 written out per UAV
    and every UAV's FormationLaw command, with neighbours and the leader missing at random,
    random ages, exact zeros and NaNs."""
    rng = np.random.default_rng(17)
    graph, plan, (Kr, Kc) = DENSE if dense else paper_graph, PLAN if n == 2 else PLAN3, _gains(n)
    laws = FormationLaws(graph, Kr, Kc, plan, compensation)
    single = {i: FormationLaw(i, graph, Kr, Kc, plan, compensation) for i in range(1, 7)}
    assert laws.slots == tuple((i, j) for i in range(1, 7) for j in single[i].weights)
    assert laws.informed == tuple(i for i in range(1, 7) if graph.theta[i - 1])
    terms = len(laws.slots) + len(laws.informed)
    for trial in range(40):
        t = float(rng.uniform(0.0, 30.0))
        own = rng.normal(size=(6, 2 * n)) * 3
        received, ages = rng.normal(size=(terms, 2 * n)) * 3, rng.uniform(0.0, 0.3, terms)
        present = rng.random(terms) < 0.7
        if trial % 5 == 0:  # exact zeros: a UAV in its planned place, states equal to the plan
            own[:] = np.array([[*plan.offset(i), *np.zeros(n)] for i in range(1, 7)])
            received[:] = -0.0
        if trial % 7 == 0:
            received[int(rng.integers(terms)), 0] = np.nan
        u = laws.commands(t, own, received, present, ages)
        for row, i in enumerate(laws.uavs):
            expected = _eq4_in_order(laws, plan, row, t, own, received, present, ages, compensation == "predict")
            assert u[row].tobytes() == expected.tobytes(), (trial, i)
            slots = [k for k, (r, _) in enumerate(laws.slots) if r == i]
            neighbours = {laws.slots[k][1]: (received[k, :n], received[k, n:]) for k in slots if present[k]}
            lk = len(laws.slots) + laws.informed.index(i) if i in laws.informed else None
            leader = (received[lk, :n], received[lk, n:]) if lk is not None and present[lk] else None
            alone = single[i].command(t, (own[row, :n], own[row, n:]), neighbours, leader,
                                      ages={laws.slots[k][1]: ages[k] for k in slots},
                                      leader_age=float(ages[lk]) if lk is not None else 0.0)
            assert alone.tobytes() == u[row].tobytes(), (trial, i)


def test_leader_positions_are_its_states_bit_for_bit() -> None:
    """leaders.csv is written from LeaderPlan.positions: each row must be state(t)'s position."""
    times = np.arange(0, 12_001, 7) * 0.01
    for leader in (*PLAN.leaders, *PLAN3.leaders):
        rows = leader.positions(times)
        assert rows.shape == (len(times), len(leader.position))
        assert rows.tobytes() == np.array([leader.state(t)[0] for t in times.tolist()]).tobytes()
