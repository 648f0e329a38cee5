"""The ground-station stream (gcs.tlog, --mavlink-out): every UAV on a map (issue 10, section 3).

Positions are checked against an independent ENU -> ECEF -> geodetic conversion written out
here (WGS-84; ECEF to geodetic by Heikkinen's closed form, Heikkinen 1982, as given in
J. Zhu, "Conversion of Earth-centered Earth-fixed coordinates to geodetic coordinates",
IEEE Trans. Aerospace and Electronic Systems 30(3), 1994), so that pymap3d is never compared
with itself. The flight is the session's short run of the paper's scenario (20 s).
"""

from __future__ import annotations

import io
import json
import math
import socket
import struct
import subprocess
import sys
import sysconfig
import threading
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
import pymap3d
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from uavform.comms.ground_station import (
    DEFAULT_ORIGIN,
    GeoOrigin,
    GroundStationStream,
    attitude_ned_frd,
    enu_to_geodetic,
)
from uavform.comms.signing import MAVLINK_EPOCH_UNIX_S
from uavform.comms.tlog import TlogWriter
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import load_scenario

MAVLOGDUMP = Path(sysconfig.get_path("scripts")) / "mavlogdump.py"
UAVS = range(1, 7)
STATES = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE")
ANNOUNCEMENTS = ("HEARTBEAT", "GPS_GLOBAL_ORIGIN", "HOME_POSITION")

# WGS-84
A = 6378137.0
F = 1.0 / 298.257223563
B = A * (1.0 - F)
E2 = F * (2.0 - F)
EP2 = E2 / (1.0 - E2)


def enu_to_geodetic_reference(lat0: float, lon0: float, h0: float, e: float, n: float, u: float
                              ) -> tuple[float, float]:
    """(lat, lon) deg of ENU (m) around (lat0, lon0 deg, h0 m): ENU -> ECEF -> Heikkinen."""
    phi, lam = math.radians(lat0), math.radians(lon0)
    sp, cp, sl, cl = math.sin(phi), math.cos(phi), math.sin(lam), math.cos(lam)
    N = A / math.sqrt(1.0 - E2 * sp * sp)
    x = (N + h0) * cp * cl - sl * e - sp * cl * n + cp * cl * u
    y = (N + h0) * cp * sl + cl * e - sp * sl * n + cp * sl * u
    z = (N * (1.0 - E2) + h0) * sp + cp * n + sp * u
    p = math.hypot(x, y)
    FF = 54.0 * B * B * z * z
    G = p * p + (1.0 - E2) * z * z - E2 * (A * A - B * B)
    c = E2 * E2 * FF * p * p / G**3
    s = (1.0 + c + math.sqrt(c * c + 2.0 * c)) ** (1.0 / 3.0)
    k = s + 1.0 + 1.0 / s
    P = FF / (3.0 * k * k * G * G)
    Q = math.sqrt(1.0 + 2.0 * E2 * E2 * P)
    r0 = (-P * E2 * p / (1.0 + Q)
          + math.sqrt(A * A / 2.0 * (1.0 + 1.0 / Q) - P * (1.0 - E2) * z * z / (Q * (1.0 + Q)) - P * p * p / 2.0))
    V = math.sqrt((p - E2 * r0) ** 2 + (1.0 - E2) * z * z)
    z0 = B * B * z / (A * V)
    return math.degrees(math.atan((z + EP2 * z0) / p)), math.degrees(math.atan2(y, x))


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def rotation_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


# ------------------------------------------------------------------------ conversions
@pytest.mark.parametrize("origin", [DEFAULT_ORIGIN, GeoOrigin(-33.9, 151.2, 20.0), GeoOrigin(0.0, -179.99, 0.0),
                                    GeoOrigin(78.2, 15.6, 1000.0)])
def test_enu_to_geodetic_matches_the_closed_form(origin: GeoOrigin) -> None:
    rng = np.random.default_rng(1)
    enu = rng.uniform(-1000.0, 1000.0, size=(50, 3))
    lat, lon, alt = enu_to_geodetic(origin, enu[:, 0], enu[:, 1], enu[:, 2])
    for k, (e, n, u) in enumerate(enu):
        ref_lat, ref_lon = enu_to_geodetic_reference(origin.lat, origin.lon, origin.alt, e, n, u)
        assert abs(lat[k] - ref_lat) < 1e-9 and abs(wrap(math.radians(lon[k] - ref_lon))) < math.radians(1e-9)
        assert alt[k] == origin.alt + u  # MSL: the origin's altitude plus up
    # Sanity of the reference itself: 1 km north is about 1/111 deg of latitude.
    assert enu_to_geodetic_reference(45.0, 0.0, 0.0, 0.0, 1000.0, 0.0)[0] == pytest.approx(45.0 + 1000.0 / 111132.0, abs=1e-5)


def test_attitude_is_frd_in_ned() -> None:
    """The plant's FLU body in ENU (ZYX) against MAVLink's FRD body in NED (ZYX), through
    rotation matrices: R_ned_frd = T R_enu_flu F with T: ENU -> NED and F: FRD -> FLU."""
    T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    Fm = np.diag([1.0, -1.0, -1.0])
    rng = np.random.default_rng(2)
    for roll, pitch, yaw, p, q, r in rng.uniform(-1.0, 1.0, size=(40, 6)) * [1.2, 1.2, 4.0, 3.0, 3.0, 3.0]:
        R = T @ rotation_zyx(roll, pitch, yaw) @ Fm
        expected = (math.atan2(R[2, 1], R[2, 2]), -math.asin(R[2, 0]), math.atan2(R[1, 0], R[0, 0]))
        got = attitude_ned_frd(roll, pitch, yaw, p, q, r)
        assert all(abs(wrap(a - b)) < 1e-12 for a, b in zip(got[:3], expected))
        assert -math.pi <= got[2] < math.pi
        assert np.allclose(got[3:], Fm @ np.array([p, q, r]))  # body rates FLU -> FRD


@pytest.mark.parametrize(("kwargs", "fragment"), [
    ({"lat": 91.0}, "origin.lat must be a number in [-90, 90] deg, got 91.0"),
    ({"lon": -180.5}, "origin.lon must be a number in [-180, 180] deg, got -180.5"),
    ({"alt": float("nan")}, "origin.alt must be a number in [-11000, 100000] m, got nan"),
    ({"lat": True}, "origin.lat"),
    ({"lon": "8.5"}, "origin.lon"),
])
def test_bad_origins_are_refused(kwargs: dict, fragment: str) -> None:
    values = {"lat": 47.0, "lon": 8.0, "alt": 400.0, **kwargs}
    with pytest.raises(ValueError) as info:
        GeoOrigin(**values)
    assert fragment in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("rate", [0.0, -1.0, 1001.0, float("nan"), True])
def test_bad_state_rates_are_refused(rate: float) -> None:
    with pytest.raises(ValueError, match=r"state_rate_hz must be in \(0, 1000\] Hz"):
        GroundStationStream([1], [], state_rate_hz=rate)


def test_a_state_that_is_not_finite_is_not_sent(tmp_path: Path) -> None:
    stream = GroundStationStream([1, 2], [TlogWriter(tmp_path / "g.tlog")])
    good = np.array([1.0, 2.0, 3.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    stream.publish(0.0, lambda names: {1: good, 2: np.full(12, np.nan)})
    stream.close()
    assert stream.counts[(1, "GLOBAL_POSITION_INT")] == 1 and stream.counts[(2, "HEARTBEAT")] == 1
    assert not any(stream.counts[(2, m)] for m in STATES)


# ------------------------------------------------------------------------ packets
class Capture:
    """A packet sink that keeps what it is given."""

    def __init__(self) -> None:
        self.packets: list[tuple[float, bytes]] = []

    def write(self, t: float, packet: bytes) -> None:
        self.packets.append((t, packet))

    def close(self) -> None:
        pass


def pymavlink_frames(t: float, states: dict[int, np.ndarray], origin: GeoOrigin, announce: bool,
                     seqs: dict[int, int]) -> list[bytes]:
    """What the stream must send at ``t``: pymavlink's message objects from the documented
    formulas (Python's round, half to even; int16 saturation; heading in [0, 36000)), packed
    by pymavlink's own MAVLink.pack, per UAV in order (``seqs`` updated)."""
    lat_e7, lon_e7, alt_mm = round(origin.lat * 1e7), round(origin.lon * 1e7), round(origin.alt * 1e3)
    usec, ms = round(t * 1e6), round(t * 1e3)
    plausible = [i for i, y in states.items() if np.all(np.isfinite(y)) and np.max(np.abs(y[0:3])) <= 1e6
                 and np.linalg.norm(y[3:6]) <= 1e3]
    pos = np.array([states[i][0:3] for i in plausible]).reshape(-1, 3)
    lat, lon, _ = pymap3d.enu2geodetic(pos[:, 0], pos[:, 1], pos[:, 2], origin.lat, origin.lon, origin.alt)
    geo = {i: (float(a), float(b)) for i, a, b in zip(plausible, np.atleast_1d(lat), np.atleast_1d(lon))}

    def cm_s(v: float) -> int:
        return min(max(round(v * 100.0), -32768), 32767)

    frames = []
    for i, y in states.items():
        msgs = []
        if announce:
            msgs += [mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC,
                                                       mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
                                                       | mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
                                                       0, mavlink.MAV_STATE_ACTIVE, 3),
                     mavlink.MAVLink_gps_global_origin_message(lat_e7, lon_e7, alt_mm, usec),
                     mavlink.MAVLink_home_position_message(lat_e7, lon_e7, alt_mm, 0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0),
                                                           0.0, 0.0, 0.0, usec)]
        if i in geo:
            x, yy, z, vx, vy, vz, roll, pitch, yaw, p, q, r = (float(v) for v in y)
            yaw_ned = (math.pi / 2.0 - yaw + math.pi) % (2.0 * math.pi) - math.pi
            msgs += [mavlink.MAVLink_local_position_ned_message(ms, yy, x, -z, vy, vx, -vz),
                     mavlink.MAVLink_global_position_int_message(
                         ms, round(geo[i][0] * 1e7), round(geo[i][1] * 1e7), round((origin.alt + z) * 1e3),
                         round(z * 1e3), cm_s(vy), cm_s(vx), cm_s(-vz), round(math.degrees(yaw_ned) * 100.0) % 36000),
                     mavlink.MAVLink_attitude_message(ms, roll, -pitch, yaw_ned, p, -q, -r)]
        encoder = mavlink.MAVLink(None, srcSystem=i, srcComponent=1)
        for msg in msgs:
            encoder.seq = seqs[i]
            frames.append(msg.pack(encoder))
            seqs[i] = (seqs[i] + 1) % 256
    return frames


def edge_states(rng: np.random.Generator, n: int) -> dict[int, np.ndarray]:
    """Random plant outputs of UAVs 1..n, with the edges of packing drawn in: mm and cm/s
    halves (round half to even), int16 saturation, -0.0, heading at 0 / 360 and +-180 deg,
    float32 rounding, the plausibility limits (position 1e6 m, speed 1e3 m/s) and beyond."""
    states = {}
    for i in range(1, n + 1):
        y = np.concatenate([rng.uniform(-2000.0, 2000.0, 3), rng.uniform(-30.0, 30.0, 3),
                            rng.uniform(-1.0, 1.0, 2), rng.uniform(-7.0, 7.0, 1), rng.uniform(-5.0, 5.0, 3)])
        match int(rng.integers(14)):
            case 0:
                y[0:3] = rng.choice([0.0625, -0.0625, 0.1875, 2.5e-4 * 2, 1024.0625], 3)  # x.5 mm
            case 1:
                y[3:6] = rng.choice([0.125, -0.125, 0.375, -0.005 * 2, 0.625], 3)  # x.5 cm/s
            case 2:
                y[3:6] = rng.choice([400.0, -400.0, 327.67, -327.68, 327.675], 3)  # int16 saturation
            case 3:
                y[[0, 1, 2, 3, 4, 5, 6, 7, 9, 10, 11]] = 0.0  # -0.0 after negation
            case 4:
                y[8] = rng.choice([math.pi / 2.0, math.pi / 2.0 + 1e-12, math.pi / 2.0 - 1e-12, -math.pi / 2.0,
                                   math.pi / 2.0 + 2.0 * math.pi, 3.0 * math.pi / 2.0])  # hdg 0 / 360 / 180
            case 5:
                y[0:3] = rng.choice([1e6, -1e6, 999999.999]) * np.array([1.0, -1.0, 0.5])  # position limit
            case 6:
                y[3:6] = np.array([600.0, 800.0, 0.0]) * rng.choice([1.0, -1.0])  # speed exactly 1e3 m/s
            case 7:
                y[3:6] = [600.0, 800.0, rng.choice([1e-3, 1e-6])]  # speed beyond, and rounding to the limit
            case 8:
                y[int(rng.integers(12))] = rng.choice([np.nan, np.inf, -np.inf])
            case 9:
                y[0:3] = [1e6 + 1e-3, 0.0, 0.0]  # beyond the position limit
            case 10:
                y[:] = rng.uniform(-1e6, 1e6, 12) * [1, 1, 1, 5e-4, 5e-4, 5e-4, 1, 1, 1, 1, 1, 1]
            case 11:
                y[6:12] = rng.choice([1.0 + 2.0**-24, 1.0 + 2.0**-23 + 2.0**-25, 3.4e38, 1e-46], 6)  # float32 ties
        states[i] = y
    return states


@pytest.mark.parametrize("origin", [DEFAULT_ORIGIN, GeoOrigin(-33.86, 151.21, 10.0), GeoOrigin(0.0, -180.0, 0.0),
                                    GeoOrigin(90.0, 0.0, 0.0)])
def test_every_packet_is_pymavlinks_pack_of_the_documented_message(origin: GeoOrigin) -> None:
    """The six payloads, packed by hand, framed and sent per UAV in order, equal pymavlink's
    MAVLink_message.pack of the messages the module documents, on random and edge values."""
    rng = np.random.default_rng(7)
    sink = Capture()
    uavs = list(range(1, 10))
    stream = GroundStationStream(uavs, [sink], origin=origin)
    seqs = dict.fromkeys(uavs, 0)
    expected: list[bytes] = []
    sent = 0
    for k in range(1300):  # the master's 10 ms steps for 13 s: every seq wraps past 255
        t = k * 0.01
        if k % 10:  # no state due: nothing is read or sent
            assert stream.publish(t, lambda names: pytest.fail("read although no state is due")) == 0
            continue
        states = edge_states(rng, len(uavs))
        step = pymavlink_frames(t, states, origin, k % 100 == 0, seqs)
        assert stream.publish(t, lambda names, states=states: {i: y[:len(names)] for i, y in states.items()}) == len(step)
        expected += step
        sent += len(step)
    got = [p for _, p in sink.packets]
    assert len(got) == len(expected) == sent
    for k, (ours, theirs) in enumerate(zip(got, expected)):
        assert ours == theirs, (k, ours.hex(), theirs.hex())
    per_uav = Counter()
    for (i, _), n in stream.counts.items():
        per_uav[i] += n
    assert min(per_uav.values()) > 256 and sum(per_uav.values()) == sent
    skipped = sum(1 for i in uavs if stream.counts[(i, "ATTITUDE")] < 130)
    assert skipped == len(uavs)  # every UAV had implausible states drawn, and skipped them


def test_speed_and_position_limits_decide_what_is_sent() -> None:
    """A speed of exactly 1e3 m/s and a position of exactly 1e6 m are sent; just beyond is not."""
    sink = Capture()
    stream = GroundStationStream([1, 2, 3, 4], [sink])
    base = np.zeros(12)
    states = {1: base.copy(), 2: base.copy(), 3: base.copy(), 4: base.copy()}
    states[1][3:6], states[2][3:6] = [600.0, 800.0, 0.0], [600.0, 800.0, 1e-3]
    states[3][0], states[4][1] = -1e6, np.nextafter(1e6, 2e6)
    stream.publish(0.0, lambda names: states)
    assert [stream.counts[(i, "ATTITUDE")] for i in (1, 2, 3, 4)] == [1, 0, 1, 0]
    assert [stream.counts[(i, "HEARTBEAT")] for i in (1, 2, 3, 4)] == [1, 1, 1, 1]


# ------------------------------------------------------------------------ the flight's gcs.tlog
def read_gcs(path: Path) -> tuple[dict[tuple[int, str], list], int]:
    """Every message of a .tlog per (system id, type), and the packets missing from the seq
    numbers, counted per (system, component) as mavutil does (``mav_loss`` itself is not
    usable: mavutil's memory-mapped .tlog reader reads ahead when it opens a file)."""
    log = mavutil.mavlink_connection(str(path))
    found: dict[tuple[int, str], list] = defaultdict(list)
    last: dict[tuple[int, int], int] = {}
    lost = 0
    while (m := log.recv_match()) is not None:
        found[(m.get_srcSystem(), m.get_type())].append(m)
        assert m.get_srcComponent() == 1 and m.get_signed() is False
        source = (m.get_srcSystem(), m.get_srcComponent())
        if source in last:
            lost += (m.get_seq() - last[source] - 1) % 256
        last[source] = m.get_seq()
    log.close()
    return found, lost


@pytest.fixture(scope="module")
def flight(short_run) -> tuple[Path, dict[tuple[int, str], list], pd.DataFrame]:
    found, lost = read_gcs(short_run.path / "gcs.tlog")
    assert lost == 0  # one seq counter per system, no gap
    traj = pd.read_csv(short_run.path / "trajectories.csv")
    traj["ms"] = (traj["time"] * 1000.0).round().astype(int)
    return short_run.path, found, traj.set_index(["uav", "ms"])


@pytest.mark.slow
def test_every_uav_appears_with_every_message(flight) -> None:
    _, found, _ = flight
    counts = Counter({key: len(ms) for key, ms in found.items()})
    assert {s for s, _ in counts} == set(UAVS)  # UAVs 3-6 too, although nobody listens to them
    for i in UAVS:
        assert {m: counts[(i, m)] for m in ANNOUNCEMENTS + STATES} == {
            **dict.fromkeys(ANNOUNCEMENTS, 21),  # 1 Hz over 0..20 s
            **dict.fromkeys(STATES, 201),  # 10 Hz over 0..20 s
        }, i
        hb = found[(i, "HEARTBEAT")][0]
        assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC)
    assert sum(counts.values()) == 6 * (3 * 21 + 3 * 201)


@pytest.mark.slow
def test_origin_and_home_carry_the_origin(flight) -> None:
    _, found, _ = flight
    lat, lon, alt = round(DEFAULT_ORIGIN.lat * 1e7), round(DEFAULT_ORIGIN.lon * 1e7), round(DEFAULT_ORIGIN.alt * 1e3)
    assert (lat, lon, alt) == (473977420, 85455940, 488000)
    for i in UAVS:
        for k, (o, h) in enumerate(zip(found[(i, "GPS_GLOBAL_ORIGIN")], found[(i, "HOME_POSITION")])):
            assert (o.latitude, o.longitude, o.altitude, o.time_usec) == (lat, lon, alt, k * 1_000_000)
            assert (h.latitude, h.longitude, h.altitude) == (lat, lon, alt)
            assert (h.x, h.y, h.z, list(h.q)) == (0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0])
            assert o._timestamp - MAVLINK_EPOCH_UNIX_S == pytest.approx(k, abs=4e-6)


@pytest.mark.slow
def test_positions_and_attitude_match_the_trajectories(flight) -> None:
    _, found, traj = flight
    for i in UAVS:
        for lpn, gpi, att in zip(*(found[(i, m)] for m in STATES)):
            ms = gpi.time_boot_ms
            assert lpn.time_boot_ms == att.time_boot_ms == ms and ms % 100 == 0
            assert gpi._timestamp - MAVLINK_EPOCH_UNIX_S == pytest.approx(ms / 1000.0, abs=4e-6)
            row = traj.loc[(i, ms)]
            x, y, z = row["x"], row["y"], row["z"]
            ref_lat, ref_lon = enu_to_geodetic_reference(DEFAULT_ORIGIN.lat, DEFAULT_ORIGIN.lon, DEFAULT_ORIGIN.alt,
                                                         x, y, z)
            assert abs(gpi.lat * 1e-7 - ref_lat) <= 1e-7 and abs(gpi.lon * 1e-7 - ref_lon) <= 1e-7
            assert abs(gpi.alt - (DEFAULT_ORIGIN.alt + z) * 1e3) <= 1.0  # mm, MSL
            assert abs(gpi.relative_alt - z * 1e3) <= 1.0  # mm above home
            assert np.allclose([gpi.vx, gpi.vy, gpi.vz], 100.0 * np.array([row["vy"], row["vx"], -row["vz"]]), atol=0.51)
            heading = (90.0 - math.degrees(row["yaw"])) % 360.0
            assert abs((gpi.hdg / 100.0 - heading + 180.0) % 360.0 - 180.0) <= 0.006 and 0 <= gpi.hdg < 36000
            assert np.allclose([lpn.x, lpn.y, lpn.z], [y, x, -z], rtol=1e-6, atol=1e-6)  # NED, float32
            assert np.allclose([lpn.vx, lpn.vy, lpn.vz], [row["vy"], row["vx"], -row["vz"]], rtol=1e-6, atol=1e-6)
            expected = (row["roll"], -row["pitch"], math.pi / 2.0 - row["yaw"])
            assert all(abs(wrap(a - b)) <= 1e-6 for a, b in zip((att.roll, att.pitch, att.yaw), expected))
    moved = [found[(i, "GLOBAL_POSITION_INT")] for i in UAVS]
    assert all(abs(ms[-1].lat - ms[0].lat) + abs(ms[-1].lon - ms[0].lon) > 100 for ms in moved)  # > ~1 m


#: mavlogdump.py run as its own ``__main__`` once per argument list, in one child interpreter
#: (pymavlink and its dialect imported once, not once per UAV: 0.35 s of CPU each): prints
#: {argument list: stdout} as JSON. A SystemExit or an error of the script ends the child nonzero.
EACH_DUMP = """
import contextlib, io, json, runpy, sys
script, runs, out = sys.argv[1], json.loads(sys.argv[2]), {}
for argv in runs:
    sys.argv, buffer = [script, *argv], io.StringIO()
    with contextlib.redirect_stdout(buffer):
        runpy.run_path(script, run_name="__main__")
    out[" ".join(argv)] = buffer.getvalue()
print(json.dumps(out))
"""


@pytest.mark.slow
def test_mavlogdump_csv_gives_the_same_positions(flight) -> None:
    """pymavlink's mavlogdump.py --format csv, one UAV per --source-system (each a run of the
    script of its own, in one child interpreter)."""
    path, _, traj = flight
    runs = {i: ["--format", "csv", "--types", "GLOBAL_POSITION_INT", "--source-system", str(i), str(path / "gcs.tlog")]
            for i in UAVS}
    proc = subprocess.run([sys.executable, "-c", EACH_DUMP, str(MAVLOGDUMP), json.dumps(list(runs.values()))],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    dumps = json.loads(proc.stdout)
    for i, argv in runs.items():
        dump = pd.read_csv(io.StringIO(dumps[" ".join(argv)]))
        assert len(dump) == 201
        for _, d in dump.iterrows():
            ms = int(d["GLOBAL_POSITION_INT.time_boot_ms"])
            assert d["timestamp"] - MAVLINK_EPOCH_UNIX_S == pytest.approx(ms / 1000.0, abs=4e-6)
            row = traj.loc[(i, ms)]
            ref_lat, ref_lon = enu_to_geodetic_reference(DEFAULT_ORIGIN.lat, DEFAULT_ORIGIN.lon, DEFAULT_ORIGIN.alt,
                                                         row["x"], row["y"], row["z"])
            assert abs(d["GLOBAL_POSITION_INT.lat"] * 1e-7 - ref_lat) <= 1e-7
            assert abs(d["GLOBAL_POSITION_INT.lon"] * 1e-7 - ref_lon) <= 1e-7
            assert abs(d["GLOBAL_POSITION_INT.alt"] - (DEFAULT_ORIGIN.alt + row["z"]) * 1e3) <= 1.0


# ------------------------------------------------------------------------ --mavlink-out
def tlog_packets(data: bytes) -> list[bytes]:
    """The packets of a .tlog of unsigned MAVLink 2 packets, in order."""
    out, i = [], 0
    while i < len(data):
        assert data[i + 8] == 0xFD and data[i + 10] == 0  # MAVLink 2, unsigned
        length = 10 + data[i + 9] + 2
        out.append(data[i + 8:i + 8 + length])
        i += 8 + length
    return out


@pytest.mark.slow
def test_the_live_mirror_sends_exactly_the_gcs_tlog(tmp_path: Path) -> None:
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(0.2)
    received: list[bytes] = []
    done = threading.Event()

    def listen() -> None:
        while True:
            try:
                received.append(listener.recv(1024))
            except TimeoutError:
                if done.is_set():
                    return

    thread = threading.Thread(target=listen, daemon=True)
    thread.start()
    try:
        scenario = load_scenario(None, {"run.duration": "2"})
        outcome = run_scenario(scenario, tmp_path, mavlink_out=listener.getsockname(), figures=False)
    finally:
        done.set()
        thread.join(timeout=10)
        listener.close()
    data = (outcome.path / "gcs.tlog").read_bytes()
    packets = tlog_packets(data)
    assert len(packets) == 6 * (3 * 3 + 3 * 21)  # at 0, 1, 2 s and at 0.0 .. 2.0 s every 0.1 s
    assert received == packets  # the same bytes, in the same order
    assert struct.unpack_from(">Q", data)[0] == MAVLINK_EPOCH_UNIX_S * 1_000_000  # simulation time 0


@pytest.mark.slow
def test_the_scenario_origin_places_the_formation(tmp_path: Path) -> None:
    """`origin = {lat, lon, alt}` in the scenario (here by --set: Sydney, southern and eastern
    hemisphere) is what GPS_GLOBAL_ORIGIN, HOME_POSITION and GLOBAL_POSITION_INT use."""
    from uavform.orchestrator.runs.run import run_scenario
    from uavform.orchestrator.scenario import load_scenario

    scenario = load_scenario(None, {"run.duration": "0.5", "origin.lat": "-33.8568", "origin.lon": "151.2153",
                                    "origin.alt": "5.0"})
    assert scenario.origin == GeoOrigin(-33.8568, 151.2153, 5.0)
    run = run_scenario(scenario, tmp_path, figures=False)
    found, lost = read_gcs(run.path / "gcs.tlog")
    traj = pd.read_csv(run.path / "trajectories.csv")
    assert lost == 0
    for i in UAVS:
        o = found[(i, "GPS_GLOBAL_ORIGIN")][0]
        assert (o.latitude, o.longitude, o.altitude) == (-338568000, 1512153000, 5000)
        gpi = found[(i, "GLOBAL_POSITION_INT")][-1]
        row = traj[(traj["uav"] == i) & ((traj["time"] * 1000).round() == gpi.time_boot_ms)].iloc[0]
        ref_lat, ref_lon = enu_to_geodetic_reference(-33.8568, 151.2153, 5.0, row["x"], row["y"], row["z"])
        assert abs(gpi.lat * 1e-7 - ref_lat) <= 1e-7 and abs(gpi.lon * 1e-7 - ref_lon) <= 1e-7
        assert abs(gpi.alt - (5.0 + row["z"]) * 1e3) <= 1.0
