"""comms.signing: per-run keys, fingerprints, deterministic timestamps, verification reasons."""

from __future__ import annotations

import hashlib

import pytest
from pymavlink.dialects.v20 import common as mavlink

from uavform.comms.messages import NodeId, frame_packet, parse_datagram, payload_of, uav_state_message
from uavform.comms.signing import (
    KEY_LEN,
    NEW_STREAM_WINDOW,
    Rejection,
    SignatureVerifier,
    key_fingerprint,
    link_id,
    new_key,
    next_timestamp,
    sign_packet,
    signing_timestamp,
)

KEY = bytes(range(7, 39))
OTHER_KEY = bytes(range(40, 72))
PAYLOAD = payload_of(uav_state_message(1.0, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0)))


def packet(timestamp: int, *, key: bytes = KEY, link: int = 1, seq: int = 0, sysid: int = 2) -> bytes:
    return sign_packet(frame_packet(PAYLOAD, seq, sysid, 1, signed=True), key, link, timestamp)


def check(verifier: SignatureVerifier, data: bytes, now: float = 0.0) -> Rejection | None:
    frame = parse_datagram(data)
    return verifier.check(data, frame.signed, frame.system_id, frame.component_id, now)


def test_new_keys_are_random() -> None:
    keys = {new_key() for _ in range(100)}
    assert len(keys) == 100 and {len(k) for k in keys} == {KEY_LEN} == {32}


def test_fingerprint_is_sha256_and_hides_the_key() -> None:
    fp = key_fingerprint(KEY)
    assert fp == hashlib.sha256(KEY).hexdigest() and len(fp) == 64
    assert KEY.hex() not in fp
    with pytest.raises(ValueError):
        key_fingerprint(b"short")


def test_timestamps_from_simulation_time() -> None:
    # 10 us units since 2015-01-01, which is simulation time 0.
    assert signing_timestamp(0.0) == 0
    assert signing_timestamp(1.0) == 100_000
    assert signing_timestamp(0.01) == 1_000
    assert next_timestamp(-1, 0.0) == 0 and next_timestamp(0, 0.0) == 1
    # Strictly increasing per stream even when packets share a sampling time.
    ts = [-1]
    for t in (0.0, 0.0, 0.0, 0.01, 0.01, 0.02):
        ts.append(next_timestamp(ts[-1], t))
    assert ts[1:] == [0, 1, 2, 1000, 1001, 2000]
    with pytest.raises(ValueError):
        signing_timestamp(-1.0)


def test_link_ids_are_receiver_system_ids() -> None:
    assert link_id(NodeId.uav(3).system_id) == 3
    assert link_id(NodeId.leader(1).system_id) == 254
    with pytest.raises(ValueError):
        link_id(255)


def test_signed_packets_interoperate_with_pymavlink() -> None:
    # pymavlink with the key accepts our signed packets ...
    rx = mavlink.MAVLink(None)
    rx.signing.secret_key = KEY
    msg = rx.decode(bytearray(packet(5_000)))
    assert msg.get_type() == "LOCAL_POSITION_NED" and msg._signed and msg._link_id == 1
    # ... and our verifier accepts pymavlink's.
    tx = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    tx.signing.secret_key, tx.signing.link_id, tx.signing.sign_outgoing = KEY, 1, True
    tx.signing.timestamp = 10_000
    data = uav_state_message(1.0, (1, 2, 3), (0, 0, 0)).pack(tx)
    assert check(SignatureVerifier(KEY, 1, max_ahead=0.01), data, now=0.1) is None


def test_rejection_reasons() -> None:
    v = SignatureVerifier(KEY, expected_link_id=1, max_ahead=1.0)
    assert check(v, packet(1_000)) is None
    unsigned = frame_packet(PAYLOAD, 1, 2, 1, signed=False)
    assert check(v, unsigned) is Rejection.UNSIGNED
    assert check(v, packet(2_000, key=OTHER_KEY)) is Rejection.BAD_SIGNATURE
    tampered = bytearray(packet(2_000))
    tampered[-1] ^= 0xFF
    assert check(v, bytes(tampered)) is Rejection.BAD_SIGNATURE
    assert check(v, packet(2_000, link=3)) is Rejection.WRONG_LINK  # captured on link 3
    assert check(v, packet(1_000)) is Rejection.REPLAY  # same timestamp again
    assert check(v, packet(3_000)) is None
    assert check(v, packet(2_500)) is Rejection.OUT_OF_ORDER  # never seen, but older
    assert check(v, packet(3_000)) is Rejection.REPLAY
    assert check(v, packet(3_001)) is None
    assert check(v, packet(100_001)) is Rejection.FUTURE_TIMESTAMP  # 1.00001 s ahead of now = 0
    assert check(v, packet(100_000)) is None  # exactly max_ahead: still accepted


def test_new_stream_too_far_behind_is_stale() -> None:
    v = SignatureVerifier(KEY, 1, max_ahead=0.01)
    now = 100.0  # s
    assert check(v, packet(signing_timestamp(now) - NEW_STREAM_WINDOW - 1), now) is Rejection.STALE_TIMESTAMP
    assert check(v, packet(signing_timestamp(now) - NEW_STREAM_WINDOW + 1), now) is None


def test_forged_future_timestamp_does_not_poison_the_stream() -> None:
    """A packet with a wrong key never advances the stream (pymavlink's check_signature would),
    nor does a validly signed one from the future, nor one that is only verified."""
    v = SignatureVerifier(KEY, 1, max_ahead=0.01)
    assert check(v, packet(1_000), now=0.01) is None
    forged = packet(2**48 - 1, key=bytes(32))
    assert check(v, forged, now=0.01) is Rejection.BAD_SIGNATURE
    assert check(v, packet(2**48 - 1), now=0.01) is Rejection.FUTURE_TIMESTAMP
    assert check(v, packet(2_000), now=0.02) is None
    # verify() records nothing: the receiver records only packets it finally accepts.
    ahead = packet(2_500)
    frame = parse_datagram(ahead)
    assert v.verify(ahead, frame.signed, frame.system_id, frame.component_id, 0.02) is None
    assert check(v, packet(2_400), now=0.02) is None


def test_old_replays_beyond_memory_are_still_replays() -> None:
    v = SignatureVerifier(KEY, 1, max_ahead=1.0)
    first = packet(1)
    assert check(v, first) is None
    for ts in range(2, 5000):
        assert check(v, packet(ts)) is None
    assert check(v, first) is Rejection.REPLAY
