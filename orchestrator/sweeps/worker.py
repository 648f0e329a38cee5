"""The worker side of a sweep: one point flown (the code of ``uavform run``) into
``runs/.work/<run>`` and renamed to ``runs/<run:05d>`` when complete. A run that could not be
written (a full disk, a rename that failed) is reported ``lost``, never taken for a row.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import select
import shutil
import signal
import stat
import sys
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from uavform.atomic_files import write_text_atomically
from uavform.orchestrator.analysis.preflight import PreflightReport
from uavform.orchestrator.runs.directory import RunDirectory
from uavform.orchestrator.runs.ownership import alive
from uavform.orchestrator.runs.provenance import versions
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import load_scenario
from uavform.orchestrator.scenario.files import scenario_from_text

log = logging.getLogger(__name__)

#: Where runs are written before they are renamed into ``runs/`` (complete or not at all).
WORK_DIR = ".work"


#: Written into each run directory last: the run's wall time and its worker.
TIMING_FILE = "timing.json"

#: ``runs/.work/<run:05d>.pid``: the process flying that run (its pid, written first, removed
#: when the run ends), so that a sweep whose worker process died knows which run it was flying.
PID_SUFFIX = ".pid"


def flying_pid(work: Path, name: str) -> int | None:
    """The pid in ``work/<name>.pid`` (the process that was flying run ``name``), else None."""
    try:
        with open(work / f"{name}{PID_SUFFIX}", "rb") as fh:
            text = fh.read(32)
        return int(text) if text.strip().isdigit() else None
    except (OSError, ValueError):
        return None


def clear_work(work: Path, name: str) -> None:
    """Remove what a run cut short left in ``work`` (its pid marker, its directories)."""
    for leftover in (work / f"{name}{PID_SUFFIX}", work / name, work / f".{name}.partial"):
        if leftover.is_dir() and not leftover.is_symlink():
            shutil.rmtree(leftover, ignore_errors=True)
        else:
            try:
                leftover.unlink()
            except OSError:
                pass


_FMU: list[Path] = []  # this process's plant FMU (from the on-disk cache, keyed by hash), once


def _worker_fmu() -> Path:
    if not _FMU:
        from uavform.plant.fmu_build import cached_fmu
        from uavform.plant.tiltrotor_fmu import tiltrotor_spec

        _FMU.append(cached_fmu(tiltrotor_spec()))
    return _FMU[0]


def init_worker(parent: int | None = None) -> None:
    """A local worker process: Ctrl-C is the parent's to handle; one BLAS thread per worker;
    the worker dies with the sweep's process ``parent`` (:func:`die_with`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    if parent is not None:
        die_with(parent)


def die_with(parent: int) -> None:
    """Kill this process as soon as process ``parent`` ends, from a daemon thread.

    Measured (2 workers, SIGKILL to the sweep's main process alone, e.g. ``kill -9 PID`` or the
    OOM killer): without this, each worker flew its current run to the end, renamed it into
    ``runs/`` and then waited forever, and so did the forkserver. A forkserver worker's parent is
    the forkserver, not the sweep, so ``prctl(PR_SET_PDEATHSIG)`` would not fire; the forkserver
    itself waits for its ``alive`` pipe, whose write end every worker holds; and a worker waits on
    the call queue, whose write end it holds too, so it never sees an end of file. (SIGKILL to
    the whole process group killed everything within 0.15 s.) So the worker watches the sweep
    process itself: a pidfd (Linux >= 5.3: readable when that process ends, no pid reuse), else
    a poll every 0.5 s. The run being flown is left in ``runs/.work/``, which a resumed sweep
    clears."""

    def watch() -> None:
        try:
            fd = os.pidfd_open(parent)
        except ProcessLookupError:
            fd = None
            os.kill(os.getpid(), signal.SIGKILL)  # already gone
        except (AttributeError, OSError):  # no pidfd (not Linux, an old kernel): poll
            fd = None
        if fd is not None:
            select.select([fd], [], [])
        else:
            while alive(parent):
                time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="uavform-sweep-parent", daemon=True).start()


#: The errors of a file system that cannot take the run (not the run's fault): its run is
#: ``lost`` (flown again on resume), not a ``failed`` row.
IO_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS})


def io_errno(exc: BaseException) -> int | None:
    """The errno of :data:`IO_ERRNOS` that ``exc`` is, or was caused by, else None."""
    seen = 0
    while exc is not None and seen < 10:
        if isinstance(exc, OSError) and exc.errno in IO_ERRNOS:
            return exc.errno
        exc = exc.__cause__ or exc.__context__  # type: ignore[assignment]
        seen += 1
    return None


def _lost(run: int, message: str, io: bool = True) -> dict[str, Any]:
    """The result of a run not kept (the sweep's process reports it)."""
    return {"run": run, "status": "lost", "message": message, "io": io}


def _worker_name() -> str:
    """The Dask worker's name on a Dask worker, else this process's pid. A Dask worker has
    imported ``distributed`` already; a local worker process has not, and importing it only to
    learn that this is no Dask worker cost each local worker about 0.7 s of CPU at its first run."""
    distributed = sys.modules.get("distributed")
    if distributed is not None:
        try:
            return str(distributed.get_worker().name)
        except (AttributeError, ValueError):
            pass
    return str(os.getpid())


def execute_run(task: Mapping[str, Any]) -> dict[str, Any]:
    """Fly one sweep point (in a worker) into ``runs/<run:05d>``; returns ``{"run", "status"}``.

    ``task``: ``run``, ``source`` (scenario file or None), ``overrides`` (TOML literals),
    ``scenario_text`` (optional: the TOML text of ``source`` the sweep's plan validated), ``fmu``
    (optional: the plant FMU's path, else the build cache's), ``unzip_in`` (optional: where it
    is unzipped, else the system's temporary directory), ``runs_dir``, ``designed`` ((Kr, Kc, info) as lists), ``keep`` (files to keep), ``preflight``
    (the point's pre-flight report as a dict, or None: checked here unless "off"). A run that
    raises is written as a ``failed`` run (run.json with its message); an interrupted one is
    not kept (a resumed sweep runs it again). A run that could not be written or moved into
    place (a full disk: :data:`IO_ERRNOS`; ``runs/<run:05d>`` taken by something that is not a
    run directory) is ``lost``, with a ``message`` (and ``io``: whether the file system is to
    blame): nothing of it is kept."""
    run = int(task["run"])
    marker = Path(task["runs_dir"]) / WORK_DIR / f"{run:05d}{PID_SUFFIX}"
    try:
        try:
            marker.write_text(f"{os.getpid()}\n")
        except OSError:
            pass  # only a worker's death is then not put down to this run
        return _execute(task)
    except Exception as exc:  # noqa: BLE001 - e.g. the failed run's own files could not be written
        message = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        return _lost(run, f"{type(exc).__name__}: {message}", io=io_errno(exc) is not None or
                     isinstance(exc, OSError))
    finally:
        try:
            marker.unlink()
        except OSError:
            pass


def _execute(task: Mapping[str, Any]) -> dict[str, Any]:
    started = time.perf_counter()
    run, runs_dir = int(task["run"]), Path(task["runs_dir"])
    name = f"{run:05d}"
    work = runs_dir / WORK_DIR
    try:
        if task.get("error"):  # the synthesis of this point's gains failed up front
            raise RuntimeError(task["error"])
        Kr, Kc, info = task["designed"]
        if task.get("scenario_text") is not None:  # the text the plan validated (a Dask worker has no copy of the file)
            scenario = scenario_from_text(task["scenario_text"], Path(task["source"]), task["overrides"],
                                          label=task["source"])
        else:
            scenario = load_scenario(task["source"], task["overrides"])
        checked = task.get("preflight")
        outcome = run_scenario(scenario, work, designed=(np.asarray(Kr), np.asarray(Kc), info), figures=False,
                               keep=task["keep"], name=name,
                               fmu=Path(task["fmu"]) if task.get("fmu") else _worker_fmu(),
                               preflight=PreflightReport.from_dict(checked) if checked else None,
                               unzip_in=Path(task["unzip_in"]) if task.get("unzip_in") else None)
        if outcome.status == "interrupted" or outcome.files_missing:
            shutil.rmtree(outcome.path, ignore_errors=True)
            if outcome.status != "interrupted":
                why = f" ({outcome.write_error})" if outcome.write_error else ""
                return _lost(run, f"not written: {', '.join(outcome.files_missing)}{why}")
            return {"run": run, "status": "interrupted"}
        path, status = outcome.path, outcome.status
    except Exception as exc:  # noqa: BLE001 - any failure of a run is that run's row, not the sweep's end
        if (code := io_errno(exc)) is not None:  # the disk's fault, not the point's: no failed row
            shutil.rmtree(work / name, ignore_errors=True)
            return _lost(run, f"cannot be written: {os.strerror(code)}")
        message = task.get("error") or (f"{type(exc).__name__}: "
                                        f"{(str(exc).strip().splitlines() or ['failed'])[0]}")
        log.warning("sweep run %d failed: %s", run, message)
        failed = RunDirectory(work, name)
        failed.write_json("run.json", {"status": "failed", "message": message,
                                       "overrides": dict(task["overrides"]), "versions": versions()})
        path, status = failed.finish(), "failed"
    write_text_atomically(path / TIMING_FILE, json.dumps({"wall_seconds": time.perf_counter() - started,
                                                  "worker": _worker_name()}) + "\n")
    return move_into_place(path, runs_dir, run, status)


def move_into_place(path: Path, runs_dir: Path, run: int, status: str) -> dict[str, Any]:
    """Rename the complete run directory ``path`` (under ``runs_dir/.work``) to
    ``runs_dir/<run:05d>``: ``{"run", "status"}``, or ``lost`` when the name is taken by
    something that is not a directory or the rename fails (nothing of it is kept); a directory
    already there (another process finished this run meanwhile) is kept, ``path`` removed."""
    target = runs_dir / f"{run:05d}"
    try:
        os.rename(path, target)
    except OSError as exc:
        shutil.rmtree(path, ignore_errors=True)
        try:
            taken = stat.S_ISDIR(os.lstat(target).st_mode)
        except OSError:
            taken = False
        if not taken:  # a file, a symlink, another file system (EXDEV): the run is lost
            return _lost(run, f"cannot move it to {target}: {exc.strerror or exc}")
        # else another process finished this run meanwhile: keep the first
    return {"run": run, "status": status}
