"""Sweeps: many full co-simulations of one scenario over a grid of keys and seeds.

:func:`plan_sweep` validates every point (``load_scenario`` with its overrides, the same
validation as ``--set``) and, for Dask, connects to the cluster, before anything runs;
:func:`run_sweep` designs the gains once per distinct synthesis input
(:func:`uavform.orchestrator.cosim.gains.synthesis_key`) and makes the pre-flight check of every
missing point (:mod:`uavform.orchestrator.analysis.preflight`, its loop predicted once per
distinct :func:`~uavform.orchestrator.analysis.preflight.loop_key`) before anything is written:
a refused point refuses the sweep. Then it runs the missing points on local
worker processes (``concurrent.futures.ProcessPoolExecutor``, forkserver) or on a Dask
cluster, each with :func:`uavform.orchestrator.runs.run.run_scenario`, the code of ``uavform run``.
Each run is written under ``runs/.work/`` and renamed to ``runs/<run:05d>`` when complete,
so a resumed sweep skips exactly the runs whose directory is complete: a real directory (not a
symlink) whose run.json (a regular file, read bounded) is this point's, by its overrides and
seed (:func:`read_run`); anything else found under that name is set aside as
``runs/.invalid-<run>`` and the point flown again, with a warning. ``summary.csv`` (one row
per run, :mod:`uavform.orchestrator.sweeps.rows`) and ``timings.csv`` are rebuilt from the
run directories, in run order, whenever a run finishes. A run that could not be kept (a full
disk) is ``lost``: the sweep's result names it and the command does not exit 0. The format:
docs/sweeps.md.
"""

from __future__ import annotations

import errno
import json
import logging
import math
import os
import shutil
import stat
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavform.atomic_files import write_text_atomically
from uavform.orchestrator.analysis.reading import MAX_TABLE_BYTES, read_json
from uavform.orchestrator.cosim.gains import design_gains, flight_gains
from uavform.orchestrator.runs.csv_files import csv_text
from uavform.orchestrator.runs.datapackage import PACKAGE_FILE
from uavform.orchestrator.runs.files import RESULT_FILES
from uavform.orchestrator.runs.metadata import plain_data
from uavform.orchestrator.runs.ownership import LOCK_FILE, exclusive
from uavform.orchestrator.scenario.errors import toml_literal
from uavform.orchestrator.sweeps.datapackage import sweep_tables, write_sweep_package
from uavform.orchestrator.sweeps.executors import ClusterLost, run_on_dask, run_on_processes
from uavform.orchestrator.sweeps.plan import (
    FILE_KINDS,
    LOG_RATE_KEY,
    SweepError,
    SweepPlan,
    entry_type,
    io_error,
    normalised_json,
    scenario_fingerprint,
)
from uavform.orchestrator.sweeps.rows import STATUSES, TIMING_COLUMNS, VERDICTS, failed_row, sweep_columns, sweep_row
from uavform.orchestrator.sweeps.spec import Point
from uavform.orchestrator.sweeps.worker import IO_ERRNOS, TIMING_FILE, WORK_DIR, io_errno

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class SweepResult:
    """How a sweep ended: its directory, the runs done (of ``runs``), by status, and whether it
    was interrupted."""

    directory: Path
    runs: int
    done: int
    statuses: Mapping[str, int]
    converged: int
    interrupted: bool
    lost: Mapping[int, str] = field(default_factory=dict)
    """Runs flown but not kept (run -> why: a full disk, a rename that failed), and runs of an
    uninterrupted sweep that have no row; the sweep is complete only without them."""
    lost_to_io: bool = False
    """Whether a lost run is the file system's fault (a full disk, another file system)."""
    verdicts: Mapping[str, int] = field(default_factory=dict)
    """The runs done by verdict (the ``verdict`` column: a category, ``failed``)."""
    stopped: str = ""
    """Why the sweep stopped before its end when not interrupted (its Dask scheduler lost: one
    line); the runs written are kept and the same command resumes."""

    @property
    def line(self) -> str:
        """One line: ``75 of 75 runs: 60 converged, 8 steady offset, 2 oscillating, 4 diverged,
        1 failed: <dir>`` (the runs by verdict, :data:`~uavform.orchestrator.sweeps.rows.VERDICTS`
        order; converged always named)."""
        v = dict(self.verdicts)
        parts = [f"{self.converged} converged"]
        parts += [f"{v[s]} {s}" for s in VERDICTS if s != "converged" and v.get(s)]
        head = f"{self.done} of {self.runs} runs" + (" (interrupted; rerun the same command to resume)"
                                                      if self.interrupted else " (stopped: the cluster was lost)"
                                                      if self.stopped else "")
        return f"{head}: {', '.join(parts)}: {self.directory}"


class InvalidRun(Exception):
    """What is found under a run's name is not that run's complete directory (the reason)."""


def _regular(path: Path) -> Path:
    """``path`` when it is a regular file (lstat: no symlink, FIFO or device), else InvalidRun."""
    kind = entry_type(path)
    if kind != stat.S_IFREG:
        raise InvalidRun(f"its {path.name} is {'missing' if kind is None else FILE_KINDS.get(kind, 'not a file')}")
    return path


def read_run(plan: SweepPlan, point: Point) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """The summary.csv and timings.csv rows of ``point``'s finished run, from its files; None
    when nothing is under its name. Raises :class:`InvalidRun` when what is there is not this
    point's complete run: not a real directory (a symlink, a file), a run.json that is not a
    regular file or not JSON, not UTF-8, not an object, without a status, of other overrides or
    another seed than the point's, a run summary missing or unreadable."""
    run_dir = plan.runs_dir / f"{point.run:05d}"
    try:
        kind = entry_type(run_dir)
        if kind is None:
            return None
        if kind != stat.S_IFDIR:
            raise InvalidRun(f"it is {FILE_KINDS.get(kind, 'not a directory')}, not a run directory")
        try:
            meta = read_json(_regular(run_dir / "run.json"))
        except ValueError as exc:
            raise InvalidRun(f"its {str(exc).replace(f'{run_dir}/', '')}") from None
        if meta.get("status") not in STATUSES:
            raise InvalidRun(f"its run.json has no run status ({', '.join(STATUSES)})")
        _check_identity(plan, point, meta)
        try:
            timing = read_json(run_dir / TIMING_FILE) if entry_type(run_dir / TIMING_FILE) == stat.S_IFREG else {}
        except ValueError:
            timing = {}
        overrides = dict(point.overrides)
        if meta["status"] == "failed":
            row = failed_row(point.run, overrides, point.seed, str(meta.get("message", "failed")))
        else:
            summary = _regular(run_dir / "summary.csv")
            if summary.stat().st_size > MAX_TABLE_BYTES:
                raise InvalidRun(f"its summary.csv is larger than {MAX_TABLE_BYTES} bytes")
            try:
                row = sweep_row(point.run, overrides, point.seed, pd.read_csv(summary), meta)
            except (ValueError, KeyError, TypeError, AttributeError) as exc:  # UnicodeDecodeError too
                first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
                raise InvalidRun(f"its summary.csv and run.json are not a run's ({first})") from None
    except OSError as exc:
        raise InvalidRun(f"cannot be read: {exc.strerror or exc}") from None
    times = {"run": point.run, "wall_seconds": timing.get("wall_seconds", np.nan),
             "flight_wall_seconds": meta.get("flight_wall_seconds", np.nan), "worker": timing.get("worker", "")}
    return row, times


def _check_identity(plan: SweepPlan, point: Point, meta: Mapping[str, Any]) -> None:
    """InvalidRun unless run.json is ``point``'s: a failed run by its recorded overrides (the
    seed among them), a flown one by its resolved scenario and seed (e.g. ``runs/00001`` a copy
    of ``runs/00000``, or of another sweep's run)."""
    if meta["status"] == "failed":
        if meta.get("overrides") != plan.overrides_of(point):
            raise InvalidRun("its run.json is of other overrides than this point's")
        return
    scenario = meta.get("scenario")
    if meta.get("seed") != point.seed or not isinstance(scenario, dict) or scenario.get("seed") != point.seed:
        raise InvalidRun(f"its run.json is not of seed {point.seed}")
    expected = plan.fingerprint(point)
    if expected is None:  # a plan that was not a resume: load the point's scenario
        expected = scenario_fingerprint(normalised_json(plain_data(plan.scenario(point))))
    if scenario_fingerprint(scenario) != expected:
        raise InvalidRun("its run.json is of another scenario than this point's (other overrides)")


def _cell(value: Any) -> Any:
    """A swept value in summary.csv: scalars as they are, arrays and tables as TOML literals."""
    return toml_literal(value) if isinstance(value, (list, dict)) else value


#: The sweep's tables are rewritten as runs finish, at most every this many seconds, or every
#: :data:`WRITE_COST_RATIO` times the last write's own duration when that is longer (a table of
#: 10,000 rows takes about 0.8 s to write, measured: rewriting it at every run would cost the client more
#: than the runs). The run directories are the record: a resume rebuilds the tables from them.
WRITE_EVERY_SECONDS = 1.0
WRITE_COST_RATIO = 10.0


class _Tables:
    """summary.csv and timings.csv of the runs finished so far, and the datapackage.json that
    describes them, rewritten atomically (:meth:`write`; :meth:`write_due` as runs finish)."""

    def __init__(self, plan: SweepPlan) -> None:
        self.plan = plan
        self.rows: dict[int, tuple[dict[str, Any], dict[str, Any]]] = {}
        self.described = sweep_tables(plan)  # the same columns at every write
        self.written, self.cost = -math.inf, 0.0  # when the last write ended, and how long it took (s)

    def write_due(self) -> None:
        """:meth:`write` when the last one is older than :data:`WRITE_EVERY_SECONDS` (or
        :data:`WRITE_COST_RATIO` times its own duration)."""
        if time.monotonic() - self.written >= max(WRITE_EVERY_SECONDS, WRITE_COST_RATIO * self.cost):
            self.write()

    def add(self, point: Point) -> dict[str, Any] | None:
        """Take ``point``'s run directory's row (InvalidRun if it is not its complete run); None
        when there is none."""
        found = read_run(self.plan, point)
        if found is None:
            return None
        self.rows[point.run] = found
        return found[0]

    def write(self) -> None:
        """Write both tables, then their ``datapackage.json``;
        :class:`~uavform.orchestrator.sweeps.plan.SweepIOError` when the file system refuses (the
        files as they were are left)."""
        started = time.monotonic()
        order = sorted(self.rows)
        keys = self.plan.spec.keys
        summary = pd.DataFrame([{k: _cell(v) if k in keys else v for k, v in self.rows[r][0].items()}
                                for r in order], columns=sweep_columns(keys))
        timings = pd.DataFrame([self.rows[r][1] for r in order], columns=list(TIMING_COLUMNS))
        done = f"{len(self.rows)} of {len(self.plan.points)} runs are kept in {self.plan.runs_dir}"
        for name, frame in (("summary.csv", summary), ("timings.csv", timings)):
            path = self.plan.directory / name
            try:
                write_text_atomically(path, csv_text(frame))  # text cells neutralised (docs/results.md)
            except OSError as exc:
                raise io_error(path, exc, done) from None
        try:  # their Table Schemas (docs/sweeps.md)
            write_sweep_package(self.plan, self.described)
        except OSError as exc:
            raise io_error(self.plan.directory / PACKAGE_FILE, exc, done) from None
        self.written = time.monotonic()
        self.cost = self.written - started


def kept_files(*, keep_runs: bool, log_rate: float | None) -> list[str]:
    """The files a sweep's run keeps (:data:`~uavform.orchestrator.runs.files.RESULT_FILES`):
    with ``--keep-runs`` every file a run may leave out but those a sweep shares (the FMU);
    otherwise ``trajectories.csv`` when ``run.log_rate`` (Hz) is set (by default it is:
    :func:`~uavform.orchestrator.sweeps.plan.sweep_defaults`), else none."""
    if keep_runs:
        return [f.name for f in RESULT_FILES if f.switch == "keep" and f.in_sweep_runs]
    return ["trajectories.csv"] if log_rate is not None else []


def _design(plan: SweepPlan, keys: set[str]) -> dict[str, dict[str, Any]]:
    """The gains of each distinct synthesis input in ``keys``, designed once: ``{"designed":
    (Kr, Kc, info)}`` as lists, or ``{"error": message}`` (its runs become failed rows)."""
    designed: dict[str, dict[str, Any]] = {}
    for key in sorted(keys, key=plan.representative.__getitem__):
        point = plan.points[plan.representative[key]]
        try:
            Kr, Kc, info = design_gains(plan.scenario(point))
            designed[key] = {"designed": (np.asarray(Kr).tolist(), np.asarray(Kc).tolist(), info)}
        except Exception as exc:  # noqa: BLE001 - infeasible or failed synthesis: those runs fail
            message = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            log.warning("synthesis for sweep run %d failed: %s", point.run, message)
            designed[key] = {"error": f"synthesis failed: {type(exc).__name__}: {message}"}
    log.info("%d distinct synthesis input(s)", len(designed))
    return designed


def _point_label(point: Point) -> str:
    """``sweep run 3 (comms.default.delay=0.03, seed 0)``: a point in a message."""
    shown = "".join(f"{k}={toml_literal(v)}, " for k, v in point.overrides.items())
    return f"sweep run {point.run} ({shown}seed {point.seed})"


def _preflight(plan: SweepPlan, points: list[Point],
               designed: Mapping[str, dict[str, Any]]) -> dict[int, dict[str, Any] | None]:
    """The pre-flight check of each of ``points`` whose gains were designed: run -> its report
    (:meth:`~uavform.orchestrator.analysis.preflight.PreflightReport.as_dict`; None for
    ``run.preflight = "off"``). The loop of each distinct
    :func:`~uavform.orchestrator.analysis.preflight.loop_key` (gains, plant, step) is predicted
    once. Raises ``PreflightRefused`` naming the first refused point (``run.preflight =
    "refuse"``), before anything is written. The scenarios the plan validated are used, then
    dropped (:meth:`~uavform.orchestrator.sweeps.plan.SweepPlan.forget_validated`)."""
    try:
        return _preflight_reports(plan, points, designed)
    finally:
        plan.forget_validated()


def _preflight_reports(plan: SweepPlan, points: list[Point],
                       designed: Mapping[str, dict[str, Any]]) -> dict[int, dict[str, Any] | None]:
    """:func:`_preflight`'s reports."""
    from uavform.orchestrator.analysis.preflight import FLY_ANYWAY, PreflightRefused, loop_key, predict_loop, preflight

    loops: dict[str, Any] = {}
    flown: dict[tuple[str, str], tuple[Any, Any]] = {}  # the flight gains of each design and gain_scale
    reports: dict[int, dict[str, Any] | None] = {}
    refused: list[str] = []
    warned: list[tuple[Point, str]] = []
    for point in points:
        gains = designed.get(plan.synthesis[point.run], {})
        if "designed" not in gains:  # a failed synthesis: the run fails with it
            continue
        scenario = plan.scenario(point)
        if scenario.run.preflight == "off":
            reports[point.run] = None
            continue
        scale = (plan.synthesis[point.run], repr(scenario.synthesis.gain_scale))
        if scale not in flown:
            flown[scale] = flight_gains(scenario, designed=gains["designed"])[:2]
        Kr, Kc = flown[scale]
        key = loop_key(scenario, Kr, Kc)
        if key not in loops:
            loops[key] = predict_loop(scenario, Kr, Kc)
        report = preflight(scenario, Kr, Kc, loops[key])
        if report.refusal is not None and scenario.run.preflight == "refuse":
            refused.append(f"{_point_label(point)}: {report.refusal}")
        reports[point.run] = report.as_dict()
        warned += [(point, w) for w in report.warnings[:1]]
    log.info("pre-flight: %d point(s), %d distinct loop(s) predicted", len(reports), len(loops))
    if refused:
        more = f" ({len(refused) - 1} more point(s) refused)" if len(refused) > 1 else ""
        raise PreflightRefused(f"{refused[0]}{more}; {FLY_ANYWAY}")
    if warned:
        point, first = warned[0]
        log.warning("%d of %d sweep runs fly with pre-flight warnings (in their run.json), the first: %s: %s",
                    len(warned), len(points), _point_label(point), first)
    return reports


def run_sweep(plan: SweepPlan, *, progress: bool = False,
              on_done: Callable[[int, dict[str, Any]], None] | None = None) -> SweepResult:
    """Run the points of ``plan`` without a complete run directory; ``progress``: a tqdm bar on
    stderr. Ctrl-C / SIGTERM (KeyboardInterrupt): stop submitting, cancel what is pending,
    stop the running workers, write the tables of what is done, and return (``interrupted``).

    Before anything is written, the sweep directory's entries are checked (``runs/`` and the
    lock must be what a sweep makes, else :class:`SweepError`), the gains of the missing points
    are designed and their pre-flight check made (:func:`_preflight`): a refused point raises
    ``PreflightRefused``. A sweep's own file that cannot be written raises
    :class:`~uavform.orchestrator.sweeps.plan.SweepIOError` (what was written is kept)."""
    _check_entries(plan)
    found = _found(plan)
    missing = [p for p in plan.points if p.run not in found or found[p.run] is not None]
    designed = _design(plan, {plan.synthesis[p.run] for p in missing})
    checks = _preflight(plan, missing, designed)
    _make_directory(plan)
    try:
        return _run(plan, progress, on_done, found, designed, checks)
    except OSError as exc:  # the lock, a rename...: a full disk is one line (SweepIOError has no errno)
        if io_errno(exc) is None:
            raise
        raise io_error(plan.directory, exc) from None


def _run(plan: SweepPlan, progress: bool, on_done: Callable[[int, dict[str, Any]], None] | None,
         found: Mapping[int, str | None], designed: dict[str, dict[str, Any]],
         checks: Mapping[int, dict[str, Any] | None]) -> SweepResult:
    """:func:`run_sweep` once the sweep directory exists: under its lock."""
    with exclusive(plan.directory, "sweep", SweepError):
        tables = _Tables(plan)
        todo = _start(plan, tables, found)
        interrupted = False
        stopped = ""
        collect = _Collector(plan, tables, progress and bool(todo), on_done)
        try:
            if todo:
                tasks = _tasks(plan, todo, designed, checks)
                execute = run_on_dask if plan.dask else run_on_processes
                execute(plan, tasks, collect)
        except KeyboardInterrupt:
            interrupted = True
        except ClusterLost as exc:
            stopped = str(exc)
        finally:
            collect.close()
            for point in todo:  # finished by a worker, not yet collected (an interrupt came first)
                if point.run not in tables.rows:
                    collect.adopt(point)
            try:
                tables.write()
            finally:
                _close_cluster(plan)
    if interrupted:  # counted after the runs finished meanwhile were taken
        log.warning("sweep interrupted: %d of %d runs done", len(tables.rows), len(plan.points))
    return _result(plan, tables, interrupted, collect.lost, stopped)


def _close_cluster(plan: SweepPlan) -> None:
    """Close the Dask client (and the local cluster made for ``--dask local``); a client whose
    scheduler went away is closed without waiting for it, its reconnection's log silenced."""
    if plan.client is not None:
        reconnecting = logging.getLogger("distributed.client")
        level = reconnecting.level
        if plan.client.status != "running":
            reconnecting.setLevel(logging.CRITICAL)
        try:
            plan.client.close(timeout=DASK_CLOSE_SECONDS)
        finally:
            reconnecting.setLevel(level)
    if plan.cluster is not None:
        plan.cluster.close()


#: How long closing a Dask client may wait for its scheduler (s).
DASK_CLOSE_SECONDS = 5


def _check_entries(plan: SweepPlan) -> None:
    """``runs/`` a real directory (or absent) and the lock a small regular file (or absent),
    checked with lstat before anything is opened (a FIFO lock would hang its reading)."""
    runs = entry_type(plan.runs_dir)
    if runs not in (None, stat.S_IFDIR):
        raise SweepError(f"{plan.runs_dir}: is {FILE_KINDS.get(runs, 'not a directory')}, not the runs directory a "
                         f"sweep makes; give another --out")
    lock = plan.directory / LOCK_FILE
    kind = entry_type(lock)
    if kind not in (None, stat.S_IFREG) or (kind == stat.S_IFREG and lock.stat().st_size > 4096):
        what = "larger than a lock" if kind == stat.S_IFREG else FILE_KINDS.get(kind, "not a file")
        raise SweepError(f"{lock}: is {what}, not the lock file a sweep writes; remove it if no sweep runs "
                         f"there, or give another --out")


def _found(plan: SweepPlan) -> dict[int, str | None]:
    """The runs with something under their name in ``runs/``: None for a complete run directory
    of the point, else why it is not (it is set aside and the point flown again)."""
    if not plan.runs_dir.is_dir():
        return {}
    try:
        names = {e.name for e in os.scandir(plan.runs_dir)}
    except OSError as exc:
        raise SweepError(f"{plan.runs_dir}: cannot list: {exc.strerror or exc}") from None
    found: dict[int, str | None] = {}
    for point in plan.points:
        if f"{point.run:05d}" in names:
            try:
                found[point.run] = None if read_run(plan, point) is not None else "vanished"
            except InvalidRun as exc:
                found[point.run] = str(exc)
    return found


def _make_directory(plan: SweepPlan) -> None:
    """Create the sweep directory and its ``runs/``: a bad --out (exit 2) or a full disk."""
    try:
        plan.runs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        if exc.errno in IO_ERRNOS - {errno.EROFS}:
            raise io_error(plan.runs_dir, exc) from None
        raise SweepError(f"--out {plan.directory}: cannot create the sweep directory: {exc.strerror or exc}") from None


def _set_aside(plan: SweepPlan, name: str, why: str) -> Path:
    """Rename ``runs/<name>`` (whatever it is: a symlink is moved, not followed) to the first
    free ``runs/.invalid-<name>[-k]``: nothing found is deleted or overwritten."""
    source = plan.runs_dir / name
    for k in range(1, 10_000):
        target = plan.runs_dir / (f".invalid-{name}" if k == 1 else f".invalid-{name}-{k}")
        if os.path.lexists(target):
            continue
        try:
            os.rename(source, target)
        except OSError as exc:
            raise SweepError(f"{source}: {why}, and it cannot be set aside: {exc.strerror or exc}") from None
        return target
    raise SweepError(f"{source}: {why}, and no free name to set it aside")


def _start(plan: SweepPlan, tables: _Tables, found: Mapping[int, str | None]) -> list[Point]:
    """Write ``sweep.json``, drop the runs cut short before (``runs/.work``), set aside what is
    not a point's complete run, take the rows of the runs already done into ``tables`` (written
    at once) and return the points still to run."""
    path = plan.directory / "sweep.json"
    try:
        write_text_atomically(path, json.dumps(normalised_json(plan.description()), indent=2, sort_keys=True) + "\n")
    except OSError as exc:
        raise io_error(path, exc) from None
    _fresh_work(plan)
    todo = []
    for point in plan.points:
        name = f"{point.run:05d}"
        if point.run in found and found[point.run] is not None:
            moved = _set_aside(plan, name, found[point.run])
            log.warning("sweep run %d: runs/%s: %s; moved to runs/%s, the run is flown again", point.run, name,
                        found[point.run], moved.name)
        try:
            row = tables.add(point) if point.run in found else None
        except InvalidRun as exc:  # changed since it was looked at
            _set_aside(plan, name, str(exc))
            row = None
        if row is None:
            todo.append(point)
    if tables.rows:
        log.info("resuming %s: %d of %d runs done", plan.directory, len(tables.rows), len(plan.points))
    tables.write()
    return todo


def _fresh_work(plan: SweepPlan) -> None:
    """An empty ``runs/.work`` of this file system: runs cut short before are removed; anything
    else there (a symlink, perhaps to another file system, where a finished run could not be
    renamed into ``runs/``) is set aside."""
    work = plan.runs_dir / WORK_DIR
    kind = entry_type(work)
    if kind == stat.S_IFDIR:
        shutil.rmtree(work, ignore_errors=True)  # runs cut short before: run again
    elif kind is not None:
        moved = _set_aside(plan, WORK_DIR, "not a directory")
        log.warning("%s: is %s, not the sweep's work directory; moved to runs/%s", work,
                    FILE_KINDS.get(kind, "not a directory"), moved.name)
    try:
        work.mkdir(exist_ok=True)
    except OSError as exc:
        raise io_error(work, exc) from None
    if entry_type(work) != stat.S_IFDIR or os.stat(work).st_dev != os.stat(plan.runs_dir).st_dev:
        raise SweepError(f"{work}: not a directory of {plan.runs_dir}'s file system (the runs could not be "
                         f"renamed into place); remove it")


def _tasks(plan: SweepPlan, todo: list[Point], designed: dict[str, dict[str, Any]],
           checks: Mapping[int, dict[str, Any] | None]) -> Iterator[dict[str, Any]]:
    """One task per point of ``todo`` (:func:`~uavform.orchestrator.sweeps.worker.execute_run`),
    made as it is submitted, after the FMU is built (once, here, before the workers look it
    up), with the scenario's text the plan validated (the file may change meanwhile), the gains
    of its synthesis input (``designed``, :func:`_design`) and its
    pre-flight report (``checks``, :func:`_preflight`; a point without one is checked by its
    worker)."""
    from uavform.plant.fmu_build import cached_fmu
    from uavform.plant.tiltrotor_fmu import tiltrotor_spec

    cached_fmu(tiltrotor_spec())
    if late := {plan.synthesis[p.run] for p in todo} - set(designed):  # missing points that appeared since
        designed = {**designed, **_design(plan, late)}
    text = None if plan.source is None or plan.variants is None else plan.variants.text  # the text validated
    return ({"run": p.run, "source": None if plan.source is None else str(plan.source), "scenario_text": text,
             "overrides": plan.overrides_of(p), "runs_dir": str(plan.runs_dir),
             "keep": kept_files(keep_runs=plan.keep_runs,
                                log_rate=p.overrides.get(LOG_RATE_KEY, plan.base.run.log_rate)),
             "preflight": checks.get(p.run), **designed[plan.synthesis[p.run]]} for p in todo)


class _Collector:
    """Called with each task's result as it finishes: its row into the tables (rewritten), the
    progress bar, ``on_done(run, row)``; a run without a row is noted in :attr:`lost`."""

    def __init__(self, plan: SweepPlan, tables: _Tables, progress: bool,
                 on_done: Callable[[int, dict[str, Any]], None] | None) -> None:
        self.plan, self.tables, self.on_done = plan, tables, on_done
        self.counts = {"failed": 0, "diverged": 0}
        self.lost: dict[int, tuple[str, bool]] = {}
        self.bar = None
        if progress:
            from tqdm import tqdm

            self.bar = tqdm(total=len(plan.points), initial=len(tables.rows), unit="run", desc="sweep")

    def __call__(self, result: dict[str, Any]) -> None:
        run = int(result["run"])
        if result["status"] == "interrupted":
            return
        if result["status"] == "lost":
            self.lost[run] = (str(result.get("message", "not kept")), bool(result.get("io")))
            return
        try:
            row = self.tables.add(self.plan.points[run])
        except InvalidRun as exc:
            row, why = None, f"runs/{run:05d}: {exc}"
        else:
            why = f"runs/{run:05d}: missing after its run"
        if row is None:
            log.warning("sweep run %d not kept: %s", run, why)
            self.lost[run] = (why, False)
            return
        self.tables.write_due()
        if row["status"] in self.counts:
            self.counts[row["status"]] += 1
        if self.bar is not None:
            self.bar.set_postfix(done=len(self.tables.rows), failed=self.counts["failed"],
                                 diverged=self.counts["diverged"])
            self.bar.update(1)
        if self.on_done is not None:
            self.on_done(run, row)

    def adopt(self, point: Point) -> None:
        """Take the row of a run that a worker finished but that was not collected (an
        interrupt came first), if its directory is complete."""
        try:
            self.tables.add(point)
        except InvalidRun:
            pass

    def close(self) -> None:
        """Close the progress bar."""
        if self.bar is not None:
            self.bar.close()


def _result(plan: SweepPlan, tables: _Tables, interrupted: bool,
            lost: Mapping[int, tuple[str, bool]], stopped: str = "") -> SweepResult:
    """The sweep's outcome from its tables' rows; the points without a row of a sweep neither
    interrupted nor ``stopped`` (its cluster lost) are lost (with why, when known)."""
    statuses: dict[str, int] = {}
    verdicts: dict[str, int] = {}
    converged = 0
    for row, _ in tables.rows.values():
        statuses[row["status"]] = statuses.get(row["status"], 0) + 1
        verdicts[row["verdict"]] = verdicts.get(row["verdict"], 0) + 1
        converged += bool(row["converged"])
    missing: dict[int, str] = {}
    io = False
    if not interrupted and not stopped:
        for point in plan.points:
            if point.run not in tables.rows:
                why, by_io = lost.get(point.run, ("its run was not kept", False))
                missing[point.run] = why
                io = io or by_io
    return SweepResult(plan.directory, len(plan.points), len(tables.rows), statuses, converged, interrupted,
                       missing, io, verdicts, stopped)
