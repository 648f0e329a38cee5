"""A sweep's run on a Dask worker that shares nothing with the client: the worker flies the run
in a temporary directory of its own (removed when the task ends, also when it fails) with the
FMU and the gains the client sent, and returns the run's files as bytes; the client checks
them as it checks files on disk (relative paths only, bounded sizes) and writes them into
``runs/.work/<run>``, renamed to ``runs/<run:05d>`` when complete, as a local worker does.

A worker needs uavform at the client's version (a task of another version is refused with one
line naming both), no C compiler, no build cache, no shared file system and no write access
outside its temporary directory.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import logging
import os
import shutil
import stat
import tempfile
import time
import zlib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path, PurePosixPath
from typing import Any

import uavform
from uavform.orchestrator.sweeps.worker import WORK_DIR, execute_run, move_into_place

log = logging.getLogger(__name__)

#: Dask's settings for workers whose cores all fly (tasks of seconds of CPU-bound Python, one
#: thread each): the workers' statistical profiler off (it takes every thread's stack 100 times a
#: second, each time taking the GIL from the flight) and the event loop's health check, the
#: system monitor and the memory monitor every 1 to 2 s instead of every 20, 500 and 100 ms. Idle,
#: a scheduler and two workers under their nannies took 0.18 of a core with Dask's defaults and
#: 0.015 with these (2026-12-22, docs/sweeps.md "Speed": what the flights lose to Dask on a full
#: host). ``uavform sweep --dask local`` starts its cluster with them; a cluster of your own gets
#: them as a Dask YAML file or as the environment variables of :func:`dask_environment`.
CPU_BOUND_DASK_CONFIG: dict[str, object] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}


def dask_environment(config: Mapping[str, object]) -> dict[str, str]:
    """``config`` (dotted Dask keys) as the environment variables Dask reads at start-up
    (``distributed.admin.tick.interval`` -> ``DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL``)."""
    return {"DASK_" + key.upper().replace(".", "__").replace("-", "_"): str(value) for key, value in config.items()}


#: At most this many files come back from one run (a run writes about ten).
MAX_RUN_FILES = 64
#: At most this many bytes (uncompressed, all files together) come back from one run: a 20 s
#: flight of six UAVs logged at every step is about 30 MB of trajectories.csv.
MAX_RUN_BYTES = 2 * 2**30
#: A path of a run's file: at most this deep (``figures/x.png``) and this long.
MAX_PATH_PARTS, MAX_PATH_CHARS = 4, 255
#: A file is sent compressed (zlib, at :data:`COMPRESS_LEVEL`) when that makes it at most this
#: fraction of its size.
COMPRESS_BELOW = 0.9
#: zlib's fastest level: measured on the 646 kB of a 20 s sweep run, level 1 takes 11 ms and
#: leaves 282 kB, level 6 (zlib's default) 54 ms for 246 kB: 2.6 % of that run's 2.05 s flight,
#: for 13 % fewer bytes on a cluster's network.
COMPRESS_LEVEL = 1

#: The status of a task refused by its worker (another uavform version).
REFUSED = "refused"


class RunFilesError(ValueError):
    """The files a worker sent for a run are not a run's (a bad path, size or encoding)."""


def version_refusal(worker: str, installed: str, wanted: str) -> str:
    """The one line of a worker whose uavform (``installed``) is not the client's (``wanted``)."""
    return (f"Dask worker {worker} has uavform {installed}, the client uavform {wanted}: install uavform "
            f"{wanted} on the workers")


def fly_on_worker(task: Mapping[str, Any], fmu: bytes, version: str) -> dict[str, Any]:
    """Fly ``task`` (as :func:`~uavform.orchestrator.sweeps.worker.execute_run`) in a new
    temporary directory with the plant FMU ``fmu`` (its bytes, as the client sent them) and
    return its result with ``files``: the run directory's files (:func:`pack_run`). The
    directory is removed when the task ends, whatever the outcome. ``version``: the client's
    uavform version; another than this worker's is :data:`REFUSED` (one line, nothing flown)."""
    run = int(task["run"])
    if version != uavform.__version__:
        return {"run": run, "status": REFUSED, "message": version_refusal(_worker(), uavform.__version__, version)}
    if hashlib.sha256(fmu).hexdigest() != task["fmu_sha256"]:
        return {"run": run, "status": "lost", "message": "the FMU received is not the client's (sha256)", "io": False}
    _one_blas_thread()
    remove_stale_run_dirs()
    with _run_dir(run) as root:
        fmu_path = root / task["fmu_name"]
        fmu_path.write_bytes(fmu)
        runs_dir = root / "runs"
        (runs_dir / WORK_DIR).mkdir(parents=True)
        result = execute_run({**task, "runs_dir": str(runs_dir), "fmu": str(fmu_path), "unzip_in": str(root)})
        if result["status"] not in ("lost", "interrupted"):
            try:
                result["files"] = pack_run(runs_dir / f"{run:05d}")
            except (OSError, RunFilesError) as exc:
                return {"run": run, "status": "lost", "message": f"cannot send its files: {exc}", "io": False}
        return result


@functools.cache  # once per worker process
def _one_blas_thread() -> None:
    """One BLAS thread in this worker process, as a local worker has (``init_worker``): a run is
    one lockstep loop of small matrices, and a worker process flies one run per thread."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


#: A worker's temporary run directories: ``<TMPDIR>/uavform-run-<run:05d>-<random>``, each
#: with the :data:`RUN_DIR_LOCK` its task holds (``flock``) while it lives.
RUN_DIR_PREFIX = "uavform-run-"
RUN_DIR_LOCK = ".uavform-task.lock"
#: A run directory without its lock file (its process died between the two) is removed when older.
UNLOCKED_GRACE_SECONDS = 3600.0


@contextmanager
def _run_dir(run: int) -> Iterator[Path]:
    """A new temporary directory for ``run``, locked (:data:`RUN_DIR_LOCK`) while the block
    runs and removed after it, whatever happens; one left by a worker process that was killed
    is removed by :func:`remove_stale_run_dirs`."""
    root = Path(tempfile.mkdtemp(prefix=f"{RUN_DIR_PREFIX}{run:05d}-"))
    try:
        # locked before it has its name, so that no one finds it unlocked
        fd = os.open(root / f"{RUN_DIR_LOCK}.new", os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            os.rename(root / f"{RUN_DIR_LOCK}.new", root / RUN_DIR_LOCK)
            yield root
        finally:
            os.close(fd)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def remove_stale_run_dirs() -> list[str]:
    """Remove this user's temporary run directories (:data:`RUN_DIR_PREFIX`) that no live task
    holds: a task's worker process killed (SIGKILL, the OOM killer) cannot remove its own, and
    the kernel releases its ``flock`` when it dies. Returns the names removed. Called before
    every task, and on every worker when a sweep ends."""
    removed = []
    tmp = Path(tempfile.gettempdir())
    try:
        entries = [e for e in os.scandir(tmp) if e.name.startswith(RUN_DIR_PREFIX)]
    except OSError:
        return removed
    for entry in entries:
        try:
            if not entry.is_dir(follow_symlinks=False) or entry.stat(follow_symlinks=False).st_uid != os.getuid():
                continue
            fd = os.open(Path(entry.path) / RUN_DIR_LOCK, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
        except FileNotFoundError:  # no lock: its process died as it made the directory
            try:
                if time.time() - entry.stat(follow_symlinks=False).st_mtime > UNLOCKED_GRACE_SECONDS:
                    shutil.rmtree(entry.path, ignore_errors=True)
                    removed.append(entry.name)
            except OSError:
                pass
            continue
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # taken: no task holds it
            shutil.rmtree(entry.path, ignore_errors=True)
            removed.append(entry.name)
        except OSError:
            pass  # a live task's
        finally:
            os.close(fd)
    if removed:
        log.info("removed %d temporary run directories of killed tasks: %s", len(removed), ", ".join(removed))
    return removed


def _worker() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"process {os.getpid()}"


def pack_run(run_dir: Path) -> dict[str, tuple[str, int, bytes]]:
    """The regular files under ``run_dir``: relative POSIX path -> (``"zlib"`` or ``"raw"``,
    size in bytes, data); :class:`RunFilesError` for a symlink or special file, or more than
    :data:`MAX_RUN_FILES` files or :data:`MAX_RUN_BYTES` bytes."""
    files: dict[str, tuple[str, int, bytes]] = {}
    total = 0
    for dirpath, dirnames, filenames in os.walk(run_dir):
        for entry in sorted(dirnames + filenames):
            path = Path(dirpath) / entry
            mode = os.lstat(path).st_mode
            if stat.S_ISDIR(mode):
                continue
            name = path.relative_to(run_dir).as_posix()
            if not stat.S_ISREG(mode):
                raise RunFilesError(f"{name} is not a regular file")
            data = path.read_bytes()
            total += len(data)
            if len(files) >= MAX_RUN_FILES or total > MAX_RUN_BYTES:
                raise RunFilesError(f"more than {MAX_RUN_FILES} files or {MAX_RUN_BYTES} bytes")
            packed = zlib.compress(data, COMPRESS_LEVEL)
            files[name] = (("zlib", len(data), packed) if len(packed) <= COMPRESS_BELOW * len(data)
                           else ("raw", len(data), data))
    return files


def _checked_name(name: Any) -> PurePosixPath:
    """``name`` as a relative path inside a run directory, else :class:`RunFilesError`."""
    if not isinstance(name, str) or not name or len(name) > MAX_PATH_CHARS or "\0" in name or "\\" in name:
        raise RunFilesError(f"a file name that is not a run's: {str(name)[:80]!r}")
    path = PurePosixPath(name)
    if (path.is_absolute() or len(path.parts) > MAX_PATH_PARTS or any(p in (".", "..") for p in path.parts)
            or path.as_posix() != name):
        raise RunFilesError(f"a file name that is not a run's: {name[:80]!r} (relative, no '..', at most "
                            f"{MAX_PATH_PARTS} parts)")
    return path


def unpacked(files: Any) -> dict[PurePosixPath, bytes]:
    """The files a worker sent (:func:`pack_run`), checked and decompressed: relative paths (no
    absolute path, ``..``, ``.``, backslash or NUL; none both a file and a directory), at most
    :data:`MAX_RUN_FILES` files and :data:`MAX_RUN_BYTES` bytes, each exactly its stated size
    (decompression bounded by it); else :class:`RunFilesError`."""
    if not isinstance(files, dict) or len(files) > MAX_RUN_FILES:
        raise RunFilesError(f"not a dict of at most {MAX_RUN_FILES} files")
    out: dict[PurePosixPath, bytes] = {}
    total = 0
    for name, value in files.items():
        path = _checked_name(name)
        if not (isinstance(value, tuple) and len(value) == 3 and value[0] in ("zlib", "raw")
                and isinstance(value[1], int) and isinstance(value[2], bytes)):
            raise RunFilesError(f"{name}: not (encoding, size, bytes)")
        codec, size, data = value
        total += size
        if size < 0 or total > MAX_RUN_BYTES:
            raise RunFilesError(f"{name}: more than {MAX_RUN_BYTES} bytes in all")
        if codec == "zlib":
            inflate = zlib.decompressobj()
            try:
                data = inflate.decompress(data, size + 1)
            except zlib.error as exc:
                raise RunFilesError(f"{name}: not zlib data ({exc})") from None
            if not inflate.eof or inflate.unconsumed_tail or inflate.unused_data:
                raise RunFilesError(f"{name}: larger than its stated {size} bytes, or cut short")
        if len(data) != size:
            raise RunFilesError(f"{name}: {len(data)} bytes, not its stated {size}")
        out[path] = data
    parents = {p for path in out for p in path.parents}
    if clash := sorted(str(p) for p in out if p in parents):
        raise RunFilesError(f"{clash[0]}: both a file and a directory")
    return out


def write_run(runs_dir: Path, run: int, status: str, files: Any) -> dict[str, Any]:
    """Write the files a worker sent for ``run`` (:func:`unpacked`) into ``runs_dir/.work/<run>``
    (new files, no symlink followed) and rename it to ``runs_dir/<run:05d>``
    (:func:`~uavform.orchestrator.sweeps.worker.move_into_place`): ``{"run", "status"}``, or
    ``lost`` (with why) when the files are not a run's or cannot be written."""
    name = f"{run:05d}"
    try:
        checked = unpacked(files)
    except RunFilesError as exc:
        return {"run": run, "status": "lost", "message": f"its worker sent files that are not a run's: {exc}",
                "io": False}
    work = runs_dir / WORK_DIR / name
    try:
        if os.path.lexists(work):  # a leftover of this sweep's process (a task run twice)
            shutil.rmtree(work) if not os.path.islink(work) else os.unlink(work)
        work.mkdir()
        for path, data in sorted(checked.items()):
            target = work.joinpath(*path.parts)
            target.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
                         | getattr(os, "O_CLOEXEC", 0), 0o644)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
    except OSError as exc:
        shutil.rmtree(work, ignore_errors=True)
        return {"run": run, "status": "lost", "message": f"cannot be written: {exc.strerror or exc}", "io": True}
    return move_into_place(work, runs_dir, run, status)
