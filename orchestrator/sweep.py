"""Sweeps: many full co-simulations of one scenario over a grid of keys and seeds.

:func:`plan_sweep` validates every point (``load_scenario`` with its overrides, the same
validation as ``--set``) and, for Dask, connects to the cluster, before anything runs;
:func:`run_sweep` designs the gains once per distinct synthesis input
(:func:`uavform.orchestrator.run.synthesis_key`), then runs the missing points on local
worker processes (``concurrent.futures.ProcessPoolExecutor``, forkserver) or on a Dask
cluster, each with :func:`uavform.orchestrator.run.run_scenario`, the code of ``uavform run``.
Each run is written under ``runs/.work/`` and renamed to ``runs/<run:05d>`` when complete,
so a resumed sweep skips exactly the runs whose directory exists. ``summary.csv`` (one row
per run, :mod:`uavform.orchestrator.sweep_format`) and ``timings.csv`` are rebuilt from the
run directories, in run order, whenever a run finishes. The format: docs/sweeps.md.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import shutil
import signal
import socket
import time
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavform.atomic_files import write_atomically
from uavform.orchestrator.provenance import source_revision, versions
from uavform.orchestrator.results import FLOAT_FORMAT, RunDirectory
from uavform.orchestrator.run import RUN_FILES, design_gains, plain_data, run_scenario, synthesis_key
from uavform.orchestrator.scenario import Scenario, load_scenario
from uavform.orchestrator.scenario.errors import toml_literal
from uavform.orchestrator.scenario.schema import NAME, NAME_RULE
from uavform.orchestrator.sweep_format import failed_row, sweep_columns, sweep_row
from uavform.orchestrator.sweep_spec import Point, SweepSpec

__all__ = ["SweepError", "SweepPlan", "SweepResult", "execute_run", "plan_sweep", "run_sweep", "sweep_figures"]

log = logging.getLogger(__name__)

#: Where runs are written before they are renamed into ``runs/`` (complete or not at all).
WORK_DIR = ".work"
#: Written into each run directory last: the run's wall time and its worker.
TIMING_FILE = "timing.json"
#: How long ``--dask ADDRESS`` may take to connect (s).
DASK_CONNECT_TIMEOUT = 3.0
TIMING_COLUMNS = ("run", "wall_seconds", "flight_wall_seconds", "worker")


class SweepError(ValueError):
    """A sweep that cannot start (one-line message): a bad point, output directory or cluster."""


@dataclass
class SweepPlan:
    """A validated sweep: the scenario file (None: the paper's), the base scenario, the spec,
    every point's synthesis key, the sweep directory and the backend (``workers``; ``dask``:
    None for local processes, an address or ``"local"``)."""

    source: Path | None
    base: Scenario
    spec: SweepSpec
    points: list[Point]
    synthesis: dict[int, str]
    representative: dict[str, int]
    directory: Path
    resumed: bool
    workers: int
    dask: str | None
    keep_runs: bool
    fixed: Mapping[str, str] = field(default_factory=dict)
    """``--set`` overrides (key -> TOML value text) applied to every point; no swept key among them."""
    client: Any = field(default=None, repr=False)
    cluster: Any = field(default=None, repr=False)

    @property
    def runs_dir(self) -> Path:
        return self.directory / "runs"

    def overrides_of(self, point: Point) -> dict[str, str]:
        """Every override of ``point``'s run: the fixed ones, then its swept values."""
        return {**self.fixed, **point.override_texts()}

    def description(self) -> dict[str, Any]:
        """``sweep.json``."""
        return {"label": self.directory.name, "scenario": plain_data(self.base), "set": dict(self.fixed),
                "axes": [a.as_dict() for a in self.spec.axes], "seeds": list(self.spec.seeds),
                "runs": len(self.points), "points": [p.as_dict() for p in self.points],
                "versions": versions(), "git": source_revision(), "workers": self.workers,
                "backend": "dask" if self.dask else "processes"}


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


def _json(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8"))


def _atomic_write(path: Path, text: str) -> None:
    write_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _normalised(data: Any) -> Any:
    return json.loads(json.dumps(data, default=str))


def _sweep_directory(base: Scenario, out: str | Path | None, label: str | None) -> tuple[Path, bool]:
    """``(directory, resumed)``: ``--out DIR`` holding a sweep.json is that sweep; else
    ``DIR/<label>`` (resumed if it holds one); without ``--out``, a new ``results/<label>``
    (suffix -2, -3 ... if taken)."""
    name = label or f"{base.name}-sweep"
    if NAME.fullmatch(name) is None or name.startswith("."):
        raise SweepError(f"--name: must be {NAME_RULE}, got {name!r}")
    if out is not None:
        root = Path(out)
        if (root / "sweep.json").is_file():
            return root, True
        return root / name, (root / name / "sweep.json").is_file()
    root = Path("results")
    for k in range(1, 10_000):
        candidate = root / (name if k == 1 else f"{name}-{k}")
        if not candidate.exists():
            return candidate, False
    raise SweepError(f"{root}: no free sweep directory name for {name!r}")


def plan_sweep(source: Path | None, spec: SweepSpec, *, out: str | Path | None = None, label: str | None = None,
               workers: int | None = None, dask: str | None = None, keep_runs: bool = False,
               fixed: Mapping[str, str] | None = None) -> SweepPlan:
    """Validate every point of ``spec`` on the scenario ``source`` (with the ``fixed``
    overrides, key -> TOML value text, applied to every point) and prepare the sweep
    directory; connect to Dask if asked. Raises :class:`SweepError` or ``ScenarioError`` (one
    line) before anything runs."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SweepError(f"--workers: must be an integer >= 1, got {workers!r}")
    workers = workers or os.cpu_count() or 1
    fixed = dict(fixed or {})
    if both := sorted(set(fixed) & {k for axis in spec.axes for k in axis.keys}):
        raise SweepError(f"--set {both[0]}: the key is also swept; set it in one place")
    base = load_scenario(source, fixed)
    points = spec.points
    synthesis: dict[int, str] = {}
    representative: dict[str, int] = {}
    for point in points:
        try:
            scenario = load_scenario(source, {**fixed, **point.override_texts()})
        except ValueError as exc:  # ScenarioError: the scenario's own message, naming the key
            shown = ", ".join(f"{k}={toml_literal(v)}" for k, v in point.overrides.items())
            raise type(exc)(f"{exc} (sweep run {point.run}: {shown}, seed {point.seed})") from None
        key = synthesis_key(scenario)
        synthesis[point.run] = key
        representative.setdefault(key, point.run)
    directory, resumed = _sweep_directory(base, out, label)
    plan = SweepPlan(source, base, spec, points, synthesis, representative, directory, resumed, workers, dask,
                     keep_runs, fixed)
    if resumed:
        _check_resumable(plan)
    if dask is not None:
        plan.client, plan.cluster = _dask_client(dask, workers)
    return plan


def _check_resumable(plan: SweepPlan) -> None:
    try:
        before = _json(plan.directory / "sweep.json")
    except (OSError, ValueError) as exc:
        raise SweepError(f"{plan.directory}: unreadable sweep.json: {exc}") from None
    now = _normalised(plan.description())
    differ = [k for k in ("axes", "seeds", "scenario") if before.get(k) != now[k]]
    if differ:
        what = {"axes": "the grid", "seeds": "the seeds", "scenario": "the base scenario"}
        raise SweepError(f"{plan.directory}: holds another sweep ({', '.join(what[k] for k in differ)} "
                         f"differ); resume it with its own grid, or give another --out")


def _dask_client(address: str, workers: int) -> tuple[Any, Any]:
    """A Dask ``Client`` on ``address``, or on a new ``LocalCluster`` for ``"local"``."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise SweepError("--dask needs dask.distributed, which is not installed: install uavform[cluster] "
                         "(pip install 'uavform[cluster]')") from None
    if address == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        return Client(cluster), cluster
    try:
        return Client(address, timeout=DASK_CONNECT_TIMEOUT), None
    except (OSError, TimeoutError, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise SweepError(f"--dask {address}: cannot reach the Dask scheduler within "
                         f"{DASK_CONNECT_TIMEOUT:g} s: {first}") from None


# --- the worker side ------------------------------------------------------------------------

_FMU: list[Path] = []  # this process's plant FMU (from the on-disk cache, keyed by hash), once


def _worker_fmu() -> Path:
    if not _FMU:
        from uavform.plant.fmu_build import cached_fmu
        from uavform.plant.tiltrotor_fmu import tiltrotor_spec

        _FMU.append(cached_fmu(tiltrotor_spec()))
    return _FMU[0]


def _init_worker() -> None:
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
    ``runs_dir``, ``designed`` ((Kr, Kc, info) as lists), ``keep`` (files to keep). A run that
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
        outcome = run_scenario(scenario, work, designed=(np.asarray(Kr), np.asarray(Kc), info), figures=False,
                               keep=task["keep"], name=name, fmu=_worker_fmu())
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
    _atomic_write(path / TIMING_FILE, json.dumps({"wall_seconds": time.perf_counter() - started,
                                                  "worker": _worker_name()}) + "\n")
    try:
        os.rename(path, runs_dir / name)
    except OSError:  # another process finished this run meanwhile: keep the first
        shutil.rmtree(path, ignore_errors=True)
    return {"run": run, "status": status}


# --- the parent side ------------------------------------------------------------------------


def _row(point: Point, run_dir: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The summary.csv and timings.csv rows of a finished run, from its files."""
    meta = _json(run_dir / "run.json")
    try:
        timing = _json(run_dir / TIMING_FILE)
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
            _atomic_write(self.plan.directory / name,
                          frame.to_csv(index=False, float_format=FLOAT_FORMAT, lineterminator="\n"))


@contextmanager
def _locked(directory: Path) -> Iterator[None]:
    """One sweep at a time in ``directory`` (a lock file with the owner's pid and host)."""
    lock = directory / ".lock"
    me = {"pid": os.getpid(), "host": socket.gethostname()}
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            break
        except FileExistsError:
            try:
                owner = _json(lock)
                alive = owner["host"] == me["host"] and _alive(int(owner["pid"]))
            except (OSError, ValueError, KeyError, TypeError):
                alive = False
            if alive:
                raise SweepError(f"{directory}: another sweep is running in it (pid {owner['pid']})") from None
            lock.unlink(missing_ok=True)
    else:
        raise SweepError(f"{directory}: cannot take the sweep lock {lock}")
    with os.fdopen(fd, "w") as fh:
        fh.write(json.dumps(me) + "\n")
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _kept_files(plan: SweepPlan) -> list[str]:
    if plan.keep_runs:
        return [f for f in RUN_FILES if f != "TiltRotorUAV.fmu"]
    return ["trajectories.csv"] if plan.base.run.log_rate is not None else []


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


def run_sweep(plan: SweepPlan, *, progress: bool = False,
              on_done: Callable[[int, dict[str, Any]], None] | None = None) -> SweepResult:
    """Run the points of ``plan`` whose run directory is missing; ``progress``: a tqdm bar on
    stderr. Ctrl-C / SIGTERM (KeyboardInterrupt): stop submitting, cancel what is pending,
    stop the running workers, write the tables of what is done, and return (``interrupted``)."""
    from uavform.plant.fmu_build import cached_fmu
    from uavform.plant.tiltrotor_fmu import tiltrotor_spec

    runs_dir = plan.runs_dir
    runs_dir.mkdir(parents=True, exist_ok=True)
    with _locked(plan.directory):
        _atomic_write(plan.directory / "sweep.json", json.dumps(_normalised(plan.description()), indent=2,
                                                                sort_keys=True) + "\n")
        shutil.rmtree(runs_dir / WORK_DIR, ignore_errors=True)  # runs cut short before: run again
        tables = _Tables(plan)
        todo = []
        for point in plan.points:
            if (runs_dir / f"{point.run:05d}").is_dir():
                tables.add(point)
            else:
                todo.append(point)
        if tables.rows:
            log.info("resuming %s: %d of %d runs done", plan.directory, len(tables.rows), len(plan.points))
        tables.write()
        interrupted = False
        bar = None
        try:
            if todo:
                cached_fmu(tiltrotor_spec())  # built once here, before the workers look it up
                designed = _design(plan, {plan.synthesis[p.run] for p in todo})
                keep = _kept_files(plan)
                tasks = [{"run": p.run, "source": None if plan.source is None else str(plan.source),
                          "overrides": plan.overrides_of(p), "runs_dir": str(runs_dir), "keep": keep,
                          **designed[plan.synthesis[p.run]]} for p in todo]
                if progress:
                    from tqdm import tqdm

                    bar = tqdm(total=len(plan.points), initial=len(tables.rows), unit="run", desc="sweep")
                counts = {"failed": 0, "diverged": 0}

                def finished(result: dict[str, Any]) -> None:
                    run = int(result["run"])
                    if result["status"] == "interrupted" or not (runs_dir / f"{run:05d}").is_dir():
                        return
                    row = tables.add(plan.points[run])
                    tables.write()
                    if row["status"] in counts:
                        counts[row["status"]] += 1
                    if bar is not None:
                        bar.set_postfix(done=len(tables.rows), failed=counts["failed"], diverged=counts["diverged"])
                        bar.update(1)
                    if on_done is not None:
                        on_done(run, row)

                execute = _run_on_dask if plan.dask else _run_on_processes
                execute(plan, tasks, finished)
        except KeyboardInterrupt:
            interrupted = True
            log.warning("sweep interrupted: %d of %d runs done", len(tables.rows), len(plan.points))
        finally:
            if bar is not None:
                bar.close()
            for point in todo:  # finished by a worker, not yet collected (an interrupt came first)
                if point.run not in tables.rows and (runs_dir / f"{point.run:05d}").is_dir():
                    tables.add(point)
            tables.write()
            if plan.client is not None:
                plan.client.close()
            if plan.cluster is not None:
                plan.cluster.close()
    statuses: dict[str, int] = {}
    converged = 0
    for row, _ in tables.rows.values():
        statuses[row["status"]] = statuses.get(row["status"], 0) + 1
        converged += bool(row["converged"])
    return SweepResult(plan.directory, len(plan.points), len(tables.rows), statuses, converged, interrupted)


def _run_on_processes(plan: SweepPlan, tasks: list[dict[str, Any]],
                      finished: Callable[[dict[str, Any]], None]) -> None:
    """``tasks`` on ``plan.workers`` local processes (forkserver: safe under threads and pytest)."""
    context = multiprocessing.get_context("forkserver" if "forkserver" in multiprocessing.get_all_start_methods()
                                          else "spawn")
    pool = ProcessPoolExecutor(max_workers=min(plan.workers, len(tasks)), mp_context=context,
                               initializer=_init_worker)
    pending: set[Future[dict[str, Any]]] = set()
    try:
        pending = {pool.submit(execute_run, task) for task in tasks}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                finished(future.result())
    except BaseException:
        for future in pending:
            future.cancel()
        processes = list(getattr(pool, "_processes", {}).values())  # running runs: stopped, redone on resume
        for process in processes:
            if process.is_alive():
                process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.join(timeout=10)
        raise
    pool.shutdown(wait=True)


def _run_on_dask(plan: SweepPlan, tasks: list[dict[str, Any]], finished: Callable[[dict[str, Any]], None]) -> None:
    """``tasks`` on the Dask cluster of ``plan.client``, one task per run."""
    from distributed import as_completed

    client = plan.client
    futures = [client.submit(execute_run, task, key=f"uavform-sweep-run-{task['run']}-{os.getpid()}", pure=False)
               for task in tasks]
    try:
        for future in as_completed(futures):
            finished(future.result())
    except BaseException:
        client.cancel(futures, force=True)
        raise


def sweep_figures(plan: SweepPlan) -> list[Path]:
    """The sweep's figures (``analysis_plots.plot_sweep``), after it ran. When a delay is swept
    (a key whose last part is ``delay``), first the prediction for the scenario of its first
    point, the delay margins of the ideal and the measured plant and the steady lag per second
    of delay (``uavform margin``), into ``prediction.json``, so that the figures draw it in.
    Link impairments do not enter the prediction; another swept key that does (gains, the
    plant) is taken at its first value. A prediction that cannot be made (e.g. an infeasible
    synthesis) is logged and left out."""
    from uavform.orchestrator.analysis import PREDICTION_FILE
    from uavform.orchestrator.analysis_plots import plot_sweep
    from uavform.orchestrator.margin_report import margin_report

    if any(key.split(".")[-1] == "delay" for axis in plan.spec.axes for key in axis.keys):
        try:
            first = load_scenario(plan.source, plan.overrides_of(plan.points[0]))
            report = margin_report(first, ("ideal", "measured"))
        except Exception as exc:  # noqa: BLE001 - the figures do without the prediction
            log.warning("%s: no delay prediction for the figures: %s", plan.directory, exc)
        else:
            _atomic_write(plan.directory / PREDICTION_FILE,
                          json.dumps(report.prediction(), indent=2, sort_keys=True) + "\n")
    return plot_sweep(plan.directory)
