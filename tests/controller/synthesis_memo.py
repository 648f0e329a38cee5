"""A memo of :func:`uavform.controller.synthesis.synthesize` for the tests of one process.

``synthesize`` is deterministic (the same arguments give the same result bit for bit: the
synthesis cache relies on it, tests/controller/test_synthesis_cache.py checks it on real
solves), so a test that needs a design another test of its file already solved can take that
result instead of solving again. The memo is keyed on every argument (pickled: the graph, the
weights' matrices, the solver, gamma bound, eps, constraints, integral and depth weight), so
two calls share a result only when ``synthesize`` was called with the very same arguments; an
exception is not remembered (the next call raises it again, solving again). The results are
read, never changed, by the tests that share them.
"""

from __future__ import annotations

import pickle
from typing import Any

from uavform.controller import synthesis

_MEMO: dict[bytes, Any] = {}
_real_synthesize = synthesis.synthesize


def memo_synthesize(graph, weights=None, **kwargs):
    """``synthesize(graph, weights, **kwargs)``, solved once per process for those arguments."""
    key = pickle.dumps((graph, weights, sorted(kwargs.items())))
    if key not in _MEMO:
        _MEMO[key] = _real_synthesize(graph, weights, **kwargs)
    return _MEMO[key]
