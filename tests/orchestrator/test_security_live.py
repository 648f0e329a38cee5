"""Live attacks on a real ``uavform run``: a local process without the key cannot change the run.

Issue 9, item 1, for real: a ``uavform run`` subprocess flies; this test process finds its UDP
ports (/proc/<pid>/fd socket inodes matched with /proc/<pid>/net/udp, as ``ss -uapn`` does) and,
while the flight runs, sends to every one of them

* forged LOCAL_POSITION_NED packets "from UAV 2" with a far-future signing timestamp and
  time_boot_ms, signed with the key the seed used to give (public: seed 0 is in
  uavform/scenarios/paper.toml), framed and signed with the project's own encoder;
* datagrams copied from an earlier run's ``.tlog`` with the same seed (5 s of flight ahead of
  their time).

The attacked run's trajectories.csv must be byte-identical to an unattacked run of the same
seed flown at the same time, and every attack datagram must have been read (and refused) by the
attacked run. Traffic goes only to 127.0.0.1; every wait is bounded.
"""

from __future__ import annotations

import hashlib
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from uavform.comms.messages import frame_packet, payload_of
from uavform.comms.signing import MAVLINK_EPOCH_UNIX_S, sign_packet, signing_timestamp

# --no-figures: the figures are drawn after the flight, from its files (nothing here reads them);
# the flight, its sockets and every file compared below are the same with or without them.
# 6 s: past the preplayed packets' times (5.005 to 5.105 s), so that a run which kept them until
# their time would fly with them; each second more is 0.13 s of CPU per run.
ARGS = ("run", "--set", "run.duration=6", "--set", 'synthesis.gains="paper"', "--quiet", "--no-figures")
NODES = 8  # the paper's network: 6 UAVs, 2 leaders, one socket each


def seed_derived_key(seed: int) -> bytes:
    """What uavform.comms.signing.derive_key(seed) was: the key every run of that seed used to sign with."""
    return hashlib.sha256(b"uavform/comms/mavlink2-signing-key/v1\x00" + str(seed).encode("ascii")).digest()


def uavform(out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "uavform", *ARGS, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def loopback_udp_ports(pid: int) -> list[int]:
    """Ports of the UDP sockets process ``pid`` has bound to 127.0.0.1."""
    inodes = set()
    try:
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(int(target[8:-1]))
        table = Path(f"/proc/{pid}/net/udp").read_text().splitlines()[1:]
    except OSError:  # the process is gone
        return []
    ports = []
    for line in table:
        fields = line.split()
        address, port = fields[1].split(":")
        if int(fields[9]) in inodes and address == "0100007F":
            ports.append(int(port, 16))
    return sorted(ports)


def forged_far_future(key: bytes) -> list[bytes]:
    """LOCAL_POSITION_NED from UAV 2 (1 km away), sampled 1 h ahead, for each of UAV 2's links
    (link id = receiver system id: UAVs 1, 5, 6)."""
    msg = mavlink.MAVLink_local_position_ned_message(3_600_000, 1000.0, 1000.0, -1000.0, 9.0, 9.0, 0.0)
    frame = frame_packet(payload_of(msg), 77, 2, 1, signed=True)
    return [sign_packet(frame, key, link, signing_timestamp(3600.0)) for link in (1, 5, 6)]


def preplayed(tlog: Path, start: float, end: float) -> list[bytes]:
    """The state packets of an earlier run's .tlog with simulation times in [start, end) s."""
    log = mavutil.mavlink_connection(str(tlog))
    out = []
    while (m := log.recv_match(type=["LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED"])) is not None:
        if m._timestamp - MAVLINK_EPOCH_UNIX_S >= end:
            break  # a .tlog is written in simulation time order: the rest is later (0.75 s of parsing)
        if start <= m._timestamp - MAVLINK_EPOCH_UNIX_S:
            out.append(bytes(m.get_msgbuf()))
    log.close()
    return out


@pytest.mark.slow
def test_forged_and_preplayed_packets_from_a_local_process_do_not_change_a_live_run(short_run, tmp_path: Path) -> None:
    # The earlier run: the session's short run of the paper's scenario, seed 0 like the runs below.
    earlier = [p for tlog in sorted((short_run.path / "tlogs").glob("*.tlog")) for p in preplayed(tlog, 5.005, 5.105)]
    assert len(earlier) == 8 * 10  # 8 links, 10 samples each
    attack = forged_far_future(seed_derived_key(0)) + earlier
    reference, attacked = uavform(tmp_path / "reference"), uavform(tmp_path / "attacked")
    try:
        ports: list[int] = []
        deadline = time.monotonic() + 60.0
        while len(ports) < NODES and attacked.poll() is None and time.monotonic() < deadline:
            ports = loopback_udp_ports(attacked.pid)
            time.sleep(0.002)
        assert len(ports) == NODES, f"found the ports {ports} of the attacked run"
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rogue:
            for port in ports:
                for data in attack:
                    rogue.sendto(data, ("127.0.0.1", port))
        out_ref, err_ref = reference.communicate(timeout=120)
        out_att, err_att = attacked.communicate(timeout=120)
    finally:
        for proc in (reference, attacked):
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
    assert reference.returncode == attacked.returncode == 6, err_ref + err_att  # 6 s: not settled
    a, b = tmp_path / "reference" / "paper-seed0", tmp_path / "attacked" / "paper-seed0"
    # Every attack datagram reached the attacked run while it flew, and was refused.
    nodes = pd.read_csv(b / "nodes.csv")
    assert nodes["foreign_datagrams"].sum() == len(attack) * NODES
    assert (nodes["bad_packets"] + nodes["rejected_packets"]).sum() == len(attack) * NODES
    assert nodes["accepted"].sum() == pd.read_csv(a / "nodes.csv")["accepted"].sum()
    assert nodes["rejected_bad_signature"].sum() > 0
    # ... and changed nothing.
    assert (a / "trajectories.csv").read_bytes() == (b / "trajectories.csv").read_bytes()
    assert out_ref.replace("reference", "attacked") == out_att
