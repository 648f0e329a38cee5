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
from uavform.controller.model import error_model
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import load_scenario

FIGURE = Path(__file__).resolve().parents[1] / "figures" / "robustness_monte_carlo.png"
CALM_STEADY = {"run.duration": "90"}
#: The true airframe against the inner loops' model (all UAVs, or UAV 3 alone).
MISMATCH = {
    "exact model": {},
    "mass +20 %": {"plant.mass": "3.0", "plant.assumed.mass": "2.5"},
    "drag +20 %": {"plant.drag": "0.3", "plant.assumed.drag": "0.25"},
    "UAV 3 mass +20 %": {"plant.uav.3.mass": "3.0", "plant.uav.3.assumed.mass": "2.5"},
    "UAV 3 drag x2": {"plant.uav.3.drag": "0.5", "plant.uav.3.assumed.drag": "0.25"},
}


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
    """The steady error of Eq. 6 per UAV, (N, 2) m, for the scenario's flight gains:
    ``0 = A_g xi~ + B Omega`` with ``omega_of(i, parameters)`` UAV i's constant Omega (2,) and
    A_g the closed loop whose UAV i realises ``g_i = m_assumed / m`` of its command (a heavier
    airframe than its inner loops believe scales the law's gain): ``u_i`` -> ``g_i u_i``."""
    scenario = load_scenario(None, overrides)
    Kr, Kc, _ = flight_gains(scenario)
    uavs = range(1, scenario.graph.N + 1)
    g = np.array([scenario.plant_parameters(i)["assumed_mass"] / scenario.plant_parameters(i)["mass"] for i in uavs])
    loop = closed_loop(scenario.graph, scenario.design_weights(), Kr, Kc)
    A, B, _ = error_model(2)
    G = np.diag(g)
    scaled = np.kron(np.eye(len(g)), A) + np.kron(G @ scenario.graph.Theta, B @ Kr) + np.kron(G @ scenario.graph.L, B @ Kc)
    omega = np.concatenate([omega_of(i, scenario.plant_parameters(i)) for i in uavs])
    shifted = type(loop)(A=scaled, B=loop.B, C=loop.C, D=loop.D)
    return steady_error(shifted, omega).reshape(scenario.graph.N, 4)[:, :2]


def airframe_omega(wind: np.ndarray, velocity: np.ndarray):
    """UAV i's unmodelled acceleration at the steady state (m/s^2, ENU x, y): the drag on the
    air-relative velocity against the inner loops' compensation of the ground velocity v,
    ``(c_d w - (c_d - c_d,assumed) v) / m``."""
    return lambda i, p: (p["drag"] * wind - (p["drag"] - p["assumed_drag"]) * velocity) / p["mass"]


def jobs(out: str) -> list[tuple[str, dict[str, str], str]]:
    turbulence = '{intensity = "moderate", start = 40}'
    return [
        ("wind 5 m/s east", {**CALM_STEADY, "wind.steady": "[5, 0, 0]"}, out),
        ("command 1 m/s^2 east", {**CALM_STEADY, "disturbances": '[{kind = "command", amplitude = [1, 0, 0]}]'}, out),
        ("force 1 m/s^2 east", {**CALM_STEADY, "disturbances": '[{kind = "force", amplitude = [1, 0, 0]}]'}, out),
        *((label, {**CALM_STEADY, **overrides}, out) for label, overrides in MISMATCH.items()),
        ("gust 4 m/s north on group 2", {"run.duration": "80", "wind.gusts":
                                         '[{start = 40, duration = 4, amplitude = [0, 4, 0], uavs = [2, 5, 6]}]'}, out),
        *((f"turbulence moderate seed {seed}", {"run.duration": "140", "seed": str(seed),
                                                "wind.turbulence": turbulence}, out) for seed in range(5)),
    ]


def steady_table(rows: dict[str, dict]) -> None:
    print("| case | UAV | offset east, measured (m) | predicted (m) | error | north, measured (m) |")
    print("|---|---|---|---|---|---|")
    cases = {"wind 5 m/s east": airframe_omega(np.array([5.0, 0.0]), np.array([1.0, 0.2])),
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
    """Offsets against -A^-1 B Omega with the unmodelled acceleration Omega_i = -((c_d,i -
    c_d,i assumed) / m_i) v at the leaders' velocity v (a mass error is a gain: no offset)."""
    print("| case | verdict | steady offset, UAVs 1-2 (cm) | UAVs 3-6 (cm) | predicted 1-2 / 3-6 (cm) "
          "| settling time (s) | UAV 3: offset (cm), settling (s) |")
    print("|---|---|---|---|---|---|---|")
    velocity = np.array([1.0, 0.2])
    for label, overrides in MISMATCH.items():
        row = rows[label]
        s = pd.DataFrame(row["summary"])
        offset = 100 * s["steady_offset_window"].to_numpy()
        settle = s["settling_time"].to_numpy()
        predicted = 100 * np.linalg.norm(predicted_offsets(
            {**CALM_STEADY, **overrides}, airframe_omega(np.zeros(2), velocity)), axis=1)
        verdict = "converged" if row["converged"] else f"not converged ({row['reason'][:70]})"
        print(f"| {label} | {verdict} | {offset[:2].min():.2f}-{offset[:2].max():.2f} | "
              f"{offset[2:].min():.2f}-{offset[2:].max():.2f} | {predicted[:2].max():.2f} / "
              f"{predicted[2:].min():.2f}-{predicted[2:].max():.2f} | {np.nanmin(settle):.1f}-{np.nanmax(settle):.1f} "
              f"| {offset[2]:.2f}, {settle[2]:.1f} |")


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
    nominal airframe) in a 3 m/s east wind, 90 s; its offsets against the prediction, what each
    run ended as, and the figure."""
    sweep = out / "monte-carlo"
    fixed = {"wind.steady": "[3, 0, 0]", "plant.assumed.mass": "2.5", "plant.assumed.drag": "0.25",
             "run.duration": "90", "run.preflight": '"off"'}  # off: the slow inner loops are flown too
    command = [sys.executable, "-c", "import sys; from uavform.orchestrator.cli import main; sys.exit(main(sys.argv[1:]))",
               "sweep", "--quiet", "--workers", str(workers), "--out", str(sweep), "--name", "mc",
               "--sample", "plant.mass=uniform(2.0, 3.0)", "--sample", "plant.drag=uniform(0.15, 0.35)",
               "--sample", "plant.tilt_ref_bandwidth=uniform(15, 100)", "--samples", str(samples),
               *(x for k, v in fixed.items() for x in ("--set", f"{k}={v}"))]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    print(f"\n`uavform sweep` (--samples {samples}, Latin hypercube, sample seed 0): exit {done.returncode}: "
          f"{done.stdout.strip()}")
    summary = pd.read_csv(sweep / "mc" / "summary.csv")
    cycling = summary["limit_cycle_hz"].notna()
    diverged = summary["status"] != "completed"
    summary["ended"] = np.where(diverged, "diverged", np.where(cycling, "limit cycle",
                                np.where(summary["converged"], "converged", "steady offset")))
    print(f"\n{len(summary)} samples, ended as: {summary['ended'].value_counts().to_dict()}")
    for _, row in summary[cycling].iterrows():
        print(f"  limit cycle at {row['limit_cycle_hz']:.2f} Hz: tilt_ref_bandwidth {row['plant.tilt_ref_bandwidth']:.1f} "
              f"rad/s, command std {row['max_command_std_window']:.2f} m/s^2")
    offsets = summary.loc[~cycling & ~diverged, "max_steady_offset_window"]
    print(f"largest steady offset over the UAVs (steady runs): median {offsets.median():.3f} m, 5-95 % "
          f"[{offsets.quantile(0.05):.3f}, {offsets.quantile(0.95):.3f}] m, range [{offsets.min():.3f}, {offsets.max():.3f}] m")
    summary["predicted"] = [  # each sample's own design: the default pole region follows its bandwidth
        float(np.linalg.norm(predicted_offsets({**fixed, "plant.mass": str(m), "plant.drag": str(d),
                                                "plant.tilt_ref_bandwidth": str(b)},
                                               airframe_omega(np.array([3.0, 0.0]), np.array([1.0, 0.2]))),
                             axis=1).max())
        for m, d, b in zip(summary["plant.mass"], summary["plant.drag"], summary["plant.tilt_ref_bandwidth"])]
    steady = ~cycling & ~diverged
    ratio = summary.loc[steady, "max_steady_offset_window"] / summary.loc[steady, "predicted"]
    print(f"measured / predicted largest offset (steady runs): median {ratio.median():.4f}, "
          f"range [{ratio.min():.4f}, {ratio.max():.4f}]")
    figure(summary)


def figure(summary: pd.DataFrame) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"converged": "tab:green", "steady offset": "tab:blue", "limit cycle": "tab:orange",
               "diverged": "tab:red"}
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    for ended, part in summary.groupby("ended"):
        left.scatter(part["predicted"], part["max_steady_offset_window"], s=22, c=colours[ended], label=ended)
        right.scatter(part["plant.tilt_ref_bandwidth"], part["max_command_std_window"], s=22, c=colours[ended],
                      label=ended)
    line = np.linspace(summary["predicted"].min(), summary["predicted"].max(), 2)
    left.plot(line, line, "k--", lw=1, label="measured = predicted")
    left.set_xlabel("predicted largest steady offset, -A_g^-1 B Omega (m)")
    left.set_ylabel("measured largest steady offset over the UAVs (m)")
    left.legend(fontsize=8)
    left.grid(alpha=0.3)
    right.set_xlabel("tilt-reference bandwidth (rad/s)")
    right.set_ylabel("largest command std, verdict window (m/s^2)")
    right.set_yscale("log")
    right.legend(fontsize=8)
    right.grid(alpha=0.3)
    fig.suptitle(f"Monte Carlo: {len(summary)} Latin-hypercube samples of the true mass (2-3 kg), drag (0.15-0.35 "
                 "N.s/m) and tilt-reference bandwidth (15-100 rad/s); inner loops assume 2.5 kg, 0.25 N.s/m; "
                 "3 m/s east wind", fontsize=8)
    fig.tight_layout()
    fig.savefig(FIGURE, dpi=110)
    plt.close(fig)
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
