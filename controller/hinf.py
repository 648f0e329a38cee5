"""H-infinity norm of a continuous-time LTI system (Boyd-Balakrishnan / Bruinsma-Steinbuch).

The system is ``x' = A x + B w``, ``z = C x + D w`` with ``A`` (n x n), ``B`` (n x m),
``C`` (p x n), ``D`` (p x m), all real. Its transfer matrix is
``G(s) = C (s I - A)^-1 B + D`` and, for Hurwitz ``A``, the H-infinity norm is
``sup_omega sigma_max(G(j omega))``.

:func:`hinf_norm` runs the two-step, quadratically convergent Hamiltonian algorithm:

1. a lower bound ``gamma_lb`` is the largest ``sigma_max(G(j omega))`` over the test
   frequencies ``0``, ``infinity``, ``|Im p|`` for the complex poles ``p``, ``|p|`` for the
   real ones, and ``|p|`` of the most lightly damped pole (the Bruinsma-Steinbuch choice);
2. for ``gamma = (1 + 2 rtol) gamma_lb`` the Hamiltonian ``H(gamma)`` has an eigenvalue
   ``j omega`` iff ``gamma`` is a singular value of ``G(j omega)``. Its imaginary-axis
   eigenvalues (real part below a tolerance relative to ``||H||``) give the crossing
   frequencies; ``sigma_max`` at the midpoints of consecutive crossings raises
   ``gamma_lb``. Stop when no crossing is found, or none of the midpoints reaches
   ``gamma`` (the crossings were numerical noise).

After the iteration stops, a bounded 1-D maximization over the last crossing interval
polishes the attained value (it can only raise it). On return the true norm lies in
``[norm, (1 + 2 rtol) norm]`` up to rounding, and ``norm == sigma_max(G(j peak_frequency))``
is an attained value.

``G(j omega)`` is evaluated through a complex Schur form ``A = U T U^H`` computed once,
so each frequency costs one triangular solve with ``min(m, p)`` right-hand sides plus an
SVD of the p x m matrix.

Timing, measured on the 2-core development machine (numpy 2.4 / scipy 1.17, OpenBLAS),
random stable systems, 1-2 Hamiltonian iterations (one 2n x 2n eigenproblem each) after
~n/2 test-frequency evaluations:

* n = 240, m = 100, p = 240: 0.64-0.73 s with ``OPENBLAS_NUM_THREADS=1``; 1.9-3.0 s with
  the default 2 BLAS threads and a lightly loaded machine.
* n = 400, m = p = 100: 1.3-1.8 s single-threaded; 4.4-7.4 s with 2 threads.

Caveat: with the default threaded OpenBLAS and the other core busy (another process), the
n = 240 case took 108-123 s — the many mid-sized LAPACK calls stall on thread hand-offs. Run
with ``OPENBLAS_NUM_THREADS=1`` (set before numpy is imported) when sharing the machine.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits
import scipy.linalg as sla

logger = logging.getLogger(__name__)

__all__ = ["HinfResult", "spectral_abscissa", "is_hurwitz", "sigma_max", "hinf_norm"]

#: Eigenvalues of H with |Re| <= _IMAG_RTOL * ||H||_1 count as imaginary-axis crossings.
#: Deliberately loose: a spurious crossing costs one extra sigma_max evaluation (the
#: midpoint test rejects it), a missed one can stop the iteration early.
_IMAG_RTOL = 1e-7


@dataclass(frozen=True)
class HinfResult:
    """Result of :func:`hinf_norm`.

    ``norm``: the H-infinity norm; ``peak_frequency``: rad/s where it is attained (0.0 for
    DC, ``math.inf`` at infinity); ``iterations``: Hamiltonian eigenvalue problems solved.
    """

    norm: float
    peak_frequency: float
    iterations: int


def spectral_abscissa(A: np.ndarray) -> float:
    """Largest real part of the eigenvalues of ``A`` (n x n); ``-inf`` for n = 0."""
    A = _as_real_matrix(A, "A")
    _check_square(A)
    if A.shape[0] == 0:
        return -math.inf
    return float(np.max(np.linalg.eigvals(A).real))


def is_hurwitz(A: np.ndarray, margin: float = 0.0) -> bool:
    """True iff every eigenvalue of ``A`` (n x n) has real part ``< -margin``."""
    return spectral_abscissa(A) < -margin


def sigma_max(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray | float | None, omega: float
) -> float:
    """Largest singular value of ``G(j omega) = C (j omega I - A)^-1 B + D`` (p x m).

    Direct dense solve (independent of :func:`hinf_norm`'s Schur-based evaluator);
    ``omega = +-inf`` gives ``sigma_max(D)``.
    """
    A, B, C, D = _check_system(A, B, C, D)
    if not math.isinf(omega) and A.shape[0] > 0:
        n = A.shape[0]
        X = sla.solve(1j * omega * np.eye(n) - A, B.astype(complex))
        G = C @ X + D
    else:
        G = D
    return _smax(G)


def hinf_norm(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    D: np.ndarray | float | None,
    *,
    rtol: float = 1e-9,
    max_iter: int = 200,
) -> HinfResult:
    """H-infinity norm of ``(A, B, C, D)``: A (n x n) Hurwitz, B (n x m), C (p x n), D (p x m).

    ``D`` may be ``None`` or ``0`` for a zero feedthrough. Raises ``ValueError`` if ``A``
    is not Hurwitz, ``RuntimeError`` if ``max_iter`` iterations do not converge.

    BLAS runs single-threaded inside: the dense eigenproblems here are small enough that
    threads gain little, and a threaded BLAS stalls badly when the other core is busy.
    """
    with threadpool_limits(limits=1, user_api="blas"):
        return _hinf_norm(A, B, C, D, rtol=rtol, max_iter=max_iter)


def _hinf_norm(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray | float | None, *, rtol: float,
    max_iter: int,
) -> HinfResult:
    A, B, C, D = _check_system(A, B, C, D)
    if not rtol > 0.0:
        raise ValueError(f"rtol must be positive, got {rtol}")
    n, m = B.shape
    p = C.shape[0]
    if n > 0:
        poles = np.linalg.eigvals(A)
        alpha = float(np.max(poles.real))
        if alpha >= 0.0:
            raise ValueError(
                f"closed loop is not stable: spectral abscissa {alpha:.6g} >= 0, "
                "so the H-infinity norm is not a finite gain"
            )
    else:
        poles = np.zeros(0, dtype=complex)
    if m == 0 or p == 0:
        return HinfResult(norm=0.0, peak_frequency=0.0, iterations=0)
    sigma_inf = _smax(D)
    if n == 0 or not (np.any(B) and np.any(C)):
        return HinfResult(norm=sigma_inf, peak_frequency=0.0, iterations=0)

    ev = _FrequencyEvaluator(A, B, C, D)

    # Step 1: lower bound from the test frequencies (ties keep the earlier entry: DC first).
    lb, peak = -1.0, 0.0
    for w in _test_frequencies(poles):
        s = ev.sigma(w)
        if s > lb:
            lb, peak = s, w
    if sigma_inf > lb:
        lb, peak = sigma_inf, math.inf
    if lb == 0.0:
        # G vanishes at every test frequency. A nonzero G (entries of degree <= n over
        # degree n) is nonzero at one of any n + 1 distinct finite frequencies.
        scale = float(np.max(np.abs(poles)))
        for w in scale * np.logspace(-2.0, 2.0, n + 1):
            s = ev.sigma(float(w))
            if s > lb:
                lb, peak = s, float(w)
        if lb == 0.0:
            return HinfResult(norm=0.0, peak_frequency=0.0, iterations=0)
    logger.debug("hinf_norm: n=%d m=%d p=%d, initial lower bound %.12g at %g", n, m, p, lb, peak)

    # Step 2: Hamiltonian iterations. ``bracket`` is the crossing interval around ``peak``.
    bracket: tuple[float, float] | None = None
    for it in range(1, max_iter + 1):
        gamma = (1.0 + 2.0 * rtol) * lb
        crossings = _imaginary_crossings(_hamiltonian(A, B, C, D, gamma))
        if crossings.size == 0:
            return _finish(ev, lb, peak, bracket, it)
        w_all = np.unique(np.concatenate([-crossings, crossings]))
        if w_all.size == 1:  # a single crossing at omega = 0
            w_all = np.array([0.0, 0.0])
        best, best_w, best_bracket = -1.0, 0.0, (0.0, 0.0)
        for a, b in zip(w_all[:-1], w_all[1:]):
            if a + b < 0.0:  # mirror image of an interval at positive frequency (real system)
                continue
            w = float(0.5 * (a + b))
            s = ev.sigma(w)
            if s > best:
                best, best_w, best_bracket = s, w, (float(max(a, 0.0)), float(b))
        logger.debug(
            "hinf_norm: iter %d gamma %.12g, %d crossings, best midpoint %.12g at %g",
            it, gamma, crossings.size, best, best_w,
        )
        if best > lb:
            lb, peak, bracket = best, best_w, best_bracket
        if best < gamma:  # no midpoint reaches gamma: the crossings were rounding noise
            return _finish(ev, lb, peak, bracket, it)
    raise RuntimeError(
        f"hinf_norm did not converge in {max_iter} iterations (lower bound {lb:.12g})"
    )


def _finish(
    ev: _FrequencyEvaluator,
    lb: float,
    peak: float,
    bracket: tuple[float, float] | None,
    iterations: int,
) -> HinfResult:
    """Polish the attained value by a bounded 1-D maximization over ``bracket`` (rad/s).

    The sup is already known to lie in ``[lb, (1 + 2 rtol) lb]``; this only moves ``lb``
    towards it (to rounding level), so ``norm`` is an attained value as close to the sup as
    the arithmetic allows. It never lowers ``lb``.
    """
    if bracket is not None and bracket[1] > bracket[0] and math.isfinite(peak):
        # Imported here: scipy.optimize (with scipy.special, ~0.3 s) is needed only when a norm is
        # computed, not by a `uavform run` whose gains come from the synthesis cache.
        from scipy.optimize import minimize_scalar

        res = minimize_scalar(
            lambda w: -ev.sigma(float(w)),
            bounds=bracket,
            method="bounded",
            options={"xatol": 1e-14 * bracket[1], "maxiter": 60},
        )
        if -float(res.fun) > lb:
            lb, peak = -float(res.fun), float(res.x)
    logger.debug("hinf_norm: converged after %d iterations, norm %.12g at %g", iterations, lb, peak)
    return HinfResult(norm=lb, peak_frequency=peak, iterations=iterations)


#: At most this many test frequencies from the poles (besides 0 and the most lightly damped
#: pole's): the lower bound only seeds the Hamiltonian iteration, which finds the peak from any
#: seed. Measured on Theorem 1's loop of formation_graph(100) (400 states, 200 inputs, 600
#: outputs): 305 frequencies took 13.3 of the norm's 13.9 s; 48 of them give the same norm.
MAX_TEST_FREQUENCIES = 48


def _test_frequencies(poles: np.ndarray) -> list[float]:
    """Initial test frequencies (rad/s) from the poles (n,): 0, |Im p| of the complex poles,
    |p| of the real ones (at most :data:`MAX_TEST_FREQUENCIES` of these, evenly spread over
    their sorted list), and |p| of the most lightly damped complex pole."""
    cplx = poles[poles.imag != 0.0]
    real = poles[poles.imag == 0.0]
    ws = np.unique(np.concatenate([np.abs(cplx.imag), np.abs(real.real)]))
    if ws.size > MAX_TEST_FREQUENCIES:
        ws = ws[np.unique(np.linspace(0, ws.size - 1, MAX_TEST_FREQUENCIES).round().astype(int))]
    extra = []
    if cplx.size:
        ratio = np.abs(cplx.imag / cplx.real) / np.abs(cplx)
        extra = [float(np.abs(cplx[np.argmax(ratio)]))]
    return [0.0, *np.unique(np.concatenate([ws, extra])).tolist()]


class _FrequencyEvaluator:
    """sigma_max(G(j omega)) via a complex Schur form ``A = U T U^H`` computed once."""

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> None:
        T, U = sla.schur(A, output="complex")
        self._T = T
        self._UhB = U.conj().T @ B  # n x m
        self._CU = C @ U  # p x n
        self._D = D
        self._left = C.shape[0] < B.shape[1]  # solve with the smaller number of RHS
        self._diag = np.diag_indices(A.shape[0])

    def sigma(self, omega: float) -> float:
        """sigma_max(G(j omega)); omega finite, rad/s."""
        M = -self._T
        M[self._diag] += 1j * omega
        if self._left:  # (C U) M^-1 = (M^-T (C U)^T)^T
            Y = sla.solve_triangular(M, self._CU.T, trans="T", lower=False, check_finite=False)
            G = Y.T @ self._UhB + self._D
        else:
            Y = sla.solve_triangular(M, self._UhB, lower=False, check_finite=False)
            G = self._CU @ Y + self._D
        return _smax(G)


def _hamiltonian(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, gamma: float
) -> np.ndarray:
    """H(gamma) (2n x 2n); j omega is an eigenvalue iff gamma is a singular value of G(j omega).

    With ``R = D^T D - gamma^2 I`` (m x m, negative definite for gamma > sigma_max(D)):
    ``H = [[A - B R^-1 D^T C, -B R^-1 B^T], [-C^T (I - D R^-1 D^T) C, -(A - B R^-1 D^T C)^T]]``.
    For D = 0 this is ``[[A, B B^T / gamma^2], [-C^T C, -A^T]]``.
    """
    m = B.shape[1]
    Rp = gamma**2 * np.eye(m) - D.T @ D  # = -R, positive definite
    try:
        fac = sla.cho_factor(Rp, check_finite=False)
        Rinv = lambda X: sla.cho_solve(fac, X, check_finite=False)  # noqa: E731
    except np.linalg.LinAlgError:
        Rinv = lambda X: np.linalg.solve(Rp, X)  # noqa: E731
    RinvBt = Rinv(B.T)  # Rp^-1 B^T, m x n
    RinvDtC = Rinv(D.T @ C)  # Rp^-1 D^T C, m x n
    F = A + B @ RinvDtC
    G12 = B @ RinvBt
    CtD = C.T @ D
    G21 = -(C.T @ C + CtD @ RinvDtC)
    G12 = 0.5 * (G12 + G12.T)
    G21 = 0.5 * (G21 + G21.T)
    return np.block([[F, G12], [G21, -F.T]])


def _imaginary_crossings(H: np.ndarray) -> np.ndarray:
    """Nonnegative frequencies omega with j omega (numerically) an eigenvalue of H."""
    lam = np.linalg.eigvals(H)
    tol = _IMAG_RTOL * max(float(np.linalg.norm(H, 1)), np.finfo(float).tiny)
    on_axis = lam[np.abs(lam.real) <= tol]
    return np.unique(np.abs(on_axis.imag))


def _smax(G: np.ndarray) -> float:
    """Largest singular value of a matrix; 0.0 if it is empty."""
    if G.size == 0:
        return 0.0
    return float(sla.svdvals(G, check_finite=False)[0])


def _as_real_matrix(X: np.ndarray, name: str) -> np.ndarray:
    """X as a finite real float 2-D array."""
    X = np.asarray(X)
    if np.iscomplexobj(X):
        raise ValueError(f"{name} must be real, got dtype {X.dtype}")
    X = X.astype(float, copy=False)
    if X.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array, got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{name} has non-finite entries")
    return X


def _check_square(A: np.ndarray) -> None:
    if A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be square, got shape {A.shape}")


def _check_system(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray | float | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validated float copies of (A, B, C, D); D = None or 0 becomes zeros (p x m)."""
    A = _as_real_matrix(A, "A")
    B = _as_real_matrix(B, "B")
    C = _as_real_matrix(C, "C")
    _check_square(A)
    n = A.shape[0]
    if B.shape[0] != n or C.shape[1] != n:
        raise ValueError(f"incompatible shapes: A {A.shape}, B {B.shape}, C {C.shape}")
    p, m = C.shape[0], B.shape[1]
    if D is None or (np.ndim(D) == 0 and float(np.real(D)) == 0.0 and not np.iscomplexobj(D)):
        D = np.zeros((p, m))
    else:
        D = _as_real_matrix(D, "D")
        if D.shape != (p, m):
            raise ValueError(f"D must have shape {(p, m)}, got {D.shape}")
    return A, B, C, D
