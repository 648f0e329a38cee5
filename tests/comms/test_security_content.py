"""Validly signed (or, without signing, well-formed) packets with absurd content are rejected.

The attacker here HAS the key (e.g. a ``comms.key`` from a public scenario, the worst case): it
signs with the project's own encoder (comms.messages + comms.signing). Non-finite values,
positions beyond 1e6 m, speeds beyond 1e3 m/s, a ``time_boot_ms`` or a signing timestamp ahead
of the receiver's simulation time by more than one publication period are rejected by reason,
never reach the neighbour view, and never advance the stream: the next genuine packet is
accepted.
"""

from __future__ import annotations

import math
import socket
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from uavform.comms.messages import NodeId, frame_packet, payload_of
from uavform.comms.network import CommsNetwork
from uavform.comms.signing import sign_packet, signing_timestamp

KEY = bytes(range(100, 132))








def state_packet(t_sample_ms: int, ned: tuple[float, ...], *, key: bytes | None, timestamp: int,
                 link: int = 1, sysid: int = 2, seq: int = 200) -> bytes:
    """LOCAL_POSITION_NED ``ned`` = (x, y, z, vx, vy, vz) from ``sysid``, framed (and signed for
    ``link`` at ``timestamp``) with the project's encoder; any float, NaN and inf included."""
    msg = mavlink.MAVLink_local_position_ned_message(t_sample_ms, *ned)
    frame = frame_packet(payload_of(msg), seq, sysid, 1, signed=key is not None)
    return frame if key is None else sign_packet(frame, key, link, timestamp)





def view_of(net: CommsNetwork, uav: int, t: float) -> dict[NodeId, tuple[object, ...]]:
    return {s: (v.sampling_time, tuple(v.position_enu), tuple(v.velocity_enu)) for s, v in net.view(uav, t).items()}


PLAUSIBLE = (1.0, 2.0, -1.0, 0.5, 0.0, 0.0)
CONTENT_ATTACKS = {  # reason -> NED values
    "non_finite": [(math.nan, 0.0, -1.0, 0.0, 0.0, 0.0), (1.0, 2.0, -1.0, 0.0, math.inf, 0.0),
                   (1.0, -math.inf, -1.0, 0.0, 0.0, 0.0)],
    "implausible": [(2e6, 0.0, -1.0, 0.0, 0.0, 0.0), (8e5, 8e5, -1.0, 0.0, 0.0, 0.0),  # |p| > 1e6 m
                    (1.0, 2.0, -1.0, 1500.0, 1500.0, 0.0)],  # speed > 1e3 m/s
}


def test_signed_absurd_or_future_packets_are_rejected_and_never_block_genuine_ones(
    rogue: socket.socket, paper_graph, paper_leaders, traffic_step, publish_all, settle
) -> None:
    with CommsNetwork(paper_graph, paper_leaders, seed=3, key=KEY) as net:
        for k in range(20):
            t = publish_all(net, k)
        before = view_of(net, 1, t)
        received = net.records().node("uav1").packets_received
        ms = round(t * 1000)
        # Signing timestamps just ahead of the NEXT genuine packet (still within one period of
        # now): had any of these been recorded in the stream, the genuine packet of the next step
        # would be refused as out of order.
        ahead = signing_timestamp(t + traffic_step) + 1
        attacks: list[tuple[str, bytes]] = []
        for reason, values in CONTENT_ATTACKS.items():
            attacks += [(reason, state_packet(ms, v, key=KEY, timestamp=ahead + n)) for n, v in enumerate(values)]
        attacks.append(("future_sample", state_packet(ms + 5_000, PLAUSIBLE, key=KEY, timestamp=ahead + 10)))
        attacks.append(("future_sample", state_packet(ms + 11, PLAUSIBLE, key=KEY, timestamp=ahead + 11)))
        attacks.append(("future_timestamp", state_packet(ms, PLAUSIBLE, key=KEY,
                                                         timestamp=signing_timestamp(t + 100.0))))
        attacks.append(("future_timestamp", state_packet(ms, PLAUSIBLE, key=KEY, timestamp=2**48 - 1)))
        for _, data in attacks:
            rogue.sendto(data, net.address(1))
        rec = settle(net, t, "uav1", received + len(attacks))
        assert view_of(net, 1, t) == before  # nothing reached the view
        node, link = rec.node("uav1"), rec.link("uav2", "uav1")
        expected = {"non_finite": 3, "implausible": 3, "future_sample": 2, "future_timestamp": 2}
        for reason, n in expected.items():
            assert node.rejected[reason] == n and link.rejected[reason] == n, (reason, node.rejected)
        assert node.rejected_packets == len(attacks) and node.bad_packets == 0
        # The genuine stream goes on: every following sample of UAV 2 is accepted at once.
        accepted = link.accepted
        for k in range(20, 26):
            t = publish_all(net, k)
            assert net.view(1, t)[NodeId.uav(2)].sampling_time == pytest.approx(t)
        rec = net.records()
        assert rec.link("uav2", "uav1").accepted == accepted + 6
        assert rec.link("uav2", "uav1").rejected["out_of_order"] == 0
        assert rec.link("uav2", "uav1").rejected["replay"] == 0


def test_without_signing_absurd_and_future_states_are_rejected_too(rogue: socket.socket, paper_graph, paper_leaders,
                                                                   publish_all, settle) -> None:
    with CommsNetwork(paper_graph, paper_leaders, seed=3, signing=False) as net:
        for k in range(20):
            t = publish_all(net, k)
        before = view_of(net, 1, t)
        received = net.records().node("uav1").packets_received
        ms = round(t * 1000)
        attacks = [state_packet(ms, v, key=None, timestamp=0) for v in CONTENT_ATTACKS["non_finite"]]
        attacks += [state_packet(ms, v, key=None, timestamp=0) for v in CONTENT_ATTACKS["implausible"]]
        attacks.append(state_packet(ms + 60_000, PLAUSIBLE, key=None, timestamp=0))  # 60 s ahead
        for data in attacks:
            rogue.sendto(data, net.address(1))
        rec = settle(net, t, "uav1", received + len(attacks))
        assert view_of(net, 1, t) == before
        node = rec.node("uav1")
        assert (node.rejected["non_finite"], node.rejected["implausible"], node.rejected["future_sample"]) == (3, 3, 1)
        # A far-future sampling time would otherwise have hidden every later genuine state.
        for k in range(20, 23):
            t = publish_all(net, k)
            assert net.view(1, t)[NodeId.uav(2)].sampling_time == pytest.approx(t)


def test_preplayed_tlog_of_a_run_with_the_same_explicit_key_is_rejected(rogue: socket.socket, tmp_path: Path,
                                                                        paper_graph, paper_leaders, publish_all,
                                                                        settle) -> None:
    """With a known key (comms.key in a public scenario) an earlier run's .tlog is valid traffic;
    sent ahead of its time it is still refused: only packets at most one period ahead could pass."""
    tlogs = tmp_path / "earlier"
    with CommsNetwork(paper_graph, paper_leaders, seed=3, key=KEY, tlog_dir=tlogs) as net:
        for k in range(80):
            publish_all(net, k)
    log = mavutil.mavlink_connection(str(tlogs / "uav1.tlog"))  # what UAV 1 received
    packets = []
    while (m := log.recv_match()) is not None:
        packets.append((m._timestamp - 1_420_070_400, bytes(m.get_msgbuf())))
    log.close()
    ahead = [p for ts, p in packets if ts > 0.3 and p[-13] == 1 and p[5] == 2]  # uav2 -> uav1, t > 0.3 s
    assert len(ahead) >= 40
    with CommsNetwork(paper_graph, paper_leaders, seed=3, key=KEY) as net:
        for k in range(20):
            t = publish_all(net, k)
        before = view_of(net, 1, t)
        received = net.records().node("uav1").packets_received
        for data in ahead:
            rogue.sendto(data, net.address(1))
        rec = settle(net, t, "uav1", received + len(ahead))
        assert view_of(net, 1, t) == before
        assert rec.node("uav1").rejected["future_timestamp"] == len(ahead)
        for k in range(20, 40):
            t = publish_all(net, k)
            assert net.view(1, t)[NodeId.uav(2)].sampling_time == pytest.approx(t)
