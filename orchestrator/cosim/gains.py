"""The gains a scenario flies with: the one place that chooses the paper's published gains or
Theorem 1's synthesized ones (through the synthesis cache), and applies ``synthesis.gain_scale``.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from uavform.controller.graph import CommGraph
from uavform.controller.paper_gains import PAPER_KC, PAPER_KR
from uavform.controller.synthesis_cache import cached_synthesize
from uavform.orchestrator.runs.metadata import plain_data
from uavform.orchestrator.scenario import Scenario

#: Gains as :func:`design_gains` gives them: ``(Kr, Kc, info)``, before ``gain_scale``.
DesignedGains = tuple[np.ndarray, np.ndarray, dict[str, Any]]


def design_gains(scenario: Scenario) -> DesignedGains:
    """``(Kr, Kc, info)`` as designed for ``scenario``: synthesized on its graph and weights
    (or the paper's), before ``synthesis.gain_scale``, through the synthesis cache
    (:mod:`uavform.controller.synthesis_cache`). Depends on :func:`synthesis_key` only."""
    if scenario.synthesis.gains == "paper":
        return PAPER_KR, PAPER_KC, {"source": "paper, Eqs. 25-26"}
    result = cached_synthesize(scenario.graph, scenario.design_weights(), solver=scenario.synthesis.solver,
                               max_gamma=scenario.synthesis.max_gamma)
    return result.Kr, result.Kc, {"source": "synthesized", "mu": result.mu, "gamma": result.gamma,
                                  "backend": result.solver, "fallback_reason": result.fallback_reason,
                                  "certificate": result.certificate.as_dict()}


def synthesis_key(scenario: Scenario) -> str:
    """Everything :func:`design_gains` reads, as one string: the graph, the ``[synthesis]``
    table but ``gain_scale``, and the formation's dimension. Equal keys, equal gains."""
    spec = {k: v for k, v in plain_data(scenario.synthesis).items() if k != "gain_scale"}
    return json.dumps({"graph": plain_data(scenario.graph), "synthesis": spec,
                       "dimension": scenario.formation.dimension}, sort_keys=True)


def flight_gains(scenario: Scenario, graph: CommGraph | None = None,
                 designed: DesignedGains | None = None) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """``(Kr, Kc, info)`` the UAVs fly with: ``designed`` (default :func:`design_gains`),
    times ``gain_scale``. ``graph`` is the scenario's (kept for callers that pass it)."""
    Kr, Kc, info = design_gains(scenario) if designed is None else designed
    scale = scenario.synthesis.gain_scale
    return scale * np.asarray(Kr), scale * np.asarray(Kc), {**info, "gain_scale": scale}

