"""comms.messages: identities, the three message kinds, and framing checked against pymavlink.

The network frames payloads itself (one payload, many links); these tests pin that framing to
pymavlink's own ``MAVLink_message.pack`` byte for byte, signed and unsigned, and its parsing to
pymavlink's ``MAVLink.decode``.
"""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from uavform.comms.messages import (
    MAX_PACKET_LEN,
    TARGET_TYPE_MASK,
    BadPacket,
    NodeId,
    PacketError,
    crc16,
    frame_packet,
    frame_packets,
    heartbeat_message,
    leader_state_message,
    leader_state_payload,
    parse_datagram,
    payload_of,
    sampling_time_s,
    state_from_frame,
    time_boot_ms,
    uav_state_message,
    uav_state_payload,
)
from uavform.comms.signing import sign_packet

KEY = bytes(range(32))


def pymavlink_encoder(sysid: int, compid: int, *, key: bytes | None = None, link: int = 0) -> mavlink.MAVLink:
    enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        enc.signing.secret_key = key
        enc.signing.link_id = link
        enc.signing.sign_outgoing = True
    return enc


def sample_messages() -> list[mavlink.MAVLink_message]:
    return [
        heartbeat_message(NodeId.uav(3)),
        heartbeat_message(NodeId.leader(1)),
        uav_state_message(12.34, (1.0, -2.5, 30.125), (0.1, 0.2, -0.3)),
        uav_state_message(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),  # all-zero payload: truncated to 1 byte
        leader_state_message(7.0, (7.0, -1.0, 0.0), (1.0, 0.2, 0.0)),
    ]


def test_identities() -> None:
    uav, leader = NodeId.uav(4), NodeId.leader(2)
    assert (uav.system_id, uav.component_id, uav.mav_type) == (4, 1, mavlink.MAV_TYPE_QUADROTOR)
    assert (leader.system_id, leader.component_id, leader.mav_type) == (253, 190, mavlink.MAV_TYPE_GCS)
    assert uav.label == "uav4" and leader.label == "leader2"
    assert NodeId.uav(4) == NodeId("uav", 4)
    for bad in (0, 255, -1, True, 2.0):
        with pytest.raises(ValueError):
            NodeId.uav(bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        NodeId.leader(255)  # system id 0 is broadcast
    assert NodeId.leader(254).system_id == 1  # legal alone; the network refuses it next to UAV 1


def test_heartbeat_fields() -> None:
    hb = heartbeat_message(NodeId.uav(1))
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR and hb.autopilot == mavlink.MAV_AUTOPILOT_GENERIC
    assert hb.system_status == mavlink.MAV_STATE_ACTIVE and hb.mavlink_version == 3
    hb = heartbeat_message(NodeId.leader(1))
    assert hb.type == mavlink.MAV_TYPE_GCS and hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID


def test_state_message_fields() -> None:
    assert uav_state_message(1.2344, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0)).time_boot_ms == 1234  # nearest ms
    assert uav_state_message(1.2346, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0)).time_boot_ms == 1235
    assert uav_state_message(0.01, (0, 0, 0), (0, 0, 0)).time_boot_ms == 10
    t = leader_state_message(2.0, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    assert t.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
    assert t.type_mask == TARGET_TYPE_MASK == 64 | 128 | 256 | 1024 | 2048  # accel, yaw, yaw rate ignored
    assert (t.afx, t.afy, t.afz, t.yaw, t.yaw_rate) == (0.0,) * 5


def test_time_boot_ms() -> None:
    assert time_boot_ms(0.0) == 0 and time_boot_ms(0.3) == 300 and time_boot_ms(0.1 + 0.2) == 300
    assert sampling_time_s(300) == 0.3
    for bad in (-0.001, float("nan"), float("inf"), 2.0**33):
        with pytest.raises(ValueError):
            time_boot_ms(bad)
    for bad in (float("nan"), float("inf"), 1e39):  # 1e39 does not fit a float32 field
        with pytest.raises(ValueError, match="float32"):
            uav_state_message(0.0, (bad, 0.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="2 or 3 components"):
        leader_state_message(0.0, (1.0, 2.0, 3.0, 4.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("signed", [False, True])
def test_framing_is_byte_identical_to_pymavlink(signed: bool) -> None:
    enc = pymavlink_encoder(5, 1, key=KEY if signed else None, link=7)
    for k, msg in enumerate(sample_messages() * 60):  # seq wraps past 255
        seq, ts = enc.seq, 123_456 + 3 * k
        enc.signing.timestamp = ts
        expected = msg.pack(enc)
        enc.seq = (enc.seq + 1) % 256
        ours = frame_packet(payload_of(msg), seq, 5, 1, signed)
        if signed:
            ours = sign_packet(ours, KEY, 7, ts)
        assert ours == expected


STATES = [
    (12.34, (1.0, -2.5, 30.125), (0.1, 0.2, -0.3)),
    (0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),  # all-zero payload: truncated to 1 byte
    (7.0, np.array([7.0, -1.0, 0.0]), np.array([1.0, 0.2, -0.0])),  # float64 arrays (the loop's case)
    (0.5, np.array([1, 2, 3]), np.array([0, 0, 0])),  # int arrays: z = 0 negated stays +0.0 as pymavlink's
    (1.5, (3.0, 4.0), [0.5, -0.5]),  # 2 components: z = 0
    (2.0, np.array([1e30, -3.4e38, 1e-45]), np.array([-0.0, 0.0, 5e-324])),
]


@pytest.mark.parametrize("signed", [False, True])
def test_direct_state_payloads_are_pymavlinks(signed: bool) -> None:
    """uav_state_payload / leader_state_payload (packed without pymavlink objects) give the
    payload of the pymavlink message, and the signed datagram is pymavlink's byte for byte and
    parsed by pymavlink."""
    enc = pymavlink_encoder(5, 1, key=KEY if signed else None, link=7)
    dec = mavlink.MAVLink(None)
    for direct, reference in ((uav_state_payload, uav_state_message), (leader_state_payload, leader_state_message)):
        for k, (t, p, v) in enumerate(STATES):
            ours = direct(t, p, v)
            assert ours == payload_of(reference(t, p, v))
            seq, ts = enc.seq, 1_000 + k
            enc.signing.timestamp = ts
            expected = reference(t, p, v).pack(enc)
            enc.seq = (enc.seq + 1) % 256
            packet = frame_packet(ours, seq, 5, 1, signed)
            if signed:
                packet = sign_packet(packet, KEY, 7, ts)
            assert packet == expected
            decoded = dec.decode(bytearray(packet))
            assert decoded.get_type() == ours.name and decoded.time_boot_ms == time_boot_ms(t)
    for bad in (float("nan"), float("inf"), 1e39):
        for direct in (uav_state_payload, leader_state_payload):
            with pytest.raises(ValueError, match="float32"):
                direct(0.0, np.array([bad, 0.0, 0.0]), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="2 or 3 components"):
        leader_state_payload(0.0, (1.0, 2.0, 3.0, 4.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="sampling time"):
        uav_state_payload(-1.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_sign_packet_refuses_timestamps_beyond_48_bits() -> None:
    frame = frame_packet(uav_state_payload(1.0, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0)), 0, 1, 1, True)
    assert len(sign_packet(frame, KEY, 2, (1 << 48) - 1)) == len(frame) + 13
    for bad in (1 << 48, -1):
        with pytest.raises(ValueError, match="48 bits"):
            sign_packet(frame, KEY, 2, bad)


@pytest.mark.parametrize("signed", [False, True])
def test_parsing_agrees_with_pymavlink_decode(signed: bool) -> None:
    enc = pymavlink_encoder(254, 190, key=KEY if signed else None, link=2)
    dec = mavlink.MAVLink(None)  # no key: decodes signed packets without checking them
    for msg in sample_messages():
        data = msg.pack(enc)
        enc.seq += 1
        frame = parse_datagram(data)
        ref = dec.decode(bytearray(data))
        assert (frame.version, frame.signed, frame.seq) == (2, signed, ref.get_seq())
        assert (frame.system_id, frame.component_id) == (254, 190)
        assert (frame.msg_id, frame.name) == (ref.get_msgId(), ref.get_type())
        assert frame.values == tuple(getattr(ref, n) for n in type(ref).ordered_fieldnames)


def test_state_from_frame_round_trip() -> None:
    # float32-representable values come back bit-identical; others float32-rounded.
    msg = uav_state_message(3.5, (0.1, 2.0, -4.0), (1.0, 0.2, 0.0))
    sample = state_from_frame(parse_datagram(frame_packet(payload_of(msg), 0, 1, 1, False)))
    assert sample.sampling_time == 3.5
    assert sample.position_enu == tuple(float(np.float32(x)) for x in (0.1, 2.0, -4.0))
    assert sample.velocity_enu == tuple(float(np.float32(x)) for x in (1.0, 0.2, 0.0))


def test_state_from_frame_rejects_other_content() -> None:
    hb = parse_datagram(frame_packet(payload_of(heartbeat_message(NodeId.uav(1))), 0, 1, 1, False))
    with pytest.raises(PacketError) as err:
        state_from_frame(hb)
    assert err.value.reason is BadPacket.UNEXPECTED_MESSAGE
    for frame_id, mask in ((mavlink.MAV_FRAME_BODY_NED, TARGET_TYPE_MASK), (mavlink.MAV_FRAME_LOCAL_NED, TARGET_TYPE_MASK | 1)):
        t = mavlink.MAVLink_position_target_local_ned_message(0, frame_id, mask, 1, 2, 3, 4, 5, 6, 0, 0, 0, 0, 0)
        with pytest.raises(PacketError):
            state_from_frame(parse_datagram(frame_packet(payload_of(t), 0, 254, 190, False)))


def test_mavlink1_packets_parse_as_unsigned() -> None:
    enc = pymavlink_encoder(2, 1)
    data = uav_state_message(1.0, (1, 2, 3), (4, 5, 6)).pack(enc, force_mavlink1=True)
    frame = parse_datagram(data)
    assert (frame.version, frame.signed, frame.name) == (1, False, "LOCAL_POSITION_NED")


def reason(data: bytes) -> BadPacket:
    with pytest.raises(PacketError) as err:
        parse_datagram(data)
    return err.value.reason


def test_bad_datagrams_have_reasons() -> None:
    good = frame_packet(payload_of(uav_state_message(1.0, (1, 2, 3), (4, 5, 6))), 9, 2, 1, False)
    assert parse_datagram(good).seq == 9
    assert reason(b"") is BadPacket.TRUNCATED
    assert reason(good[:5]) is BadPacket.TRUNCATED
    assert reason(good[:-1]) is BadPacket.TRUNCATED
    assert reason(good + b"\x00") is BadPacket.MALFORMED  # trailing bytes / two packets in one
    assert reason(b"\x55" + good[1:]) is BadPacket.MALFORMED  # not a start byte
    assert reason(good[:2] + b"\x80" + good[3:]) is BadPacket.MALFORMED  # unknown incompat flag
    flipped = bytearray(good)
    flipped[12] ^= 0x01
    assert reason(bytes(flipped)) is BadPacket.BAD_CRC
    unknown = bytearray(good)
    unknown[7:10] = (0xFF, 0xFF, 0xFF)  # message id 0xFFFFFF is in no dialect
    assert reason(bytes(unknown)) is BadPacket.UNKNOWN_MESSAGE
    assert reason(b"\xfd" + bytes(MAX_PACKET_LEN)) is BadPacket.OVERSIZED
    # A pymavlink-signed packet with its signature cut off is truncated, not accepted unsigned.
    signed = uav_state_message(1.0, (1, 2, 3), (4, 5, 6)).pack(pymavlink_encoder(2, 1, key=KEY))
    assert reason(signed[:-13]) is BadPacket.TRUNCATED


def test_payload_of_numeric_arrays_and_ground_station_messages_frame_as_pymavlink() -> None:
    """The ground-station stream frames HOME_POSITION (q: float[4]) and its other messages with
    payload_of + frame_packet: byte-identical to pymavlink's pack, and parsed by it."""
    enc = pymavlink_encoder(3, 1)
    dec = mavlink.MAVLink(None)
    messages = [
        mavlink.MAVLink_home_position_message(473977420, 85455940, 488000, 0.0, 0.0, 0.0,
                                              (1.0, 0.0, -0.5, 0.25), 0.0, 0.0, 0.0, 12_340_000),
        mavlink.MAVLink_home_position_message(1, 2, 3, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0),
        mavlink.MAVLink_gps_global_origin_message(473977420, 85455940, 488000, 5_000_000),
        mavlink.MAVLink_global_position_int_message(1234, 473977420, 85455940, 498000, 10000, -5, 7, 0, 9000),
        mavlink.MAVLink_attitude_message(1234, 0.1, -0.2, 1.5, 0.01, -0.02, 0.03),
        heartbeat_message(NodeId.uav(3)),
    ]
    for msg in messages:
        seq = enc.seq
        expected = msg.pack(enc)
        enc.seq = (enc.seq + 1) % 256
        ours = frame_packet(payload_of(msg), seq, 3, 1, False)
        assert ours == expected
        assert dec.decode(bytearray(ours)).get_type() == msg.get_type()
    bad = mavlink.MAVLink_home_position_message(1, 2, 3, 0.0, 0.0, 0.0, (1.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0)
    with pytest.raises(ValueError, match="q must have 4 elements, got 3"):
        payload_of(bad)
    with pytest.raises(ValueError, match="STATUSTEXT.text: char array"):
        payload_of(mavlink.MAVLink_statustext_message(6, b"hello"))
    with pytest.raises(ValueError, match="PARAM_SET.param_id: char array"):  # wire order != field order
        payload_of(mavlink.MAVLink_param_set_message(1, 1, b"KP", 0.5, 9))


def test_crc16_is_pymavlinks_x25_on_random_data() -> None:
    rng = np.random.default_rng(12)
    for n in (0, 1, 2, 9, 37, 280):
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert crc16(data) == mavlink.x25crc(data).crc


def test_frame_packets_is_frame_packet_per_seq() -> None:
    payload = uav_state_payload(1.25, (1.0, -2.0, 3.5), (0.5, 0.25, -0.125))
    seqs = [0, 1, 7, 255]
    for signed in (True, False):
        assert frame_packets(payload, seqs, 3, 1, signed) == [frame_packet(payload, s, 3, 1, signed) for s in seqs]
    with pytest.raises(ValueError, match=r"^a MAVLink seq is 0\.\.255, got 256$"):
        frame_packets(payload, [256], 3, 1, True)
