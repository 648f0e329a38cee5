"""The integral-action flights of docs/robustness.md ("Integral action removes it"): the paper
scenario with and without ``controller.integral = true``, 90 s flights from the default starts,
under a 1 m/s^2 east command disturbance, a 5 m/s east wind, the disturbance with a 0.1 s delay
on every link, and calm.

    python docs/experiments/integral_flights.py [--workers W] [--out DIR]

For each flight: every UAV's largest position error over the last 10 s (m), the verdict, the
largest settling time, and gamma of the design.
"""

from __future__ import annotations

import argparse
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

BASE = {"run.duration": "90"}
CASES = {
    "1 m/s^2 east command disturbance": {"disturbances": '[{kind = "command", amplitude = [1, 0, 0]}]'},
    "5 m/s east wind": {"wind.steady": "[5, 0, 0]"},
    "1 m/s^2 and a 0.1 s delay on every link": {"disturbances": '[{kind = "command", amplitude = [1, 0, 0]}]',
                                                 "comms.default.delay": "0.1"},
    "calm": {},
}


def flight(args: tuple[str, bool, str]) -> dict:
    """One flight: its last-10-s errors per UAV, verdict, settling and gamma."""
    from uavform.orchestrator.cosim.gains import flight_gains
    from uavform.orchestrator.runs.run import run_scenario
    from uavform.orchestrator.scenario import load_scenario

    label, integral, out = args
    overrides = {**BASE, **CASES[label], "controller.integral": "true" if integral else "false"}
    scenario = load_scenario(None, overrides)
    _, _, info = flight_gains(scenario)
    outcome = run_scenario(scenario, Path(out) / ("integral" if integral else "plain"), figures=False)
    log = pd.read_csv(outcome.path / "trajectories.csv")
    last = log[log["time"] >= log["time"].max() - 10.0]
    errors = last.groupby("uav")[["ex", "ey"]].apply(lambda g: float(np.hypot(g["ex"], g["ey"]).max()))
    return {"case": label, "integral": integral, "errors": errors.round(6).tolist(), "gamma": info["gamma"],
            "verdict": outcome.line.split(":")[0], "settling": float(outcome.summary["settling_time"].max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    out = args.out or tempfile.mkdtemp(prefix="integral-")
    jobs = [(label, integral, out) for label in CASES for integral in (False, True)]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(flight, jobs))
    print("| case | integral action | largest error per UAV over the last 10 s (m) | verdict | settling (s) | gamma |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {'yes' if r['integral'] else 'no'} | {', '.join(f'{e:.4g}' for e in r['errors'])} | "
              f"{r['verdict']} | {r['settling']:.1f} | {r['gamma']:.3f} |")


if __name__ == "__main__":
    main()
