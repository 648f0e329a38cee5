"""The gains a scenario flies with: the one place that chooses the paper's published gains or
Theorem 1's synthesized ones (through the synthesis cache), and applies ``synthesis.gain_scale``.
``uavform run`` and ``sweep`` fly :func:`design_gains`; ``uavform synthesize`` shows
:func:`judged_gains`, the same choice with what it takes to judge the gains.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from uavform.caches import LastResult
from uavform.controller.paper_gains import (
    PAPER_DIMENSION,
    PAPER_KC,
    PAPER_KR,
    PaperGainsEvaluation,
    evaluate_paper_gains,
)
from uavform.controller.synthesis import SynthesisResult
from uavform.controller.synthesis_cache import cached_synthesize
from uavform.orchestrator.runs.metadata import plain_data
from uavform.orchestrator.scenario import Scenario, ScenarioError

__all__ = ["DesignedGains", "design_gains", "flight_gains", "judged_gains", "synthesis_key", "synthesized_gains"]

#: Gains as :func:`design_gains` gives them: ``(Kr, Kc, info)``, before ``gain_scale``.
DesignedGains = tuple[np.ndarray, np.ndarray, dict[str, Any]]


def _paper_chosen(scenario: Scenario, gains: str | None = None) -> bool:
    """Whether the paper's published gains are chosen: ``gains`` (``"paper"``, or None for the
    scenario's ``synthesis.gains``). ScenarioError when they do not fit the formation."""
    if (gains or scenario.synthesis.gains) != "paper":
        return False
    if (n := scenario.formation.dimension) != PAPER_DIMENSION:
        raise ScenarioError(f"the paper's gains are for a planar formation (n = {PAPER_DIMENSION}); "
                            f"this scenario has formation.dimension = {n}")
    if scenario.controller.integral:
        raise ScenarioError("the paper's gains have no integral action; controller.integral = true needs "
                            "synthesis.gains = \"synthesize\"")
    return True


def synthesized_gains(scenario: Scenario, solver: str | None = None) -> SynthesisResult:
    """Theorem 1's certified gains on the scenario's graph and weights, through the synthesis
    cache (:mod:`uavform.controller.synthesis_cache`, keyed by the solver too); ``solver``
    default: the scenario's ``synthesis.solver``."""
    spec = scenario.synthesis
    return cached_synthesize(scenario.graph, scenario.design_weights(), solver=solver or spec.solver,
                             max_gamma=spec.max_gamma, constraints=spec.constraints(),
                             integral=scenario.controller.integral, depth_weight=spec.depth_weight)


def design_gains(scenario: Scenario) -> DesignedGains:
    """``(Kr, Kc, info)`` as designed for ``scenario``: synthesized on its graph and weights
    (or the paper's), before ``synthesis.gain_scale``, through the synthesis cache
    (:mod:`uavform.controller.synthesis_cache`). Depends on :func:`synthesis_key` only."""
    if _paper_chosen(scenario):
        return PAPER_KR, PAPER_KC, {"source": "paper, Eqs. 25-26"}
    result = synthesized_gains(scenario)
    return result.Kr, result.Kc, {"source": "synthesized", "mu": result.mu, "gamma": result.gamma,
                                  "backend": result.solver, "fallback_reason": result.fallback_reason,
                                  "constrained": result.constrained, "depth_weight": result.depth_weight,
                                  "certificate": result.certificate.as_dict()}


def judged_gains(scenario: Scenario, *, gains: str | None = None,
                 solver: str | None = None) -> SynthesisResult | PaperGainsEvaluation:
    """The gains :func:`design_gains` chooses (``gains="paper"``: the paper's whatever the
    scenario says), with their judgement: the paper's evaluated on the scenario's graph, or
    the certified synthesis (``solver`` default: the scenario's)."""
    if _paper_chosen(scenario, gains):
        return evaluate_paper_gains(scenario.graph, scenario.design_weights())
    return synthesized_gains(scenario, solver)


def synthesis_key(scenario: Scenario) -> str:
    """Everything :func:`design_gains` reads, as one string: the graph, the ``[synthesis]``
    table but ``gain_scale``, and the formation's dimension. Equal keys, equal gains."""

    def key() -> str:
        spec = {k: v for k, v in plain_data(scenario.synthesis).items() if k != "gain_scale"}
        return json.dumps({"graph": plain_data(scenario.graph), "synthesis": spec,
                           "dimension": scenario.formation.dimension}, sort_keys=True)

    return _LAST_SYNTHESIS_KEY.get((scenario.graph, scenario.synthesis, scenario.formation.dimension), key)


#: :func:`synthesis_key`'s last key, by what it reads.
_LAST_SYNTHESIS_KEY: LastResult[str] = LastResult()


def flight_gains(scenario: Scenario, designed: DesignedGains | None = None) -> DesignedGains:
    """``(Kr, Kc, info)`` the UAVs fly with: ``designed`` (default :func:`design_gains`),
    times ``gain_scale``."""
    Kr, Kc, info = design_gains(scenario) if designed is None else designed
    scale = scenario.synthesis.gain_scale
    return scale * np.asarray(Kr), scale * np.asarray(Kc), {**info, "gain_scale": scale}
