"""The ``datapackage.json`` of a sweep directory (:mod:`uavform.orchestrator.runs.datapackage`):
``summary.csv`` with a column per swept key, typed as its values are written and described by
the scenario key's schema entry (unit, definition), and ``timings.csv``; rewritten with them
(each run directory under ``runs/`` has its own, written by its run).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uavform.orchestrator.runs.datapackage import data_package, resources, write_package
from uavform.orchestrator.runs.fields import NO_UNIT, ColumnSpec, CsvTable, FieldType
from uavform.orchestrator.scenario.overrides import key_spec
from uavform.orchestrator.sweeps.rows import TIMINGS, summary_table

if TYPE_CHECKING:  # annotations only: sweeps.plan imports analysis, which imports sweeps.plan
    from uavform.orchestrator.sweeps.plan import SweepPlan

__all__ = ["sweep_package", "sweep_tables", "swept_column", "write_sweep_package", "written_type"]


def written_type(values: Iterable[Any]) -> FieldType:
    """The Table Schema type of a summary.csv column holding ``values`` as written: ``boolean``
    (all booleans, ``True``/``False``), ``integer`` (all integers), ``number`` (integers and
    floats: pandas writes them as floats, ``%.10g``), else ``string`` (text; arrays and tables
    as TOML literals)."""
    values = list(values)
    if values and all(isinstance(v, bool) for v in values):
        return "boolean"
    if values and all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "integer"
    if values and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return "number"
    return "string"


def swept_column(key: str, values: Sequence[Any]) -> ColumnSpec:
    """The column of the swept scenario key ``key`` (dotted, as on the command line) whose
    points take ``values``: its type as written, its unit and definition from the scenario
    schema (docs/scenario.md)."""
    spec = key_spec(key, "sweep")
    literal = any(isinstance(v, (list, dict)) for v in values)
    doc = spec.doc.strip()
    return ColumnSpec((key,), written_type(values), spec.unit or NO_UNIT,
                      f"Swept scenario key `{key}` (docs/scenario.md){': ' + doc if doc else '.'}"
                      + (" Written as a TOML literal." if literal else ""))


def sweep_tables(plan: SweepPlan) -> tuple[CsvTable, ...]:
    """The CSV files of ``plan``'s sweep directory described: summary.csv (its swept keys typed
    by every point's values) and timings.csv."""
    swept = [swept_column(key, [p.overrides[key] for p in plan.points if key in p.overrides])
             for key in plan.spec.keys]
    return summary_table(swept), TIMINGS


def sweep_package(plan: SweepPlan, tables: Sequence[CsvTable] | None = None) -> dict[str, Any]:
    """The Data Package of ``plan``'s sweep directory: the files of ``tables`` (default
    :func:`sweep_tables`; with ``attenuation.csv``, say) that it holds."""
    directory = Path(plan.directory)
    keys = ", ".join(f"`{k}`" for k in plan.spec.keys) or "none"
    description = (f"The tables of a uavform sweep of scenario {plan.base.name}: {len(plan.points)} runs, swept keys "
                   f"{keys}, {len(plan.spec.seeds)} seed(s); one row per run, units in each field's `unit` "
                   "(docs/sweeps.md). Each run directory under runs/ has its own datapackage.json.")
    return data_package(directory.name, f"uavform sweep {directory.name}", description,
                        resources(directory, sweep_tables(plan) if tables is None else tables))


def write_sweep_package(plan: SweepPlan, tables: Sequence[CsvTable] | None = None) -> Path:
    """Write :func:`sweep_package` as the sweep directory's ``datapackage.json`` (atomically; an
    OSError, a full disk, is the caller's)."""
    return write_package(plan.directory, sweep_package(plan, tables))
