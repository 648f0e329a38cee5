"""Benchmark of the ``uavform run`` command's overhead: everything but the flight, part by part.

Run from the repository root with the package installed::

    python benchmarks/command.py [--repeat 3] [--scenario paper] [--set KEY=VALUE ...]

The FMU build cache is warmed first (one ``uavform build-fmu``, untimed). Then, ``--repeat``
times each and alternating, ``uavform run`` runs as a subprocess in a fresh temporary
directory, once with ``--no-figures`` and once with the four figures (``--quiet``, the same
environment otherwise; ``XDG_CACHE_HOME`` is left as it is, so a synthesis cache there is
warm after the first run: a cold first run shows as a larger maximum). Each run's parts are read
from its ``run.json``: ``flight_wall_seconds`` and ``timings_seconds`` (docs/results.md), and
its total wall time is taken around the subprocess. Separately, ``--repeat`` times,
``python -c "import uavform.orchestrator.cli"`` (the console script's own import) and
``python -c "import uavform.orchestrator.runs.run"`` (what ``uavform run`` imports before
flying) are timed as subprocesses: interpreter start-up plus imports.

The table gives the median (and max) of every part, s:

* ``start-up + imports``: the ``import uavform.orchestrator.runs.run`` subprocess (interpreter
  start-up included);
* each phase of ``timings_seconds`` (synthesis, preflight = the pre-flight check, fmu = FMU
  cache check, network set-up and tear-down, records, metadata, each file written, figures,
  and ``results_streamed``: the summary and ``trajectories.csv`` fed during the flight);
* ``flight``: ``flight_wall_seconds`` (which includes ``results_streamed``);
* ``other``: total wall time minus start-up + imports, flight and the phases outside it
  (scenario loading, printing the table, interpreter exit);
* ``overhead``: total minus flight plus ``results_streamed`` (results work, wherever it runs),
  against the issue's targets (1.5 s with ``--no-figures``, 3 s with the figures), each marked
  PASS or FAIL.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from uavform.orchestrator.runs.run import STREAMED_PHASE

#: The phases of ``timings_seconds`` in the order ``run_scenario`` runs them.
PHASES = ("synthesis", "preflight", "fmu", "network", "records", "metadata", "trajectories.csv", "run.json",
          "leaders.csv", "comms.csv", "latencies.csv", "nodes.csv", "summary.csv", "matplotlib",
          "figures", STREAMED_PHASE)
#: Targets of issue 12 (target 3) for everything outside the flight, s.
TARGETS = {"no-figures": 1.5, "figures": 3.0}


def _uavform() -> list[str]:
    """The command line that starts ``uavform`` with this interpreter."""
    return [sys.executable, "-m", "uavform"]


def _timed(cmd: list[str], cwd: Path) -> float:
    """Wall time (s) of one subprocess; it must exit 0 (a converged run)."""
    started = time.perf_counter()
    done = subprocess.run(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} exited {done.returncode}: {done.stderr.strip().splitlines()[-1:]}")
    return seconds


def _one_run(scenario: str, overrides: list[str], figures: bool) -> dict[str, float]:
    """One ``uavform run`` in a fresh directory: its parts (s), from run.json and the wall clock."""
    with tempfile.TemporaryDirectory(prefix="uavform-bench-") as tmp:
        cmd = [*_uavform(), "run", scenario, "--quiet", "--out", tmp]
        for item in overrides:
            cmd += ["--set", item]
        if not figures:
            cmd.append("--no-figures")
        total = _timed(cmd, Path(tmp))
        (run_json,) = Path(tmp).glob("*/run.json")
        meta = json.loads(run_json.read_text())
    parts = {"flight": float(meta["flight_wall_seconds"]), **{k: float(v) for k, v in meta.get("timings_seconds", {}).items()}}
    parts["total"] = total
    return parts


def _import_time(module: str) -> float:
    """Wall time (s) of ``python -c "import <module>"``: start-up plus imports."""
    return _timed([sys.executable, "-c", f"import {module}"], Path.cwd())


def _row(name: str, values: list[float]) -> str:
    return f"{name:<24} {statistics.median(values):8.3f} {max(values):8.3f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per case (default 3); medians are reported")
    parser.add_argument("--scenario", default="paper", help="scenario name or TOML file (default: paper)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="scenario override passed to uavform run")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error(f"--repeat must be >= 1, got {args.repeat}")

    with tempfile.TemporaryDirectory() as tmp:  # warm the FMU build cache, untimed
        _timed([*_uavform(), "build-fmu", "--out", str(Path(tmp) / "plant.fmu")], Path(tmp))
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs, load average "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}; scenario {args.scenario}, "
          f"{args.repeat} repeats")

    imports = {m: [] for m in ("uavform.orchestrator.cli", "uavform.orchestrator.runs.run")}
    runs: dict[str, list[dict[str, float]]] = {"no-figures": [], "figures": []}
    for _ in range(args.repeat):
        for module, times in imports.items():
            times.append(_import_time(module))
        for case in runs:
            runs[case].append(_one_run(args.scenario, args.overrides, figures=case == "figures"))

    startup = imports["uavform.orchestrator.runs.run"]
    print(f"\nimport uavform.orchestrator.cli (start-up included): median {statistics.median(imports['uavform.orchestrator.cli']):.3f} s")
    verdicts = []
    for case, parts_list in runs.items():
        seen = {k for parts in parts_list for k in parts if k not in ("flight", "total")}
        phases = [k for k in PHASES if k in seen] + sorted(seen - set(PHASES))
        print(f"\nuavform run ({case}){'':<8} median      max   (s)")
        print(_row("start-up + imports", startup))
        for phase in phases:
            print(_row(phase, [p.get(phase, 0.0) for p in parts_list]))
        outside = [k for k in phases if k != STREAMED_PHASE]  # the streamed phase is inside the flight
        others = [p["total"] - p["flight"] - s - sum(p.get(k, 0.0) for k in outside) for p, s in zip(parts_list, startup)]
        print(_row("other", others))
        print(_row("flight", [p["flight"] for p in parts_list]))
        print(_row("total", [p["total"] for p in parts_list]))
        # results_streamed is results work done during the flight: overhead, not co-simulation.
        overhead = [p["total"] - p["flight"] + p.get(STREAMED_PHASE, 0.0) for p in parts_list]
        print(_row("overhead", overhead))
        ok = statistics.median(overhead) <= TARGETS[case]
        verdicts.append(f"{'PASS' if ok else 'FAIL'}: overhead with {case} {statistics.median(overhead):.3f} s "
                        f"<= {TARGETS[case]:g} s")
    print()
    print("\n".join(verdicts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
