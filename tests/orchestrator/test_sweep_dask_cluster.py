"""A sweep on a real Dask cluster that shares nothing with the client (issue 23, must-show 1):
a ``dask scheduler`` process and two ``dask worker`` processes, each started with its own empty
HOME, XDG_CACHE_HOME, TMPDIR and working directory, no ``CC`` and a PATH of the venv's bin
directory alone (no C compiler: the FMU comes from the client). The 2 x 2 x 2 sweep gives the
summary.csv of ``--workers 1`` byte for byte, and afterwards those directories are empty: the
only files the workers leave are Dask's own, in the ``--local-directory`` given them (a
directory of its own, looked at too: nothing of uavform in it). A client of another uavform
version, a worker with another uavform installed and a worker that cannot import uavform's
sweep code are each refused with one line naming both versions, before anything flies.

One cluster (a scheduler, two workers under their nannies) serves the tests in turn: the
refused workers join it (a worker process of their own, no nanny) beside its two and leave it
after; the lost scheduler's test, last, kills its scheduler (its workers end with it) and
resumes on a new scheduler at the same address. Each destructive test stays real (a SIGKILLed
worker, a SIGKILLed scheduler, a SIGKILLed client process)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # real processes, real flights

pytest.importorskip("distributed")

# 8 runs of 1 s with the paper's gains (no synthesis): 2 jitters x 2 losses x 2 seeds. Jitter, not
# a delay: a swept delay makes every finished sweep measure `uavform margin`'s prediction in the
# client (about 2 s of CPU a sweep, nothing of Dask's; test_sweep.py checks it, --dask local too).
GRID = ["--grid", "comms.default.jitter=0,0.05", "--grid", "comms.default.loss=0,0.2", "--grid", "run.duration=1",
        "--grid", 'synthesis.gains="paper"', "--seeds", "2", "--quiet", "--no-plots"]

#: Each worker's own directories, which must be empty after the sweep.
OWN = ("home", "cache", "tmp", "cwd")


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def _environment(dirs: dict[str, Path], pythonpath: Path | None) -> dict[str, str]:
    """A Dask process's environment: its own HOME, XDG_CACHE_HOME and TMPDIR (``dirs``), a PATH
    of the venv's bin directory alone (no compiler), no CC; ``pythonpath``: its PYTHONPATH."""
    bin_dir = str(Path(sys.executable).parent)
    for compiler in ("cc", "gcc", "clang"):
        assert shutil.which(compiler, path=bin_dir) is None  # the workers' PATH has no compiler
    base = {k: v for k, v in os.environ.items() if k not in ("CC", "PYTHONPATH", "XDG_CACHE_HOME", "TMPDIR")}
    return {**base, "HOME": str(dirs["home"]), "XDG_CACHE_HOME": str(dirs["cache"]), "TMPDIR": str(dirs["tmp"]),
            "PATH": bin_dir, **({"PYTHONPATH": str(pythonpath)} if pythonpath else {})}


def _start(root: Path, argv: list[str], name: str, pythonpath: Path | None = None) -> tuple[subprocess.Popen[bytes],
                                                                                             dict[str, Path]]:
    """``python -m ARGV`` in a session of its own, its directories (``OWN`` and ``scratch``)
    under ``root/name``, its output in ``root/name.log``."""
    dirs = {d: root / name / d for d in (*OWN, "scratch")}
    for d in dirs.values():
        d.mkdir(parents=True, exist_ok=True)
    with open(root / f"{name}.log", "wb") as log:
        process = subprocess.Popen([sys.executable, "-m", *argv], cwd=dirs["cwd"], env=_environment(dirs, pythonpath),
                                   stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    return process, dirs


def _worker_argv(address: str, name: str, scratch: Path, nanny: bool) -> list[str]:
    return ["distributed.cli.dask_worker", address, "--nthreads", "1", "--no-dashboard", "--name", name,
            "--local-directory", str(scratch), *(["--nworkers", "1"] if nanny else ["--no-nanny"])]


def _stop(processes: list[subprocess.Popen[bytes]]) -> None:
    """SIGTERM to each process's session (SIGKILL after 20 s), the last started first."""
    for process in processes[::-1]:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGTERM)
    for process in processes[::-1]:
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


class Cluster:
    """The scheduler's address and process, and each worker's directories (``OWN`` and
    ``scratch``, its ``--local-directory``); :meth:`stop` ends them all."""

    def __init__(self, root: Path, workers: int = 2, port: int = 0, nanny: bool = True) -> None:
        """A ``dask scheduler`` (on ``port``, 0: any) and ``workers`` ``dask worker`` processes (one
        thread each, ``nanny``: under their nanny, one process each) on 127.0.0.1."""
        self.root, self.processes, self.workers = root, [], []
        try:
            scheduler_file = root / "scheduler.json"
            self.scheduler, _ = self._add(_start(root, ["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
                                                        str(port), "--no-dashboard", "--scheduler-file",
                                                        str(scheduler_file)], "scheduler"))
            deadline = time.monotonic() + 60
            while not scheduler_file.exists():
                assert time.monotonic() < deadline and self.scheduler.poll() is None, (root / "scheduler.log").read_text()
                time.sleep(0.1)
            time.sleep(0.2)  # written, then read
            self.address = json.loads(scheduler_file.read_text())["address"]
            assert self.address.startswith("tcp://127.0.0.1:")
            self.workers = [self._add(_start(root, _worker_argv(self.address, f"w{i}", root / f"worker{i}" / "scratch",
                                                                nanny), f"worker{i}"))[1] for i in range(workers)]
            self.wait_for(workers)
        except BaseException:
            self.stop()
            raise

    def _add(self, started: tuple[subprocess.Popen[bytes], dict[str, Path]]) -> tuple[subprocess.Popen[bytes],
                                                                                       dict[str, Path]]:
        self.processes.append(started[0])
        return started

    def wait_for(self, workers: int) -> None:
        """Until exactly ``workers`` workers are connected to the scheduler (60 s at most)."""
        from distributed import Client

        with Client(self.address, timeout=60) as client:
            client.wait_for_workers(workers, timeout=60)
            deadline = time.monotonic() + 60
            while len(client.nthreads()) != workers:
                assert time.monotonic() < deadline, client.nthreads()
                time.sleep(0.1)

    @contextmanager
    def joined_by(self, name: str, pythonpath: Path) -> Iterator[None]:
        """One more worker, ``name`` (a process of its own, no nanny, its PYTHONPATH
        ``pythonpath``), connected to this scheduler while the block runs; then it is stopped
        and the scheduler has its own workers alone again."""
        process, _ = _start(self.root, _worker_argv(self.address, name, self.root / name / "scratch", nanny=False),
                            name, pythonpath)
        try:
            self.wait_for(len(self.workers) + 1)
            yield
        finally:
            _stop([process])
        self.wait_for(len(self.workers))

    def stop(self) -> None:
        _stop(self.processes)


@contextmanager
def _cluster(root: Path, workers: int = 2, port: int = 0, nanny: bool = True) -> Iterator[Cluster]:
    """A :class:`Cluster`, all its processes stopped when the block ends."""
    running = Cluster(root, workers, port, nanny)
    try:
        yield running
    finally:
        running.stop()


class _Shared:
    """The module's cluster (:class:`Cluster`, two workers under their nannies), started again
    if a test killed its scheduler (the lost scheduler's test, the file's last, does)."""

    def __init__(self, root: Path) -> None:
        self.root, self.current, self.started = root, None, 0

    def get(self) -> Cluster:
        if self.current is not None and self.current.scheduler.poll() is not None:
            self.current.stop()
            self.current = None
        if self.current is None:
            self.started += 1
            self.current = Cluster(self.root / f"cluster{self.started}")
        return self.current

    def stop(self) -> None:
        if self.current is not None:
            self.current.stop()


@pytest.fixture(scope="module")
def shared(tmp_path_factory: pytest.TempPathFactory) -> Iterator[_Shared]:
    clusters = _Shared(tmp_path_factory.mktemp("cluster"))
    try:
        yield clusters
    finally:
        clusters.stop()


@pytest.fixture
def cluster(shared: _Shared) -> Cluster:
    """The module's cluster (its scheduler and two workers w0, w1 under their nannies)."""
    return shared.get()


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The sweep directory of GRID flown on ``--workers 1``."""
    from uavform.orchestrator.cli import main

    out = tmp_path_factory.mktemp("reference")
    assert main(["sweep", *GRID, "--workers", "1", "--out", str(out)]) == 0
    return out / "paper-sweep"


def test_a_sweep_on_workers_that_share_nothing(cluster: Cluster, reference: Path, tmp_path: Path, cli) -> None:
    code, out, err = cli("sweep", *GRID, "--dask", cluster.address, "--out", str(tmp_path / "dask"))
    assert code == 0, err
    assert "8 of 8 runs" in out
    dask, local = tmp_path / "dask" / "paper-sweep", reference
    assert (dask / "summary.csv").read_bytes() == (local / "summary.csv").read_bytes()
    assert sorted(p.name for p in (dask / "runs").glob("0*")) == sorted(p.name for p in (local / "runs").glob("0*"))
    assert len(list((local / "runs").glob("0*"))) == 8
    for run in (local / "runs").glob("0*"):  # every run's files came back (timing.json: another worker)
        assert _files(dask / "runs" / run.name) == _files(run)
        assert (dask / "runs" / run.name / "summary.csv").read_bytes() == (run / "summary.csv").read_bytes()
    import pandas as pd

    assert set(pd.read_csv(dask / "timings.csv")["worker"]) == {"w0", "w1"}  # both workers flew
    for worker in cluster.workers:
        for d in OWN:
            assert _files(worker[d]) == [], (d, _files(worker[d]))
        left = _files(worker["scratch"])  # Dask's own: worker-*/ (its spill storage), *.dirlock
        assert not [f for f in left if "uavform" in f or f.endswith((".fmu", ".csv", ".json", ".so"))], left


def test_a_worker_of_another_version_is_refused(cluster: Cluster, tmp_path: Path, cli, monkeypatch) -> None:
    import uavform

    installed = uavform.__version__
    monkeypatch.setattr(uavform, "__version__", "9.9.9")  # the client's; the workers have the installed one
    code, _, err = cli("sweep", *GRID, "--dask", cluster.address, "--out", str(tmp_path))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "9.9.9" in lines[0] and f"uavform {installed}" in lines[0], err
    assert not list((tmp_path / "paper-sweep" / "runs").glob("0*"))  # nothing flown


def _old_uavform(root: Path, *, without_sweep_code: bool) -> Path:
    """A PYTHONPATH directory whose ``uavform`` is version 0.0.1 (its ``__init__`` alone);
    ``without_sweep_code``: the editable install's finder is dropped too (sitecustomize), so the
    worker finds no ``uavform.orchestrator``, as with an install older than the sweep code."""
    (root / "uavform").mkdir(parents=True)
    (root / "uavform" / "__init__.py").write_text('__version__ = "0.0.1"\n')
    if without_sweep_code:
        (root / "sitecustomize.py").write_text(
            "import sys\nsys.meta_path[:] = [f for f in sys.meta_path if not getattr(f, '__module__', '')"
            ".startswith('__editable__')]\n")
    return root


def test_a_worker_with_another_installed_uavform_is_refused(cluster: Cluster, tmp_path: Path, cli) -> None:
    """The worker's own uavform (0.0.1, first on its PYTHONPATH) is not the client's: the line
    names it and both versions, as the worker's check saw them, though the cluster's two other
    workers have the client's; nothing flies."""
    with cluster.joined_by("old", _old_uavform(tmp_path / "old", without_sweep_code=False)):
        code, _, err = cli("sweep", *GRID, "--dask", cluster.address, "--out", str(tmp_path / "out"))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "has uavform 0.0.1, the client uavform " in lines[0], err
    assert not list((tmp_path / "out" / "paper-sweep" / "runs").glob("0*"))  # nothing flown


def test_a_worker_without_the_sweep_code_is_refused(cluster: Cluster, tmp_path: Path, cli) -> None:
    """A worker that cannot import the task's function (beside two that can): one line, not a
    lost run per task; nothing flies."""
    with cluster.joined_by("old", _old_uavform(tmp_path / "old", without_sweep_code=True)):
        code, _, err = cli("sweep", *GRID, "--dask", cluster.address, "--out", str(tmp_path / "out"))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "has no uavform sweep code (ModuleNotFoundError: No module named 'uavform.orchestrator')" \
        in lines[0] and "install uavform" in lines[0], err
    assert not list((tmp_path / "out" / "paper-sweep" / "runs").glob("0*"))  # nothing flown


# -- item 3: faults ---------------------------------------------------------------------------


def _runs_kept(sweep: Path) -> list[str]:
    runs = sweep / "runs"
    return sorted(p.name for p in runs.iterdir() if p.name.isdigit()) if runs.is_dir() else []


def _worker_pid(address: str, name: str) -> int:
    """The pid of the worker process (not its nanny) called ``name``."""
    from distributed import Client

    with Client(address, timeout=30) as client:
        names = {a: w["name"] for a, w in client.scheduler_info()["workers"].items()}
        return next(pid for a, pid in client.run(os.getpid).items() if names[a] == name)


def _flying(tmp: Path) -> bool:
    """A task of the worker whose TMPDIR is ``tmp`` is flying (its run directory has begun)."""
    return any(p.name.startswith("uavform-run-") and list(p.glob("runs/.work/.*.partial")) for p in tmp.iterdir())


def _when(condition, then, limit: float = 120.0) -> threading.Thread:
    """A thread that calls ``then()`` once ``condition()`` holds (polled every 20 ms)."""

    def watch() -> None:
        deadline = time.monotonic() + limit
        while time.monotonic() < deadline:
            try:
                if condition():
                    then()
                    return
            except OSError:  # a directory that went as it was listed
                pass
            time.sleep(0.02)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def test_a_worker_killed_mid_run_has_its_run_flown_elsewhere(cluster: Cluster, reference: Path, tmp_path: Path,
                                                             cli) -> None:
    """SIGKILL to worker w0's process during its first flight: Dask flies that task again (on
    w1, or on w0 restarted by its nanny); none lost, none twice, and the directory the killed
    task left in w0's TMPDIR is removed."""
    pid = _worker_pid(cluster.address, "w0")
    killed: list[int] = []
    tmp = cluster.workers[0]["tmp"]
    watcher = _when(lambda: _flying(tmp), lambda: (time.sleep(0.2), os.kill(pid, signal.SIGKILL), killed.append(pid)))
    code, out, err = cli("sweep", *GRID, "--dask", cluster.address, "--out", str(tmp_path))
    watcher.join(timeout=1)
    assert killed == [pid] and code == 0, err
    sweep = tmp_path / "paper-sweep"
    assert (sweep / "summary.csv").read_bytes() == (reference / "summary.csv").read_bytes()
    assert _runs_kept(sweep) == _runs_kept(reference)
    import pandas as pd

    assert sorted(pd.read_csv(sweep / "timings.csv")["run"]) == list(range(8))
    assert _files(tmp) == []  # the killed task's directory too
    from distributed import Client

    with Client(cluster.address, timeout=30) as client:
        client.wait_for_workers(2, timeout=60)  # w0 is back for the next test


def test_a_killed_client_loses_at_most_its_runs_in_flight(cluster: Cluster, reference: Path, tmp_path: Path, cli,
                                                         caplog) -> None:
    """SIGKILL to the sweep's own process (the client) mid-sweep: the runs it had written are
    kept, and the same command flies only the others."""
    main = "import sys; from uavform.orchestrator.cli import main; sys.exit(main(sys.argv[1:]))"
    argv = [sys.executable, "-c", main, "sweep", *GRID, "--dask", cluster.address, "--out", str(tmp_path)]
    sweep = tmp_path / "paper-sweep"
    client = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(_runs_kept(sweep)) < 3:
            assert client.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        client.kill()
        client.wait(timeout=10)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait()
    kept = _runs_kept(sweep)
    before = {name: (sweep / "runs" / name / "timing.json").read_bytes() for name in kept}
    with caplog.at_level("INFO", logger="uavform.orchestrator.sweeps.engine"):
        code, _, err = cli("sweep", *GRID, "--dask", cluster.address, "--out", str(tmp_path))
    assert code == 0, err
    assert f"resuming {sweep}: {len(kept)} of 8 runs done" in caplog.text
    assert (sweep / "summary.csv").read_bytes() == (reference / "summary.csv").read_bytes()
    assert {name: (sweep / "runs" / name / "timing.json").read_bytes() for name in kept} == before


def test_a_lost_scheduler_keeps_what_finished_and_the_same_command_resumes(cluster: Cluster, reference: Path,
                                                                          tmp_path: Path, cli, caplog) -> None:
    """SIGKILL to the module's scheduler mid-sweep (this test comes last: the cluster's workers
    end with their scheduler, and a test after this one would get a new cluster): one line, the
    runs written kept; a new scheduler at the same address, the same command flies the others."""
    first = cluster
    port = int(first.address.rsplit(":", 1)[1])
    sweep = tmp_path / "out" / "paper-sweep"
    try:
        killer = _when(lambda: len(_runs_kept(sweep)) >= 3, lambda: os.killpg(first.scheduler.pid, signal.SIGKILL))
        started = time.monotonic()
        code, out, err = cli("sweep", *GRID, "--dask", first.address, "--out", str(tmp_path / "out"))
        stopped = time.monotonic() - started
        killer.join(timeout=1)
    finally:
        first.stop()  # its workers: ended by themselves, or now
    assert first.scheduler.returncode == -signal.SIGKILL  # the scheduler was killed, not stopped here
    kept = _runs_kept(sweep)
    assert code == 1 and 3 <= len(kept) < 8, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "connection to the Dask scheduler was lost mid-sweep" in lines[0], err
    assert f"{len(kept)} of 8 runs are kept in {sweep}; start the scheduler again and rerun the same command" in lines[0]
    assert "Traceback" not in err and stopped < 60
    import pandas as pd

    assert [f"{r:05d}" for r in pd.read_csv(sweep / "summary.csv")["run"]] == kept  # what finished has its row
    before = {name: (sweep / "runs" / name / "timing.json").read_bytes() for name in kept}
    with _cluster(tmp_path / "second", workers=1, port=port, nanny=False) as second:
        assert second.address == first.address
        with caplog.at_level("INFO", logger="uavform.orchestrator.sweeps.engine"):
            code, out, err = cli("sweep", *GRID, "--dask", second.address, "--out", str(tmp_path / "out"))
    assert code == 0, err
    assert f"resuming {sweep}: {len(kept)} of 8 runs done" in caplog.text
    assert (sweep / "summary.csv").read_bytes() == (reference / "summary.csv").read_bytes()
    assert {name: (sweep / "runs" / name / "timing.json").read_bytes() for name in kept} == before  # not flown again
