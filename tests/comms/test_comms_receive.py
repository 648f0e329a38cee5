"""comms.node: the one-pass receive path accepts exactly what the full check accepts.

:meth:`MavlinkNode._process` accepts this network's own packets in one pass and hands anything
else to :meth:`MavlinkNode._classify`, the full check in the documented order. Two receivers
with the same configuration get the same datagrams, one through ``_process``, the other only
through ``_classify``: their counters, streams, sequence numbers and neighbour tables must end
up identical, for genuine traffic and for every kind of damaged or hostile datagram.
"""

from __future__ import annotations

import dataclasses
import random

import pytest
from pymavlink.dialects.v20 import common as mavlink

from uavform.comms.messages import (
    NodeId,
    Payload,
    frame_packet,
    heartbeat_message,
    leader_state_payload,
    payload_of,
    uav_state_payload,
)
from uavform.comms.neighbours import NeighbourTable
from uavform.comms.node import MavlinkNode
from uavform.comms.signing import sign_packet

KEY = bytes(range(100, 132))
MAX_AHEAD = 0.0105
UAV2, UAV3, LEADER1 = NodeId.uav(2), NodeId.uav(3), NodeId.leader(1)


def receiver(key: bytes | None) -> MavlinkNode:
    """UAV 1, receiving from UAV 2 and leader 1 (UAV 3 is a node of the network, not a sender)."""
    return MavlinkNode(NodeId.uav(1), key=key, senders=[UAV2, LEADER1], known_system_ids=[1, 2, 3, 254],
                       max_ahead=MAX_AHEAD, receive_buffer=1 << 16, table=NeighbourTable())


def state(receiver: MavlinkNode) -> tuple[object, ...]:
    table = receiver._table
    assert table is not None
    verifier = receiver._verifier
    return (dataclasses.asdict(receiver.counters), dict(receiver._last_seq), dict(table._latest),
            table.updates, table.ignored_old, table.ignored_duplicate,
            None if verifier is None else {k: list(v) for k, v in verifier._accepted.items()})


def packet(payload: Payload, sender: NodeId, seq: int, key: bytes | None, *, link: int = 1, stamp: int = 0,
           flag: bool | None = None) -> bytes:
    signed = key is not None if flag is None else flag
    frame = frame_packet(payload, seq, sender.system_id, sender.component_id, signed)
    return sign_packet(frame, key, link, stamp) if key is not None else frame


def mutations(rng: random.Random, data: bytes) -> list[bytes]:
    """Damaged copies of one genuine datagram: bit flips, cuts, extensions, changed header bytes."""
    out = [data[: rng.randrange(len(data))], data + b"\x00", data + bytes(rng.randrange(1, 300))]
    for _ in range(6):
        b = bytearray(data)
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        out.append(bytes(b))
    for index in (0, 1, 2, 3, 5, 6, 7, 8, 9):  # magic, length, flags, compat, sysid, compid, msg id
        b = bytearray(data)
        b[index] = rng.choice([0, 1, 2, 3, 32, 84, 190, 253, 254, 0xFD, 0xFE, 255])
        out.append(bytes(b))
    return out


def traffic(key: bytes | None, seed: int) -> list[tuple[bytes, float]]:
    """(datagram, receiver time s): genuine states and heartbeats of both senders, duplicates,
    replays, reordered, damaged, forged, out-of-bounds and foreign-dialect datagrams."""
    rng = random.Random(seed)
    out: list[tuple[bytes, float]] = []
    seqs = {UAV2: 0, LEADER1: 0, UAV3: 0}
    sent: list[bytes] = []
    for k in range(300):
        t = k * 0.01
        stamp = round(t * 1e5)
        for sender in (UAV2, LEADER1, UAV3):
            if rng.random() < 0.1:
                p = heartbeat_message(sender)
                payload = payload_of(p)
            else:
                position = (1.0 + t, 2.0, 3.0) if rng.random() < 0.8 else rng.choice(
                    [(0.0, 0.0, 0.0), (2e6, 0.0, 0.0), (float("nan"), 1.0, 1.0), (float("inf"), 0.0, 0.0)])
                velocity = (1.0, 0.2, 0.0) if rng.random() < 0.9 else rng.choice([(0.0, 0.0, 0.0), (5e3, 0.0, 0.0)])
                sample_t = t if rng.random() < 0.8 else t + rng.choice([-0.05, 0.011, 0.02, 1.0])
                make = leader_state_payload if sender.kind == "leader" else uav_state_payload
                try:
                    payload = make(max(0.0, sample_t), position, velocity)
                except ValueError:  # non-finite: not packable through the builder; packed by hand
                    values = (round(max(0.0, sample_t) * 1000), *position, *velocity)
                    cls = mavlink.MAVLink_local_position_ned_message
                    body = cls.unpacker.pack(*values)
                    payload = Payload(cls.id, cls.msgname, cls.crc_extra, body)
                if rng.random() < 0.15:  # the other kind's message (unexpected from this sender)
                    make = uav_state_payload if sender.kind == "leader" else leader_state_payload
                    payload = make(max(0.0, t), (1.0, 2.0, 3.0), (0.0, 0.0, 0.0))
            if rng.random() < 0.05:  # longer than the dialect knows (newer extensions): the rest is ignored
                payload = payload._replace(body=payload.body.ljust(60, b"\x00") + b"\x01\x02")
            link = 1 if rng.random() < 0.9 else rng.choice([2, 9])
            stamp_k = stamp if rng.random() < 0.8 else stamp + rng.choice([1, -1, 2000, -7_000_000])
            data = packet(payload, sender, seqs[sender], key, link=link, stamp=max(0, stamp_k),
                          flag=None if rng.random() < 0.9 else key is None)
            seqs[sender] = (seqs[sender] + rng.choice([1, 1, 1, 2, 0])) & 0xFF
            out.append((data, t))
            sent.append(data)
            if rng.random() < 0.1:
                out.append((data, t))  # duplicate
            if rng.random() < 0.05:
                out.extend((m, t) for m in mutations(rng, data))
        if rng.random() < 0.1:  # well-framed, from no node (system 7) or with the wrong component
            sysid, compid = rng.choice([(7, 1), (2, 190), (254, 1)])
            frame = frame_packet(uav_state_payload(t, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0)), 0, sysid, compid,
                                 key is not None)
            out.append((sign_packet(frame, key, 1, stamp) if key is not None else frame, t))
        if sent and rng.random() < 0.2:
            out.append((rng.choice(sent), t))  # replay of an older packet
        if rng.random() < 0.1:
            enc = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
            out.append((mavlink.MAVLink_heartbeat_message(2, 0, 0, 0, 4, 3).pack(enc, force_mavlink1=True), t))
        if rng.random() < 0.1:
            enc = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
            out.append((mavlink.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0, 0, 0).pack(enc), t))
    return out


@pytest.mark.parametrize("signed", [True, False])
@pytest.mark.parametrize("seed", [0, 1])
def test_one_pass_and_full_check_give_the_same_receiver_state(signed: bool, seed: int) -> None:
    key = KEY if signed else None
    fast, full = receiver(key), receiver(key)
    try:
        datagrams = traffic(key, seed)
        for data, now in datagrams:
            fast._process(data, now)
            full.counters.datagrams += 1
            full._classify(data, now)
        assert state(fast) == state(full)
        c = fast.counters
        # The traffic reaches every outcome, so that the comparison above means something.
        assert c.accepted > 100 and fast._table is not None and fast._table.updates > 50
        assert sum(c.bad.values()) > 100
        assert set(c.bad) >= {"truncated", "malformed", "bad_crc", "unknown_message", "unknown_system",
                              "not_neighbour", "unexpected_message"}
        rejected = {r for counts in c.rejected.values() for r, n in counts.items() if n}
        assert rejected >= {"non_finite", "implausible", "future_sample"}
        if signed:
            assert rejected >= {"unsigned", "bad_signature", "wrong_link", "replay", "future_timestamp"}
        assert any(c.seq_gaps.values()) and any(c.seq_repeats.values())
    finally:
        fast.close()
        full.close()


def test_a_truncated_payload_is_decoded_as_the_full_one() -> None:
    """MAVLink 2 drops a payload's trailing zeros: the one-pass path pads them back."""
    rx = receiver(KEY)
    try:
        data = packet(uav_state_payload(0.5, (1.0, 2.0, 0.0), (0.0, 0.0, -0.0)), UAV2, 0, KEY, stamp=50_000)
        assert data[1] < mavlink.MAVLink_local_position_ned_message.unpacker.size
        rx._process(data, 0.5)
        assert rx._table is not None
        s = rx._table._latest[UAV2]
        assert (s.sampling_time, s.position_enu, s.velocity_enu) == (0.5, (1.0, 2.0, 0.0), (0.0, 0.0, 0.0))
    finally:
        rx.close()


def test_pack_all_is_pack_per_link_in_link_order() -> None:
    """One payload framed and signed for every out-link equals per-link packing (seq, stamps bumped)."""
    for key in (KEY, None):
        nodes = [MavlinkNode(NodeId.uav(1), key=key, senders=[], known_system_ids=[1, 2, 3, 254], max_ahead=MAX_AHEAD,
                             receive_buffer=1 << 16) for _ in range(2)]
        try:
            for node in nodes:
                for r in (UAV3, UAV2, LEADER1):
                    node.add_link(r)
            for t in (0.0, 0.0, 0.01, 0.01, 0.5, 0.50001):
                payload = uav_state_payload(t, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3))
                expected = [nodes[1].pack(payload, r.system_id, t) for r in (UAV3, UAV2, LEADER1)]
                assert nodes[0].pack_all(payload, t) == expected
        finally:
            for node in nodes:
                node.close()
