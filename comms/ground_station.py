"""The ground-station stream: every UAV as a vehicle that a ground station puts on a map.

What a vehicle's autopilot would send to a ground station, one stream for the whole formation,
written to ``gcs.tlog`` and sent live on ``--mavlink-out`` (the same bytes, in the same order).
It is an output only: nothing here feeds the controllers, and it is independent of the
formation's links (UAVs that nobody listens to appear too).

Identity: UAV ``i`` is MAVLink system ``i``, component ``MAV_COMP_ID_AUTOPILOT1`` (1), its
HEARTBEAT that of :func:`uavform.comms.messages.heartbeat_message` (``MAV_TYPE_QUADROTOR``,
``MAV_AUTOPILOT_GENERIC``): QGroundControl creates a vehicle for a HEARTBEAT of component 1
from a non-zero system id whose type is a vehicle. MAVLink 2, **unsigned**, one seq counter
per system (so ``mavloss.py`` on ``gcs.tlog`` reports 0 %), pymavlink's messages framed by
:func:`uavform.comms.messages.frame_packet` (byte-identical to pymavlink's ``pack``).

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
    frame_packet,
    heartbeat_message,
    payload_of,
    time_boot_ms,
    uav_state_message,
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
    live UDP destination (:class:`uavform.orchestrator.live.MavlinkMirror`)."""

    def write(self, t: float, packet: bytes) -> None:
        """Take one packet sent at simulation time ``t`` (s)."""

    def close(self) -> None:
        """Flush and release (idempotent)."""


#: ``read(names)``: every UAV's plant outputs ``names`` at the current step, UAV -> array.
OutputReader = Callable[[Sequence[str]], Mapping[int, np.ndarray]]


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
        self._origin_int = (_deg_e7(origin.lat), _deg_e7(origin.lon), _mm(origin.alt))
        self._skipped: set[int] = set()

    def publish(self, t: float, read: OutputReader) -> int:
        """Send what is due at simulation time ``t`` (s); ``read`` gives the UAVs' plant outputs
        (:data:`GROUND_STATION_OUTPUTS`), called only when states are due. Returns packets sent."""
        announce = t * ANNOUNCE_RATE_HZ + _DUE_TOL >= self._next_announce
        if announce:
            self._next_announce = math.floor(t * ANNOUNCE_RATE_HZ + _DUE_TOL) + 1
        states: dict[int, list[mavlink.MAVLink_message]] = {}
        if t * self.state_rate_hz + _DUE_TOL >= self._next_state:
            self._next_state = math.floor(t * self.state_rate_hz + _DUE_TOL) + 1
            states = self._state_messages(t, read(GROUND_STATION_OUTPUTS))
        sent = 0
        for i in self.uavs:
            messages = self._announcements(t, i) if announce else []
            messages += states.get(i, [])
            for msg in messages:
                self._send(t, i, msg)
            sent += len(messages)
        return sent

    def _announcements(self, t: float, i: int) -> list[mavlink.MAVLink_message]:
        lat, lon, alt = self._origin_int
        usec = round(t * 1e6)
        return [
            heartbeat_message(NodeId.uav(i)),
            mavlink.MAVLink_gps_global_origin_message(lat, lon, alt, usec),
            mavlink.MAVLink_home_position_message(lat, lon, alt, 0.0, 0.0, 0.0, _IDENTITY_Q, 0.0, 0.0, 0.0, usec),
        ]

    def _state_messages(self, t: float, outputs: Mapping[int, np.ndarray]) -> dict[int, list[mavlink.MAVLink_message]]:
        ok: list[int] = []
        for i in self.uavs:
            y = np.asarray(outputs[i], dtype=float)
            if (np.all(np.isfinite(y)) and float(np.max(np.abs(y[0:3]))) <= MAX_POSITION_M
                    and float(np.linalg.norm(y[3:6])) <= MAX_SPEED_M_S):
                ok.append(i)
            elif i not in self._skipped:
                self._skipped.add(i)
                logger.debug("ground station: UAV %d's state at t = %.3f s is not plausible; not sent", i, t)
        if not ok:
            return {}
        pos = np.array([np.asarray(outputs[i], dtype=float)[0:3] for i in ok])
        lat, lon, alt = enu_to_geodetic(self.origin, pos[:, 0], pos[:, 1], pos[:, 2])
        ms = time_boot_ms(t)
        out: dict[int, list[mavlink.MAVLink_message]] = {}
        for k, i in enumerate(ok):
            x, y, z, vx, vy, vz, roll, pitch, yaw, p, q, r = (float(v) for v in outputs[i][:12])
            v_north, v_east, v_down = enu_to_ned_xyz(vx, vy, vz)
            att = attitude_ned_frd(roll, pitch, yaw, p, q, r)
            heading = round(math.degrees(att[2]) * 100.0) % 36000
            out[i] = [
                uav_state_message(t, (x, y, z), (vx, vy, vz)),
                mavlink.MAVLink_global_position_int_message(
                    ms, _deg_e7(lat[k]), _deg_e7(lon[k]), _mm(alt[k]), _mm(z),
                    _cm_s(v_north), _cm_s(v_east), _cm_s(v_down), heading),
                mavlink.MAVLink_attitude_message(ms, *att),
            ]
        return out

    def _send(self, t: float, i: int, msg: mavlink.MAVLink_message) -> None:
        # Framed by frame_packet (the network's framing, pinned to pymavlink's MAVLink_message.pack
        # byte for byte by the tests): 2.5 us per packet against 14 us for pack() with an encoder.
        payload = payload_of(msg)
        seq = self._seq[i]
        packet = frame_packet(payload, seq, i, UAV_COMPONENT_ID, False)
        self._seq[i] = (seq + 1) & 0xFF
        self.counts[(i, payload.name)] += 1
        for sink in self.sinks:
            sink.write(t, packet)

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
