"""The integral-action tables of docs/synthesis.md ("Integral action"): Theorem 1 on the error
model with integral action, on the paper's graph, for several integral weights c_q, against the
design without integral action.

    python docs/experiments/integral_action.py [--solver clarabel]

For each design: gamma (the LMI's bound) and the true H-infinity norm, the per-axis gains, the
slowest mode (spectral abscissa, time constant), the largest |lambda|, the smallest damping; the
linear closed loop of Eq. 6 (exact discretisation, 10 ms) after a step disturbance of 0.5 m/s^2
on every UAV's x axis (a steady wind) and after a 1 m offset of every UAV in x at rest (a start
off the plan); the delay margin with the double integrator and with the scenario's plant model
(``uavform margin --plant model``). Unconstrained, for the record, the largest |lambda| the LMI's
optimum runs off to.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import scipy.linalg

from uavform.controller.closed_loop import closed_loop, steady_error
from uavform.controller.constraints import DesignConstraints, pole_figures
from uavform.controller.graph import paper_graph
from uavform.controller.hinf import hinf_norm
from uavform.controller.margin import IDEAL, delay_margin
from uavform.controller.model import DesignWeights
from uavform.controller.synthesis import synthesize

WEIGHTS = (0.1, 0.2, 0.3, 0.5, 1.0)
STEP, DURATION, OMEGA, OFFSET, BAND = 0.01, 120.0, 0.5, 1.0, 0.05


def _settling(t: np.ndarray, err: np.ndarray, band: float) -> float:
    """The time after which every |err| stays within ``band`` (nan: never)."""
    outside = np.flatnonzero(np.abs(err).max(axis=1) > band)
    if outside.size == 0:
        return 0.0
    return math.nan if outside[-1] == len(t) - 1 else float(t[outside[-1] + 1])


def _responses(loop, gain: np.ndarray, weights: DesignWeights, N: int) -> dict:
    """The x position errors of every UAV after the disturbance step and after the offset, and the
    largest command (``u = gain x``) after the offset."""
    n, m = weights.n, weights.m
    p = weights.model.block("p").start  # the first position column of a UAV's state
    size = loop.A.shape[0]
    Phi = scipy.linalg.expm(np.block([[loop.A, loop.B], [np.zeros((loop.B.shape[1], size + loop.B.shape[1]))]]) * STEP)
    F, G = Phi[:size, :size], Phi[:size, size:]
    steps = int(DURATION / STEP)
    t = np.arange(steps + 1) * STEP
    columns = [i * m + p for i in range(N)]  # x position error of each UAV
    omega = np.zeros(N * n)
    omega[0::n] = OMEGA
    out, peak_command = {}, 0.0
    for name, x0, w in (("disturbance", np.zeros(size), omega), ("offset", None, np.zeros(N * n))):
        x = np.zeros(size)
        if x0 is None:
            x[columns] = OFFSET
        trace = np.empty((steps + 1, N))
        trace[0] = x[columns]
        for k in range(steps):
            x = F @ x + G @ w
            trace[k + 1] = x[columns]
            if x0 is None:
                peak_command = max(peak_command, float(np.abs(gain @ x).max()))
        out[name] = (t, trace)
    offset = steady_error(loop, omega)[columns]
    return {"steady_offset": float(np.abs(offset).max()),
            "disturbance_peak": float(np.abs(out["disturbance"][1]).max()),
            "disturbance_settling": _settling(*out["disturbance"], BAND),
            "offset_overshoot": float(max(0.0, -out["offset"][1].min()) / OFFSET),
            "offset_settling": _settling(*out["offset"], BAND * OFFSET), "offset_command": peak_command}


def design(label: str, weights: DesignWeights, constraints: DesignConstraints | None, solver: str,
           model_plant) -> dict:
    graph = paper_graph()
    r = synthesize(graph, weights, solver=solver, constraints=constraints)
    loop = closed_loop(graph, weights, r.Kr, r.Kc)
    figures = pole_figures(loop.A, r.Kr, r.Kc)
    n = weights.n
    idx = [0, n, 2 * n][: weights.m // n]  # x axis: (q,) p, v
    row = {"design": label, "gamma": r.gamma, "hinf": r.certificate.hinf_norm, "passed": r.certificate.passed,
           "Kr": [round(float(r.Kr[0, k]), 4) for k in idx], "Kc": [round(float(r.Kc[0, k]), 4) for k in idx],
           "abscissa": figures["spectral_abscissa"], "time_constant": -1 / figures["spectral_abscissa"],
           "max_frequency": figures["max_frequency"], "min_damping": figures["min_damping"],
           "gain_norm": figures["gain_norm"], "solver": r.solver, "status": r.status}
    gain = np.kron(graph.Theta, r.Kr) + np.kron(graph.L, r.Kc)
    row.update(_responses(loop, gain, weights, graph.N))
    # the H-infinity norm to the paper's z (without the integral rows c_q q~): the same output for every design
    keep = [i * weights.m + k for i in range(graph.N) for k in range(weights.m - 2 * n, weights.m)]
    row["hinf_paper_z"] = hinf_norm(loop.A, loop.B, loop.C[keep], loop.D[keep]).norm
    for name, response in (("ideal", IDEAL), ("model", model_plant)):
        dm = delay_margin(graph, r.Kr, r.Kc, response)
        row[f"margin_{name}"] = ("unstable" if not dm.stable_at_zero else
                                 "none" if dm.margin is None else f"{1000 * dm.margin:.1f} ms")
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solver", default="clarabel")
    args = parser.parse_args()
    from uavform.orchestrator.analysis.margin_report import model_responses
    from uavform.orchestrator.scenario import load_scenario

    model_plant = model_responses(load_scenario())[0]
    disk = DesignConstraints(max_frequency=25.0)
    rows = [design("no integral action (default)", DesignWeights.default(), disk, args.solver, model_plant)]
    for c_q in WEIGHTS:
        rows.append(design(f"integral, c_q = {c_q:g}", DesignWeights.default_integral(2, c_q), disk, args.solver,
                           model_plant))
    rows.append(design("integral, c_q = 0.3, disk 20 rad/s", DesignWeights.default_integral(2, 0.3),
                       DesignConstraints(max_frequency=20.0), args.solver, model_plant))
    print("| design | gamma | true norm (to the paper's z) | Kr (q, p, v) | Kc (q, p, v) | slowest mode (1/s) / "
          "time constant (s) | largest abs(lambda) (rad/s) | smallest damping | steady offset, 0.5 m/s^2 (m) | "
          "peak under it (m) | within 5 cm after (s) | overshoot of a 1 m offset | within 5 cm after (s) | "
          "peak command (m/s^2) | delay margin, ideal / model plant |")
    print("|---" * 15 + "|")
    for r in rows:
        print(f"| {r['design']} | {r['gamma']:.4f} | {r['hinf']:.3f} ({r['hinf_paper_z']:.3f}) | {r['Kr']} | "
              f"{r['Kc']} | {r['abscissa']:.4f} / {r['time_constant']:.1f} | {r['max_frequency']:.2f} | "
              f"{r['min_damping']:.3f} | {r['steady_offset']:.3f} | {r['disturbance_peak']:.3f} | "
              f"{r['disturbance_settling']:.1f} | {100 * r['offset_overshoot']:.0f} % | {r['offset_settling']:.1f} | "
              f"{r['offset_command']:.2f} | {r['margin_ideal']} / {r['margin_model']} |")
    print()
    print("Unconstrained (synthesis.max_frequency = inf):")
    for c_q in WEIGHTS:
        weights = DesignWeights.default_integral(2, c_q)
        r = synthesize(paper_graph(), weights, solver=args.solver)
        f = pole_figures(closed_loop(paper_graph(), weights, r.Kr, r.Kc).A, r.Kr, r.Kc)
        print(f"  c_q = {c_q:g}: gamma {r.gamma:.4f}, largest |lambda| {f['max_frequency']:.0f} rad/s, "
              f"gain norm {f['gain_norm']:.0f}, Kr = {np.round(r.Kr[0, [0, 2, 4]], 1).tolist()}")


if __name__ == "__main__":
    main()
