"""Make docs/figures/plant_step.png: the FMU's response to 1 m/s^2 steps in ax_cmd, then ay_cmd.

    python docs/figures/plant_step.py

Builds the FMU (cached), steps it with FMPy at 100 Hz and plots the realized acceleration
(finite differences of the velocity outputs, ENU), roll and pitch, the tilt angles and the
propeller forces.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from uavform.plant.checks import OUT, simulate  # noqa: E402
from uavform.plant.fmu_build import build_fmu  # noqa: E402
from uavform.plant.fmu_runner import ExtractedFMU  # noqa: E402
from uavform.plant.tiltrotor_fmu import tiltrotor_spec  # noqa: E402

H = 0.01


def main(out: Path) -> None:
    def cmd(t: float) -> dict[str, float]:
        return {"ax_cmd": 1.0 if 1.0 <= t < 4.0 else 0.0, "ay_cmd": 1.0 if t >= 4.0 else 0.0}

    with tempfile.TemporaryDirectory() as tmp:
        path = build_fmu(tiltrotor_spec(), Path(tmp) / "TiltRotorUAV.fmu")
        with ExtractedFMU(path) as fmu:
            Y = simulate(fmu, cmd, 7.0)
    t = np.arange(len(Y)) * H
    col = {name: Y[:, OUT.index(name)] for name in OUT}
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    axes[0].plot(t, [cmd(tk)["ax_cmd"] for tk in t], "k--", lw=1, label="ax_cmd")
    axes[0].plot(t, [cmd(tk)["ay_cmd"] for tk in t], "k:", lw=1, label="ay_cmd")
    axes[0].plot(t, np.gradient(col["vx"], H), label="ax realized")
    axes[0].plot(t, np.gradient(col["vy"], H), label="ay realized")
    axes[0].set_ylabel("acceleration (m/s$^2$, ENU)")
    axes[1].plot(t, np.degrees(col["roll"]), label="roll")
    axes[1].plot(t, np.degrees(col["pitch"]), label="pitch")
    axes[1].set_ylabel("attitude (deg)")
    for i in range(1, 5):
        axes[2].plot(t, np.degrees(col[f"alpha{i}"]), label=f"alpha{i}")
        axes[3].plot(t, col[f"f{i}"], label=f"f{i}")
    axes[2].set_ylabel("tilt angle (deg)")
    axes[3].set_ylabel("propeller force (N)")
    axes[3].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8, ncol=4)
    fig.suptitle("TiltRotorUAV FMU: 1 m/s$^2$ steps in ax_cmd (t = 1 s) then ay_cmd (t = 4 s)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_name("plant_step.png"))
