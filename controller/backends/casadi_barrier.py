"""Theorem 1 solved through CasADi: a log-det barrier method whose centring steps are IPOPT solves.

CasADi's conic interfaces have no general semidefinite cone, so the LMI is turned into a
sequence of smooth, convex NLPs. With ``F(x, s) = -M(x) - eps I + s I`` and
``F_J(x, s) = J - eps I + s I`` (both must be positive definite), each centring step solves

    minimise_x   c(x, s) + phi(x, s) / t,
    phi = -log det F(x, s) - log det F_J(x, s) - log(mu_max - mu)

with IPOPT and exact derivatives from CasADi's algorithmic differentiation. The log-
determinants come from CasADi's symbolic sparse LDL^T factorisation (``casadi.ldl`` with an
approximate-minimum-degree ordering), so the expression graph keeps the LMI's block sparsity.
Outside the domain a pivot is negative, the log is NaN and IPOPT cuts its step back.

* Phase 1 (feasibility): ``mu`` fixed at ``mu_max``, ``c = s``, starting from ``J = I``,
  ``Yr = Yc = 0`` with ``s`` large enough; ``t`` grows until ``s < 0``, which makes
  ``F(x, 0)`` positive definite. If instead ``s(t) - nu/t > 0``, the LMI is infeasible.
* Phase 2 (optimality): ``s = 0``, ``c = mu``; ``t`` grows by ``factor`` until the barrier's
  duality-gap bound ``nu / t`` (``nu`` = number of rows of all log-det terms + 1) is below
  ``rtol * mu``.

Limits: every centring step is a dense Newton step in the :attr:`Theorem1LMI.n_vars` unknowns
(27 for n = 2, 46 with integral action), cheap; the cost is the evaluation of the symbolic LDL^T and its second derivatives,
which grows with the fill of the factor: linear in N for tree-like graphs. The accuracy is set
by ``rtol`` (relative duality gap); IPOPT's own tolerance only governs each centring step.
"""

from __future__ import annotations

import logging
import signal
import threading
from typing import Any

import casadi as ca
import numpy as np

from uavform.controller.backends import BackendError, BackendOutcome, LMIInfeasible
from uavform.controller.lmi import Theorem1LMI

__all__ = ["solve"]

log = logging.getLogger(__name__)

#: Phase 1 stops as stalled when the slack, above 0, changed by less than this fraction in each
#: of the last two stages.
_PHASE1_STALL = 1e-2

#: Upper bound on mu used when the caller gives none; phase 1 starts from it.
DEFAULT_MU_MAX = 1e6

_CENTRED = {"Solve_Succeeded", "Solved_To_Acceptable_Level", "Search_Direction_Becomes_Too_Small"}


def _barrier_nlp(lmi: Theorem1LMI, eps: float, mu_max: float) -> ca.Function:
    x, s = lmi.x, ca.SX.sym("s")
    p = ca.SX.sym("p", 3)  # t, weight of mu, weight of s
    mu, J, _, _ = lmi.split(x)
    F = -lmi.symbolic + (s - eps) * ca.SX.eye(lmi.size)
    F_J = J + (s - eps) * ca.SX.eye(lmi.m)
    d, _, _ = ca.ldl(F, True)  # F(perm) = L diag(d) L^T: log det F = sum log d
    d_J, _, _ = ca.ldl(F_J, False)
    phi = -(ca.sum1(ca.log(d)) + ca.sum1(ca.log(d_J)) + ca.log(mu_max - mu))
    for _, M in lmi.blocks[1:]:  # the design constraints, each <= -eps I (after: the same sums without them)
        d_b, _, _ = ca.ldl(-M + (s - eps) * ca.SX.eye(M.shape[0]), True)
        phi -= ca.sum1(ca.log(d_b))
    nlp = {"x": ca.vertcat(x, s), "p": p, "f": p[1] * mu + p[2] * s + phi / p[0]}
    opts = {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": 1e-10,
        "ipopt.max_iter": 200,
        "print_time": False,
        "show_eval_warnings": False,
    }
    return ca.nlpsol("theorem1_barrier", "ipopt", nlp, opts)


def _min_eig(M: np.ndarray) -> float:
    return float(np.linalg.eigvalsh(M)[0])


def _max_eig(lmi: Theorem1LMI, x: np.ndarray) -> float:
    """The largest eigenvalue over every block of ``lmi`` at ``x`` (the LMI holds when < 0)."""
    largest = float(np.linalg.eigvalsh(lmi.evaluate(x))[-1])  # the bounded-real LMI, as it always was
    if lmi.constraints is None:
        return largest
    return max(largest, *(v for k, v in lmi.max_eigenvalues(x).items() if k != "theorem1"))


def _rows(lmi: Theorem1LMI) -> int:
    """The rows of every block: the barrier's log-det terms' share of its parameter nu."""
    return sum(M.shape[0] for _, M in lmi.blocks)


def solve(
    lmi: Theorem1LMI,
    *,
    eps: float = 1e-6,
    mu_max: float | None = None,
    rtol: float = 1e-8,
    factor: float = 20.0,
    max_stages: int = 40,
) -> BackendOutcome:
    """Minimise mu subject to ``M(x) <= -eps I``, ``J >= eps I``, ``mu < mu_max``.

    Raises :class:`LMIInfeasible` when phase 1 proves no feasible point exists with
    ``mu < mu_max``, :class:`BackendError` when IPOPT fails. Without ``mu_max`` the barrier
    uses :data:`DEFAULT_MU_MAX` (gamma < 1000), far above any useful design.
    """
    with _InterruptsNoted() as interrupts:
        return _solve(lmi, interrupts, eps=eps, mu_max=mu_max, rtol=rtol, factor=factor, max_stages=max_stages)


class _InterruptsNoted:
    """While active (main thread only), SIGINT and SIGTERM still reach their handlers, and
    ``noted`` records that one arrived: CasADi swallows the exception a handler raises inside
    IPOPT, so the caller must check ``noted`` after every solve."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.noted = False
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> _InterruptsNoted:
        if threading.current_thread() is threading.main_thread():
            for signum in self.SIGNALS:
                previous = signal.getsignal(signum)
                if callable(previous):
                    self._previous[signum] = previous
                    signal.signal(signum, self._note)
        return self

    def _note(self, signum: int, frame: Any) -> None:
        self.noted = True
        self._previous[signum](signum, frame)

    def __exit__(self, *exc: object) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)


def _solve(lmi: Theorem1LMI, interrupts: _InterruptsNoted, *, eps: float, mu_max: float | None, rtol: float,
           factor: float, max_stages: int) -> BackendOutcome:
    bounded = mu_max is not None
    mu_max = float(mu_max) if bounded else DEFAULT_MU_MAX
    solver = _barrier_nlp(lmi, eps, mu_max)
    nv, n2 = lmi.n_vars, lmi.m  # n2: J is m x m (2n for Eq. 2)
    iterations = 0

    def centre(z: np.ndarray, t: float, weights: tuple[float, float], lbx, ubx) -> tuple[np.ndarray, str]:
        nonlocal iterations
        sol = solver(x0=z, p=[t, *weights], lbx=lbx, ubx=ubx)
        stats = solver.stats()
        iterations += int(stats["iter_count"])
        if interrupts.noted:
            # The KeyboardInterrupt raised inside IPOPT's callbacks is caught by CasADi (IPOPT
            # then reports NonIpopt_Exception_Thrown); going on would return gains that differ
            # from an uninterrupted solve. The user asked to stop: stop.
            raise KeyboardInterrupt(f"interrupted during synthesis (IPOPT: {stats['return_status']})")
        z_new = np.asarray(sol["x"]).ravel()
        if not np.all(np.isfinite(z_new)):
            raise BackendError(f"IPOPT returned non-finite values ({stats['return_status']})")
        return z_new, str(stats["return_status"])

    # Phase 1: a strictly feasible point (mu held at its upper bound, slack s minimised).
    mu0 = mu_max * (1 - 1e-3)
    x = lmi.join(mu0, np.eye(n2), np.zeros((lmi.n, n2)), np.zeros((lmi.n, n2)))
    s = max(_max_eig(lmi, x) + eps, 0.0) + 1.0
    z = np.r_[x, s]
    lbx, ubx = np.full(nv + 1, -np.inf), np.full(nv + 1, np.inf)
    lbx[0] = ubx[0] = mu0
    nu1 = _rows(lmi) + n2 + 1
    t = 1.0
    slacks: list[float] = []
    for _ in range(max_stages):
        z, status = centre(z, t, (0.0, 1.0), lbx, ubx)
        x = z[:nv]
        log.debug("casadi barrier: phase 1, t = %.3g, slack %.6g (%s)", t, z[-1], status)
        if z[-1] < 0 and -_max_eig(lmi, x) > eps and _min_eig(lmi.split(x)[1]) > eps:
            break
        if status in _CENTRED and z[-1] - nu1 / t > 0:
            bound = f"gamma <= {np.sqrt(mu_max):g}" + ("" if bounded else " (the default search bound)")
            raise LMIInfeasible(
                f"Theorem 1's LMI is infeasible with {bound}: the best margin found is {z[-1]:.3g} > 0"
            )
        slacks.append(float(z[-1]))
        if len(slacks) >= 3 and slacks[-1] > 0 and all(
                abs(a - b) < _PHASE1_STALL * abs(b) for a, b in zip(slacks[-3:], slacks[-2:])):
            # The slack has settled above 0 while IPOPT no longer centres (its iteration limit):
            # the problem is very likely infeasible, but without a centred point that is no proof.
            # Measured on a directed chain of 20 with the 25 rad/s disk: the slack sat at 0.0348
            # from the 6th stage on, and the remaining 34 stages took another 110 s.
            raise BackendError(f"phase 1 stalled with the margin at {slacks[-1]:.3g} > 0 ({status}): no strictly "
                               "feasible point")
        t *= factor
    else:
        raise BackendError(f"phase 1 found no strictly feasible point in {max_stages} stages")
    log.debug("casadi barrier: phase 1 done after %d IPOPT iterations", iterations)

    # Phase 2: follow the central path towards min mu.
    z[-1] = 0.0
    lbx, ubx = np.full(nv + 1, -np.inf), np.full(nv + 1, np.inf)
    lbx[-1] = ubx[-1] = 0.0
    nu2 = _rows(lmi) + n2 + 1
    t = nu2 / z[0]
    gap, status = np.inf, "not started"
    for _ in range(max_stages):
        z_new, step_status = centre(z, t, (1.0, 0.0), lbx, ubx)
        if -_max_eig(lmi, z_new[:nv]) <= 0:
            log.warning("casadi barrier: centring step left the feasible set (%s)", step_status)
            break
        z, gap, status = z_new, nu2 / t, step_status
        if gap <= rtol * z[0]:
            break
        t *= factor
    accurate = status in _CENTRED and gap <= rtol * z[0]
    log.debug("casadi barrier: %d IPOPT iterations, gap bound %.3g, %s", iterations, gap, status)
    return BackendOutcome(x=z[:nv], status=status, iterations=iterations, accurate=accurate)
