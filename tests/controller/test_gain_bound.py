"""The H-infinity bound Theorem 1's LMI certifies for given gains (controller/gain_bound.py)."""

from __future__ import annotations

import numpy as np
import pytest

from uavform.controller.certificate import analyse_gains
from uavform.controller.gain_bound import lmi_bound
from uavform.controller.graph import CommGraph, Edge, chain_graph
from uavform.controller.lmi import Theorem1LMI
from uavform.controller.model import DesignWeights
from uavform.controller.paper_gains import PAPER_KC, PAPER_KR


def _certifies(graph: CommGraph, weights: DesignWeights, Kr: np.ndarray, Kc: np.ndarray, mu: float,
               J: np.ndarray) -> bool:
    """Written out here: Theorem 1's LMI at (mu, J, Yr = Kr J, Yc = Kc J) is negative definite."""
    lmi = Theorem1LMI(graph, weights)
    M = lmi.evaluate(lmi.join(mu, J, Kr @ J, Kc @ J))
    return bool(np.linalg.eigvalsh(M).max() < 0 and np.linalg.eigvalsh(J).min() > 0)


RING = CommGraph(4, [Edge(i, i % 4 + 1) for i in range(1, 5)] + [Edge(i % 4 + 1, i) for i in range(1, 5)],
                 [1, 0, 0, 0])


@pytest.mark.parametrize("graph, n", [("paper", 2), (RING, 2), (chain_graph(4), 2), (chain_graph(3), 3)],
                         ids=["paper-2d", "ring4", "chain4", "chain3-3d"])
def test_the_bound_of_synthesized_gains_is_their_gamma(graph, n, paper_graph, session_synthesize) -> None:
    """Theorem 1's own gains: the synthesis' J is feasible for them, and any (mu, J) with Y = K J
    is a point of the synthesis' LMI, so the bound for the gains is the synthesis' gamma (the
    synthesis by the other backend, CasADi's barrier method: an independent solve)."""
    graph = paper_graph if graph == "paper" else graph
    weights = DesignWeights.default(n)
    # the bound is for rho = 1; solved once a session (the 3-D chain's casadi design is also
    # test_synthesis.py's test_three_dimensional_formation's: tests/controller/conftest.py)
    result = session_synthesize(graph, weights, solver="casadi", depth_weight=1.0)
    bound = lmi_bound(graph, weights, result.Kr, result.Kc)
    assert bound is not None and bound.passed
    assert bound.gamma == pytest.approx(result.gamma, rel=2e-4)
    assert result.certificate.hinf_norm <= bound.gamma
    assert _certifies(graph, weights, result.Kr, result.Kc, bound.mu, bound.J)


def test_the_paper_gains_bound_is_certified_and_above_the_true_norm(paper_graph, default_weights) -> None:
    bound = lmi_bound(paper_graph, default_weights, PAPER_KR, PAPER_KC)
    true_norm = analyse_gains(paper_graph, default_weights, PAPER_KR, PAPER_KC).hinf_norm
    assert bound is not None and bound.passed and bound.gamma >= true_norm
    assert bound.gamma == pytest.approx(3.1931, abs=2e-3)  # the paper's gains on the paper's graph
    assert _certifies(paper_graph, default_weights, PAPER_KR, PAPER_KC, bound.mu, bound.J)
    assert not _certifies(paper_graph, default_weights, PAPER_KR, PAPER_KC, 0.99 * bound.mu, bound.J)


def test_the_gains_are_held_fixed(paper_graph, default_weights) -> None:
    """Stronger gains give another bound: the program did not move the gains."""
    stronger = lmi_bound(paper_graph, default_weights, 2 * PAPER_KR, 2 * PAPER_KC)
    paper = lmi_bound(paper_graph, default_weights, PAPER_KR, PAPER_KC)
    assert stronger is not None and paper is not None
    assert abs(stronger.gamma - paper.gamma) > 0.01
    true_norm = analyse_gains(paper_graph, default_weights, 2 * PAPER_KR, 2 * PAPER_KC).hinf_norm
    assert true_norm <= stronger.gamma


def test_unstable_gains_have_no_bound(paper_graph, default_weights) -> None:
    assert lmi_bound(paper_graph, default_weights, -PAPER_KR, -PAPER_KC) is None
