"""A cache on disk of certified syntheses: the same problem is solved once.

:func:`cached_synthesize` returns what :func:`uavform.controller.synthesis.synthesize` returns
for the same arguments, bit for bit: a miss solves and stores the decision vector ``x =
[mu; vech(J); vec(Yr); vec(Yc)]``, a hit rebuilds the point from that vector exactly as a solve
does (:meth:`Theorem1LMI.point`), so the gains, and every flight with them, are the same.

The file is ``<cache dir>/<sha256>.json``, the sha256 of everything the synthesis reads
(:func:`synthesis_cache_key`: the graph, the weights and so the dimension, the error model (with
integral action or not), the solver choice,
``max_gamma``, ``eps``, the design constraints, the versions of uavform and of the numerical packages, the format).
The cache directory is ``$XDG_CACHE_HOME/uavform/synthesis`` (or
``~/.cache/uavform/synthesis``); removing it clears the cache. Files are written atomically
(temporary file, then ``os.replace``).

A file is never trusted: one larger than :data:`MAX_FILE_BYTES`, not JSON, of another key,
with a vector of the wrong length or non-finite entries, or whose point fails the independent
certificate (:func:`uavform.controller.certificate.certify`, re-run on every hit) is logged
and the problem solved again (and the file replaced).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from uavform import __version__
from uavform.atomic_files import write_atomically
from uavform.caches import cache_root
from uavform.controller.certificate import certify
from uavform.controller.constraints import DesignConstraints
from uavform.controller.graph import CommGraph
from uavform.controller.lmi import Theorem1LMI
from uavform.controller.model import DesignWeights
from uavform.controller.solvers import DEFAULT_SOLVER, SOLVERS
from uavform.controller.synthesis import (
    DEFAULT_EPS,
    SynthesisResult,
    check_max_gamma,
    check_solver,
    synthesis_weights,
    synthesize,
)

__all__ = ["MAX_FILE_BYTES", "cached_synthesize", "default_cache_dir", "synthesis_cache_key"]

log = logging.getLogger(__name__)

#: Bump when the file layout or what a hit returns changes: older files are then not read.
FORMAT = 2
#: A cache file larger than this (bytes) is not read.
MAX_FILE_BYTES = 64 * 1024
#: Packages whose versions can change a solve's last bits: part of the key.
_NUMERICAL_PACKAGES = ("numpy", "scipy", "casadi", "clarabel")
#: Longest ``status`` / ``fallback_reason`` string accepted from a file.
_MAX_TEXT = 2000


class _Invalid(ValueError):
    """A cache file that cannot be used (one-line reason)."""


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/uavform/synthesis``, or ``~/.cache/uavform/synthesis`` if XDG_CACHE_HOME is unset."""
    return cache_root() / "synthesis"


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def synthesis_cache_key(graph: CommGraph, weights: DesignWeights, *, solver: str, max_gamma: float | None,
                        eps: float, constraints: DesignConstraints | None = None) -> dict[str, Any]:
    """Everything a synthesis reads, as plain JSON (floats exact): equal keys, equal results.

    The error model is named (``"model": "integral"``) when it is not Eq. 2's, whose keys are
    as they were before integral action existed (so their entries stay valid); the weights'
    shapes tell the models apart as well."""
    key = {
        "format": FORMAT,
        "graph": {"n_uavs": graph.n_uavs, "theta": [float(t) for t in graph.theta],
                  "edges": [[int(e.receiver), int(e.sender), float(e.weight)] for e in graph.edges]},
        "weights": {"C": weights.C.tolist(), "D": weights.D.tolist(), "Dd": weights.Dd.tolist()},
        "solver": solver,
        "max_gamma": None if max_gamma is None else float(max_gamma),
        "eps": float(eps),
        "constraints": None if constraints is None or not constraints.active else constraints.as_dict(),
        "versions": {"uavform": __version__, **{p: _version(p) for p in _NUMERICAL_PACKAGES}},
    }
    if weights.model.integral:
        key["model"] = weights.model.name
    return key


def _digest(key: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


def _reject_constant(name: str) -> float:
    raise _Invalid(f"non-finite number {name}")


def _text(value: Any, name: str, optional: bool = False) -> str | None:
    if value is None and optional:
        return None
    if not isinstance(value, str) or len(value) > _MAX_TEXT:
        raise _Invalid(f"{name} is not a string of at most {_MAX_TEXT} characters")
    return value


def _read(path: Path, key: dict[str, Any], lmi: Theorem1LMI, mu_max: float | None) -> SynthesisResult:
    """The result stored in ``path`` for ``key``, certified again; :class:`_Invalid` otherwise."""
    started = time.perf_counter()
    with open(path, "rb") as f:
        raw = f.read(MAX_FILE_BYTES + 1)
    if len(raw) > MAX_FILE_BYTES:
        raise _Invalid(f"larger than {MAX_FILE_BYTES} bytes")
    try:
        data = json.loads(raw, parse_constant=_reject_constant)
    except (ValueError, UnicodeDecodeError) as exc:
        raise _Invalid(f"not JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("key") != key:
        raise _Invalid("not the entry of this problem (its key differs)")
    x = data.get("x")
    if (not isinstance(x, list) or len(x) != lmi.n_vars
            or not all(isinstance(v, float) and math.isfinite(v) for v in x)):
        raise _Invalid(f"x is not a list of {lmi.n_vars} finite floats")
    solver = data.get("solver")
    if solver not in SOLVERS[1:]:
        raise _Invalid(f"solver {solver!r} is not one of {', '.join(SOLVERS[1:])}")
    iterations = data.get("iterations")
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 0:
        raise _Invalid(f"iterations {iterations!r} is not an integer >= 0")
    status = _text(data.get("status"), "status")
    fallback_reason = _text(data.get("fallback_reason"), "fallback_reason", optional=True)
    point = lmi.point(np.array(x, dtype=float))
    if mu_max is not None and not point.mu <= mu_max:
        raise _Invalid(f"mu = {point.mu!r} exceeds max_gamma^2 = {mu_max!r}")
    certificate = certify(lmi, point)
    if not certificate.passed:
        raise _Invalid(f"certificate fails: {'; '.join(certificate.failures)}")
    constrained = data.get("constrained")
    if not isinstance(constrained, bool):
        raise _Invalid(f"constrained {constrained!r} is not a boolean")
    return SynthesisResult(point, certificate, solver, status, iterations, fallback_reason,
                           time.perf_counter() - started, constrained)


def _write(path: Path, key: dict[str, Any], lmi: Theorem1LMI, result: SynthesisResult) -> None:
    """Store ``result`` for ``key`` atomically; a failure to write is logged, not raised."""
    p = result.point
    entry = {"key": key, "x": lmi.join(p.mu, p.J, p.Yr, p.Yc).tolist(), "solver": result.solver,
             "status": result.status, "iterations": int(result.iterations),
             "fallback_reason": result.fallback_reason, "constrained": result.constrained}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(entry, allow_nan=False)
        write_atomically(path, lambda tmp: tmp.write_text(text))
    except (OSError, ValueError) as exc:
        log.warning("synthesis cache: cannot write %s (%s)", path, exc)
    else:
        log.debug("synthesis cache: wrote %s", path)


def cached_synthesize(graph: CommGraph, weights: DesignWeights | None = None, *, solver: str = DEFAULT_SOLVER,
                      max_gamma: float | None = None, eps: float = DEFAULT_EPS,
                      constraints: DesignConstraints | None = None, cache_dir: Path | None = None,
                      integral: bool | None = None) -> SynthesisResult:
    """:func:`uavform.controller.synthesis.synthesize` (same arguments, same result bit for bit),
    through the cache in ``cache_dir`` (default :func:`default_cache_dir`). ``seconds`` is the
    time of this call (a hit: reading and certifying). Raises what ``synthesize`` raises."""
    check_solver(solver)  # before anything is hashed or read
    check_max_gamma(max_gamma)
    weights = synthesis_weights(weights, integral)
    key = synthesis_cache_key(graph, weights, solver=solver, max_gamma=max_gamma, eps=eps, constraints=constraints)
    path = (cache_dir if cache_dir is not None else default_cache_dir()) / f"{_digest(key)}.json"
    lmi = Theorem1LMI(graph, weights, constraints)
    mu_max = None if max_gamma is None else float(max_gamma) ** 2
    try:
        result = _read(path, key, lmi, mu_max)
    except FileNotFoundError:
        log.info("synthesis cache miss: %s", path.name)
    except (OSError, _Invalid) as exc:
        log.warning("synthesis cache: ignoring %s (%s); solving again", path, exc)
    else:
        log.info("synthesis cache hit: %s, mu = %.6g", path.name, result.mu)
        return result
    result = synthesize(graph, weights, solver=solver, max_gamma=max_gamma, eps=eps, constraints=constraints)
    _write(path, key, lmi, result)
    return result
