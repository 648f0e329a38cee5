"""Integral action on the synthesis side: the augmented error model, Theorem 1 on a state of any
size per UAV (the 2n path bit for bit as before), the augmented design with the bandwidth disk,
its certificate with both backends, the cache key, and the zero steady offset."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from uavform.controller.certificate import certify
from uavform.controller.closed_loop import closed_loop, steady_error
from uavform.controller.constraints import DesignConstraints, pole_figures
from uavform.controller.graph import CommGraph, Edge, paper_graph
from uavform.controller.lmi import Theorem1LMI, Theorem1Point
from uavform.controller.model import (
    DEFAULT_INTEGRAL_WEIGHT,
    DesignWeights,
    ErrorModel,
    error_model,
    integral_error_model,
)
from uavform.controller.synthesis import synthesize
from uavform.controller.synthesis_cache import cached_synthesize, synthesis_cache_key

PAPER = paper_graph()
DISK = DesignConstraints(max_frequency=25.0)
#: One leader-informed UAV and one follower: small enough for casadi's barrier in a test.
PAIR = CommGraph(2, [Edge(2, 1)], [1, 0])


@pytest.fixture(scope="module")
def integral_design():
    """Theorem 1 on the integral model, paper graph, default weights, the default 25 rad/s disk."""
    return synthesize(PAPER, solver="clarabel", constraints=DISK, integral=True)


def test_the_double_integrator_path_is_bit_for_bit_the_golden_design() -> None:
    """The recorded design of the paper's scenario: these exact bits (casadi), as before m became
    a parameter of Theorem 1."""
    r = synthesize(PAPER, solver="casadi")
    assert r.Kr[0, 0] == -1.4518765456681082
    assert r.Kc[0, 2] == -5.000009729843289
    assert r.mu == 10.174788712066324


def test_the_integral_error_model() -> None:
    model = integral_error_model(2)
    I, O = np.eye(2), np.zeros((2, 2))
    np.testing.assert_array_equal(model.A, np.block([[O, I, O], [O, O, I], [O, O, O]]))
    np.testing.assert_array_equal(model.B, np.vstack([O, O, I]))
    np.testing.assert_array_equal(model.Bd, model.B)
    assert (model.n, model.m, model.layout, model.integral, model.name) == (2, 6, ("q", "p", "v"), True, "integral")
    assert model.block("p") == slice(2, 4) and model.block("q") == slice(0, 2)
    A, B, Bd = ErrorModel.double_integrator(3)
    for a, b in zip((A, B, Bd), error_model(3)):
        np.testing.assert_array_equal(a, b)
    assert not ErrorModel.double_integrator(3).integral
    with pytest.raises(ValueError, match="positive integer"):
        integral_error_model(0)


def test_the_weights_decide_the_model() -> None:
    plain, aug = DesignWeights.default(2), DesignWeights.default_integral(2, 0.3)
    assert (plain.n, plain.m, plain.integral) == (2, 4, False)
    assert (aug.n, aug.m, aug.integral, aug.model.name) == (2, 6, True, "integral")
    np.testing.assert_array_equal(aug.C, np.diag([0.3, 0.3, 1, 1, 1.75, 1.75]))
    np.testing.assert_array_equal(aug.D, np.vstack([np.zeros((2, 2)), np.eye(2), 1.5 * np.eye(2)]))
    np.testing.assert_array_equal(aug.Dd, np.zeros((6, 2)))
    assert aug.with_integral() is aug
    np.testing.assert_array_equal(DesignWeights.default_integral(3).C[:3, :3], DEFAULT_INTEGRAL_WEIGHT * np.eye(3))
    # the model is explicit: C 3 x 3 and D 3 x 1 are n = 1 with integral action only if asked for
    assert DesignWeights(np.eye(3), np.ones((3, 1)), np.zeros((3, 1)), integral=True).model.name == "integral"
    with pytest.raises(ValueError, match=r"C must be a 2n x 2n matrix"):
        DesignWeights(np.eye(3), np.ones((3, 1)), np.zeros((3, 1)))
    with pytest.raises(ValueError, match=r"Dd must be a 6 x 2 matrix \(3n x n with n = 2"):
        DesignWeights(np.eye(6), np.ones((6, 2)), np.zeros((6, 3)), integral=True)
    with pytest.raises(ValueError, match=r"C must be a 3n x 3n matrix \(integral action\)"):
        DesignWeights(np.eye(4), np.ones((4, 2)), np.zeros((4, 2)), integral=True)
    with pytest.raises(ValueError, match="c_q must be finite and > 0"):
        plain.with_integral(0.0)


def test_theorem1_on_the_augmented_state_against_the_kron_formula() -> None:
    """Sizes from the model (m = 3n): J m x m, Y n x m, (2m + n) N rows; the matrix in the
    paper's block order is the Kronecker formula of docs/paper.md with the augmented A, B, C, D."""
    weights = DesignWeights(np.diag([0.3, 1.0, 2.0]) + 0.1, np.array([[0.2], [1.0], [1.5]]),
                            np.array([[0.0], [0.1], [0.2]]), integral=True)
    graph = CommGraph(3, [Edge(2, 1), Edge(3, 2), Edge(1, 3, 0.5)], [1, 0, 0])
    lmi = Theorem1LMI(graph, weights)
    n, m, N = 1, 3, 3
    assert (lmi.m, lmi.size, lmi.n_J, lmi.n_Y, lmi.n_vars) == (m, (2 * m + n) * N, 6, 3, 13)
    assert Theorem1LMI(PAPER, DesignWeights.default_integral()).n_vars == 46
    rng = np.random.default_rng(1)
    R = rng.normal(size=(m, m))
    J, Yr, Yc, mu = R @ R.T + np.eye(m), rng.normal(size=(n, m)), rng.normal(size=(n, m)), 3.7
    x = lmi.join(mu, J, Yr, Yc)
    mu2, J2, Yr2, Yc2 = lmi.split(x)
    assert mu2 == mu and np.array_equal(J2, J) and np.array_equal(Yr2, Yr) and np.array_equal(Yc2, Yc)
    A, B, Bd = integral_error_model(n)
    C, D, Dd = weights.C, weights.D, weights.Dd
    I, Th, L = np.eye(N), graph.Theta, graph.L
    X = np.kron(I, A @ J) + np.kron(Th, B @ Yr) + np.kron(L, B @ Yc)
    Z = np.kron(I, C @ J) + np.kron(Th, D @ Yr) + np.kron(L, D @ Yc)
    M = np.block([[X + X.T, np.kron(I, Bd), Z.T],
                  [np.kron(I, Bd).T, -mu * np.eye(N * n), np.kron(I, Dd).T],
                  [Z, np.kron(I, Dd), -np.eye(N * m)]])
    p = lmi.permutation
    np.testing.assert_allclose(lmi.evaluate(x), M[np.ix_(p, p)], atol=1e-12)
    point = lmi.point(x)
    np.testing.assert_allclose(point.Kr @ J, Yr, atol=1e-12)
    assert point.Kr.shape == (n, m)


def test_the_integral_design_on_the_paper_graph(integral_design) -> None:
    """Clarabel, default weights (c_q = 0.3), the 25 rad/s disk: certified, the disk active and
    holding on the loop, per-axis gains near the documented ones (docs/synthesis.md)."""
    r = integral_design
    assert r.constrained and r.certificate.passed, r.certificate.failures
    assert r.Kr.shape == r.Kc.shape == (2, 6)
    for K in (r.Kr, r.Kc):  # per axis: x row acts on q_x, p_x, v_x only
        assert np.allclose(K[0, [1, 3, 5]], 0, atol=1e-6) and np.allclose(K[0, [0, 2, 4]], K[1, [1, 3, 5]], rtol=1e-4)
    assert r.Kr[0, [0, 2, 4]] == pytest.approx([-1.0435, -4.7157, -13.6051], rel=2e-3)
    assert r.Kc[0, [0, 2, 4]] == pytest.approx([-0.4040, -1.8256, -5.2670], rel=2e-3)
    assert r.gamma == pytest.approx(3.3386, abs=5e-4)
    weights = DesignWeights.default_integral()
    figures = pole_figures(closed_loop(PAPER, weights, r.Kr, r.Kc).A, r.Kr, r.Kc)
    assert figures["max_frequency"] <= 25.0 and figures["spectral_abscissa"] == pytest.approx(-0.1742, abs=1e-3)
    assert r.certificate.hinf_norm <= r.gamma
    assert r.gamma > synthesize(PAPER, solver="clarabel").gamma  # integral action costs a little gamma


def test_unconstrained_the_integral_optimum_runs_off(caplog) -> None:
    """Why integral action goes with the disk: without it, Theorem 1's optimum has gains in the
    thousands and eigenvalues far beyond any inner loop (certified on the model all the same;
    synthesize warns)."""
    with caplog.at_level(logging.WARNING, logger="uavform.controller.synthesis"):
        r = synthesize(PAPER, solver="clarabel", integral=True)
    assert "integral action without design constraints" in caplog.text
    weights = DesignWeights.default_integral()
    figures = pole_figures(closed_loop(PAPER, weights, r.Kr, r.Kc).A, r.Kr, r.Kc)
    assert r.certificate.passed and not r.constrained
    assert figures["max_frequency"] > 1000 and figures["gain_norm"] > 100


def test_casadi_and_clarabel_agree_on_a_small_integral_design() -> None:
    """Both backends on the augmented LMI with the disk (a pair of UAVs keeps casadi quick):
    certified, the same optimum."""
    weights = DesignWeights.default_integral(1)
    results = [synthesize(PAIR, weights, solver=s, constraints=DISK) for s in ("casadi", "clarabel")]
    for r in results:
        assert r.certificate.passed and r.constrained, r.certificate.failures
        assert r.certificate.max_frequency <= 25.0
    a, b = results
    assert a.gamma == pytest.approx(b.gamma, rel=1e-4)
    assert a.Kr == pytest.approx(b.Kr, rel=2e-3) and a.Kc == pytest.approx(b.Kc, rel=2e-3)


def test_the_certificate_fails_integral_gains_outside_the_disk(integral_design) -> None:
    lmi = Theorem1LMI(PAPER, DesignWeights.default_integral(), DISK)
    p = integral_design.point
    fast = Theorem1Point(p.mu, p.J, 4.0 * p.Yr, 4.0 * p.Yc)
    failures = certify(lmi, fast).failures
    assert any("exceeds max_frequency" in f for f in failures), failures


def test_integral_flag_and_weights() -> None:
    r = synthesize(PAIR, DesignWeights.default(1), solver="clarabel", constraints=DISK, integral=True)
    same = synthesize(PAIR, DesignWeights.default_integral(1), solver="clarabel", constraints=DISK)
    assert r.Kr.tobytes() == same.Kr.tobytes() and r.mu == same.mu
    with pytest.raises(ValueError, match="integral=False"):
        synthesize(PAIR, DesignWeights.default_integral(1), solver="clarabel", integral=False)


def test_the_cache_keys_the_model(tmp_path, caplog) -> None:
    plain, aug = DesignWeights.default(1), DesignWeights.default_integral(1)
    key = synthesis_cache_key(PAIR, aug, solver="clarabel", max_gamma=None, eps=1e-6, constraints=DISK)
    assert key["model"] == "integral"
    assert "model" not in synthesis_cache_key(PAIR, plain, solver="clarabel", max_gamma=None, eps=1e-6)
    with caplog.at_level(logging.INFO, logger="uavform.controller.synthesis_cache"):
        first = cached_synthesize(PAIR, plain, solver="clarabel", constraints=DISK, integral=True, cache_dir=tmp_path)
        cached_synthesize(PAIR, plain, solver="clarabel", constraints=DISK, cache_dir=tmp_path)
        hit = cached_synthesize(PAIR, aug, solver="clarabel", constraints=DISK, cache_dir=tmp_path)
    assert caplog.text.count("synthesis cache miss") == 2 and caplog.text.count("synthesis cache hit") == 1
    assert hit.Kr.tobytes() == first.Kr.tobytes() and hit.Kc.tobytes() == first.Kc.tobytes() and hit.Kr.shape == (1, 3)
    entries = [json.loads(p.read_text()) for p in tmp_path.glob("*.json")]
    assert sorted(len(e["x"]) for e in entries) == [8, 13]  # 1 + 3 + 2 + 2 and 1 + 6 + 3 + 3


def test_integral_action_leaves_no_steady_offset(integral_design) -> None:
    """A constant disturbance Omega: the position errors settle at zero with integral action
    (the integrals absorb it), and at -A^-1 B Omega != 0 without (the paper's law)."""
    omega = np.tile([0.3, -0.2], 6)  # m/s^2 on every UAV, e.g. a steady wind
    plain = synthesize(PAPER, solver="clarabel")
    offset = steady_error(closed_loop(PAPER, DesignWeights.default(), plain.Kr, plain.Kc), omega).reshape(6, 4)
    assert np.abs(offset[:, :2]).min() > 0.05  # metres of position error without integral action
    r = integral_design
    loop = closed_loop(PAPER, DesignWeights.default_integral(), r.Kr, r.Kc)
    settled = steady_error(loop, omega).reshape(6, 6)
    np.testing.assert_allclose(settled[:, 2:], 0.0, atol=1e-12)  # position and velocity errors: none
    assert np.abs(settled[:, :2]).min() > 0.01  # the integrals hold the balance
    # and the loop gets there: integrate it (exact discretisation) from rest under Omega
    import scipy.linalg
    dt, steps = 0.05, 2000  # 100 s, many times the slowest time constant (about 5.7 s)
    Phi = scipy.linalg.expm(np.block([[loop.A, loop.B], [np.zeros((12, 36 + 12))]]) * dt)
    F, G = Phi[:36, :36], Phi[:36, 36:]
    x = np.zeros(36)
    for _ in range(steps):
        x = F @ x + G @ omega
    np.testing.assert_allclose(x.reshape(6, 6)[:, 2:4], 0.0, atol=1e-4)


def test_given_integral_gains_get_their_own_bound_back(integral_design) -> None:
    """gain_bound.lmi_bound on the integral model: the synthesized gains' own gamma (to the
    solvers' accuracy), at least the true norm."""
    from uavform.controller.gain_bound import lmi_bound

    r = integral_design
    bound = lmi_bound(PAPER, DesignWeights.default_integral(), r.Kr, r.Kc)
    assert bound is not None and bound.passed and bound.J.shape == (6, 6)
    assert bound.gamma == pytest.approx(r.gamma, rel=1e-5) and bound.gamma >= r.certificate.hinf_norm
