"""Result analysis (docs/analysis.md): run and sweep directories and the index of an output root
as pandas DataFrames (:mod:`.runs`, :mod:`.sweeps`, :mod:`.index`, read through the bounded
readers of :mod:`.reading`), their figures (:mod:`.plots`) and the predicted delay margin
(:mod:`.margin_report`, ``uavform margin``). The Python API is importable from here."""

from uavform.orchestrator.analysis.index import INDEX_COLUMNS, MAX_INDEX_ENTRIES, run_index
from uavform.orchestrator.analysis.reading import MAX_JSON_BYTES, MAX_TABLE_BYTES, MAX_TABLE_ROWS
from uavform.orchestrator.analysis.runs import (
    RUN_STATUSES,
    SUMMARY_REQUIRED,
    RunData,
    compare_runs,
    directory_kind,
    link_latencies,
    load_run,
    run_metrics,
    scenario_differences,
    scenario_keys,
)
from uavform.orchestrator.analysis.sweeps import PREDICTION_FILE, load_sweep, sweep_metrics

__all__ = ["INDEX_COLUMNS", "MAX_INDEX_ENTRIES", "MAX_JSON_BYTES", "MAX_TABLE_BYTES", "MAX_TABLE_ROWS",
           "PREDICTION_FILE", "RUN_STATUSES", "SUMMARY_REQUIRED", "RunData", "compare_runs", "directory_kind",
           "link_latencies", "load_run", "load_sweep", "run_index", "run_metrics", "scenario_differences",
           "scenario_keys", "sweep_metrics"]
