"""The H-infinity bound that Theorem 1's LMI certifies for given gains (the paper's, or any).

Theorem 1 designs ``(mu, J, Yr, Yc)`` together and reads the gains off as ``Kr = Yr J^-1``,
``Kc = Yc J^-1`` (Eqs. 12-13). For gains that are given instead, put ``Yr = Kr J`` and
``Yc = Kc J`` back into the LMI (Eqs. 10-11): it becomes the bounded-real lemma of the closed
loop of Eq. 6 with these gains and the common Lyapunov matrix ``P = I_N (x) J^-1``, affine in
``(mu, J)`` alone (:meth:`uavform.controller.lmi.Theorem1LMI.fixed_gains_map`). Its smallest
``mu`` gives ``gamma = sqrt(mu)``, the bound Theorem 1 can certify for those gains:

* ``gamma >= ||T_{Omega z}||_inf``, the true H-infinity norm (the lemma with a structured P);
* for the gains Theorem 1 itself synthesized, ``gamma`` is the synthesis' own gamma: the
  synthesis' J is feasible for its gains, and any feasible ``(mu, J)`` with ``Y = K J`` is a
  point of the synthesis' LMI, so neither can be smaller than the other;
* no ``J`` exists (the LMI is infeasible) when the closed loop is unstable, and may not exist
  for stable gains that no common ``J`` certifies: then there is no bound (None).

The program is solved by the Clarabel backend (:mod:`uavform.controller.backends.clarabel_sdp`)
and its point checked here with numpy, as the synthesis' certificate is: ``M <= 0``, ``J > 0``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from uavform.controller.backends import BackendError, LMIInfeasible, clarabel_sdp
from uavform.controller.closed_loop import closed_loop
from uavform.controller.graph import CommGraph
from uavform.controller.hinf import is_hurwitz
from uavform.controller.lmi import Theorem1LMI
from uavform.controller.model import DesignWeights

__all__ = ["BoundError", "LmiBound", "lmi_bound"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LmiBound:
    """The bound certified for given gains: ``mu`` (gamma = sqrt(mu)), the Lyapunov block ``J``
    (m x m: 2n x 2n, 3n x 3n with integral action) that certifies it, and the independent check of that point: the LMI matrix's
    largest eigenvalue (< 0) and J's smallest (> 0)."""

    mu: float
    J: np.ndarray
    lmi_max_eig: float
    J_min_eig: float

    @property
    def gamma(self) -> float:
        """The certified H-infinity bound ``gamma = sqrt(mu)`` (Eq. 15)."""
        return float(np.sqrt(self.mu))

    @property
    def passed(self) -> bool:
        """Whether the point certifies the bound: ``M < 0`` and ``J > 0``, checked with numpy."""
        return self.lmi_max_eig < 0.0 and self.J_min_eig > 0.0


class BoundError(RuntimeError):
    """The solver could not settle the bound either way (one-line reason)."""


def lmi_bound(graph: CommGraph, weights: DesignWeights, Kr: np.ndarray, Kc: np.ndarray, *,
              eps: float = 1e-6, rtol: float = 1e-8) -> LmiBound | None:
    """The smallest H-infinity bound Theorem 1's LMI certifies for the gains ``Kr``, ``Kc``
    (n x 2n, on [position; velocity] errors: 1/s^2, 1/s; n x 3n on [integral; position;
    velocity] with weights of the integral model) on ``graph`` with ``weights``.

    None when there is no certified bound: the closed loop is unstable (checked first: no J
    can exist), the solver proves the LMI infeasible, or its point fails the independent check
    (a solver that stalls on an infeasible program returns such points). :class:`BoundError`
    when the solver fails outright. ``eps``: the margin of ``M <= -eps I`` and ``J >= eps I``;
    ``rtol``: Clarabel's tolerances, tighter than the synthesis' (1e-6): with the gains fixed
    the optimum lies where the LMI is barely negative, and high gains (|K| ~ 30) scale the
    matrix badly, so a looser solve can return a point that is not quite certified."""
    lmi = Theorem1LMI(graph, weights)
    if not is_hurwitz(closed_loop(graph, weights, Kr, Kc).A):
        log.info("no LMI bound: the closed loop of these gains is unstable")
        return None
    try:
        outcome = clarabel_sdp.solve(lmi, eps=eps, rtol=rtol, restriction=lmi.fixed_gains_map(Kr, Kc))
    except LMIInfeasible as exc:
        log.info("no LMI bound: %s", exc)
        return None
    except BackendError as exc:
        raise BoundError(f"the LMI bound of the given gains: {exc}") from None
    mu, J, _, _ = lmi.split(outcome.x)
    bound = LmiBound(mu, J, float(np.linalg.eigvalsh(lmi.evaluate(outcome.x)).max()),
                     float(np.linalg.eigvalsh(J).min()))
    if not bound.passed:
        log.info("no LMI bound: the solver's point (%s) has LMI max eigenvalue %.3g, J min eigenvalue %.3g",
                 outcome.status, bound.lmi_max_eig, bound.J_min_eig)
        return None
    return bound
