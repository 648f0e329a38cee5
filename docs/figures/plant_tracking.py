"""Make docs/figures/plant_tracking.png and print the describing-function table of docs/plant.md.

    python docs/figures/plant_tracking.py

Builds the FMU (cached), measures the describing function of ax_cmd -> a_x and ay_cmd -> a_y
(plant/frequency_response.py: sinusoidal commands at the 10 ms communication step, held,
fitted first harmonic) at 0.05, 0.2, 1 and 2 m/s^2, and plots gain and phase against the
plant before issue 8 (plant_tracking_before.csv, measured the same way on commit b781f9e).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from uavform.plant.fmu_build import build_fmu  # noqa: E402
from uavform.plant.fmu_runner import ExtractedFMU  # noqa: E402
from uavform.plant.frequency_response import AMPLITUDES, TARGETS, describing_function  # noqa: E402
from uavform.plant.tiltrotor_fmu import tiltrotor_spec  # noqa: E402

HERE = Path(__file__).resolve().parent


def main(out: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        with ExtractedFMU(build_fmu(tiltrotor_spec(), Path(tmp) / "TiltRotorUAV.fmu")) as fmu:
            points = describing_function(fmu)
    after = pd.DataFrame([vars(p) for p in points])
    before = pd.read_csv(HERE / "plant_tracking_before.csv", comment="#")
    fig, (ax_gain, ax_phase) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True, layout="constrained")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for colour, amplitude in zip(colours, AMPLITUDES):
        b = before[before["amplitude"] == amplitude]
        a = after[(after["amplitude"] == amplitude) & (after["axis"] == "x")]
        for ax, column in ((ax_gain, "gain"), (ax_phase, "phase_deg")):
            ax.semilogx(b["omega"], b[column], "o--", color=colour, mfc="none", lw=1,
                        label=f"before, {amplitude:g} m/s$^2$")
            ax.semilogx(a["omega"], a[column], "s-", color=colour, label=f"now, {amplitude:g} m/s$^2$")
    ax_gain.axhspan(TARGETS.gain_min, TARGETS.gain_max, color="green", alpha=0.08, label="target band")
    ax_gain.set_ylabel("gain |a / a_cmd|")
    ax_phase.axhline(-TARGETS.max_lag_deg, color="green", ls=":", label=f"-{TARGETS.max_lag_deg:g} deg")
    ax_phase.axvline(TARGETS.lag_omega, color="grey", ls=":", lw=1)
    ax_phase.set_ylabel("phase [deg]")
    ax_phase.set_xlabel("frequency [rad/s]")
    for ax in (ax_gain, ax_phase):
        ax.grid(True, which="both", alpha=0.3)
    ax_gain.legend(fontsize="x-small", ncol=2)
    fig.suptitle("Acceleration tracking ax_cmd -> a_x (describing function, 10 ms hold included)")
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    print("| amplitude (m/s^2) | gain, 0.1-20 rad/s | lag at 20 rad/s, before | lag at 20 rad/s, now | "
          "largest tilt | acceleration std after the command |")
    print("|---|---|---|---|---|---|")
    for amplitude in AMPLITUDES:
        a = after[after["amplitude"] == amplitude]
        b = before[before["amplitude"] == amplitude]
        print(f"| {amplitude:g} | {a['gain'].min():.3f} to {a['gain'].max():.3f} "
              f"(before {b['gain'].min():.3f} to {b['gain'].max():.3f}) "
              f"| {-b[b['omega'] == 20.0]['phase_deg'].iloc[0]:.1f} deg "
              f"| {-a[a['omega'] == 20.0]['phase_deg'].max():.1f} deg "
              f"| {a['peak_tilt'].max() * 57.29578:.1f} deg | {a['residual'].max():.1g} m/s^2 |")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "plant_tracking.png")
