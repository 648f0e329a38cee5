"""Throughput of the MAVLink network: messages per second through the whole path.

    python benchmarks/comms.py [--repeat 5] [--seconds 2.0] [--sizes 6 100]

Each message goes through pack (pymavlink, MAVLink 2), sign (SHA-256, per-link stream), link
emulation, the delivery queue, sendto() over loopback UDP, recvfrom(), frame and CRC checks,
signature verification, decoding, ENU conversion and the neighbour table: everything
``uavform.comms.network.CommsNetwork`` does in a co-simulation step. The loop is the master's: every
10 ms of simulation time all UAVs and leaders publish (100 Hz), then ``deliver(t)``.

Graphs: N = 6 is the paper's (2 leaders); N = 100 is generated (seeded): every UAV receives from
2 or 3 others, UAVs 1 and 2 receive the two leaders. Configurations: signing on and off, over
ideal links and over impaired ones (20 ms delay, 5 ms jitter, 5 % loss). A "message" is one
accepted MAVLink message (HEARTBEAT, LOCAL_POSITION_NED or POSITION_TARGET_LOCAL_NED) at a
receiver; rates are medians over the repeats of (accepted messages) / (wall time of the loop).
Target: at least 50,000 messages per second of simulated traffic, for the signed configurations
over ideal links (the path the target names); the impaired rows also pay for the emulator.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
import pymavlink

from uavform.comms.emulation import LinkImpairment
from uavform.comms.network import CommsNetwork
from uavform.controller.graph import CommGraph, paper_graph

TARGET = 50_000.0
STEP = 0.01  # s, communication step of the master
IMPAIRED = LinkImpairment(delay=0.02, jitter=0.005, loss=0.05)


def graph(n: int, seed: int = 7) -> tuple[CommGraph, dict[int, int]]:
    """The graph (UAVs 1 and 2 leader-informed) and the leader map: the paper's for n = 6
    (``paper_graph()``), else generated."""
    if n == 6:
        return paper_graph(), {1: 1, 2: 2}
    theta = [1, 1] + [0] * (n - 2)
    rng = np.random.default_rng(seed)
    edges = []
    for i in range(1, n + 1):
        others = [j for j in range(1, n + 1) if j != i]
        for j in rng.choice(others, size=int(rng.integers(2, 4)), replace=False):
            edges.append((i, int(j)))
    return CommGraph(n, edges, theta), {1: 1, 2: 2}


def one_run(n: int, signing: bool, impairment: LinkImpairment, seconds: float) -> tuple[float, int, int]:
    """(wall time s, accepted messages, links) of ``seconds`` of simulated traffic."""
    comm_graph, leader_of = graph(n)
    steps = int(round(seconds / STEP))
    with CommsNetwork(comm_graph, leader_of, seed=1, signing=signing, impairment=impairment) as net:
        positions = [np.array([float(i), 0.5 * i, 10.0]) for i in range(n + 1)]
        velocity = np.array([1.0, 0.2, 0.0])
        start = time.perf_counter()
        for k in range(steps):
            t = k * STEP
            for i in range(1, n + 1):
                net.publish_uav_state(t, i, positions[i], velocity)
            for leader in (1, 2):
                net.publish_leader_state(t, leader, (t, 0.2 * t, 10.0), velocity)
            net.deliver(t)
        wall = time.perf_counter() - start
        records = net.records()
    accepted = sum(link.accepted for link in records.links)
    assert sum(node.bad_packets for node in records.nodes) == 0
    return wall, accepted, len(records.links)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per run")
    parser.add_argument("--sizes", type=int, nargs="+", default=[6, 100])
    args = parser.parse_args()
    print(f"python {sys.version.split()[0]}, pymavlink {pymavlink.__version__}, numpy {np.__version__}")
    print(f"{args.seconds:g} s simulated per run at 100 Hz, {args.repeat} repeats "
          "(configurations interleaved, so that a slow spell of the machine hits all of them); medians")
    configs = [(n, label, impairment, signing)
               for n in args.sizes
               for label, impairment in (("ideal", LinkImpairment()), ("impaired", IMPAIRED))
               for signing in (True, False)]
    for n, _, impairment, signing in configs:
        one_run(n, signing, impairment, 0.2)  # warm-up
    runs: dict[int, list[tuple[float, int, int]]] = {k: [] for k in range(len(configs))}
    for _ in range(args.repeat):
        for k, (n, _, impairment, signing) in enumerate(configs):
            runs[k].append(one_run(n, signing, impairment, args.seconds))
    header = (f"{'N':>4} {'links':>5} {'signing':>7} {'links are':>9} {'msgs/run':>9} "
              f"{'median msgs/s':>13} {'min':>8} {'max':>8} {'us/msg':>7} {'x real time':>11}  target")
    print(header)
    print("-" * len(header))
    worst = float("inf")
    for k, (n, label, _, signing) in enumerate(configs):
        rates = [acc / wall for wall, acc, _ in runs[k]]
        rate = statistics.median(rates)
        wall = statistics.median(w for w, _, _ in runs[k])
        accepted, links = runs[k][0][1], runs[k][0][2]
        counted = signing and label == "ideal"
        if counted:
            worst = min(worst, rate)
        mark = ("PASS" if rate >= TARGET else "FAIL") if counted else "-"
        print(f"{n:>4} {links:>5} {'on' if signing else 'off':>7} {label:>9} {accepted:>9} "
              f"{rate:>13,.0f} {min(rates):>8,.0f} {max(rates):>8,.0f} {1e6 / rate:>7.1f} "
              f"{args.seconds / wall:>11.1f}  {mark}")
    print(f"target (signed, ideal links: pack, sign, send, receive, verify, parse): "
          f"slowest median {worst:,.0f} msgs/s -> {'PASS' if worst >= TARGET else 'FAIL'} "
          f"(>= {TARGET:,.0f} msgs/s)")
    print("impaired rows add the link emulator (comms/emulation.py) and the delivery queue's "
          "reordering; rejected out-of-order packets are not counted as messages")


if __name__ == "__main__":
    main()
