"""``datapackage.json``: a Frictionless Data Package (v1, ``tabular-data-package``) describing the
CSV files of a run or sweep directory, one resource per file, each with its Table Schema:
every column's name, type, unit and definition (:mod:`uavform.orchestrator.runs.fields`), in
the order of the file's header as written.

Plain JSON: writing it needs no ``frictionless``; ``frictionless validate DIR/datapackage.json``
checks the files against it (docs/results.md, "`datapackage.json`").
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Iterable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from uavform.atomic_files import write_text_atomically
from uavform.orchestrator.runs.fields import RUN_TABLES, CsvTable

__all__ = ["PACKAGE_FILE", "csv_header", "data_package", "package_name", "resources", "run_package", "write_package"]

#: The file's name, in the directory whose CSV files it describes.
PACKAGE_FILE = "datapackage.json"

#: A header line longer than this is not one ``uavform`` writes (bytes).
MAX_HEADER_BYTES = 1 << 20

_NAME = re.compile(r"[^a-z0-9._-]+")


def package_name(text: str) -> str:
    """``text`` as a Data Package name: lower case, runs of characters other than ``a-z``,
    ``0-9``, ``.``, ``_``, ``-`` as one ``-``."""
    return _NAME.sub("-", text.lower()).strip("-") or "uavform"


def csv_header(path: Path) -> list[str]:
    """The column names of the CSV file ``path``: its first line (ValueError beyond
    :data:`MAX_HEADER_BYTES`; an empty file has none)."""
    with Path(path).open("rb") as file:
        line = file.readline(MAX_HEADER_BYTES + 1)
    if len(line) > MAX_HEADER_BYTES:
        raise ValueError(f"{path}: a header line longer than {MAX_HEADER_BYTES} bytes")
    text = line.decode("utf-8").rstrip("\r\n")
    return next(csv.reader([text])) if text else []


def resources(directory: Path, tables: Iterable[CsvTable]) -> list[dict[str, Any]]:
    """One tabular resource per file of ``tables`` that ``directory`` holds (a regular file with
    a header), its schema from the header as written (:meth:`CsvTable.schema`:
    :class:`~uavform.orchestrator.runs.fields.UndescribedColumn` for a column described
    nowhere)."""
    out = []
    for table in tables:
        path = Path(directory) / table.file
        if not path.is_file() or path.is_symlink():
            continue
        header = csv_header(path)
        if not header:
            continue
        out.append({"name": package_name(path.stem), "path": table.file, "profile": "tabular-data-resource",
                    "title": table.file, "description": table.what, "format": "csv", "mediatype": "text/csv",
                    "encoding": "utf-8", "schema": table.schema(header)})
    return out


def data_package(name: str, title: str, description: str, described: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The Data Package descriptor of the resources ``described``; ``created`` is now (UTC)."""
    created = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    return {"profile": "tabular-data-package", "name": package_name(name), "title": title,
            "description": description, "created": created, "resources": list(described)}


def write_package(directory: Path, descriptor: dict[str, Any]) -> Path:
    """Write ``descriptor`` as ``directory/datapackage.json``, atomically (a temporary name, then
    a rename: a reader never sees half a file, and a symlink there is replaced, not followed)."""
    text = json.dumps(descriptor, indent=2, allow_nan=False, ensure_ascii=False) + "\n"
    return write_text_atomically(Path(directory) / PACKAGE_FILE, text)


def run_package(directory: Path, title: str, description: str) -> dict[str, Any]:
    """The Data Package of a run directory: its CSV files of :data:`RUN_TABLES` that are there
    (a file not written, a full disk, is left out)."""
    directory = Path(directory)
    return data_package(directory.name, title, description, resources(directory, RUN_TABLES))
