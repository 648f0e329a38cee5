"""Wall time and real-time factor of the full co-simulation loop (`uavform.orchestrator.master.fly`).

    python benchmarks/cosim.py [--sizes 6 24 96] [--duration 60] [--repeat 1]

N = 6 is the paper's scenario (`load_scenario()`, its gains synthesized as the scenario says).
Other sizes use `formation_graph(N)` (groups of 3: head leader-informed, heads exchange states,
followers receive from their head), one virtual leader per group at the paper's velocity
(1.0, 0.2) m/s, leaders 7 m apart in x, offsets head (0, 0), followers (-1, -1) and (1, -1),
initial positions = planned position at t = 0 shifted by (-2, +0.5) m. Their gains are
synthesized once on the generated graph (clarabel), or the N = 6 gains are reused if that fails.
Links are ideal, signing on, seed 0. Only `fly` is timed (FMU build, synthesis and network set-up
are not); `fly`'s own timers split the wall time into plant, controllers, links and logging.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from uavform.comms.network import CommsNetwork
from uavform.controller.graph import formation_graph
from uavform.controller.law import FormationPlan, LeaderPlan
from uavform.controller.synthesis import synthesize
from uavform.orchestrator.master import fly
from uavform.orchestrator.run import flight_gains
from uavform.orchestrator.scenario import load_scenario
from uavform.plant.fmu_build import build_fmu
from uavform.plant.fmu_runner import ExtractedFMU
from uavform.plant.tiltrotor_fmu import tiltrotor_spec

PHASES = ("plant", "controllers", "links", "logging")
GROUP = 3
VELOCITY = (1.0, 0.2)
SPACING = 7.0
OFFSETS = ((0.0, 0.0), (-1.0, -1.0), (1.0, -1.0))
SHIFT = (-2.0, 0.5)


def paper_case(scenario):
    graph = scenario.graph
    Kr, Kc, info = flight_gains(scenario, graph)
    gains = "paper Eqs. 25-26" if info["source"] != "synthesized" else f"synthesized on paper graph ({info['backend']})"
    plan = scenario.formation
    net_kwargs = scenario.network_kwargs()
    return graph, Kr, Kc, plan, net_kwargs, scenario.initial_positions(), gains


def generated_case(n, fallback, altitude):
    graph = formation_graph(n, GROUP)
    try:
        res = synthesize(graph, solver="clarabel")
        Kr, Kc, gains = res.Kr, res.Kc, f"synthesized on generated graph ({res.solver}, {res.seconds:.1f} s)"
    except Exception as exc:  # noqa: BLE001 - any failure: reuse the paper's gains
        Kr, Kc = fallback
        gains = f"N = 6 gains reused (synthesis failed: {str(exc).splitlines()[0][:80]})"
    n_groups = (n + GROUP - 1) // GROUP
    leaders = tuple(LeaderPlan((SPACING * k, 0.0), VELOCITY) for k in range(n_groups))
    groups = tuple((i - 1) // GROUP + 1 for i in range(1, n + 1))
    offsets = tuple(OFFSETS[(i - 1) % GROUP] for i in range(1, n + 1))
    plan = FormationPlan(offsets, groups, leaders, dimension=2)
    initial = {}
    for i in range(1, n + 1):
        p, _ = leaders[groups[i - 1] - 1].state(0.0)
        initial[i] = (p[0] + offsets[i - 1][0] + SHIFT[0], p[1] + offsets[i - 1][1] + SHIFT[1], altitude)
    net_kwargs = {"graph": graph, "leader_of": {i: groups[i - 1] for i in graph.leader_informed}, "seed": 0}
    return graph, Kr, Kc, plan, net_kwargs, initial, gains


def one_run(fmu, case, duration, step, altitude, max_distance, plant_parameters):
    graph, Kr, Kc, plan, net_kwargs, initial, _ = case
    timers: dict[str, float] = {}
    with CommsNetwork(**net_kwargs) as net:
        start = time.perf_counter()
        flight = fly(fmu, graph, Kr, Kc, plan, net, initial, duration=duration, step=step,
                     altitude=altitude, max_distance=max_distance, plant_parameters=plant_parameters,
                     timers=timers)
        wall = time.perf_counter() - start
    return wall, timers, flight.status


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[6, 24, 96])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()

    scenario = load_scenario()
    plant_parameters = scenario.plant_parameters()
    step, altitude, max_distance = scenario.run.step, scenario.run.altitude, scenario.run.max_distance
    paper = paper_case(scenario)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        fmu_path = build_fmu(tiltrotor_spec(), Path(tmp) / "TiltRotorUAV.fmu")
        with ExtractedFMU(fmu_path) as fmu:
            print(f"co-simulation: {args.duration:g} s simulated, step {step * 1e3:g} ms, ideal links, "
                  f"signing on, seed 0, {args.repeat} repeat(s) (median run)")
            for n in args.sizes:
                case = paper if n == 6 else generated_case(n, (paper[1], paper[2]), altitude)
                label = "paper scenario" if n == 6 else f"formation_graph({n})"
                print(f"N = {n:>3} ({label}, {len(case[0].edges)} edges, {len(case[3].leaders)} leaders): "
                      f"gains {case[6]}", flush=True)
                runs = [one_run(fmu, case, args.duration, step, altitude, max_distance, plant_parameters)
                        for _ in range(args.repeat)]
                runs.sort(key=lambda r: r[0])
                wall, timers, status = runs[(len(runs) - 1) // 2]  # the median run (lower median)
                results[n] = (wall, timers, status)
                print(f"        wall {wall:.2f} s, status {', '.join(sorted({r[2] for r in runs}))}", flush=True)

    sim = args.duration
    print()
    head = (f"{'N':>4}  {'sim s':>6}  {'wall s':>8}  {'x real':>7}  "
            + "  ".join(f"{p + ' s (%)':>18}" for p in PHASES)
            + f"  {'other s':>7}  {'ms/UAV/sim-s':>12}  status")
    print(head)
    print("-" * len(head))
    for n, (wall, timers, status) in results.items():
        cells = "  ".join(f"{timers[p]:>9.2f} ({100 * timers[p] / wall:>4.1f} %)" for p in PHASES)
        other = wall - sum(timers[p] for p in PHASES)
        print(f"{n:>4}  {sim:>6.0f}  {wall:>8.2f}  {sim / wall:>7.1f}  {cells}  {other:>7.2f}  "
              f"{1e3 * wall / (n * sim):>12.2f}  {status}")
    print()
    if 6 in results:
        rtf = sim / results[6][0]
        print(f"target: paper scenario at least 20x faster than real time: "
              f"{'PASS' if rtf >= 20 else 'FAIL'} ({rtf:.1f} x)")
    else:
        print("target: paper scenario at least 20x faster than real time: NOT RUN (no N = 6)")
    if 24 in results and 96 in results:
        ratio = (results[96][0] / 96) / (results[24][0] / 24)
        print(f"target: cost growing no faster than linearly in the number of UAVs for a fixed neighbour "
              f"count: {'PASS' if ratio <= 1.25 else 'FAIL'} (wall/N at 96 / wall/N at 24 = {ratio:.2f}, "
              f"bound 1.25)")
    else:
        print("target: cost growing no faster than linearly in the number of UAVs for a fixed neighbour "
              "count: NOT RUN (needs N = 24 and 96)")


if __name__ == "__main__":
    main()
