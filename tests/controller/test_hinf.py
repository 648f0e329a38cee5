"""Tests for controller.hinf: closed forms, a frequency-sweep cross-check, and input errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from uavform.controller.hinf import HinfResult, hinf_norm, is_hurwitz, sigma_max, spectral_abscissa

RTOL = 1e-9


# ---------------------------------------------------------------------------- helpers


def _random_stable(
    rng: np.random.Generator, n: int, m: int, p: int, *, feedthrough: bool, resonant: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A random real (A, B, C, D) with A Hurwitz; ``resonant`` adds lightly damped modes."""
    if resonant:
        blocks = []
        for _ in range(n // 2):
            w = 10.0 ** rng.uniform(-1.0, 1.0)
            zeta = 10.0 ** rng.uniform(-2.0, -1.0)
            blocks.append(np.array([[-zeta * w, w], [-w, -zeta * w]]))
        if n % 2:
            blocks.append(np.array([[-rng.uniform(0.1, 2.0)]]))
        T = rng.standard_normal((n, n)) + 3.0 * np.eye(n)
        A = T @ _block_diag(blocks) @ np.linalg.inv(T)
    else:
        M = rng.standard_normal((n, n)) / math.sqrt(n)
        A = M - (spectral_abscissa(M) + rng.uniform(0.05, 1.0)) * np.eye(n)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m)) if feedthrough else np.zeros((p, m))
    return A, B, C, D


def _block_diag(blocks: list[np.ndarray]) -> np.ndarray:
    n = sum(b.shape[0] for b in blocks)
    out = np.zeros((n, n))
    i = 0
    for b in blocks:
        k = b.shape[0]
        out[i : i + k, i : i + k] = b
        i += k
    return out


def _sigma_grid(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, omegas: np.ndarray
) -> np.ndarray:
    """sigma_max(G(j w)) for every finite w in ``omegas`` (rad/s), by dense solves batched over
    the frequencies (independent of hinf_norm's Schur evaluator), in chunks of bounded memory."""
    n = A.shape[0]
    out = np.empty(omegas.size)
    chunk = max(1, 2_000_000 // (n * n))  # about 32 MB of complex (jw I - A) per chunk
    eye, Bc = np.eye(n), B.astype(complex)
    for i in range(0, omegas.size, chunk):
        w = omegas[i : i + chunk]
        M = 1j * w[:, None, None] * eye - A  # (k, n, n)
        G = C @ np.linalg.solve(M, np.broadcast_to(Bc, (w.size, *B.shape))) + D
        out[i : i + chunk] = np.linalg.svd(G, compute_uv=False)[:, 0]
    return out


def _sweep_max(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> float:
    """max sigma_max(G(jw)) over DC, infinity and a dense log grid, refined locally."""
    poles = np.abs(np.linalg.eigvals(A))
    lo, hi = 1e-3 * poles.min(), 1e3 * poles.max()
    grid = np.logspace(math.log10(lo), math.log10(hi), 6000)
    vals = _sigma_grid(A, B, C, D, grid)
    best = max(float(vals.max()), sigma_max(A, B, C, D, 0.0), sigma_max(A, B, C, D, math.inf))
    k = int(np.argmax(vals))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    res = minimize_scalar(
        lambda w: -sigma_max(A, B, C, D, w),
        bounds=(a, b),
        method="bounded",
        options={"xatol": 1e-12 * b, "maxiter": 500},
    )
    return max(best, -float(res.fun))


def test_sigma_grid_matches_sigma_max() -> None:
    # The batched oracle agrees with the library's one-frequency sigma_max, chunk edges included.
    rng = np.random.default_rng(5)
    A, B, C, D = _random_stable(rng, 30, 3, 4, feedthrough=True, resonant=True)
    grid = np.logspace(-2, 2, 2300)  # more than one chunk for n = 30
    vals = _sigma_grid(A, B, C, D, grid)
    for k in (0, 1, 2221, 2222, 2223, 2299):
        assert vals[k] == pytest.approx(sigma_max(A, B, C, D, float(grid[k])), rel=1e-12)


# ---------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("a", [0.3, 1.0, 7.5])
def test_first_order(a: float) -> None:
    res = hinf_norm(np.array([[-a]]), np.array([[1.0]]), np.array([[1.0]]), np.zeros((1, 1)))
    assert isinstance(res, HinfResult)
    assert res.norm == pytest.approx(1.0 / a, rel=1e-12)
    assert res.peak_frequency == 0.0


@pytest.mark.parametrize(("k", "wn"), [(1.0, 1.0), (3.0, 2.0), (0.5, 40.0)])
def test_second_order_resonance(k: float, wn: float) -> None:
    zeta = 0.1
    A = np.array([[0.0, 1.0], [-(wn**2), -2.0 * zeta * wn]])
    B = np.array([[0.0], [k]])
    C = np.array([[1.0, 0.0]])
    res = hinf_norm(A, B, C, None, rtol=RTOL)
    peak = k / (2.0 * zeta * math.sqrt(1.0 - zeta**2)) / wn**2
    w_r = wn * math.sqrt(1.0 - 2.0 * zeta**2)
    # |G(jw)| = k / sqrt((wn^2 - w^2)^2 + (2 zeta wn w)^2), evaluated at the closed-form peak.
    assert peak == pytest.approx(k / math.hypot(wn**2 - w_r**2, 2 * zeta * wn * w_r), rel=1e-14)
    assert res.norm == pytest.approx(peak, rel=2 * RTOL)
    assert res.norm <= peak * (1 + 1e-14)  # an attained value cannot exceed the sup
    assert res.peak_frequency == pytest.approx(w_r, rel=1e-4)
    assert res.iterations >= 1


def test_feedthrough_dominated_siso_peak_at_infinity() -> None:
    # G(s) = 10 - 1/(s+1): |G(jw)|^2 = (81 + 100 w^2) / (1 + w^2) rises from 9 to 10.
    res = hinf_norm(np.array([[-1.0]]), np.array([[1.0]]), np.array([[-1.0]]), np.array([[10.0]]))
    assert res.norm == pytest.approx(10.0, rel=1e-12)
    assert res.peak_frequency == math.inf


def test_feedthrough_dominated_mimo_peak_at_infinity() -> None:
    # G = diag(10 - 1/(s+1), 3 + 1/(s+2)): channel 1 tends to 10 at infinity, channel 2 <= 3.5.
    A = np.diag([-1.0, -2.0])
    B = np.eye(2)
    C = np.diag([-1.0, 1.0])
    D = np.diag([10.0, 3.0])
    res = hinf_norm(A, B, C, D)
    assert res.norm == pytest.approx(10.0, rel=1e-12)
    assert res.peak_frequency == math.inf


def test_feedthrough_with_finite_peak() -> None:
    # G(s) = 10 + 1/(s+1) peaks at DC with 11 although D is large.
    res = hinf_norm(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[10.0]]))
    assert res.norm == pytest.approx(11.0, rel=1e-12)
    assert res.peak_frequency == 0.0


@pytest.mark.parametrize("d", [0.0, 1.0, -0.5])
def test_real_pole_bandpass_with_feedthrough(d: float) -> None:
    # G(s) = d + 100 s / ((s + 1)(s + 100)): the bandpass part is real and equal to 100/101 at
    # w = 10 (its only maximum of |.|), zero at DC and infinity. For d >= 0 the peak is
    # d + 100/101 at w = 10; for d = -0.5 it is max(|d|, ...) -> checked against a sweep.
    A = np.array([[-1.0, 0.0], [0.0, -100.0]])
    B = np.array([[1.0], [1.0]])
    # 100 s/((s+1)(s+100)) = (-100/99)/(s+1) + (10000/99)/(s+100)
    C = np.array([[-100.0 / 99.0, 10000.0 / 99.0]])
    D = np.array([[d]])
    res = hinf_norm(A, B, C, D, rtol=RTOL)
    if d >= 0.0:
        assert res.norm == pytest.approx(d + 100.0 / 101.0, rel=2 * RTOL)
        assert res.peak_frequency == pytest.approx(10.0, rel=1e-4)
    else:
        assert res.norm == pytest.approx(_sweep_max(A, B, C, D), rel=1e-6)


def test_zero_feedthrough_spellings_agree() -> None:
    rng = np.random.default_rng(7)
    A, B, C, D = _random_stable(rng, 5, 2, 3, feedthrough=False, resonant=True)
    ref = hinf_norm(A, B, C, D)
    assert hinf_norm(A, B, C, None) == ref
    assert hinf_norm(A, B, C, 0.0) == ref


# ---------------------------------------------------------------------------- random MIMO


CASES = [
    # (seed, n, m, p, feedthrough, resonant)
    (0, 1, 1, 1, True, False),
    (1, 2, 1, 1, False, True),
    (2, 4, 2, 3, True, False),
    (3, 6, 3, 2, False, True),
    (4, 9, 1, 4, True, True),
    (5, 12, 4, 4, False, False),
    (6, 20, 3, 5, True, True),
    (7, 30, 5, 2, True, False),
    (8, 40, 6, 6, False, True),
]


@pytest.mark.parametrize(("seed", "n", "m", "p", "feedthrough", "resonant"), CASES)
def test_random_mimo_matches_sweep(
    seed: int, n: int, m: int, p: int, feedthrough: bool, resonant: bool
) -> None:
    rng = np.random.default_rng(seed)
    A, B, C, D = _random_stable(rng, n, m, p, feedthrough=feedthrough, resonant=resonant)
    res = hinf_norm(A, B, C, D, rtol=RTOL)
    ref = _sweep_max(A, B, C, D)
    assert res.norm == pytest.approx(ref, rel=1e-6)
    # Sup: the certified upper bound (1 + 2 rtol) * norm never falls below any sampled value.
    assert res.norm * (1 + 2 * RTOL) >= ref * (1 - 1e-13)
    # The reported norm is attained at the reported frequency.
    assert sigma_max(A, B, C, D, res.peak_frequency) == pytest.approx(res.norm, rel=1e-10)


def test_scaling_and_similarity_invariance() -> None:
    rng = np.random.default_rng(11)
    A, B, C, D = _random_stable(rng, 8, 3, 2, feedthrough=True, resonant=True)
    base = hinf_norm(A, B, C, D).norm
    assert hinf_norm(A, 4.0 * B, C, 4.0 * D).norm == pytest.approx(4.0 * base, rel=1e-8)
    T = rng.standard_normal((8, 8)) + 4.0 * np.eye(8)
    Ti = np.linalg.inv(T)
    assert hinf_norm(T @ A @ Ti, T @ B, C @ Ti, D).norm == pytest.approx(base, rel=1e-8)


@pytest.mark.slow
def test_medium_size_runs_and_is_attained() -> None:
    rng = np.random.default_rng(3)
    A, B, C, D = _random_stable(rng, 120, 20, 30, feedthrough=True, resonant=False)
    res = hinf_norm(A, B, C, D)
    assert sigma_max(A, B, C, D, res.peak_frequency) == pytest.approx(res.norm, rel=1e-10)
    grid = np.logspace(-3, 3, 200)
    assert float(_sigma_grid(A, B, C, D, grid).max()) <= res.norm * (1 + 2 * RTOL)


@pytest.mark.parametrize("feedthrough", [False, True])
def test_hamiltonian_certificate(feedthrough: bool) -> None:
    # The polish step in hinf_norm can hide a wrong Hamiltonian, so test it directly: j w is
    # an eigenvalue of H(gamma) iff gamma is a singular value of G(j w) (gamma > sigma_max(D)),
    # and H(gamma) has imaginary eigenvalues below the norm and none above it.
    from uavform.controller.hinf import _hamiltonian, _imaginary_crossings

    rng = np.random.default_rng(21)
    A, B, C, D = _random_stable(rng, 7, 3, 4, feedthrough=feedthrough, resonant=False)
    D = 2.0 * D
    w = 0.7
    G = C @ np.linalg.solve(1j * w * np.eye(7) - A, B) + D
    s_d = np.linalg.norm(D, 2)
    checked = 0
    for g in np.linalg.svd(G, compute_uv=False):
        if g <= s_d * (1 + 1e-6):
            continue
        lam = np.linalg.eigvals(_hamiltonian(A, B, C, D, float(g)))
        assert np.min(np.abs(lam - 1j * w)) < 1e-8 * max(1.0, w)
        checked += 1
    assert checked >= 1
    norm = hinf_norm(A, B, C, D).norm
    assert _imaginary_crossings(_hamiltonian(A, B, C, D, norm * (1 + 1e-6))).size == 0
    assert _imaginary_crossings(_hamiltonian(A, B, C, D, norm * (1 - 1e-3))).size > 0


# ---------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    "A",
    [
        np.array([[1.0]]),  # unstable
        np.array([[0.0]]),  # integrator: spectral abscissa exactly 0
        np.array([[0.0, 1.0], [-1.0, 0.0]]),  # undamped oscillator
        np.array([[-1.0, 3.0], [0.0, 0.2]]),
    ],
)
def test_unstable_raises(A: np.ndarray) -> None:
    n = A.shape[0]
    with pytest.raises(ValueError, match="spectral abscissa") as exc:
        hinf_norm(A, np.ones((n, 1)), np.ones((1, n)), np.zeros((1, 1)))
    assert "\n" not in str(exc.value)
    assert "not stable" in str(exc.value)


def test_shape_mismatch_raises() -> None:
    with pytest.raises(ValueError, match="shape"):
        hinf_norm(-np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.zeros((2, 2)))


# ---------------------------------------------------------------------------- spectra


def test_spectral_abscissa_simple() -> None:
    assert spectral_abscissa(np.diag([-1.0, -3.0])) == pytest.approx(-1.0)
    assert spectral_abscissa(np.array([[-1.0, 5.0], [0.0, 2.0]])) == pytest.approx(2.0)
    assert spectral_abscissa(np.array([[0.0, 1.0], [-1.0, 0.0]])) == pytest.approx(0.0, abs=1e-14)
    assert spectral_abscissa(np.array([[-2.0, 4.0], [-4.0, -2.0]])) == pytest.approx(-2.0)


def test_is_hurwitz_simple() -> None:
    A = np.diag([-1.0, -2.0])
    assert is_hurwitz(A)
    assert is_hurwitz(A, margin=0.5)
    assert not is_hurwitz(A, margin=1.5)
    assert not is_hurwitz(np.array([[0.0, 1.0], [-1.0, 0.0]]))
    assert not is_hurwitz(np.array([[-1.0, 0.0], [0.0, 0.1]]))
