"""The tilt-rotor plant described for the FMU builder: ``uavform build-fmu`` packages this spec.

Inputs, outputs, parameters and the inner step (:data:`~uavform.plant.tiltrotor.INNER_STEP`,
1 ms) come from :mod:`uavform.plant.tiltrotor` (one source of truth); the default experiment
is 30 s at 10 ms steps. The FMU's version is the package's (``uavform.__version__``); author,
licence and copyright are the project's (pyproject.toml, LICENSE).
"""

from __future__ import annotations

from functools import lru_cache

from uavform import __version__
from uavform.plant.fmu_spec import ModelSpec, Variable
from uavform.plant.tiltrotor import INNER_STEP, INPUTS, OUTPUTS, PARAMETERS, tiltrotor_functions

__all__ = ["MODEL_IDENTIFIER", "tiltrotor_spec"]

MODEL_IDENTIFIER = "TiltRotorUAV"

_AUTHOR = "the uavform authors"
_LICENSE = "MIT"  # pyproject.toml's license
_COPYRIGHT = f"Copyright (c) 2026 {_AUTHOR}"  # the copyright line of LICENSE


@lru_cache(maxsize=1)
def tiltrotor_spec() -> ModelSpec:
    """The :class:`ModelSpec` of the tilt-rotor UAV with its inner loops."""
    functions = tiltrotor_functions()
    return ModelSpec(
        model_identifier=MODEL_IDENTIFIER,
        model_name="TiltRotorUAV",
        description="Quadrotor with four tilting rotors, PID altitude loop, GSTSMC attitude and "
        "rotor-inclination loops and actuator saturations (uavform). World frame ENU, body FLU.",
        inner_step=INNER_STEP,
        inputs=tuple(Variable(s.name, s.description, s.unit, start=s.start) for s in INPUTS),
        outputs=tuple(Variable(s.name, s.description, s.unit, source=s.source, index=s.index) for s in OUTPUTS),
        parameters=tuple(
            Variable(p.name, p.description + (" (assumed)" if p.assumed else ""), p.unit, start=p.default,
                     min=p.min, max=p.max, min_exclusive=p.min_exclusive)
            for p in PARAMETERS
        ),
        init=functions["init"],
        step=functions["step"],
        actuators=functions["actuators"],
        default_experiment=(0.0, 30.0, 0.01),
        ordered_pairs=(("f_min", "f_max"),),  # the propeller force saturation [f_min, f_max]
        author=_AUTHOR,
        version=__version__,
        license=_LICENSE,
        copyright=_COPYRIGHT,
    )
