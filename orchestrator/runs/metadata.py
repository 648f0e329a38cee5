"""The metadata of a run (``run.json``, docs/results.md): scenario values as plain JSON data.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from uavform.controller.graph import CommGraph


def plain_data(value: Any) -> Any:
    """JSON-ready form of scenario values; the signing key is never written in clear, and an
    infinite number (a disturbance without a stop) is null, as in the scenario file (absent):
    strict JSON has no Infinity."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain_data(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, bytes):
        return {"sha256": hashlib.sha256(value).hexdigest()}
    if isinstance(value, (list, tuple)):
        return [plain_data(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): plain_data(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, CommGraph):  # as in the scenario file's [graph]
        return {"uavs": value.n_uavs, "theta": [int(t) for t in value.theta], "edges": plain_data(value.edges)}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value

