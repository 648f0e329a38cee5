"""The ``--mavlink-out`` mirror's socket (orchestrator/cosim/live.py, issue 21 item 9), with
real UDP sockets on the loopback: bound to 127.0.0.1 for a loopback destination, connected to
the destination so that the kernel drops datagrams from anyone else, and a destination where
nobody listens (ICMP port unreachable -> ECONNREFUSED on a later send) counted, not raised.
"""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from uavform.orchestrator.cosim.live import MavlinkMirror

PACKET = b"\xfd\x09\x00\x00\x00\x01\x01\x00\x00\x00" + bytes(11)  # any bytes: nothing parses them


@pytest.fixture
def listener() -> Iterator[socket.socket]:
    """A ground station: a UDP socket bound to 127.0.0.1 on a free port."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    yield sock
    sock.close()


def _queued(sock: socket.socket) -> bytes | None:
    """A datagram waiting in ``sock``'s receive queue, or None (non-blocking)."""
    sock.setblocking(False)
    try:
        return sock.recv(2048)
    except BlockingIOError:
        return None


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost"])
def test_a_loopback_mirror_is_bound_to_the_loopback_and_connected(
        listener: socket.socket, host: str) -> None:
    port = listener.getsockname()[1]
    mirror = MavlinkMirror(host, port)
    try:
        address, own_port = mirror.sock.getsockname()
        assert address == "127.0.0.1" and own_port != 0  # before: ('0.0.0.0', 0), then 0.0.0.0
        assert mirror.sock.getpeername() == ("127.0.0.1", port)
        mirror.write(0.0, PACKET)
        data, sender = listener.recvfrom(2048)
        assert data == PACKET and sender == ("127.0.0.1", own_port) and mirror.packets == 1
        assert mirror.sock.getsockname()[0] == "127.0.0.1"  # the first send did not rebind it
    finally:
        mirror.close()


def test_datagrams_from_another_source_are_not_queued(listener: socket.socket) -> None:
    port = listener.getsockname()[1]
    mirror = MavlinkMirror("127.0.0.1", port)
    intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        mirror.write(0.0, PACKET)  # the old socket was bound (0.0.0.0, random port) by its first send
        listener.recvfrom(2048)
        own = ("127.0.0.1", mirror.sock.getsockname()[1])
        for _ in range(3):
            intruder.sendto(b"injected", own)
        listener.sendto(b"from the ground station", own)  # the connected peer still gets through
        mirror.sock.settimeout(2.0)
        assert mirror.sock.recv(2048) == b"from the ground station"
        assert _queued(mirror.sock) is None  # the intruder's three datagrams were dropped
    finally:
        intruder.close()
        mirror.close()


def test_nobody_listening_is_counted_not_raised() -> None:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # a free port: the kernel answers each datagram with ICMP port unreachable
    mirror = MavlinkMirror("127.0.0.1", port)
    try:
        for k in range(10):
            mirror.write(0.01 * k, PACKET)  # ECONNREFUSED on every other send, caught
        assert mirror.refused >= 1 and mirror.failed == 0
        assert mirror.packets + mirror.refused == 10
    finally:
        mirror.close()
        mirror.close()  # idempotent
