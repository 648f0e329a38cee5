"""Bounded, typed reading of result files: JSON and CSV as text (never pickle, never eval), regular
files only, at most :data:`MAX_JSON_BYTES` of JSON and :data:`MAX_TABLE_BYTES` /
:data:`MAX_TABLE_ROWS` of a table; a truncated or corrupt table is refused with a one-line
:class:`ValueError` naming the file.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import stat
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

#: At most this many bytes of a ``run.json`` or ``sweep.json`` are read.
MAX_JSON_BYTES = 16 * 2**20


#: At most this many bytes of a table (``summary.csv``, ``comms.csv``, ``latencies.csv``, ...).
MAX_TABLE_BYTES = 64 * 2**20


#: At most this many rows of a table.
MAX_TABLE_ROWS = 2_000_000


def _read_bytes(path: Path, limit: int) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them (ValueError otherwise)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ValueError(f"{path}: not a regular file")
        if info.st_size > limit:
            raise ValueError(f"{path}: {info.st_size} bytes, more than the {limit} read")
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if size > limit:
        raise ValueError(f"{path}: more than the {limit} bytes read")
    return b"".join(chunks)


def read_json(path: Path, limit: int = MAX_JSON_BYTES) -> dict[str, Any]:
    """The JSON object in ``path``, at most ``limit`` bytes (ValueError naming the path otherwise)."""
    data = _read_bytes(path, limit)
    try:
        value = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        first = (str(exc).splitlines() or [type(exc).__name__])[0][:200]
        raise ValueError(f"{path}: not valid JSON ({first})") from None
    if not isinstance(value, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(value).__name__}")
    return value


def read_table(path: Path) -> pd.DataFrame:
    """The CSV table in ``path`` as text columns ("" where empty), checked whole: a header of
    distinct names, every row as many fields as the header, a final line end, bounded."""
    data = _read_bytes(path, MAX_TABLE_BYTES)
    if not data:
        raise ValueError(f"{path}: empty file (truncated?)")
    if not data.endswith(b"\n"):
        raise ValueError(f"{path}: does not end with a line end (truncated?)")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    try:
        reader = csv.reader(io.StringIO(text, newline=""), strict=True)
        header = next(reader)
        if not header or len(set(header)) != len(header) or "" in header:
            raise ValueError(f"{path}: the header needs distinct non-empty column names, got {header[:8]}")
        rows = []
        for row in reader:
            if len(row) != len(header):
                raise ValueError(f"{path}: line {reader.line_num} has {len(row)} fields, the header "
                                 f"{len(header)} (truncated or corrupt)")
            if len(rows) >= MAX_TABLE_ROWS:
                raise ValueError(f"{path}: more than {MAX_TABLE_ROWS} rows")
            rows.append(row)
    except csv.Error as exc:
        raise ValueError(f"{path}: not a CSV table ({exc})") from None
    return pd.DataFrame(rows, columns=header, dtype=object)


def require_columns(frame: pd.DataFrame, columns: Iterable[str], path: Path) -> None:
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")


def as_text(values: pd.Series) -> pd.Series:
    """A column as text: NaN and None as "" (as a CSV writes them)."""
    return values.map(lambda v: "" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v)).astype(object)


def _floats(frame: pd.DataFrame, column: str, path: Path) -> pd.Series:
    """A text column as floats ("" is NaN); ValueError naming the first value that is not a number."""
    text = as_text(frame[column])
    values = pd.to_numeric(text.where(text != "", "nan"), errors="coerce")
    bad = values.isna() & ~text.str.lower().isin(("", "nan"))
    if bad.any():
        raise ValueError(f"{path}: column {column!r}: not a number: {text[bad].iloc[0][:40]!r}")
    return values.astype(float)


def _ints(frame: pd.DataFrame, column: str, path: Path) -> pd.Series:
    values = _floats(frame, column, path)
    if not (np.isfinite(values) & (values == np.round(values))).all():
        bad = frame[column][~(np.isfinite(values) & (values == np.round(values)))].iloc[0]
        raise ValueError(f"{path}: column {column!r}: not an integer: {str(bad)[:40]!r}")
    return values.astype(np.int64)


def _bools(frame: pd.DataFrame, column: str, path: Path) -> pd.Series:
    text = as_text(frame[column])
    bad = ~text.isin(("True", "False"))
    if bad.any():
        raise ValueError(f"{path}: column {column!r}: expected True or False, got {text[bad].iloc[0][:40]!r}")
    return text == "True"


def typed(frame: pd.DataFrame, path: Path, *, text: Sequence[str] = (), ints: Sequence[str] = (),
           bools: Sequence[str] = ()) -> pd.DataFrame:
    """``frame`` (text columns) typed: ``text`` stays text, ``ints``, ``bools``, the rest floats."""
    out = {}
    for column in frame.columns:
        if column in text:
            out[column] = as_text(frame[column])
        elif column in ints:
            out[column] = _ints(frame, column, path)
        elif column in bools:
            out[column] = _bools(frame, column, path)
        else:
            out[column] = _floats(frame, column, path)
    return pd.DataFrame(out, index=frame.index)

