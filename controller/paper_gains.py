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
    abscissa, H-infinity norm) and the ``seconds`` it took."""

    analysis: GainAnalysis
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
        :meth:`uavform.controller.synthesis.SynthesisResult.as_dict` (None where a synthesis
        would have a value: mu, gamma, the LMI's eigenvalues), ``solver`` ``"paper"``, and
        ``stable``."""
        a = self.analysis
        return {
            "Kr": PAPER_KR.tolist(), "Kc": PAPER_KC.tolist(), "mu": None, "gamma": None,
            "solver": "paper", "fallback_reason": None,
            "certificate": {"lmi_max_eig": None, "J_min_eig": None,
                            "spectral_abscissa": a.spectral_abscissa, "hinf_norm": a.hinf_norm},
            "stable": a.stable, "seconds": self.seconds,
        }


def evaluate_paper_gains(graph: CommGraph, weights: DesignWeights) -> PaperGainsEvaluation:
    """The published gains' closed loop of Eq. 6 on ``graph`` with ``weights`` (for n =
    :data:`PAPER_DIMENSION`): stability, spectral abscissa and H-infinity norm."""
    start = time.perf_counter()
    analysis = analyse_gains(graph, weights, PAPER_KR, PAPER_KC)
    return PaperGainsEvaluation(analysis, time.perf_counter() - start)
