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

A file is never trusted. It is used only when it proves that its point is this problem's
optimum: with the point ``x`` it stores a dual point ``Z`` (Clarabel's, solved on a miss for
the program the winning backend solved, its margin ``dual_margin``), and a hit checks, without
any solver, that x passes the independent certificate
(:func:`uavform.controller.certificate.certify`) and that the pair has a duality gap of at most
1e-5 of mu (:mod:`uavform.controller.optimality`). A file that is not a regular file of this
user, is writable by others, larger than :data:`MAX_FILE_BYTES`, not JSON, of another key, with
a vector of the wrong length or non-finite entries, or fails either check is logged and the
problem solved again (and the file replaced). A solve whose dual point does not prove it
optimal is not stored. The directory is created 0700 (and made so when it is not), the files
0600. docs/security.md says what this proves and what it does not (the gains on the optimum's
flat face).
"""

from __future__ import annotations

import errno
import hashlib
import json
import logging
import math
import os
import stat
import time
from collections.abc import Callable, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from uavform import __version__
from uavform.atomic_files import write_atomically
from uavform.caches import cache_root
from uavform.controller.backends.clarabel_sdp import MARGIN_FACTOR, cone_bases, dual_point
from uavform.controller.certificate import certify
from uavform.controller.constraints import DesignConstraints
from uavform.controller.graph import CommGraph
from uavform.controller.lmi import Theorem1LMI, check_depth_weight
from uavform.controller.model import DesignWeights
from uavform.controller.optimality import OptimalityCheck, check_optimality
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

#: Bump when the file layout or what a hit returns changes: older files are then not read
#: (4: the automatic depth weight's search over ranges, the constrained problem solved first;
#: 5: Clarabel solves again with tighter tolerances when its point is not strictly feasible).
FORMAT = 5
#: A cache file larger than this (bytes) is not read (the dual point of N = 50 takes about 3 MB, of N = 100 about 16 MB).
MAX_FILE_BYTES = 32 * 1024 * 1024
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
                        eps: float, constraints: DesignConstraints | None = None,
                        depth_weight: float | None = None) -> dict[str, Any]:
    """Everything a synthesis reads, as plain JSON (floats exact): equal keys, equal results.

    The error model is named (``"model": "integral"``) when it is not Eq. 2's, whose keys are
    as they were before integral action existed (so their entries stay valid); the weights'
    shapes tell the models apart as well."""
    key = {
        "format": FORMAT,
        "graph": {"n_uavs": graph.n_uavs, "theta": [float(t) for t in graph.theta],
                  # in (receiver, sender) order: the synthesis reads the graph's matrices (W, L,
                  # Theta), not the order its edges were listed in (the bundled ring6 and its
                  # graph.topology = "bidirectional-ring" shorthand solve to the same bits)
                  "edges": sorted([int(e.receiver), int(e.sender), float(e.weight)] for e in graph.edges)},
        "weights": {"C": weights.C.tolist(), "D": weights.D.tolist(), "Dd": weights.Dd.tolist()},
        "solver": solver,
        "max_gamma": None if max_gamma is None else float(max_gamma),
        "eps": float(eps),
        "constraints": None if constraints is None or not constraints.active else constraints.as_dict(),
        "versions": {"uavform": __version__, **{p: _version(p) for p in _NUMERICAL_PACKAGES}},
    }
    if weights.model.integral:
        key["model"] = weights.model.name
    if depth_weight is not None:  # asked for; absent: the automatic choice (as before it existed)
        key["depth_weight"] = float(depth_weight)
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


def _floats(value: Any, size: int, name: str) -> np.ndarray:
    if (not isinstance(value, list) or len(value) != size
            or not all(isinstance(v, float) and math.isfinite(v) for v in value)):
        raise _Invalid(f"{name} is not a list of {size} finite floats")
    return np.array(value, dtype=float)


def _open_private(path: Path) -> int:
    """A descriptor of ``path`` for reading, refused unless it is a regular file (no symlink,
    no FIFO) of this user that nobody else can write."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    st = os.fstat(fd)
    problem = ("not a regular file" if not stat.S_ISREG(st.st_mode) else
               "owned by another user" if st.st_uid != os.getuid() else
               "writable by others" if st.st_mode & 0o022 else None)
    if problem:
        os.close(fd)
        raise _Invalid(problem)
    return fd


def _read(path: Path, key: dict[str, Any], problem: Callable[[float], Theorem1LMI],
          mu_max: float | None) -> SynthesisResult:
    """The result stored in ``path`` for ``key``, certified again on ``problem(depth_weight)``
    (the entry's weight: 1 when absent, the requested one when the key names it) and proven
    optimal by its dual point; :class:`_Invalid` otherwise."""
    started = time.perf_counter()
    try:
        fd = _open_private(path)
    except OSError as exc:
        if exc.errno == errno.ENOENT:
            raise FileNotFoundError(path) from None
        raise _Invalid(f"cannot be opened ({exc.strerror})") from None
    with os.fdopen(fd, "rb") as f:
        raw = f.read(MAX_FILE_BYTES + 1)
    if len(raw) > MAX_FILE_BYTES:
        raise _Invalid(f"larger than {MAX_FILE_BYTES} bytes")
    try:
        data = json.loads(raw, parse_constant=_reject_constant)
    except (ValueError, UnicodeDecodeError) as exc:
        raise _Invalid(f"not JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("key") != key:
        raise _Invalid("not the entry of this problem (its key differs)")
    depth_weight = data.get("depth_weight", 1.0)
    if isinstance(depth_weight, bool) or not isinstance(depth_weight, float) or not 0 < depth_weight <= 1:
        raise _Invalid(f"depth_weight {depth_weight!r} is not a number in (0, 1]")
    if "depth_weight" in key and depth_weight != key["depth_weight"]:
        raise _Invalid(f"depth_weight {depth_weight!r} is not the requested {key['depth_weight']!r}")
    lmi = problem(depth_weight)
    x = _floats(data.get("x"), lmi.n_vars, "x")
    solver = data.get("solver")
    if solver not in SOLVERS[1:]:
        raise _Invalid(f"solver {solver!r} is not one of {', '.join(SOLVERS[1:])}")
    iterations = data.get("iterations")
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 0:
        raise _Invalid(f"iterations {iterations!r} is not an integer >= 0")
    status = _text(data.get("status"), "status")
    fallback_reason = _text(data.get("fallback_reason"), "fallback_reason", optional=True)
    point = lmi.point(x)
    if mu_max is not None and not point.mu <= mu_max:
        raise _Invalid(f"mu = {point.mu!r} exceeds max_gamma^2 = {mu_max!r}")
    certificate = certify(lmi, point)
    if not certificate.passed:
        raise _Invalid(f"certificate fails: {'; '.join(certificate.failures)}")
    margin = data.get("dual_margin")
    eps = key["eps"]
    if margin not in (eps, MARGIN_FACTOR * eps) or not isinstance(margin, float):
        raise _Invalid(f"dual_margin {margin!r} is neither eps nor {MARGIN_FACTOR:g} eps")
    dual = data.get("dual")
    sizes = [size * (size + 1) // 2 for *_, size in cone_bases(lmi)]
    if not isinstance(dual, list) or len(dual) != len(sizes):
        raise _Invalid(f"dual is not a list of {len(sizes)} blocks")
    optimality = check_optimality(lmi, x, [_floats(z, n, "a dual block") for z, n in zip(dual, sizes)], margin)
    if not optimality.passed:
        raise _Invalid(f"not proven optimal: {'; '.join(optimality.failures)}")
    constrained = data.get("constrained")
    if not isinstance(constrained, bool):
        raise _Invalid(f"constrained {constrained!r} is not a boolean")
    return SynthesisResult(point, certificate, solver, status, iterations, fallback_reason,
                           time.perf_counter() - started, constrained, depth_weight)


def _private_directory(folder: Path) -> None:
    """Create ``folder`` 0700 (its parents as usual), or make an existing one of this user
    0700; OSError when it is not a directory of this user."""
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    st = os.lstat(folder)
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
        raise OSError(errno.EPERM, f"{folder} is not a directory of this user")
    if stat.S_IMODE(st.st_mode) != 0o700:
        os.chmod(folder, 0o700)


def _write(path: Path, key: dict[str, Any], lmi: Theorem1LMI, result: SynthesisResult, eps: float) -> None:
    """Store ``result`` for ``key`` atomically, with the dual point that proves it optimal (not
    stored when none does); a failure to write is logged, not raised."""
    p = result.point
    x = lmi.join(p.mu, p.J, p.Yr, p.Yc)
    margin = MARGIN_FACTOR * eps if result.solver == "clarabel" else eps  # the program the backend solved
    # Clarabel's own dual point when it proves this point optimal (it is a dual of this very
    # program unless the point came from another: the unconstrained one, or a fixed-gain solve);
    # otherwise Clarabel solves for one (a casadi point, or a dual that does not prove it).
    optimality = _proof(lmi, x, result.dual, margin) if result.solver == "clarabel" else None
    dual = result.dual
    if optimality is None or not optimality.passed:
        dual = dual_point(lmi, eps=margin)
        if dual is None:
            log.info("synthesis cache: not stored (no dual point to prove the optimum)")
            return
        optimality = check_optimality(lmi, x, dual, margin)
    if not optimality.passed:
        log.info("synthesis cache: not stored (%s)", "; ".join(optimality.failures))
        return
    entry = {"key": key, "x": x.tolist(), "solver": result.solver,
             "status": result.status, "iterations": int(result.iterations),
             "fallback_reason": result.fallback_reason, "constrained": result.constrained,
             "depth_weight": result.depth_weight, "dual_margin": margin, "dual": [z.tolist() for z in dual]}
    try:
        _private_directory(path.parent)
        text = json.dumps(entry, allow_nan=False)
        write_atomically(path, lambda tmp: tmp.write_text(text), mode=0o600)
    except (OSError, ValueError) as exc:
        log.warning("synthesis cache: cannot write %s (%s)", path, exc)
    else:
        log.debug("synthesis cache: wrote %s", path)


def _proof(lmi: Theorem1LMI, x: np.ndarray, dual: Sequence[np.ndarray] | None, margin: float) -> OptimalityCheck | None:
    """:func:`check_optimality` of ``x`` with ``dual``; None without a dual point or when it is
    not one of this program (other blocks)."""
    if dual is None:
        return None
    try:
        return check_optimality(lmi, x, list(dual), margin)
    except ValueError:
        return None


def cached_synthesize(graph: CommGraph, weights: DesignWeights | None = None, *, solver: str = DEFAULT_SOLVER,
                      max_gamma: float | None = None, eps: float = DEFAULT_EPS,
                      constraints: DesignConstraints | None = None, cache_dir: Path | None = None,
                      integral: bool | None = None, depth_weight: float | None = None) -> SynthesisResult:
    """:func:`uavform.controller.synthesis.synthesize` (same arguments, same result bit for bit),
    through the cache in ``cache_dir`` (default :func:`default_cache_dir`). ``seconds`` is the
    time of this call (a hit: reading and certifying). Raises what ``synthesize`` raises."""
    check_solver(solver)  # before anything is hashed or read
    check_max_gamma(max_gamma)
    weights = synthesis_weights(weights, integral)
    if depth_weight is not None:
        check_depth_weight(depth_weight)
    key = synthesis_cache_key(graph, weights, solver=solver, max_gamma=max_gamma, eps=eps, constraints=constraints,
                              depth_weight=depth_weight)
    path = (cache_dir if cache_dir is not None else default_cache_dir()) / f"{_digest(key)}.json"
    mu_max = None if max_gamma is None else float(max_gamma) ** 2
    try:
        result = _read(path, key, lambda rho: Theorem1LMI(graph, weights, constraints, rho), mu_max)
    except FileNotFoundError:
        log.info("synthesis cache miss: %s", path.name)
    except (OSError, _Invalid) as exc:
        log.warning("synthesis cache: ignoring %s (%s); solving again", path, exc)
    else:
        log.info("synthesis cache hit: %s, mu = %.6g", path.name, result.mu)
        return result
    result = synthesize(graph, weights, solver=solver, max_gamma=max_gamma, eps=eps, constraints=constraints,
                        depth_weight=depth_weight)
    _write(path, key, Theorem1LMI(graph, weights, constraints, result.depth_weight), result, eps)
    return result
