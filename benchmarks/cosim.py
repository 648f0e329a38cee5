"""Wall time and real-time factor of the full co-simulation loop (`uavform.orchestrator.cosim.master.fly`).

    python benchmarks/cosim.py [--sizes 6 24 96] [--duration 60] [--repeat 1]
    python benchmarks/cosim.py --wind [--duration 60] [--repeat 5]

N = 6 is the paper's scenario (`load_scenario()`, its gains synthesized as the scenario says).
Other sizes use `formation_graph(N)` (groups of 3: head leader-informed, heads exchange states,
followers receive from their head), one virtual leader per group at the paper's velocity
(1.0, 0.2) m/s, leaders 7 m apart in x, offsets head (0, 0), followers (-1, -1) and (1, -1),
initial positions = planned position at t = 0 shifted by (-2, +0.5) m. Their gains are
synthesized once on the generated graph (clarabel), or the N = 6 gains are reused if that fails.
Links are ideal, signing on, seed 0. The flight is fed as `uavform run` feeds it: per-receiver
tlogs, the ground-station stream to gcs.tlog, and the log rows to the streaming summary and a
trajectories.csv writer (all in a temporary directory). Only `fly` is timed (FMU build,
synthesis and network set-up are not); `fly`'s own timers split the wall time into plant,
controllers, links, logging and ground (the ground-station stream).

The log sink's own work (the streaming summary and the trajectories.csv text, which `uavform
run` books as results, `results_streamed` in run.json) is timed apart as `results`; `loop` is
the wall time without it: the co-simulation proper.

In the same process and run, before each flight, two bare loops step the same FMU with the same
parameters, one instance per UAV, over the same steps, doing only what the plant phase must:
set the commanded inputs, step, read the logged outputs. `bare` goes through `PlantInstance`
(raw ctypes calls on preallocated buffers, the layer the master uses: nearly the FMU's own C
time); `bare FMPy` through FMPy's `FMU2Slave.setReal/doStep/getReal` (the reference of the
issue's first measurement, benchmarks/plant.py before the raw calls). Target 1 is loop / bare
at most 2.5 (the other ratios are printed too); target 2 is the cost per UAV per simulated
second at the largest N against that at N = 6 (at most 1.2, and the largest N faster than real
time).

``--wind``: the paper scenario flown calm and in moderate Dryden turbulence (one field per UAV,
the heavier case) with two 1-cosine gusts, alternately, ``--repeat`` times each; the medians of
the wall times and their ratio (target 3: at most 1.10, turbulence and gusts cost at most 10 %).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import socket
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy.fmi2 import FMU2Slave

from uavform.comms.ground_station import GroundStationStream
from uavform.comms.network import CommsNetwork
from uavform.comms.tlog import TlogWriter
from uavform.controller.graph import formation_graph
from uavform.controller.law import FormationPlan, LeaderPlan
from uavform.controller.synthesis import synthesize
from uavform.orchestrator.cosim.columns import COMMANDS, PLANT_OUTPUTS
from uavform.orchestrator.cosim.master import fly
from uavform.orchestrator.runs.verdict import Criterion
from uavform.orchestrator.runs.statistics import Limits, StreamingSummary
from uavform.orchestrator.runs.csv_files import TrajectoryWriter
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.scenario import load_scenario
from uavform.plant.fmu_build import build_fmu
from uavform.plant.fmu_runner import ExtractedFMU, PlantInstance
from uavform.plant.tiltrotor_fmu import tiltrotor_spec

PHASES = ("plant", "controllers", "links", "logging", "ground", "results")  # results: part of logging
GROUP = 3
VELOCITY = (1.0, 0.2)
SPACING = 7.0
OFFSETS = ((0.0, 0.0), (-1.0, -1.0), (1.0, -1.0))
SHIFT = (-2.0, 0.5)


def paper_case(scenario):
    graph = scenario.graph
    Kr, Kc, info = flight_gains(scenario)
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


def bare_run(fmu, case, duration, step, altitude, plant_parameters):
    """Wall time (s) of stepping one FMU instance per UAV over the flight's steps: set the
    commanded inputs, step, read the logged outputs; nothing else. Through PlantInstance's
    calls bound to preallocated rows, as the master makes them."""
    graph, _, _, plan, _, initial, _ = case
    n = plan.dimension
    outputs, inputs = np.zeros((graph.N, len(PLANT_OUTPUTS))), np.zeros((graph.N, n))
    uavs, reads, writes = [], [], []
    for i in range(1, graph.N + 1):
        x0, y0, z0 = initial[i]
        uav = PlantInstance(fmu, f"uav{i}", {**plant_parameters, "x0": x0, "y0": y0, "z0": z0},
                            {"z_ref": altitude if n == 2 else z0, "az_cmd": 0.0})
        uavs.append(uav)
        reads.append(uav.output_reader(PLANT_OUTPUTS, outputs[i - 1]))
        writes.append(uav.input_writer(COMMANDS[:n], inputs[i - 1]))

    def advance(k: int) -> None:
        for write, uav in zip(writes, uavs):
            write()
            uav.step(step)

    wall = _timed_lockstep(int(round(duration / step)), reads, advance)
    for uav in uavs:
        uav.close()
    return wall


def bare_fmpy_run(fmu, case, duration, step, altitude, plant_parameters):
    """As :func:`bare_run`, through FMPy's own ``FMU2Slave`` calls (setReal, doStep, getReal)."""
    graph, _, _, plan, _, initial, _ = case
    n = plan.dimension
    md = fmu.model_description
    in_vr = [fmu.vr[name] for name in COMMANDS[:n]]
    out_vr = [fmu.vr[name] for name in PLANT_OUTPUTS]
    zeros = [0.0] * n
    slaves = []
    for i in range(1, graph.N + 1):
        slave = FMU2Slave(guid=md.guid, unzipDirectory=str(fmu.directory),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"bare{i}")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        x0, y0, z0 = initial[i]
        start = {**plant_parameters, "x0": x0, "y0": y0, "z0": z0, "z_ref": altitude if n == 2 else z0, "az_cmd": 0.0}
        slave.setReal([fmu.vr[name] for name in start], [float(v) for v in start.values()])
        slave.exitInitializationMode()
        slaves.append(slave)

    def advance(k: int) -> None:
        for slave in slaves:
            slave.setReal(in_vr, zeros)
            slave.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)

    wall = _timed_lockstep(int(round(duration / step)), [lambda s=s: s.getReal(out_vr) for s in slaves], advance)
    for slave in slaves:
        slave.terminate()
        slave.freeInstance()
    return wall


def _timed_lockstep(n_steps: int, reads, advance) -> float:
    """Wall time (s) of the master's order without anything else: at each of the ``n_steps + 1``
    communication points read every instance (``reads``), then, but after the last, advance
    them all (``advance(k)``: set the inputs and step)."""
    started = time.perf_counter()
    for k in range(n_steps + 1):
        for read in reads:
            read()
        if k == n_steps:
            break
        advance(k)
    return time.perf_counter() - started


def one_run(fmu, case, duration, step, altitude, max_distance, plant_parameters, scenario, **weather):
    """(wall s, timers, status) of one flight fed as `uavform run` feeds it (tlogs, gcs.tlog,
    streaming summary, trajectories.csv), in a temporary directory."""
    graph, Kr, Kc, plan, net_kwargs, initial, _ = case
    timers: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as out:
        folder = Path(out)
        summary = StreamingSummary(dimension=plan.dimension, criterion=Criterion.of(scenario.run),
                                   limits=Limits(force=scenario.saturation.propeller_force,
                                                 tilt=plant_parameters["tilt_ref_limit"]))
        writer = TrajectoryWriter(folder / "trajectories.csv")

        def log_sink(rows):
            started = time.perf_counter()
            summary(rows)
            writer(rows)
            timers["results"] = timers.get("results", 0.0) + time.perf_counter() - started

        ground = GroundStationStream(range(1, graph.N + 1), [TlogWriter(folder / "gcs.tlog")],
                                     origin=scenario.origin)
        with CommsNetwork(**net_kwargs, tlog_dir=folder / "tlogs") as net:
            start = time.perf_counter()
            flight = fly(fmu, graph, Kr, Kc, plan, net, initial, duration=duration, step=step,
                         altitude=altitude, max_distance=max_distance, plant_parameters=plant_parameters,
                         timers=timers, log_sink=log_sink, mirror=ground.publish, **weather)
            wall = time.perf_counter() - start
            timers["datagrams"] = float(sum(link.delivered for link in net.records().links))
        ground.close()
        writer.close()
    return wall, timers, flight.status


def links_floor(datagrams: int) -> float:
    """Wall time (s) of what no implementation of the links can skip, for ``datagrams`` signed
    MAVLink-sized datagrams over loopback: sign (sha256 of key + frame), sendto, recv, verify
    (sha256 again); no header, CRC, counters, tlog or neighbour table."""
    key, frame = os.urandom(32), os.urandom(40)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sender.bind(("127.0.0.1", 0))
        receiver.bind(("127.0.0.1", 0))
        address, sha256 = receiver.getsockname(), hashlib.sha256
        started = time.perf_counter()
        for _ in range(datagrams):
            sender.sendto(frame + sha256(key + frame).digest()[:6], address)
            data = receiver.recv(512)
            if sha256(key + data[:-6]).digest()[:6] != data[-6:]:
                raise RuntimeError("signature mismatch on loopback")
        return time.perf_counter() - started
    finally:
        sender.close()
        receiver.close()


def wind_cost(duration: float, repeat: int) -> None:
    """Target 3: the paper scenario calm against turbulence and gusts (module docstring)."""
    windy = load_scenario(None, {"wind.turbulence": '{intensity = "moderate", correlated = false}',
                                 "wind.gusts": '[{start = 10, duration = 4, amplitude = [0, 4, 0], uavs = [2, 5, 6]},'
                                               ' {start = 30, duration = 8, amplitude = [3, 0, 0]}]'})
    weather = {"wind": windy.wind.steady, "gusts": windy.wind.gusts, "turbulence": windy.wind.turbulence,
               "seed": windy.seed}
    scenario = load_scenario()
    plant_parameters = scenario.plant_parameters()
    step, altitude, max_distance = scenario.run.step, scenario.run.altitude, scenario.run.max_distance
    case = paper_case(scenario)
    walls: dict[str, list[float]] = {"calm": [], "turbulence and gusts": []}
    with tempfile.TemporaryDirectory() as tmp:
        fmu_path = build_fmu(tiltrotor_spec(), Path(tmp) / "TiltRotorUAV.fmu")
        with ExtractedFMU(fmu_path) as fmu:
            for _ in range(repeat):  # alternately, so that a change of the host's load hits both
                for label, extra in (("calm", {}), ("turbulence and gusts", weather)):
                    wall, _, status = one_run(fmu, case, duration, step, altitude, max_distance, plant_parameters,
                                              scenario, **extra)
                    walls[label].append(wall)
                    print(f"{label:>22}: wall {wall:.2f} s ({status})", flush=True)
    calm, windy_wall = (float(np.median(walls[k])) for k in walls)
    ratio = windy_wall / calm
    print(f"\npaper scenario, {duration:g} s simulated, {repeat} runs each (medians): calm {calm:.2f} s, "
          f"turbulence and gusts {windy_wall:.2f} s, ratio {ratio:.3f}")
    print(f"target 3: turbulence and gusts cost at most 10 % more: {'PASS' if ratio <= 1.10 else 'FAIL'} ({ratio:.3f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[6, 24, 96])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--repeat", type=int, default=None, help="runs per case (default 1; --wind: 5)")
    parser.add_argument("--wind", action="store_true", help="target 3 only: the cost of turbulence and gusts")
    args = parser.parse_args()
    if args.wind:
        wind_cost(args.duration, args.repeat or 5)
        return
    args.repeat = args.repeat or 1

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
                runs = []
                for _ in range(args.repeat):
                    bare = bare_run(fmu, case, args.duration, step, altitude, plant_parameters)
                    bare_fmpy = bare_fmpy_run(fmu, case, args.duration, step, altitude, plant_parameters)
                    wall, timers, status = one_run(fmu, case, args.duration, step, altitude, max_distance,
                                                   plant_parameters, scenario)
                    timers["links floor"] = links_floor(int(timers["datagrams"]))
                    runs.append((wall, timers, status, bare, bare_fmpy))
                runs.sort(key=lambda r: (r[0] - r[1].get("results", 0.0)) / r[3])
                results[n] = runs[(len(runs) - 1) // 2]  # the median loop ratio (lower median)
                wall, timers, _, bare, bare_fmpy = results[n]
                loop = wall - timers.get("results", 0.0)
                print(f"        wall {wall:.2f} s, loop {loop:.2f} s, bare {bare:.2f} s, bare FMPy {bare_fmpy:.2f} s, "
                      f"loop / bare {loop / bare:.2f}, status {', '.join(sorted({r[2] for r in runs}))}", flush=True)

    sim = args.duration
    print()
    head = (f"{'N':>4}  {'sim s':>6}  {'wall s':>7}  {'x real':>6}  {'loop s':>6}  {'bare s':>6}  {'FMPy s':>6}  "
            f"{'loop/bare':>9}  {'wall/bare':>9}  {'loop/FMPy':>9}  "
            + "  ".join(f"{p + ' s (%)':>17}" for p in PHASES)
            + f"  {'other s':>7}  {'ms/UAV/sim-s':>12}  status")
    print(head)
    print("-" * len(head))
    for n, (wall, timers, status, bare, bare_fmpy) in results.items():
        loop = wall - timers.get("results", 0.0)
        cells = "  ".join(f"{timers.get(p, 0.0):>8.2f} ({100 * timers.get(p, 0.0) / wall:>4.1f} %)" for p in PHASES)
        other = wall - sum(timers.get(p, 0.0) for p in PHASES if p != "results")
        print(f"{n:>4}  {sim:>6.0f}  {wall:>7.2f}  {sim / wall:>6.1f}  {loop:>6.2f}  {bare:>6.2f}  {bare_fmpy:>6.2f}  "
              f"{loop / bare:>9.2f}  {wall / bare:>9.2f}  {loop / bare_fmpy:>9.2f}  {cells}  "
              f"{other:>7.2f}  {1e3 * wall / (n * sim):>12.2f}  {status}")
    print("(results = the log sink: streaming summary and trajectories.csv text, part of logging; loop = wall - results)")
    for n, (wall, timers, _, bare, _) in results.items():
        print(f"N = {n}: {timers['datagrams']:.0f} datagrams; links {timers['links']:.2f} s against a floor of "
              f"{timers['links floor']:.2f} s ({1e6 * timers['links floor'] / timers['datagrams']:.1f} us each: sign, "
              f"sendto, recv, verify, nothing else); a loop of bare stepping plus that floor would be "
              f"{(bare + timers['links floor']) / bare:.2f} x bare")
        # What target 1 needs besides the links: the loop with the links at that floor.
        rest = wall - timers.get("results", 0.0) - timers["links"]
        print(f"        the loop with the links at that floor would be {(rest + timers['links floor']) / bare:.2f} x bare "
              f"(plant {timers['plant'] / bare:.2f}, controllers {timers['controllers'] / bare:.2f}, logging "
              f"{(timers['logging'] - timers.get('results', 0.0)) / bare:.2f}, ground {timers['ground'] / bare:.2f} x bare)")
    print()
    for n, (wall, timers, _, bare, bare_fmpy) in results.items():
        ratio = (wall - timers.get("results", 0.0)) / bare
        print(f"target 1: N = {n}: flight loop / bare FMU stepping (same process) at most 2.5: "
              f"{'PASS' if ratio <= 2.5 else 'FAIL'} ({ratio:.2f}; with the results streamed {wall / bare:.2f}; "
              f"against FMPy's own calls {ratio * bare / bare_fmpy:.2f})")
    big = max(results)
    if 6 in results and big > 6:
        per_uav = {n: results[n][0] / (n * sim) for n in (6, big)}
        ratio = per_uav[big] / per_uav[6]
        rtf = sim / results[big][0]
        print(f"target 2: cost per UAV per sim-s at N = {big} at most 1.2x that at N = 6: "
              f"{'PASS' if ratio <= 1.2 else 'FAIL'} ({ratio:.2f}); N = {big} faster than real time: "
              f"{'PASS' if rtf > 1 else 'FAIL'} ({rtf:.2f} x)")
    else:
        print("target 2: NOT RUN (needs N = 6 and a larger N)")


if __name__ == "__main__":
    main()
