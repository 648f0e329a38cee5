"""Numerical backends that solve Theorem 1's LMI (see :mod:`uavform.controller.synthesis`).

Each backend exposes ``solve(lmi, *, eps, mu_max, rtol) -> BackendOutcome`` and raises
:class:`BackendError` (or its subclass :class:`LMIInfeasible`) when it cannot deliver a point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["BackendError", "BackendOutcome", "LMIInfeasible"]


class BackendError(RuntimeError):
    """The backend failed to produce a point (one-line reason)."""


class LMIInfeasible(BackendError):
    """The backend proved the LMI infeasible (within its accuracy)."""


@dataclass(frozen=True)
class BackendOutcome:
    """A backend's answer: the decision vector ``x = [mu; vech(J); vec(Yr); vec(Yc)]``.

    ``accurate`` is False when the solver stopped short of its tolerance; ``status`` is the
    solver's own word for how it ended, ``iterations`` its iteration count. ``dual``: the
    solver's dual point when it has one (Clarabel: one ``svec(Z_b)`` per cone of
    :func:`uavform.controller.backends.clarabel_sdp.cone_bases`, for the program with its margin),
    kept so that the synthesis cache need not solve again for it.
    """

    x: np.ndarray
    status: str
    iterations: int
    accurate: bool
    dual: tuple[np.ndarray, ...] | None = field(default=None, repr=False, compare=False)
