"""Sampled axes of a sweep: uncertain scenario keys drawn from distributions (Monte Carlo
campaigns), ``uavform sweep --sample KEY=DIST --samples K``.

Each ``--sample`` names a key and its distribution, written like a call:

* ``uniform(a, b)``: uniform on [a, b) (numbers, a < b);
* ``normal(m, s)``: normal with mean m and standard deviation s > 0;
* ``choice(v1, v2, ...)``: one of the values (TOML literals, as grid values), equally likely.

The K samples of all sampled keys together are one axis of the sweep (like a zipped axis: the
i-th sample sets every sampled key at once), multiplied with the grids and the seeds. They are
space-filling, not independent draws: a Latin hypercube (``lhs``, the default: each key's K
values fall one in each of K equal-probability strata) or a scrambled Sobol sequence
(``sobol``; K a power of 2, where its balance holds), from :mod:`scipy.stats.qmc`, mapped
through each distribution's quantile function. The sampling draws from its own seed
(``--sample-seed``, default 0), recorded with the drawn values in ``sweep.json``: the same
seed, K and sampler give the same values (with the same scipy version; ``sweep.json`` holds
the values themselves, and a resumed sweep checks them).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from uavform.orchestrator.sweeps.spec import Axis

# The constants below are read by the command line's parser at --help time: this module imports
# no heavy package at its top (the sweep's spec, scipy and the scenario rules inside the functions).
__all__ = ["MAX_SAMPLES", "SAMPLERS", "Distribution", "parse_sample", "sampled_axis"]

#: The space-filling designs: Latin hypercube and scrambled Sobol (scipy.stats.qmc).
SAMPLERS = ("lhs", "sobol")
#: The most samples one sampled axis may have.
MAX_SAMPLES = 100_000
_CALL = re.compile(r"\s*(uniform|normal|choice)\s*\((.*)\)\s*", re.S)
_FORMS = "uniform(a, b), normal(m, s) or choice(v1, v2, ...)"


@dataclass(frozen=True)
class Distribution:
    """A key's distribution: ``kind`` (``uniform``, ``normal``, ``choice``) and its
    ``parameters`` ((a, b), (m, s), or the values)."""

    kind: str
    parameters: tuple[Any, ...]

    def value(self, u: float) -> Any:
        """The value at probability ``u`` in [0, 1): the distribution's quantile function."""
        if self.kind == "uniform":
            a, b = self.parameters
            return float(a + (b - a) * u)
        if self.kind == "normal":
            from scipy.stats import norm

            m, s = self.parameters
            return float(norm.ppf(u, loc=m, scale=s))
        values = self.parameters
        return values[min(int(u * len(values)), len(values) - 1)]

    def text(self) -> str:
        """As written on the command line, e.g. ``uniform(2.5, 3.0)``."""
        from uavform.orchestrator.scenario.errors import toml_literal

        return f"{self.kind}({', '.join(toml_literal(p) for p in self.parameters)})"


def _numbers(option: str, key: str, kind: str, items: list[str]) -> tuple[float, float]:
    from uavform.orchestrator.scenario.overrides import _parse_value
    from uavform.orchestrator.sweeps.spec import SweepSpecError

    values = [_parse_value(item) for item in items]
    if len(values) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                   for v in values):
        raise SweepSpecError(f"{option} {key}: {kind} takes two finite numbers, got {kind}({', '.join(items)})")
    return float(values[0]), float(values[1])


def parse_sample(text: str, option: str = "--sample") -> tuple[str, Distribution]:
    """``"KEY=uniform(a, b)"`` (or ``normal(m, s)``, ``choice(v1, ...)``) -> ``(KEY, Distribution)``."""
    from uavform.orchestrator.scenario.overrides import _parse_value
    from uavform.orchestrator.sweeps.spec import SweepSpecError, check_values, split_option, split_values

    key, dist = split_option(text, option, f"KEY=DIST with DIST {_FORMS}", "sampled")
    call = _CALL.fullmatch(dist)
    if call is None:
        raise SweepSpecError(f"{option} {key}: expected {_FORMS}, got {dist.strip()!r}")
    kind, inner = call.group(1), call.group(2)
    items = split_values(inner) if inner.strip() else []
    if kind == "choice":
        if any(not item for item in items):
            raise SweepSpecError(f"{option} {key}: empty value in choice({inner.strip()})")
        return key, Distribution(kind, tuple(check_values(option, key, [_parse_value(i) for i in items])))
    first, second = _numbers(option, key, kind, items)
    if kind == "uniform" and not first < second:
        raise SweepSpecError(f"{option} {key}: uniform(a, b) needs a < b, got uniform({first:g}, {second:g})")
    if kind == "normal" and not second > 0:
        raise SweepSpecError(f"{option} {key}: normal(m, s) needs a standard deviation s > 0, got {second:g}")
    return key, Distribution(kind, (first, second))


def sampled_axis(pairs: Sequence[tuple[str, Distribution]], samples: int, sampler: str = "lhs",
                 seed: int = 0) -> Axis:
    """One axis of ``samples`` rows, each a value of every key of ``pairs``: the ``sampler``'s
    space-filling points in the unit cube (seeded by ``seed``), through each distribution."""
    from scipy.stats import qmc

    from uavform.orchestrator.scenario.bounds import MAX_SEED
    from uavform.orchestrator.sweeps.spec import Axis, SweepSpecError

    if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= MAX_SAMPLES:
        raise SweepSpecError(f"--samples: must be an integer in [1, {MAX_SAMPLES}], got {samples!r}")
    if sampler not in SAMPLERS:
        raise SweepSpecError(f"--sampler: must be one of {', '.join(SAMPLERS)}, got {sampler!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise SweepSpecError(f"--sample-seed: must be an integer in [0, 2^63 - 1], got {seed!r}")
    if sampler == "sobol" and samples & (samples - 1):
        below = 1 << (samples.bit_length() - 1)
        raise SweepSpecError(f"--samples {samples}: a Sobol sequence keeps its balance only for a power of 2 "
                             f"(e.g. {below} or {2 * below}); or use --sampler lhs")
    keys = [key for key, _ in pairs]
    if len(set(keys)) != len(keys):
        twice = next(k for k in keys if keys.count(k) > 1)
        raise SweepSpecError(f"--sample {twice}: sampled twice; give each key once")
    d = len(pairs)
    engine = qmc.LatinHypercube(d, rng=seed) if sampler == "lhs" else qmc.Sobol(d, scramble=True, rng=seed)
    unit = engine.random(samples)
    rows = tuple(tuple(dist.value(float(u[j])) for j, (_, dist) in enumerate(pairs)) for u in unit)
    origin = {"sampler": sampler, "samples": samples, "seed": seed,
              "distributions": {key: dist.text() for key, dist in pairs}}
    return Axis(tuple(keys), rows, origin)
