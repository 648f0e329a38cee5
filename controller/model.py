"""Error model of one UAV's outer loop (Eq. 2) and the H-infinity design weights.

Each UAV's formation error ``xi~_i = [p~_i; v~_i]`` (m, m/s, in the world frame of the
formation plane) follows the double integrator

    d/dt xi~_i = A xi~_i + B u_i + Bd Omega_i,     z_i = C xi~_i + D u_i + Dd Omega_i,

with ``A = [[0, I], [0, 0]]`` (2n x 2n), ``B = Bd = [[0], [I]]`` (2n x n; the paper prints a
2n x 2n block by mistake, see ``docs/paper.md``): the command ``u_i`` and the
disturbance ``Omega_i`` both enter as accelerations (m/s^2).

With integral action (beyond the paper, docs/synthesis.md "Integral action") the state is
augmented with the integral of the position error, ``xi~_i = [q~_i; p~_i; v~_i]`` (m.s, m,
m/s), ``d/dt q~_i = p~_i``: ``A = [[0, I, 0], [0, 0, I], [0, 0, 0]]`` (3n x 3n), ``B = Bd =
[0; 0; I]`` (:func:`integral_error_model`). :class:`ErrorModel` holds either, with its state
layout; everything downstream (Theorem 1, the closed loop, the certificate, the constraints)
takes its sizes from it: ``m`` = 2n or 3n state entries per UAV.

``C`` (m x m), ``D`` (m x n) and ``Dd`` (m x n) are the designer's weights of the
performance output ``z_i``, for the model :attr:`DesignWeights.model` (``integral`` or
not). The paper does not publish its own; :meth:`DesignWeights.default` documents ours,
:meth:`DesignWeights.default_integral` the integral model's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DEFAULT_INTEGRAL_WEIGHT", "DesignWeights", "ErrorModel", "error_model", "integral_error_model"]

#: The default weight ``c_q`` of the integral state in ``z`` (1/s: ``c_q q~`` is in metres),
#: :meth:`DesignWeights.default_integral`; the evidence is in docs/synthesis.md, "Integral action".
DEFAULT_INTEGRAL_WEIGHT = 0.3


def error_model(n: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, Bd)`` of Eq. 2 for an n-dimensional formation (n = 2: planar x, y)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"formation dimension n must be a positive integer, got {n!r}")
    I, O = np.eye(n), np.zeros((n, n))
    A = np.block([[O, I], [O, O]])
    B = np.vstack([O, I])
    return A, B, B.copy()


def _check_dimension(n: int) -> None:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"formation dimension n must be a positive integer, got {n!r}")


@dataclass(frozen=True, eq=False)
class ErrorModel:
    """One UAV's error model ``d/dt xi~ = A xi~ + B u + Bd Omega`` and its state layout.

    ``A`` (m x m), ``B`` and ``Bd`` (m x n); ``layout``: the name of each block of n entries
    of the state, in order (``("p", "v")`` for Eq. 2, ``("q", "p", "v")`` with integral action,
    q the integral of the position error). Unpacks as ``A, B, Bd = model``.
    """

    A: np.ndarray
    B: np.ndarray
    Bd: np.ndarray
    layout: tuple[str, ...]

    @property
    def n(self) -> int:
        """Formation dimension n (axes)."""
        return self.B.shape[1]

    @property
    def m(self) -> int:
        """State entries per UAV: 2n, or 3n with integral action."""
        return self.A.shape[0]

    @property
    def integral(self) -> bool:
        """Whether the state holds the integral of the position error (first block)."""
        return self.layout[0] == "q"

    @property
    def name(self) -> str:
        """``"double_integrator"`` (Eq. 2) or ``"integral"``."""
        return "integral" if self.integral else "double_integrator"

    def block(self, name: str) -> slice:
        """The columns of the state block ``name`` ("q", "p" or "v") in a state or gain row."""
        k = self.layout.index(name)
        return slice(k * self.n, (k + 1) * self.n)

    def __iter__(self):
        return iter((self.A, self.B, self.Bd))

    @classmethod
    def double_integrator(cls, n: int = 2) -> ErrorModel:
        """Eq. 2: :func:`error_model`'s matrices, state ``[p~; v~]``."""
        A, B, Bd = error_model(n)
        return cls(A, B, Bd, ("p", "v"))


def integral_error_model(n: int = 2) -> ErrorModel:
    """The error model with integral action, state ``[q~; p~; v~]`` with ``d/dt q~ = p~``:
    ``A = [[0, I, 0], [0, 0, I], [0, 0, 0]]`` (3n x 3n), ``B = Bd = [0; 0; I]`` (3n x n)."""
    _check_dimension(n)
    I, O = np.eye(n), np.zeros((n, n))
    A = np.block([[O, I, O], [O, O, I], [O, O, O]])
    B = np.vstack([O, O, I])
    return ErrorModel(A, B, B.copy(), ("q", "p", "v"))


@dataclass(frozen=True)
class DesignWeights:
    """Weights of the performance output ``z = C xi~ + D u + Dd Omega`` (Eq. 2).

    ``C``: 2n x 2n, ``D``: 2n x n, ``Dd``: 2n x n for the double integrator of Eq. 2; with
    ``integral`` (the error model with integral action, state ``[q~; p~; v~]``) ``C``: 3n x 3n,
    ``D`` and ``Dd``: 3n x n. :attr:`model` is the error model they are for.
    """

    C: np.ndarray
    D: np.ndarray
    Dd: np.ndarray
    integral: bool = False
    """Whether the weights are for the integral model (state ``[q~; p~; v~]``, m = 3n)."""

    def __post_init__(self) -> None:
        C, D, Dd = (np.array(m, dtype=float, ndmin=2) for m in (self.C, self.D, self.Dd))
        if not isinstance(self.integral, bool):
            raise TypeError(f"integral must be True or False, got {self.integral!r}")
        blocks, form = (3, "3n") if self.integral else (2, "2n")
        if C.ndim != 2 or C.shape[0] != C.shape[1] or C.shape[0] % blocks:
            raise ValueError(f"C must be a {form} x {form} matrix{' (integral action)' if self.integral else ''}, "
                             f"got shape {C.shape}")
        m = C.shape[0]
        n = m // blocks
        for name, M in (("D", D), ("Dd", Dd)):
            if M.shape != (m, n):
                raise ValueError(
                    f"{name} must be a {m} x {n} matrix ({form} x n with n = {n}), "
                    f"got {M.shape[0]} x {M.shape[1]}"
                )
        for name, M in (("C", C), ("D", D), ("Dd", Dd)):
            if not np.all(np.isfinite(M)):
                raise ValueError(f"{name} has non-finite entries")
            M.setflags(write=False)
            object.__setattr__(self, name, M)

    @property
    def n(self) -> int:
        """Formation dimension n."""
        return self.D.shape[1]

    @property
    def m(self) -> int:
        """State entries per UAV the weights are for: 2n, or 3n with integral action."""
        return self.C.shape[0]

    @property
    def model(self) -> ErrorModel:
        """The error model the weights are for: :func:`integral_error_model` or Eq. 2."""
        return integral_error_model(self.n) if self.integral else ErrorModel.double_integrator(self.n)

    def with_integral(self, c_q: float = DEFAULT_INTEGRAL_WEIGHT) -> DesignWeights:
        """These (double-integrator) weights for the integral model: ``z`` gains a first block
        ``c_q q~`` (n rows), the others unchanged: ``C = diag(c_q I, C)``, ``D = [0; D]``,
        ``Dd = [0; Dd]``. ``c_q`` (1/s) finite and > 0. Weights already for the integral model
        are returned as they are."""
        if self.integral:
            return self
        if not (np.isfinite(c_q) and c_q > 0):
            raise ValueError(f"the integral weight c_q must be finite and > 0, got {c_q!r}")
        n, m = self.n, self.m
        C = np.zeros((m + n, m + n))
        C[:n, :n] = c_q * np.eye(n)
        C[n:, n:] = self.C
        zeros = np.zeros((n, n))
        return DesignWeights(C=C, D=np.vstack([zeros, self.D]), Dd=np.vstack([zeros, self.Dd]), integral=True)

    @classmethod
    def default(cls, n: int = 2) -> DesignWeights:
        """The documented default weights (see docs/synthesis.md).

        ``C = diag(I_n, 1.75 I_n)`` and ``D = [I_n; 1.5 I_n]``, so per axis
        ``z_i = [p~_i + u_i; 1.75 v~_i + 1.5 u_i]``: position error, velocity error and the
        acceleration command are penalised together; ``Dd = 0`` (no direct feedthrough of the
        disturbance). The paper does not publish its weights; among simple diagonal weights
        these reproduce its published gains (Eqs. 25-26) most closely, every entry within
        2.1 % on the paper's graph.
        """
        I, O = np.eye(n), np.zeros((n, n))
        return cls(
            C=np.block([[I, O], [O, 1.75 * I]]),
            D=np.vstack([I, 1.5 * I]),
            Dd=np.zeros((2 * n, n)),
        )

    @classmethod
    def default_integral(cls, n: int = 2, c_q: float = DEFAULT_INTEGRAL_WEIGHT) -> DesignWeights:
        """The default weights of the integral model: :meth:`default` with the integral weight
        ``c_q`` (default :data:`DEFAULT_INTEGRAL_WEIGHT`): ``C = diag(c_q I, I, 1.75 I)``, ``D =
        [0; I; 1.5 I]``, ``Dd = 0``, so per axis ``z_i = [c_q q~_i; p~_i + u_i; 1.75 v~_i + 1.5
        u_i]``. The evidence for ``c_q`` is in docs/synthesis.md ("Integral action")."""
        return cls.default(n).with_integral(c_q)
