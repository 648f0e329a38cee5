"""H-infinity synthesis of the formation gains, Theorem 1 of the paper (Eqs. 7-15).

``synthesize`` builds the LMI of :mod:`uavform.controller.lmi` for a graph and design weights,
minimises mu with a backend, turns the point into gains ``Kr = Yr J^-1``, ``Kc = Yc J^-1``
(Eqs. 12-13) and certifies the result independently (:mod:`uavform.controller.certificate`).

Backends (``solver``):

* ``"casadi"``: log-det barrier method, IPOPT through CasADi (:mod:`uavform.controller.backends.casadi_barrier`);
* ``"clarabel"``: conic program for Clarabel (:mod:`uavform.controller.backends.clarabel_sdp`);
* ``"auto"`` (default): casadi; then clarabel when casadi fails, ends inaccurate, or its
  certificate fails. The result records which backend produced it and why the fallback was taken.
  A problem with active design constraints (:mod:`uavform.controller.constraints`) tries
  clarabel first, then casadi: its cones take the extra blocks at 1.5-2x the cost, casadi's
  barrier at 3-4x; so does a depth-weighted problem. A formation of more than
  :data:`CASADI_FIRST_UP_TO` UAVs takes clarabel alone.

The strict LMI ``M(x) < 0`` is imposed as ``M(x) <= -eps I`` and ``J >= eps I``, and both
backends solve it to a relative accuracy of about ``rtol`` in mu; the gains are well defined
only because the solve is tight (the optimum is flat in the gains, see docs/synthesis.md).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from uavform.controller.backends import BackendError, BackendOutcome, LMIInfeasible
from uavform.controller.certificate import Certificate, certify
from uavform.controller.constraints import DesignConstraints
from uavform.controller.graph import CommGraph
from uavform.controller.lmi import Theorem1LMI, Theorem1Point, check_depth_weight
from uavform.controller.model import DesignWeights
from uavform.controller.solvers import DEFAULT_SOLVER, SOLVERS
from uavform.errors import KeyedError
from uavform.progress import Heartbeat

__all__ = ["CASADI_FIRST_UP_TO", "DEFAULT_EPS", "DEPTH_RANGES", "DEPTH_SEARCH_FROM", "depth_weights", "DEFAULT_SOLVER", "SOLVERS", "SynthesisError", "SynthesisResult", "InfeasibleSynthesis", "check_max_gamma", "check_solver",
           "synthesis_weights", "synthesize"]

log = logging.getLogger(__name__)

#: ``auto`` tries casadi first up to this many UAVs (unconstrained problems), Clarabel alone
#: above: formation_graph(50) took casadi 12.4 s and Clarabel 2.1 s; at 100 UAVs casadi gave up
#: after about 240 s (Clarabel: 3 s for the solve). No bundled scenario has more than 10 UAVs.
CASADI_FIRST_UP_TO = 30

#: The automatic choice tries the depth weights rho = R^(1 / d_max) for these ranges R (the
#: weight of the leader-informed UAVs against the deepest one), in this order, when rho = 1
#: does not do (docs/synthesis.md, "Deep graphs"). The best bound sat at R = 0.12-0.14 on
#: directed chains of 10, 14 and 20 UAVs (rho = 0.8, 0.85, 0.9), at 0.32-0.56 on the bundled
#: ring of 6 and formation of 10; a range below about 1e-4 is too much for the solvers.
DEPTH_RANGES = (0.7, 0.5, 0.35, 0.25, 0.18, 0.12, 0.08, 0.05, 0.02)
#: The automatic choice searches the depth weight on graphs at least this deep even when rho = 1
#: has a certified design (a chain of 14: gamma 30.9 with rho = 1, 8.2 with rho = 0.85).
DEPTH_SEARCH_FROM = 2

#: A constraint LMI whose largest eigenvalue at the constrained optimum is above -PRESSED_MARGIN
#: eps shapes the design (an interior-point optimum leaves an active block at its margin, -1e-5
#: for Clarabel's 10 eps; measured: the disk of 25 rad/s at -1.0e-5 to -3.6e-5 on formations of
#: 20 and 50 and the ring of 6, at -0.0215 on the paper's graph, where it does not shape it).
PRESSED_MARGIN = 100.0

#: Strictness margin of the LMI where none is given: ``M(x) <= -eps I``, ``J >= eps I``.
DEFAULT_EPS = 1e-6


class SynthesisError(RuntimeError):
    """Synthesis produced no certified gains (one-line reason)."""


class InfeasibleSynthesis(SynthesisError):
    """Theorem 1's LMI has no solution for this graph, weights and gamma bound."""


@dataclass(frozen=True)
class SynthesisResult:
    """Certified gains of Theorem 1.

    ``Kr``, ``Kc``: n x 2n (acceleration per metre and per m/s), with integral action n x 3n
    ``[K_q, K_p, K_v]`` (also per m.s); ``mu``, ``gamma = sqrt(mu)``;
    ``solver``: the backend that produced the point; ``fallback_reason``: why ``auto`` left
    casadi (None otherwise); ``seconds``: wall time of build, solve and certificate.
    """

    point: Theorem1Point
    certificate: Certificate
    solver: str
    status: str
    iterations: int
    fallback_reason: str | None
    seconds: float
    constrained: bool = False
    """Whether the design constraints were imposed on the solve (False: none requested, or the
    unconstrained optimum already satisfied them)."""
    depth_weight: float = 1.0
    """The Lyapunov matrix's depth weight rho of the point (:mod:`uavform.controller.lmi`; 1:
    the paper's Theorem 1)."""
    dual: tuple[np.ndarray, ...] | None = field(default=None, repr=False, compare=False)
    """The backend's dual point of the program it solved (Clarabel's; None from casadi), which
    the synthesis cache checks as the proof of optimality it stores (:mod:`uavform.controller.optimality`)."""

    @property
    def Kr(self) -> np.ndarray:  # noqa: N802
        return self.point.Kr

    @property
    def Kc(self) -> np.ndarray:  # noqa: N802
        return self.point.Kc

    @property
    def mu(self) -> float:
        return self.point.mu

    @property
    def gamma(self) -> float:
        return self.point.gamma

    def as_dict(self) -> dict:
        """The JSON form printed by ``uavform synthesize --json``."""
        return {
            "Kr": self.Kr.tolist(),
            "Kc": self.Kc.tolist(),
            "mu": self.mu,
            "gamma": self.gamma,
            "solver": self.solver,
            "fallback_reason": self.fallback_reason,
            "certificate": self.certificate.as_dict(),
            "seconds": self.seconds,
            "constrained": self.constrained,
            "depth_weight": self.depth_weight,
        }


def _run_backend(name: str, lmi: Theorem1LMI, eps: float, mu_max: float | None) -> BackendOutcome:
    if name == "casadi":
        from uavform.controller.backends import casadi_barrier

        return casadi_barrier.solve(lmi, eps=eps, mu_max=mu_max)
    from uavform.controller.backends import clarabel_sdp

    return clarabel_sdp.solve(lmi, eps=eps, mu_max=mu_max)


def check_solver(solver: str) -> None:
    """Raise ``ValueError`` unless ``solver`` is one of :data:`SOLVERS`."""
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; allowed: {', '.join(SOLVERS)}")


def synthesis_weights(weights: DesignWeights | None, integral: bool | None) -> DesignWeights:
    """The weights a synthesis uses: ``weights`` (default :meth:`DesignWeights.default`, n = 2)
    for the model ``integral`` asks for. None: the weights' own model; True: integral action
    (weights of Eq. 2 get the default integral weight, :meth:`DesignWeights.with_integral`);
    False: Eq. 2 (ValueError for weights of the integral model)."""
    if weights is None:
        weights = DesignWeights.default_integral() if integral else DesignWeights.default()
    if integral:
        return weights.with_integral()
    if integral is not None and weights.integral:
        raise ValueError(f"integral=False, but the weights are for the integral model (C is {weights.m} x {weights.m})")
    return weights


def check_max_gamma(max_gamma: float | None) -> None:
    """Raise :class:`uavform.errors.KeyedError` (keyed ``max_gamma``) unless ``max_gamma`` is
    None (no bound) or finite and > 0."""
    if max_gamma is None:
        return
    if not np.isfinite(max_gamma):
        raise KeyedError("synthesize", "max_gamma", f"must be finite, got {max_gamma!r}")
    if not max_gamma > 0:
        raise KeyedError("synthesize", "max_gamma", f"must be > 0, got {max_gamma!r}")


def synthesize(
    graph: CommGraph,
    weights: DesignWeights | None = None,
    *,
    solver: str = DEFAULT_SOLVER,
    max_gamma: float | None = None,
    eps: float = DEFAULT_EPS,
    constraints: DesignConstraints | None = None,
    integral: bool | None = None,
    depth_weight: float | None = None,
) -> SynthesisResult:
    """Minimise the H-infinity bound of Theorem 1 and return certified gains.

    ``depth_weight`` rho (:mod:`uavform.controller.lmi`, "Depth weighting"): a number in (0, 1]
    solves with that weight; None (auto) solves the paper's Theorem 1 (rho = 1) first. That design
    is kept on graphs of depth 1 (every UAV at most one hop from a leader-informed one: the
    paper's structure, whose published design stays as published). On deeper graphs, or when
    rho = 1 gives no certified gains (and some UAV is not leader-informed), the weights of
    :func:`depth_weights` are tried from the largest down, and the smallest certified bound is
    kept (the search stops once a bound is larger than the best so far; a weight that gives no
    certified gains is skipped). The result records the weight.

    ``weights`` default to :meth:`DesignWeights.default` for n = 2. ``integral``: Theorem 1 on
    the error model with integral action (:func:`uavform.controller.model.integral_error_model`,
    gains n x 3n), see :func:`synthesis_weights`; None: the model of ``weights``. Integral action
    needs a bandwidth constraint: unconstrained, the optimum runs off to gains of 10^3-10^5
    (docs/synthesis.md, "Integral action"), so pass ``constraints`` (the scenario's default
    disk). ``max_gamma`` (optional)
    bounds gamma from above: the synthesis is infeasible when no gains achieve it.
    ``constraints`` (:mod:`uavform.controller.constraints`): a gain bound and a pole region.
    The constrained problem is solved first; when its optimum presses on a constraint (a
    constraint LMI within :data:`PRESSED_MARGIN` eps of 0) it is returned (``constrained`` True). Otherwise the
    problem without them is solved too, and when its optimum satisfies the constraints' LMIs
    (with its own J) it is the constrained optimum as well and is returned as it is
    (``constrained`` False: the constraints are inactive; the paper's design). With integral action the constrained problem is solved
    directly (its unconstrained optimum is never one to keep). Either way the certificate checks
    the constraints.

    Raises :class:`InfeasibleSynthesis` when the LMI has no solution, :class:`SynthesisError`
    when no backend returns a certified point, ``ValueError`` for a bad ``solver`` name.
    """
    check_solver(solver)
    check_max_gamma(max_gamma)
    weights = synthesis_weights(weights, integral)
    if depth_weight is not None:
        check_depth_weight(depth_weight)
    with Heartbeat(f"synthesis of the gains for {graph.N} UAVs (Theorem 1)") as heartbeat:
        if depth_weight is not None:
            return _synthesize_at(graph, weights, solver, max_gamma, eps, constraints, float(depth_weight))
        return _synthesize_auto(graph, weights, solver, max_gamma, eps, constraints, heartbeat)


def depth_weights(depth: int) -> list[float]:
    """The depth weights the automatic choice tries on a graph of ``depth`` (>= 1) hops:
    ``R^(1 / depth)`` for the ranges R of :data:`DEPTH_RANGES`."""
    return [float(R ** (1.0 / depth)) for R in DEPTH_RANGES]


def _synthesize_auto(graph: CommGraph, weights: DesignWeights, solver: str, max_gamma: float | None, eps: float,
                     constraints: DesignConstraints | None, heartbeat: Heartbeat) -> SynthesisResult:
    """:func:`synthesize` with the automatic depth weight (its docstring)."""
    depth = int(graph.depths.max())
    heartbeat.note("depth weight 1, the paper's Lyapunov matrix")
    started = time.perf_counter()
    best: SynthesisResult | None = None
    first: SynthesisError | None = None
    try:
        best = _synthesize_at(graph, weights, solver, max_gamma, eps, constraints, 1.0)
    except SynthesisError as exc:
        if depth == 0:  # every UAV leader-informed: the weighting is the identity
            raise
        first = exc
    if best is not None and depth < DEPTH_SEARCH_FROM:
        return best
    for rho in depth_weights(depth):
        heartbeat.note(f"depth weight {rho:g}" + (f", best gamma {best.gamma:.4g} at {best.depth_weight:g}" if best
                                                   else ""))
        try:
            result = _synthesize_at(graph, weights, solver, max_gamma, eps, constraints, rho, free_first=False)
        except SynthesisError as exc:  # a numerical failure at one weight says nothing of the next
            log.info("synthesis: depth weight %g: %s", rho, exc)
            continue
        log.info("synthesis: depth weight %g: gamma = %.6g", rho, result.gamma)
        if best is not None and result.mu >= best.mu:
            break
        best = result
    if best is None:
        raise type(first)(f"{first} (and with every depth weight {', '.join(f'{r:.4g}' for r in depth_weights(depth))})")
    if first is not None:
        log.warning("synthesis: Theorem 1 with a common Lyapunov matrix gave no certified gains (%s); depth weight "
                    "%g does (gamma = %.4g)", first, best.depth_weight, best.gamma)
    else:
        log.info("synthesis: depth weight %g kept (gamma = %.6g)", best.depth_weight, best.gamma)
    return dataclasses.replace(best, seconds=time.perf_counter() - started)


def _synthesize_at(graph: CommGraph, weights: DesignWeights, solver: str, max_gamma: float | None, eps: float,
                   constraints: DesignConstraints | None, depth_weight: float,
                   free_first: bool = True) -> SynthesisResult:
    """:func:`synthesize` with one depth weight (its constraint logic). ``free_first`` False:
    the constrained problem is solved directly (the depth search: the unconstrained optimum is
    tried first only so that designs the constraints do not touch stay as they were)."""
    if constraints is None or not constraints.active:
        if weights.integral:
            log.warning("synthesis: integral action without design constraints: Theorem 1's optimum runs off to "
                        "very large gains (give a max_frequency)")
        return _solve(Theorem1LMI(graph, weights, depth_weight=depth_weight), solver, eps, max_gamma)
    lmi = Theorem1LMI(graph, weights, constraints, depth_weight)
    started = time.perf_counter()
    if weights.integral or not free_first:
        # With integral action the unconstrained optimum runs off to gains of 10^3-10^5 and
        # eigenvalues far beyond any disk (docs/synthesis.md): never a point to keep, and casadi's
        # barrier takes seconds to find that out. Solve the constrained problem directly; so
        # does the depth search (there is no earlier design of its problems to keep).
        result = _solve(lmi, solver, eps, max_gamma)
        return dataclasses.replace(result, constrained=True, seconds=time.perf_counter() - started)
    # The constrained problem first: when its optimum presses on a constraint (a constraint LMI
    # within PRESSED_MARGIN eps of 0: the usual case of a constraint that matters), that is the
    # design, at the cost of one solve (the free one first as well made it 2.4-3.4x the free
    # solve at N = 20-50). Otherwise the
    # constraints may be inactive: the free optimum, if it satisfies their LMIs with its own J,
    # is the constrained optimum too and is kept, so that designs the constraints do not touch
    # (the paper's) stay bit for bit what Theorem 1 alone gives.
    try:
        result = _solve(lmi, solver, eps, max_gamma)
    except InfeasibleSynthesis:
        raise
    except SynthesisError as exc:  # no certified constrained point: the free one may satisfy the constraints
        log.info("synthesis: no constrained optimum (%s); trying the unconstrained one", exc)
        result, failure = None, exc
    else:
        p = result.point
        pressed = [name for name, value in lmi.max_eigenvalues(lmi.join(p.mu, p.J, p.Yr, p.Yc)).items()
                   if name != "theorem1" and value > -PRESSED_MARGIN * eps]
        if pressed:
            log.info("synthesis: constraints active (%s)", ", ".join(pressed))
            return dataclasses.replace(result, constrained=True, seconds=time.perf_counter() - started)
    try:
        free = _solve(Theorem1LMI(graph, weights, depth_weight=depth_weight), solver, eps, max_gamma)
    except SynthesisError as exc:
        log.info("synthesis: no unconstrained optimum to keep (%s)", exc)
    else:
        p = free.point
        held = lmi.max_eigenvalues(lmi.join(p.mu, p.J, p.Yr, p.Yc))
        if all(value <= -eps for value in held.values()):
            log.info("synthesis: the constraints hold at the unconstrained optimum (inactive)")
            return dataclasses.replace(free, certificate=certify(lmi, p), constrained=False)
    if result is None:
        raise failure
    return dataclasses.replace(result, constrained=True, seconds=time.perf_counter() - started)


def _solve(lmi: Theorem1LMI, solver: str, eps: float, max_gamma: float | None) -> SynthesisResult:
    """Minimise mu on ``lmi`` with the backends of ``solver`` (module docstring)."""
    mu_max = None if max_gamma is None else float(max_gamma) ** 2
    start = time.perf_counter()
    order = ["casadi", "clarabel"] if solver == "auto" else [solver]
    if solver == "auto" and lmi.N > CASADI_FIRST_UP_TO:
        # Large formations: Clarabel alone. The barrier's dense log-det terms grow with
        # (5nN)^3; at 100 UAVs casadi gave up after about 240 s, no fallback worth waiting for.
        order = ["clarabel"]
    elif solver == "auto" and (lmi.constraints is not None or lmi.depth_weight != 1.0):
        # With constraint blocks Clarabel first: a PSD cone each costs it 1.5-2x, while casadi's
        # log-det barrier over them takes 3-4x the unconstrained time and ends on its iteration
        # limit at N = 50 (formation_graph, max_frequency 25: 63 s, inaccurate; Clarabel 2.6 s).
        # A depth-weighted problem too: casadi's barrier ends on its iteration limit there (about
        # 2.5 s a weight on the paper's graph in 3-D) where Clarabel solves it.
        order = ["clarabel", "casadi"]
    fallback_reason: str | None = None
    for name in order:
        try:
            outcome = _run_backend(name, lmi, eps, mu_max)
        except LMIInfeasible as exc:
            raise InfeasibleSynthesis(str(exc)) from None
        except BackendError as exc:
            reason = f"{name} failed: {exc}"
        else:
            point = lmi.point(outcome.x)
            certificate = certify(lmi, point)
            if not outcome.accurate:
                reason = f"{name} ended inaccurate ({outcome.status})"
            elif not certificate.passed:
                reason = f"{name} certificate failed: {'; '.join(certificate.failures)}"
            else:
                seconds = time.perf_counter() - start
                log.info("synthesis: %s, mu = %.6g after %.3f s", name, point.mu, seconds)
                return SynthesisResult(
                    point, certificate, name, outcome.status, outcome.iterations, fallback_reason, seconds,
                    depth_weight=lmi.depth_weight, dual=outcome.dual,
                )
            if name == order[-1] and certificate.passed:
                # The last backend is inaccurate but its point is certified: usable, say so.
                log.warning("synthesis: %s", reason)
                return SynthesisResult(
                    point, certificate, name, outcome.status, outcome.iterations,
                    fallback_reason or reason, time.perf_counter() - start, depth_weight=lmi.depth_weight,
                    dual=outcome.dual,
                )
        log.warning("synthesis: %s", reason)
        fallback_reason = reason
    raise SynthesisError(fallback_reason or "no backend ran")
