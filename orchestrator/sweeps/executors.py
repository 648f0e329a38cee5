"""Where a sweep's runs execute: local worker processes or a Dask cluster.
"""

from __future__ import annotations

import hashlib
import itertools
import logging
import math
import multiprocessing
import os
import signal
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from uavform.orchestrator.sweeps.plan import SweepError, SweepPlan
from uavform.orchestrator.sweeps.remote import REFUSED, fly_on_worker, remove_stale_run_dirs, write_run
from uavform.orchestrator.sweeps.worker import WORK_DIR, clear_work, execute_run, flying_pid, init_worker

log = logging.getLogger(__name__)

#: The module a local worker runs (preloaded by the forkserver).
WORKER_MODULE = execute_run.__module__


#: Tasks handed out per worker ahead of the results collected: enough that no worker waits for
#: its next task, few enough that the client holds a bounded number of tasks (and Dask futures)
#: whatever the size of the campaign: the others are made when they are submitted.
TASKS_PER_WORKER = 2

#: A run whose local worker process dies while flying it (SIGKILL, the OOM killer, a crash) is
#: flown again on a new worker up to this many times in all, then it is lost (as Dask's default
#: ``distributed.scheduler.allowed-failures``, 3, does for a Dask worker that dies).
MAX_WORKER_DEATHS = 3


class ClusterLost(Exception):
    """The Dask scheduler went away mid-sweep (one-line message): the runs written are kept, the
    same command resumes."""


def run_on_processes(plan: SweepPlan, tasks: Iterable[dict[str, Any]],
                     finished: Callable[[dict[str, Any]], None]) -> None:
    """``tasks`` on ``plan.workers`` local processes (forkserver: safe under threads and pytest),
    at most :data:`TASKS_PER_WORKER` per worker submitted at a time.

    A worker process that dies (SIGKILL) breaks Python's pool: every task in it fails. Then the
    runs renamed into place meanwhile are taken, the others are submitted again to a new pool,
    and a run whose own worker died (its ``.pid`` marker names a process that did not end by
    the pool's SIGTERM) counts a death: at :data:`MAX_WORKER_DEATHS` it is lost."""
    context = multiprocessing.get_context("forkserver" if "forkserver" in multiprocessing.get_all_start_methods()
                                          else "spawn")
    if context.get_start_method() == "forkserver":
        # The forkserver imports the worker's modules (numpy, casadi, fmpy, the run's code: about
        # 1.7 s of CPU) once, and every worker forks with them loaded, instead of each worker
        # importing them again; the forkserver lives as long as this process, so the sweeps a
        # process runs after its first start their workers without importing anything. Takes
        # effect when the forkserver starts (the first sweep of the process).
        context.set_forkserver_preload([WORKER_MODULE])
    queue = _Queue(tasks)
    deaths: dict[int, int] = {}
    while True:
        pool = ProcessPoolExecutor(max_workers=plan.workers, mp_context=context,
                                   initializer=init_worker, initargs=(os.getpid(),))
        broken = _fly_on_pool(pool, plan.workers * TASKS_PER_WORKER, queue, finished)
        if not broken:
            pool.shutdown(wait=True)
            return
        _recover(plan.runs_dir, broken, _exit_codes(pool), deaths, queue, finished)
        pool.shutdown(wait=True, cancel_futures=True)


class _Queue:
    """The tasks still to submit: those given back (a broken pool's), then the rest of ``tasks``
    (made as they are taken)."""

    def __init__(self, tasks: Iterable[dict[str, Any]]) -> None:
        self.again: deque[dict[str, Any]] = deque()
        self.rest = iter(tasks)

    def pop(self) -> dict[str, Any] | None:
        """The next task, None when there is none."""
        return self.again.popleft() if self.again else next(self.rest, None)


def _fly_on_pool(pool: ProcessPoolExecutor, window: int, queue: _Queue,
                 finished: Callable[[dict[str, Any]], None]) -> list[dict[str, Any]]:
    """Submit from ``queue`` to ``pool``, ``window`` tasks at most at a time, until it is empty;
    ``finished`` with each result. Returns the tasks of a pool that broke (a worker died), []
    when every task ended. Ctrl-C (any BaseException): the running runs are stopped (redone on
    resume) and the exception propagates."""
    pending: dict[Future[dict[str, Any]], dict[str, Any]] = {}
    try:
        broken: list[dict[str, Any]] = []
        while True:
            while not broken and len(pending) < window and (task := queue.pop()) is not None:
                try:
                    pending[pool.submit(execute_run, task)] = task
                except BrokenProcessPool:
                    broken.append(task)
            if not pending:
                return broken
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                task = pending.pop(future)
                if isinstance(future.exception(), BrokenProcessPool):
                    broken.append(task)
                else:
                    finished(_result(future, int(task["run"])))
    except BaseException:
        for future in pending:
            future.cancel()
        # the running runs: stopped, redone on resume
        processes = list((getattr(pool, "_processes", None) or {}).values())
        for process in processes:
            if process.is_alive():
                process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.join(timeout=10)
        raise


def _exit_codes(pool: ProcessPoolExecutor) -> dict[int, int | None]:
    """The exit code of each process of the broken ``pool`` by pid (-15: stopped by the pool)."""
    processes = dict(getattr(pool, "_processes", None) or {})
    for process in processes.values():
        process.join(timeout=10)
    return {pid: process.exitcode for pid, process in processes.items()}


def _recover(runs_dir: Path, broken: list[dict[str, Any]], codes: Mapping[int, int | None],
             deaths: dict[int, int], queue: _Queue, finished: Callable[[dict[str, Any]], None]) -> None:
    """The tasks of a broken pool: a run renamed into place before its worker went is taken,
    the others go back to ``queue``; one whose worker died by itself while flying it (by its
    ``.pid`` marker, :data:`~uavform.orchestrator.sweeps.worker.PID_SUFFIX`) counts a death in
    ``deaths``, and at :data:`MAX_WORKER_DEATHS` is lost."""
    work = runs_dir / WORK_DIR
    for task in sorted(broken, key=lambda t: int(t["run"])):
        run = int(task["run"])
        name = f"{run:05d}"
        pid = flying_pid(work, name)
        code = codes.get(pid) if pid is not None else None
        clear_work(work, name)
        if (runs_dir / name).is_dir():  # renamed into place: the collector reads and checks it
            finished({"run": run, "status": "kept"})
            continue
        if code is not None and code != -signal.SIGTERM:
            deaths[run] = deaths.get(run, 0) + 1
            how = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit code {code}"
            if deaths[run] >= MAX_WORKER_DEATHS:
                log.warning("sweep run %d: its worker process died flying it (%s), %d times: not flown again",
                            run, how, deaths[run])
                finished({"run": run, "status": "lost", "io": False,
                          "message": f"its worker process died flying it {deaths[run]} times (the last by {how})"})
                continue
            log.warning("sweep run %d: its worker process died flying it (%s); flown again on a new worker", run, how)
        queue.again.append(task)


def _result(future: Any, run: int) -> dict[str, Any]:
    """A finished task's result; a task that raised (a worker process that died) is ``lost``."""
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - BrokenProcessPool, a Dask worker lost...: that run has no row
        message = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        return {"run": run, "status": "lost", "message": f"{type(exc).__name__}: {message}", "io": False}


def run_on_dask(plan: SweepPlan, tasks: Iterable[dict[str, Any]], finished: Callable[[dict[str, Any]], None]) -> None:
    """``tasks`` on the Dask cluster of ``plan.client``, one task per run, sharing nothing with
    the workers (:mod:`uavform.orchestrator.sweeps.remote`): the plant FMU's bytes are scattered
    to every worker once (``broadcast``: a worker that joins later fetches them from a peer), the
    scenario's text (the one the plan validated), the designed gains and the pre-flight report go
    in each task, and each
    task's files come back and are written here. At most :data:`TASKS_PER_WORKER` tasks per
    worker thread are submitted at a time (the cluster's size looked at again as tasks end).
    A worker of another uavform version refuses its task:
    :class:`~uavform.orchestrator.sweeps.plan.SweepError`, one line naming both. A worker that
    dies mid-run: Dask flies its task again elsewhere (a task whose workers died
    ``allowed-failures`` times is lost). The scheduler lost: :class:`ClusterLost`."""
    from distributed import as_completed

    from uavform import __version__
    from uavform.plant.fmu_build import cached_fmu
    from uavform.plant.tiltrotor_fmu import tiltrotor_spec

    client = plan.client
    fmu_future = None
    futures = as_completed()
    runs: dict[str, int] = {}
    checked = False
    try:
        _check_workers(client, __version__)
        checked = True
        fmu_path = cached_fmu(tiltrotor_spec())
        fmu = fmu_path.read_bytes()
        shipped = {"fmu_name": fmu_path.name, "fmu_sha256": hashlib.sha256(fmu).hexdigest()}
        [fmu_future] = client.scatter([fmu], broadcast=True, hash=False)
        window = _DaskWindow(client)

        def submit(task: dict[str, Any]) -> None:
            future = client.submit(fly_on_worker, {**task, **shipped}, fmu_future, __version__,
                                   key=f"uavform-sweep-run-{task['run']}-{os.getpid()}", pure=False)
            runs[future.key] = int(task["run"])
            futures.add(future)

        tasks = iter(tasks)
        for task in itertools.islice(tasks, window.size()):
            submit(task)
        for future in futures:
            result = _result(future, runs.pop(future.key))
            if future.cancelled():  # only the scheduler's lost connection cancels a task of ours
                raise ClusterLost(_lost_line(plan))
            future.release()  # its files are written below: the cluster need not keep them
            if result["status"] == REFUSED:
                raise SweepError(str(result["message"]))
            if "files" in result:
                result = write_run(plan.runs_dir, int(result["run"]), str(result["status"]), result["files"])
            finished(result)
            for task in itertools.islice(tasks, max(0, window.size() - futures.count())):
                submit(task)
    except (OSError, TimeoutError) as exc:  # CommClosedError is an OSError: the scheduler went away
        if client.status == "running":
            raise
        raise ClusterLost(_lost_line(plan)) from exc
    except BaseException:
        if client.status == "running":
            client.cancel(list(futures.futures), force=True)
        raise
    finally:
        if fmu_future is not None and client.status == "running":
            client.cancel([fmu_future], force=True)
        if checked and client.status == "running":  # what killed workers left in their temporary directories
            try:
                client.run(remove_stale_run_dirs)
            except (OSError, TimeoutError) as exc:
                log.warning("the Dask workers' temporary run directories were not looked at: %s", exc)


def _lost_line(plan: SweepPlan) -> str:
    """Why a sweep stopped when its scheduler went away."""
    return f"--dask {plan.dask}: the connection to the Dask scheduler was lost mid-sweep"


class _DaskWindow:
    """How many tasks to keep submitted: :data:`TASKS_PER_WORKER` per worker thread of the
    cluster (at least 2), its size asked again at most every :data:`WINDOW_SECONDS`."""

    def __init__(self, client: Any) -> None:
        self.client, self.asked, self.threads = client, -math.inf, 1

    def size(self) -> int:
        if time.monotonic() - self.asked >= WINDOW_SECONDS:
            self.threads = max(1, sum(self.client.nthreads().values()))
            self.asked = time.monotonic()
        return max(2, TASKS_PER_WORKER * self.threads)


#: Seconds between two looks at a Dask cluster's size (workers join and leave).
WINDOW_SECONDS = 5.0


def _check_workers(client: Any, version: str) -> None:
    """:class:`~uavform.orchestrator.sweeps.plan.SweepError` (one line) unless every worker of
    ``client`` now imports uavform's sweep code at ``version``. A worker that cannot import it
    would not even read its tasks (Dask drops its connection and retries them elsewhere, then
    forgets them), so the question goes by a function sent by value, which needs nothing of
    uavform to arrive; a worker that joins later is checked by each task
    (:func:`~uavform.orchestrator.sweeps.remote.fly_on_worker`)."""

    def installed() -> str:  # a local function: cloudpickle sends it by value
        try:
            import uavform
            import uavform.orchestrator.sweeps.remote  # the tasks' function
        except ImportError as exc:
            return f"no uavform sweep code ({type(exc).__name__}: {exc})"
        return f"uavform {uavform.__version__}"

    for worker, found in sorted(client.run(installed).items()):
        if found != f"uavform {version}":
            raise SweepError(f"Dask worker {worker} has {found}, the client uavform {version}: install "
                             f"uavform {version} on the workers")
