"""Design constraints in Theorem 1 (controller/constraints.py): the pole regions and the gain
bound hold on the synthesized loop (both backends, the same optimum), cost a little gamma, leave
an unconstrained optimum that already satisfies them bit for bit, and the certificate fails
gains planted outside what was asked."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavform.controller.certificate import certify
from uavform.controller.closed_loop import closed_loop
from uavform.controller.constraints import DesignConstraints, pole_figures
from uavform.controller.graph import CommGraph, Edge, paper_graph
from uavform.controller.lmi import Theorem1LMI, Theorem1Point
from uavform.controller.model import DesignWeights
from uavform.controller.synthesis import synthesize
from uavform.errors import KeyedError

from .synthesis_memo import memo_synthesize

PAPER = paper_graph()


def ring(n: int) -> CommGraph:
    edges = [Edge(i, i % n + 1) for i in range(1, n + 1)] + [Edge(i % n + 1, i) for i in range(1, n + 1)]
    return CommGraph(n, tuple(edges), (1, 1) + (0,) * (n - 2))


@pytest.fixture(scope="module")
def free() -> object:
    return synthesize(PAPER, solver="clarabel")


@pytest.mark.parametrize("constraints", [
    DesignConstraints(max_frequency=15.0),
    DesignConstraints(max_frequency=20.0, min_decay=0.3),
    DesignConstraints(max_frequency=20.0, min_damping=0.7),
    DesignConstraints(max_gain=8.0),
], ids=["disk", "disk+decay", "disk+sector", "gain"])
def test_each_constraint_holds_on_the_loop_at_a_small_cost(constraints: DesignConstraints, free) -> None:
    result = memo_synthesize(PAPER, solver="clarabel", constraints=constraints)
    assert result.constrained and result.certificate.passed, result.certificate.failures
    figures = pole_figures(closed_loop(PAPER, DesignWeights.default(), result.Kr, result.Kc).A, result.Kr, result.Kc)
    assert figures["max_frequency"] <= constraints.max_frequency
    assert figures["spectral_abscissa"] <= -constraints.min_decay
    assert figures["min_damping"] >= constraints.min_damping
    assert constraints.max_gain is None or figures["gain_norm"] <= constraints.max_gain
    assert free.gamma < result.gamma < 1.1 * free.gamma  # the unconstrained optimum violates each


def test_both_backends_reach_the_same_constrained_optimum() -> None:
    constraints = DesignConstraints(max_frequency=20.0)
    casadi, clarabel = (memo_synthesize(PAPER, solver=s, constraints=constraints) for s in ("casadi", "clarabel"))
    assert casadi.gamma == pytest.approx(clarabel.gamma, rel=1e-4)
    assert casadi.gamma == pytest.approx(3.1922, abs=2e-4)  # documented: paper 3.1898 -> 3.1922 at 20 rad/s
    assert casadi.Kr == pytest.approx(clarabel.Kr, abs=2e-3) and casadi.Kc == pytest.approx(clarabel.Kc, abs=2e-3)


def test_an_inactive_constraint_leaves_the_design_bit_for_bit(free) -> None:
    """The paper's unconstrained optimum lies within |lambda| <= 25 rad/s with its own J: the
    constrained problem's optimum is that very point, returned as it is."""
    inactive = synthesize(PAPER, solver="clarabel", constraints=DesignConstraints(max_frequency=25.0))
    assert not inactive.constrained and inactive.certificate.passed
    assert inactive.Kr.tobytes() == free.Kr.tobytes() and inactive.mu == free.mu
    assert inactive.certificate.max_frequency == pytest.approx(22.64, abs=0.01)


def test_the_ring_gets_a_loop_its_inner_loops_can_follow() -> None:
    """A bidirectional ring of 6: unconstrained, velocity gains of -32 and eigenvalues near
    75 rad/s; within 25 rad/s for a few percent of gamma."""
    # Theorem 1 as the paper states it (depth weight 1); Clarabel ends 3e-5 short of negative
    # definite on this unconstrained one
    free = synthesize(ring(6), depth_weight=1.0)
    bounded = synthesize(ring(6), solver="clarabel", constraints=DesignConstraints(max_frequency=25.0), depth_weight=1.0)
    assert free.certificate.passed and abs(free.Kr[0, 2]) > 25
    assert pole_figures(closed_loop(ring(6), DesignWeights.default(), free.Kr, free.Kc).A, free.Kr, free.Kc)[
        "max_frequency"] > 60
    assert bounded.certificate.max_frequency <= 25.0 and bounded.gamma < 1.1 * free.gamma


def _planted(point: Theorem1Point, position: float, velocity: float) -> Theorem1Point:
    """The point with its gains' position and velocity columns scaled (``Y = K J``, J kept):
    what a corrupted solve or cache entry could hold."""
    Kr, Kc = point.Kr.copy(), point.Kc.copy()
    n = Kr.shape[0]
    for K in (Kr, Kc):
        K[:, :n] *= position
        K[:, n:] *= velocity
    return Theorem1Point(point.mu, point.J, Kr @ point.J, Kc @ point.J)


@pytest.mark.parametrize("constraints, position, velocity, failure", [
    (DesignConstraints(max_frequency=20.0), 1.0, 1.6, "largest |lambda|"),
    (DesignConstraints(max_gain=8.0), 1.0, 1.2, "gain norm"),
    (DesignConstraints(max_frequency=20.0, min_decay=0.3), 0.2, 1.0, "spectral abscissa"),
    (DesignConstraints(max_frequency=20.0, min_damping=0.7), 1.0, 0.1, "smallest damping ratio"),
], ids=["disk", "gain", "decay", "sector"])
def test_the_certificate_fails_gains_planted_outside_the_request(constraints: DesignConstraints, position: float,
                                                                   velocity: float, failure: str) -> None:
    # the constrained designs of the tests above (disk: the backends' test; gain, decay, sector:
    # test_each_constraint_holds...), solved once in this file (tests/controller/synthesis_memo.py)
    result = memo_synthesize(PAPER, solver="clarabel", constraints=constraints)
    lmi = Theorem1LMI(PAPER, DesignWeights.default(), constraints)
    assert certify(lmi, result.point).passed
    planted = certify(lmi, _planted(result.point, position, velocity))
    assert not planted.passed and any(failure in f for f in planted.failures), planted.failures


def test_pole_figures_of_a_known_loop() -> None:
    A = np.array([[0.0, 1.0], [-4.0, -2.0]])  # lambda = -1 +- j sqrt(3): |lambda| 2, damping 0.5
    figures = pole_figures(A, np.array([[3.0, 4.0]]), np.zeros((1, 2)))
    assert figures["spectral_abscissa"] == pytest.approx(-1.0)
    assert figures["max_frequency"] == pytest.approx(2.0) and figures["min_damping"] == pytest.approx(0.5)
    assert figures["gain_norm"] == pytest.approx(5.0)


@pytest.mark.parametrize("kwargs, key", [
    ({"max_gain": 0.0}, "max_gain"), ({"max_gain": math.inf}, "max_gain"), ({"min_decay": -1.0}, "min_decay"),
    ({"max_frequency": 0.0}, "max_frequency"), ({"max_frequency": math.nan}, "max_frequency"),
    ({"min_damping": 1.0}, "min_damping"), ({"min_decay": 5.0, "max_frequency": 4.0}, "min_decay"),
])
def test_bad_constraints_are_refused(kwargs: dict, key: str) -> None:
    with pytest.raises(KeyedError) as raised:
        DesignConstraints(**kwargs)
    assert raised.value.key == key and "\n" not in str(raised.value)
