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
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp

from uavform.controller.backends import BackendError, BackendOutcome, LMIInfeasible
from uavform.controller.lmi import Theorem1LMI

__all__ = ["cone_bases", "dual_point", "solve", "svec_indices", "svec_map"]

log = logging.getLogger(__name__)

#: Clarabel's cones carry this many times the requested margin eps (see the module docstring).
MARGIN_FACTOR = 10.0

#: Clarabel's tolerances (gap and feasibility) for a synthesis, and the tighter ones of a second
#: solve when the first one's point does not satisfy the strict LMIs (``F_b(x) < 0``: the margin
#: is not always enough). Measured on the ring of 6 with the default disk: at depth weights 0.71
#: and 0.59 the point of 1e-6 left the LMI's largest eigenvalue at +5.7e-6 and +9.7e-6, the one of
#: 1e-8 at -1.0e-5 after 3-4 more iterations (about 0.9 s each; before, the failed certificate
#: sent the synthesis to casadi for 4-7 s). Not 1e-8 always: on formation10 at 0.71 it ends
#: "AlmostSolved", where 1e-6 solves it.
RTOL = 1e-6
TIGHT_RTOL = 1e-8


def svec_indices(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns and scale factors of Clarabel's svec order for an m x m matrix."""
    cols = np.concatenate([np.full(j + 1, j) for j in range(m)])
    rows = np.concatenate([np.arange(j + 1) for j in range(m)])
    scale = np.where(rows == cols, 1.0, np.sqrt(2.0))
    return rows, cols, scale


def svec_map(G: sp.csc_matrix, m0: np.ndarray, m: int) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray]:
    """``svec(M(x)) = g0 + Gs x`` from ``vec(M(x)) = m0 + G x``; also ``svec(I)``."""
    rows, cols, scale = svec_indices(m)
    idx = cols * m + rows  # column-major position of entry (row, col)
    Gs = (sp.diags(scale) @ G.tocsr()[idx, :]).tocsc()
    return Gs, scale * m0[idx], (rows == cols).astype(float)


def cone_bases(lmi: Theorem1LMI) -> list[tuple[sp.csc_matrix, np.ndarray, int]]:
    """``(G, m0, size)`` with ``vec(F(x)) = m0 + G x`` for every matrix that must be ``<= -eps
    I``: the LMI's :attr:`Theorem1LMI.blocks`, then ``F = -J`` (``J >= eps I``); the cones of
    the program in this order (the dual point of :func:`dual_point` too)."""
    J_cols = [lmi.split(np.eye(lmi.n_vars)[k])[1] for k in range(lmi.n_vars)]
    vec_J = np.column_stack([Jk.ravel(order="F") for Jk in J_cols])
    return [*lmi.block_bases(), (-sp.csc_matrix(vec_J), np.zeros(lmi.m * lmi.m), lmi.m)]


def _program(lmi: Theorem1LMI, eps: float, restriction: sp.csc_matrix | None) -> tuple:
    """``(P, q, A, b, cones)`` of ``min mu`` with every cone of :func:`cone_bases` at margin eps:
    ``-F_b(x) - eps I = s_b`` in a PSD cone, i.e. ``Gs x + s = -g0 - eps svec(I)``."""
    bases = cone_bases(lmi)
    if restriction is not None:
        bases = [((G @ restriction).tocsc(), m0, size) for G, m0, size in bases]
    nv = bases[0][0].shape[1]
    rows, rhs = [], []
    for G, m0, size in bases:
        Gs, g0, eye = svec_map(G, m0, size)
        rows.append(Gs)
        rhs.append(-g0 - eps * eye)
    A, b = sp.vstack(rows).tocsc(), np.concatenate(rhs)
    cones = [clarabel.PSDTriangleConeT(size) for _, _, size in bases]
    q = np.zeros(nv)
    q[0] = 1.0
    return sp.csc_matrix((nv, nv)), q, A, b, cones


def _settings(rtol: float) -> clarabel.DefaultSettings:
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = rtol
    # Clarabel splits the PSD cone along the LMI's chordal sparsity (the graph's blocks). Its
    # default clique-graph merging stalls on formation graphs (minutes and GBs at N = 12);
    # parent-child merging solves N = 50 in under a second.
    settings.chordal_decomposition_merge_method = "parent_child"
    return settings


def _dual_blocks(lmi: Theorem1LMI, z: Any) -> tuple[np.ndarray, ...]:
    """Clarabel's dual vector split into one ``svec(Z_b)`` per cone of :func:`cone_bases`."""
    sizes = [size * (size + 1) // 2 for *_, size in cone_bases(lmi)]
    return tuple(np.split(np.asarray(z, dtype=float), np.cumsum(sizes)[:-1]))


def _strict(lmi: Theorem1LMI, x: np.ndarray) -> bool:
    """Whether ``x`` satisfies every cone's matrix strictly, ``F_b(x) < 0`` (the LMI blocks and
    ``-J``), whatever the margin: what the certificate will ask of the LMI and of J."""
    for G, m0, size in cone_bases(lmi):
        F = (m0 + G @ x).reshape(size, size, order="F")
        if not np.linalg.eigvalsh(0.5 * (F + F.T))[-1] < 0:
            return False
    return True


def dual_point(lmi: Theorem1LMI, *, eps: float = 1e-6, rtol: float = TIGHT_RTOL) -> list[np.ndarray] | None:
    """Clarabel's dual point of the synthesis program: one ``svec(Z_b)`` per cone of
    :func:`cone_bases` (``Z_b >= 0``, ``e_0 + sum_b Gs_b^T svec(Z_b) = 0``), for a proof of
    optimality checked elsewhere (:mod:`uavform.controller.optimality`); None when Clarabel does
    not solve the program. Solved with the caller's margin ``eps`` (the dual's bound is then
    one for the program the synthesis solves) and tight tolerances."""
    P, q, A, b, cones = _program(lmi, eps, None)
    solution = clarabel.DefaultSolver(P, q, A, b, cones, _settings(rtol)).solve()
    if str(solution.status) not in ("Solved", "AlmostSolved"):
        log.info("clarabel: no dual point (%s)", solution.status)
        return None
    return list(_dual_blocks(lmi, solution.z))


def solve(
    lmi: Theorem1LMI,
    *,
    eps: float = 1e-6,
    mu_max: float | None = None,
    rtol: float | None = None,
    restriction: sp.csc_matrix | None = None,
) -> BackendOutcome:
    """Minimise mu subject to ``M(x) <= -eps I`` (every block of the LMI: the design
    constraints too), ``J >= eps I`` (and ``mu <= mu_max`` if given).

    ``rtol``: Clarabel's tolerances; None: :data:`RTOL`, solved again with :data:`TIGHT_RTOL`
    when that point does not satisfy the LMIs strictly. ``restriction``: ``T`` with
    ``x = T z`` and ``z[0] = mu`` (e.g. :meth:`Theorem1LMI.fixed_gains_map`): the program is
    solved over ``z`` instead; the outcome's ``x`` is ``T z`` all the same (and it has no dual
    point)."""
    P, q, A, b, cones = _program(lmi, MARGIN_FACTOR * eps, restriction)
    solution = clarabel.DefaultSolver(P, q, A, b, cones, _settings(RTOL if rtol is None else rtol)).solve()
    if (rtol is None and str(solution.status) == "Solved"
            and not _strict(lmi, _full(np.asarray(solution.x, dtype=float), restriction))):
        log.info("clarabel: the point of tolerance %g is not strictly feasible; solving with %g", RTOL, TIGHT_RTOL)
        solution = clarabel.DefaultSolver(P, q, A, b, cones, _settings(TIGHT_RTOL)).solve()
    status = str(solution.status)
    log.debug("clarabel: %s after %d iterations", status, solution.iterations)
    if "Infeasible" in status and "Dual" not in status:
        raise LMIInfeasible(f"Theorem 1's LMI is infeasible: Clarabel reports {status}")
    x = _full(np.asarray(solution.x, dtype=float), restriction)
    if status not in ("Solved", "AlmostSolved") or not np.all(np.isfinite(x)):
        raise BackendError(f"Clarabel ended with status {status}")
    if mu_max is not None and x[0] > mu_max:
        raise LMIInfeasible(
            f"Theorem 1's LMI is infeasible with gamma <= {np.sqrt(mu_max):g}: the smallest "
            f"achievable gamma is {np.sqrt(x[0]):.6g}"
        )
    dual = None if restriction is not None else _dual_blocks(lmi, solution.z)
    return BackendOutcome(x=x, status=status, iterations=int(solution.iterations), accurate=status == "Solved",
                          dual=dual)


def _full(x: np.ndarray, restriction: sp.csc_matrix | None) -> np.ndarray:
    """The decision vector ``x = T z`` of a restricted program's solution ``z`` (``x`` itself
    without a restriction)."""
    return x if restriction is None else restriction @ x
