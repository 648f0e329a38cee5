"""Genuine datagrams lost by the OS (not by the emulated links) are never silent.

Issue 9, item 3: a flood of one-byte datagrams to a UAV's port made the kernel drop genuine
datagrams (its receive queue was full) and nothing said so. The network knows every datagram it
sent in a ``deliver`` call; whatever did not arrive in that call is counted per link
(``lost_by_os``), the kernel's own drop counter of the socket is read (``socket_drops``), a
warning is logged, and a run with such losses is not converged: its results are not the
scenario's. Real sockets and a real flood throughout.
"""

from __future__ import annotations

import json
import logging
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest

from uavform.comms.messages import NodeId
from uavform.comms.network import CommsNetwork
from uavform.comms.records import CommsRecords
from uavform.orchestrator.runs.verdict import Criterion, verdict
from uavform.orchestrator.runs.statistics import Limits, summary_table

NOTE = "genuine datagrams were lost by the OS (not by the emulated links): the results are not the scenario's"


def udp_rcvbuf_errors() -> int:
    """RcvbufErrors of /proc/net/snmp (this network namespace, all sockets)."""
    lines = [line.split() for line in Path("/proc/net/snmp").read_text().splitlines() if line.startswith("Udp:")]
    return int(dict(zip(lines[0][1:], lines[1][1:]))["RcvbufErrors"])


@pytest.fixture
def lossy_records(paper_graph, paper_leaders, publish_all) -> Callable[[pytest.LogCaptureFixture], CommsRecords]:
    """``lossy_records(caplog)``: the records of a real loss in the paper's network, 8 kB receive
    queues (about 9 small datagrams) and 40 steps delivered at once (in the test's own phase, so
    that ``caplog`` holds its warnings)."""

    def records(caplog: pytest.LogCaptureFixture) -> CommsRecords:
        with (caplog.at_level(logging.WARNING, logger="uavform.comms"),
              CommsNetwork(paper_graph, paper_leaders, seed=1, receive_buffer=4096) as net):
            for k in range(40):
                t = publish_all(net, k, deliver=False)
            started = time.monotonic()
            net.deliver(t)
            assert time.monotonic() - started < 0.5  # the kernel's counter ends the wait at once
            view = net.view(1, t)[NodeId.uav(2)]
            assert view.sampling_time < t  # the newest states never arrived
            return net.records()

    return records


def test_datagrams_dropped_by_the_kernel_are_counted_per_link(caplog: pytest.LogCaptureFixture, lossy_records) -> None:
    rec = lossy_records(caplog)
    for link in rec.links:
        assert link.delivered == 41  # 40 states + 1 heartbeat, all sent in one deliver call
        assert link.lost_by_os > 0 and link.accepted + link.lost_by_os == link.delivered
    for node in rec.nodes:
        if node.node.startswith("uav"):
            in_links = [lk for lk in rec.links if lk.receiver == node.node]
            assert node.lost_by_os == sum(lk.lost_by_os for lk in in_links)
            assert node.socket_drops == node.lost_by_os  # the kernel agrees: nothing else was sent
    total = sum(lk.lost_by_os for lk in rec.links)
    assert rec.os_losses()["lost_by_os"] == total
    assert rec.os_losses()["by_link"]["uav2->uav1"] == rec.link("uav2", "uav1").lost_by_os
    warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert any("receive buffer" in w and "less than" in w for w in warnings), warnings
    assert any("lost by the OS" in w for w in warnings), warnings


def test_a_flood_of_a_uav_port_never_loses_genuine_datagrams_silently(
    caplog: pytest.LogCaptureFixture, paper_graph, paper_leaders, publish_all
) -> None:
    caplog.set_level(logging.WARNING, logger="uavform.comms")
    with CommsNetwork(paper_graph, paper_leaders, seed=1) as net:
        target = net.address(1)
        stop, sent = threading.Event(), [0]

        def flood() -> None:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            deadline = time.monotonic() + 5.0
            while not stop.is_set() and time.monotonic() < deadline and sent[0] < 300_000:
                for _ in range(500):
                    try:
                        sock.sendto(b"\x00", target)
                    except OSError:
                        pass
                sent[0] += 500
            sock.close()

        errors_before = udp_rcvbuf_errors()
        thread = threading.Thread(target=flood, daemon=True)
        thread.start()
        deadline = time.monotonic() + 2.0
        while sent[0] < 10_000 and time.monotonic() < deadline:
            time.sleep(0.001)
        stale, started = 0, time.monotonic()
        for k in range(100):
            t = publish_all(net, k)
            state = net.view(1, t).get(NodeId.uav(2))
            stale += state is None or abs(state.sampling_time - t) > 1e-9
        wall = time.monotonic() - started
        stop.set()
        thread.join(timeout=10.0)
        assert not thread.is_alive()
        errors_after = udp_rcvbuf_errors()
        rec = net.records()
    node = rec.node("uav1")
    assert sent[0] >= 10_000 and node.foreign_datagrams > 0 and wall < 10.0
    assert getattr(node, "socket_drops", None) is not None  # the kernel's drop counter is read
    lost = 0
    for sender in ("uav2", "leader1"):
        link = rec.link(sender, "uav1")
        link_lost = getattr(link, "lost_by_os", 0)
        # Every genuine datagram was accepted, or it is reported as lost by the OS.
        assert link.accepted + link_lost == link.delivered, (sender, link.delivered, link.accepted)
        lost += link_lost
    assert stale <= rec.link("uav2", "uav1").lost_by_os  # every missing state is a reported loss
    assert node.lost_by_os == lost and node.socket_drops >= lost
    assert errors_after - errors_before >= node.socket_drops  # the kernel counted them too
    warned = any("lost by the OS" in r.getMessage() for r in caplog.records)
    assert warned == (lost > 0)
    for other in rec.nodes:  # nothing else was flooded, nothing else lost
        if other.node != "uav1":
            assert other.lost_by_os == 0


@pytest.mark.slow
def test_os_losses_reach_summary_verdict_and_run_json(short_run, caplog: pytest.LogCaptureFixture,
                                                      lossy_records) -> None:
    meta = json.loads((short_run.path / "run.json").read_text())
    assert meta["os_losses"]["lost_by_os"] == 0 and meta["verdict"]["converged"] is True
    summary = pd.read_csv(short_run.path / "summary.csv")
    assert (summary["messages_lost_by_os"] == 0).all()
    # The same flight, judged with the link rows of a network that lost datagrams in the OS.
    traj = pd.read_csv(short_run.path / "trajectories.csv")
    rec = lossy_records(caplog)
    criterion = Criterion(meta["verdict"]["window"], meta["verdict"]["tolerance"],
                          meta["verdict"]["oscillation_tolerance"])
    limits = Limits(force=(meta["plant_parameters"]["f_min"], meta["plant_parameters"]["f_max"]),
                    tilt=meta["plant_parameters"]["tilt_ref_limit"])
    lossy = summary_table(traj, rec.link_rows(), dimension=2, criterion=criterion, limits=limits, completed=True)
    for i in range(1, 7):
        into = sum(lk.lost_by_os for lk in rec.links if lk.receiver == f"uav{i}")
        assert lossy.set_index("uav").loc[i, "messages_lost_by_os"] == into
    total = sum(lk.lost_by_os for lk in rec.links)
    judged = verdict(lossy, "completed", "", criterion)
    assert not judged.converged and judged.reason == f"{total} {NOTE}"
    stopped = verdict(lossy, "diverged", "UAV 3: below the ground", criterion)
    assert stopped.reason == f"UAV 3: below the ground; {total} {NOTE}"
    assert verdict(summary, "completed", "", criterion).converged  # without the loss: converged
