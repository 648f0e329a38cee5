"""Error model of one UAV's outer loop (Eq. 2) and the H-infinity design weights.

Each UAV's formation error ``xi~_i = [p~_i; v~_i]`` (m, m/s, in the world frame of the
formation plane) follows the double integrator

    d/dt xi~_i = A xi~_i + B u_i + Bd Omega_i,     z_i = C xi~_i + D u_i + Dd Omega_i,

with ``A = [[0, I], [0, 0]]`` (2n x 2n), ``B = Bd = [[0], [I]]`` (2n x n; the paper prints a
2n x 2n block by mistake, see ``docs/paper.md``): the command ``u_i`` and the
disturbance ``Omega_i`` both enter as accelerations (m/s^2).

``C`` (2n x 2n), ``D`` (2n x n) and ``Dd`` (2n x n) are the designer's weights of the
performance output ``z_i``. The paper does not publish its own; :meth:`DesignWeights.default`
documents ours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DesignWeights", "error_model"]


def error_model(n: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, Bd)`` of Eq. 2 for an n-dimensional formation (n = 2: planar x, y)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"formation dimension n must be a positive integer, got {n!r}")
    I, O = np.eye(n), np.zeros((n, n))
    A = np.block([[O, I], [O, O]])
    B = np.vstack([O, I])
    return A, B, B.copy()


@dataclass(frozen=True)
class DesignWeights:
    """Weights of the performance output ``z = C xi~ + D u + Dd Omega`` (Eq. 2).

    ``C``: 2n x 2n, ``D``: 2n x n, ``Dd``: 2n x n.
    """

    C: np.ndarray
    D: np.ndarray
    Dd: np.ndarray

    def __post_init__(self) -> None:
        C, D, Dd = (np.array(m, dtype=float, ndmin=2) for m in (self.C, self.D, self.Dd))
        if C.ndim != 2 or C.shape[0] != C.shape[1] or C.shape[0] % 2:
            raise ValueError(f"C must be a 2n x 2n matrix, got shape {C.shape}")
        two_n = C.shape[0]
        for name, M in (("D", D), ("Dd", Dd)):
            if M.shape != (two_n, two_n // 2):
                raise ValueError(
                    f"{name} must be a {two_n} x {two_n // 2} matrix (2n x n with n = {two_n // 2}), "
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
        return self.C.shape[0] // 2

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
