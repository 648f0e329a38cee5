"""A proof that a point of the synthesis program is its optimum (weak duality), checked without
any solver: what the synthesis cache asks of an entry before it trusts it.

The program the synthesis solves (:mod:`uavform.controller.backends.clarabel_sdp`, both
backends) is ``min mu`` over ``x`` subject to ``S_b(x) = -F_b(x) - eps I >= 0`` for every
matrix ``F_b`` of :func:`uavform.controller.backends.clarabel_sdp.cone_bases` (Theorem 1's LMI,
the design constraints' blocks, ``-J``), each affine: ``F_b(x) = F_b0 + sum_k x_k F_bk``. For any
``Z_b >= 0`` with ``e_0 + sum_b <Z_b, F_bk> = r_k`` (``r = 0``: dual feasible) and any feasible
``x'``::

    mu(x') = sum_b <Z_b, S_b(x')> + g(Z) + r^T x'  >=  g(Z) + r^T x',
    g(Z) = sum_b (<Z_b, F_b0> + eps tr Z_b),

so with ``r = 0`` no feasible point has a smaller mu than ``g(Z)``, and a feasible point with
``mu(x) - g(Z) <= delta`` is within ``delta`` of the optimum. An interior-point dual leaves a
small r (1e-8 to 2e-6 measured); the bound is then taken at ``x' = x``, ``g(Z) + r^T x``, and the
gap is ``sum_b <Z_b, S_b(x)>``, the complementarity of the pair. :func:`check_optimality` computes
the residual r, the smallest eigenvalue of every Z_b and the gap, and passes the pair when the
gap is at most :data:`GAP_RTOL` of mu, r is at most :data:`RESIDUAL_TOL` and every Z_b is PSD to
:data:`PSD_RTOL` of its norm.

What it proves, and what not: that mu of the point is the optimum to that tolerance. It does
not pin the gains: Theorem 1's optimum is flat in them (docs/synthesis.md, "Why the solve must
be tight"), so another point within the gap may have other gains. The cache therefore also keeps
its files private (docs/security.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavform.controller.backends.clarabel_sdp import cone_bases, svec_indices, svec_map
from uavform.controller.lmi import Theorem1LMI

__all__ = ["GAP_RTOL", "PSD_RTOL", "RESIDUAL_TOL", "OptimalityCheck", "check_optimality"]

#: Largest accepted duality gap, relative to mu (the synthesis solves to about 1e-6).
GAP_RTOL = 1e-5
#: Largest accepted entry of the dual residual r (the objective's gradient is e_0, norm 1).
RESIDUAL_TOL = 1e-5
#: Smallest accepted eigenvalue of a dual block, relative to its largest.
PSD_RTOL = 1e-8


@dataclass(frozen=True)
class OptimalityCheck:
    """``lower_bound`` g(Z) on the optimal mu, ``gap`` = mu(x) - g(Z), ``residual`` max |r_k|,
    ``min_dual_eigenvalue`` the smallest eigenvalue of a Z_b over its largest (module docstring)."""

    mu: float
    lower_bound: float
    gap: float
    residual: float
    min_dual_eigenvalue: float

    @property
    def failures(self) -> list[str]:
        """What fails, in words (empty: the point is proven optimal to the tolerances)."""
        out = []
        if not self.gap <= GAP_RTOL * max(abs(self.mu), 1.0):
            out.append(f"duality gap {self.gap:.3g} exceeds {GAP_RTOL:g} of mu = {self.mu:.6g} (dual bound "
                       f"{self.lower_bound:.6g})")
        if not self.residual <= RESIDUAL_TOL:
            out.append(f"dual residual {self.residual:.3g} exceeds {RESIDUAL_TOL:g}")
        if not self.min_dual_eigenvalue >= -PSD_RTOL:
            out.append(f"a dual block is not positive semidefinite (eigenvalue ratio {self.min_dual_eigenvalue:.3g})")
        return out

    @property
    def passed(self) -> bool:
        return not self.failures


def check_optimality(lmi: Theorem1LMI, x: np.ndarray, dual: list[np.ndarray], eps: float) -> OptimalityCheck:
    """Weak duality for the point ``x`` (its mu is ``x[0]``) and the dual point ``dual`` (one
    ``svec(Z_b)`` per cone of ``cone_bases(lmi)``, Clarabel's svec order) of the program with
    margin ``eps``. ValueError when ``dual`` does not have the cones' sizes."""
    bases = cone_bases(lmi)
    if len(dual) != len(bases):
        raise ValueError(f"the dual point has {len(dual)} blocks, the program {len(bases)}")
    x = np.asarray(x, dtype=float)
    residual = np.zeros(lmi.n_vars)
    residual[0] = 1.0
    bound, worst = 0.0, math.inf
    for z, (G, m0, size) in zip(dual, bases, strict=True):
        z = np.asarray(z, dtype=float)
        if z.shape != (size * (size + 1) // 2,):
            raise ValueError(f"a dual block has {z.size} entries, its cone {size * (size + 1) // 2}")
        Gs, g0, eye = svec_map(G, m0, size)  # svec(F_b(x)) = g0 + Gs x; <Z, F> = svec(Z) . svec(F)
        residual += Gs.T @ z
        bound += float(z @ g0 + eps * (z @ eye))
        rows, cols, scale = svec_indices(size)
        Z = np.zeros((size, size))
        Z[rows, cols] = z / scale
        Z[cols, rows] = Z[rows, cols]
        eig = np.linalg.eigvalsh(Z)
        worst = min(worst, float(eig[0] / max(abs(eig[-1]), abs(eig[0]), 1e-300)))
    mu = float(x[0])
    # The bound at x' = x: g(Z) + r^T x; exact for r = 0, and for the small r an interior-point
    # dual leaves, the bound on optimal points near x (RESIDUAL_TOL keeps r small).
    bound += float(residual @ x)
    return OptimalityCheck(mu, bound, mu - bound, float(np.abs(residual).max()), worst)
