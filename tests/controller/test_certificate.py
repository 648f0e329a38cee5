"""The solver-independent certificate and the analysis of given gains (paper's Eqs. 25-26)."""

from __future__ import annotations

import numpy as np
import pytest

from uavform.controller.certificate import analyse_gains, certify
from uavform.controller.closed_loop import closed_loop
from uavform.controller.hinf import sigma_max
from uavform.controller.lmi import Theorem1LMI, Theorem1Point
from uavform.controller.paper_gains import PAPER_KC, PAPER_KR
from uavform.controller.synthesis import synthesize


def test_paper_gains_analysis(paper_graph, default_weights) -> None:
    """Must show 2: the published gains give a stable loop, slowest mode near -0.11 1/s."""
    a = analyse_gains(paper_graph, default_weights, PAPER_KR, PAPER_KC)
    assert a.stable
    assert a.spectral_abscissa == pytest.approx(-0.1114, abs=5e-4)
    assert a.slowest_time_constant == pytest.approx(8.98, abs=0.05)
    assert a.hinf_norm is not None and a.hinf_norm > 0


def test_paper_gains_closed_loop_eigenvalues_by_hand(paper_graph, default_weights) -> None:
    """Per axis, each eigenvalue lambda of L + Theta gives s^2 + lambda (kv s + kp) = 0 modes
    with (kp, kv) = -(Kr or Kc) blended; check the spectral abscissa against that formula."""
    loop = closed_loop(paper_graph, default_weights, PAPER_KR, PAPER_KC)
    eig = np.linalg.eigvals(loop.A)
    assert eig.shape == (24,)
    # Theta and L: UAVs 1, 2 see Kr + Kc * l_ii, the others only Kc. Compute by brute force
    # on the scalar per-axis system and compare.
    kr = np.array([-1.4428, -13.0127])
    kc = np.array([-0.5660, -5.1050])
    A1 = np.array([[0.0, 1.0], [0.0, 0.0]])
    b1 = np.array([[0.0], [1.0]])
    A_axis = np.kron(np.eye(6), A1) + np.kron(paper_graph.Theta, b1 @ kr[None]) + np.kron(paper_graph.L, b1 @ kc[None])
    e_axis = np.linalg.eigvals(A_axis)
    assert np.allclose(np.sort_complex(np.repeat(e_axis, 2)), np.sort_complex(eig), atol=1e-8)


def test_unstable_gains_reported(paper_graph, default_weights) -> None:
    a = analyse_gains(paper_graph, default_weights, -PAPER_KR, -PAPER_KC)
    assert not a.stable and a.spectral_abscissa > 0 and a.hinf_norm is None


def test_gain_shape_checked(paper_graph, default_weights) -> None:
    with pytest.raises(ValueError, match="Kr must be 2 x 4"):
        analyse_gains(paper_graph, default_weights, PAPER_KR[:, :2], PAPER_KC)


@pytest.fixture(scope="module")
def solved(paper_graph, default_weights):
    lmi = Theorem1LMI(paper_graph, default_weights)
    return lmi, synthesize(paper_graph, default_weights, solver="clarabel")


def test_certificate_of_synthesized_point(solved) -> None:
    lmi, r = solved
    c = r.certificate
    assert c.passed
    assert c.lmi_max_eig < 0 and c.J_min_eig > 0 and c.spectral_abscissa < 0
    assert c.hinf_norm <= r.gamma
    # The H-infinity norm is a sup over frequency: a frequency sweep never exceeds it ...
    loop = closed_loop(lmi.graph, lmi.weights, r.Kr, r.Kc)
    sweep = max(sigma_max(loop.A, loop.B, loop.C, loop.D, w) for w in np.logspace(-3, 2, 200))
    assert sweep <= c.hinf_norm * (1 + 1e-9)
    # ... and comes close to it.
    assert sweep >= 0.99 * c.hinf_norm


def test_certificate_rejects_a_too_small_mu(solved) -> None:
    lmi, r = solved
    p = r.point
    bad = Theorem1Point(mu=0.5 * p.mu, J=p.J, Yr=p.Yr, Yc=p.Yc)
    c = certify(lmi, bad)
    assert not c.passed
    assert any("LMI is not negative definite" in f for f in c.failures)


def test_certificate_rejects_indefinite_J(solved) -> None:
    lmi, r = solved
    p = r.point
    bad = Theorem1Point(mu=p.mu, J=-p.J, Yr=-p.Yr, Yc=-p.Yc)  # same gains, J < 0
    c = certify(lmi, bad)
    assert any("J is not positive definite" in f for f in c.failures)


def test_certificate_rejects_destabilizing_gains(solved) -> None:
    lmi, r = solved
    p = r.point
    bad = Theorem1Point(mu=p.mu, J=p.J, Yr=-p.Yr, Yc=-p.Yc)
    c = certify(lmi, bad)
    assert any("not Hurwitz" in f for f in c.failures)
