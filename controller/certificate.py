"""Solver-independent certificates of a Theorem 1 result, and the analysis of given gains.

A synthesized point ``(mu, J, Yr, Yc)`` is trusted only when all of these hold, each computed
here with plain numpy/scipy, not by the solver that produced the point:

* ``J_min_eig > 0``: the Lyapunov matrix ``P = J^-1`` is positive definite (Eq. 9);
* ``lmi_max_eig < 0``: the LMI matrix at the returned point is negative definite (Eq. 10-11);
* ``spectral_abscissa < 0``: the closed loop of Eq. 6 is Hurwitz;
* ``hinf_norm <= gamma``: the true H-infinity norm of Eq. 6 from Omega to z, computed by the
  Hamiltonian bisection of :mod:`uavform.controller.hinf`, is within the bound ``gamma = sqrt(mu)``
  that the LMI guarantees (Eq. 15).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from uavform.controller.closed_loop import closed_loop
from uavform.controller.constraints import DesignConstraints, pole_figures
from uavform.controller.graph import CommGraph
from uavform.controller.hinf import hinf_norm, spectral_abscissa
from uavform.controller.lmi import Theorem1LMI, Theorem1Point
from uavform.controller.model import DesignWeights

__all__ = ["Certificate", "GainAnalysis", "analyse_gains", "certify"]

#: Relative slack allowed between the computed H-infinity norm and gamma (rounding only).
HINF_RTOL = 1e-6


@dataclass(frozen=True)
class GainAnalysis:
    """Stability and H-infinity norm of the closed loop of Eq. 6 for given gains.

    ``spectral_abscissa`` in 1/s (max real part of the closed-loop eigenvalues);
    ``slowest_time_constant`` = -1/spectral_abscissa in s (inf if unstable);
    ``hinf_norm`` from Omega to z (None if unstable); ``peak_frequency`` in rad/s.
    """

    stable: bool
    spectral_abscissa: float
    slowest_time_constant: float
    hinf_norm: float | None
    peak_frequency: float | None

    def as_dict(self) -> dict:
        """Plain-JSON form."""
        return asdict(self)


def analyse_gains(graph: CommGraph, weights: DesignWeights, Kr: np.ndarray, Kc: np.ndarray) -> GainAnalysis:
    """Stability, spectral abscissa and H-infinity norm of Eq. 6 for gains ``Kr``, ``Kc``."""
    loop = closed_loop(graph, weights, Kr, Kc)
    alpha = spectral_abscissa(loop.A)
    if alpha >= 0:
        return GainAnalysis(False, alpha, float("inf"), None, None)
    h = hinf_norm(loop.A, loop.B, loop.C, loop.D)
    return GainAnalysis(True, alpha, -1.0 / alpha, h.norm, h.peak_frequency)


@dataclass(frozen=True)
class Certificate:
    """Independent checks of a Theorem 1 point (see the module docstring); with design
    constraints, the closed loop's pole figures (:func:`uavform.controller.constraints.pole_figures`:
    spectral abscissa, largest |lambda|, smallest damping ratio, gain norm) checked against them."""

    lmi_max_eig: float
    J_min_eig: float
    spectral_abscissa: float
    hinf_norm: float | None
    gamma: float
    max_frequency: float = float("nan")
    min_damping: float = float("nan")
    gain_norm: float = float("nan")
    constraints: DesignConstraints | None = None

    @property
    def failures(self) -> list[str]:
        """The checks that fail, in words (empty when the certificate passes)."""
        out = []
        if self.constraints is not None:
            out += self.constraints.failures(self.figures())
        if not self.J_min_eig > 0:
            out.append(f"J is not positive definite (smallest eigenvalue {self.J_min_eig:.3g})")
        if not self.lmi_max_eig < 0:
            out.append(f"the LMI is not negative definite (largest eigenvalue {self.lmi_max_eig:.3g})")
        if not self.spectral_abscissa < 0:
            out.append(f"the closed loop is not Hurwitz (spectral abscissa {self.spectral_abscissa:.3g})")
        elif self.hinf_norm is None or not self.hinf_norm <= self.gamma * (1 + HINF_RTOL):
            out.append(f"the H-infinity norm {self.hinf_norm} exceeds gamma = {self.gamma:.6g}")
        return out

    @property
    def passed(self) -> bool:
        """True when every check holds."""
        return not self.failures

    def figures(self) -> dict[str, float]:
        """The closed loop's pole figures (:func:`uavform.controller.constraints.pole_figures`'s keys)."""
        return {"spectral_abscissa": self.spectral_abscissa, "max_frequency": self.max_frequency,
                "min_damping": self.min_damping, "gain_norm": self.gain_norm}

    def as_dict(self) -> dict:
        """The four figures of the certificate, plain JSON."""
        out = {
            "lmi_max_eig": self.lmi_max_eig,
            "J_min_eig": self.J_min_eig,
            "spectral_abscissa": self.spectral_abscissa,
            "hinf_norm": self.hinf_norm,
        }
        if self.constraints is not None:
            out.update(max_frequency=self.max_frequency, min_damping=self.min_damping, gain_norm=self.gain_norm,
                       constraints=self.constraints.as_dict())
        return out


def certify(lmi: Theorem1LMI, point: Theorem1Point) -> Certificate:
    """Check ``point`` against Theorem 1 on ``lmi``'s graph and weights, and against its design
    constraints if it has any, independently of any solver: the constraints are checked on the
    closed loop's eigenvalues and the gains themselves, not on the constraint LMIs."""
    M = lmi.evaluate(lmi.join(point.mu, point.J, point.Yr, point.Yc))  # the bounded-real LMI (no j in it)
    lmi_max = float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1])
    J_min = float(np.linalg.eigvalsh(0.5 * (point.J + point.J.T))[0])
    gains = analyse_gains(lmi.graph, lmi.weights, point.Kr, point.Kc)
    if lmi.constraints is None:
        return Certificate(lmi_max, J_min, gains.spectral_abscissa, gains.hinf_norm, point.gamma)
    figures = pole_figures(closed_loop(lmi.graph, lmi.weights, point.Kr, point.Kc).A, point.Kr, point.Kc)
    return Certificate(lmi_max, J_min, gains.spectral_abscissa, gains.hinf_norm, point.gamma,
                       figures["max_frequency"], figures["min_damping"], figures["gain_norm"], lmi.constraints)
