"""The flight-robustness tables of docs/cosim.md: seeded random starts, delay, loss and jitter.

    python docs/experiments/flight_robustness.py [--workers W] [--out DIR]

Every point is a full `uavform run` of the paper's scenario (uavform/scenarios/paper.toml: FMUs,
signed MAVLink over local UDP, 60 s) with `--set` overrides, through the same
`uavform.orchestrator.runs.run.run_scenario`. Prints the Markdown tables; the run directories go to a
temporary directory (or --out).

* starts: seeds 0-19, synthesized and published gains, initial spread 1 m (the default);
* delay: a uniform delay on every link, seed 0; the steady position error is compared with
  the linear prediction of controller/delay.py for the flown gains;
* loss: Bernoulli loss on every link, seeds 0-4;
* jitter: 50 ms delay with 20 ms jitter, seeds 0-4;
* the issue's case: identical starts but UAV 2 0.5 m further east (no spread);
* slow inner loops: the tilt-reference filter at 12-30 rad/s instead of 100 (`[plant]`).
"""

from __future__ import annotations

import argparse
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from uavform.controller.delay import steady_delay_lag
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import load_scenario


def fly(args: tuple[str, dict[str, str], str]) -> dict:
    """One run; returns its summary rows' worst figures and, for a delay, the predicted lag."""
    label, overrides, out = args
    scenario = load_scenario(None, overrides)
    outcome = run_scenario(scenario, Path(out))
    s = outcome.summary
    traj = pd.read_csv(outcome.path / "trajectories.csv")
    last = traj[traj["time"] >= traj["time"].max() - scenario.run.verdict_window]
    steady = last.groupby("uav")[["ex", "ey"]].mean().to_numpy()  # m, ENU
    row = {
        "label": label, "status": outcome.status, "converged": outcome.verdict.converged,
        "reason": outcome.verdict.reason,
        "max_error_window": float(s["max_position_error_window"].max()),
        "command_std": float(s["command_std_window"].max()),
        "peak_share": float(s.loc[s["command_std_window"].idxmax(), "command_peak_share_window"]),
        "limit_cycle_hz": outcome.verdict.limit_cycle_hz,
        "force_sat_after_5s": float(s["force_saturation_fraction_after_5s"].max()),
        "tilt_sat_after_5s": float(s["tilt_saturation_fraction_after_5s"].max()),
        "min_force": float(s["min_force"].min()), "max_force": float(s["max_force"].max()),
        "min_separation": float(s["min_separation"].min()),
        "steady_12": float(np.linalg.norm(steady[:2], axis=1).max()),
        "steady_36": float(np.linalg.norm(steady[2:], axis=1).max()),
    }
    delay = float(overrides.get("comms.default.delay", "0") or 0)
    if delay > 0 and "comms.default.jitter" not in overrides:
        graph = scenario.graph
        Kr, Kc, _ = flight_gains(scenario)
        v = np.array([scenario.formation.leaders[g - 1].velocity for g in scenario.formation.groups])
        lag = np.linalg.norm(steady_delay_lag(graph, Kr, Kc, v, delay), axis=1)
        row["predicted_12"], row["predicted_36"] = float(lag[:2].max()), float(lag[2:].max())
    return row


def jobs(out: str) -> list[tuple[str, dict[str, str], str]]:
    out_list = []
    for gains in ("synthesize", "paper"):
        for seed in range(20):
            out_list.append((f"starts {gains} {seed}", {"seed": str(seed), "synthesis.gains": f'"{gains}"'}, out))
    for gains in ("synthesize", "paper"):
        for delay in (0.0, 0.05, 0.1, 0.2, 0.3, 0.5):
            out_list.append((f"delay {gains} {delay}", {"comms.default.delay": str(delay),
                                                        "synthesis.gains": f'"{gains}"'}, out))
    for loss in (0.2, 0.5, 0.8, 0.9):
        for seed in range(5):
            out_list.append((f"loss {loss} {seed}", {"seed": str(seed), "comms.default.loss": str(loss)}, out))
    for seed in range(5):
        out_list.append((f"jitter {seed}", {"seed": str(seed), "comms.default.delay": "0.05",
                                            "comms.default.jitter": "0.02"}, out))
    uav2_east = "[[-2.0,0.5],[5.5,-0.5],[-3.0,-0.5],[-1.0,-0.5],[4.0,-1.5],[6.0,-1.5]]"
    for gains in ("synthesize", "paper"):
        out_list.append((f"uav2-east {gains}", {"run.initial_positions": uav2_east, "run.initial_spread": "0",
                                                "synthesis.gains": f'"{gains}"'}, out))
    for bandwidth in (12, 15, 20, 30):  # flown whatever the pre-flight check predicts
        out_list.append((f"slow-inner {bandwidth}", {"plant.tilt_ref_bandwidth": str(bandwidth),
                                                     "run.preflight": '"off"'}, out))
    return out_list


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=None)
    parser.add_argument("--only", default=None, help="run only the jobs whose label starts with this")
    args = parser.parse_args()
    out = args.out or tempfile.mkdtemp(prefix="uavform-robustness-")
    todo = [j for j in jobs(out) if args.only is None or j[0].startswith(args.only)]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = pd.DataFrame(list(pool.map(fly, todo)))
    pd.set_option("display.width", 250)
    pd.set_option("display.max_columns", 30)
    pd.set_option("display.max_colwidth", 80)
    print(rows.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    rows.to_csv(Path(out) / "robustness.csv", index=False)
    print(f"runs in {out}")


if __name__ == "__main__":
    main()
