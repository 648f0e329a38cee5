"""How long `uavform sweep` takes from its start to its first task, and how much memory it takes.

    python benchmarks/planning.py [--repeat 3] [--cases distinct seeds resume]

Measured, in a fresh interpreter per case and repetition (imports done before the clock starts):
`plan_sweep` (every distinct scenario validated; a resume: every point's fingerprint and the
sweep.json check), then what `run_sweep` does before its first run: `_found` (the run
directories already there, each read and checked), `_design` (the gains of each distinct
synthesis input, from the synthesis cache: warmed first) and `_preflight` (the pre-flight check
of every missing point). Peak RSS is the child's `ru_maxrss`; `+RSS` is its growth over the RSS
after the imports.

Cases, all on the paper's scenario:

* `distinct`: 10,000 distinct scenarios, `--grid comms.default.delay=<100 values>
  --grid comms.default.loss=<100 values>`, one seed (one synthesis input).
* `seeds`: 1,000 distinct scenarios x 10 seeds (100 delays x 10 losses, `--seeds 10`).
* `resume`: the `distinct` sweep resumed with all 10,000 runs done. The sweep directory is
  made once: one real sweep run is flown (`run.duration = 2`, as for every point), and
  `runs/00000` ... `runs/09999` are copies of its directory, each run.json's scenario, seed and
  overrides made the point's (what a resume checks: the copied summaries are that one run's).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

CASES = ("distinct", "seeds", "resume")
#: The flight of every point of the resume case (s): a short one, its files are copied 10,000 times.
RESUME_DURATION = "2"


def _grid(losses: int) -> list[str]:
    delays = ",".join(f"{0.001 * k:.3f}" for k in range(100))
    loss = ",".join(f"{0.005 * k:.3f}" for k in range(losses))
    return [f"comms.default.delay={delays}", f"comms.default.loss={loss}"]


def _spec(case: str) -> Any:
    from uavform.orchestrator.sweeps.spec import sweep_spec

    if case == "seeds":
        return sweep_spec(_grid(10), seeds=10)
    return sweep_spec(_grid(100))


def _fixed(case: str) -> dict[str, str]:
    return {"run.duration": RESUME_DURATION} if case == "resume" else {}


def _rss_mib() -> float:
    """The current RSS (MiB), from /proc (Linux)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def child(case: str, out: Path) -> dict[str, float]:
    """One measurement of ``case`` into the sweep directory ``out`` (made fresh unless resumed)."""
    from uavform.orchestrator.sweeps import engine
    from uavform.orchestrator.sweeps.plan import plan_sweep

    spec = _spec(case)
    before = _rss_mib()
    started = time.perf_counter()
    plan = plan_sweep(None, spec, out=out, workers=1, fixed=_fixed(case))
    planned = time.perf_counter()
    found = engine._found(plan)
    missing = [p for p in plan.points if p.run not in found or found[p.run] is not None]
    looked = time.perf_counter()
    designed = engine._design(plan, {plan.synthesis[p.run] for p in missing})
    designs = time.perf_counter()
    checks = engine._preflight(plan, missing, designed)
    ready = time.perf_counter()
    assert len(checks) == len(missing), (len(checks), len(missing))
    assert (case == "resume") == (not missing), len(missing)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    return {"points": len(plan.points), "missing": len(missing), "plan": planned - started,
            "found": looked - planned, "design": designs - looked, "preflight": ready - designs,
            "total": ready - started, "peak_rss": peak, "rss_growth": peak - before}


def _warm_synthesis_cache() -> None:
    from uavform.orchestrator.cosim.gains import design_gains
    from uavform.orchestrator.scenario import load_scenario

    design_gains(load_scenario())


def _make_resumable(out: Path) -> None:
    """``out``: the resume case's sweep directory, every run done (module docstring)."""
    from uavform.orchestrator.runs.metadata import plain_data
    from uavform.orchestrator.sweeps.engine import run_sweep
    from uavform.orchestrator.sweeps.plan import normalised_json, plan_sweep
    from uavform.orchestrator.sweeps.spec import sweep_spec

    with tempfile.TemporaryDirectory() as scratch:
        one = plan_sweep(None, sweep_spec(["comms.default.delay=0.000"]), out=Path(scratch), workers=1,
                         fixed=_fixed("resume"))
        result = run_sweep(one)
        assert result.done == 1 and not result.statuses.get("failed"), result.line
        real = one.runs_dir / "00000"
        meta = json.loads((real / "run.json").read_text())
        plan = plan_sweep(None, _spec("resume"), out=out, workers=1, fixed=_fixed("resume"))
        plan.runs_dir.mkdir(parents=True)
        (plan.directory / "sweep.json").write_text(json.dumps(normalised_json(plan.description()), indent=2,
                                                              sort_keys=True) + "\n")
        for point in plan.points:
            target = plan.runs_dir / f"{point.run:05d}"
            shutil.copytree(real, target)
            scenario = normalised_json(plain_data(plan.scenario(point)))
            own = {**meta, "scenario": scenario, "seed": point.seed, "overrides": plan.overrides_of(point)}
            (target / "run.json").write_text(json.dumps(own, indent=2, sort_keys=True) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    parser.add_argument("--resumable", type=Path, default=None, metavar="DIR",
                        help="the resume case's sweep directory: made there unless it exists, and kept "
                        "(default: a temporary one)")
    parser.add_argument("--child", choices=CASES, help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.out)))
        return
    _warm_synthesis_cache()
    rows: dict[str, list[dict[str, float]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        resumable = args.resumable or Path(tmp) / "resumable"
        if "resume" in args.cases and not resumable.exists():
            started = time.perf_counter()
            _make_resumable(resumable)
            print(f"resume case: {resumable} made in {time.perf_counter() - started:.0f} s", flush=True)
        for case in args.cases:
            for k in range(args.repeat):
                out = resumable if case == "resume" else Path(tmp) / f"{case}-{k}"
                done = subprocess.run([sys.executable, __file__, "--child", case, "--out", str(out)], check=True,
                                      capture_output=True, text=True)
                rows.setdefault(case, []).append(json.loads(done.stdout.splitlines()[-1]))
                if case != "resume":
                    shutil.rmtree(out, ignore_errors=True)
                r = rows[case][-1]
                print(f"{case} #{k + 1}: {r['total']:.2f} s, peak RSS {r['peak_rss']:.0f} MiB", flush=True)
    print(f"\nmedians of {args.repeat} (python {sys.version.split()[0]}, {os.cpu_count()} cores)")
    print("| case | runs | missing | plan_sweep | _found | _design | _preflight | total | peak RSS | +RSS |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for case, measured in rows.items():
        m = {k: statistics.median(r[k] for r in measured) for k in measured[0]}
        print(f"| {case} | {m['points']:.0f} | {m['missing']:.0f} | {m['plan']:.2f} s | {m['found']:.2f} s | "
              f"{m['design']:.2f} s | {m['preflight']:.2f} s | {m['total']:.2f} s | {m['peak_rss']:.0f} MiB | "
              f"{m['rss_growth']:.0f} MiB |")


if __name__ == "__main__":
    main()
