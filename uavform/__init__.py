"""uavform: open co-simulation toolkit for robust (H-infinity) multi-UAV formation control.

The subpackages are :mod:`uavform.plant` (the tilt-rotor model and its FMU),
:mod:`uavform.controller` (graph, H-infinity synthesis, formation law),
:mod:`uavform.comms` (MAVLink links) and :mod:`uavform.orchestrator` (co-simulation master,
scenario files, the ``uavform`` command line). In the repository they are the top-level
folders ``plant/``, ``controller/``, ``comms/`` and ``orchestrator/``, installed under this
namespace by setuptools' ``package-dir`` mapping (pyproject.toml). The bundled scenario files
live in ``uavform/scenarios/`` (package data, read with :mod:`importlib.resources`).
"""

from __future__ import annotations

from importlib import metadata as _metadata


def _version() -> str:
    try:
        return _metadata.version("uavform")
    except _metadata.PackageNotFoundError:  # a source tree that was never installed
        return "0+unknown"


__version__: str = _version()

__all__ = ["__version__"]
