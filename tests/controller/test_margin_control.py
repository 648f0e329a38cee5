"""controller/margin.py against python-control: closed-loop poles at tau = 0 and Pade models of
increasing order converging to the exact delay margin (controller/margin_pade.py builds them)."""

from __future__ import annotations

import numpy as np
import pytest

from uavform.controller.margin_pade import abscissa, closed_loop, pade_margin
from uavform.controller.paper_gains import PAPER_KC, PAPER_KR
from uavform.controller.closed_loop import closed_loop as eq6
from uavform.controller.graph import CommGraph, Edge
from uavform.controller.margin import PlantResponse, axis_loops, delay_margin
from uavform.controller.model import DesignWeights

PAIR = CommGraph(2, [Edge(1, 2), Edge(2, 1)], [1, 1])
#: The filter 20 rad/s, damping 0.7, and a 5.5 ms delay (the hold's half step and half an inner step).
LAG = (20.0, 0.7, 0.0055)


def lag_response(wf: float, zeta: float, T: float) -> PlantResponse:
    return PlantResponse("lag", lambda w: wf**2 / ((1j * w) ** 2 + 2 * zeta * wf * 1j * w + wf**2) * np.exp(-1j * w * T))


def test_poles_at_zero_delay_equal_the_eigenvalues_of_eq6(paper_graph) -> None:
    """python-control's interconnection of six double integrators with the law, per axis, has
    the poles of Eq. 6's closed-loop matrix (numpy), once per axis."""
    loop = axis_loops(paper_graph, PAPER_KR, PAPER_KC)[0]
    poles = closed_loop(loop, 0.0, 1).poles()
    eigs = np.linalg.eigvals(eq6(paper_graph, DesignWeights.default(2), PAPER_KR, PAPER_KC).A)
    assert np.sort_complex(np.concatenate([poles, poles])) == pytest.approx(np.sort_complex(eigs), abs=1e-9)
    assert poles.real.max() < 0


def test_pade_converges_to_the_exact_margin_of_the_pair() -> None:
    """Two coupled UAVs on double integrators (hand-solvable, tests/controller/test_margin.py): the Pade
    margins approach the exact one as the order grows, to 1e-6 at order 6."""
    Kr, Kc = np.array([[-1.0, -1.0]]), np.array([[-2.0, 0.0]])
    exact = delay_margin(PAIR, Kr, Kc).margin
    loop = axis_loops(PAIR, Kr, Kc)[0]
    # 30 bisection steps: the bracket ends at 1e-9 of the margin, below the 1e-6 asked
    errors = [abs(pade_margin(loop, k, 0.5 * exact, 1.5 * exact, iterations=30) / exact - 1) for k in (1, 2, 3, 6)]
    assert errors[0] > errors[1] > errors[2] and errors[0] > 1e-3
    assert errors[-1] < 1e-6


@pytest.mark.slow
def test_pade_converges_to_the_exact_margin_with_a_lagging_plant(paper_graph) -> None:
    """The paper's graph and gains behind a 20 rad/s lag with a 5.5 ms delay: both delays as
    Pade models; order 8 agrees with the exact method within 1e-5, and the model is stable at
    0.9 margin and unstable at 1.1 margin."""
    exact = delay_margin(paper_graph, PAPER_KR, PAPER_KC, lag_response(*LAG))
    assert 0 < exact.margin < 0.05
    loop = axis_loops(paper_graph, PAPER_KR, PAPER_KC)[0]
    # 24 bisection steps (not the default 40): the bracket of width margin ends at 3e-8 margin,
    # far below the 1e-5 asked; each step builds and factors the Pade model once
    errors = [abs(pade_margin(loop, k, 0.5 * exact.margin, 1.5 * exact.margin, LAG, iterations=24) / exact.margin - 1)
              for k in (1, 2, 8)]
    assert errors[0] > errors[-1] and errors[-1] < 1e-5
    assert abscissa(loop, 0.9 * exact.margin, 8, LAG) < 0 < abscissa(loop, 1.1 * exact.margin, 8, LAG)
    # the Pade model's pole at the margin sits at the exact crossing frequency
    poles = closed_loop(loop, exact.margin, 8, LAG).poles()
    assert np.min(np.abs(poles - 1j * exact.omega)) < 1e-3 * exact.omega
