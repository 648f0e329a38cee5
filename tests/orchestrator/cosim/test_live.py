"""Bad ``--mavlink-out`` destinations (issue 9) for the live MAVLink mirror
(orchestrator/cosim/live.py): parsed, resolved once and checked at start.

No test sends anything anywhere but 127.0.0.1, and none needs the network: ``.invalid`` names
never resolve (RFC 6761) and are refused without a lookup, numeric addresses need none, and
``localhost`` comes from /etc/hosts.
"""

from __future__ import annotations

import signal
import socket
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from uavform.comms.messages import NodeId, heartbeat_message
from uavform.orchestrator.cosim.live import MavlinkMirror, parse_host_port

BAD = [
    ("localhost:\u00b2", ["port", "1..65535"]),          # '²'.isdigit() is True, int('²') fails
    ("localhost:\u0661\u0664", ["port", "1..65535"]),    # Arabic-Indic digits
    ("localhost:0", ["port", "1..65535"]),
    ("localhost:65536", ["port", "1..65535"]),
    ("localhost:+80", ["port", "1..65535"]),
    ("localhost:", ["HOST:PORT"]),
    (":14550", ["HOST:PORT"]),
    ("localhost", ["HOST:PORT"]),
    ("256.1.1.1:14550", ["256.1.1.1", "not a valid IPv4 address"]),
    ("127.1:14550", ["127.1", "not a valid IPv4 address"]),  # inet_aton shorthand
    ("255.255.255.255:14550", ["255.255.255.255", "broadcast"]),
    ("0.0.0.0:14550", ["0.0.0.0", "unspecified"]),
    ("224.0.0.1:14550", ["224.0.0.1", "multicast"]),
    ("239.255.255.250:1900", ["multicast"]),
    ("240.0.0.1:14550", ["reserved"]),
    ("no-such-host.invalid:14550", ["no-such-host.invalid", "cannot be resolved"]),
    ("[::1]:14550", ["IPv4"]),
    ("bad host:14550", ["bad host", "not a valid host name"]),
    ("h\u00f6st:14550", ["not a valid host name"]),
]


@pytest.mark.parametrize(("text", "fragments"), BAD, ids=[t for t, _ in BAD])
def test_bad_destinations_are_rejected(text: str, fragments: list[str]) -> None:
    with pytest.raises(ValueError) as info:
        parse_host_port(text)
    message = str(info.value)
    assert message.startswith("--mavlink-out ") and "\n" not in message, message
    for fragment in fragments:
        assert fragment in message, message


def test_good_destinations_resolve_once_to_ipv4() -> None:
    assert parse_host_port("127.0.0.1:14550") == ("127.0.0.1", 14550)
    assert parse_host_port("localhost:1") == ("127.0.0.1", 1)
    assert parse_host_port("192.168.1.20:65535") == ("192.168.1.20", 65535)


def test_the_mirror_sends_to_the_resolved_address() -> None:
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(2.0)
    port = listener.getsockname()[1]
    mirror = MavlinkMirror("localhost", port)
    packet = heartbeat_message(NodeId.uav(1)).pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1))
    try:
        assert mirror.address == ("127.0.0.1", port)  # resolved at construction, not per packet
        mirror.write(0.0, packet)
        data, sender = listener.recvfrom(512)
        assert data == packet and sender[0] == "127.0.0.1" and mirror.packets == 1
    finally:
        mirror.close()
        listener.close()


@pytest.mark.parametrize(("host", "port", "fragment"), [
    ("no-such-host.invalid", 14550, "cannot be resolved"),
    ("255.255.255.255", 14550, "broadcast"),
    ("127.0.0.1", 0, "1..65535"),
])
def test_the_mirror_checks_its_arguments(host: str, port: int, fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment):
        MavlinkMirror(host, port)


def test_cli_rejects_a_bad_destination_and_writes_nothing(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    from uavform.orchestrator.cli import main

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    out = tmp_path / "out"
    try:
        code = main(["run", "--quiet", "--out", str(out), "--mavlink-out", "256.1.1.1:14550",
                     "--set", "run.duration=0.5", "--set", "run.step=0.1",
                     "--set", 'synthesis.gains="paper"'])
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)
    stdout, stderr = capsys.readouterr()
    assert code == 2, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavform: error: --mavlink-out "), stderr
    assert "256.1.1.1" in lines[0] and stdout == ""
    assert list(tmp_path.iterdir()) == []
