"""The robustness tables of docs/robustness.md: steady wind and disturbance against the linear
prediction, model mismatch (also on one UAV), a gust on one group, Dryden turbulence over seeds,
and a Monte Carlo over the true airframe in a steady wind.

    python docs/experiments/robustness.py [--workers W] [--out DIR] [--samples 50]

Every flight is a full `uavform run` of the paper's scenario (FMUs, signed MAVLink over local
UDP) with `--set` overrides, through `uavform.orchestrator.runs.run.run_scenario`; the Monte
Carlo is a `uavform sweep --sample ...` through the same sweep engine. Prints Markdown tables
and writes the Monte Carlo figure to docs/figures/robustness_monte_carlo.png.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from uavform.controller.closed_loop import closed_loop, steady_error
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import load_scenario

FIGURE = Path(__file__).resolve().parents[1] / "figures" / "robustness_monte_carlo.png"
CALM_STEADY = {"run.duration": "90"}


def fly(args: tuple[str, dict[str, str], str]) -> dict:
    """One run: its verdict, per-UAV summary and the mean error vector over the verdict window."""
    label, overrides, out = args
    scenario = load_scenario(None, overrides)
    outcome = run_scenario(scenario, Path(out), figures=False)
    traj = pd.read_csv(outcome.path / "trajectories.csv")
    window = traj[traj["time"] >= traj["time"].max() - scenario.run.verdict_window - 1e-9]
    mean = window.groupby("uav")[["ex", "ey"]].mean().to_numpy()
    s = outcome.summary
    return {"label": label, "status": outcome.status, "converged": outcome.verdict.converged,
            "reason": outcome.verdict.reason, "mean_error": mean.tolist(),
            "summary": s.to_dict(orient="list")}


def predicted_offsets(overrides: dict[str, str], omega_of) -> np.ndarray:
    """-A^-1 B Omega (Eq. 6) per UAV, (N, 2) m, for the scenario's flight gains; ``omega_of(i,
    parameters)`` the constant Omega (2,) of UAV i."""
    scenario = load_scenario(None, overrides)
    Kr, Kc, _ = flight_gains(scenario)
    loop = closed_loop(scenario.graph, scenario.design_weights(), Kr, Kc)
    omega = np.concatenate([omega_of(i, scenario.plant_parameters(i)) for i in range(1, scenario.graph.N + 1)])
    return steady_error(loop, omega).reshape(scenario.graph.N, 4)[:, :2]


def jobs(out: str) -> list[tuple[str, dict[str, str], str]]:
    turbulence = '{intensity = "moderate", start = 40}'
    return [
        ("wind 5 m/s east", {**CALM_STEADY, "wind.steady": "[5, 0, 0]"}, out),
        ("command 1 m/s^2 east", {**CALM_STEADY, "disturbances": '[{kind = "command", amplitude = [1, 0, 0]}]'}, out),
        ("force 1 m/s^2 east", {**CALM_STEADY, "disturbances": '[{kind = "force", amplitude = [1, 0, 0]}]'}, out),
        ("exact model", {}, out),
        ("mass +20 %", {"plant.mass": "3.0", "plant.assumed.mass": "2.5"}, out),
        ("drag +20 %", {"plant.drag": "0.3", "plant.assumed.drag": "0.25"}, out),
        ("UAV 3 mass +20 %", {"plant.uav.3.mass": "3.0", "plant.uav.3.assumed.mass": "2.5"}, out),
        ("UAV 3 drag x2", {"plant.uav.3.drag": "0.5", "plant.uav.3.assumed.drag": "0.25"}, out),
        ("gust 4 m/s north on group 2", {"run.duration": "80", "wind.gusts":
                                         '[{start = 40, duration = 4, amplitude = [0, 4, 0], uavs = [2, 5, 6]}]'}, out),
        *((f"turbulence moderate seed {seed}", {"run.duration": "140", "seed": str(seed),
                                                "wind.turbulence": turbulence}, out) for seed in range(5)),
    ]


def steady_table(rows: dict[str, dict]) -> None:
    print("| case | UAV | offset east, measured (m) | predicted (m) | error | north, measured (m) |")
    print("|---|---|---|---|---|---|")
    cases = {"wind 5 m/s east": lambda i, p: np.array([p["drag"] / p["mass"] * 5.0, 0.0]),
             "command 1 m/s^2 east": lambda i, p: np.array([1.0, 0.0]),
             "force 1 m/s^2 east": lambda i, p: np.array([1.0, 0.0])}
    for label, omega_of in cases.items():
        row = rows[label]
        overrides = dict(jobs("")[[j[0] for j in jobs("")].index(label)][1])
        predicted = predicted_offsets(overrides, omega_of)
        for i, (measured, expected) in enumerate(zip(row["mean_error"], predicted), start=1):
            print(f"| {label} | {i} | {measured[0]:.4f} | {expected[0]:.4f} | "
                  f"{100 * (measured[0] / expected[0] - 1):+.2f} % | {measured[1]:+.4f} |")


def mismatch_table(rows: dict[str, dict]) -> None:
    print("| case | verdict | steady offset, UAVs 1-2 (cm) | UAVs 3-6 (cm) | settling time (s) |")
    print("|---|---|---|---|---|")
    for label in ("exact model", "mass +20 %", "drag +20 %", "UAV 3 mass +20 %", "UAV 3 drag x2"):
        row = rows[label]
        s = pd.DataFrame(row["summary"])
        offset = 100 * s["steady_offset_window"].to_numpy()
        settle = s["settling_time"].to_numpy()
        verdict = "converged" if row["converged"] else f"not converged ({row['reason'][:60]})"
        print(f"| {label} | {verdict} | {offset[:2].min():.2f}-{offset[:2].max():.2f} | "
              f"{offset[2:].min():.2f}-{offset[2:].max():.2f} | {np.nanmin(settle):.1f}-{np.nanmax(settle):.1f} |")


def disturbed_table(rows: dict[str, dict]) -> None:
    labels = ["gust 4 m/s north on group 2", *(f"turbulence moderate seed {seed}" for seed in range(5))]
    print("| case | " + " | ".join(f"UAV {i} peak / RMS (m)" for i in range(1, 7)) + " |")
    print("|---|" + "---|" * 6)
    for label in labels:
        s = pd.DataFrame(rows[label]["summary"])
        cells = [("-" if np.isnan(p) else f"{p:.3f} / {r:.3f}")
                 for p, r in zip(s["max_position_error_disturbed"], s["rms_position_error_disturbed"])]
        print(f"| {label} | " + " | ".join(cells) + " |")


def monte_carlo(out: Path, samples: int, workers: int) -> None:
    """A sweep over the true mass, drag and tilt-reference bandwidth (the inner loops assume the
    nominal airframe) in a 3 m/s east wind; its offsets and verdicts, and the figure."""
    sweep = out / "monte-carlo"
    command = [sys.executable, "-c", "import sys; from uavform.orchestrator.cli import main; sys.exit(main(sys.argv[1:]))",
               "sweep", "--quiet", "--workers", str(workers),
               "--out", str(sweep), "--name", "mc",
               "--sample", "plant.mass=uniform(2.0, 3.0)", "--sample", "plant.drag=uniform(0.15, 0.35)",
               "--sample", "plant.tilt_ref_bandwidth=uniform(15, 100)", "--samples", str(samples),
               "--set", "wind.steady=[3, 0, 0]", "--set", "plant.assumed.mass=2.5",
               "--set", "plant.assumed.drag=0.25"]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    print(f"\n`uavform sweep` ... exit {done.returncode}: {done.stdout.strip()}")
    summary = pd.read_csv(next(sweep.glob("*/summary.csv")) if not (sweep / "summary.csv").exists()
                          else sweep / "summary.csv")
    offsets = summary["max_steady_offset_window"]
    print(f"\n{len(summary)} samples: {int(summary['converged'].sum())} converged; statuses "
          f"{summary['status'].value_counts().to_dict()}; largest steady offset over the UAVs: median "
          f"{offsets.median():.3f} m, 5-95 % [{offsets.quantile(0.05):.3f}, {offsets.quantile(0.95):.3f}] m, "
          f"range [{offsets.min():.3f}, {offsets.max():.3f}] m")
    reasons = summary.loc[~summary["converged"], "reason"].str.split(":").str[0].value_counts()
    print(f"not converged, by reason: {reasons.to_dict()}")
    predicted = [float(np.abs(predicted_offsets({"plant.mass": str(m), "plant.drag": str(d)},
                                                lambda i, p: np.array([p["drag"] / p["mass"] * 3.0, 0.0]))).max())
                 for m, d in zip(summary["plant.mass"], summary["plant.drag"])]
    summary["predicted"] = predicted
    ok = summary["status"] == "completed"
    ratio = (summary.loc[ok, "max_steady_offset_window"] / summary.loc[ok, "predicted"])
    print(f"measured / predicted largest offset (completed runs): median {ratio.median():.4f}, "
          f"range [{ratio.min():.4f}, {ratio.max():.4f}]")
    figure(summary)


def figure(summary: pd.DataFrame) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    colors = np.where(summary["converged"], "tab:green", np.where(summary["status"] == "completed",
                                                                   "tab:orange", "tab:red"))
    ratio = summary["plant.drag"] / summary["plant.mass"]
    left.scatter(ratio, summary["max_steady_offset_window"], c=colors, s=22)
    line = np.linspace(ratio.min(), ratio.max(), 50)
    slope = (summary["predicted"] / ratio).median()
    left.plot(line, slope * line, "k--", lw=1, label="linear prediction -A^-1 B (c_d/m) w")
    left.set_xlabel("true drag / true mass, c_d / m (1/s)")
    left.set_ylabel("largest steady offset over the UAVs (m)")
    left.legend(fontsize=8)
    left.grid(alpha=0.3)
    right.scatter(summary["plant.tilt_ref_bandwidth"], summary["max_command_std_window"], c=colors, s=22)
    right.set_xlabel("tilt-reference bandwidth (rad/s)")
    right.set_ylabel("largest command std over the verdict window (m/s^2)")
    right.set_yscale("log")
    right.grid(alpha=0.3)
    fig.suptitle(f"Monte Carlo, {len(summary)} Latin-hypercube samples of the true airframe in a 3 m/s east wind "
                 "(green: converged, orange: completed not converged, red: diverged)", fontsize=9)
    fig.tight_layout()
    fig.savefig(FIGURE, dpi=110)
    print(f"figure: {FIGURE}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=None)
    parser.add_argument("--samples", type=int, default=50)
    args = parser.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="robustness-"))
    out.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(args.workers) as pool:
        rows = {r["label"]: r for r in pool.map(fly, jobs(str(out / "runs")))}
    (out / "rows.json").write_text(json.dumps(rows, default=str))
    print("## Steady disturbances\n")
    steady_table(rows)
    print("\n## Model mismatch\n")
    mismatch_table(rows)
    print("\n## Gust and turbulence (from their start)\n")
    disturbed_table(rows)
    monte_carlo(out, args.samples, args.workers)


if __name__ == "__main__":
    main()
