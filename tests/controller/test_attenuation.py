"""The disturbance attenuation (controller/attenuation.py): the ideal response against Eq. 6's
state space in python-control, the DC gain and the worst direction, the plant model's effect,
the peak against the H-infinity norm, the first-harmonic fit and the sine terms."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from uavform.controller.attenuation import (
    WorstCase,
    disturbance_response,
    first_harmonic,
    measured_gain,
    peak_gain,
    sine_terms,
    worst_case,
)
from uavform.controller.closed_loop import closed_loop
from uavform.controller.graph import CommGraph, Edge
from uavform.controller.hinf import hinf_norm
from uavform.controller.margin import IDEAL, PlantResponse
from uavform.controller.model import DesignWeights
from uavform.controller.paper_gains import PAPER_KC, PAPER_KR
from uavform.plant.frequency_response import linear_response

FREQUENCIES = np.array([0.0, 0.01, 0.05, 0.3, 1.0, 2.7, 5.0, 20.0, 150.0])
#: The synthesized gains of docs/cosim.md (per axis: position, velocity).
SYNTHESIZED = ((-1.4519, -12.7451), (-0.5696, -5.0000))
PAPER = ((-1.4428, -13.0127), (-0.5660, -5.1050))


def per_axis(gains: tuple[tuple[float, float], tuple[float, float]], n: int) -> tuple[np.ndarray, np.ndarray]:
    """Kr, Kc (n x 2n) acting on every axis alone with the given (position, velocity) entries."""
    kr, kc = gains
    return np.kron([list(kr)], np.eye(n)) + 0.0, np.kron([list(kc)], np.eye(n)) + 0.0


def model_responses(n: int) -> list[PlantResponse]:
    """Like `uavform margin --plant model`: default plant parameters, h = 0.01 s, z: the holds only."""
    horizontal = PlantResponse("model", lambda w: linear_response(w, None, h=0.01))
    vertical = PlantResponse("model (vertical)", lambda w: linear_response(w, None, h=0.01, axis="z"))
    return [horizontal] * min(n, 2) + ([vertical] if n == 3 else [])


def python_control_response(graph, weights, Kr, Kc, omega) -> np.ndarray:
    loop = closed_loop(graph, weights, Kr, Kc)
    system = control.ss(loop.A, loop.B, loop.C, loop.D)
    return np.moveaxis(np.asarray(system(1j * omega)), -1, 0)


def assert_relative(G: np.ndarray, H: np.ndarray, rtol: float) -> None:
    for Gk, Hk in zip(G, H):
        assert np.linalg.norm(Gk - Hk, 2) <= rtol * np.linalg.norm(Hk, 2)


@pytest.mark.parametrize("n", [2, 3])
def test_ideal_response_is_eq6s_transfer_function(paper_graph, n) -> None:
    weights = DesignWeights.default(n)
    Kr, Kc = (PAPER_KR, PAPER_KC) if n == 2 else per_axis(PAPER, 3)
    G = disturbance_response(paper_graph, weights, Kr, Kc, FREQUENCIES)
    assert G.shape == (len(FREQUENCIES), 2 * n * 6, n * 6) and G.dtype == complex
    assert_relative(G, python_control_response(paper_graph, weights, Kr, Kc, FREQUENCIES), 1e-9)
    # one response per axis, all ideal, is the same
    assert np.array_equal(disturbance_response(paper_graph, weights, Kr, Kc, FREQUENCIES, [IDEAL] * n), G)


def test_ideal_response_with_weights_and_gains_that_couple_the_axes() -> None:
    """Full MIMO: random weights (with Dd) and gains with off-diagonal entries on a weighted graph."""
    rng = np.random.default_rng(7)
    graph = CommGraph(4, [Edge(2, 1, 0.7), Edge(3, 2, 1.3), Edge(4, 1), Edge(1, 4, 0.5)], [1, 0, 0, 1])
    n = 3
    weights = DesignWeights(rng.normal(size=(6, 6)), rng.normal(size=(6, 3)), rng.normal(size=(6, 3)))
    Kr, Kc = per_axis(PAPER, n)
    Kr, Kc = Kr + 0.1 * rng.normal(size=Kr.shape), Kc + 0.1 * rng.normal(size=Kc.shape)
    assert np.max(np.linalg.eigvals(closed_loop(graph, weights, Kr, Kc).A).real) < 0
    G = disturbance_response(graph, weights, Kr, Kc, FREQUENCIES)
    assert_relative(G, python_control_response(graph, weights, Kr, Kc, FREQUENCIES), 1e-9)


def test_dc_gain_and_its_worst_direction(paper_graph, default_weights) -> None:
    loop = closed_loop(paper_graph, default_weights, PAPER_KR, PAPER_KC)
    dc = loop.C @ -np.linalg.solve(loop.A, loop.B) + loop.D
    expected = np.linalg.norm(dc, 2)
    (case,) = worst_case(paper_graph, default_weights, PAPER_KR, PAPER_KC, [0.0])
    assert case.omega == 0.0 and case.gain == pytest.approx(expected, rel=1e-12)
    v = case.direction
    assert np.all(v.imag == 0) and np.linalg.norm(v) == pytest.approx(1.0, rel=1e-12)
    k = np.argmax(np.abs(v))
    assert v[k].real > 0
    assert np.linalg.norm(dc @ v.real) == pytest.approx(expected, rel=1e-12)
    assert np.allclose(case.output, dc @ v.real, rtol=0, atol=1e-12 * expected)


def test_worst_direction_at_a_frequency(paper_graph, default_weights) -> None:
    w = 5.0
    (case,) = worst_case(paper_graph, default_weights, PAPER_KR, PAPER_KC, [w])
    G = disturbance_response(paper_graph, default_weights, PAPER_KR, PAPER_KC, np.array([w]))[0]
    assert case.gain == pytest.approx(np.linalg.norm(G, 2), rel=1e-12)
    assert np.linalg.norm(case.output) == pytest.approx(case.gain, rel=1e-12)
    assert np.allclose(case.output, G @ case.direction, atol=1e-12)
    k = np.argmax(np.abs(case.direction))
    assert case.direction[k].imag == pytest.approx(0.0, abs=1e-15) and case.direction[k].real > 0
    assert np.linalg.norm(case.direction) == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("gains", [PAPER, SYNTHESIZED], ids=["paper", "synthesized"])
@pytest.mark.parametrize("n", [2, 3])
def test_the_plant_model_matters_only_at_high_frequency(paper_graph, gains, n) -> None:
    """Below 1 rad/s the tilt filter and the holds change the gain by well under 0.5 %; at
    20 rad/s the lag amplifies the worst disturbance (+28 % on the paper graph)."""
    weights = DesignWeights.default(n)
    Kr, Kc = per_axis(gains, n)
    w = np.array([0.0, 0.05, 0.2, 0.5, 1.0, 20.0])
    ideal = [c.gain for c in worst_case(paper_graph, weights, Kr, Kc, w)]
    model = [c.gain for c in worst_case(paper_graph, weights, Kr, Kc, w, model_responses(n))]
    ratio = np.array(model) / np.array(ideal)
    assert np.all(np.abs(ratio[:-1] - 1) < 5e-3)
    assert ratio[-1] > 1.2


@pytest.mark.parametrize("damping", [1.0, 0.1], ids=["paper", "light"])
def test_peak_gain_is_the_hinf_norm(paper_graph, default_weights, damping) -> None:
    """The paper's gains peak at DC; with a tenth of their velocity gains the peak is a resonance."""
    Kr, Kc = PAPER_KR.copy(), PAPER_KC.copy()
    Kr[:, 2:] *= damping
    Kc[:, 2:] *= damping
    loop = closed_loop(paper_graph, default_weights, Kr, Kc)
    reference = hinf_norm(loop.A, loop.B, loop.C, loop.D)
    gain, where = peak_gain(paper_graph, default_weights, Kr, Kc)
    assert gain == pytest.approx(reference.norm, rel=1e-4)
    if damping == 1.0:
        assert where == 0.0 and reference.peak_frequency == 0.0
    else:
        assert where > 0.1 and where == pytest.approx(reference.peak_frequency, rel=1e-3)


def test_a_singular_response_is_refused(paper_graph, default_weights) -> None:
    """Without position feedback s^2 I - P K vanishes at DC."""
    Kr, Kc = PAPER_KR.copy(), PAPER_KC.copy()
    Kr[:, :2] = 0
    Kc[:, :2] = 0
    with pytest.raises(ValueError, match="singular at w = 0 rad/s"):
        disturbance_response(paper_graph, default_weights, Kr, Kc, np.array([1.0, 0.0]))
    assert np.all(np.isfinite(disturbance_response(paper_graph, default_weights, Kr, Kc, np.array([1.0]))))
    with pytest.raises(ValueError, match="one per axis"):
        disturbance_response(paper_graph, default_weights, PAPER_KR, PAPER_KC, np.array([1.0]), [IDEAL] * 3)
    with pytest.raises(ValueError, match="Kr must be 2 x 4"):
        disturbance_response(paper_graph, default_weights, PAPER_KR[:, :2], PAPER_KC, np.array([1.0]))


T = np.arange(0.0, 20.0 + 1e-9, 0.01)


def test_first_harmonic_recovers_a_phasor_after_a_transient() -> None:
    w = 1.3
    X = np.array([0.8 * np.exp(0.4j), -0.3 + 0.25j])
    offset = np.array([2.0, -1.0])
    transient = np.exp(-T / 0.2)[:, None] * np.array([5.0, -3.0])
    x = offset + np.real(X * np.exp(1j * w * T)[:, None]) + transient
    got = first_harmonic(T, x, w, settle=5.0)
    assert got.shape == (2,) and np.max(np.abs(got - X)) < 1e-6
    one = first_harmonic(T, x[:, 0], w, settle=5.0)
    assert np.ndim(one) == 0 and abs(one - X[0]) < 1e-6
    mean = first_harmonic(T, offset + transient, 0.0, settle=5.0)
    assert np.isrealobj(mean) and np.max(np.abs(mean - offset)) < 1e-6


def test_first_harmonic_fits_whole_periods_ending_at_the_last_sample() -> None:
    """A different sinusoid before 12 s: from settle = 9.2 s to t_end = 20 s (2.7 periods) the
    k = 2 whole periods [12, 20] s are fitted, not [9.2, 17.2] s nor the whole [9.2, 20] s."""
    w = 2 * math.pi / 4.0                          # period 4 s
    t_end = T[-1]
    start = t_end - 2 * 4.0                        # 12 s; settle 9.2 s leaves 2.7 periods
    before, after = 1.0 + 0.5j, -0.2 + 0.9j
    x = np.where(T < start - 1e-9, np.real(before * np.exp(1j * w * T)), np.real(after * np.exp(1j * w * T)))
    assert abs(first_harmonic(T, x, w, settle=9.2) - after) < 1e-9
    assert abs(first_harmonic(T, x, w, settle=12.1) - after) < 1e-9   # 1 period: [16, 20] s
    assert abs(first_harmonic(T, x, w, settle=7.9) - after) > 1e-2    # 3 periods reach into the other one


def test_first_harmonic_refuses_too_short_windows() -> None:
    x = np.sin(2.0 * T)
    with pytest.raises(ValueError, match="not one whole period"):
        first_harmonic(T, x, 2.0, settle=17.0)     # 3 s left, the period is 3.14 s
    coarse = np.arange(0.0, 20.0, 0.5)
    with pytest.raises(ValueError, match="samples per period"):
        first_harmonic(coarse, np.sin(2.0 * coarse), 2.0, settle=0.0)   # 6.3 samples per period
    with pytest.raises(ValueError, match="samples"):
        first_harmonic(T, x, 0.0, settle=19.99)


def test_measured_gain_of_a_synthetic_response(paper_graph, default_weights) -> None:
    for w in (0.0, 3.0):
        (case,) = worst_case(paper_graph, default_weights, PAPER_KR, PAPER_KC, [w])
        W = 0.4 * case.direction
        carrier = np.exp(1j * w * T)[:, None]
        applied = np.real(W * carrier)
        decay = np.exp(-T / 0.3)[:, None] * np.linspace(-1, 1, len(case.output))
        z = 0.4 * np.real(case.output * carrier) + decay + (0.0 if w == 0 else 0.7)
        assert measured_gain(T, z, applied, w, settle=6.0) == pytest.approx(case.gain, rel=1e-6)


@pytest.mark.parametrize("n", [2, 3])
def test_sine_terms_realise_the_worst_direction(paper_graph, n) -> None:
    weights = DesignWeights.default(n)
    Kr, Kc = per_axis(PAPER, n)
    amplitude = 0.3
    for case in worst_case(paper_graph, weights, Kr, Kc, [0.0, 4.0]):
        terms = sine_terms(case, amplitude, n)
        assert [uav for uav, _, _ in terms] == list(range(1, 7))
        expected = np.real(amplitude * case.direction * np.exp(1j * case.omega * T)[:, None])
        for uav, amps, phases in terms:
            assert len(amps) == len(phases) == n
            if case.omega == 0:
                assert phases == (0.0,) * n
                got = np.broadcast_to(np.array(amps), (len(T), n))
            else:
                assert min(amps) >= 0 and all(-math.pi <= p <= math.pi for p in phases)
                got = np.array(amps) * np.sin(case.omega * T[:, None] + np.array(phases))
            assert np.max(np.abs(got - expected[:, (uav - 1) * n:uav * n])) < 1e-12
    with pytest.raises(ValueError, match="amplitude"):
        sine_terms(case, -1.0, n)
    with pytest.raises(ValueError, match="dividing"):
        sine_terms(WorstCase(1.0, 1.0, np.ones(5, dtype=complex), np.ones(10, dtype=complex)), 1.0, 2)


def test_the_integral_design_s_response_is_its_closed_loop_s() -> None:
    """With integral action (gains n x 3n on [q~; p~; v~]) G(j w) with the ideal plant is the
    transfer function of Eq. 6 on the integral model, at DC too (where p~ -> 0 but q~ does not)."""
    from uavform.controller.constraints import DesignConstraints
    from uavform.controller.graph import paper_graph
    from uavform.controller.synthesis import synthesize

    weights = DesignWeights.default_integral(2)
    result = synthesize(paper_graph(), weights, solver="clarabel", constraints=DesignConstraints(max_frequency=25.0),
                        integral=True)
    loop = closed_loop(paper_graph(), weights, result.Kr, result.Kc)
    system = control.ss(loop.A, loop.B, loop.C, loop.D)
    w = np.array([0.0, 0.05, 1.0, 7.0, 40.0])
    G = disturbance_response(paper_graph(), weights, result.Kr, result.Kc, w)
    for k, wk in enumerate(w):
        expected = (-loop.C @ np.linalg.solve(loop.A, loop.B) + loop.D) if wk == 0 else system(1j * wk)
        assert np.abs(G[k] - expected).max() <= 1e-9 * np.abs(expected).max()
