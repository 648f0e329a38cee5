"""Run directories: the result files of one co-simulation, written completely or not at all.

A run is written into ``<root>/.<name>.partial`` and renamed to ``<root>/<name>`` when every
file is complete; an existing run directory is never overwritten (a suffix ``-2``, ``-3``...
is added to the name). Columns and units: ``docs/results.md``.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from orchestrator.master import LOG_COLUMNS

__all__ = ["RunDirectory", "summary_table"]

log = logging.getLogger(__name__)

#: Window over which the final formation errors are judged (the issue's "last 10 s"), s.
FINAL_WINDOW = 10.0
#: Error band of the settling time, m.
SETTLING_BAND = 0.05


class RunDirectory:
    """A run directory being written; :meth:`finish` renames it into place."""

    def __init__(self, root: Path, name: str) -> None:
        root.mkdir(parents=True, exist_ok=True)
        final = root / name
        k = 2
        while final.exists() or (root / f".{final.name}.partial").exists():
            final = root / f"{name}-{k}"
            k += 1
        self.final = final
        self.path = root / f".{final.name}.partial"
        self.path.mkdir()

    def write_csv(self, name: str, frame: pd.DataFrame) -> Path:
        """Write ``frame`` as ``name`` (deterministic text: same data, same bytes)."""
        target = self.path / name
        frame.to_csv(target, index=False, float_format="%.10g", lineterminator="\n")
        return target

    def write_json(self, name: str, data: Mapping[str, Any]) -> Path:
        target = self.path / name
        target.write_text(json.dumps(data, indent=2, sort_keys=True, default=_json_default) + "\n")
        return target

    def finish(self) -> Path:
        """Rename the complete run into place and return its final path."""
        os.replace(self.path, self.final)
        return self.final

    def abandon(self) -> None:
        """Remove a run that could not be completed."""
        shutil.rmtree(self.path, ignore_errors=True)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def trajectories_frame(rows: np.ndarray) -> pd.DataFrame:
    """``trajectories.csv``: the master's log rows with their column names."""
    frame = pd.DataFrame(rows, columns=list(LOG_COLUMNS))
    frame["uav"] = frame["uav"].astype(int)
    return frame


def summary_table(traj: pd.DataFrame, link_rows: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """``summary.csv``: one row per UAV (errors in m and m/s, times in s, forces in N)."""
    t_end = float(traj["time"].max())
    final = traj[traj["time"] >= t_end - FINAL_WINDOW]
    positions = traj.pivot(index="time", columns="uav", values=["x", "y"])
    uav_ids = sorted(traj["uav"].unique())
    # Minimum distance to any other UAV over the run (horizontal plane).
    min_sep: dict[int, float] = {}
    for i in uav_ids:
        d = np.inf
        for j in uav_ids:
            if j != i:
                dx = positions[("x", i)] - positions[("x", j)]
                dy = positions[("y", i)] - positions[("y", j)]
                d = min(d, float(np.hypot(dx, dy).min()))
        min_sep[i] = d
    rows = []
    for i in uav_ids:
        u = traj[traj["uav"] == i]
        fu = final[final["uav"] == i]
        err = np.hypot(u["ex"], u["ey"]).to_numpy()
        outside = np.flatnonzero(err > SETTLING_BAND)
        settled = u["time"].to_numpy()[outside[-1] + 1] if outside.size and outside[-1] + 1 < len(err) else (
            0.0 if not outside.size else np.nan)
        sent = [r for r in link_rows if r["sender"] == f"uav{i}"]
        rows.append({
            "uav": i,
            "final_position_error": float(np.hypot(u["ex"].iloc[-1], u["ey"].iloc[-1])),
            "final_velocity_error": float(np.hypot(u["evx"].iloc[-1], u["evy"].iloc[-1])),
            "max_position_error_last_10s": float(np.hypot(fu["ex"], fu["ey"]).max()),
            "max_velocity_error_last_10s": float(np.hypot(fu["evx"], fu["evy"]).max()),
            "rms_position_error": float(np.sqrt(np.mean(err**2))),
            "settling_time_5cm": float(settled),
            "min_separation": min_sep[i],
            "max_force": float(u[["f1", "f2", "f3", "f4"]].to_numpy().max()),
            "min_force": float(u[["f1", "f2", "f3", "f4"]].to_numpy().min()),
            "max_abs_torque": float(np.abs(u[["tau1", "tau2", "tau3", "tau4"]].to_numpy()).max()),
            "messages_sent": sum(int(r["sent"]) for r in sent),
            "messages_delivered": sum(int(r["delivered"]) for r in sent),
            "messages_dropped": sum(int(r["dropped_bernoulli"]) + int(r["dropped_burst"]) + int(r["dropped_outage"])
                                    + int(r["dropped_receiver_down"]) for r in sent),
            "messages_rejected": sum(int(r[k]) for r in sent for k in r if str(k).startswith("rejected_")),
        })
    return pd.DataFrame(rows)
