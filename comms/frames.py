"""ENU <-> NED conversion at the MAVLink boundary.

The plant and the controllers work in the ENU world frame (x east, y north, z up); MAVLink's
``LOCAL_POSITION_NED`` and ``POSITION_TARGET_LOCAL_NED`` carry NED (x north, y east, z down).
Both frames share their origin, so the conversion is the same for positions (m) and
velocities (m/s)::

    x_ned = y_enu,   y_ned = x_enu,   z_ned = -z_enu

It is its own inverse (swap x and y, negate z), exact in floating point.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["enu_to_ned", "enu_to_ned_xyz", "ned_to_enu", "ned_to_enu_xyz"]

# Rows: NED components; columns: ENU components. Applied as a permutation and a sign, never as
# a matrix product, so the conversion is exact.
_PERMUTATION = (1, 0, 2)
_SIGN = np.array([1.0, 1.0, -1.0])


def _convert(v: ArrayLike, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape[-1:] != (3,):
        raise ValueError(f"{name} must have 3 components on its last axis, got shape {a.shape}")
    return a[..., _PERMUTATION] * _SIGN


def enu_to_ned(v: ArrayLike) -> np.ndarray:
    """A position (m) or velocity (m/s), shape (..., 3), from ENU to NED: [y, x, -z]."""
    return _convert(v, "ENU vector")


def ned_to_enu(v: ArrayLike) -> np.ndarray:
    """A position (m) or velocity (m/s), shape (..., 3), from NED to ENU: [y, x, -z]."""
    return _convert(v, "NED vector")


def enu_to_ned_xyz(x_east: float, y_north: float, z_up: float) -> tuple[float, float, float]:
    """Scalar form of :func:`enu_to_ned` (m or m/s): returns (north, east, down)."""
    return (y_north, x_east, -z_up)


def ned_to_enu_xyz(x_north: float, y_east: float, z_down: float) -> tuple[float, float, float]:
    """Scalar form of :func:`ned_to_enu` (m or m/s): returns (east, north, up)."""
    return (y_east, x_north, -z_down)
