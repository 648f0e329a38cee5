"""The worker side of a sweep: one point flown (the code of ``uavform run``) into
``runs/.work/<run>`` and renamed to ``runs/<run:05d>`` when complete.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from uavform.atomic_files import write_text_atomically
from uavform.orchestrator.analysis.preflight import PreflightReport
from uavform.orchestrator.runs.directory import RunDirectory
from uavform.orchestrator.runs.provenance import versions
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import load_scenario

log = logging.getLogger(__name__)

#: Where runs are written before they are renamed into ``runs/`` (complete or not at all).
WORK_DIR = ".work"


#: Written into each run directory last: the run's wall time and its worker.
TIMING_FILE = "timing.json"


_FMU: list[Path] = []  # this process's plant FMU (from the on-disk cache, keyed by hash), once


def _worker_fmu() -> Path:
    if not _FMU:
        from uavform.plant.fmu_build import cached_fmu
        from uavform.plant.tiltrotor_fmu import tiltrotor_spec

        _FMU.append(cached_fmu(tiltrotor_spec()))
    return _FMU[0]


def init_worker() -> None:
    """A local worker process: Ctrl-C is the parent's to handle; one BLAS thread per worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().name)
    except (ImportError, ValueError):
        return str(os.getpid())


def execute_run(task: Mapping[str, Any]) -> dict[str, Any]:
    """Fly one sweep point (in a worker) into ``runs/<run:05d>``; returns ``{"run", "status"}``.

    ``task``: ``run``, ``source`` (scenario file or None), ``overrides`` (TOML literals),
    ``runs_dir``, ``designed`` ((Kr, Kc, info) as lists), ``keep`` (files to keep), ``preflight``
    (the point's pre-flight report as a dict, or None: checked here unless "off"). A run that
    raises is written as a ``failed`` run (run.json with its message); an interrupted one is
    not kept (a resumed sweep runs it again)."""
    started = time.perf_counter()
    run, runs_dir = int(task["run"]), Path(task["runs_dir"])
    name = f"{run:05d}"
    work = runs_dir / WORK_DIR
    try:
        if task.get("error"):  # the synthesis of this point's gains failed up front
            raise RuntimeError(task["error"])
        Kr, Kc, info = task["designed"]
        scenario = load_scenario(task["source"], task["overrides"])
        checked = task.get("preflight")
        outcome = run_scenario(scenario, work, designed=(np.asarray(Kr), np.asarray(Kc), info), figures=False,
                               keep=task["keep"], name=name, fmu=_worker_fmu(),
                               preflight=PreflightReport.from_dict(checked) if checked else None)
        if outcome.status == "interrupted" or outcome.files_missing:
            shutil.rmtree(outcome.path, ignore_errors=True)
            return {"run": run, "status": "interrupted"}
        path, status = outcome.path, outcome.status
    except Exception as exc:  # noqa: BLE001 - any failure of a run is that run's row, not the sweep's end
        message = task.get("error") or (f"{type(exc).__name__}: "
                                        f"{(str(exc).strip().splitlines() or ['failed'])[0]}")
        log.warning("sweep run %d failed: %s", run, message)
        failed = RunDirectory(work, name)
        failed.write_json("run.json", {"status": "failed", "message": message,
                                       "overrides": dict(task["overrides"]), "versions": versions()})
        path, status = failed.finish(), "failed"
    write_text_atomically(path / TIMING_FILE, json.dumps({"wall_seconds": time.perf_counter() - started,
                                                  "worker": _worker_name()}) + "\n")
    try:
        os.rename(path, runs_dir / name)
    except OSError:  # another process finished this run meanwhile: keep the first
        shutil.rmtree(path, ignore_errors=True)
    return {"run": run, "status": status}

