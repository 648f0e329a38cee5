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
so a resumed sweep skips exactly the runs whose directory exists. ``summary.csv`` (one row
per run, :mod:`uavform.orchestrator.sweeps.rows`) and ``timings.csv`` are rebuilt from the
run directories, in run order, whenever a run finishes. The format: docs/sweeps.md.
"""

from __future__ import annotations

import json
import logging
import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavform.atomic_files import write_text_atomically
from uavform.orchestrator.cosim.gains import design_gains, flight_gains
from uavform.orchestrator.runs.csv_files import FLOAT_FORMAT
from uavform.orchestrator.runs.files import RESULT_FILES
from uavform.orchestrator.runs.ownership import exclusive
from uavform.orchestrator.scenario import load_scenario
from uavform.orchestrator.scenario.errors import toml_literal
from uavform.orchestrator.sweeps.executors import run_on_dask, run_on_processes
from uavform.orchestrator.sweeps.plan import SweepError, SweepPlan, normalised_json
from uavform.orchestrator.sweeps.rows import failed_row, sweep_columns, sweep_row
from uavform.orchestrator.sweeps.spec import Point
from uavform.orchestrator.sweeps.worker import TIMING_FILE, WORK_DIR

log = logging.getLogger(__name__)

TIMING_COLUMNS = ("run", "wall_seconds", "flight_wall_seconds", "worker")
#: The key whose value (a point's own, else the base scenario's) decides whether a run keeps
#: its trajectories.csv.
LOG_RATE_KEY = "run.log_rate"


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

    @property
    def line(self) -> str:
        """One line: ``75 of 75 runs: 60 converged, 10 not converged, 4 diverged, 1 failed: <dir>``
        (not converged: completed, but not by the verdict)."""
        c = dict(self.statuses)
        parts = [f"{self.converged} converged", f"{c.get('completed', 0) - self.converged} not converged"]
        parts += [f"{c[s]} {s}" for s in ("diverged", "interrupted", "failed") if c.get(s)]
        head = f"{self.done} of {self.runs} runs" + (" (interrupted; rerun the same command to resume)"
                                                      if self.interrupted else "")
        return f"{head}: {', '.join(parts)}: {self.directory}"


def _row(point: Point, run_dir: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The summary.csv and timings.csv rows of a finished run, from its files."""
    meta = json.loads((run_dir / "run.json").read_text(encoding="utf-8"))
    try:
        timing = json.loads((run_dir / TIMING_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        timing = {}
    overrides = dict(point.overrides)
    if meta["status"] == "failed":
        row = failed_row(point.run, overrides, point.seed, meta.get("message", "failed"))
    else:
        row = sweep_row(point.run, overrides, point.seed, pd.read_csv(run_dir / "summary.csv"), meta)
    times = {"run": point.run, "wall_seconds": timing.get("wall_seconds", np.nan),
             "flight_wall_seconds": meta.get("flight_wall_seconds", np.nan), "worker": timing.get("worker", "")}
    return row, times


def _cell(value: Any) -> Any:
    """A swept value in summary.csv: scalars as they are, arrays and tables as TOML literals."""
    return toml_literal(value) if isinstance(value, (list, dict)) else value


class _Tables:
    """summary.csv and timings.csv of the runs finished so far, rewritten atomically."""

    def __init__(self, plan: SweepPlan) -> None:
        self.plan = plan
        self.rows: dict[int, tuple[dict[str, Any], dict[str, Any]]] = {}

    def add(self, point: Point) -> dict[str, Any]:
        self.rows[point.run] = _row(point, self.plan.runs_dir / f"{point.run:05d}")
        return self.rows[point.run][0]

    def write(self) -> None:
        order = sorted(self.rows)
        keys = self.plan.spec.keys
        summary = pd.DataFrame([{k: _cell(v) if k in keys else v for k, v in self.rows[r][0].items()}
                                for r in order], columns=sweep_columns(keys))
        timings = pd.DataFrame([self.rows[r][1] for r in order], columns=list(TIMING_COLUMNS))
        for name, frame in (("summary.csv", summary), ("timings.csv", timings)):
            write_text_atomically(self.plan.directory / name,
                          frame.to_csv(index=False, float_format=FLOAT_FORMAT, lineterminator="\n"))


def kept_files(*, keep_runs: bool, log_rate: float | None) -> list[str]:
    """The files a sweep's run keeps (:data:`~uavform.orchestrator.runs.files.RESULT_FILES`):
    with ``--keep-runs`` every file a run may leave out but those a sweep shares (the FMU);
    otherwise ``trajectories.csv`` when ``run.log_rate`` (Hz) is set, else none."""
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
            Kr, Kc, info = design_gains(load_scenario(plan.source, plan.overrides_of(point)))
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
    "refuse"``), before anything is written."""
    from uavform.orchestrator.analysis.preflight import FLY_ANYWAY, PreflightRefused, loop_key, predict_loop, preflight

    loops: dict[str, Any] = {}
    reports: dict[int, dict[str, Any] | None] = {}
    refused: list[str] = []
    warned: list[tuple[Point, str]] = []
    for point in points:
        gains = designed.get(plan.synthesis[point.run], {})
        if "designed" not in gains:  # a failed synthesis: the run fails with it
            continue
        scenario = load_scenario(plan.source, plan.overrides_of(point))
        if scenario.run.preflight == "off":
            reports[point.run] = None
            continue
        Kr, Kc, _ = flight_gains(scenario, designed=gains["designed"])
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
    """Run the points of ``plan`` whose run directory is missing; ``progress``: a tqdm bar on
    stderr. Ctrl-C / SIGTERM (KeyboardInterrupt): stop submitting, cancel what is pending,
    stop the running workers, write the tables of what is done, and return (``interrupted``).

    Before anything is written, the gains of the missing points are designed and their
    pre-flight check made (:func:`_preflight`): a refused point raises ``PreflightRefused``."""
    missing = [p for p in plan.points if not (plan.runs_dir / f"{p.run:05d}").is_dir()]
    designed = _design(plan, {plan.synthesis[p.run] for p in missing})
    checks = _preflight(plan, missing, designed)
    plan.runs_dir.mkdir(parents=True, exist_ok=True)
    with exclusive(plan.directory, "sweep", SweepError):
        tables = _Tables(plan)
        todo = _start(plan, tables)
        interrupted = False
        collect = None
        try:
            if todo:
                tasks = _tasks(plan, todo, designed, checks)
                collect = _Collector(plan, tables, progress, on_done)
                execute = run_on_dask if plan.dask else run_on_processes
                execute(plan, tasks, collect)
        except KeyboardInterrupt:
            interrupted = True
            log.warning("sweep interrupted: %d of %d runs done", len(tables.rows), len(plan.points))
        finally:
            if collect is not None:
                collect.close()
            for point in todo:  # finished by a worker, not yet collected (an interrupt came first)
                if point.run not in tables.rows and (plan.runs_dir / f"{point.run:05d}").is_dir():
                    tables.add(point)
            tables.write()
            if plan.client is not None:
                plan.client.close()
            if plan.cluster is not None:
                plan.cluster.close()
    return _result(plan, tables, interrupted)


def _start(plan: SweepPlan, tables: _Tables) -> list[Point]:
    """Write ``sweep.json``, drop the runs cut short before, take the rows of the runs already
    done into ``tables`` (written at once) and return the points still to run."""
    write_text_atomically(plan.directory / "sweep.json",
                          json.dumps(normalised_json(plan.description()), indent=2, sort_keys=True) + "\n")
    shutil.rmtree(plan.runs_dir / WORK_DIR, ignore_errors=True)  # runs cut short before: run again
    todo = []
    for point in plan.points:
        if (plan.runs_dir / f"{point.run:05d}").is_dir():
            tables.add(point)
        else:
            todo.append(point)
    if tables.rows:
        log.info("resuming %s: %d of %d runs done", plan.directory, len(tables.rows), len(plan.points))
    tables.write()
    return todo


def _tasks(plan: SweepPlan, todo: list[Point], designed: dict[str, dict[str, Any]],
           checks: Mapping[int, dict[str, Any] | None]) -> list[dict[str, Any]]:
    """One task per point of ``todo`` (:func:`~uavform.orchestrator.sweeps.worker.execute_run`),
    after the FMU is built (once, here, before the workers look it up), with the gains of its
    synthesis input (``designed``, :func:`_design`) and its pre-flight report (``checks``,
    :func:`_preflight`; a point without one is checked by its worker)."""
    from uavform.plant.fmu_build import cached_fmu
    from uavform.plant.tiltrotor_fmu import tiltrotor_spec

    cached_fmu(tiltrotor_spec())
    if late := {plan.synthesis[p.run] for p in todo} - set(designed):  # missing points that appeared since
        designed = {**designed, **_design(plan, late)}
    return [{"run": p.run, "source": None if plan.source is None else str(plan.source),
             "overrides": plan.overrides_of(p), "runs_dir": str(plan.runs_dir),
             "keep": kept_files(keep_runs=plan.keep_runs,
                                log_rate=p.overrides.get(LOG_RATE_KEY, plan.base.run.log_rate)),
             "preflight": checks.get(p.run), **designed[plan.synthesis[p.run]]} for p in todo]


class _Collector:
    """Called with each task's result as it finishes: its row into the tables (rewritten), the
    progress bar, ``on_done(run, row)``."""

    def __init__(self, plan: SweepPlan, tables: _Tables, progress: bool,
                 on_done: Callable[[int, dict[str, Any]], None] | None) -> None:
        self.plan, self.tables, self.on_done = plan, tables, on_done
        self.counts = {"failed": 0, "diverged": 0}
        self.bar = None
        if progress:
            from tqdm import tqdm

            self.bar = tqdm(total=len(plan.points), initial=len(tables.rows), unit="run", desc="sweep")

    def __call__(self, result: dict[str, Any]) -> None:
        run = int(result["run"])
        if result["status"] == "interrupted" or not (self.plan.runs_dir / f"{run:05d}").is_dir():
            return
        row = self.tables.add(self.plan.points[run])
        self.tables.write()
        if row["status"] in self.counts:
            self.counts[row["status"]] += 1
        if self.bar is not None:
            self.bar.set_postfix(done=len(self.tables.rows), failed=self.counts["failed"],
                                 diverged=self.counts["diverged"])
            self.bar.update(1)
        if self.on_done is not None:
            self.on_done(run, row)

    def close(self) -> None:
        """Close the progress bar."""
        if self.bar is not None:
            self.bar.close()


def _result(plan: SweepPlan, tables: _Tables, interrupted: bool) -> SweepResult:
    """The sweep's outcome from its tables' rows."""
    statuses: dict[str, int] = {}
    converged = 0
    for row, _ in tables.rows.values():
        statuses[row["status"]] = statuses.get(row["status"], 0) + 1
        converged += bool(row["converged"])
    return SweepResult(plan.directory, len(plan.points), len(tables.rows), statuses, converged, interrupted)
