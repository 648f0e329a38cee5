"""A rogue sender on the same host attacks a UAV's port: nothing reaches its controller.

The rogue is a plain UDP socket with its own pymavlink encoder. Everything it sends is counted
by reason, no exception escapes, and the UAV's view is exactly what it was without the attack.
"""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from uavform.comms.emulation import LinkImpairment
from uavform.comms.messages import NodeId, heartbeat_message, uav_state_message
from uavform.comms.network import CommsNetwork
from uavform.controller.graph import CommGraph

KEY = bytes(range(50, 82))  # an explicit key, known to the attacker of the replay test below





def view_as_tuples(net: CommsNetwork, uav: int, t: float) -> dict[NodeId, tuple[object, ...]]:
    return {s: (v.sampling_time, tuple(v.position_enu), tuple(v.velocity_enu), v.age)
            for s, v in net.view(uav, t).items()}





def encoder(sysid: int, compid: int = 1, key: bytes | None = None, link: int = 1,
            timestamp: int = 0) -> mavlink.MAVLink:
    enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        enc.signing.secret_key, enc.signing.link_id, enc.signing.sign_outgoing = key, link, True
        enc.signing.timestamp = timestamp
    return enc


def forged_state(enc: mavlink.MAVLink, t: float = 0.5) -> bytes:
    """A LOCAL_POSITION_NED that would move the neighbour 1 km away, sampled 'later'."""
    data = uav_state_message(t, (1000.0, 1000.0, 1000.0), (9.0, 9.0, 9.0)).pack(enc)
    enc.seq = (enc.seq + 1) % 256
    return data





def captured_packets(path: Path) -> list[bytes]:
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (m := log.recv_match()) is not None:
        out.append(bytes(m.get_msgbuf()))
    log.close()
    return out


def test_rogue_packets_are_rejected_by_reason_and_the_view_is_unchanged(
    rogue: socket.socket, tmp_path: Path, paper_graph, paper_leaders, publish_all, settle
) -> None:
    # Capture genuine traffic: a first run's .tlog. The same seed and the same explicit key give
    # the same bytes, so its packets are exactly those of the run attacked below (with the
    # default random key they would all be bad signatures: tests/orchestrator/test_security_live.py).
    tlogs = tmp_path / "capture"
    with CommsNetwork(paper_graph, paper_leaders, seed=9, tlog_dir=tlogs, key=KEY) as net:
        for k in range(20):
            publish_all(net, k)
    packets = captured_packets(tlogs / "uav1.tlog") + captured_packets(tlogs / "uav5.tlog")
    to_uav1 = [p for p in packets if p[5] == 2 and p[-13] == 1 and p[7] == 32]  # uav2 -> uav1 states
    to_uav5 = [p for p in packets if p[5] == 2 and p[-13] == 5 and p[7] == 32]  # uav2 -> uav5 states
    assert len(to_uav1) == len(to_uav5) == 20

    with CommsNetwork(paper_graph, paper_leaders, seed=9, key=KEY) as net:
        for k in range(20):
            t = publish_all(net, k)
        before = view_as_tuples(net, 1, t)
        received = net.records().node("uav1").packets_received
        target = net.address(1)
        attacks = [
            forged_state(encoder(2)),  # no key at all: unsigned
            forged_state(encoder(2), t=0.6),
            forged_state(encoder(2, key=bytes(32), timestamp=10**9)),  # wrong key, far-future stamp
            forged_state(encoder(2, key=np.random.default_rng(0).bytes(32))),
            uav_state_message(0.7, (5.0, 5.0, 5.0), (0, 0, 0)).pack(encoder(2), force_mavlink1=True),
            to_uav1[-1],  # replay of the newest genuine packet
            to_uav1[3],  # replay of an old one
            to_uav5[-1],  # genuine, validly signed by uav2, but for link uav2 -> uav5
        ]
        for data in attacks:
            rogue.sendto(data, target)
        rec = settle(net, t, "uav1", received + len(attacks))
        assert view_as_tuples(net, 1, t) == before
        node = rec.node("uav1")
        assert node.rejected == {
            "unsigned": 3, "bad_signature": 2, "wrong_link": 1, "replay": 2,
            "out_of_order": 0, "stale_timestamp": 0, "future_timestamp": 0,
            "non_finite": 0, "implausible": 0, "future_sample": 0,
        }
        assert node.foreign_datagrams == len(attacks) and node.bad_packets == 0
        # Rejections are also booked on the link the rogue pretended to be.
        link = rec.link("uav2", "uav1")
        assert link.rejected["unsigned"] == 3 and link.rejected["replay"] == 2
        # The network keeps working, and the far-future forgery did not poison the stream.
        for k in range(20, 25):
            t = publish_all(net, k)
        after = net.view(1, t)[NodeId.uav(2)]
        assert after.sampling_time == pytest.approx(0.24) and after.position_enu[1] == 24.0


def test_garbage_is_counted_and_nothing_raises(rogue: socket.socket, paper_graph, paper_leaders, publish_all,
                                               settle) -> None:
    rng = np.random.default_rng(1)
    with CommsNetwork(paper_graph, paper_leaders, seed=9) as net:
        for k in range(5):
            t = publish_all(net, k)
        before = view_as_tuples(net, 3, t)
        received = net.records().node("uav3").packets_received
        genuine = forged_state(encoder(1))
        garbage = [rng.bytes(int(n)) for n in rng.integers(1, 200, size=20)]
        garbage = [b"\x00" + g[1:] for g in garbage]  # never a MAVLink start byte by chance
        garbage += [
            b"",  # empty datagram
            genuine[:7],  # truncated header
            genuine[:-3],  # truncated packet
            b"\xfd" + bytes(999),  # oversized
            rng.bytes(9000),  # oversized random
            genuine + genuine,  # two packets in one datagram
        ]
        flipped = bytearray(genuine)
        flipped[15] ^= 0x10
        garbage.append(bytes(flipped))  # bad CRC
        garbage.append(forged_state(encoder(77)))  # unknown system id
        garbage.append(forged_state(encoder(254, 190)))  # leader 1 exists but does not feed uav3
        garbage.append(forged_state(encoder(1, compid=5)))  # uav1's system id, wrong component
        hb = heartbeat_message(NodeId.uav(1)).pack(encoder(1))
        garbage.append(hb[:2] + b"\x02" + hb[3:])  # an incompat flag nobody knows
        garbage.append(hb[:3] + b"\x04" + hb[4:])  # a changed compat byte: the CRC covers it
        for data in garbage:
            rogue.sendto(data, net.address(3))
        rec = settle(net, t, "uav3", received + len(garbage))
        node = rec.node("uav3")
        assert node.packets_received == received + len(garbage)
        assert node.bad["oversized"] == 2
        assert node.bad["truncated"] == 3 and node.bad["malformed"] == 22
        assert node.bad["bad_crc"] == 2  # the flipped byte, and the changed compat byte
        assert node.bad["unknown_system"] == 2 and node.bad["not_neighbour"] == 1
        assert node.bad_packets == len(garbage)
        assert view_as_tuples(net, 3, t) == before
        for k in range(5, 8):
            t = publish_all(net, k)
        assert net.view(3, t)[NodeId.uav(1)].sampling_time == pytest.approx(0.07)


def test_duplicates_and_reordering_never_reach_the_table_twice(traffic_step) -> None:
    dup = LinkImpairment(duplicate=1.0, reorder=0.3, reorder_delay=0.025)
    for signing in (True, False):
        with CommsNetwork(CommGraph(2, [(2, 1)], [1, 0]), seed=4, impairment=dup, signing=signing) as net:
            for k in range(200):
                net.publish_uav_state(k * traffic_step, 1, (float(k), 0.0, 0.0), (0.0, 0.0, 0.0))
                net.deliver(k * traffic_step)
                s = net.view(2, k * traffic_step).get(NodeId.uav(1))
                if s is not None:
                    assert s.position_enu[0] == round(s.sampling_time / traffic_step)
            net.deliver(10.0)  # flush what is still on the link
            rec = net.records()
        link, node = rec.link("uav1", "uav2"), rec.node("uav2")
        assert link.duplicated == link.sent and link.delivered == 2 * link.sent
        if signing:  # a duplicated signed packet is indistinguishable from a replay
            assert link.accepted + sum(link.rejected.values()) == link.delivered
            assert link.rejected["replay"] == link.accepted  # every accepted packet's copy
            assert link.rejected["out_of_order"] > 0  # overtaken packets (and their copies)
            assert node.states_ignored_duplicate == node.states_ignored_old == 0
        else:
            assert sum(link.rejected.values()) == 0
            assert node.states_ignored_duplicate + node.states_ignored_old > 0


def test_without_signing_the_same_forgery_would_get_through(rogue: socket.socket, paper_graph, paper_leaders,
                                                            publish_all, settle) -> None:
    """Contrast: the protection above is the signature, not the test set-up. (Sampled 5 ms
    ahead: within one period, so not refused as from the future.)"""
    with CommsNetwork(paper_graph, paper_leaders, seed=9, signing=False) as net:
        for k in range(20):
            t = publish_all(net, k)
        received = net.records().node("uav1").packets_received
        rogue.sendto(forged_state(encoder(2), t=t + 0.005), net.address(1))
        settle(net, t, "uav1", received + 1)
        assert net.view(1, t)[NodeId.uav(2)].position_enu[0] == 1000.0
