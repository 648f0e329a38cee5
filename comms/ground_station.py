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
the dialect's layouts, the states of all UAVs at once, and framed by
:func:`uavform.comms.messages.frame_packet`: byte-identical to pymavlink's ``pack`` of its message
objects (the tests check it), without building them.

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

import functools
import logging
import math
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, TypeVar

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
_INT16 = (-32768.0, 32767.0)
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


class _TangentPlane:
    """``pymap3d.enu2geodetic``'s lat/lon around one origin, operation for operation (WGS-84;
    ENU -> ECEF, then You (2000) as in ``pymap3d.ecef2geodetic``), with the origin's terms
    computed once: the same numpy operations on the same operands, so bit-identical (the tests
    compare with pymap3d), in 22 us against 95 us per call (6 UAVs, measured). Near the
    Earth's axis or a pole, where pymap3d takes special branches, pymap3d itself is called."""

    def __init__(self, origin: GeoOrigin) -> None:
        ell = pymap3d.Ellipsoid.from_name("wgs84")
        self.origin = origin
        a, b = ell.semimajor_axis, ell.semiminor_axis
        lat0, lon0 = np.radians(origin.lat), np.radians(origin.lon)
        e = np.sqrt(a**2 - b**2)
        x0, y0, z0 = pymap3d.geodetic2ecef(origin.lat, origin.lon, origin.alt)
        # Python floats of pymap3d's values (a scalar times an array costs 0.5 us so, 0.7 as numpy's).
        self.a, self.b, self.e, self.e_sq, self.two_e, self.a_over_b = (
            float(v) for v in (a, b, e, e**2, 2 * e, a / b))
        self.cos_lat0, self.sin_lat0 = float(np.cos(lat0)), float(np.sin(lat0))
        self.cos_lon0, self.sin_lon0 = float(np.cos(lon0)), float(np.sin(lon0))
        self.x0, self.y0, self.z0 = float(x0), float(y0), float(z0)

    def lat_lon(self, east: np.ndarray, north: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """WGS-84 (lat, lon) deg of ENU float arrays (m) around the origin."""
        t = self.cos_lat0 * up - self.sin_lat0 * north  # enu2uvw
        w = self.sin_lat0 * up + self.cos_lat0 * north
        x = self.x0 + (self.cos_lon0 * t - self.sin_lon0 * east)
        y = self.y0 + (self.sin_lon0 * t + self.cos_lon0 * east)
        z = self.z0 + w
        r = np.sqrt(x**2 + y**2 + z**2)  # ecef2geodetic, eqn. 4a
        r2_e2 = r**2 - self.e_sq
        u = np.sqrt(0.5 * r2_e2 + 0.5 * np.hypot(r2_e2, self.two_e * z))
        hxy = np.hypot(x, y)
        # pymap3d branches where u or hxy is 0 (isclose); hxy >= 1 m also keeps beta 1e-7 rad
        # or more from +-pi/2, far from its patch at the poles (pi/2 - 2.2e-16).
        if not np.minimum(hxy, u).min() >= 1.0:
            return self._pymap3d(east, north, up)
        hue = np.hypot(u, self.e)
        beta = np.arctan(hue / u * z / hxy)  # eqn. 4b
        a_hue = self.a * hue  # pymap3d: a * huE * 1 / cos(Beta); * 1 is exact
        cos_beta = np.cos(beta)
        beta = beta + ((self.b * u - a_hue + self.e_sq) * np.sin(beta)) / (a_hue / cos_beta - self.e_sq * cos_beta)
        lat = np.arctan(self.a_over_b * np.tan(beta))  # eqn. 4c
        return np.degrees(lat), np.degrees(np.arctan2(y, x))

    def _pymap3d(self, east: np.ndarray, north: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        o = self.origin
        lat, lon, _ = pymap3d.enu2geodetic(east, north, up, o.lat, o.lon, o.alt)
        return lat, lon


@functools.lru_cache(maxsize=16)
def _tangent_plane(origin: GeoOrigin) -> _TangentPlane:
    return _TangentPlane(origin)


def enu_to_geodetic(origin: GeoOrigin, east: ArrayLike, north: ArrayLike, up: ArrayLike
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """WGS-84 (lat deg, lon deg, alt m MSL) of ENU positions (m) around ``origin``.

    lat/lon: those of ``pymap3d.enu2geodetic``, bit for bit (ENU -> ECEF -> geodetic on WGS-84,
    the tangent plane at the origin, whose altitude is taken as its ellipsoidal height: the
    geoid's separation moves lat/lon by less than 1e-8 deg within 1 km). alt = ``origin.alt +
    up``: the altitude above the origin's mean sea level (the curvature drop below the tangent
    plane, 0.08 m at 1 km, is not applied).
    """
    up = np.asarray(up, dtype=float)
    lat, lon = _tangent_plane(origin).lat_lon(np.asarray(east, dtype=float), np.asarray(north, dtype=float), up)
    return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float), origin.alt + up


_A = TypeVar("_A", float, np.ndarray)


def attitude_ned_frd(roll: _A, pitch: _A, yaw: _A, p: _A, q: _A, r: _A) -> tuple[_A, _A, _A, _A, _A, _A]:
    """MAVLink ATTITUDE (FRD body in NED, ZYX, rad and rad/s) of the plant's attitude (FLU body
    in ENU, ZYX Euler angles rad, body rates rad/s): ``(roll, -pitch, pi/2 - yaw, p, -q, -r)``,
    yaw wrapped to [-pi, pi). Floats, or numpy arrays (element-wise, the same values)."""
    yaw_ned = (math.pi / 2.0 - yaw + math.pi) % (2.0 * math.pi) - math.pi
    return roll, -pitch, yaw_ned, p, -q, -r


class PacketSink(Protocol):
    """Where the stream's packets go: a .tlog (:class:`uavform.comms.tlog.TlogWriter`) or a
    live UDP destination (:class:`uavform.orchestrator.live.MavlinkMirror`)."""

    def write(self, t: float, packet: bytes) -> None:
        """Take one packet sent at simulation time ``t`` (s)."""

    def close(self) -> None:
        """Flush and release (idempotent)."""


#: ``read(names)``: every UAV's plant outputs ``names`` at the current step, UAV -> array.
OutputReader = Callable[[Sequence[str]], Mapping[int, np.ndarray]]

# The payloads are packed here straight from their fields, with the dialect's own layouts:
# the three announcements with its struct, the three states of all UAVs at once as one numpy
# record per UAV (the three payloads back to back, in wire order). Same bytes as pymavlink's
# message objects and payload_of (the tests check it on random and edge values), without them.
_LPN = mavlink.MAVLink_local_position_ned_message
_GPI = mavlink.MAVLink_global_position_int_message
_ATT = mavlink.MAVLink_attitude_message
_GGO = mavlink.MAVLink_gps_global_origin_message
_HOME = mavlink.MAVLink_home_position_message
if (_LPN.unpacker.format, _GPI.unpacker.format, _ATT.unpacker.format, _GGO.unpacker.format,
        _HOME.unpacker.format) != ("<Iffffff", "<IiiiihhhH", "<Iffffff", "<iiiQ", "<iiifff4ffffQ"):
    raise ImportError("pymavlink's LOCAL_POSITION_NED / GLOBAL_POSITION_INT / ATTITUDE / GPS_GLOBAL_ORIGIN / "
                      "HOME_POSITION layout changed")
_STATE_RECORD = np.dtype([
    ("lpn_ms", "<u4"), ("lpn", "<f4", (6,)),  # x, y, z, vx, vy, vz (NED)
    ("gpi_ms", "<u4"), ("gpi_pos", "<i4", (4,)), ("gpi_vel", "<i2", (3,)), ("gpi_hdg", "<u2"),
    ("att_ms", "<u4"), ("att", "<f4", (6,)),  # roll, pitch, yaw, rollspeed, pitchspeed, yawspeed
])
_STATE_SIZES = (_LPN.unpacker.size, _GPI.unpacker.size, _ATT.unpacker.size)
assert _STATE_RECORD.itemsize == sum(_STATE_SIZES)
_STATE_CLASSES = (_LPN, _GPI, _ATT)
_ANNOUNCE_CLASSES = (mavlink.MAVLink_heartbeat_message, _GGO, _HOME)
# One product of the plant outputs gives LOCAL_POSITION_NED's six (NED m, m/s) and ATTITUDE's
# six (yaw set after): columns and signs read off enu_to_ned_xyz and attitude_ned_frd, their homes.
_NED = enu_to_ned_xyz(1.0, 2.0, 3.0)
_NED_COLS = [round(abs(v)) - 1 for v in _NED]
_NED_SIGN = [math.copysign(1.0, v) for v in _NED]
_ATT_SIGN = [math.copysign(1.0, v) if v else 0.0 for v in attitude_ned_frd(1.0, 1.0, math.pi / 2.0, 1.0, 1.0, 1.0)]
_STATE_COLS = [*_NED_COLS, *(3 + c for c in _NED_COLS), 6, 7, 8, 9, 10, 11]
_STATE_SIGN = np.array([*_NED_SIGN, *_NED_SIGN, *_ATT_SIGN])
# GLOBAL_POSITION_INT before rounding: lat, lon (deg), alt, relative_alt (m), NED velocity (m/s),
# heading (deg), times these scales: degE7, mm, cm/s, cdeg.
_GPI_SCALE = np.array([1e7, 1e7, 1000.0, 1000.0, 100.0, 100.0, 100.0, 100.0])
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
        self._plane = _tangent_plane(origin)
        self._records: dict[int, np.ndarray] = {}  # the state record array per number of UAVs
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
        plausible, all UAVs at once (``outputs``: :data:`GROUND_STATION_OUTPUTS`, SI, ENU, FLU)."""
        y = np.array([outputs[i] for i in self.uavs], dtype=float)  # (UAVs, outputs)
        ids = self._plausible(t, y)
        if len(ids) < len(self.uavs):
            if not ids:
                return {}
            y = y[[i in ids for i in self.uavs]]
        n = len(ids)
        ms = time_boot_ms(t)
        w = y[:, _STATE_COLS] * _STATE_SIGN  # LOCAL_POSITION_NED's x..vz, ATTITUDE's roll..yawspeed
        yaw = attitude_ned_frd(0.0, 0.0, y[:, 8], 0.0, 0.0, 0.0)[2]
        w[:, 8] = yaw
        g = np.empty((n, 8))
        g[:, 0], g[:, 1] = self._plane.lat_lon(y[:, 0], y[:, 1], y[:, 2])
        g[:, 2] = self.origin.alt + y[:, 2]  # alt (MSL), as enu_to_geodetic
        g[:, 3] = y[:, 2]  # relative_alt
        g[:, 4:7] = w[:, 3:6]  # NED velocity
        g[:, 7] = np.degrees(yaw)  # heading from north, clockwise
        g *= _GPI_SCALE
        np.rint(g, out=g)  # round half to even, as round()
        rec = self._records.get(n)
        if rec is None:
            rec = self._records[n] = np.empty(n, dtype=_STATE_RECORD)
        rec["lpn_ms"] = rec["gpi_ms"] = rec["att_ms"] = ms
        rec["lpn"] = w[:, 0:6]
        rec["att"] = w[:, 6:12]
        rec["gpi_pos"] = g[:, 0:4]
        rec["gpi_vel"] = np.clip(g[:, 4:7], *_INT16)  # saturated
        rec["gpi_hdg"] = g[:, 7] % 36000.0
        data = rec.tobytes()
        n_lpn, n_gpi, n_att = _STATE_SIZES
        out = {}
        for k, i in enumerate(ids):
            start = k * _STATE_RECORD.itemsize
            gpi = start + n_lpn
            att = gpi + n_gpi
            out[i] = (_payload(_LPN, data[start:gpi]), _payload(_GPI, data[gpi:att]), _payload(_ATT, data[att:att + n_att]))
        return out

    def _plausible(self, t: float, y: np.ndarray) -> list[int]:
        """The UAVs whose state (rows of ``y``) is finite, within MAX_POSITION_M per axis and
        MAX_SPEED_M_S; the first implausible state of a UAV is logged (debug)."""
        largest = np.abs(y).max(axis=0).tolist()  # per output, over the UAVs (nan if any is)
        if (math.isfinite(sum(largest)) and max(largest[0:3]) <= MAX_POSITION_M
                and max(largest[3:6]) <= _SURELY_SLOW):
            return list(self.uavs)
        plausible = (np.isfinite(y).all(axis=1) & (np.abs(y[:, 0:3]).max(axis=1) <= MAX_POSITION_M)
                     & self._slow_enough(y[:, 3:6]))
        for i, good in zip(self.uavs, plausible.tolist()):
            if not good and i not in self._skipped:
                self._skipped.add(i)
                logger.debug("ground station: UAV %d's state at t = %.3f s is not plausible; not sent", i, t)
        return [i for i, good in zip(self.uavs, plausible.tolist()) if good]

    @staticmethod
    def _slow_enough(velocity: np.ndarray) -> np.ndarray:
        """Per row: speed (norm, m/s) <= MAX_SPEED_M_S, decided by ``np.linalg.norm`` of the row
        where the vectorised norm is within 1e-9 of the limit (the two may differ by an ulp)."""
        speed = np.sqrt((velocity * velocity).sum(axis=1))
        near = np.abs(speed - MAX_SPEED_M_S) <= 1e-9 * MAX_SPEED_M_S
        if near.any():
            for k in np.flatnonzero(near):
                speed[k] = np.linalg.norm(velocity[k])
        return speed <= MAX_SPEED_M_S

    def close(self) -> None:
        """Close every sink (idempotent)."""
        for sink in self.sinks:
            sink.close()


def _deg_e7(deg: float) -> int:
    return round(float(deg) * 1e7)


def _mm(m: float) -> int:
    return round(float(m) * 1000.0)
