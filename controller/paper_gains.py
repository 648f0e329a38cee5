"""The formation gains published in the paper (Section 4), for the planar case n = 2, and
their evaluation on a graph.

The paper prints one row per gain, the same for x and y: ``Kr = [-1.4428, -13.0127]``
(Eq. 25) and ``Kc = [-0.5660, -5.1050]`` (Eq. 26), acting on (position, velocity). Written
here as 2 x 4 matrices on the error state ``xi~ = [p~_x, p~_y, v~_x, v~_y]`` of Eq. 2 (m, m/s),
so ``u = Kr xi~`` is an acceleration command in m/s^2: the position entries are in 1/s^2,
the velocity entries in 1/s. ``uavform synthesize --gains paper`` shows
:func:`evaluate_paper_gains`; a scenario flies them with ``synthesis.gains = "paper"``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavform.controller.certificate import GainAnalysis, analyse_gains
from uavform.controller.gain_bound import LmiBound, lmi_bound
from uavform.controller.graph import CommGraph
from uavform.controller.model import DesignWeights

__all__ = ["PAPER_DIMENSION", "PAPER_KC", "PAPER_KR", "PaperGainsEvaluation", "evaluate_paper_gains"]

#: The formation dimension n the published gains are for (planar: x, y).
PAPER_DIMENSION = 2

#: Leader-tracking gain Kr of Eq. 25, 2 x 4 on [p~; v~] (1/s^2, 1/s).
PAPER_KR = np.kron([[-1.4428, -13.0127]], np.eye(PAPER_DIMENSION)) + 0.0  # + 0.0: no negative zeros

#: Consensus gain Kc of Eq. 26, 2 x 4 on [p~; v~] (1/s^2, 1/s).
PAPER_KC = np.kron([[-0.5660, -5.1050]], np.eye(PAPER_DIMENSION)) + 0.0


@dataclass(frozen=True)
class PaperGainsEvaluation:
    """The published gains on one graph: their closed-loop ``analysis`` (stability, spectral
    abscissa, H-infinity norm), the ``bound`` Theorem 1's LMI certifies for them
    (:func:`uavform.controller.gain_bound.lmi_bound`; None: no certified bound) and the
    ``seconds`` it took."""

    analysis: GainAnalysis
    bound: LmiBound | None
    seconds: float

    @property
    def Kr(self) -> np.ndarray:  # noqa: N802
        return PAPER_KR

    @property
    def Kc(self) -> np.ndarray:  # noqa: N802
        return PAPER_KC

    @property
    def stable(self) -> bool:
        """Whether the closed loop of Eq. 6 with these gains is Hurwitz."""
        return self.analysis.stable

    def as_dict(self) -> dict[str, Any]:
        """The JSON form printed by ``uavform synthesize --gains paper --json``: the keys of
        :meth:`uavform.controller.synthesis.SynthesisResult.as_dict`, with mu, gamma and the
        LMI's eigenvalues those of the certified bound (None without one), ``solver``
        ``"paper"``, and ``stable``."""
        a, b = self.analysis, self.bound
        return {
            "Kr": PAPER_KR.tolist(), "Kc": PAPER_KC.tolist(),
            "mu": b.mu if b else None, "gamma": b.gamma if b else None,
            "solver": "paper", "fallback_reason": None,
            "certificate": {"lmi_max_eig": b.lmi_max_eig if b else None, "J_min_eig": b.J_min_eig if b else None,
                            "spectral_abscissa": a.spectral_abscissa, "hinf_norm": a.hinf_norm},
            "stable": a.stable, "seconds": self.seconds,
        }


def evaluate_paper_gains(graph: CommGraph, weights: DesignWeights) -> PaperGainsEvaluation:
    """The published gains' closed loop of Eq. 6 on ``graph`` with ``weights`` (for n =
    :data:`PAPER_DIMENSION`): stability, spectral abscissa, H-infinity norm, and the bound
    gamma that Theorem 1's LMI certifies for them."""
    start = time.perf_counter()
    analysis = analyse_gains(graph, weights, PAPER_KR, PAPER_KC)
    bound = lmi_bound(graph, weights, PAPER_KR, PAPER_KC) if analysis.stable else None
    return PaperGainsEvaluation(analysis, bound, time.perf_counter() - start)
