"""Throughput of `uavform sweep`: a campaign on local worker processes and on a Dask cluster.

    python benchmarks/sweep.py                          # 200 runs of 20 s flights (about 25 min here)
    python benchmarks/sweep.py --runs 20 --duration 5   # a quick look
    python benchmarks/sweep.py --configs local2,dask2

Each configuration flies the same campaign (the paper's scenario, `--seeds RUNS`, one grid value
`comms.default.delay=0`) into a fresh directory through `plan_sweep` / `run_sweep`, as the
command line does: `local1` and `local2` on 1 and 2 local worker processes, `dask2` on a Dask
cluster of separate processes (a `dask scheduler` and two `dask worker --nthreads 1`, on
127.0.0.1), which share nothing with the client: the FMU goes to them once, every run's files
come back as bytes and are written by the client (docs/sweeps.md). Reported per configuration:
the campaign's wall time (planning, synthesis from the cache and start-up included), runs per
minute, over the whole campaign and in the steady state (the runs between the 10th and the 90th
percentile of the campaign finished: start-up and the tail left out), the median flight wall
time and the median time of a run outside its flight in its worker (timings.csv: `wall_seconds -
flight_wall_seconds`). Then the Dask overhead per run: the extra worker time a run costs on Dask
over the same number of local processes, 2 x (wall of dask2 - wall of local2) / runs over the
whole campaign (the workers' start-up included) and 2 x (1 / rate of dask2 - 1 / rate of
local2) in the steady state, as a share of the median flight wall time (the target: at most 5 %).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd

from uavform.orchestrator.sweeps.engine import run_sweep
from uavform.orchestrator.sweeps.plan import plan_sweep
from uavform.orchestrator.sweeps.spec import sweep_spec

CONFIGS = {"local1": ("1 local worker", 1, False), "local2": ("2 local workers", 2, False),
           "dask2": ("Dask: scheduler + 2 worker processes", 2, True)}


@contextmanager
def dask_cluster(root: Path, workers: int) -> Iterator[str]:
    """A `dask scheduler` and ``workers`` `dask worker` processes (one thread each) on 127.0.0.1;
    yields the scheduler's address; all are stopped when the block ends."""
    from distributed import Client

    processes: list[subprocess.Popen[bytes]] = []

    def start(*argv: str) -> None:
        processes.append(subprocess.Popen([sys.executable, "-m", *argv], cwd=root, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL, start_new_session=True))

    scheduler_file = root / "scheduler.json"
    try:
        start("distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
              "--scheduler-file", str(scheduler_file))
        deadline = time.monotonic() + 60
        while not scheduler_file.exists():
            if time.monotonic() > deadline:
                raise RuntimeError("the Dask scheduler did not start within 60 s")
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        for i in range(workers):
            start("distributed.cli.dask_worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
                  "--name", f"w{i}", "--local-directory", str(root / f"worker{i}"))
        with Client(address, timeout=60) as client:
            client.wait_for_workers(workers, timeout=60)
        yield address
    finally:
        for process in processes[::-1]:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGTERM)
        for process in processes[::-1]:
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()


def campaign(out: Path, runs: int, duration: float, workers: int, dask: str | None) -> dict[str, float]:
    """One campaign of ``runs`` seeds of the paper's scenario flown ``duration`` s each."""
    spec = sweep_spec(["comms.default.delay=0", f"run.duration={duration:g}"], seeds=runs)
    started = time.perf_counter()
    plan = plan_sweep(None, spec, out=out, workers=workers, dask=dask)
    ended: list[float] = []
    result = run_sweep(plan, on_done=lambda run, row: ended.append(time.perf_counter()))
    wall = time.perf_counter() - started
    if result.done != runs or result.lost:
        raise RuntimeError(result.line)
    timings = pd.read_csv(result.directory / "timings.csv")
    outside = timings["wall_seconds"] - timings["flight_wall_seconds"]
    first, last = int(0.1 * runs), int(0.9 * runs) - 1  # the steady state: start-up and the last runs left out
    steady = 60.0 * (last - first) / (ended[last] - ended[first]) if last > first else math.nan
    return {"wall": wall, "runs_per_min": 60.0 * runs / wall, "steady_per_min": steady,
            "flight": float(timings["flight_wall_seconds"].median()), "outside": float(outside.median())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds per flight")
    parser.add_argument("--configs", default=",".join(CONFIGS), help=f"comma-separated, of {', '.join(CONFIGS)}")
    args = parser.parse_args()
    chosen = args.configs.split(",")
    if bad := [c for c in chosen if c not in CONFIGS]:
        parser.error(f"--configs: unknown {bad[0]!r}; choose from {', '.join(CONFIGS)}")
    rows: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in chosen:
            label, workers, on_dask = CONFIGS[name]
            out = Path(tmp) / name
            if on_dask:
                (Path(tmp) / "cluster").mkdir()
                with dask_cluster(Path(tmp) / "cluster", workers) as address:
                    rows[name] = campaign(out, args.runs, args.duration, workers, address)
            else:
                rows[name] = campaign(out, args.runs, args.duration, workers, None)
            print(f"{label}: {rows[name]['wall']:.1f} s", file=sys.stderr, flush=True)
    print(f"{args.runs} runs of the paper's scenario, {args.duration:g} s flights, {os.cpu_count()} cores")
    print("| configuration | campaign wall | runs/min | steady runs/min | vs 1 local worker | median flight wall | "
          "median run outside its flight |")
    print("|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        ratio = f"{r['runs_per_min'] / rows['local1']['runs_per_min']:.2f} x" if "local1" in rows else "-"
        print(f"| {CONFIGS[name][0]} | {r['wall']:.1f} s | {r['runs_per_min']:.1f} | {r['steady_per_min']:.1f} | {ratio} | "
              f"{r['flight']:.2f} s | {r['outside']:.3f} s |")
    if "local2" in rows and "dask2" in rows:
        local, dask = rows["local2"], rows["dask2"]
        for what, extra in (("whole campaign", 2 * (dask["wall"] - local["wall"]) / args.runs),
                            ("steady state", 2 * 60.0 * (1 / dask["steady_per_min"] - 1 / local["steady_per_min"]))):
            share = 100 * extra / local["flight"]
            print(f"Dask overhead per run ({what}): {extra:+.3f} s of worker time, {share:+.1f} % of the median "
                  f"flight wall time ({'PASS' if share <= 5 else 'FAIL'}: at most 5 %)")


if __name__ == "__main__":
    main()
