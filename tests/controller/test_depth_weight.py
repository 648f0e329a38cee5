"""Theorem 1 with a Lyapunov matrix weighted by depth (controller/lmi.py, "Depth weighting"):
the LMI is the bounded-real lemma of P = Delta (x) J^-1 after the congruence the docstring
states (checked against that lemma written out in numpy), rho = 1 is the paper's LMI bit for
bit, a weight below 1 certifies a smaller bound on a chain, and the automatic choice falls
back to it only when the paper's Theorem 1 has no certified design."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from uavform.controller.closed_loop import closed_loop
from uavform.controller.constraints import DesignConstraints
from uavform.controller.graph import CommGraph, Edge, chain_graph, paper_graph
from uavform.controller.hinf import hinf_norm
from uavform.controller.lmi import Theorem1LMI
from uavform.controller.model import DesignWeights
from uavform.controller.synthesis import InfeasibleSynthesis, synthesize
from uavform.controller import synthesis_cache
from uavform.controller.synthesis_cache import cached_synthesize
from uavform.errors import KeyedError

from .synthesis_memo import memo_synthesize

DISK = DesignConstraints(max_frequency=25.0)


def test_depths_are_hops_from_the_nearest_leader_informed_uav() -> None:
    assert chain_graph(5).depths.tolist() == [0, 1, 2, 3, 4]
    assert paper_graph().depths.tolist() == [0, 0, 1, 1, 1, 1]
    # 4 hears 3 (depth 2) and 1 (depth 0): the shortest path counts.
    g = CommGraph(4, [Edge(2, 1), Edge(3, 2), Edge(4, 3), Edge(4, 1)], [1, 0, 0, 0])
    assert g.depths.tolist() == [0, 1, 2, 1]


def _brl(graph: CommGraph, weights: DesignWeights, P: np.ndarray, Kr, Kc, mu: float) -> np.ndarray:
    """The bounded-real matrix of the closed loop with Lyapunov matrix P (paper order)."""
    loop = closed_loop(graph, weights, Kr, Kc)
    A, B, C, D = loop.A, loop.B, loop.C, loop.D
    return np.block([[P @ A + A.T @ P, P @ B, C.T],
                     [B.T @ P, -mu * np.eye(B.shape[1]), D.T],
                     [C, D, -np.eye(C.shape[0])]])


@pytest.mark.parametrize("rho", [1.0, 0.7])
def test_the_lmi_is_the_bounded_real_lemma_of_the_weighted_lyapunov_matrix(rho: float) -> None:
    graph = CommGraph(4, [Edge(2, 1), Edge(3, 2), Edge(4, 3), Edge(3, 1)], [1, 0, 0, 0])
    weights = DesignWeights.default()
    lmi = Theorem1LMI(graph, weights, depth_weight=rho)
    rng = np.random.default_rng(3)
    R = rng.normal(size=(4, 4))
    J = R @ R.T + np.eye(4)
    Kr, Kc = rng.normal(size=(2, 4)), rng.normal(size=(2, 4))
    mu = 2.5
    M = lmi.evaluate(lmi.join(mu, J, Kr @ J, Kc @ J))
    inverse = np.empty_like(lmi.permutation)
    inverse[lmi.permutation] = np.arange(lmi.size)
    M_paper = M[inverse][:, inverse]
    d = graph.depths
    Delta = np.diag(rho ** (d - d.max()).astype(float))
    P = np.kron(Delta, np.linalg.inv(J))
    T = np.eye(lmi.size)
    T[:16, :16] = np.kron(np.linalg.inv(Delta), J)  # the congruence of the module docstring
    np.testing.assert_allclose(M_paper, T @ _brl(graph, weights, P, Kr, Kc, mu) @ T, rtol=0, atol=1e-9)
    np.testing.assert_allclose(lmi.scaling, np.diag(np.linalg.inv(Delta)))


def test_rho_one_is_the_papers_lmi_bit_for_bit() -> None:
    graph = chain_graph(4)
    x = np.random.default_rng(0).normal(size=Theorem1LMI(graph, DesignWeights.default()).n_vars)
    plain, weighted = Theorem1LMI(graph, DesignWeights.default(), DISK), Theorem1LMI(graph, DesignWeights.default(),
                                                                                      DISK, 1.0)
    assert plain.evaluate(x).tobytes() == weighted.evaluate(x).tobytes()
    for (_, F), (_, G) in zip(plain.blocks, weighted.blocks, strict=True):
        assert str(F) == str(G)


def test_a_weight_below_one_certifies_a_smaller_bound_on_a_chain() -> None:
    graph = chain_graph(6)  # depth 5 (a chain of 8 took 1.6 s more CPU in these two tests for the same verdicts)
    # the chain's rho = 1 design, solved once in this file (also the next test's; tests/controller/synthesis_memo.py)
    common = memo_synthesize(graph, constraints=DISK, solver="clarabel", depth_weight=1.0)
    weighted = synthesize(graph, constraints=DISK, solver="clarabel", depth_weight=0.8)
    assert weighted.depth_weight == 0.8 and weighted.certificate.passed
    assert weighted.gamma < 0.75 * common.gamma  # measured: 4.60 against 7.61 (chain of 8: 5.38 against 11.2)
    loop = closed_loop(graph, DesignWeights.default(), weighted.Kr, weighted.Kc)
    assert hinf_norm(loop.A, loop.B, loop.C, loop.D).norm <= weighted.gamma
    assert weighted.certificate.max_frequency <= 25.0 * (1 + 1e-6)


def test_auto_keeps_the_papers_design_on_depth_one_and_searches_deeper_graphs() -> None:
    paper = synthesize(paper_graph(), solver="clarabel")
    assert paper.depth_weight == 1.0  # depth 1: the paper's design, although 0.8 bounds it lower
    assert synthesize(paper_graph(), solver="clarabel", depth_weight=0.8).gamma < paper.gamma
    graph = chain_graph(6)
    common = memo_synthesize(graph, constraints=DISK, solver="clarabel", depth_weight=1.0)  # the test above's
    auto = synthesize(graph, constraints=DISK, solver="clarabel")
    assert auto.depth_weight < 1 and auto.gamma < 0.75 * common.gamma and auto.certificate.passed
    for rho in (auto.depth_weight ** 0.7, auto.depth_weight ** 1.4):  # a range of R^0.7 and R^1.4 does worse
        assert synthesize(graph, constraints=DISK, solver="clarabel", depth_weight=rho).mu >= auto.mu


def test_auto_searches_below_one_when_the_paper_theorem_fails(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The paper's graph (depth 1: searched only because rho = 1 fails) with max_gamma = 2: the
    # problem of test_a_gamma_bound_the_paper_theorem_cannot_meet..., solved once in this file.
    graph = paper_graph()
    with pytest.raises(InfeasibleSynthesis):
        synthesize(graph, solver="clarabel", max_gamma=2.0, depth_weight=1.0)
    # The search solved once: a miss and a rejected entry of the cache solve the very problem of
    # ``auto`` (the same arguments: tests/controller/synthesis_memo.py), which each searched the
    # weights again; what is checked below is what the cache stores, reads and rejects.
    monkeypatch.setattr(synthesis_cache, "synthesize", memo_synthesize)
    auto = memo_synthesize(graph, solver="clarabel", max_gamma=2.0)
    assert auto.depth_weight < 1 and auto.gamma <= 2.0 and auto.certificate.passed
    # The cache stores the weight, and a hit is the same design.
    first = cached_synthesize(graph, solver="clarabel", max_gamma=2.0, cache_dir=tmp_path)
    hit = cached_synthesize(graph, solver="clarabel", max_gamma=2.0, cache_dir=tmp_path)
    assert first.depth_weight == hit.depth_weight == auto.depth_weight
    assert hit.Kr.tobytes() == auto.Kr.tobytes()
    (entry,) = tmp_path.glob("*.json")
    data = json.loads(entry.read_text())
    assert data["depth_weight"] == auto.depth_weight
    data["depth_weight"] = 1.0  # the point is not certified for another weight: solved again
    entry.write_text(json.dumps(data))
    again = cached_synthesize(graph, solver="clarabel", max_gamma=2.0, cache_dir=tmp_path)
    assert again.depth_weight == auto.depth_weight and again.Kr.tobytes() == auto.Kr.tobytes()
    assert json.loads(entry.read_text())["depth_weight"] == auto.depth_weight


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.5, float("nan"), True, "0.5"])
def test_a_bad_depth_weight_is_refused(bad) -> None:
    with pytest.raises(KeyedError, match="depth_weight"):
        Theorem1LMI(chain_graph(3), DesignWeights.default(), depth_weight=bad)


def test_a_gamma_bound_the_paper_theorem_cannot_meet_is_met_with_a_depth_weight() -> None:
    """max_gamma = 2 on the paper's graph: infeasible with rho = 1 (optimum 3.19); the search
    certifies a design below it (measured: rho = 0.05, gamma 1.79, true norm 1.78)."""
    result = memo_synthesize(paper_graph(), solver="clarabel", max_gamma=2.0)  # also the search test's
    assert result.depth_weight < 1 and result.gamma <= 2.0 and result.certificate.passed
    assert result.certificate.hinf_norm <= result.gamma
