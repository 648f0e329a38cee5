"""Real-time mode: pacing the lockstep loop to the wall clock and mirroring the flight to an
external MAVLink tool (``uavform run --realtime --mavlink-out HOST:PORT``).

The mirror sends, unsigned, every UAV's HEARTBEAT (1 Hz) and LOCAL_POSITION_NED (NED, at
``rate_hz``) from system id = UAV number, as a vehicle would to a ground station; it is an
output only and never feeds the controllers.
"""

from __future__ import annotations

import logging
import socket
import time
from collections.abc import Mapping, Sequence

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from comms.messages import NodeId, heartbeat_message, uav_state_message

__all__ = ["MavlinkMirror", "WallClockPacer", "parse_host_port"]

log = logging.getLogger(__name__)


def parse_host_port(text: str) -> tuple[str, int]:
    """``"HOST:PORT"`` -> (host, port); ValueError with a one-line message otherwise."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--mavlink-out expects HOST:PORT with a port in 1..65535, got {text!r}")
    return host, int(port)


class WallClockPacer:
    """Sleeps so that simulation time ``t`` is reached no earlier than ``t`` s of wall time."""

    def __init__(self) -> None:
        self.start = time.monotonic()

    def __call__(self, t: float) -> None:
        delay = self.start + t - time.monotonic()
        if delay > 0:
            time.sleep(delay)


class MavlinkMirror:
    """Mirror of the UAVs' states to ``(host, port)`` over UDP (MAVLink 2, unsigned)."""

    def __init__(self, host: str, port: int, uav_ids: Sequence[int], rate_hz: float = 20.0) -> None:
        self.address = (host, port)
        self.period = 1.0 / rate_hz
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.encoders = {i: mavlink.MAVLink(None, srcSystem=i, srcComponent=1) for i in uav_ids}
        for enc in self.encoders.values():
            enc.robust_parsing = True
        self._next_state = 0.0
        self._next_heartbeat = 0.0

    def publish(self, t: float, states: Mapping[int, tuple[np.ndarray, np.ndarray]]) -> None:
        """Send what is due at simulation time ``t`` (s); ``states``: UAV -> (position, velocity) ENU."""
        packets = []
        if t + 1e-9 >= self._next_heartbeat:
            self._next_heartbeat += 1.0
            packets += [(i, heartbeat_message(NodeId.uav(i))) for i in states]
        if t + 1e-9 >= self._next_state:
            self._next_state += self.period
            packets += [(i, uav_state_message(t, p, v)) for i, (p, v) in states.items()]
        for i, msg in packets:
            try:
                self.sock.sendto(msg.pack(self.encoders[i]), self.address)
            except OSError as exc:  # an absent listener must not stop the flight
                log.debug("mavlink-out: %s", exc)

    def close(self) -> None:
        self.sock.close()
