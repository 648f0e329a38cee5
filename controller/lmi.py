"""The bounded-real-lemma LMI of Theorem 1 (Eqs. 7-15), written once with CasADi symbolics.

Unknowns: ``mu`` (scalar), ``J = J^T > 0`` (m x m), ``Yr`` and ``Yc`` (n x m), with m the
state entries per UAV of the weights' error model (:attr:`DesignWeights.model`: m = 2n for
Eq. 2, 3n with integral action; every size below follows from m, n and N). With
``Theta = diag(theta_i)`` and the Laplacian ``L`` (N x N), the LMI is (``He(X) = X + X^T``,
``(x)`` the Kronecker product; ``docs/paper.md`` fixes the paper's typos)::

    [ He(I_N(x)AJ + Theta(x)B Yr + L(x)B Yc)   I_N(x)Bd     (I_N(x)CJ + Theta(x)D Yr + L(x)D Yc)^T ]
    [ *                                         -mu I_Nn     (I_N(x)Dd)^T                           ]  < 0
    [ *                                         *            -I_Nm                                  ]

**Depth weighting** (an extension, ``depth_weight`` rho in (0, 1]; 1 is the paper's theorem):
the Lyapunov matrix ``P = Delta (x) J^-1`` with ``Delta = diag(rho^(d_i - d_max))``, ``d_i`` the
hops from UAV i to the nearest leader-informed UAV (:attr:`CommGraph.depths`). The congruence
with ``Delta^-1 (x) J`` keeps the LMI affine in the same unknowns: with ``S = Delta^-1``
(:attr:`Theorem1LMI.scaling`) every ``I_N``, ``Theta``, ``L`` in front of ``J``, ``Yr``, ``Yc``
above becomes ``S``, ``Theta S``, ``L S``. A common, unweighted P makes every UAV's storage
count alike, which for a deep graph (a chain behind one leader) is very conservative: the
bound of a directed chain of 10 is 15.8 with rho = 1 against 6.3 with rho = 0.8, the true
H-infinity norms of both designs 3.8 (docs/synthesis.md, "Deep graphs").

The rows are then permuted so that the 2m + n rows that belong to UAV i (its m state, n
disturbance and m output rows; 5n for Eq. 2) are contiguous: a symmetric permutation does not change
definiteness, and in this order the matrix has the block sparsity of the undirected graph,
which the solvers exploit.

The matrix is affine in the decision vector ``x = [mu; vech(J); vec(Yr); vec(Yc)]``:
``M(x) = M0 + sum_k x_k M_k``. :class:`Theorem1LMI` holds the symbolic matrix, its numeric
evaluation and that affine basis.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np
import scipy.sparse as sp

from uavform.controller.constraints import DesignConstraints, constraint_blocks
from uavform.controller.graph import CommGraph
from uavform.controller.model import DesignWeights
from uavform.errors import KeyedError

__all__ = ["Theorem1LMI", "Theorem1Point", "check_depth_weight"]


def check_depth_weight(depth_weight: float) -> None:
    """:class:`uavform.errors.KeyedError` (a ValueError, keyed ``depth_weight``) unless
    ``depth_weight`` is a number in (0, 1]."""
    if isinstance(depth_weight, bool) or not isinstance(depth_weight, (int, float, np.floating)) or not (
            0 < depth_weight <= 1):
        raise KeyedError("synthesize", "depth_weight",
                         f"must be a number in (0, 1] (1: the paper's Lyapunov matrix), got {depth_weight!r}")


@dataclass(frozen=True)
class Theorem1Point:
    """A point of Theorem 1's decision variables (mu, J, Yr, Yc) and its gains (Eqs. 12-15)."""

    mu: float
    J: np.ndarray
    Yr: np.ndarray
    Yc: np.ndarray

    @property
    def Kr(self) -> np.ndarray:  # noqa: N802
        """Leader-tracking gain ``Kr = Yr J^-1`` (n x m), Eq. 12."""
        return np.linalg.solve(self.J.T, self.Yr.T).T

    @property
    def Kc(self) -> np.ndarray:  # noqa: N802
        """Consensus gain ``Kc = Yc J^-1`` (n x m), Eq. 13."""
        return np.linalg.solve(self.J.T, self.Yc.T).T

    @property
    def gamma(self) -> float:
        """Guaranteed H-infinity bound ``gamma = sqrt(mu)``, Eq. 15."""
        return float(np.sqrt(self.mu))


def _sym_from_vech(v: ca.SX, size: int) -> ca.SX:
    """Symmetric size x size matrix from its lower triangle, stacked column by column."""
    M = ca.SX.zeros(size, size)
    k = 0
    for j in range(size):
        for i in range(j, size):
            M[i, j] = v[k]
            M[j, i] = v[k]
            k += 1
    return M


def _sparse(M: np.ndarray) -> ca.DM:
    return ca.sparsify(ca.DM(M))


class Theorem1LMI:
    """Theorem 1's LMI for a communication graph and design weights, and the ``constraints``
    on the design (:mod:`uavform.controller.constraints`; None: the paper's problem).

    The error model is the weights' (:attr:`DesignWeights.model`, :attr:`model`), with m state
    entries per UAV. ``size`` = (2m + n) N rows (5nN for Eq. 2); ``n_vars`` = 1 + m(m+1)/2 +
    2nm unknowns (27 for n = 2 and Eq. 2, 46 with integral action), one more (the gain bound's
    ``j``, last) with ``constraints.max_gain``. :attr:`blocks` are every matrix that must be
    ``<= -eps I``: the bounded-real LMI first, then the constraints'. ``depth_weight``: the
    Lyapunov matrix's weighting by depth (module docstring; 1: the paper's ``I_N (x) J^-1``).
    """

    def __init__(self, graph: CommGraph, weights: DesignWeights, constraints: DesignConstraints | None = None,
                 depth_weight: float = 1.0) -> None:
        check_depth_weight(depth_weight)
        self.depth_weight = float(depth_weight)
        self.graph = graph
        self.weights = weights
        self.constraints = constraints if constraints is not None and constraints.active else None
        self.n = n = weights.n
        self.N = N = graph.N
        self.model = model = weights.model
        self.m = m = model.m
        self.A, self.B, self.Bd = model
        self.size = (2 * m + n) * N
        self.n_J = m * (m + 1) // 2
        self.n_Y = n * m
        self.has_j = self.constraints is not None and self.constraints.max_gain is not None
        self.n_vars = 1 + self.n_J + 2 * self.n_Y + int(self.has_j)
        self.x = ca.SX.sym("x", self.n_vars)

    # -- decision vector <-> matrices ------------------------------------------------------
    def split(self, x: ca.SX | np.ndarray) -> tuple:
        """``(mu, J, Yr, Yc)`` from the decision vector (symbolic or numeric)."""
        n, m, nJ, nY = self.n, self.m, self.n_J, self.n_Y
        end = 1 + nJ + 2 * nY  # the gain bound's j, if any, follows
        if isinstance(x, (ca.SX, ca.MX)):
            mu = x[0]
            J = _sym_from_vech(x[1 : 1 + nJ], m)
            Yr = ca.reshape(x[1 + nJ : 1 + nJ + nY], n, m)
            Yc = ca.reshape(x[1 + nJ + nY : end], n, m)
            return mu, J, Yr, Yc
        x = np.asarray(x, dtype=float).ravel()
        J = np.zeros((m, m))
        rows, cols = np.triu_indices(m)  # row-major upper == column-major lower, transposed
        J[cols, rows] = x[1 : 1 + nJ]
        J[rows, cols] = x[1 : 1 + nJ]
        Yr = x[1 + nJ : 1 + nJ + nY].reshape(m, n).T
        Yc = x[1 + nJ + nY : end].reshape(m, n).T
        return float(x[0]), J, Yr, Yc

    def join(self, mu: float, J: np.ndarray, Yr: np.ndarray, Yc: np.ndarray, j: float | None = None) -> np.ndarray:
        """The decision vector of ``(mu, J, Yr, Yc)``; inverse of :meth:`split`. With a gain
        bound, ``j`` is appended (default: :meth:`gain_scalar` of J and Y)."""
        rows, cols = np.triu_indices(self.m)
        x = np.concatenate([[mu], np.asarray(J)[cols, rows], np.asarray(Yr).T.ravel(), np.asarray(Yc).T.ravel()])
        if not self.has_j:
            return x
        return np.append(x, self.gain_scalar(J, Yr, Yc) if j is None else j)

    def gain_scalar(self, J: np.ndarray, Yr: np.ndarray, Yc: np.ndarray) -> float:
        """The gain bound's ``j`` that best satisfies ``J >= j I`` and ``||[Yr; Yc]|| <= k j``:
        midway between ``||Y|| / k`` and the smallest eigenvalue of J (a point of the bound when
        the first is below the second)."""
        low = float(np.linalg.norm(np.vstack([Yr, Yc]), 2)) / self.constraints.max_gain
        high = float(np.linalg.eigvalsh(0.5 * (np.asarray(J) + np.asarray(J).T))[0])
        return 0.5 * (low + high)

    def fixed_gains_map(self, Kr: np.ndarray, Kc: np.ndarray) -> sp.csc_matrix:
        """``T`` with ``x = T z`` for the gains held at ``Kr``, ``Kc`` (n x m): ``z = [mu;
        vech(J)]`` and ``Yr = Kr J``, ``Yc = Kc J`` (Eqs. 12-13 read backwards). Over ``z`` the
        LMI is the bounded-real lemma of the closed loop with these gains and the Lyapunov
        matrix ``I_N (x) J^-1``; its smallest ``mu`` is the bound it certifies for them."""
        if self.constraints is not None:
            raise ValueError("fixed gains take the bounded-real LMI alone (no design constraints)")
        Kr, Kc = np.asarray(Kr, dtype=float), np.asarray(Kc, dtype=float)
        n_z = 1 + self.n_J
        columns = []
        for k in range(n_z):
            z = np.zeros(self.n_vars)
            z[k] = 1.0  # z's entries are x's first 1 + n_J: mu, then vech(J)
            mu, J, _, _ = self.split(z)
            columns.append(self.join(mu, J, Kr @ J, Kc @ J))
        return sp.csc_matrix(np.column_stack(columns))

    def point(self, x: np.ndarray) -> Theorem1Point:
        """The decision vector as a :class:`Theorem1Point`."""
        return Theorem1Point(*self.split(x))

    # -- the matrix ----------------------------------------------------------------------
    @cached_property
    def permutation(self) -> np.ndarray:
        """Row order grouping each UAV's 2m + n rows (state m, disturbance n, output m)."""
        n, m, N = self.n, self.m, self.N
        order = []
        for i in range(N):
            order += list(range(m * i, m * (i + 1)))  # state rows
            order += list(range(m * N + n * i, m * N + n * (i + 1)))  # disturbance rows
            order += list(range((m + n) * N + m * i, (m + n) * N + m * (i + 1)))  # output
        return np.array(order)

    def matrix_in_paper_order(self, x: ca.SX) -> ca.SX:
        """The LMI matrix of Theorem 1 in the paper's block order (Eqs. 10-11 as corrected in docs/paper.md)."""
        mu, J, Yr, Yc = self.split(x)
        A, B, Bd = self.A, self.B, self.Bd
        C, D, Dd = self.weights.C, self.weights.D, self.weights.Dd
        N, n, m = self.N, self.n, self.m
        IN = _sparse(np.eye(N))
        X = self._times_X(A, B, J, Yr, Yc)
        Z = self._times_X(C, D, J, Yr, Yc)  # output row
        IBd = ca.kron(IN, _sparse(Bd))
        IDd = ca.kron(IN, _sparse(Dd))
        top = ca.horzcat(X + X.T, IBd, Z.T)
        mid = ca.horzcat(IBd.T, -mu * ca.SX.eye(N * n), IDd.T)
        bot = ca.horzcat(Z, IDd, -ca.SX.eye(N * m))
        return ca.vertcat(top, mid, bot)

    @cached_property
    def scaling(self) -> np.ndarray:
        """``S = Delta^-1`` (N entries in (0, 1]): ``rho^(d_max - d_i)``; all ones for rho = 1."""
        d = self.graph.depths
        return self.depth_weight ** (d.max() - d).astype(float)

    def _times_X(self, F: np.ndarray, G: np.ndarray, J: ca.SX, Yr: ca.SX, Yc: ca.SX) -> ca.SX:
        """``(I_N (x) F + Theta (x) G Kr + L (x) G Kc) (S (x) J)`` written in ``J``, ``Yr``,
        ``Yc``: ``S (x) F J + Theta S (x) G Yr + L S (x) G Yc`` (``S = I_N`` for rho = 1, the
        paper's expression as it is). With ``(F, G) = (A, B)`` the closed loop times X, with
        ``(C, D)`` the output row."""
        if self.depth_weight == 1.0:
            S, Theta, L = np.eye(self.N), self.graph.Theta, self.graph.L
        else:
            S = np.diag(self.scaling)
            Theta, L = self.graph.Theta @ S, self.graph.L @ S
        return ca.kron(_sparse(S), F @ J) + ca.kron(_sparse(Theta), G @ Yr) + ca.kron(_sparse(L), G @ Yc)

    @cached_property
    def symbolic(self) -> ca.SX:
        """``M(x)`` (size x size, symbolic in :attr:`x`), rows grouped by UAV."""
        M = self.matrix_in_paper_order(self.x)
        p = self.permutation.tolist()
        return M[p, p]

    @cached_property
    def function(self) -> ca.Function:
        """CasADi function ``x -> M(x)``."""
        return ca.Function("theorem1_lmi", [self.x], [self.symbolic], ["x"], ["M"])

    @cached_property
    def blocks(self) -> list[tuple[str, ca.SX]]:
        """Every matrix that must be ``<= -eps I``, by name: ``"theorem1"`` (:attr:`symbolic`),
        then the constraints' (:func:`uavform.controller.constraints.constraint_blocks`)."""
        out = [("theorem1", self.symbolic)]
        if self.constraints is None:
            return out
        _, J, Yr, Yc = self.split(self.x)
        N = self.N
        W = self._times_X(self.A, self.B, J, Yr, Yc)
        X = ca.kron(_sparse(np.diag(self.scaling)), J)
        j = self.x[-1] if self.has_j else None
        return out + constraint_blocks(W, X, J, ca.vertcat(Yr, Yc), j, N, self.constraints)

    @cached_property
    def block_functions(self) -> list[ca.Function]:
        """CasADi functions ``x -> F_b(x)``, one per :attr:`blocks`."""
        return [ca.Function(f"lmi_{name}", [self.x], [F]) for name, F in self.blocks]

    def max_eigenvalues(self, x: np.ndarray) -> dict[str, float]:
        """The largest eigenvalue of each of :attr:`blocks` at ``x``, by name (all must be < 0)."""
        x = np.asarray(x, dtype=float)
        out = {}
        for (name, _), f in zip(self.blocks, self.block_functions):
            F = np.asarray(f(x).full())
            out[name] = float(np.linalg.eigvalsh(0.5 * (F + F.T))[-1])
        return out

    def block_bases(self) -> list[tuple[sp.csc_matrix, np.ndarray, int]]:
        """``(G, m0, size)`` per block with ``vec(F_b(x)) = m0 + G x`` (column-major, exact)."""
        return list(self._block_bases)

    @cached_property
    def _block_bases(self) -> tuple[tuple[sp.csc_matrix, np.ndarray, int], ...]:
        # Cached: the solve, its dual point and the cache's optimality check each ask for them,
        # and every constraint block's basis is a CasADi Jacobian of a (4nN)^2 matrix.
        out = []
        for name, F in self.blocks:
            G, m0 = self.affine_basis if name == "theorem1" else self._affine(F, f"affine_{name}")
            out.append((G, m0, F.shape[0]))
        return tuple(out)

    def evaluate(self, x: np.ndarray) -> np.ndarray:
        """``M(x)`` as a dense numpy array (rows grouped by UAV)."""
        return np.asarray(self.function(np.asarray(x, dtype=float)).full())

    @cached_property
    def affine_basis(self) -> tuple[sp.csc_matrix, np.ndarray]:
        """``(G, m0)`` with ``vec(M(x)) = m0 + G x`` (column-major vec, exact: M is affine)."""
        return self._affine(self.symbolic, "lmi_affine")

    def _affine(self, F: ca.SX, name: str) -> tuple[sp.csc_matrix, np.ndarray]:
        """``(G, f0)`` with ``vec(F(x)) = f0 + G x`` for a matrix ``F`` affine in :attr:`x`."""
        v = ca.vec(ca.densify(F))
        jac = ca.Function(name, [self.x], [ca.jacobian(v, self.x), v])
        G, m0 = jac(np.zeros(self.n_vars))
        G = sp.csc_matrix(G.sparse()) if hasattr(G, "sparse") else sp.csc_matrix(G.full())
        return G, np.asarray(m0.full()).ravel()
