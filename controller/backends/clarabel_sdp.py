"""Theorem 1 as a conic program for the Clarabel interior-point solver (the fallback backend).

Clarabel solves ``min q^T x  s.t.  A x + s = b,  s in K``. With the LMI's affine form
``M(x) = M0 + sum_k x_k M_k`` (:attr:`Theorem1LMI.affine_basis`) the cones are

* ``svec(-M(x) - e I)`` in the PSD cone of size (2m + n) N (the LMI with margin e; 5nN for Eq. 2),
* ``svec(J - e I)`` in the PSD cone of size m (J > 0; m = 2n, or 3n with integral action),
where ``svec`` stacks the upper triangle column by column with the off-diagonal entries
scaled by sqrt(2), Clarabel's convention for ``PSDTriangleConeT``. A bound ``mu <= mu_max``
is checked on the optimum instead of being a cone of its own: minimising mu, the bound only
decides feasibility, and an interior-point solver reports a violated bound less reliably
(as a numerical error) than it finds the optimum.

The margin ``e = MARGIN_FACTOR * eps`` is larger than the caller's ``eps``: an interior-point
solution satisfies its cones only to the solver's feasibility tolerance (about 1e-6 here), and
the returned point must still have ``M(x) <= -eps I`` when checked independently.
"""

from __future__ import annotations

import logging

import clarabel
import numpy as np
import scipy.sparse as sp

from uavform.controller.backends import BackendError, BackendOutcome, LMIInfeasible
from uavform.controller.lmi import Theorem1LMI

__all__ = ["solve", "svec_indices"]

log = logging.getLogger(__name__)

#: Clarabel's cones carry this many times the requested margin eps (see the module docstring).
MARGIN_FACTOR = 10.0


def svec_indices(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns and scale factors of Clarabel's svec order for an m x m matrix."""
    cols = np.concatenate([np.full(j + 1, j) for j in range(m)])
    rows = np.concatenate([np.arange(j + 1) for j in range(m)])
    scale = np.where(rows == cols, 1.0, np.sqrt(2.0))
    return rows, cols, scale


def _svec_map(G: sp.csc_matrix, m0: np.ndarray, m: int) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray]:
    """``svec(M(x)) = g0 + Gs x`` from ``vec(M(x)) = m0 + G x``; also ``svec(I)``."""
    rows, cols, scale = svec_indices(m)
    idx = cols * m + rows  # column-major position of entry (row, col)
    Gs = (sp.diags(scale) @ G.tocsr()[idx, :]).tocsc()
    return Gs, scale * m0[idx], (rows == cols).astype(float)


def solve(
    lmi: Theorem1LMI,
    *,
    eps: float = 1e-6,
    mu_max: float | None = None,
    rtol: float = 1e-6,
    restriction: sp.csc_matrix | None = None,
) -> BackendOutcome:
    """Minimise mu subject to ``M(x) <= -eps I`` (every block of the LMI: the design
    constraints too), ``J >= eps I`` (and ``mu <= mu_max`` if given).

    ``restriction``: ``T`` with ``x = T z`` and ``z[0] = mu`` (e.g.
    :meth:`Theorem1LMI.fixed_gains_map`): the program is solved over ``z`` instead; the
    outcome's ``x`` is ``T z`` all the same."""
    bases = lmi.block_bases()  # the bounded-real LMI, then the design constraints
    if restriction is None:  # over x itself (the synthesis): G and the unit vectors as they are
        x_of = np.eye(lmi.n_vars)
    else:
        bases = [((G @ restriction).tocsc(), m0, size) for G, m0, size in bases]
        x_of = restriction.toarray().T  # rows: x of each unit z
    nv, n2 = x_of.shape[0], lmi.m  # n2: J is m x m (2n for Eq. 2)
    eps = MARGIN_FACTOR * eps
    # -F_b(x) - eps I = s  <=>  Gs x + s = -g0 - eps svec(I), one PSD cone per block
    rows_lmi, rhs_lmi = [], []
    for G, m0, size in bases:
        Gs, g0, eye = _svec_map(G, m0, size)
        rows_lmi.append(Gs)
        rhs_lmi.append(-g0 - eps * eye)
    A_lmi, b_lmi = sp.vstack(rows_lmi).tocsc(), np.concatenate(rhs_lmi)
    # J - eps I = s  <=>  -svec(J(x)) + s = -eps svec(I)
    J_cols = [lmi.split(x_of[k])[1] for k in range(nv)]
    vec_J = np.column_stack([Jk.ravel(order="F") for Jk in J_cols])
    GJ, _, eyeJ = _svec_map(sp.csc_matrix(vec_J), np.zeros(n2 * n2), n2)
    A_J, b_J = -GJ, -eps * eyeJ
    A = sp.vstack([A_lmi, A_J]).tocsc()
    b = np.concatenate([b_lmi, b_J])
    cones = [*(clarabel.PSDTriangleConeT(size) for _, _, size in bases), clarabel.PSDTriangleConeT(n2)]
    q = np.zeros(nv)
    q[0] = 1.0
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = rtol
    # Clarabel splits the PSD cone along the LMI's chordal sparsity (the graph's blocks). Its
    # default clique-graph merging stalls on formation graphs (minutes and GBs at N = 12);
    # parent-child merging solves N = 50 in under a second.
    settings.chordal_decomposition_merge_method = "parent_child"
    P = sp.csc_matrix((nv, nv))
    solution = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    status = str(solution.status)
    log.debug("clarabel: %s after %d iterations", status, solution.iterations)
    if "Infeasible" in status and "Dual" not in status:
        raise LMIInfeasible(f"Theorem 1's LMI is infeasible: Clarabel reports {status}")
    x = np.asarray(solution.x, dtype=float)
    if restriction is not None:
        x = restriction @ x
    if status not in ("Solved", "AlmostSolved") or not np.all(np.isfinite(x)):
        raise BackendError(f"Clarabel ended with status {status}")
    if mu_max is not None and x[0] > mu_max:
        raise LMIInfeasible(
            f"Theorem 1's LMI is infeasible with gamma <= {np.sqrt(mu_max):g}: the smallest "
            f"achievable gamma is {np.sqrt(x[0]):.6g}"
        )
    return BackendOutcome(x=x, status=status, iterations=int(solution.iterations), accurate=status == "Solved")
