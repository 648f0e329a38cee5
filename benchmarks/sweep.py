"""Throughput of `uavform sweep` on the paper's scenario (full 60 s flights).

    python benchmarks/sweep.py [--runs 6] [--duration 60] [--no-dask]

Each configuration runs the same sweep (the paper's scenario, `--seeds RUNS`, one grid value
`comms.default.delay=0`) into a fresh directory, through `plan_sweep` / `run_sweep` as the
command line does: 1 local worker, 2 local workers, and a Dask `LocalCluster` of 2 workers.
Reported: runs per minute (whole sweep wall time, start-up and synthesis included), the
speed-up of 2 workers over 1, and the per-run overhead outside the flight (timings.csv:
`wall_seconds - flight_wall_seconds`, median, and as a share of the median flight wall time;
target <= 10 %). The Dask row's ratio compares its runs per minute to the 2 local workers'.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import pandas as pd

from uavform.orchestrator.sweeps.plan import plan_sweep
from uavform.orchestrator.sweeps.engine import run_sweep
from uavform.orchestrator.sweeps.spec import sweep_spec


def one(out: Path, runs: int, duration: float, workers: int, dask: str | None) -> dict[str, float]:
    spec = sweep_spec(["comms.default.delay=0", f"run.duration={duration:g}"], seeds=runs)
    started = time.perf_counter()
    plan = plan_sweep(None, spec, out=out, workers=workers, dask=dask)
    result = run_sweep(plan)
    wall = time.perf_counter() - started
    assert result.done == runs, result.line
    timings = pd.read_csv(result.directory / "timings.csv")
    overhead = timings["wall_seconds"] - timings["flight_wall_seconds"]
    flight = float(timings["flight_wall_seconds"].median())
    return {"wall": wall, "runs_per_min": 60.0 * runs / wall, "flight": flight,
            "overhead": float(overhead.median()), "overhead_pct": 100.0 * float(overhead.median()) / flight}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=6)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--no-dask", action="store_true")
    args = parser.parse_args()
    configs = [("1 local worker", 1, None), ("2 local workers", 2, None)]
    if not args.no_dask:
        configs.append(("Dask LocalCluster, 2 workers", 2, "local"))
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k, (label, workers, dask) in enumerate(configs):
            rows[label] = one(Path(tmp) / str(k), args.runs, args.duration, workers, dask)
    print(f"{args.runs} runs of the paper's scenario, {args.duration:g} s flights")
    print("| configuration | sweep wall | runs/min | ratio | median flight wall | median overhead "
          "outside the flight |")
    print("|---|---|---|---|---|---|")
    base = rows["1 local worker"]["runs_per_min"]
    local2 = rows["2 local workers"]["runs_per_min"]
    for label, r in rows.items():
        ratio = (f"{r['runs_per_min'] / base:.2f} x 1 worker" if "local" in label and "Dask" not in label
                 else f"{r['runs_per_min'] / local2:.2f} x 2 local")
        print(f"| {label} | {r['wall']:.1f} s | {r['runs_per_min']:.1f} | {ratio} | {r['flight']:.2f} s | "
              f"{r['overhead']:.3f} s ({r['overhead_pct']:.1f} %) |")


if __name__ == "__main__":
    main()
