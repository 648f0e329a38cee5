"""Real-time mode: pacing the lockstep loop to the wall clock and mirroring the flight to an
external MAVLink tool (``uavform run --realtime --mavlink-out HOST:PORT``).

The mirror sends the ground-station stream (:mod:`uavform.comms.ground_station`: every UAV's
HEARTBEAT, GPS_GLOBAL_ORIGIN, HOME_POSITION, LOCAL_POSITION_NED, GLOBAL_POSITION_INT and
ATTITUDE, unsigned, from system id = UAV number), byte for byte and in the order of the run's
``gcs.tlog``, one packet per UDP datagram, as the flight produces it (paced to the wall clock
with ``--realtime``). It is an output only and never feeds the controllers.
"""

from __future__ import annotations

import ipaddress
import logging
import re
import socket
import time

__all__ = ["MavlinkMirror", "WallClockPacer", "parse_host_port", "resolve_destination"]

log = logging.getLogger(__name__)


_PORT = re.compile(r"[0-9]{1,5}", re.ASCII)
_THIS_NETWORK = ipaddress.IPv4Network("0.0.0.0/8")
_BROADCAST = ipaddress.IPv4Address("255.255.255.255")
_HOST_LABEL = re.compile(r"(?!-)[A-Za-z0-9_-]{1,63}(?<!-)", re.ASCII)
_DOTTED = re.compile(r"[0-9.]+|0[xX][0-9A-Fa-f.xX]*", re.ASCII)


def resolve_destination(host: str, port: int, what: str = "--mavlink-out") -> tuple[str, int]:
    """The IPv4 UDP address ``(dotted quad, port)`` that ``host``, ``port`` name, resolved once.

    ``host`` is a dotted-quad IPv4 address (strict: no ``127.1`` or hexadecimal shorthand) or
    an ASCII host name (resolved with :func:`socket.getaddrinfo`, IPv4 UDP; names under
    ``.invalid`` are refused without a lookup, since RFC 6761 reserves them for names that never
    resolve). Refused: ports outside 1..65535; what does not resolve; and destinations that are
    not one host: the unspecified network 0.0.0.0/8, multicast 224.0.0.0/4 (a live mirror goes
    to one ground station, and multicast would need a TTL and an interface chosen for it) and
    the reserved 240.0.0.0/4 with the limited broadcast 255.255.255.255 (a subnet-directed
    broadcast cannot be told from a host address without the netmask; the kernel refuses to
    send to it without SO_BROADCAST, which the mirror never sets). ValueError with a one-line
    message starting with ``what`` otherwise.
    """

    shown = host if host.isascii() and host.isprintable() else repr(host)  # no raw escapes

    def fail(problem: str) -> ValueError:
        return ValueError(f"{what} {shown}:{port}: {problem}")

    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"{what} {shown}:{port!r}: the port must be in 1..65535")
    if ":" in host or host.startswith("["):
        raise fail("IPv6 is not supported: the mirror sends IPv4 UDP; give an IPv4 address or "
                   "a host name")
    name = host[:-1] if host.endswith(".") else host
    labels = name.split(".")
    if _DOTTED.fullmatch(name) is not None:
        try:
            address = str(ipaddress.IPv4Address(name))
        except ipaddress.AddressValueError:
            raise fail("not a valid IPv4 address (four numbers 0..255 separated by dots)") from None
    else:
        if len(name) > 253 or not all(_HOST_LABEL.fullmatch(label) for label in labels):
            raise fail("not a valid host name (ASCII letters, digits, '-' and '_' in dot-separated "
                       "labels of 1-63 characters; an internationalized name in its xn-- form)")
        if labels[-1].lower() == "invalid":
            raise fail("cannot be resolved (RFC 6761 reserves .invalid for names that never "
                       "resolve)")
        try:
            found = socket.getaddrinfo(name, port, socket.AF_INET, socket.SOCK_DGRAM,
                                       socket.IPPROTO_UDP)
        except (socket.gaierror, UnicodeError, OSError) as exc:
            raise fail(f"cannot be resolved to an IPv4 address ({exc})") from None
        if not found:
            raise fail("cannot be resolved to an IPv4 address")
        address = found[0][4][0]
    ip = ipaddress.IPv4Address(address)
    kind = ("an unspecified" if ip in _THIS_NETWORK else "a multicast" if ip.is_multicast
            else "the limited broadcast" if ip == _BROADCAST
            else "a reserved" if ip.is_reserved else "")
    if kind:
        resolved = "" if address == host else f" (it resolves to {address})"
        raise fail(f"{kind} address{resolved}; the mirror sends to one host (unicast)")
    if address != host:
        log.info("%s %s:%d resolved to %s:%d", what, host, port, address, port)
    return address, port


def parse_host_port(text: str) -> tuple[str, int]:
    """``"HOST:PORT"`` -> the resolved ``(IPv4 address, port)`` (:func:`resolve_destination`);
    ValueError with a one-line message naming ``--mavlink-out`` otherwise. The port is ASCII
    digits only (``'²'.isdigit()`` is True in Python, but it is no port)."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port:
        raise ValueError(f"--mavlink-out expects HOST:PORT (e.g. 127.0.0.1:14550), got {text!r}")
    if _PORT.fullmatch(port) is None or not 1 <= int(port) <= 65535:
        raise ValueError(f"--mavlink-out {text!r}: the port must be a number in 1..65535 "
                         f"(ASCII digits), got {port!r}")
    return resolve_destination(host, int(port))


class WallClockPacer:
    """Sleeps so that simulation time ``t`` is reached no earlier than ``t`` s of wall time."""

    def __init__(self) -> None:
        self.start = time.monotonic()

    def __call__(self, t: float) -> None:
        delay = self.start + t - time.monotonic()
        if delay > 0:
            time.sleep(delay)


class MavlinkMirror:
    """A live UDP destination ``(host, port)`` for the ground-station stream (a
    :class:`uavform.comms.ground_station.PacketSink`): each packet is one datagram.

    ``host`` is resolved once, here (:func:`resolve_destination`: IPv4, unicast), and the socket
    is connected to the resolved address: every packet goes there (no name lookup per packet),
    and the kernel drops datagrams from any other source instead of queueing them (the mirror
    never reads). For a loopback destination (127.0.0.0/8) the socket is bound to 127.0.0.1
    first, so it is never reachable from the network; otherwise the kernel binds it to the
    address of the route to the destination. ValueError (one line) for a bad destination or
    one the socket cannot be connected to (no route). A send that fails is counted and skipped:
    an absent ground station must not stop the flight. A refused send (ECONNREFUSED, the ICMP
    "port unreachable" of an earlier datagram: nobody listens there) counts in ``refused``,
    any other failure (a full queue, a route lost) in ``failed``.
    """

    def __init__(self, host: str, port: int) -> None:
        self.address = resolve_destination(host, port)
        self.packets = 0
        """Datagrams handed to the OS so far."""
        self.refused = 0
        """Sends refused because nobody listened at the destination (ECONNREFUSED)."""
        self.failed = 0
        """Sends that failed otherwise (full queue, lost route...)."""
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if ipaddress.IPv4Address(self.address[0]).is_loopback:
                self.sock.bind(("127.0.0.1", 0))
            self.sock.connect(self.address)
        except OSError as exc:
            self.sock.close()
            raise ValueError(f"--mavlink-out {host}:{port}: cannot send to "
                             f"{self.address[0]}:{self.address[1]} "
                             f"({exc.strerror or exc})") from None

    def write(self, t: float, packet: bytes) -> None:
        """Send one packet of simulation time ``t`` (s) now."""
        try:
            self.sock.send(packet)
            self.packets += 1
        except ConnectionRefusedError:  # ICMP port unreachable for an earlier datagram
            self.refused += 1
            log.debug("mavlink-out at t = %.3f s: nobody listens at %s:%d", t, *self.address)
        except OSError as exc:  # a full queue, a lost route: the flight goes on
            self.failed += 1
            log.debug("mavlink-out at t = %.3f s: %s", t, exc)

    def close(self) -> None:
        """Close the socket (idempotent); log how many sends failed, if any."""
        if self.sock.fileno() != -1 and (self.refused or self.failed):
            log.info("mavlink-out %s:%d: %d packets sent, %d refused (nobody listening), "
                     "%d failed", *self.address, self.packets, self.refused, self.failed)
        self.sock.close()
