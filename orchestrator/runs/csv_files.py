"""The CSV files of a run: one float format, the one rule for text cells (:func:`safe_cells`:
no cell read as a spreadsheet formula), streamed writers (written to a temporary name, renamed
when complete; kept as ``<name>.partial`` when the disk fills), the trajectory reader and the
latency table (columns: docs/results.md).
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavform.orchestrator.cosim.columns import LOG_COLUMNS

log = logging.getLogger(__name__)

#: How floats are written in every CSV (enough digits to round-trip the log's precision).
FLOAT_FORMAT = "%.10g"

#: The first characters that make a spreadsheet read a text cell as a formula (OWASP, "CSV
#: injection"): such a cell is written with a single quote before it (:func:`safe_cell`).
FORMULA_PREFIXES = ("=", "+", "-", "@", "\t", "\r")

#: Text that is a number as written ("-1.5", "+2e-3", "-inf"): not a formula, never changed.
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?|inf|nan)", re.IGNORECASE)


def safe_cell(value: Any) -> Any:
    """``value`` as a CSV cell no spreadsheet runs: a text starting with one of
    :data:`FORMULA_PREFIXES` gets a ``'`` before it unless it is a number as written; numbers
    and every other value are returned as they are."""
    if isinstance(value, str) and value.startswith(FORMULA_PREFIXES) and not _NUMBER.fullmatch(value):
        return "'" + value
    return value


def _safe_labels(labels: pd.Index) -> pd.Index:
    if isinstance(labels, pd.MultiIndex) or not any(isinstance(v, str) and v.startswith(FORMULA_PREFIXES)
                                                    and safe_cell(v) != v for v in labels):
        return labels
    return pd.Index([safe_cell(v) for v in labels], name=labels.name)


def safe_cells(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with every text cell (and text header or index label) through
    :func:`safe_cell`: the one rule of every CSV ``uavform`` writes. Numeric columns are not
    touched, so a frame without such text is returned unchanged (the same object)."""
    changed: dict[Any, pd.Series] = {}
    for column in frame.columns:
        values = frame[column]
        if pd.api.types.is_object_dtype(values.dtype) or pd.api.types.is_string_dtype(values.dtype):
            safe = values.map(safe_cell)
            if not safe.equals(values):
                changed[column] = safe.astype(object)
    columns, index = _safe_labels(frame.columns), _safe_labels(frame.index)
    if not changed and columns is frame.columns and index is frame.index:
        return frame
    out = frame.copy()
    for column, safe in changed.items():
        out[column] = safe
    out.columns, out.index = columns, index
    return out


def csv_text(frame: pd.DataFrame, *, index: bool = False) -> str:
    """``frame`` as the text of a ``uavform`` CSV: :func:`safe_cells`, :data:`FLOAT_FORMAT`
    floats, ``\\n`` line ends."""
    return safe_cells(frame).to_csv(index=index, float_format=FLOAT_FORMAT, lineterminator="\n")


class CsvStreamWriter:
    """Streams rows into a CSV file as they come, so that they never all live in memory. The
    text is what ``DataFrame.to_csv(float_format=FLOAT_FORMAT)`` writes for the same rows
    (``int_columns`` as integers, NaN as an empty field). Written to a temporary name;
    :meth:`close` renames it into place."""

    def __init__(self, path: Path, columns: Sequence[str], int_columns: Sequence[str] = ()) -> None:
        self.path = Path(path)
        self._tmp = self.path.with_name(f".{self.path.name}.tmp")
        self._ints = frozenset(columns.index(c) for c in int_columns)
        # One %-format per row ("%d" is str(int(v)) for the integer columns) instead of one per
        # cell: the same text, a third of the time. A row with NaN (which "%.10g" writes as
        # "nan", the only way the text can hold "nan") is written cell by cell.
        self._row_format = ",".join("%d" if c in self._ints else FLOAT_FORMAT for c in range(len(columns))) + "\n"
        self._file = self._tmp.open("w", encoding="ascii", newline="\n")
        self._file.write(",".join(columns) + "\n")

    def __call__(self, rows: Iterable[Sequence[float]] | np.ndarray) -> None:
        """Append rows (a sequence of rows, or a 2-D array of them)."""
        fmt = self._row_format
        if isinstance(rows, np.ndarray):  # a block (rows, columns): one format for all of it
            text = (fmt * len(rows)) % tuple(rows.ravel().tolist())
        else:
            rows = rows if isinstance(rows, list) else list(rows)
            text = "".join([fmt % tuple(row) for row in rows])
        if "nan" in text:
            ints = self._ints
            text = "".join(",".join(str(int(v)) if c in ints else ("" if v != v else FLOAT_FORMAT % v)
                                    for c, v in enumerate(row)) + "\n" for row in rows)
        self._file.write(text)

    def close(self) -> Path:
        """Flush and rename the file into place; returns its path."""
        if not self._file.closed:
            self._file.close()
            os.replace(self._tmp, self.path)
        return self.path

    @property
    def partial_path(self) -> Path:
        """Where :meth:`keep_partial` keeps what was written: ``<name>.partial``."""
        return self.path.with_name(f"{self.path.name}.partial")

    def keep_partial(self) -> Path | None:
        """After a write error (a full disk): close the file, losing what could not be flushed,
        and keep what was written as :attr:`partial_path` (it may end within a row); returns
        that path, or None if nothing could be kept. Never raises an OSError."""
        try:
            self._file.close()
        except OSError:
            pass  # the buffer that did not fit: the file is closed all the same
        try:
            os.replace(self._tmp, self.partial_path)
        except OSError as exc:
            log.info("%s: cannot keep what was written: %s", self._tmp, exc.strerror or exc)
            return None
        return self.partial_path

    def discard(self) -> None:
        """Close and remove the temporary file."""
        if not self._file.closed:
            self._file.close()
        self._tmp.unlink(missing_ok=True)


class TrajectoryWriter(CsvStreamWriter):
    """``trajectories.csv`` streamed from the master's log rows (:data:`LOG_COLUMNS`)."""

    def __init__(self, path: Path) -> None:
        super().__init__(path, LOG_COLUMNS, ("uav", "disturbed"))


def read_trajectories(path: Path, steps_per_chunk: int = 2000) -> tuple[float, Iterator[pd.DataFrame]]:
    """``(t_end, chunks)`` of a ``trajectories.csv``: the last logged time (s) and an iterator
    over frames of whole logged steps (``steps_per_chunk`` of them), in time order, so that a
    long run's rows are never all in memory."""
    t_end = -np.inf
    n_uavs = 0
    for part in pd.read_csv(path, usecols=["time", "uav"], chunksize=200_000):
        t_end = max(t_end, float(part["time"].max()))
        n_uavs = max(n_uavs, int(part["uav"].max()))

    def chunks() -> Iterator[pd.DataFrame]:
        for part in pd.read_csv(path, chunksize=max(1, steps_per_chunk) * max(n_uavs, 1)):
            yield part

    return float(t_end), chunks()


def trajectories_frame(rows: np.ndarray) -> pd.DataFrame:
    """``trajectories.csv``: the master's log rows with their column names."""
    frame = pd.DataFrame(rows, columns=list(LOG_COLUMNS))
    frame["uav"] = frame["uav"].astype(int)
    frame["disturbed"] = frame["disturbed"].astype(int)
    return frame


#: Columns of ``latencies.csv``: link, latency (s, simulation time), delivered first copies.
LATENCY_COLUMNS = ("sender", "receiver", "latency_s", "count")


def latency_table(rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """``latencies.csv`` from the links' latency histograms
    (:meth:`uavform.comms.records.CommsRecords.latency_rows`): one row per link and latency, in
    link order and ascending latency. Latencies that print alike at the CSV's precision
    (:data:`FLOAT_FORMAT`; arrival minus sampling time carries float noise) are one row, their
    counts summed, so that each link's counts still sum to its ``latency_count``."""
    frame = pd.DataFrame(list(rows), columns=list(LATENCY_COLUMNS))
    if frame.empty:
        return frame
    frame["latency_s"] = [float(FLOAT_FORMAT % v) for v in frame["latency_s"]]
    frame["count"] = frame["count"].astype(np.int64)
    return frame.groupby(["sender", "receiver", "latency_s"], sort=False, as_index=False)["count"].sum()

