"""Where a sweep's runs execute: local worker processes or a Dask cluster.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from uavform.orchestrator.sweeps.plan import SweepError, SweepPlan
from uavform.orchestrator.sweeps.remote import REFUSED, fly_on_worker, write_run
from uavform.orchestrator.sweeps.worker import execute_run, init_worker

#: The module a local worker runs (preloaded by the forkserver).
WORKER_MODULE = execute_run.__module__


def run_on_processes(plan: SweepPlan, tasks: list[dict[str, Any]],
                      finished: Callable[[dict[str, Any]], None]) -> None:
    """``tasks`` on ``plan.workers`` local processes (forkserver: safe under threads and pytest)."""
    context = multiprocessing.get_context("forkserver" if "forkserver" in multiprocessing.get_all_start_methods()
                                          else "spawn")
    if context.get_start_method() == "forkserver":
        # The forkserver imports the worker's modules (numpy, casadi, fmpy, the run's code: about
        # 1.7 s of CPU) once, and every worker forks with them loaded, instead of each worker
        # importing them again; the forkserver lives as long as this process, so the sweeps a
        # process runs after its first start their workers without importing anything. Takes
        # effect when the forkserver starts (the first sweep of the process).
        context.set_forkserver_preload([WORKER_MODULE])
    pool = ProcessPoolExecutor(max_workers=min(plan.workers, len(tasks)), mp_context=context,
                               initializer=init_worker, initargs=(os.getpid(),))
    pending: set[Future[dict[str, Any]]] = set()
    try:
        runs = {pool.submit(execute_run, task): int(task["run"]) for task in tasks}
        pending = set(runs)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                finished(_result(future, runs[future]))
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


def _result(future: Any, run: int) -> dict[str, Any]:
    """A finished task's result; a task that raised (a worker process that died) is ``lost``."""
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - BrokenProcessPool, a Dask worker lost...: that run has no row
        message = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        return {"run": run, "status": "lost", "message": f"{type(exc).__name__}: {message}", "io": False}


def run_on_dask(plan: SweepPlan, tasks: list[dict[str, Any]], finished: Callable[[dict[str, Any]], None]) -> None:
    """``tasks`` on the Dask cluster of ``plan.client``, one task per run, sharing nothing with
    the workers (:mod:`uavform.orchestrator.sweeps.remote`): the plant FMU's bytes are scattered
    to every worker once (``broadcast``: a worker that joins later fetches them from a peer), the
    scenario's text, the designed gains and the pre-flight report go in each task, and each
    task's files come back and are written here. A worker of another uavform version refuses
    its task: :class:`~uavform.orchestrator.sweeps.plan.SweepError`, one line naming both."""
    from distributed import as_completed

    from uavform import __version__
    from uavform.orchestrator.scenario.files import read_scenario_text
    from uavform.plant.fmu_build import cached_fmu
    from uavform.plant.tiltrotor_fmu import tiltrotor_spec

    client = plan.client
    _check_workers(client, __version__)
    fmu_path = cached_fmu(tiltrotor_spec())
    fmu = fmu_path.read_bytes()
    text = None if plan.source is None else read_scenario_text(Path(plan.source), str(plan.source))
    shipped = {"scenario_text": text, "fmu_name": fmu_path.name, "fmu_sha256": hashlib.sha256(fmu).hexdigest()}
    [fmu_future] = client.scatter([fmu], broadcast=True, hash=False)
    futures = [client.submit(fly_on_worker, {**task, **shipped}, fmu_future, __version__,
                             key=f"uavform-sweep-run-{task['run']}-{os.getpid()}", pure=False)
               for task in tasks]
    try:
        runs = {future.key: int(task["run"]) for future, task in zip(futures, tasks, strict=True)}
        for future in as_completed(futures):
            result = _result(future, runs[future.key])
            future.release()  # its files are written: the cluster need not keep them
            if result["status"] == REFUSED:
                raise SweepError(str(result["message"]))

            if "files" in result:
                result = write_run(plan.runs_dir, int(result["run"]), str(result["status"]), result["files"])
            finished(result)
    except BaseException:
        client.cancel(futures, force=True)
        raise
    finally:
        client.cancel([fmu_future], force=True)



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
