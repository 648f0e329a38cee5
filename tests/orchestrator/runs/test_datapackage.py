"""datapackage.json (orchestrator/runs/datapackage.py) and the one home of the columns it
describes (orchestrator/runs/fields.py): docs/results.md's column tables are generated from it,
every column the writers write is described there, and the package of a real run validates with
the ``frictionless`` package, strictly (a corrupted cell or a renamed header makes it invalid).

A 3-D run's package is validated whole in tests/orchestrator/test_3d.py, a sweep's in
tests/orchestrator/test_sweep.py."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests import REPO
from uavform.comms.records import LinkRecord, NodeRecord
from uavform.orchestrator.cosim.columns import LEADER_COLUMNS, LOG_COLUMNS
from uavform.orchestrator.runs.csv_files import LATENCY_COLUMNS, trajectories_frame
from uavform.orchestrator.runs.datapackage import PACKAGE_FILE, csv_header, package_name, resources
from uavform.orchestrator.runs.fields import RUN_TABLES, UndescribedColumn, replace_generated, run_table
from uavform.orchestrator.runs.statistics import Limits, summary_table
from uavform.orchestrator.runs.verdict import Criterion


def _names(file: str) -> list[str]:
    """The columns the table of ``file`` names (its families expanded; patterns left out)."""
    return [name for spec in run_table(file).columns for name in spec.names]


def test_the_docs_column_tables_are_generated_from_the_home() -> None:
    text = (REPO / "docs" / "results.md").read_text(encoding="utf-8")
    assert replace_generated(text, RUN_TABLES) == text, \
        "docs/results.md's column tables are stale: run python -m uavform.orchestrator.runs"


def test_the_tables_describe_exactly_what_the_writers_write() -> None:
    """The names the writers use, in their order (the comms and nodes rows as the records make
    them, summary.csv as summary_table makes it from a few steps of two UAVs)."""
    assert _names("trajectories.csv") == list(LOG_COLUMNS)
    assert _names("leaders.csv") == list(LEADER_COLUMNS)
    assert _names("latencies.csv") == list(LATENCY_COLUMNS)
    assert _names("comms.csv") == list(LinkRecord("uav1", "uav2", 1, 2, 3).as_row())
    node = NodeRecord("uav1", 1, 1, seq_gaps={"uav2": 0, "leader1": 0}, seq_repeats={"uav2": 0, "leader1": 0})
    per_sender = ["seq_gaps_uav2", "seq_gaps_leader1", "seq_repeats_uav2", "seq_repeats_leader1"]
    assert [c for c in node.as_row() if c not in per_sender] == _names("nodes.csv")
    schema = run_table("nodes.csv").schema(list(node.as_row()))
    assert [f["name"] for f in schema["fields"]] == list(node.as_row())
    rows = np.zeros((2 * 8, len(LOG_COLUMNS)))
    rows[:, 0] = np.repeat(np.arange(8) * 0.01, 2)
    rows[:, 1] = np.tile([1, 2], 8)
    rows[:, 3] = rows[:, 1]  # y: 1 m apart
    summary = summary_table(trajectories_frame(rows), [], dimension=2, criterion=Criterion(0.05, 1.0, 0.1),
                            limits=Limits((0.0, 10.0), 0.5), completed=True)
    # mean_ez_window is written for n = 3 only (the 3-D run's package: tests/orchestrator/test_3d.py)
    assert [n for n in _names("summary.csv") if n != "mean_ez_window"] == list(summary.columns)


def test_a_column_described_nowhere_is_an_error(tmp_path: Path) -> None:
    """A column added to a writer but not to the home: no package is made."""
    header = _names("summary.csv")
    with pytest.raises(UndescribedColumn, match=r"summary.csv: column 'category' is described nowhere"):
        run_table("summary.csv").schema([*header, "category"])
    with pytest.raises(UndescribedColumn, match="seq_gaps_rogue"):
        run_table("nodes.csv").schema(["node", "seq_gaps_rogue"])
    (tmp_path / "summary.csv").write_text(",".join([*header, "category"]) + "\n")
    with pytest.raises(UndescribedColumn):
        resources(tmp_path, RUN_TABLES)


def test_fields_carry_type_unit_description_and_missing_values() -> None:
    schema = run_table("summary.csv").schema(_names("summary.csv"))
    fields = {f["name"]: f for f in schema["fields"]}
    assert fields["settling_time"]["type"] == "number" and fields["settling_time"]["unit"] == "s"
    assert fields["converged"]["type"] == "boolean" and "unit" not in fields["converged"]
    assert fields["messages_sent"]["type"] == "integer" and fields["messages_sent"]["unit"] == "count"
    assert all(f["description"] for f in schema["fields"])
    assert schema["missingValues"] == [""] and schema["primaryKey"] == ["uav"]
    disturbed = run_table("trajectories.csv").spec("disturbed").descriptor("disturbed")
    assert disturbed["constraints"] == {"enum": [0, 1]}
    assert package_name("Paper 3D/seed#0") == "paper-3d-seed-0"


@pytest.fixture(scope="module")
def frictionless():
    """The frictionless package (the test extra's: a missing one fails, never skips)."""
    import frictionless

    return frictionless


def _errors(report) -> list[list]:
    return report.flatten(["type", "rowNumber", "fieldName", "note"])


@pytest.mark.slow  # the session's short flight
def test_a_real_run_is_described_and_validates_strictly(short_run, frictionless, tmp_path: Path) -> None:
    """Every CSV file of the run is a resource whose fields are its header; frictionless
    validates the package (trajectories.csv, the columns of the 3-D run's that
    tests/orchestrator/test_3d.py validates whole, by its header only here: its 12,000 rows
    take 2 s), and finds a corrupted cell and a renamed header in a copy of summary.csv."""
    run = short_run.path
    package = json.loads((run / PACKAGE_FILE).read_text())
    assert package["profile"] == "tabular-data-package" and package["name"] == run.name
    assert "created" in package and "seed 0" in package["title"]
    described = {r["path"]: r for r in package["resources"]}
    assert sorted(described) == sorted(p.name for p in run.glob("*.csv"))
    for path, resource in described.items():
        assert [f["name"] for f in resource["schema"]["fields"]] == csv_header(run / path), path
        assert (resource["format"], resource["mediatype"], resource["encoding"]) == ("csv", "text/csv", "utf-8")
    assert json.loads((run / "run.json").read_text())["files_missing"] == []
    for path in described:
        if path != "trajectories.csv":
            shutil.copy(run / path, tmp_path / path)
    package["resources"] = [r for r in package["resources"] if r["path"] != "trajectories.csv"]
    (tmp_path / PACKAGE_FILE).write_text(json.dumps(package))
    report = frictionless.validate(tmp_path / PACKAGE_FILE)
    assert report.valid, _errors(report)

    only_summary = tmp_path / "summary-package.json"
    only_summary.write_text(json.dumps({**package, "resources": [described["summary.csv"]]}))
    summary = (tmp_path / "summary.csv").read_text().splitlines()
    cells = summary[2].split(",")
    cells[summary[0].split(",").index("messages_sent")] = "12.5"  # not a count
    (tmp_path / "summary.csv").write_text("\n".join([*summary[:2], ",".join(cells), *summary[3:]]) + "\n")
    report = frictionless.validate(only_summary)
    assert not report.valid and [e[:3] for e in _errors(report)] == [["type-error", 3, "messages_sent"]]
    (tmp_path / "summary.csv").write_text("\n".join([summary[0].replace("uav,converged", "uavs,converged"),
                                                      *summary[1:]]) + "\n")
    report = frictionless.validate(only_summary)
    assert not report.valid and "incorrect-label" in [e[0] for e in _errors(report)]


def test_a_sweeps_columns_are_typed_as_written_and_described() -> None:
    """A swept key's column: its type from the values as summary.csv writes them, its unit and
    definition from the scenario schema; every other column of a sweep's summary.csv from
    orchestrator/sweeps/rows.py, a metric with the unit of the run column it reduces."""
    from uavform.orchestrator.sweeps.datapackage import swept_column, written_type
    from uavform.orchestrator.sweeps.rows import summary_table as sweep_summary
    from uavform.orchestrator.sweeps.rows import sweep_columns

    assert [written_type(v) for v in ([True, False], [1, 2], [0, 0.05], ["hold"], [[1.0, 0.2]], [1, True], [])] == [
        "boolean", "integer", "number", "string", "string", "string", "string"]
    delay = swept_column("comms.default.delay", [0, 0.05])
    assert delay.descriptor("comms.default.delay") == {
        "name": "comms.default.delay", "type": "number", "unit": "s",
        "description": "Swept scenario key `comms.default.delay` (docs/scenario.md): Constant one-way latency "
                       "(simulation time)."}
    velocity = swept_column("leaders[0].velocity", [[1.0, 0.2], [2.0, 0.4]])
    assert (velocity.type, velocity.unit) == ("string", "m/s") and "TOML literal" in velocity.description
    assert swept_column("comms.signing", [True, False]).type == "boolean"
    swept = [delay, velocity]
    schema = sweep_summary(swept).schema(sweep_columns(["comms.default.delay", "leaders[0].velocity"]))
    fields = {f["name"]: f for f in schema["fields"]}
    assert fields["max_settling_time"]["unit"] == "s" and fields["max_command_std_window"]["unit"] == "m/s^2"
    assert fields["messages_sent"]["type"] == "integer" and "sum over the run's UAVs" in fields["messages_sent"]["description"]
    assert schema["primaryKey"] == ["run"]
