"""Theorem 1 synthesis with both real backends (IPOPT through CasADi, Clarabel) and the fallback."""

from __future__ import annotations

import numpy as np
import pytest

from uavform.controller.backends import BackendError, BackendOutcome, LMIInfeasible, casadi_barrier, clarabel_sdp
from uavform.controller.certificate import certify
from uavform.controller.graph import CommGraph, Edge, formation_graph
from uavform.controller.lmi import Theorem1LMI
from uavform.controller.model import DesignWeights
from uavform.controller.synthesis import InfeasibleSynthesis, SynthesisError, synthesize


@pytest.fixture(scope="module")
def casadi_outcomes() -> list:
    """``(lmi, eps, mu_max, outcome)`` of every call of the real casadi backend made by the
    module's ``paper_results`` (kept, not replaced)."""
    return []


@pytest.fixture(scope="module")
def paper_results(paper_graph, default_weights, casadi_outcomes):
    real = casadi_barrier.solve

    def kept(lmi, **kwargs):
        outcome = real(lmi, **kwargs)
        casadi_outcomes.append((lmi, kwargs.get("eps"), kwargs.get("mu_max"), outcome))
        return outcome

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(casadi_barrier, "solve", kept)
        results = {"casadi": synthesize(paper_graph, default_weights, solver="casadi")}
    results["clarabel"] = synthesize(paper_graph, default_weights, solver="clarabel")
    return results


def test_backends_agree_on_paper_scenario(paper_results) -> None:
    """Must show 1: mu within 0.1 %, gains within 2 %, certificates passing, hinf <= gamma."""
    a, b = paper_results["casadi"], paper_results["clarabel"]
    assert a.solver == "casadi" and b.solver == "clarabel"
    assert abs(a.mu - b.mu) / b.mu < 1e-3
    for K_a, K_b in ((a.Kr, b.Kr), (a.Kc, b.Kc)):
        assert np.max(np.abs(K_a - K_b)) / np.max(np.abs(K_b)) < 0.02
    for r in (a, b):
        assert r.certificate.passed, r.certificate.failures
        assert r.certificate.hinf_norm <= r.gamma
        assert r.gamma == pytest.approx(np.sqrt(r.mu))


def test_paper_solution_structure(paper_results) -> None:
    """Gains act per axis (block structure of Eqs. 25-26) and Kc = 0.3923 Kr as in the paper."""
    r = paper_results["casadi"]
    for K in (r.Kr, r.Kc):
        assert np.allclose(K[0, [1, 3]], 0, atol=1e-6) and np.allclose(K[1, [0, 2]], 0, atol=1e-6)
        assert np.allclose(K[0, [0, 2]], K[1, [1, 3]], rtol=1e-5)
    ratio = r.Kc[0, [0, 2]] / r.Kr[0, [0, 2]]
    assert np.allclose(ratio, 0.3923, atol=5e-4)
    # The documented defaults were chosen to land near the published gains (within 2.1 %).
    assert np.allclose(r.Kr[0, [0, 2]], [-1.4428, -13.0127], rtol=0.025)
    assert np.allclose(r.Kc[0, [0, 2]], [-0.5660, -5.1050], rtol=0.025)


def test_reference_weights_reproduce_measured_optimum(paper_graph) -> None:
    """C = I, D = [I; I], Dd = 0: mu = 6.4118, Kr = [-1.3918, -15.9037] (shared/design figures)."""
    I = np.eye(2)
    weights = DesignWeights(C=np.eye(4), D=np.vstack([I, I]), Dd=np.zeros((4, 2)))
    r = synthesize(paper_graph, weights, solver="casadi")
    assert r.mu == pytest.approx(6.4118, rel=2e-4)
    assert np.allclose(r.Kr[0, [0, 2]], [-1.3918, -15.9037], rtol=2e-3)
    assert np.allclose(r.Kc[0, [0, 2]], [-0.5460, -6.2391], rtol=2e-3)


def test_auto_uses_casadi_without_fallback(paper_graph, default_weights) -> None:
    r = synthesize(paper_graph, default_weights)
    assert r.solver == "casadi" and r.fallback_reason is None
    assert set(r.as_dict()) == {"Kr", "Kc", "mu", "gamma", "solver", "fallback_reason", "certificate", "seconds",
                                "constrained", "depth_weight"}
    assert r.depth_weight == 1.0


@pytest.mark.parametrize("solver", ["casadi", "clarabel"])
def test_three_dimensional_formation(solver, session_synthesize) -> None:
    """n = 3 works: gains are 3 x 6 and the result is certified. Solved once a session (the
    casadi design is also test_gain_bound.py's chain3-3d one: tests/controller/conftest.py)."""
    graph = CommGraph(3, [Edge(2, 1), Edge(3, 2)], [1, 0, 0])
    r = session_synthesize(graph, DesignWeights.default(3), solver=solver, depth_weight=1.0)  # the paper's theorem
    assert r.Kr.shape == (3, 6) and r.Kc.shape == (3, 6)
    assert r.certificate.passed, r.certificate.failures


@pytest.mark.parametrize("solver", ["casadi", "clarabel"])
def test_infeasible_gamma_bound(paper_graph, default_weights, solver) -> None:
    """A gamma bound below the optimum (about 3.19 for the defaults) is infeasible in both backends
    (for the paper's Lyapunov matrix: with a depth weight 2.0 is reached, tests/controller/test_depth_weight.py)."""
    with pytest.raises(InfeasibleSynthesis, match="infeasible"):
        synthesize(paper_graph, default_weights, solver=solver, max_gamma=2.0, depth_weight=1.0)


def test_feasible_gamma_bound_is_respected(paper_graph, default_weights) -> None:
    r = synthesize(paper_graph, default_weights, solver="casadi", max_gamma=5.0)
    assert r.gamma < 5.0 and r.certificate.passed


@pytest.mark.slow
def test_larger_formation_backends_agree() -> None:
    graph = formation_graph(12)
    a = synthesize(graph, solver="casadi")
    b = synthesize(graph, solver="clarabel")
    assert a.certificate.passed and b.certificate.passed
    assert abs(a.mu - b.mu) / b.mu < 1e-3


def test_bad_solver_name(paper_graph) -> None:
    with pytest.raises(ValueError, match="unknown solver 'mosek'"):
        synthesize(paper_graph, solver="mosek")


def test_auto_falls_back_when_casadi_fails(paper_graph, default_weights, monkeypatch) -> None:
    """The fallback path: casadi raising is recorded, clarabel (the real solver) produces the gains."""

    def broken(*args, **kwargs):
        raise BackendError("IPOPT returned non-finite values (Restoration_Failed)")

    monkeypatch.setattr(casadi_barrier, "solve", broken)
    r = synthesize(paper_graph, default_weights)
    assert r.solver == "clarabel"
    assert r.fallback_reason == "casadi failed: IPOPT returned non-finite values (Restoration_Failed)"
    assert r.certificate.passed


def test_auto_falls_back_when_casadi_certificate_fails(paper_graph, default_weights, monkeypatch,
                                                      paper_results) -> None:
    """A point whose certificate fails (here: mu halved, so the LMI no longer holds) is not used.
    The point is casadi's own on this problem (``paper_results``: the real solve of this very
    LMI, its vector rebuilt by ``join`` as the synthesis cache does), then spoiled."""
    casadi = paper_results["casadi"]

    def optimistic(lmi, **kwargs):
        p = casadi.point
        x = lmi.join(p.mu, p.J, p.Yr, p.Yc)
        x[0] *= 0.5
        return BackendOutcome(x=x, status=casadi.status, iterations=casadi.iterations, accurate=True)

    monkeypatch.setattr(casadi_barrier, "solve", optimistic)
    r = synthesize(paper_graph, default_weights)
    assert r.solver == "clarabel"
    assert r.fallback_reason.startswith("casadi certificate failed: the LMI is not negative definite")


def test_no_backend_certified_raises(paper_graph, default_weights, monkeypatch) -> None:
    def broken(*args, **kwargs):
        raise BackendError("boom")

    monkeypatch.setattr(casadi_barrier, "solve", broken)
    monkeypatch.setattr(clarabel_sdp, "solve", broken)
    with pytest.raises(SynthesisError, match="clarabel failed: boom"):
        synthesize(paper_graph, default_weights)


def test_backends_directly_report_infeasibility(paper_graph, default_weights) -> None:
    lmi = Theorem1LMI(paper_graph, default_weights)
    for backend in (casadi_barrier, clarabel_sdp):
        with pytest.raises(LMIInfeasible):
            backend.solve(lmi, mu_max=1.0)


def test_casadi_point_is_strictly_feasible_with_margin(paper_graph, default_weights, paper_results,
                                                    casadi_outcomes) -> None:
    """The backend's own outcome (not the synthesis' result) of its solve of the paper's LMI
    with eps = 1e-6 and no bound: the one ``paper_results``' casadi synthesis made."""
    ((solved, eps, mu_max, out),) = casadi_outcomes
    assert eps == 1e-6 and mu_max is None
    lmi = Theorem1LMI(paper_graph, default_weights)
    assert solved.evaluate(out.x).tobytes() == lmi.evaluate(out.x).tobytes() and solved.constraints is None
    assert out.accurate
    M = lmi.evaluate(out.x)
    assert np.linalg.eigvalsh(M)[-1] <= -1e-6 * (1 - 1e-6)
    assert certify(lmi, lmi.point(out.x)).passed

def test_clarabel_solves_again_tighter_when_its_point_is_not_strictly_feasible(paper_graph, default_weights,
                                                                                monkeypatch, caplog) -> None:
    """A Clarabel point that misses the strict LMI (here: its usual tolerance loosened to 1e-3,
    which leaves the LMI's largest eigenvalue at +3e-4) is solved again with TIGHT_RTOL, and
    that point certifies; its dual point proves it optimal (what the synthesis cache stores)."""
    from uavform.controller.optimality import check_optimality

    lmi = Theorem1LMI(paper_graph, default_weights)
    monkeypatch.setattr(clarabel_sdp, "RTOL", 1e-3)
    assert not certify(lmi, lmi.point(clarabel_sdp.solve(lmi, rtol=1e-3).x)).passed
    with caplog.at_level("INFO", logger="uavform.controller.backends.clarabel_sdp"):
        out = clarabel_sdp.solve(lmi)
    assert "not strictly feasible; solving with 1e-08" in caplog.text
    assert out.accurate and certify(lmi, lmi.point(out.x)).passed
    assert check_optimality(lmi, out.x, list(out.dual), clarabel_sdp.MARGIN_FACTOR * 1e-6).passed



@pytest.mark.parametrize(("max_gamma", "message"), [(0.0, "must be > 0, got 0.0"), (float("nan"), "must be finite, got nan")])
def test_bad_max_gamma(paper_graph, max_gamma, message) -> None:
    with pytest.raises(ValueError, match=f"^synthesize.max_gamma: {message}$"):
        synthesize(paper_graph, max_gamma=max_gamma)
