"""The table of a run directory's files (orchestrator/runs/files.py) and who reads it."""

from __future__ import annotations

from uavform.orchestrator.runs.files import FIGURES, RESULT_FILES, RUN_FILES, result_file, written_after


def test_run_files_are_the_files_a_run_may_leave_out() -> None:
    assert RUN_FILES == ("trajectories.csv", "leaders.csv", "comms.csv", "latencies.csv", "nodes.csv", "tlogs",
                         "gcs.tlog", "TiltRotorUAV.fmu")
    assert {f.name for f in RESULT_FILES if f.switch == "always"} == {"summary.csv", "datapackage.json", "run.json"}


def test_every_file_written_after_the_flight_has_a_writer_and_only_those() -> None:
    for entry in RESULT_FILES:
        assert (entry.write is not None) == (entry.when == "after" and entry.name != "run.json"), entry.name


def test_written_after_follows_keep_and_the_figures_switch() -> None:
    everything = frozenset(RUN_FILES)
    assert written_after(everything, True) == ["leaders.csv", "comms.csv", "latencies.csv", "nodes.csv",
                                               "summary.csv", "datapackage.json", FIGURES]
    assert written_after(everything, False) == ["leaders.csv", "comms.csv", "latencies.csv", "nodes.csv",
                                                "summary.csv", "datapackage.json"]
    assert written_after(frozenset(), False) == ["summary.csv", "datapackage.json"]
    assert written_after(frozenset({"comms.csv", "tlogs"}), False) == ["comms.csv", "summary.csv", "datapackage.json"]


def test_a_sweep_run_keeps_no_fmu_and_draws_no_figures() -> None:
    from uavform.orchestrator.sweeps.engine import kept_files

    assert not result_file("TiltRotorUAV.fmu").in_sweep_runs and not result_file(FIGURES).in_sweep_runs
    assert kept_files(keep_runs=True, log_rate=None) == [f for f in RUN_FILES if f != "TiltRotorUAV.fmu"]
    assert kept_files(keep_runs=False, log_rate=10.0) == ["trajectories.csv"]
    assert kept_files(keep_runs=False, log_rate=None) == []
