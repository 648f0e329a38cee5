"""The errors of the FMU builder (:mod:`uavform.plant.fmu_build` and the modules it uses).

:class:`BuildHostError` and its subclasses mean that this host cannot build FMUs at all (no
usable C compiler, a platform uavform does not build for): a problem of the environment, which
the command line reports as bad input (exit 2). Any other :class:`FmuBuildError` (a compile
error, bad generated code) is a failure of the build itself.
"""

from __future__ import annotations

__all__ = ["BuildHostError", "FmuBuildError", "NoCompilerError", "UnsupportedPlatformError"]


class FmuBuildError(RuntimeError):
    """The FMU could not be built (no compiler, compile error, bad generated code)."""


class BuildHostError(FmuBuildError):
    """This host cannot build FMUs: no usable C compiler, or an unsupported platform."""


class NoCompilerError(BuildHostError):
    """No C compiler found, or the one named (``cc`` argument, ``$CC``) does not run."""


class UnsupportedPlatformError(BuildHostError):
    """The host's operating system or pointer size is not one uavform builds FMUs for."""
