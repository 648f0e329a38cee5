"""The client's memory during a campaign of 10,000 planned runs (`uavform sweep`).

    python benchmarks/sweep_memory.py                       # 10,000 planned, flown for 120 s, local and Dask
    python benchmarks/sweep_memory.py --runs 2000 --seconds 60 --configs local2

The campaign is the paper's scenario with `--seeds RUNS` and short flights (`--duration`, 0.5 s
by default, so that many runs finish in the time given), planned whole and then flown through
`plan_sweep` / `run_sweep` as the command line does, on 2 local worker processes (`local2`) and on
a Dask cluster of a scheduler and 2 worker processes (`dask2`, as benchmarks/sweep.py starts it).
After `--seconds` of flying the sweep is interrupted (as Ctrl-C does). Printed: the client's
resident memory (VmRSS, MiB) after planning and as the runs finish, its growth per 1,000 runs
finished, and how many tasks had been made when the sweep stopped (a task is made only when it
is submitted: at most two per worker ahead of the results).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from uavform.orchestrator.sweeps import engine
from uavform.orchestrator.sweeps.plan import plan_sweep
from uavform.orchestrator.sweeps.spec import sweep_spec

sys.path.insert(0, str(Path(__file__).parent))
from sweep import dask_cluster  # noqa: E402 - the same cluster as the throughput benchmark


def rss_mib() -> float:
    """This process's resident set size (MiB), from /proc/self/status."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def fly(out: Path, runs: int, duration: float, seconds: float, dask: str | None) -> None:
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
    plan = plan_sweep(None, spec, out=out, workers=2, dask=dask)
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
    parser.add_argument("--runs", type=int, default=10_000)
    parser.add_argument("--duration", type=float, default=0.5, help="simulated seconds per flight")
    parser.add_argument("--seconds", type=float, default=120.0, help="wall seconds of flying per configuration")
    parser.add_argument("--configs", default="local2,dask2")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.configs.split(","):
            print(f"{name}:", flush=True)
            if name == "dask2":
                (Path(tmp) / "cluster").mkdir()
                with dask_cluster(Path(tmp) / "cluster", 2) as address:
                    fly(Path(tmp) / name, args.runs, args.duration, args.seconds, address)
            elif name == "local2":
                fly(Path(tmp) / name, args.runs, args.duration, args.seconds, None)
            else:
                parser.error(f"--configs: unknown {name!r}; choose from local2, dask2")


if __name__ == "__main__":
    main()
