"""Formation shapes: the offsets h_i (m, ENU world frame) of the UAVs of each group in a line,
a circle, a grid or a V, relative to the group's virtual leader (a scenario's ``formation.shape``
and ``formation.spacing``; docs/scenario.md, "Formation shorthand").

Each group's UAVs, in ascending id order (the group's 1st, 2nd, ... UAV, k = 0, 1, ...), take the
shape's places; ``s`` is the spacing, the distance between neighbouring places (the smallest
distance between two UAVs of a group). x is east (ahead of a leader flying east), y north (to
its left); z is 0 (the leader's altitude) when n = 3.

* ``line``: abreast across the leader, centred on it, the 1st UAV northmost:
  ``h_k = (0, ((m - 1) / 2 - k) s)`` for a group of m UAVs (a grid of one row);
* ``grid``: ``C = ceil(sqrt(m))`` columns and ``R = ceil(m / C)`` rows, filled row by row, front
  row first, each row from north to south, the full grid centred on the leader:
  ``h_k = (((R - 1) / 2 - r) s, ((C - 1) / 2 - c) s)``, ``r = k // C``, ``c = k % C``;
* ``circle``: ``m >= 3`` UAVs evenly on a circle centred on the leader, the 1st ahead (east),
  counter-clockwise: radius ``rho = s / (2 sin(pi / m))``, ``h_k = rho (cos a_k, sin a_k)``,
  ``a_k = 2 pi k / m``;
* ``v``: the 1st UAV at the apex, on the leader; then rank ``q = ceil(k / 2)`` trails it at 45
  degrees, odd k on the south (right) arm, even k on the north (left) arm:
  ``h_k = q s (-1, -1) / sqrt(2)`` (k odd) or ``q s (-1, 1) / sqrt(2)`` (k even).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from uavform.errors import KeyedError

__all__ = ["DEFAULT_SPACING", "MIN_SHAPE_UAVS", "SHAPES", "ShapeError", "shape_offsets"]

#: The shapes of :func:`shape_offsets`.
SHAPES = ("line", "circle", "grid", "v")
#: The fewest UAVs per group of each shape (a circle of 2 is a line).
MIN_SHAPE_UAVS = {"line": 1, "circle": 3, "grid": 1, "v": 1}
#: Distance between neighbouring UAVs when none is given (m): the paper's offsets are 1.4 to 2 m apart.
DEFAULT_SPACING = 2.0


class ShapeError(KeyedError):
    """A shape that cannot be laid out (keyed: ``shape``, ``spacing``, ``dimension``, ``groups``)."""

    INPUTS = ("shape", "spacing", "dimension", "groups")

    def __init__(self, key: str, problem: str) -> None:
        super().__init__("shape_offsets", key, problem)


def _places(shape: str, m: int, s: float) -> list[tuple[float, float]]:
    """The (x, y) places (m) of a group of ``m`` UAVs in ``shape`` at spacing ``s``."""
    if shape == "circle":
        radius = s / (2.0 * math.sin(math.pi / m))
        return [(radius * math.cos(2.0 * math.pi * k / m), radius * math.sin(2.0 * math.pi * k / m))
                for k in range(m)]
    if shape == "v":
        arm = s / math.sqrt(2.0)
        return [(-math.ceil(k / 2) * arm, (-1.0 if k % 2 else 1.0) * math.ceil(k / 2) * arm) for k in range(m)]
    columns = m if shape == "line" else math.ceil(math.sqrt(m))
    rows = math.ceil(m / columns)
    return [(((rows - 1) / 2 - k // columns) * s, ((columns - 1) / 2 - k % columns) * s) for k in range(m)]


def shape_offsets(shape: str, groups: Sequence[int], spacing: float = DEFAULT_SPACING,
                  dimension: int = 2) -> tuple[tuple[float, ...], ...]:
    """One offset h_i per UAV (m, ENU, ``dimension`` numbers, z = 0): UAV i's place in ``shape``
    among the UAVs of its group ``groups[i - 1]``, the places of the module docstring.

    Raises :class:`ShapeError` for another shape or dimension, a spacing that is not a finite
    number > 0, or a group with fewer UAVs than the shape needs (:data:`MIN_SHAPE_UAVS`).
    """
    if shape not in SHAPES:
        allowed = ", ".join(f'"{s}"' for s in SHAPES)
        raise ShapeError("shape", f"must be one of {allowed}, got {shape!r}")
    if dimension not in (2, 3):
        raise ShapeError("dimension", f"must be 2 or 3, got {dimension!r}")
    if (isinstance(spacing, bool) or not isinstance(spacing, (int, float))
            or not math.isfinite(spacing) or not spacing > 0):
        raise ShapeError("spacing", f"must be a finite number > 0 (m), got {spacing!r}")
    members: dict[int, list[int]] = {}
    for i, group in enumerate(groups):
        members.setdefault(group, []).append(i)
    offsets: list[tuple[float, ...]] = [()] * len(groups)
    for group, uavs in sorted(members.items()):
        if len(uavs) < MIN_SHAPE_UAVS[shape]:
            ids = ", ".join(str(i + 1) for i in uavs)
            raise ShapeError("shape", f'"{shape}" needs at least {MIN_SHAPE_UAVS[shape]} UAVs per group; '
                                      f"group {group} has {len(uavs)} (UAV {ids})")
        for i, (x, y) in zip(uavs, _places(shape, len(uavs), float(spacing)), strict=True):
            x, y = x + 0.0, y + 0.0  # no -0.0
            offsets[i] = (x, y) if dimension == 2 else (x, y, 0.0)
    return tuple(offsets)
