"""The evaluation of the paper's published gains (Eqs. 25-26) on a graph, as ``uavform
synthesize --gains paper`` prints it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uavform.controller.certificate import analyse_gains
from uavform.controller.graph import CommGraph, Edge
from uavform.controller.paper_gains import (
    PAPER_DIMENSION,
    PAPER_KC,
    PAPER_KR,
    PaperGainsEvaluation,
    evaluate_paper_gains,
)

#: The keys of SynthesisResult.as_dict() (``uavform synthesize --json``), and ``stable``.
KEYS = ["Kr", "Kc", "mu", "gamma", "solver", "fallback_reason", "certificate", "stable", "seconds"]


def test_the_gains_are_planar() -> None:
    assert PAPER_KR.shape == PAPER_KC.shape == (PAPER_DIMENSION, 2 * PAPER_DIMENSION) == (2, 4)


def test_the_evaluation_on_the_paper_graph(paper_graph, default_weights) -> None:
    evaluation = evaluate_paper_gains(paper_graph, default_weights)
    assert evaluation.analysis == analyse_gains(paper_graph, default_weights, PAPER_KR, PAPER_KC)
    assert evaluation.stable and evaluation.seconds >= 0
    assert evaluation.analysis.spectral_abscissa == pytest.approx(-0.1114, abs=5e-4)
    assert np.array_equal(evaluation.Kr, PAPER_KR) and np.array_equal(evaluation.Kc, PAPER_KC)


def test_as_dict_is_the_json_of_synthesize(paper_graph, default_weights) -> None:
    evaluation = evaluate_paper_gains(paper_graph, default_weights)
    d = json.loads(json.dumps(evaluation.as_dict()))
    assert list(d) == KEYS
    assert d["Kr"][0] == [-1.4428, 0.0, -13.0127, 0.0] and d["Kc"][1] == [0.0, -0.566, 0.0, -5.105]
    b, a = evaluation.bound, evaluation.analysis
    assert (d["mu"], d["gamma"], d["solver"], d["fallback_reason"]) == (b.mu, b.gamma, "paper", None)
    assert d["certificate"] == {"lmi_max_eig": b.lmi_max_eig, "J_min_eig": b.J_min_eig,
                                "spectral_abscissa": a.spectral_abscissa, "hinf_norm": a.hinf_norm}
    assert a.hinf_norm <= d["gamma"]
    assert d["stable"] is True and d["seconds"] == evaluation.seconds


def test_an_unstable_loop_has_no_norm(default_weights) -> None:
    """The published gains negated on a two-UAV chain: an unstable loop, no H-infinity norm."""
    graph = CommGraph(2, [Edge(2, 1)], [1, 0])
    flipped = PaperGainsEvaluation(analyse_gains(graph, default_weights, -PAPER_KR, -PAPER_KC), None, 0.0)
    assert not flipped.stable and flipped.as_dict()["certificate"]["hinf_norm"] is None
    assert flipped.as_dict()["gamma"] is None and flipped.as_dict()["certificate"]["lmi_max_eig"] is None
    assert flipped.as_dict()["stable"] is False
