"""The files a Dask worker sends for a run are hostile bytes, checked as files on disk are
(orchestrator/sweeps/remote.py): relative paths only, stated sizes that hold, bounded
decompression; a worker's temporary directory is removed also when its task fails; a task of
another uavform version is refused without flying. No cluster: the functions themselves."""

from __future__ import annotations

import zlib
from pathlib import Path

import pytest

from uavform.orchestrator.sweeps import remote
from uavform.orchestrator.sweeps.remote import RunFilesError, pack_run, unpacked, write_run


def _run_dir(tmp_path: Path) -> Path:
    run = tmp_path / "made" / "00007"
    (run / "figures").mkdir(parents=True)
    (run / "run.json").write_text('{"status": "ok"}\n')
    (run / "trajectories.csv").write_text("t,x\n" + "".join(f"{i / 10},{i}\n" for i in range(2000)))
    (run / "figures" / "a.bin").write_bytes(bytes(range(256)))  # does not compress: sent raw
    return run


def test_packed_files_come_back_the_same_and_compressed_where_it_pays(tmp_path: Path) -> None:
    run = _run_dir(tmp_path)
    packed = pack_run(run)
    assert packed["trajectories.csv"][0] == "zlib" and len(packed["trajectories.csv"][2]) < 0.5 * packed[
        "trajectories.csv"][1]
    assert packed["figures/a.bin"][0] == "raw"
    runs = tmp_path / "runs"
    (runs / ".work").mkdir(parents=True)
    assert write_run(runs, 7, "ok", packed) == {"run": 7, "status": "ok"}
    for name in packed:
        assert (runs / "00007" / name).read_bytes() == (run / name).read_bytes()
    assert list((runs / ".work").iterdir()) == []


def test_a_symlink_in_a_run_is_not_sent(tmp_path: Path) -> None:
    run = _run_dir(tmp_path)
    (run / "link").symlink_to("/etc/passwd")
    with pytest.raises(RunFilesError, match="link is not a regular file"):
        pack_run(run)


@pytest.mark.parametrize("name", ["/etc/passwd", "../00008/run.json", "a/../../x", "./run.json", "a//b", "a\\b",
                                  "", "x\0y", 7, "a/b/c/d/e"])
def test_a_file_name_that_is_not_a_runs_is_refused(name: object) -> None:
    with pytest.raises(RunFilesError, match="file name"):
        unpacked({name: ("raw", 1, b"x")})


@pytest.mark.parametrize("value, why", [
    (("zlib", 10, zlib.compress(b"y" * 10_000_000)), "larger than its stated 10 bytes"),  # a bomb: bounded
    (("zlib", 5, b"not zlib"), "not zlib data"),
    (("raw", 3, b"toolong"), "7 bytes, not its stated 3"),
    (("raw", remote.MAX_RUN_BYTES + 1, b""), "more than"),
    (("lzma", 1, b"x"), "not \\(encoding, size, bytes\\)"),
    (["raw", 1, b"x"], "not \\(encoding, size, bytes\\)"),
])
def test_sizes_and_encodings_that_do_not_hold_are_refused(value: object, why: str) -> None:
    with pytest.raises(RunFilesError, match=why):
        unpacked({"trajectories.csv": value})


def test_too_many_files_or_a_file_that_is_a_directory_are_refused() -> None:
    with pytest.raises(RunFilesError, match="at most"):
        unpacked({f"f{i}": ("raw", 0, b"") for i in range(remote.MAX_RUN_FILES + 1)})
    with pytest.raises(RunFilesError, match="figures: both a file and a directory"):
        unpacked({"figures": ("raw", 0, b""), "figures/a.png": ("raw", 0, b"")})


def test_hostile_files_leave_nothing_and_the_run_is_lost(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    (runs / ".work").mkdir(parents=True)
    result = write_run(runs, 3, "ok", {"../../escaped": ("raw", 1, b"x")})
    assert result["status"] == "lost" and "not a run's" in result["message"]
    assert sorted(p.name for p in tmp_path.rglob("*")) == [".work", "runs"]


def test_the_temporary_directory_goes_also_when_the_task_fails(tmp_path: Path, monkeypatch) -> None:
    import hashlib
    import tempfile

    import uavform

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))

    def crash(task: dict) -> dict:
        assert Path(task["fmu"]).read_bytes() == b"FMU" and Path(task["runs_dir"]).is_dir()
        raise RuntimeError("the worker's flight broke")

    monkeypatch.setattr(remote, "execute_run", crash)
    task = {"run": 1, "fmu_name": "TiltRotorUAV.fmu", "fmu_sha256": hashlib.sha256(b"FMU").hexdigest()}
    with pytest.raises(RuntimeError, match="broke"):
        remote.fly_on_worker(task, b"FMU", uavform.__version__)
    assert list(tmp_path.iterdir()) == []
    refused = remote.fly_on_worker(task, b"FMU", "0.0.0-other")
    assert refused["status"] == remote.REFUSED and f"uavform {uavform.__version__}, the client uavform 0.0.0-other" in \
        refused["message"]
    assert remote.fly_on_worker(task, b"not the FMU", uavform.__version__)["status"] == "lost"
    assert list(tmp_path.iterdir()) == []


def test_only_the_directories_of_dead_tasks_are_removed(tmp_path: Path, monkeypatch) -> None:
    """A live task's directory (its lock held) stays; one whose task's process died (SIGKILL:
    the kernel released its lock) goes; one without a lock stays until it is an hour old.

    The task's process is a fork of this one (a process of its own, its lock taken by its own
    ``_run_dir`` after the fork, SIGKILLed), not a new interpreter: that would import all of
    uavform's flying code (about 2.5 s of CPU) to take one lock."""
    import os
    import select
    import signal
    import tempfile
    import time

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the task's process: nothing but the product's _run_dir, then wait to be killed
        try:
            os.close(read_end)
            with remote._run_dir(3) as root:
                (root / "data").write_text("x")
                os.write(write_end, f"{root}\n".encode())
                time.sleep(60)
        finally:
            os._exit(0)
    os.close(write_end)
    try:
        said = b""
        deadline = time.monotonic() + 30
        while not said.endswith(b"\n"):
            assert select.select([read_end], [], [], max(0.0, deadline - time.monotonic()))[0], "no directory in 30 s"
            chunk = os.read(read_end, 4096)
            assert chunk, "the task's process ended before its directory was made"
            said += chunk
        dead_dir = Path(said.decode().strip())
    finally:
        os.close(read_end)
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    unlocked = tmp_path / f"{remote.RUN_DIR_PREFIX}00004-x"
    unlocked.mkdir()
    other = tmp_path / "uavform-other"
    other.mkdir()
    with remote._run_dir(5) as live:
        assert dead_dir.is_dir() and (dead_dir / "data").exists()
        assert remote.remove_stale_run_dirs() == [dead_dir.name]
        assert live.is_dir() and unlocked.is_dir() and other.is_dir() and not dead_dir.exists()
        old = time.time() - remote.UNLOCKED_GRACE_SECONDS - 10
        os.utime(unlocked, (old, old))
        assert remote.remove_stale_run_dirs() == [unlocked.name]
        assert live.is_dir()
    assert not live.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["uavform-other"]
