"""The errors of the FMU builder (:mod:`uavform.plant.fmu_build` and the modules it uses)."""

from __future__ import annotations

__all__ = ["FmuBuildError"]


class FmuBuildError(RuntimeError):
    """The FMU could not be built (no compiler, compile error, bad generated code)."""
