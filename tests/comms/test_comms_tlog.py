"""The per-receiver .tlog files open with standard MAVLink tools and agree with the records."""

from __future__ import annotations

import struct
from collections import Counter
from pathlib import Path

import pytest
from pymavlink import mavutil

from uavform.comms.emulation import LinkImpairment
from uavform.comms.network import CommsNetwork
from uavform.comms.signing import MAVLINK_EPOCH_UNIX_S
from uavform.comms.tlog import TlogWriter, receiver_tlogs, tlog_timestamp_us

H = 0.01


def read_tlog(path: Path) -> tuple[Counter[str], list[float], set[int], set[int]]:
    """Message counts, timestamps (Unix s), source systems and signing link ids of a .tlog."""
    log = mavutil.mavlink_connection(str(path))
    counts: Counter[str] = Counter()
    stamps: list[float] = []
    systems: set[int] = set()
    link_ids: set[int] = set()
    while (msg := log.recv_match()) is not None:
        counts[msg.get_type()] += 1
        stamps.append(msg._timestamp)
        systems.add(msg.get_srcSystem())
        buf = msg.get_msgbuf()
        if buf[2] & 1:  # MAVLink 2 incompat flags: signed; the link id opens the 13-byte block
            link_ids.add(buf[-13])
    log.close()
    return counts, stamps, systems, link_ids


@pytest.mark.parametrize("signing", [True, False])
def test_each_receiver_logs_what_it_received(tmp_path: Path, signing: bool, paper_graph, paper_leaders) -> None:
    tlogs = tmp_path / "tlogs"
    impairment = LinkImpairment(delay=0.02, jitter=0.005, loss=0.1, duplicate=0.05)
    with CommsNetwork(paper_graph, paper_leaders, seed=8, impairment=impairment,
                      signing=signing, tlog_dir=tlogs) as net:
        for k in range(250):
            t = k * H
            for i in range(1, 7):
                net.publish_uav_state(t, i, (float(i), 0.5 * k, 2.0), (1.0, 0.0, 0.0))
            for leader in (1, 2):
                net.publish_leader_state(t, leader, (t, 0.2 * t), (1.0, 0.2))
            net.deliver(t)
        rec = net.records()
        senders = {i: {s.system_id for s in net.senders_of(i)} for i in range(1, 7)}
    # One log per receiving node: the six UAVs; the leaders receive nothing.
    assert sorted(p.name for p in tlogs.iterdir()) == [f"uav{i}.tlog" for i in range(1, 7)]
    first, last, total = [], [], 0
    for i in range(1, 7):
        counts, stamps, systems, link_ids = read_tlog(tlogs / f"uav{i}.tlog")
        delivered: Counter[str] = Counter()
        for link in rec.links:
            if link.receiver == f"uav{i}":
                delivered.update(link.delivered_by_type)
        assert +delivered == counts, f"uav{i}"  # per message type, duplicates included
        assert "BAD_DATA" not in counts
        assert systems == senders[i]  # only its own senders (uav1: UAV 2 and leader 1 = 254)
        assert link_ids == ({i} if signing else set())  # every packet signed for the link into uav i
        assert stamps == sorted(stamps)  # simulation delivery time on the 2015-01-01 epoch, in order
        first.append(stamps[0])
        last.append(stamps[-1])
        total += sum(counts.values())
    assert senders[1] == {2, 254} and senders[3] == {1}
    assert total == sum(link.delivered for link in rec.links)
    assert 0.02 - 1e-5 <= min(first) - MAVLINK_EPOCH_UNIX_S < 0.04  # delay 20 ms + jitter
    assert max(last) - MAVLINK_EPOCH_UNIX_S <= 2.49 + 0.02 + 0.005 * 6


def test_receiver_logs_refuse_labels_that_are_not_file_names(tmp_path: Path) -> None:
    for bad in ("", "../uav1", "a/b", ".."):
        with pytest.raises(ValueError, match="plain file names"):
            receiver_tlogs(tmp_path, {1: bad})
    with pytest.raises(ValueError, match="distinct"):
        receiver_tlogs(tmp_path, {1: "uav1", 2: "uav1"})
    assert not any(tmp_path.iterdir())


def test_writer_format(tmp_path: Path) -> None:
    path = tmp_path / "w.tlog"
    with TlogWriter(path) as w:
        w.write(1.5, b"\xfd\x01")
    data = path.read_bytes()
    (usec,) = struct.unpack(">Q", data[:8])
    assert usec == tlog_timestamp_us(1.5) == (MAVLINK_EPOCH_UNIX_S + 1.5) * 1_000_000
    assert usec & 3 == 0 and data[8:] == b"\xfd\x01"
    assert tlog_timestamp_us(0.000001) & 3 == 0
