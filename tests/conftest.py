"""Shared fixtures: the paper's communication graph (Section 4) and default design weights."""

from __future__ import annotations

import pytest

from controller.graph import CommGraph, Edge
from controller.model import DesignWeights


@pytest.fixture(scope="session")
def paper_graph() -> CommGraph:
    """Six UAVs, edges 1<-2, 2<-1, 3<-1, 4<-1, 5<-2, 6<-2, theta = diag(1, 1, 0, 0, 0, 0)."""
    edges = [Edge(1, 2), Edge(2, 1), Edge(3, 1), Edge(4, 1), Edge(5, 2), Edge(6, 2)]
    return CommGraph(6, edges, [1, 1, 0, 0, 0, 0])


@pytest.fixture(scope="session")
def default_weights() -> DesignWeights:
    """The documented default weights for n = 2."""
    return DesignWeights.default(2)
