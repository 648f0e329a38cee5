"""Throughput of `uavform sweep`: a campaign on local worker processes and on a Dask cluster.

    python benchmarks/sweep.py                          # 200 runs of 20 s flights (about 25 min here)
    python benchmarks/sweep.py --runs 20 --duration 5   # a quick look
    python benchmarks/sweep.py --configs local2,dask2
    python benchmarks/sweep.py --memory                 # the client's memory with 10,000 planned runs

Each configuration flies the same campaign (the paper's scenario, `--seeds RUNS`, one grid value
`comms.default.delay=0`) into a fresh directory through `plan_sweep` / `run_sweep`, as the
command line does: `local1` and `local2` on 1 and 2 local worker processes, `dask2` on a Dask
cluster of separate processes (a `dask scheduler` and two `dask worker --nthreads 1`, on
127.0.0.1) with Dask's default settings, `dask2-cpu` on the same cluster started with the
settings uavform gives for CPU-bound workers (orchestrator/sweeps/remote.py
`CPU_BOUND_DASK_CONFIG`, as environment variables). The workers share nothing with the client: the FMU goes to them once, every run's files
come back as bytes and are written by the client (docs/sweeps.md). Reported per configuration:
the campaign's wall time (planning, synthesis from the cache and start-up included), runs per
minute, over the whole campaign and in the steady state (the runs between the 10th and the 90th
percentile of the campaign finished: start-up and the tail left out), the median flight wall
time and the median time of a run outside its flight in its worker (timings.csv: `wall_seconds -
flight_wall_seconds`). Then the Dask overhead per run: the extra worker time a run costs on Dask
over the same number of local processes, 2 x (wall of dask2 - wall of local2) / runs over the
whole campaign (the workers' start-up included) and 2 x (1 / rate of dask2 - 1 / rate of
local2) in the steady state, as a share of the median flight wall time (the target: at most 5 %).

`--memory` measures the client's memory instead: the campaign (`--runs`, 10,000 by default, of
0.5 s flights) planned whole, then flown for `--seconds` on `local2` and `dask2` and interrupted
as Ctrl-C does; printed: the client's VmRSS after planning and as the runs finish, its growth
per 1,000 runs, and how many tasks were made (a task is made when it is submitted, at most two
per worker ahead of the results).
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

from uavform.orchestrator.sweeps import engine
from uavform.orchestrator.sweeps.engine import run_sweep
from uavform.orchestrator.sweeps.plan import plan_sweep
from uavform.orchestrator.sweeps.remote import CPU_BOUND_DASK_CONFIG, dask_environment
from uavform.orchestrator.sweeps.spec import sweep_spec

#: name: (label, workers, on Dask, the Dask processes' extra environment)
CONFIGS: dict[str, tuple[str, int, bool, dict[str, str]]] = {
    "local1": ("1 local worker", 1, False, {}), "local2": ("2 local workers", 2, False, {}),
    "dask2": ("Dask: scheduler + 2 worker processes, Dask's defaults", 2, True, {}),
    "dask2-cpu": ("Dask: scheduler + 2 worker processes, CPU_BOUND_DASK_CONFIG", 2, True,
                  dask_environment(CPU_BOUND_DASK_CONFIG)),
}


@contextmanager
def dask_cluster(root: Path, workers: int, env: dict[str, str] | None = None) -> Iterator[str]:
    """A `dask scheduler` and ``workers`` `dask worker` processes (one thread each) on 127.0.0.1,
    with ``env`` added to their environment; yields the scheduler's address; all are stopped
    when the block ends."""
    from distributed import Client

    processes: list[subprocess.Popen[bytes]] = []

    def start(*argv: str) -> None:
        processes.append(subprocess.Popen([sys.executable, "-m", *argv], cwd=root, env={**os.environ, **(env or {})},
                                          stdout=subprocess.DEVNULL,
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


def rss_mib() -> float:
    """This process's resident set size (MiB), from /proc/self/status."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def memory_campaign(out: Path, runs: int, duration: float, seconds: float, workers: int, dask: str | None) -> None:
    """Plan ``runs`` runs, fly them for ``seconds``, print the client's memory along the way."""
    made = [0]
    tasks = engine._tasks

    def counted(*args, **kwargs):  # the real tasks, counted as they are made
        for task in tasks(*args, **kwargs):
            made[0] += 1
            yield task

    engine._tasks = counted
    spec = sweep_spec(["comms.default.delay=0", f"run.duration={duration:g}"], seeds=runs)
    started = time.perf_counter()
    plan = plan_sweep(None, spec, out=out, workers=workers, dask=dask)
    planned = time.perf_counter() - started
    print(f"  planned {runs} runs in {planned:.2f} s; RSS {rss_mib():.0f} MiB", flush=True)
    samples: list[tuple[int, float]] = []
    flying = time.monotonic()

    def done(run: int, row: dict) -> None:
        samples.append((len(samples) + 1, rss_mib()))
        if time.monotonic() - flying > seconds:
            raise KeyboardInterrupt  # as Ctrl-C: the sweep writes its tables and returns

    try:
        result = engine.run_sweep(plan, on_done=done)
    finally:
        engine._tasks = tasks
    marks = sorted({1, 10, 50, 100, 200, 500, 1000, 2000, 5000, len(samples)} & set(range(1, len(samples) + 1)))
    for k in marks:
        print(f"  after {k:5d} runs: RSS {samples[k - 1][1]:.0f} MiB", flush=True)
    if len(samples) >= 20:
        first = samples[9]
        last = samples[-1]
        growth = (last[1] - first[1]) / (last[0] - first[0]) * 1000
        print(f"  growth from run 10 to run {last[0]}: {growth:+.1f} MiB per 1,000 runs")
    print(f"  {result.done} of {result.runs} runs done; {made[0]} tasks made", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=None, help="runs (default 200; --memory: 10000)")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds per flight (default 20; --memory: 0.5)")
    parser.add_argument("--configs", default=None, help=f"comma-separated, of {', '.join(CONFIGS)} "
                        "(default: all; --memory: local2,dask2)")
    parser.add_argument("--memory", action="store_true",
                        help="measure the client's memory instead: plan --runs, fly for --seconds, interrupt")
    parser.add_argument("--seconds", type=float, default=120.0, help="--memory: wall seconds of flying per configuration")
    args = parser.parse_args()
    runs = args.runs or (10_000 if args.memory else 200)
    duration = args.duration or (0.5 if args.memory else 20.0)
    chosen = (args.configs or ("local2,dask2" if args.memory else ",".join(CONFIGS))).split(",")
    if bad := [c for c in chosen if c not in CONFIGS]:
        parser.error(f"--configs: unknown {bad[0]!r}; choose from {', '.join(CONFIGS)}")
    rows: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in chosen:
            label, workers, on_dask, env = CONFIGS[name]
            out = Path(tmp) / name
            if args.memory:
                print(f"{name}:", flush=True)

            def measure(address: str | None) -> None:
                if args.memory:
                    memory_campaign(out, runs, duration, args.seconds, workers, address)
                else:
                    rows[name] = campaign(out, runs, duration, workers, address)
                    print(f"{label}: {rows[name]['wall']:.1f} s", file=sys.stderr, flush=True)

            if on_dask:
                (Path(tmp) / f"cluster-{name}").mkdir()
                with dask_cluster(Path(tmp) / f"cluster-{name}", workers, env) as address:
                    measure(address)
            else:
                measure(None)
    if args.memory:
        return
    print(f"{runs} runs of the paper's scenario, {duration:g} s flights, {os.cpu_count()} cores")
    print("| configuration | campaign wall | runs/min | steady runs/min | vs 1 local worker | median flight wall | "
          "median run outside its flight |")
    print("|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        ratio = f"{r['runs_per_min'] / rows['local1']['runs_per_min']:.2f} x" if "local1" in rows else "-"
        print(f"| {CONFIGS[name][0]} | {r['wall']:.1f} s | {r['runs_per_min']:.1f} | {r['steady_per_min']:.1f} | {ratio} | "
              f"{r['flight']:.2f} s | {r['outside']:.3f} s |")
    for name in [n for n in rows if CONFIGS[n][2] and "local2" in rows]:
        local, dask = rows["local2"], rows[name]
        for what, extra in (("whole campaign", 2 * (dask["wall"] - local["wall"]) / runs),
                            ("steady state", 2 * 60.0 * (1 / dask["steady_per_min"] - 1 / local["steady_per_min"]))):
            share = 100 * extra / local["flight"]
            print(f"{name}: Dask overhead per run ({what}): {extra:+.3f} s of worker time, {share:+.1f} % of the median "
                  f"flight wall time ({'PASS' if share <= 5 else 'FAIL'}: at most 5 %)")


if __name__ == "__main__":
    main()
