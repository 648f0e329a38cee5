"""The .tlog of a run opens with standard MAVLink tools and agrees with the records."""

from __future__ import annotations

import struct
from collections import Counter
from pathlib import Path

import pytest
from pymavlink import mavutil

from uavform.comms.emulation import LinkImpairment
from uavform.comms.network import CommsNetwork
from uavform.controller.graph import CommGraph
from uavform.comms.signing import MAVLINK_EPOCH_UNIX_S
from uavform.comms.tlog import TlogWriter, tlog_timestamp_us

GRAPH = CommGraph(6, [(1, 2), (2, 1), (3, 1), (4, 1), (5, 2), (6, 2)], [1, 1, 0, 0, 0, 0])
LEADERS = {1: 1, 2: 2}
H = 0.01


def read_tlog(path: Path) -> tuple[Counter[str], list[float], list[int]]:
    log = mavutil.mavlink_connection(str(path))
    counts: Counter[str] = Counter()
    stamps: list[float] = []
    systems: list[int] = []
    while (msg := log.recv_match()) is not None:
        counts[msg.get_type()] += 1
        stamps.append(msg._timestamp)
        systems.append(msg.get_srcSystem())
    log.close()
    return counts, stamps, systems


@pytest.mark.parametrize("signing", [True, False])
def test_tlog_counts_match_records(tmp_path: Path, signing: bool) -> None:
    path = tmp_path / "run.tlog"
    impairment = LinkImpairment(delay=0.02, jitter=0.005, loss=0.1, duplicate=0.05)
    with CommsNetwork(GRAPH, LEADERS, seed=8, impairment=impairment,
                      signing=signing, tlog_path=path) as net:
        for k in range(250):
            t = k * H
            for i in range(1, 7):
                net.publish_uav_state(t, i, (float(i), 0.5 * k, 2.0), (1.0, 0.0, 0.0))
            for leader in (1, 2):
                net.publish_leader_state(t, leader, (t, 0.2 * t), (1.0, 0.2))
            net.deliver(t)
        rec = net.records()
    counts, stamps, systems = read_tlog(path)
    delivered = Counter()
    for link in rec.links:
        delivered.update(link.delivered_by_type)
    assert +delivered == counts  # per message type, duplicates included
    assert set(counts) == {"HEARTBEAT", "LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED"}
    assert sum(counts.values()) == sum(link.delivered for link in rec.links)
    assert "BAD_DATA" not in counts
    # Timestamps: simulation delivery time on the 2015-01-01 epoch, in order.
    assert stamps == sorted(stamps)
    assert 0.02 - 1e-5 <= stamps[0] - MAVLINK_EPOCH_UNIX_S < 0.04  # delay 20 ms + jitter
    assert stamps[-1] - MAVLINK_EPOCH_UNIX_S <= 2.49 + 0.02 + 0.005 * 6
    assert set(systems) == {1, 2, 254, 253}  # only UAVs 1, 2 and the leaders (255 - k) send


def test_writer_format(tmp_path: Path) -> None:
    path = tmp_path / "w.tlog"
    with TlogWriter(path) as w:
        w.write(1.5, b"\xfd\x01")
    data = path.read_bytes()
    (usec,) = struct.unpack(">Q", data[:8])
    assert usec == tlog_timestamp_us(1.5) == (MAVLINK_EPOCH_UNIX_S + 1.5) * 1_000_000
    assert usec & 3 == 0 and data[8:] == b"\xfd\x01"
    assert tlog_timestamp_us(0.000001) & 3 == 0
