"""MAVLink 2 message signing: keys, deterministic timestamps, link ids and verification.

* Key: 32 bytes per network, fresh from the OS CSPRNG (:func:`new_key`, ``secrets``) unless one
  is given. It is held in memory only; records carry only :func:`key_fingerprint` (sha256 of the
  key), never the key. A given key (``comms.key`` of a scenario) makes the signed traffic, and so
  the ``.tlog``, byte-identical from run to run, but then anyone who has the scenario file can
  sign packets. :func:`derive_key` (the seed-derived key of earlier versions) is public
  knowledge and never used by the network.
* Timestamps: MAVLink counts 10 us units since 2015-01-01T00:00:00Z. Here simulation time 0 IS
  that epoch, so a packet sampled at ``t`` s is stamped ``round(t * 1e5)``, bumped to stay
  strictly increasing per stream (:func:`next_timestamp`). No wall clock is read.
* Link ids: the directed link ``sender -> receiver`` signs with link id = the RECEIVER's system
  id (< 255). The link ids of one sender's links are therefore distinct, so a packet captured on
  one of its links and replayed on another is rejected (``wrong_link``).
* Verification (:class:`SignatureVerifier`) follows the MAVLink 2 rules, done here rather than
  by pymavlink's ``MAVLink.check_signature`` because that one records a stream's timestamp
  before it has checked the signature (a forged packet with a far-future timestamp would then
  make every later genuine packet look like a replay), does not check the link id and reports a
  single reason. The order is: signature present, signature valid, link id, timestamp not ahead
  of the receiver's clock (by more than ``max_ahead``), timestamp newer than the stream's. A
  timestamp not newer than its stream's newest is refused (MAVLink 2 accepts only increasing
  timestamps): as ``replay`` if it was accepted before (or is older than the last 1024 to 2048
  accepted ones), else as ``out_of_order`` (a packet overtaken on the link, e.g. by jitter).
  :meth:`SignatureVerifier.verify` records nothing: the receiver calls
  :meth:`SignatureVerifier.record` only once the packet passed its content checks too, so a
  rejected packet never advances its stream.
"""

from __future__ import annotations

import bisect
import hashlib
import math
import secrets
import struct
from enum import Enum

__all__ = [
    "KEY_LEN",
    "MAVLINK_EPOCH_UNIX_S",
    "NEW_STREAM_WINDOW",
    "Rejection",
    "SignatureVerifier",
    "derive_key",
    "key_fingerprint",
    "link_id",
    "new_key",
    "next_timestamp",
    "sign_packet",
    "signing_timestamp",
]

#: Length of a MAVLink 2 secret key, bytes.
KEY_LEN = 32
#: 2015-01-01T00:00:00Z in Unix seconds: the MAVLink signing epoch = simulation time 0.
MAVLINK_EPOCH_UNIX_S = 1_420_070_400
#: Signing timestamp units per second (one unit = 10 us).
_TICKS_PER_S = 100_000
#: A new stream's first timestamp may be at most this many units (60 s) behind the receiver's clock.
NEW_STREAM_WINDOW = 60 * _TICKS_PER_S
#: Accepted timestamps remembered per stream (at least) to tell a replay from a reordered packet.
_REMEMBERED = 1024
_KEY_DOMAIN = b"uavform/comms/mavlink2-signing-key/v1\x00"
# Link id and timestamp in one struct call (0.15 us against 0.45 us for bytes() + to_bytes()).
_LINK_AND_TIMESTAMP = struct.Struct("<BQ").pack
_sha256 = hashlib.sha256
_TIMESTAMP_END = 1 << 48


def new_key() -> bytes:
    """A fresh 32-byte secret key from the OS CSPRNG (``secrets.token_bytes``): each network's default."""
    return secrets.token_bytes(KEY_LEN)


def derive_key(seed: int) -> bytes:
    """sha256(domain || seed): the seed-derived key of earlier versions. NOT a secret (the seed
    is in the scenario, the domain in the source): the network never uses it. Kept only for
    code that checks a key is not this one."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    return hashlib.sha256(_KEY_DOMAIN + str(seed).encode("ascii")).digest()


def key_fingerprint(key: bytes) -> str:
    """sha256 of the key, hex: the only form in which a key may appear in records."""
    return hashlib.sha256(_checked_key(key)).hexdigest()


def _checked_key(key: bytes) -> bytes:
    if not isinstance(key, bytes | bytearray) or len(key) != KEY_LEN:
        raise ValueError(f"a MAVLink 2 secret key is {KEY_LEN} bytes")
    return bytes(key)


def signing_timestamp(t: float) -> int:
    """Signing timestamp (10 us units since 2015-01-01 = sim time 0) of sim time ``t`` (s)."""
    if not (math.isfinite(t) and t >= 0.0):
        raise ValueError(f"simulation time must be finite and >= 0 s, got {t!r}")
    return round(t * _TICKS_PER_S)


def link_id(receiver_system_id: int) -> int:
    """Link id of a directed link: the receiver's MAVLink system id (1..254)."""
    if not 1 <= receiver_system_id <= 254:
        raise ValueError(f"system id must be in [1, 254], got {receiver_system_id}")
    return receiver_system_id


def next_timestamp(last: int, t: float) -> int:
    """The signing timestamp of a packet sampled at sim time ``t`` (s) on a stream whose previous
    packet had ``last``: ``max(signing_timestamp(t), last + 1)``, so strictly increasing."""
    ts = signing_timestamp(t)
    return ts if ts > last else last + 1


def sign_packet(frame: bytes, key: bytes, link: int, timestamp: int) -> bytes:
    """Append the MAVLink 2 signature block to ``frame`` (header with the signed flag, payload,
    CRC): link id (1 byte), timestamp (6 bytes, little-endian, 10 us units) and the first 6 bytes
    of sha256(key || frame || link id || timestamp), as ``MAVLink_message.sign_packet`` does."""
    if not 0 <= timestamp < _TIMESTAMP_END:
        raise ValueError(f"a signing timestamp is 48 bits (0 to {_TIMESTAMP_END - 1}), got {timestamp!r}")
    block = frame + _LINK_AND_TIMESTAMP(link, timestamp)[:7]  # 7 of the 9 bytes: link id, 48-bit stamp
    return block + _sha256(key + block).digest()[:6]


class Rejection(str, Enum):
    """Why a well-formed packet from a known neighbour was refused: authentication (the first
    seven, :class:`SignatureVerifier`), or content the receiver cannot trust (the last three,
    checked by :class:`uavform.comms.node.MavlinkNode` with or without signing)."""

    UNSIGNED = "unsigned"
    """No signature (includes every MAVLink 1 packet)."""
    BAD_SIGNATURE = "bad_signature"
    """The 48-bit signature does not match the run's key."""
    WRONG_LINK = "wrong_link"
    """Validly signed, but for another link (cross-link replay)."""
    REPLAY = "replay"
    """Timestamp already accepted on its stream: a replayed (or duplicated) packet."""
    OUT_OF_ORDER = "out_of_order"
    """Timestamp older than the stream's newest but never accepted: overtaken by a later packet."""
    STALE_TIMESTAMP = "stale_timestamp"
    """First packet of a stream more than 60 s behind the receiver's clock."""
    FUTURE_TIMESTAMP = "future_timestamp"
    """Signing timestamp ahead of the receiver's clock by more than ``max_ahead``."""
    NON_FINITE = "non_finite"
    """A position or velocity component is NaN or infinite."""
    IMPLAUSIBLE = "implausible"
    """Position farther than 1e6 m from the origin or speed above 1e3 m/s (norms)."""
    FUTURE_SAMPLE = "future_sample"
    """``time_boot_ms`` (the sampling time) ahead of the receiver's clock by more than ``max_ahead``."""


class SignatureVerifier:
    """Verifies incoming signed packets for one receiver (streams: (link id, system, component)).

    ``max_ahead`` (s): how far a signing timestamp may lie ahead of the receiver's simulation
    time (the network uses one publication period plus the 1 ms quantisation of time_boot_ms:
    no genuine packet is ever ahead, the margin only absorbs the per-stream bumps).
    """

    def __init__(self, key: bytes, expected_link_id: int, *, max_ahead: float) -> None:
        if not (math.isfinite(max_ahead) and max_ahead >= 0.0):
            raise ValueError(f"max_ahead must be finite and >= 0 s, got {max_ahead!r}")
        self._key = _checked_key(key)
        self._link_id = expected_link_id
        self._ahead = round(max_ahead * _TICKS_PER_S)
        # Per stream, its accepted timestamps in ascending order (the last 1024 to 2048).
        self._accepted: dict[tuple[int, int, int], list[int]] = {}
        # The packet last passed by verify(), its stream and timestamp (saves record() the work).
        self._verified: tuple[bytes, tuple[int, int, int], int] | None = None

    def verify(self, packet: bytes, signed: bool, system_id: int, component_id: int, now: float) -> Rejection | None:
        """None if ``packet`` (one whole MAVLink frame) is authentic and fresh, else the reason.

        ``now`` is the receiver's simulation time (s). Records nothing: call :meth:`record`
        once the packet is accepted.
        """
        if not signed:
            return Rejection.UNSIGNED
        if hashlib.sha256(self._key + packet[:-6]).digest()[:6] != packet[-6:]:
            return Rejection.BAD_SIGNATURE
        if packet[-13] != self._link_id:
            return Rejection.WRONG_LINK
        timestamp = int.from_bytes(packet[-12:-6], "little")
        clock = round(now * _TICKS_PER_S)
        if timestamp > clock + self._ahead:
            return Rejection.FUTURE_TIMESTAMP
        stream = (packet[-13], system_id, component_id)
        accepted = self._accepted.get(stream)
        if accepted is None:
            if timestamp + NEW_STREAM_WINDOW < clock:
                return Rejection.STALE_TIMESTAMP
        elif timestamp <= accepted[-1]:
            # Both are refused, as MAVLink 2 requires; the reason tells them apart.
            i = bisect.bisect_left(accepted, timestamp)
            if i == 0 or accepted[i] == timestamp:
                return Rejection.REPLAY
            return Rejection.OUT_OF_ORDER
        self._verified = (packet, stream, timestamp)
        return None

    def fresh_timestamp(self, packet: bytes, stream: tuple[int, int, int], now: float) -> int:
        """The signing timestamp of a signed ``packet`` of ``stream`` = (this verifier's link id,
        the system and component ids it claims) if :meth:`verify` passes it, else -1; ``now`` is
        the receiver's simulation time (s).

        The receive path's one-pass check: the same conditions as :meth:`verify`, without the
        reason (call :meth:`verify` for it when this is -1). Records nothing: :meth:`commit`
        the timestamp once the packet is accepted.
        """
        if packet[-13] != self._link_id:
            return -1
        timestamp = int.from_bytes(packet[-12:-6], "little")
        clock = round(now * _TICKS_PER_S)
        if timestamp > clock + self._ahead:
            return -1
        accepted = self._accepted.get(stream)
        if accepted is None:
            if timestamp + NEW_STREAM_WINDOW < clock:
                return -1
        elif timestamp <= accepted[-1]:
            return -1
        if _sha256(self._key + packet[:-6]).digest()[:6] != packet[-6:]:
            return -1
        return timestamp

    def record(self, packet: bytes, system_id: int, component_id: int) -> None:
        """Record the timestamp of ``packet``, verified by :meth:`verify`, as accepted on its stream."""
        verified = self._verified
        if verified is not None and verified[0] is packet:
            _, stream, timestamp = verified
        else:
            timestamp = int.from_bytes(packet[-12:-6], "little")
            stream = (packet[-13], system_id, component_id)
        self._verified = None
        self.commit(stream, timestamp)

    def commit(self, stream: tuple[int, int, int], timestamp: int) -> None:
        """Record ``timestamp`` as accepted on ``stream`` (link id, system id, component id)."""
        accepted = self._accepted.get(stream)
        if accepted is None:
            self._accepted[stream] = [timestamp]
            return
        accepted.append(timestamp)
        if len(accepted) > 2 * _REMEMBERED:
            del accepted[:_REMEMBERED]

    def check(self, packet: bytes, signed: bool, system_id: int, component_id: int, now: float) -> Rejection | None:
        """:meth:`verify`, then :meth:`record` if the packet passed (for receivers without
        content checks)."""
        rejection = self.verify(packet, signed, system_id, component_id, now)
        if rejection is None:
            self.record(packet, system_id, component_id)
        return rejection
