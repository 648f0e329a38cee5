"""Node identities, the three MAVLink 2 message kinds of the formation network, and framing.

Identities (MAVLink system id, component id, HEARTBEAT type):

* UAV ``i`` (i >= 1): system id ``i``, component ``MAV_COMP_ID_AUTOPILOT1`` (1),
  ``MAV_TYPE_QUADROTOR`` with ``MAV_AUTOPILOT_GENERIC``.
* virtual leader ``k`` (k >= 1): system id ``255 - k`` (254, 253, ...: downward from the top),
  component ``MAV_COMP_ID_MISSIONPLANNER`` (190), ``MAV_TYPE_GCS`` with ``MAV_AUTOPILOT_INVALID``.
  A virtual leader does not fly: it is a ground-side reference generator that supplies position
  set-points, which is what MAVLink calls a GCS / mission-planner component. Announcing it as a
  GCS also keeps standard tools from listing it as a vehicle.

System ids are 1..254 (0 is broadcast, 255 the customary id of a real ground station), so UAVs
1..N and leaders 1..L never share an id as long as ``N + L <= 254``; :func:`check_system_ids`
refuses more (:class:`SystemIdError`).

Messages, all from pymavlink's common dialect (MAVLink 2):

* ``HEARTBEAT`` (1 Hz, simulation time) from every node;
* ``LOCAL_POSITION_NED`` (position m, velocity m/s, NED) from every UAV;
* ``POSITION_TARGET_LOCAL_NED`` (position + velocity, ``MAV_FRAME_LOCAL_NED``, ``type_mask``
  ignoring accelerations, yaw and yaw rate) from every virtual leader.

``time_boot_ms`` carries the SAMPLING time of the state, in ms of simulation time (rounded to
the nearest ms). Positions and velocities travel as float32 (the MAVLink field type) in NED; the
conversion from and to the plant's ENU frame happens here (:mod:`uavform.comms.frames`).

Framing: one MAVLink packet per UDP datagram. Messages are built as pymavlink message objects
(the network's two state messages are packed straight from their fields by
:func:`uav_state_payload` and :func:`leader_state_payload`, the same bytes without the object);
their payload is packed with the dialect's own ``struct`` layout (wire order, MAVLink 2 trailing
zeros removed) and framed once per link (:func:`frame_packet`; the signature block is added by
:func:`uavform.comms.signing.sign_packet`). This is what ``MAVLink_message.pack`` does, byte for byte (the
tests check it), without pymavlink's per-call objects, so that one payload is packed once
however many links carry it. :func:`parse_datagram` checks the frame (length, flags, CRC with the
dialect's CRC_EXTRA) and unpacks the payload with the dialect's layout; every failure has a
reason (:class:`BadPacket`). Tools such as ``mavutil`` read the packets unchanged.
"""

from __future__ import annotations

import math
import operator
import struct
from enum import Enum
from collections.abc import Callable, Iterable
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from pymavlink.dialects.v20 import common as mavlink

from uavform.comms.frames import enu_to_ned_xyz

__all__ = [
    "BadPacket",
    "Frame",
    "LEADER_COMPONENT_ID",
    "MAX_LEADER_ID",
    "MAX_PACKET_LEN",
    "MAX_POSITION_M",
    "MAX_SPEED_M_S",
    "MAX_SYSTEM_ID",
    "MAX_UAV_ID",
    "MessageSpec",
    "NodeId",
    "PacketError",
    "Payload",
    "StateSample",
    "SystemIdError",
    "TARGET_TYPE_MASK",
    "UAV_COMPONENT_ID",
    "check_system_ids",
    "crc16",
    "heartbeat_message",
    "leader_state_message",
    "leader_state_payload",
    "frame_packet",
    "frame_packets",
    "message_spec",
    "parse_datagram",
    "payload_of",
    "sampling_time_s",
    "state_from_frame",
    "state_from_values",
    "time_boot_ms",
    "uav_state_message",
    "uav_state_payload",
]

#: Largest MAVLink 2 packet, bytes: 10 header + 255 payload + 2 CRC + 13 signature.
MAX_PACKET_LEN = 280
#: Component id of every UAV node (MAV_COMP_ID_AUTOPILOT1).
UAV_COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
#: Component id of every virtual-leader node (MAV_COMP_ID_MISSIONPLANNER).
LEADER_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER
#: Largest system id a node gets: 0 is broadcast, 255 the customary id of a real ground station.
MAX_SYSTEM_ID = 254
#: Largest UAV number (UAV i has system id i); with leaders, see :func:`check_system_ids`.
MAX_UAV_ID = MAX_SYSTEM_ID
#: Largest leader number (leader k has system id 255 - k); with UAVs, see :func:`check_system_ids`.
MAX_LEADER_ID = MAX_SYSTEM_ID
#: A received position farther than this from the origin (m, norm) is physically absurd.
MAX_POSITION_M = 1e6
#: A received velocity faster than this (m/s, norm) is physically absurd.
MAX_SPEED_M_S = 1e3
#: POSITION_TARGET_LOCAL_NED.type_mask: use position and velocity; ignore acceleration, yaw, yaw rate.
TARGET_TYPE_MASK = (
    mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
_POS_VEL_BITS = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
_UINT32_MAX = 2**32 - 1
_FLOAT32_MAX = float(np.finfo(np.float32).max)
_F64 = np.dtype(np.float64)  # native float64 (other byte orders take the general branch of _ned)


class NodeId(NamedTuple):
    """A node of the network: ``NodeId("uav", i)`` or ``NodeId("leader", k)`` (1-based)."""

    kind: str
    """``"uav"`` or ``"leader"``."""
    number: int
    """UAV number i or virtual-leader number k (1..254; together: :func:`check_system_ids`)."""

    @classmethod
    def uav(cls, i: int) -> NodeId:
        """UAV ``i`` (system id ``i``)."""
        return cls("uav", _checked_number(i, MAX_UAV_ID, "UAV"))

    @classmethod
    def leader(cls, k: int) -> NodeId:
        """Virtual leader ``k`` (system id ``255 - k``)."""
        return cls("leader", _checked_number(k, MAX_LEADER_ID, "leader"))

    @property
    def system_id(self) -> int:
        """MAVLink system id: i for UAV i, 255 - k for leader k (254, 253, ...)."""
        return self.number if self.kind == "uav" else MAX_SYSTEM_ID + 1 - self.number

    @property
    def component_id(self) -> int:
        """MAVLink component id: 1 (autopilot) for UAVs, 190 (mission planner) for leaders."""
        return UAV_COMPONENT_ID if self.kind == "uav" else LEADER_COMPONENT_ID

    @property
    def mav_type(self) -> int:
        """HEARTBEAT.type: MAV_TYPE_QUADROTOR for UAVs, MAV_TYPE_GCS for leaders."""
        return mavlink.MAV_TYPE_QUADROTOR if self.kind == "uav" else mavlink.MAV_TYPE_GCS

    @property
    def label(self) -> str:
        """Short name for records: ``"uav3"``, ``"leader1"``."""
        return f"{self.kind}{self.number}"


class SystemIdError(ValueError):
    """More UAVs and virtual leaders than MAVLink system ids (``N + L <= 254``)."""


def check_system_ids(n_uavs: int, n_leaders: int) -> None:
    """Raise :class:`SystemIdError` unless UAVs 1..``n_uavs`` (system ids 1..N) and leaders
    1..``n_leaders`` (system ids 254 downward) fit the 254 ids without sharing one."""
    if n_uavs + n_leaders > MAX_SYSTEM_ID:
        raise SystemIdError(
            f"{n_uavs} UAVs and {n_leaders} virtual leaders need {n_uavs + n_leaders} MAVLink system ids, "
            f"more than the {MAX_SYSTEM_ID} there are (UAVs 1..N, leaders 254 downward: "
            f"N + leaders <= {MAX_SYSTEM_ID})"
        )


def _checked_number(n: int, upper: int, what: str) -> int:
    try:
        number = operator.index(n)
    except TypeError:
        number = None
    if isinstance(n, bool) or number is None or not 1 <= number <= upper:
        raise ValueError(f"{what} number must be an int in [1, {upper}], got {n!r}")
    return number


class StateSample(NamedTuple):
    """A neighbour state as decoded from one message (ENU world frame)."""

    sampling_time: float
    """s, simulation time at which the sender sampled the state (from time_boot_ms)."""
    position_enu: tuple[float, float, float]
    """m, ENU."""
    velocity_enu: tuple[float, float, float]
    """m/s, ENU."""


def time_boot_ms(t: float) -> int:
    """``time_boot_ms`` field (ms, uint32) for sampling time ``t`` (s, simulation time, >= 0)."""
    ms = round(t * 1000.0) if math.isfinite(t) else -1
    if not 0 <= ms <= _UINT32_MAX:
        raise ValueError(f"sampling time must be finite, >= 0 s and < 49.7 days, got {t!r}")
    return ms


def sampling_time_s(ms: int) -> float:
    """Sampling time (s, simulation time) from a ``time_boot_ms`` field (ms)."""
    return ms / 1000.0


def _ned(v: ArrayLike, name: str) -> tuple[float, float, float]:
    """ENU (2 or 3 components; 2 means z = 0) to an NED tuple of floats."""
    if type(v) is np.ndarray and v.dtype is _F64 and v.shape == (3,):
        x, y, z = v.tolist()  # the loop's case: 0.4 us against 1.1 us for three float() calls
    elif isinstance(v, list | tuple) and len(v) == 3 or isinstance(v, np.ndarray) and v.shape == (3,):
        x, y, z = float(v[0]), float(v[1]), float(v[2])
    else:
        comps = [float(c) for c in np.asarray(v, dtype=float).reshape(-1)]
        if len(comps) == 2:
            comps.append(0.0)
        if len(comps) != 3:
            raise ValueError(f"{name} must have 2 or 3 components, got {len(comps)}")
        x, y, z = comps
    if not (abs(x) <= _FLOAT32_MAX and abs(y) <= _FLOAT32_MAX and abs(z) <= _FLOAT32_MAX):
        raise ValueError(f"{name} must be finite and fit a float32 field, got {v!r}")
    return enu_to_ned_xyz(x, y, z)


def heartbeat_message(node: NodeId) -> mavlink.MAVLink_heartbeat_message:
    """The HEARTBEAT of ``node`` (type and autopilot as in the module docstring; MAV_STATE_ACTIVE)."""
    if node.kind == "uav":
        autopilot = mavlink.MAV_AUTOPILOT_GENERIC
        base_mode = mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    else:
        autopilot, base_mode = mavlink.MAV_AUTOPILOT_INVALID, 0
    return mavlink.MAVLink_heartbeat_message(
        node.mav_type, autopilot, base_mode, 0, mavlink.MAV_STATE_ACTIVE, 3
    )


def uav_state_message(
    t_sample: float, position_enu: ArrayLike, velocity_enu: ArrayLike
) -> mavlink.MAVLink_local_position_ned_message:
    """LOCAL_POSITION_NED of a UAV state sampled at ``t_sample`` (s); inputs ENU (m, m/s; 2 components mean z = 0)."""
    x, y, z = _ned(position_enu, "position_enu")
    vx, vy, vz = _ned(velocity_enu, "velocity_enu")
    return mavlink.MAVLink_local_position_ned_message(time_boot_ms(t_sample), x, y, z, vx, vy, vz)


def leader_state_message(
    t_sample: float, position_enu: ArrayLike, velocity_enu: ArrayLike
) -> mavlink.MAVLink_position_target_local_ned_message:
    """POSITION_TARGET_LOCAL_NED of a leader reference sampled at ``t_sample`` (s); ENU inputs."""
    x, y, z = _ned(position_enu, "position_enu")
    vx, vy, vz = _ned(velocity_enu, "velocity_enu")
    return mavlink.MAVLink_position_target_local_ned_message(
        time_boot_ms(t_sample), mavlink.MAV_FRAME_LOCAL_NED, TARGET_TYPE_MASK,
        x, y, z, vx, vy, vz, 0.0, 0.0, 0.0, 0.0, 0.0,
    )


def _wire_index(cls: type[mavlink.MAVLink_message], *names: str) -> tuple[int, ...]:
    return tuple(cls.ordered_fieldnames.index(n) for n in names)


_STATE_FIELDS = ("time_boot_ms", "x", "y", "z", "vx", "vy", "vz")
_LPN = operator.itemgetter(*_wire_index(mavlink.MAVLink_local_position_ned_message, *_STATE_FIELDS))
_PTL = operator.itemgetter(*_wire_index(mavlink.MAVLink_position_target_local_ned_message, *_STATE_FIELDS))
_PTL_FRAME, _PTL_MASK = _wire_index(
    mavlink.MAVLink_position_target_local_ned_message, "coordinate_frame", "type_mask"
)
_LPN_ID = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_PTL_ID = mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED
_FRAME_LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED
_new_tuple = tuple.__new__


def state_from_frame(frame: Frame) -> StateSample:
    """The ENU state carried by a LOCAL_POSITION_NED or POSITION_TARGET_LOCAL_NED frame.

    Raises :class:`PacketError` (``"unexpected_message"``) for any other message, or for a
    set-point not in MAV_FRAME_LOCAL_NED or whose type_mask ignores position or velocity.
    """
    return state_from_values(frame.msg_id, frame.values)


def state_from_values(msg_id: int, v: tuple[Any, ...]) -> StateSample:
    """:func:`state_from_frame` from a message id and its payload values in wire order."""
    if msg_id == _LPN_ID:
        fields = _LPN
    elif msg_id == _PTL_ID:
        if v[_PTL_FRAME] != _FRAME_LOCAL_NED or v[_PTL_MASK] & _POS_VEL_BITS:
            raise PacketError(BadPacket.UNEXPECTED_MESSAGE)
        fields = _PTL
    else:
        raise PacketError(BadPacket.UNEXPECTED_MESSAGE)
    t, x, y, z, vx, vy, vz = fields(v)
    # sampling_time_s and ned_to_enu_xyz written out, and the tuple built without NamedTuple's
    # Python-level __new__: 0.30 us against 0.67 us per received state (the tests compare them).
    return _new_tuple(StateSample, (t / 1000.0, (y, x, -z), (vy, vx, -vz)))


class BadPacket(str, Enum):
    """Why a datagram was dropped before any signature check (counted per node)."""

    OVERSIZED = "oversized"
    """Longer than MAX_PACKET_LEN (280 bytes)."""
    TRUNCATED = "truncated"
    """Shorter than its header says (or than a header)."""
    MALFORMED = "malformed"
    """Not a MAVLink start byte, unknown incompat flags, or bytes after the packet."""
    BAD_CRC = "bad_crc"
    """Checksum (with CRC_EXTRA) does not match."""
    UNKNOWN_MESSAGE = "unknown_message"
    """Message id not in the common dialect."""
    UNKNOWN_SYSTEM = "unknown_system"
    """Source system id is no node of this network."""
    NOT_NEIGHBOUR = "not_neighbour"
    """Source is a node of the network without a link to this receiver."""
    UNEXPECTED_MESSAGE = "unexpected_message"
    """Authentic, but not a message this receiver uses from that sender."""


class PacketError(Exception):
    """A datagram that cannot be used, with its :class:`BadPacket` reason."""

    def __init__(self, reason: BadPacket) -> None:
        super().__init__(reason.value)
        self.reason = reason


class Payload(NamedTuple):
    """A message's packed MAVLink 2 payload, ready to be framed for any number of links."""

    msg_id: int
    name: str
    """MAVLink message name, e.g. ``"HEARTBEAT"``."""
    crc_extra: int
    body: bytes
    """Payload in wire order, trailing zero bytes removed (at least one byte kept)."""


# Per message class: None if every field is a scalar, else each wire field's array length (0:
# scalar). Numeric arrays (HOME_POSITION.q) are packed element by element, as pymavlink does.
_ARRAYS: dict[type[mavlink.MAVLink_message], tuple[int, ...] | None] = {}


def _array_lengths(cls: type[mavlink.MAVLink_message]) -> tuple[int, ...] | None:
    lengths = tuple(cls.array_lengths)  # wire order, as ordered_fieldnames; fieldtypes is not
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    for name, n in zip(cls.ordered_fieldnames, lengths, strict=True):
        if n and types[name] == "char":
            raise ValueError(f"{cls.msgname}.{name}: char array fields are not supported")
    result = lengths if any(lengths) else None
    _ARRAYS[cls] = result
    return result


def payload_of(msg: mavlink.MAVLink_message) -> Payload:
    """Pack a pymavlink message's payload with its dialect layout (numeric arrays flattened;
    char arrays are not supported: ValueError)."""
    cls = type(msg)
    lengths = _ARRAYS[cls] if cls in _ARRAYS else _array_lengths(cls)
    if lengths is None:
        values = [getattr(msg, name) for name in cls.ordered_fieldnames]
    else:
        values = []
        for name, n in zip(cls.ordered_fieldnames, lengths):
            value = getattr(msg, name)
            if not n:
                values.append(value)
            elif len(value) != n:
                raise ValueError(f"{cls.msgname}.{name} must have {n} elements, got {len(value)}")
            else:
                values.extend(value)
    body = cls.unpacker.pack(*values)
    return Payload(cls.id, cls.msgname, cls.crc_extra, body.rstrip(b"\0") or body[:1])


# The two state payloads packed straight from their fields, without a pymavlink message object:
# 1.3 us against 3.8 us for uav_state_message + payload_of (measured, 6-UAV loop). The fields
# must be in the wire order assumed here; the tests check the bytes against pymavlink's.
_LPN_CLS = mavlink.MAVLink_local_position_ned_message
_PTL_CLS = mavlink.MAVLink_position_target_local_ned_message
if (tuple(_LPN_CLS.ordered_fieldnames) != _STATE_FIELDS
        or tuple(_PTL_CLS.ordered_fieldnames) != (*_STATE_FIELDS, "afx", "afy", "afz", "yaw", "yaw_rate",
                                                  "type_mask", "coordinate_frame")):
    raise ImportError("pymavlink's LOCAL_POSITION_NED / POSITION_TARGET_LOCAL_NED wire order changed")
_LPN_PACK = _LPN_CLS.unpacker.pack
_PTL_PACK = _PTL_CLS.unpacker.pack


def _payload(cls: type[mavlink.MAVLink_message], body: bytes) -> Payload:
    # tuple.__new__: without NamedTuple's Python-level __new__ (0.1 us less per message)
    return _new_tuple(Payload, (cls.id, cls.msgname, cls.crc_extra, body.rstrip(b"\0") or body[:1]))


def uav_state_payload(t_sample: float, position_enu: ArrayLike, velocity_enu: ArrayLike) -> Payload:
    """``payload_of(uav_state_message(...))``, packed directly (same bytes, same checks)."""
    x, y, z = _ned(position_enu, "position_enu")
    vx, vy, vz = _ned(velocity_enu, "velocity_enu")
    return _payload(_LPN_CLS, _LPN_PACK(time_boot_ms(t_sample), x, y, z, vx, vy, vz))


def leader_state_payload(t_sample: float, position_enu: ArrayLike, velocity_enu: ArrayLike) -> Payload:
    """``payload_of(leader_state_message(...))``, packed directly (same bytes, same checks)."""
    x, y, z = _ned(position_enu, "position_enu")
    vx, vy, vz = _ned(velocity_enu, "velocity_enu")
    return _payload(_PTL_CLS, _PTL_PACK(time_boot_ms(t_sample), x, y, z, vx, vy, vz, 0.0, 0.0, 0.0, 0.0, 0.0,
                                        TARGET_TYPE_MASK, mavlink.MAV_FRAME_LOCAL_NED))


_V2_HEADER = struct.Struct("<BBBBBBBHB")
_V1_HEADER = struct.Struct("<BBBBBB")
# The dialect's constants as module globals, and one byte per value: the framing and parsing run
# for every datagram (looking them up on the pymavlink module cost ~0.3 us per packet).
_MARKER_V2, _MARKER_V1 = mavlink.PROTOCOL_MARKER_V2, mavlink.PROTOCOL_MARKER_V1
_IFLAG_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_HEADER_LEN_V2, _HEADER_LEN_V1 = mavlink.HEADER_LEN_V2, mavlink.HEADER_LEN_V1
_SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_BYTE = tuple(bytes((i,)) for i in range(256))


def _x25_python(data: bytes) -> int:
    return mavlink.x25crc(data).crc


#: CRC-16/MCRF4XX (X.25, initial value 0xFFFF) of ``data`` as MAVLink uses it (the caller appends
#: CRC_EXTRA): pymavlink's own, fastcrc's C function called directly (0.14 us for 40 bytes;
#: through a Python wrapper 0.22 us; ``binascii.crc_hqx`` on bit-reversed bytes 0.23 us), or
#: pymavlink's pure-Python x25crc where fastcrc is missing.
crc16: Callable[[bytes], int] = mavlink.mcrf4xx if mavlink.mcrf4xx is not None else _x25_python


def frame_packet(payload: Payload, seq: int, system_id: int, component_id: int, signed: bool) -> bytes:
    """A MAVLink 2 frame: header, payload, CRC. With ``signed`` the header's signed flag is set
    and the caller must append the 13-byte signature block (:func:`uavform.comms.signing.sign_packet`)."""
    return frame_packets(payload, (seq,), system_id, component_id, signed)[0]


def frame_packets(payload: Payload, seqs: Iterable[int], system_id: int, component_id: int,
                  signed: bool) -> list[bytes]:
    """:func:`frame_packet` of one payload for each sequence number of ``seqs`` (one per link),
    the bytes common to all of them built once. ValueError for an id or seq outside 0..255."""
    msg_id = payload.msg_id
    body = payload.body
    head = bytes((_MARKER_V2, len(body), _IFLAG_SIGNED if signed else 0, 0))
    tail = bytes((system_id, component_id, msg_id & 0xFF, msg_id >> 8 & 0xFF, msg_id >> 16)) + body
    crc_head, crc_tail = head[1:], tail + _BYTE[payload.crc_extra]
    frames = []
    for seq in seqs:
        if not 0 <= seq <= 0xFF:
            raise ValueError(f"a MAVLink seq is 0..255, got {seq!r}")
        b = _BYTE[seq]
        frames.append(head + b + tail + crc16(crc_head + b + crc_tail).to_bytes(2, "little"))
    return frames


class Frame(NamedTuple):
    """Facts of one well-framed MAVLink packet with a valid CRC (signature NOT yet checked)."""

    version: int
    """1 or 2."""
    signed: bool
    """True if the MAVLink 2 signature block is present."""
    seq: int
    system_id: int
    component_id: int
    msg_id: int
    name: str
    """MAVLink message name."""
    values: tuple[Any, ...]
    """Payload fields in WIRE order (the dialect's ``ordered_fieldnames``)."""


class MessageSpec(NamedTuple):
    """What parsing needs of one message class of the dialect."""

    msg_id: int
    name: str
    crc_extra: bytes
    """The CRC_EXTRA byte, as the one byte appended to the CRC'd bytes."""
    size: int
    """Bytes of the full (untruncated) payload."""
    unpack: Any
    """The payload's ``struct`` unpack (wire order)."""


_SPECS: dict[int, MessageSpec] = {}  # msg id -> its class's facts, filled on first use


def message_spec(msg_id: int) -> MessageSpec | None:
    """The dialect's facts of message ``msg_id`` (cached), None if the common dialect has no such message."""
    spec = _SPECS.get(msg_id)
    if spec is not None:
        return spec
    cls = mavlink.mavlink_map.get(msg_id)
    if cls is None:
        return None
    spec = _SPECS[msg_id] = MessageSpec(msg_id, cls.msgname, _BYTE[cls.crc_extra], cls.unpacker.size,
                                        cls.unpacker.unpack)
    return spec


def parse_datagram(data: bytes) -> Frame:
    """Frame-check, CRC-check and unpack one datagram holding exactly one MAVLink packet.

    Raises :class:`PacketError` with the reason. Signatures are checked by the caller
    (:class:`uavform.comms.signing.SignatureVerifier`).
    """
    n = len(data)
    if n > MAX_PACKET_LEN:
        raise PacketError(BadPacket.OVERSIZED)
    if n == 0:
        raise PacketError(BadPacket.TRUNCATED)
    magic = data[0]
    if magic == _MARKER_V2:
        if n < _HEADER_LEN_V2 + 2:
            raise PacketError(BadPacket.TRUNCATED)
        _, mlen, incompat, _, seq, sysid, compid, id_low, id_high = _V2_HEADER.unpack_from(data)
        if incompat & ~_IFLAG_SIGNED:
            raise PacketError(BadPacket.MALFORMED)
        signed = bool(incompat)
        start, version, msg_id = _HEADER_LEN_V2, 2, id_low | id_high << 16
    elif magic == _MARKER_V1:
        if n < _HEADER_LEN_V1 + 2:
            raise PacketError(BadPacket.TRUNCATED)
        _, mlen, seq, sysid, compid, msg_id = _V1_HEADER.unpack_from(data)
        signed, start, version = False, _HEADER_LEN_V1, 1
    else:
        raise PacketError(BadPacket.MALFORMED)
    end = start + mlen
    expected = end + 2 + (_SIGNATURE_LEN if signed else 0)
    if n < expected:
        raise PacketError(BadPacket.TRUNCATED)
    if n > expected:
        raise PacketError(BadPacket.MALFORMED)
    cls = _SPECS.get(msg_id) or message_spec(msg_id)
    if cls is None:
        raise PacketError(BadPacket.UNKNOWN_MESSAGE)
    if crc16(data[1:end] + cls.crc_extra) != int.from_bytes(data[end : end + 2], "little"):
        raise PacketError(BadPacket.BAD_CRC)
    size = cls.size
    body = data[start:end]
    if mlen < size:  # MAVLink 2 trailing-zero truncation
        body += bytes(size - mlen)
    elif mlen > size:  # longer than the dialect knows (newer extensions): ignore the rest
        body = body[:size]
    return Frame(version, signed, seq, sysid, compid, msg_id, cls.name, cls.unpack(body))
