"""Wall time of the plant FMU stepped through PlantInstance: one simulated minute at 100 Hz (inner 1 kHz).

    python benchmarks/plant.py [--repeat 5] [--instances 1 6]

PlantInstance is FMPy's loading and initialization with raw ctypes per-step calls
(plant/fmu_runner.py). Builds the FMU with the project's builder (cached), then for each instance count steps that
many independent instances in lockstep for 60 s of simulated time (6000 communication steps
of 10 ms, each 10 inner steps of 1 ms), setting the four inputs and reading all outputs at
every step, as the co-simulation master does. Prints the median and min wall time over the
repeats and the real-time factor (simulated time / wall time); target: one instance at least
300 times faster than real time.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from uavform.plant.checks import IN, OUT
from uavform.plant.fmu_build import build_fmu
from uavform.plant.fmu_runner import ExtractedFMU, PlantInstance
from uavform.plant.tiltrotor_fmu import tiltrotor_spec

SIM_TIME, H = 60.0, 0.01


def one_run(fmu: ExtractedFMU, instances: int) -> float:
    uavs = [PlantInstance(fmu, f"uav{k + 1}", {"x0": 2.0 * k}) for k in range(instances)]
    n = int(round(SIM_TIME / H))
    start = time.perf_counter()
    for step in range(n):
        t = step * H
        for uav in uavs:
            uav.set(dict(zip(IN, (0.5 if t > 1 else 0.0, 0.2, 1.0, 0.0))))
            uav.step(H)
            uav.get(OUT)
    wall = time.perf_counter() - start
    for uav in uavs:
        uav.close()
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--instances", type=int, nargs="+", default=[1, 6])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = build_fmu(tiltrotor_spec(), Path(tmp) / "TiltRotorUAV.fmu")
        with ExtractedFMU(path) as fmu:
            print(f"FMU {path.name}: {SIM_TIME:g} s simulated, communication step {H * 1e3:g} ms, inner step 1 ms")
            print(f"{'instances':>9}  {'median s':>9}  {'min s':>7}  {'x real time':>11}  {'per instance':>12}")
            for count in args.instances:
                walls = [one_run(fmu, count) for _ in range(args.repeat)]
                med = statistics.median(walls)
                print(f"{count:>9}  {med:>9.3f}  {min(walls):>7.3f}  {SIM_TIME / med:>11.0f}  "
                      f"{SIM_TIME * count / med:>10.0f} x")
            walls = [one_run(fmu, 1) for _ in range(args.repeat)]
            factor = SIM_TIME / statistics.median(walls)
            print(f"target: one instance >= 300 x real time: {'PASS' if factor >= 300 else 'FAIL'} ({factor:.0f} x)")


if __name__ == "__main__":
    main()
