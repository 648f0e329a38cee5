"""The file formats of every figure ``uavform`` writes (``--figure-format`` of run, sweep,
analyze and compare): PNG (the default: raster, 120 dpi), PDF and SVG (vector, for a paper).

Light to import (no matplotlib): the command line's parser takes its choices from here.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["DEFAULT_FIGURE_FORMAT", "FIGURE_FORMATS", "checked_figure_format", "figure_format_of"]

#: The formats a figure can be written in, as file-name suffixes (without the dot).
FIGURE_FORMATS: tuple[str, ...] = ("png", "pdf", "svg")
#: The format of the figures when none is asked for.
DEFAULT_FIGURE_FORMAT = "png"


def checked_figure_format(value: object) -> str:
    """``value`` if it is one of :data:`FIGURE_FORMATS`, else ValueError (one line)."""
    if not isinstance(value, str) or value not in FIGURE_FORMATS:
        raise ValueError(f"figure format {value!r}: allowed {', '.join(FIGURE_FORMATS)}")
    return value


def figure_format_of(path: str | Path) -> str:
    """The format a figure file ``path`` names by its suffix (``errors.pdf`` -> ``pdf``); ValueError
    (one line, naming the path) for a suffix that is none of :data:`FIGURE_FORMATS`."""
    suffix = Path(path).suffix.lstrip(".").lower()
    if suffix not in FIGURE_FORMATS:
        raise ValueError(f"{path}: a figure file must end in {', '.join('.' + f for f in FIGURE_FORMATS)}")
    return suffix
