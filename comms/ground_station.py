"""The ground-station stream: every UAV as a vehicle that a ground station puts on a map.

What a vehicle's autopilot would send to a ground station, one stream for the whole formation,
written to ``gcs.tlog`` and sent live on ``--mavlink-out`` (the same bytes, in the same order).
It is an output only: nothing here feeds the controllers, and it is independent of the
formation's links (UAVs that nobody listens to appear too).

Identity: UAV ``i`` is MAVLink system ``i``, component ``MAV_COMP_ID_AUTOPILOT1`` (1), its
HEARTBEAT that of :func:`uavform.comms.messages.heartbeat_message` (``MAV_TYPE_QUADROTOR``,
``MAV_AUTOPILOT_GENERIC``): QGroundControl creates a vehicle for a HEARTBEAT of component 1
from a non-zero system id whose type is a vehicle. MAVLink 2, **unsigned**, one seq counter
per system (so ``mavloss.py`` on ``gcs.tlog`` reports 0 %). The payloads are packed here with
the dialect's layouts and framed by :func:`uavform.comms.messages.frame_packet`: byte-identical
to pymavlink's ``pack`` of its message objects (the tests check it), without building them.

Messages and rates (Hz of simulation time; sample ``k`` is due at ``k / rate``, at the first
master step at or after it), per UAV in this order at a step:

* every 1 s (:data:`ANNOUNCE_RATE_HZ`, from t = 0): ``HEARTBEAT``, ``GPS_GLOBAL_ORIGIN`` and
  ``HOME_POSITION`` (both the :class:`GeoOrigin`; home is the local origin, x = y = z = 0), so
  that a ground station that connects late still gets them;
* at ``state_rate_hz`` (default :data:`STATE_RATE_HZ`): ``LOCAL_POSITION_NED``,
  ``GLOBAL_POSITION_INT`` and ``ATTITUDE``.

Frames: the plant is ENU (x east, y north, z up) with an FLU body (x forward, y left, z up) and
ZYX Euler angles ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (body to world, docs/plant.md); MAVLink's
local frame is NED and its body frame FRD. Hence (:func:`attitude_ned_frd`): roll unchanged,
pitch negated, yaw = pi/2 - yaw_ENU (wrapped to [-pi, pi)), body rates (p, -q, -r).
``GLOBAL_POSITION_INT``: lat/lon (degE7) of the ENU position on the WGS-84 ellipsoid around the
origin (:func:`enu_to_geodetic`), ``alt`` = origin altitude + up (mm, MSL), ``relative_alt`` = up
(mm above home), velocity NED (cm/s, int16, saturated), ``hdg`` = heading from north, clockwise
(cdeg). Timestamps: ``time_boot_ms`` = simulation time (ms); ``time_usec`` of the origin
messages = simulation time (us since "boot"). No wall clock is read: the same flight gives a
byte-identical ``gcs.tlog``.

A UAV whose state is not finite (or beyond :data:`uavform.comms.messages.MAX_POSITION_M`, or
the speed beyond :data:`uavform.comms.messages.MAX_SPEED_M_S`) sends no state at that step; the
master stops such a flight as diverged.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pymap3d
from numpy.typing import ArrayLike
from pymavlink.dialects.v20 import common as mavlink

from uavform.comms.frames import enu_to_ned_xyz
from uavform.comms.messages import (
    MAX_POSITION_M,
    MAX_SPEED_M_S,
    UAV_COMPONENT_ID,
    NodeId,
    Payload,
    frame_packet,
    heartbeat_message,
    payload_of,
    time_boot_ms,
)

__all__ = [
    "ANNOUNCE_RATE_HZ",
    "DEFAULT_ORIGIN",
    "GROUND_STATION_OUTPUTS",
    "STATE_RATE_HZ",
    "GeoOrigin",
    "GroundStationStream",
    "PacketSink",
    "attitude_ned_frd",
    "enu_to_geodetic",
]

logger = logging.getLogger(__name__)

#: Hz (simulation time): HEARTBEAT, GPS_GLOBAL_ORIGIN and HOME_POSITION of every UAV.
ANNOUNCE_RATE_HZ = 1.0
#: Hz (simulation time): default rate of LOCAL_POSITION_NED, GLOBAL_POSITION_INT and ATTITUDE.
STATE_RATE_HZ = 10.0
#: Plant outputs the stream reads (FMU names): ENU position (m) and velocity (m/s), ZYX Euler
#: angles (rad, FLU body in ENU), FLU body rates (rad/s).
GROUND_STATION_OUTPUTS = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r")

_DUE_TOL = 1e-6  # samples: sample k is due when t * rate >= k - 1e-6
_INT16 = (-32768, 32767)
_IDENTITY_Q = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class GeoOrigin:
    """Where the ENU origin (0, 0, 0) is on Earth: WGS-84 latitude and longitude (deg), and
    altitude (m above mean sea level). ValueError naming the bad value otherwise."""

    lat: float
    """deg, WGS-84, in [-90, 90]."""
    lon: float
    """deg, WGS-84, in [-180, 180]."""
    alt: float
    """m above mean sea level, in [-11000, 100000]."""

    def __post_init__(self) -> None:
        for name, low, high, unit in (("lat", -90.0, 90.0, "deg"), ("lon", -180.0, 180.0, "deg"),
                                      ("alt", -11000.0, 100000.0, "m")):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not low <= value <= high:
                raise ValueError(f"origin.{name} must be a number in [{low:g}, {high:g}] {unit}, got {value!r}")
            object.__setattr__(self, name, float(value))


#: The default origin: PX4 SITL's default home (Zurich, lat 47.397742 deg, lon 8.545594 deg,
#: 488.0 m MSL), which users of PX4 and QGroundControl recognise.
DEFAULT_ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)


def _lat_lon_e7(origin: GeoOrigin, rows: Iterable[Sequence[float]]) -> list[tuple[int, int]]:
    """(lat, lon) in degE7 (rounded half to even) of the ENU positions ``[east, north, up, ...]``
    (m) around ``origin``: :func:`enu_to_geodetic` (pymap3d), one call for all of them."""
    enu = np.array([row[0:3] for row in rows], dtype=float).reshape(-1, 3)
    if not len(enu):
        return []
    lat, lon, _ = enu_to_geodetic(origin, enu[:, 0], enu[:, 1], enu[:, 2])
    return [(_deg_e7(v), _deg_e7(w)) for v, w in zip(lat.tolist(), lon.tolist())]


def enu_to_geodetic(origin: GeoOrigin, east: ArrayLike, north: ArrayLike, up: ArrayLike
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """WGS-84 (lat deg, lon deg, alt m MSL) of ENU positions (m) around ``origin``.

    lat/lon: ``pymap3d.enu2geodetic`` (ENU -> ECEF -> geodetic on WGS-84, the tangent plane at
    the origin, whose altitude is taken as its ellipsoidal height: the geoid's separation moves
    lat/lon by less than 1e-8 deg within 1 km). alt = ``origin.alt + up``: the altitude above
    the origin's mean sea level (the curvature drop below the tangent plane, 0.08 m at 1 km, is
    not applied).
    """
    lat, lon, _ = pymap3d.enu2geodetic(np.asarray(east, dtype=float), np.asarray(north, dtype=float),
                                       np.asarray(up, dtype=float), origin.lat, origin.lon, origin.alt)
    return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float), origin.alt + np.asarray(up, dtype=float)


def attitude_ned_frd(roll: float, pitch: float, yaw: float, p: float, q: float, r: float
                     ) -> tuple[float, float, float, float, float, float]:
    """MAVLink ATTITUDE (FRD body in NED, ZYX, rad and rad/s) of the plant's attitude (FLU body
    in ENU, ZYX Euler angles rad, body rates rad/s): ``(roll, -pitch, pi/2 - yaw, p, -q, -r)``,
    yaw wrapped to [-pi, pi)."""
    yaw_ned = (math.pi / 2.0 - yaw + math.pi) % (2.0 * math.pi) - math.pi
    return roll, -pitch, yaw_ned, p, -q, -r


class PacketSink(Protocol):
    """Where the stream's packets go: a .tlog (:class:`uavform.comms.tlog.TlogWriter`) or a
    live UDP destination (:class:`uavform.orchestrator.cosim.live.MavlinkMirror`)."""

    def write(self, t: float, packet: bytes) -> None:
        """Take one packet sent at simulation time ``t`` (s)."""

    def close(self) -> None:
        """Flush and release (idempotent)."""


#: ``read(names)``: every UAV's plant outputs ``names`` at the current step, UAV -> array.
OutputReader = Callable[[Sequence[str]], Mapping[int, np.ndarray]]

# The payloads are packed here straight from their fields with the dialect's own layouts
# (struct), without pymavlink's message objects: the same bytes (the tests check them against
# pymavlink's pack on random and edge values).
_LPN = mavlink.MAVLink_local_position_ned_message
_GPI = mavlink.MAVLink_global_position_int_message
_ATT = mavlink.MAVLink_attitude_message
_GGO = mavlink.MAVLink_gps_global_origin_message
_HOME = mavlink.MAVLink_home_position_message
if (_LPN.ordered_fieldnames, _GPI.ordered_fieldnames, _ATT.ordered_fieldnames, _GGO.ordered_fieldnames,
        _HOME.ordered_fieldnames) != (
        ["time_boot_ms", "x", "y", "z", "vx", "vy", "vz"],
        ["time_boot_ms", "lat", "lon", "alt", "relative_alt", "vx", "vy", "vz", "hdg"],
        ["time_boot_ms", "roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"],
        ["latitude", "longitude", "altitude", "time_usec"],
        ["latitude", "longitude", "altitude", "x", "y", "z", "q", "approach_x", "approach_y", "approach_z",
         "time_usec"]):
    raise ImportError("pymavlink's LOCAL_POSITION_NED / GLOBAL_POSITION_INT / ATTITUDE / GPS_GLOBAL_ORIGIN / "
                      "HOME_POSITION wire order changed")
_LPN_PACK, _GPI_PACK, _ATT_PACK = _LPN.unpacker.pack, _GPI.unpacker.pack, _ATT.unpacker.pack
_STATE_CLASSES = (_LPN, _GPI, _ATT)
_ANNOUNCE_CLASSES = (mavlink.MAVLink_heartbeat_message, _GGO, _HOME)
_SURELY_SLOW = MAX_SPEED_M_S / 2.0  # m/s: no velocity component above it, the speed is below the limit


def _payload(cls: type[mavlink.MAVLink_message], body: bytes) -> Payload:
    """A payload of ``cls`` from its full packed body (MAVLink 2: trailing zeros removed)."""
    return Payload(cls.id, cls.msgname, cls.crc_extra, body.rstrip(b"\0") or body[:1])


class GroundStationStream:
    """The formation as seen by a ground station (module docstring), to every sink in order.

    ``uav_ids``: the UAV numbers (system ids, 1..254). ``state_rate_hz``: Hz of simulation
    time, in (0, 1000]. Call :meth:`publish` at every master step; :attr:`counts` holds the
    packets sent per (system id, message name). ValueError for bad arguments.
    """

    def __init__(self, uav_ids: Iterable[int], sinks: Sequence[PacketSink], *,
                 origin: GeoOrigin = DEFAULT_ORIGIN, state_rate_hz: float = STATE_RATE_HZ) -> None:
        if isinstance(state_rate_hz, bool) or not isinstance(state_rate_hz, int | float) \
                or not 0.0 < state_rate_hz <= 1000.0:
            raise ValueError(f"state_rate_hz must be in (0, 1000] Hz, got {state_rate_hz!r}")
        if not isinstance(origin, GeoOrigin):
            raise ValueError(f"origin must be a GeoOrigin, got {origin!r}")
        self.uavs = tuple(NodeId.uav(i).number for i in uav_ids)
        if len(set(self.uavs)) != len(self.uavs):
            raise ValueError(f"uav_ids must be distinct, got {self.uavs!r}")
        self.origin = origin
        self.state_rate_hz = float(state_rate_hz)
        self.sinks = tuple(sinks)
        self.counts: Counter[tuple[int, str]] = Counter()
        """Packets sent so far per (system id, message name)."""
        self._seq = dict.fromkeys(self.uavs, 0)  # next MAVLink seq per system
        self._next_announce = 0
        self._next_state = 0
        self._skipped: set[int] = set()
        self._heartbeats = {i: payload_of(heartbeat_message(NodeId.uav(i))) for i in self.uavs}
        lat, lon, alt = _deg_e7(origin.lat), _deg_e7(origin.lon), _mm(origin.alt)
        self._origin_fields = (lat, lon, alt)  # GPS_GLOBAL_ORIGIN's, then time_usec
        self._home_fields = (lat, lon, alt, 0.0, 0.0, 0.0, *_IDENTITY_Q, 0.0, 0.0, 0.0)  # then time_usec
        self._keys = {i: (tuple((i, cls.msgname) for cls in _ANNOUNCE_CLASSES),
                          tuple((i, cls.msgname) for cls in _STATE_CLASSES)) for i in self.uavs}

    def publish(self, t: float, read: OutputReader) -> int:
        """Send what is due at simulation time ``t`` (s); ``read`` gives the UAVs' plant outputs
        (:data:`GROUND_STATION_OUTPUTS`), called only when states are due. Returns packets sent."""
        announce = t * ANNOUNCE_RATE_HZ + _DUE_TOL >= self._next_announce
        if announce:
            self._next_announce = math.floor(t * ANNOUNCE_RATE_HZ + _DUE_TOL) + 1
            usec = round(t * 1e6)
            origin = _payload(_GGO, _GGO.unpacker.pack(*self._origin_fields, usec))
            home = _payload(_HOME, _HOME.unpacker.pack(*self._home_fields, usec))
        states: dict[int, tuple[Payload, Payload, Payload]] = {}
        if t * self.state_rate_hz + _DUE_TOL >= self._next_state:
            self._next_state = math.floor(t * self.state_rate_hz + _DUE_TOL) + 1
            states = self._state_payloads(t, read(GROUND_STATION_OUTPUTS))
        if not announce and not states:
            return 0
        packets: list[bytes] = []
        keys: list[tuple[int, str]] = []
        seqs = self._seq
        for i in self.uavs:
            announce_keys, state_keys = self._keys[i]
            payloads: tuple[Payload, ...] = (self._heartbeats[i], origin, home) if announce else ()
            if i in states:
                payloads += states[i]
                keys += announce_keys + state_keys if announce else state_keys
            elif announce:
                keys += announce_keys
            seq = seqs[i]
            for payload in payloads:
                packets.append(frame_packet(payload, seq, i, UAV_COMPONENT_ID, False))
                seq = (seq + 1) & 0xFF
            seqs[i] = seq
        self.counts.update(keys)
        for sink in self.sinks:
            write = sink.write
            for packet in packets:
                write(t, packet)
        return len(packets)

    def _state_payloads(self, t: float, outputs: Mapping[int, np.ndarray]) -> dict[int, tuple[Payload, Payload, Payload]]:
        """LOCAL_POSITION_NED, GLOBAL_POSITION_INT and ATTITUDE of every UAV whose state is
        plausible (``outputs``: :data:`GROUND_STATION_OUTPUTS`, SI, ENU, FLU)."""
        y = np.array([outputs[i] for i in self.uavs], dtype=float)  # (UAVs, outputs)
        rows = dict(zip(self.uavs, y.tolist())) if self._all_plausible(y) else self._plausible_rows(t, y)
        ms = time_boot_ms(t)
        alt0 = self.origin.alt
        out = {}
        for (i, row), (lat, lon) in zip(rows.items(), _lat_lon_e7(self.origin, rows.values())):
            x, yy, z, vx, vy, vz, roll, pitch, yaw, p, q, r = row[:12]
            n, e, d = enu_to_ned_xyz(x, yy, z)
            vn, ve, vd = enu_to_ned_xyz(vx, vy, vz)
            att = attitude_ned_frd(roll, pitch, yaw, p, q, r)
            hdg = round(math.degrees(att[2]) * 100.0) % 36000  # cdeg from north, clockwise
            gpi = _GPI_PACK(ms, lat, lon, _mm(alt0 + z), _mm(z), _cm_s(vn), _cm_s(ve), _cm_s(vd), hdg)
            out[i] = (_payload(_LPN, _LPN_PACK(ms, n, e, d, vn, ve, vd)), _payload(_GPI, gpi),
                      _payload(_ATT, _ATT_PACK(ms, *att)))
        return out

    @staticmethod
    def _all_plausible(y: np.ndarray) -> bool:
        """Every row of ``y`` surely plausible, in one pass: all finite, every position axis
        within MAX_POSITION_M and every velocity axis within MAX_SPEED_M_S / 2 (so the speed is
        below the limit). False does not mean implausible: :meth:`_plausible_rows` decides."""
        largest = np.abs(y).max(axis=0).tolist()  # per output, over the UAVs (nan if any is)
        return (math.isfinite(sum(largest)) and max(largest[0:3]) <= MAX_POSITION_M
                and max(largest[3:6]) <= _SURELY_SLOW)

    def _plausible_rows(self, t: float, y: np.ndarray) -> dict[int, list[float]]:
        """UAV -> its row of ``y`` (as floats) where finite, within MAX_POSITION_M per axis and
        MAX_SPEED_M_S (norm); the first implausible state of a UAV is logged (debug)."""
        rows = {}
        for i, row in zip(self.uavs, y):
            if (np.all(np.isfinite(row)) and float(np.max(np.abs(row[0:3]))) <= MAX_POSITION_M
                    and float(np.linalg.norm(row[3:6])) <= MAX_SPEED_M_S):
                rows[i] = row.tolist()
            elif i not in self._skipped:
                self._skipped.add(i)
                logger.debug("ground station: UAV %d's state at t = %.3f s is not plausible; not sent", i, t)
        return rows

    def close(self) -> None:
        """Close every sink (idempotent)."""
        for sink in self.sinks:
            sink.close()


def _deg_e7(deg: float) -> int:
    return round(float(deg) * 1e7)


def _mm(m: float) -> int:
    return round(float(m) * 1000.0)


def _cm_s(m_s: float) -> int:
    return min(max(round(m_s * 100.0), _INT16[0]), _INT16[1])
