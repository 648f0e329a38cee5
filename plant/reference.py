"""Reference simulation of the plant in Python, with the FMU's stepping semantics.

It calls the same CasADi functions the FMU's C code is generated from
(:func:`uavform.plant.tiltrotor.tiltrotor_functions`), so an FMU run and a reference run with the same
inputs must agree to rounding. Stepping, as in the FMU: each communication step ``h`` is
``floor(h / inner_step)`` inner steps plus one shorter step with the remainder; actuator
outputs are those applied during the last inner step (before the first step: what the loops
would apply at the initial state).
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from uavform.plant.tiltrotor import INNER_STEP, INPUTS, OUTPUTS, tiltrotor_functions

__all__ = ["inner_steps", "reference_run"]


def inner_steps(h: float, inner_step: float = INNER_STEP) -> list[float]:
    """The inner step lengths making up one communication step ``h`` (s)."""
    n = math.floor(h / inner_step + 1e-9)
    steps = [inner_step] * n
    rest = h - n * inner_step
    if rest > 1e-12:
        steps.append(rest)
    return steps


@lru_cache(maxsize=1)
def _functions() -> dict[str, ca.Function]:
    return tiltrotor_functions()


def _outputs(x: np.ndarray, act: np.ndarray) -> np.ndarray:
    return np.array([x[o.index] if o.source == "state" else act[o.index] for o in OUTPUTS])


def reference_run(p: np.ndarray, inputs: np.ndarray, h: float, inner_step: float = INNER_STEP) -> np.ndarray:
    """Outputs (rows: t = 0, h, 2h, ...; columns: :data:`OUTPUTS`) for ``inputs`` held over
    each communication step (rows of ``inputs``: one per step, columns: :data:`INPUTS`)."""
    F = _functions()
    inputs = np.atleast_2d(np.asarray(inputs, dtype=float))
    if inputs.shape[1] != len(INPUTS):
        raise ValueError(f"inputs must have {len(INPUTS)} columns ({', '.join(i.name for i in INPUTS)})")
    x = np.asarray(F["init"](p)).ravel()
    act = np.asarray(F["actuators"](x, inputs[0], p)).ravel()
    rows = [_outputs(x, act)]
    steps = inner_steps(h, inner_step)
    for u in inputs:
        for dt in steps:
            x_next, act = F["step"](x, u, p, dt)
            x, act = np.asarray(x_next).ravel(), np.asarray(act).ravel()
        rows.append(_outputs(x, act))
    return np.array(rows)
