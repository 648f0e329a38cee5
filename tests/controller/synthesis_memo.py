"""A memo of :func:`uavform.controller.synthesis.synthesize` for the tests of one process.

``synthesize`` is deterministic (the same arguments give the same result bit for bit: the
synthesis cache relies on it, tests/controller/test_synthesis_cache.py checks it on real
solves), so a test that needs a design another test of its file already solved can take that
result instead of solving again. The key holds every argument, defaults filled in, by value:
the graph's and the constraints' fields, the weights' matrices (``weights=None`` and the
``integral`` flag resolved as ``synthesize`` resolves them first, ``synthesis_weights``), the
solver, the gamma bound, eps and the depth weight; two calls share a result only when
``synthesize`` would solve the very same problem. An exception is not remembered (the next call
raises it again, solving again), nor is a call whose weights do not resolve. The results are
read, never changed, by the tests that share them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
from pathlib import Path
from typing import Any

import numpy as np

from uavform.controller import synthesis
from uavform.controller.backends import clarabel_sdp
from uavform.controller.graph import CommGraph

from tests.session_cache import computed_once

_MEMO: dict[str, Any] = {}
_real_synthesize = synthesis.synthesize
_SIGNATURE = inspect.signature(_real_synthesize)


def _value(obj: Any) -> Any:
    """``obj`` as plain data: a graph by its size, theta and edges, a dataclass by its fields (not
    its cached properties), an array by dtype, shape and bytes; its repr is the key."""
    if isinstance(obj, CommGraph):  # not a dataclass: what defines it (not its cached properties)
        return ("CommGraph", obj.n_uavs, _value(obj.theta), _value(obj.edges))
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return (type(obj).__qualname__, tuple((f.name, _value(getattr(obj, f.name))) for f in dataclasses.fields(obj)))
    if isinstance(obj, np.ndarray):
        return ("ndarray", obj.dtype.str, obj.shape, obj.tobytes())
    if isinstance(obj, (list, tuple)):
        return (type(obj).__name__, tuple(_value(v) for v in obj))
    return obj


def _key(args: tuple, kwargs: dict) -> str | None:
    """The memo's key of ``synthesize(*args, **kwargs)`` (None: weights that do not resolve)."""
    bound = _SIGNATURE.bind(*args, **kwargs)
    bound.apply_defaults()
    call = dict(bound.arguments)
    try:
        call["weights"] = synthesis.synthesis_weights(call["weights"], call.pop("integral"))
    except ValueError:
        return None
    # repr, not pickle: pickle's bytes depend on which equal objects are the same object (its
    # back-references) and on cached properties, so equal calls could miss; repr is exact for
    # floats and bytes
    return repr(sorted((name, _value(v)) for name, v in call.items()))


def memo_synthesize(*args: Any, **kwargs: Any) -> Any:
    """``synthesize(*args, **kwargs)``, solved once per process for that problem."""
    key = _key(args, kwargs)
    if key is None:
        return _real_synthesize(*args, **kwargs)
    if key not in _MEMO:
        _MEMO[key] = _real_synthesize(*args, **kwargs)
    return _MEMO[key]


def shared_synthesize(root: Path, *args: Any, **kwargs: Any) -> Any:
    """``synthesize(*args, **kwargs)``, solved once per test session for that problem: the first
    process (pytest-xdist worker) to need it solves it under a lock and pickles the result into
    ``root`` (the directory every worker's basetemp is in, tests/controller/conftest.py), the
    others read it (a pickle keeps every float's bits). An exception is not stored."""
    key = _key(args, kwargs)
    if key is None:
        return _real_synthesize(*args, **kwargs)
    if key not in _MEMO:
        _MEMO[key] = computed_once(root / "synthesis_memo", hashlib.sha256(key.encode()).hexdigest(),
                                   lambda: _real_synthesize(*args, **kwargs))
    return _MEMO[key]


_DUAL_MEMO: dict[str, Any] = {}
_real_dual_point = clarabel_sdp.dual_point


def memo_dual_point(lmi: Any, *, eps: float = 1e-6, rtol: float = clarabel_sdp.TIGHT_RTOL) -> Any:
    """:func:`uavform.controller.backends.clarabel_sdp.dual_point` (Clarabel's dual point of the
    synthesis program; deterministic like ``synthesize``), solved once per process for that
    program: keyed on what defines it (the LMI's graph, weights, active constraints and depth
    weight, by value) and the margin and tolerance. The blocks are read, never changed."""
    key = repr([_value(v) for v in (lmi.graph, lmi.weights, lmi.constraints, lmi.depth_weight, eps, rtol)])
    if key not in _DUAL_MEMO:
        _DUAL_MEMO[key] = _real_dual_point(lmi, eps=eps, rtol=rtol)
    return _DUAL_MEMO[key]
