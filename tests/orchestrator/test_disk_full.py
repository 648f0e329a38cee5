"""``uavform run`` on a full disk (issue 21, item 5): what was written is kept, what is missing is
named (``files_missing`` in run.json and the one-line message on stderr), exit code 3 (EXIT_IO).

ENOSPC is raised without root by wrapping the writers' files: the trajectory's second block (the
log block the master hands over), every tlog's close, the files written after the flight,
``run.json``, the FMU copy. A real kernel write error: a file-size limit (RLIMIT_FSIZE, EFBIG) on
a subprocess (a tiny filesystem needs root to mount)."""

from __future__ import annotations

import errno
import json
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from uavform.comms.tlog import TlogWriter
from uavform.orchestrator.cli.exit_codes import EXIT_IO
from uavform.orchestrator.runs import run as run_module
from uavform.orchestrator.runs.csv_files import TrajectoryWriter
from uavform.orchestrator.runs.directory import RunDirectory

SHORT = ("--set", "run.duration=3", "--set", 'run.preflight="off"', "--set", 'synthesis.gains="paper"', "--quiet")


class _FullDisk:
    """A file whose ``fail_at``-th write fills the disk (half of it is written, then ENOSPC), and
    whose close raises ENOSPC too if ``close_fails`` (the buffer that no longer fits)."""

    def __init__(self, file: Any, fail_at: int | None = None, close_fails: bool = False) -> None:
        self.file, self.fail_at, self.close_fails, self.calls = file, fail_at, close_fails, 0

    def write(self, data: Any) -> int:
        self.calls += 1
        if self.fail_at is not None and self.calls >= self.fail_at:
            self.file.write(data[: len(data) // 2])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self.file.write(data)

    @property
    def closed(self) -> bool:
        return self.file.closed

    def close(self) -> None:
        self.file.close()
        if self.close_fails:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _error_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavform: error: "), err
    return lines[0]


def _only_run(root: Path) -> Path:
    (run,) = [p for p in root.iterdir()]
    assert not run.name.startswith("."), run  # renamed into place, never left partial
    return run


def test_full_disk_in_the_log_block_and_the_tlog_close_keeps_what_was_written(tmp_path, cli, monkeypatch) -> None:
    init_trajectory, init_tlog = TrajectoryWriter.__init__, TlogWriter.__init__

    def trajectory(self: TrajectoryWriter, *args: Any) -> None:
        init_trajectory(self, *args)
        self._file = _FullDisk(self._file, fail_at=2)  # the header and the first log block fit

    def tlog(self: TlogWriter, *args: Any) -> None:
        init_tlog(self, *args)
        self._file = _FullDisk(self._file, close_fails=True)

    monkeypatch.setattr(TrajectoryWriter, "__init__", trajectory)
    monkeypatch.setattr(TlogWriter, "__init__", tlog)
    code, out, err = cli("run", *SHORT, "--out", str(tmp_path))
    line = _error_line(err)
    assert code == EXIT_IO and out == ""
    assert "write error: trajectories.csv: No space left on device" in line
    assert "missing: trajectories.csv, tlogs, gcs.tlog, figures" in line
    run = _only_run(tmp_path)
    assert line.endswith(f": {run}")
    assert not (run / "trajectories.csv").exists()
    kept = (run / "trajectories.csv.partial").read_text().splitlines()
    assert kept[0].startswith("time,uav,") and len(kept) > 1 + 250 * 6  # the first block is there, whole
    assert all(len(row.split(",")) == len(kept[0].split(",")) for row in kept[1:1 + 250 * 6])
    assert sorted(p.name for p in (run / "tlogs").iterdir()) == [f"uav{i}.tlog.partial" for i in range(1, 7)]
    assert (run / "gcs.tlog.partial").stat().st_size > 0
    for name in ("leaders.csv", "comms.csv", "latencies.csv", "nodes.csv", "summary.csv", "TiltRotorUAV.fmu"):
        assert (run / name).stat().st_size > 0, name
    meta = json.loads((run / "run.json").read_text())
    assert meta["files_missing"] == ["trajectories.csv", "tlogs", "gcs.tlog", "figures"]
    assert meta["write_errors"][0] == "trajectories.csv: No space left on device"
    assert meta["status"] == "completed" and "converged" in meta["verdict"]


def test_files_written_after_the_flight_that_do_not_fit_are_named(tmp_path, monkeypatch) -> None:
    from uavform.orchestrator.scenario import load_scenario

    write_csv = RunDirectory.write_csv

    def full(self: RunDirectory, name: str, frame: Any) -> Path:
        if name in ("comms.csv", "summary.csv"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return write_csv(self, name, frame)

    monkeypatch.setattr(RunDirectory, "write_csv", full)
    scenario = load_scenario(None, {"run.duration": "1", "run.preflight": '"off"', "synthesis.gains": '"paper"'})
    outcome = run_module.run_scenario(scenario, tmp_path, figures=False)
    assert outcome.files_missing == ("comms.csv", "summary.csv")
    assert outcome.write_error == "comms.csv: No space left on device"
    assert outcome.verdict is not None  # judged all the same
    assert "(write error: comms.csv: No space left on device; missing: comms.csv, summary.csv)" in outcome.line
    meta = json.loads((outcome.path / "run.json").read_text())
    assert meta["files_missing"] == ["comms.csv", "summary.csv"] and "verdict" in meta
    assert (outcome.path / "trajectories.csv").is_file() and (outcome.path / "nodes.csv").is_file()
    package = json.loads((outcome.path / "datapackage.json").read_text())  # what was written, only
    assert [r["path"] for r in package["resources"]] == ["trajectories.csv", "leaders.csv", "latencies.csv", "nodes.csv"]


def test_run_json_that_does_not_fit_still_keeps_the_run(tmp_path, cli, monkeypatch) -> None:
    def full(self: RunDirectory, name: str, data: Any) -> Path:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(RunDirectory, "write_json", full)
    code, _, err = cli("run", *SHORT, "--set", "run.duration=1", "--no-figures", "--out", str(tmp_path))
    line = _error_line(err)
    assert code == EXIT_IO and "write error: run.json: No space left on device; missing: run.json" in line
    run = _only_run(tmp_path)
    assert (run / "trajectories.csv").is_file() and (run / "summary.csv").is_file()
    assert not (run / ".owner.json").exists()


def test_fmu_copy_on_a_full_disk_is_one_line(tmp_path, cli, monkeypatch) -> None:
    def full(*args: Any, **kwargs: Any) -> Path:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(run_module, "build_fmu", full)
    code, _, err = cli("run", *SHORT, "--out", str(tmp_path))
    line = _error_line(err)
    assert code == EXIT_IO
    assert "cannot write TiltRotorUAV.fmu: No space left on device; nothing was flown" in line
    assert list(tmp_path.iterdir()) == []  # nothing was flown: nothing kept


def _file_size_limit(limit: int) -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


def test_a_real_write_error_from_the_kernel(tmp_path) -> None:
    """The same on a real write error: files limited to 400 kB (RLIMIT_FSIZE), so the kernel
    refuses the trajectory's first block with EFBIG; the rest of the run fits."""
    proc = subprocess.run([sys.executable, "-m", "uavform", "run", *SHORT, "--no-figures", "--out", str(tmp_path)],
                          check=False, capture_output=True, text=True, timeout=300, preexec_fn=lambda: _file_size_limit(400_000))
    line = _error_line(proc.stderr)
    assert proc.returncode == EXIT_IO, proc.stderr
    assert "write error: trajectories.csv: File too large; missing: trajectories.csv" in line
    run = _only_run(tmp_path)
    assert 0 < (run / "trajectories.csv.partial").stat().st_size <= 400_000
    assert json.loads((run / "run.json").read_text())["files_missing"] == ["trajectories.csv"]
    assert (run / "summary.csv").is_file() and (run / "gcs.tlog").is_file()


def test_the_exit_code_is_documented() -> None:
    root = Path(__file__).resolve().parents[2]
    assert "3 when the results could not all be written" in (root / "README.md").read_text()
    assert "exit code 3" in (root / "docs" / "results.md").read_text()
