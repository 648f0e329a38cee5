"""MAVLink telemetry log (.tlog) writer.

A .tlog is the raw packets, each prefixed by an 8-byte big-endian timestamp in microseconds
since the Unix epoch (the format MAVProxy, QGroundControl, Mission Planner and
``pymavlink.mavutil.mavlink_connection(path)`` read). Here the timestamp is the packet's
SIMULATION delivery time on a fixed epoch: simulation time 0 = 2015-01-01T00:00:00Z (the
MAVLink signing epoch, :data:`uavform.comms.signing.MAVLINK_EPOCH_UNIX_S`), so the same seed gives a
byte-identical file. As ``mavutil`` does when it writes logs, the two low bits of the
timestamp are cleared (``mavutil`` reads them as a link number).

One log per receiver (:func:`receiver_tlogs`, what :class:`uavform.comms.network.CommsNetwork`
writes with ``tlog_dir``): ``<label>.tlog`` holds what that node received. MAVLink sequence
numbers count per sender and link (:mod:`uavform.comms.node`), so in one receiver's log each
sender's seq runs 0, 1, 2, ... and a gap is a packet the link lost: ``mavloss.py`` then
reports the emulated loss. (One log of every link would interleave several seq streams of the
same sender, which tools read as ~99 % loss.)
"""

from __future__ import annotations

import logging
import math
import os
import struct
from collections.abc import Hashable, Mapping
from pathlib import Path
from types import TracebackType
from typing import TypeVar

from uavform.comms.signing import MAVLINK_EPOCH_UNIX_S

__all__ = ["TlogWriter", "receiver_tlogs", "tlog_timestamp_us"]

logger = logging.getLogger(__name__)

_STAMP = struct.Struct(">Q")
_K = TypeVar("_K", bound=Hashable)


def tlog_timestamp_us(t: float) -> int:
    """The .tlog timestamp (us since the Unix epoch, low 2 bits clear) of sim time ``t`` (s)."""
    return (MAVLINK_EPOCH_UNIX_S * 1_000_000 + round(t * 1e6)) & ~3


class TlogWriter:
    """Appends timestamped packets to a new .tlog file (truncated if it exists).

    A write error (a full disk) never reaches the caller: the log stops there, what was written
    is kept as ``<name>.tlog.partial`` (it may end within a packet; ``error`` says why) and
    later packets are dropped (counted in ``dropped``)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed by close()/__exit__
        self.packets = 0
        self.dropped = 0
        self.error: OSError | None = None
        self._t, self._stamp = math.nan, b""  # the last packet's time (s) and its stamp
        logger.debug("tlog %s opened", self.path)

    def write(self, t: float, packet: bytes) -> None:
        """Log one packet delivered at simulation time ``t`` (s)."""
        if self.error is not None:
            self.dropped += 1
            return
        if t != self._t:  # a deliver call writes many packets of one time: stamp it once
            self._t, self._stamp = t, _STAMP.pack(tlog_timestamp_us(t))
        try:
            self._file.write(self._stamp + packet)
        except OSError as exc:
            self.dropped += 1
            self._failed(exc)
            return
        self.packets += 1

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if not self._file.closed:
            try:
                self._file.close()
            except OSError as exc:  # the last buffer did not fit: the file is closed all the same
                self._failed(exc)
                return
            logger.debug("tlog %s closed: %d packets", self.path, self.packets)

    def _failed(self, exc: OSError) -> None:
        """Stop the log after the write error ``exc``: close it and keep it as ``.partial``."""
        self.error = exc
        try:
            self._file.close()
        except OSError:
            pass
        partial = self.path.with_name(f"{self.path.name}.partial")
        try:
            os.replace(self.path, partial)
            self.path = partial
        except OSError:
            pass
        logger.info("tlog %s: %s; stopped after %d packets", self.path, exc.strerror or exc, self.packets)

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def receiver_tlogs(directory: str | os.PathLike[str], labels: Mapping[_K, str]) -> dict[_K, TlogWriter]:
    """One new ``<directory>/<label>.tlog`` per key of ``labels`` (the directory is created if
    absent); on an error the logs already opened are closed. ValueError for a label that is
    not a plain file name or appears twice."""
    folder = Path(directory)
    names = list(labels.values())
    for label in names:
        if not label or label != Path(label).name or label in (".", "..") or names.count(label) > 1:
            raise ValueError(f"tlog labels must be distinct plain file names, got {label!r}")
    folder.mkdir(parents=True, exist_ok=True)
    writers: dict[_K, TlogWriter] = {}
    try:
        for key, label in labels.items():
            writers[key] = TlogWriter(folder / f"{label}.tlog")
    except BaseException:
        for w in writers.values():
            w.close()
        raise
    return writers
