"""The figures of docs/analysis.md, "Predicted delay margin".

    python docs/experiments/delay_margin.py

Prints Markdown tables: the paper's scenario (synthesized and published gains) with the ideal,
model and measured plant responses and the wall times; the inner loops slowed through
``[plant] tilt_ref_bandwidth``; the measured margin's dependence on the describing function's
amplitude; and the python-control cross-check (closed-loop poles at tau = 0, Pade models of
increasing order against the exact margin; the models are built by uavform.controller.margin_pade).
"""

from __future__ import annotations

import time

import numpy as np
from uavform.controller.closed_loop import closed_loop as eq6
from uavform.controller.graph import CommGraph, Edge
from uavform.controller.margin import PlantResponse, axis_loops, delay_margin
from uavform.controller.margin_pade import closed_loop, pade_margin
from uavform.controller.model import DesignWeights
from uavform.orchestrator.analysis.margin_report import margin_report
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.scenario import load_scenario

GAINS = {"synthesized": "synthesize", "published": "paper"}


def cell(m) -> str:
    if not m.stable_at_zero:
        return f"unstable at 0 ({m.unstable_at_zero} roots)"
    if m.margin is None:
        return "none"
    return f"{1000 * m.margin:.2f} ms at {m.omega:.2f} rad/s"


def paper_table() -> None:
    print("| gains | ideal | model | measured | measured points | measurement | report |")
    print("|---|---|---|---|---|---|---|")
    for label, gains in GAINS.items():
        report = margin_report(load_scenario(None, {"synthesis.gains": f'"{gains}"'}))
        meas = report.responses[2]["measurement"]
        print(f"| {label} | " + " | ".join(cell(m) for m in report.margins)
              + f" | {len(meas['points']['omega'])} ({meas['band'][0]:.3g}-{meas['band'][1]:.3g} rad/s)"
              f" | {meas['seconds']:.2f} s | {report.seconds:.2f} s |")
    lag = report.lag_magnitude()
    print(f"\nlag per second of delay: UAVs 1-2 {lag[0]:.4f} m, UAVs 3-6 {lag[2]:.4f} m")


def slowed_table() -> None:
    print("\n| tilt_ref_bandwidth (rad/s) | gains | model | measured |")
    print("|---|---|---|---|")
    for bandwidth in (100, 30, 25, 22, 21, 20, 19, 18, 15, 12):
        for label, gains in GAINS.items():
            scenario = load_scenario(None, {"plant.tilt_ref_bandwidth": str(bandwidth),
                                            "synthesis.gains": f'"{gains}"'})
            report = margin_report(scenario, ("model", "measured"))
            print(f"| {bandwidth} | {label} | " + " | ".join(cell(m) for m in report.margins) + " |")


def amplitude_table() -> None:
    print("\n| amplitude (m/s^2) | measured margin, 20 rad/s filter | 19 rad/s filter |")
    print("|---|---|---|")
    for amplitude in (0.05, 0.2, 1.0, 2.0):
        row = [cell(margin_report(load_scenario(None, {"plant.tilt_ref_bandwidth": str(b)}), ("measured",),
                                  amplitude).margins[0]) for b in (20, 19)]
        print(f"| {amplitude:g} | " + " | ".join(row) + " |")


def control_tables() -> None:
    scenario = load_scenario()
    graph = scenario.graph
    Kr, Kc, _ = flight_gains(scenario)
    loop = axis_loops(graph, Kr, Kc)[0]
    poles = closed_loop(loop, 0.0, 1).poles()
    eigs = np.linalg.eigvals(eq6(graph, DesignWeights.default(2), Kr, Kc).A)
    gap = np.abs(np.sort_complex(np.concatenate([poles, poles])) - np.sort_complex(eigs)).max()
    print(f"\nclosed-loop poles at tau = 0 (python-control) vs numpy eigenvalues of Eq. 6: largest "
          f"difference {gap:.1e} 1/s; spectral abscissa {poles.real.max():.5f} 1/s")

    pair = CommGraph(2, [Edge(1, 2), Edge(2, 1)], [1, 1])
    pair_loop = axis_loops(pair, np.array([[-1.0, -1.0]]), np.array([[-2.0, 0.0]]))[0]
    wf, zeta, T = 20.0, 0.7, 0.0055
    lag = PlantResponse("lag", lambda w: wf**2 / ((1j * w) ** 2 + 2 * zeta * wf * 1j * w + wf**2) * np.exp(-1j * w * T))
    cases = [("two UAVs, double integrator", pair, pair_loop, None, np.array([[-1.0, -1.0]]), np.array([[-2.0, 0.0]]),
              PlantResponse("ideal", lambda w: np.ones_like(w, dtype=complex))),
             ("paper's graph, synthesized gains, 20 rad/s lag + 5.5 ms", graph, loop, (wf, zeta, T), Kr, Kc, lag)]
    for label, g, axis, plant, kr, kc, response in cases:
        started = time.perf_counter()
        exact = delay_margin(g, kr, kc, response)
        seconds = time.perf_counter() - started
        print(f"\n{label}: exact margin {exact.margin:.9f} s at {exact.omega:.6f} rad/s ({1000 * seconds:.1f} ms)")
        print("\n| Pade order | margin (s) | relative error |")
        print("|---|---|---|")
        for order in (1, 2, 3, 4, 6, 8, 10):
            m = pade_margin(axis, order, 0.3 * exact.margin, 2.0 * exact.margin, plant)
            print(f"| {order} | {m:.9f} | {m / exact.margin - 1:+.1e} |")


if __name__ == "__main__":
    paper_table()
    slowed_table()
    amplitude_table()
    control_tables()
