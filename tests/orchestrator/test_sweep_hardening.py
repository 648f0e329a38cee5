"""`uavform sweep` against what it finds and where it writes (issue 21, items 2-5, 12, 13): bad
--out paths, sweep size, a resume that checks every file it reads (sweep.json, the lock, each run
directory), a full disk writing the tables, duplicate grid values. Real sweeps of 0.5 s runs with
the paper's gains, one worker (what is checked is the sweep's files, not the flights: half a
second flies each delay or jitter swept, up to 0.15 s, and a third of a run's cost). (A sweep on a full tmpfs, the interrupt count, Dask's log lines and the
workers that die with their sweep: test_sweep_hardening_processes.py, a file of its own so that
pytest-xdist runs it beside this one.)"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from uavform.orchestrator.sweeps.spec import MAX_RUNS, SweepSpecError, sweep_spec

pytestmark = pytest.mark.slow  # most tests here sweep (real flights)

AXES = ["--grid", "comms.default.delay=0,0.05", "--grid", "run.duration=0.5", "--grid", 'synthesis.gains="paper"']
# The finished sweep that resumes are tried on: 16 runs (jitters 0 to 0.15 s), so that one resume
# can fly again the 15 runs of FLOWN_AGAIN (runs 1 to 15; run 0 is left as it is). Jitter, not a
# delay: a swept delay makes each finished sweep measure `uavform margin`'s prediction (about 2 s
# of CPU, nothing these tests look at; test_sweep.py checks it).
RUNS = 16
SWEEP = ["--grid", "comms.default.jitter=" + ",".join(f"{0.01 * r:.2f}" for r in range(RUNS)), *AXES[2:],
         "--workers", "1", "--quiet", "--no-plots"]


@pytest.fixture(scope="module")
def done(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished 16-run sweep directory (read it, never change it: copy it)."""
    from uavform.orchestrator.cli import main

    out = tmp_path_factory.mktemp("done")
    assert main(["sweep", *SWEEP, "--out", str(out)]) == 0
    return out


@pytest.fixture()
def copy(done: Path, tmp_path: Path) -> Path:
    """A copy of the finished sweep's --out directory (symlinks kept as symlinks)."""
    out = tmp_path / "out"
    shutil.copytree(done, out, symlinks=True)
    return out


@contextlib.contextmanager
def deadline(seconds: int) -> Iterator[None]:
    """Fail (instead of hanging) when the block takes longer than ``seconds``: SIGALRM raises in
    the blocked open() or read() of a FIFO or /dev/zero."""

    def expire(signum: int, frame: object) -> None:
        raise TimeoutError(f"hung for more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _resume(cli: Callable[..., tuple[int, str, str]], out: Path, *extra: str) -> tuple[int, str, str]:
    with deadline(60):
        return cli("sweep", *SWEEP, *extra, "--out", str(out))


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if "pre-flight warnings" not in line]
    assert len(lines) == 1 and lines[0].startswith("uavform: error: ") and "Traceback" not in err, err
    return lines[0]


# -- 2 and 12: --out ---------------------------------------------------------------------------


@pytest.mark.parametrize("where, message", [
    ("file", "not a directory"),
    ("file/below", "cannot create the output directory: Not a directory"),
    ("/proc/uavform-sweep", "cannot create"),
    ("", "an empty path names no directory"),
])
def test_a_bad_out_is_one_line(cli, tmp_path, monkeypatch, where: str, message: str) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("x\n")
    code, _, err = cli("sweep", *SWEEP, "--out", where)
    assert code == 2 and message in _one_line(err) and "--out " in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # nothing written (no ./paper-sweep)


def test_run_refuses_an_empty_out_too(cli, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = cli("run", "--out", "", "--set", "run.duration=1", "--set", 'synthesis.gains="paper"',
                       "--quiet", "--no-figures")
    assert code == 2 and "--out '': an empty path" in _one_line(err), err
    assert not (tmp_path / "results").exists()


def tmpfs(mount: Path, options: str) -> Iterator[Path]:
    """A tmpfs mounted at the new directory ``mount`` with ``options`` for the test's length
    (root only, where mount works; else the test is skipped)."""
    mount.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mount)], capture_output=True, check=False)
    if made.returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=True)


@pytest.fixture()
def read_only(tmp_path: Path) -> Iterator[Path]:
    """A read-only 64 kB tmpfs."""
    yield from tmpfs(tmp_path / "ro", "ro,size=64k")


def test_a_read_only_out_is_one_line(cli, read_only: Path) -> None:
    code, _, err = cli("sweep", *SWEEP, "--out", str(read_only))
    assert code == 2 and "the output directory is not writable" in _one_line(err), err


# -- 3: sweep size -----------------------------------------------------------------------------


def test_a_grid_of_a_million_points_is_refused_at_once() -> None:
    values = ",".join(str(0.001 * i) for i in range(1000))
    started = time.monotonic()
    with pytest.raises(SweepSpecError, match=rf"1000000 runs \(1000 x 1000 = 1000000 points x 1 seed\); a sweep "
                                             rf"has at most {MAX_RUNS} runs"):
        sweep_spec([f"comms.default.delay={values}", f"comms.default.jitter={values}"])
    assert time.monotonic() - started < 5
    with pytest.raises(SweepSpecError, match=r"\(2 = 2 points x 60000 seeds\)"):
        sweep_spec(["run.tolerance=1,2"], seeds=60_000)


def test_each_distinct_scenario_is_validated_once_with_progress(monkeypatch) -> None:
    from uavform.orchestrator.scenario.files import ScenarioVariants
    from uavform.orchestrator.sweeps import plan as plan_module

    loaded: list[dict[str, str]] = []
    load = ScenarioVariants.load

    def counted(self, overrides=None):  # the real loader, counted
        loaded.append(dict(overrides or {}))
        return load(self, overrides)

    monkeypatch.setattr(ScenarioVariants, "load", counted)
    monkeypatch.setattr(plan_module, "PROGRESS_SECONDS", 0.0)
    calls: list[tuple[int, int]] = []
    spec = sweep_spec(["comms.default.delay=0,0.05,0.1"], seeds=4)
    plan = plan_module.plan_sweep(None, spec, out="unused", progress=lambda done, total: calls.append((done, total)))
    assert len(plan.points) == 12 and len(loaded) == 1 + 3  # the base, then one per grid point (not per seed)
    assert calls == [(0, 3), (1, 3), (2, 3), (3, 3)]
    assert set(plan.synthesis) == set(range(12))


def test_a_large_sweep_says_how_many_runs_before_validating(cli, tmp_path, monkeypatch) -> None:
    from uavform.orchestrator.cli import sweep as sweep_cli

    monkeypatch.setattr(sweep_cli, "ANNOUNCE_POINTS", 3)
    code, _, err = cli("sweep", "--grid", "comms.default.delay=0,0.05,-1", "--seeds", "2", "--out", str(tmp_path))
    lines = err.splitlines()
    assert code == 2 and len(lines) == 2, err
    assert lines[0] == "uavform: sweep of 6 runs (3 = 3 points x 2 seeds): validating 3 distinct scenarios"
    assert "comms.default.delay" in lines[1] and "sweep run 4" in lines[1]


# -- 12: duplicate grid values ----------------------------------------------------------------


def test_a_value_given_twice_on_an_axis_is_refused(tmp_path) -> None:
    with pytest.raises(SweepSpecError, match=r"^--grid comms.default.delay: the value 0 is given twice"):
        sweep_spec(["comms.default.delay=0,0"])
    with pytest.raises(SweepSpecError, match=r"the value 0.0 is given twice"):
        sweep_spec(["comms.default.delay=0,0.05,0.0"])  # the same number, the same point
    with pytest.raises(SweepSpecError, match=r"--zip: the zipped values comms.default.delay=0, "
                                             r"comms.default.jitter=0.01 are given twice"):
        sweep_spec([], ["comms.default.delay=0,0,0", "comms.default.jitter=0.01,0.02,0.01"])
    sweep_spec([], ["comms.default.delay=0,0", "comms.default.jitter=0.01,0.02"])  # distinct rows: fine
    path = tmp_path / "sweep.toml"
    path.write_text('[sweep.grid]\n"comms.stale_policy" = ["hold", "hold"]\n')
    with pytest.raises(SweepSpecError, match=r"sweep.grid comms.stale_policy: the value \"hold\" is given twice"):
        sweep_spec(file=path)


# -- 4: resume trusts nothing it did not check -----------------------------------------------

def _sweep_json(out: Path) -> Path:
    return out / "paper-sweep" / "sweep.json"


def _replace(path: Path, make: Callable[[Path], None]) -> None:
    path.unlink()
    make(path)


REFUSED = {
    "sweep.json a list": (lambda out: _sweep_json(out).write_text("[]\n"), "expected a JSON object, got list"),
    "sweep.json a FIFO": (lambda out: _replace(_sweep_json(out), os.mkfifo), "sweep.json: a FIFO"),
    "sweep.json -> /dev/zero": (lambda out: _replace(_sweep_json(out), lambda p: p.symlink_to("/dev/zero")),
                                "sweep.json: a symbolic link"),
    "sweep.json a directory": (lambda out: _replace(_sweep_json(out), Path.mkdir), "sweep.json: a directory"),
    "sweep.json without axes": (lambda out: _sweep_json(out).write_text('{"seeds": [0]}\n'), "'axes' is missing"),
    ".lock a directory": (lambda out: (out / "paper-sweep" / ".lock").mkdir(), ".lock: is a directory"),
    ".lock a FIFO": (lambda out: os.mkfifo(out / "paper-sweep" / ".lock"), ".lock: is a FIFO"),
    "runs a file": (lambda out: (shutil.rmtree(out / "paper-sweep" / "runs"),
                                 (out / "paper-sweep" / "runs").write_text("")), "runs: is a file"),
    "no sweep.json, runs kept": (lambda out: _sweep_json(out).unlink(), "is not a sweep directory"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_resume_refuses_what_is_not_a_sweep(cli, copy: Path, case: str) -> None:
    tamper, message = REFUSED[case]
    tamper(copy)
    before = sorted(p.name for p in (copy / "paper-sweep" / "runs").iterdir()) \
        if (copy / "paper-sweep" / "runs").is_dir() else None
    code, _, err = _resume(cli, copy)
    assert code == 2 and message in _one_line(err), err
    if before is not None:  # nothing flown, nothing moved
        assert sorted(p.name for p in (copy / "paper-sweep" / "runs").iterdir()) == before


def _run_dir(out: Path, run: int) -> Path:
    return out / "paper-sweep" / "runs" / f"{run:05d}"


def _as_link(out: Path, run: int, target: str | Path) -> None:
    shutil.rmtree(_run_dir(out, run))
    _run_dir(out, run).symlink_to(target)


def _edit_run_json(out: Path, run: int, edit: Callable[[dict], None]) -> None:
    path = _run_dir(out, run) / "run.json"
    meta = json.loads(path.read_text())
    edit(meta)
    path.write_text(json.dumps(meta))


def _outside(out: Path, run: int) -> None:
    elsewhere = out.parent / f"elsewhere-{run}"
    shutil.copytree(_run_dir(out, 0), elsewhere)
    _as_link(out, run, elsewhere)


def _file(out: Path, run: int, name: str) -> Path:
    return _run_dir(out, run) / name


#: What is found in place of run directory ``run`` (1 to 15, a case each; run 0 is left as it
#: is), and the warning's reason: the run is set aside and flown again.
FLOWN_AGAIN: dict[str, tuple[Callable[[Path, int], object], str]] = {
    "run.json '{'": (lambda out, r: _file(out, r, "run.json").write_text("{"), "its run.json: not valid JSON"),
    "run.json {}": (lambda out, r: _file(out, r, "run.json").write_text("{}"), "its run.json has no run status"),
    "run.json missing": (lambda out, r: _file(out, r, "run.json").unlink(), "its run.json is missing"),
    "run.json not UTF-8": (lambda out, r: _file(out, r, "run.json").write_bytes(b"\xff\xfe{}"),
                           "its run.json: not valid JSON ('utf-8' codec"),
    "run.json a FIFO": (lambda out, r: _replace(_file(out, r, "run.json"), os.mkfifo), "its run.json is a FIFO"),
    "run summary missing": (lambda out, r: _file(out, r, "summary.csv").unlink(), "its summary.csv is missing"),
    "run summary a FIFO": (lambda out, r: _replace(_file(out, r, "summary.csv"), os.mkfifo),
                           "its summary.csv is a FIFO"),
    "run summary not UTF-8": (lambda out, r: _file(out, r, "summary.csv").write_bytes(b"\xff\xfe\n"),
                              "its summary.csv and run.json are not a run's"),
    "a symlink to run 0": (lambda out, r: _as_link(out, r, "00000"), "it is a symbolic link, not a run directory"),
    "a symlink outside the sweep": (_outside, "it is a symbolic link"),
    "a broken symlink": (lambda out, r: _as_link(out, r, "nowhere"), "it is a symbolic link"),
    "a symlink loop": (lambda out, r: _as_link(out, r, f"{r:05d}"), "it is a symbolic link"),
    "a file": (lambda out, r: (shutil.rmtree(_run_dir(out, r)), _run_dir(out, r).write_text("x\n")), "it is a file"),
    "a copy of run 0": (lambda out, r: (shutil.rmtree(_run_dir(out, r)), shutil.copytree(_run_dir(out, 0),
                                                                                          _run_dir(out, r))),
                        "its run.json is of another scenario than this point's"),
    "a run of another seed": (lambda out, r: _edit_run_json(out, r, lambda m: (m.update(seed=7),
                                                                               m["scenario"].update(seed=7))),
                              "its run.json is not of seed 0"),
}
#: Every case in one resume, on runs 1 to 15 (a case per run): one sweep start (plan, pool of
#: workers, figures) for all the runs flown again, instead of one per group of three cases.
CASES = list(FLOWN_AGAIN)
assert len(CASES) == RUNS - 1


def test_a_resume_flies_again_a_run_that_is_not_its_points(cli, done: Path, copy: Path, caplog) -> None:
    cases = CASES
    for run, case in enumerate(cases, start=1):
        FLOWN_AGAIN[case][0](copy, run)
    code, stdout, err = _resume(cli, copy)
    assert code == 0 and f"{RUNS} of {RUNS} runs" in stdout, err
    sweep = copy / "paper-sweep"
    for run, case in enumerate(cases, start=1):
        assert f"sweep run {run}: runs/{run:05d}: {FLOWN_AGAIN[case][1]}" in caplog.text, case
        assert _run_dir(copy, run).is_dir() and not _run_dir(copy, run).is_symlink(), case
        assert os.path.lexists(sweep / "runs" / f".invalid-{run:05d}"), case  # set aside, not deleted
    assert caplog.text.count("the run is flown again") == len(cases)
    # the right rows: the runs flown again give the bytes of the untouched sweep
    assert (sweep / "summary.csv").read_bytes() == (done / "paper-sweep" / "summary.csv").read_bytes()


def test_a_work_directory_on_another_file_system_is_set_aside(cli, done: Path, copy: Path, caplog) -> None:
    shm = Path("/dev/shm")
    if not shm.is_dir() or os.stat(shm).st_dev == os.stat(copy).st_dev:
        pytest.skip("no other file system at /dev/shm")
    elsewhere = Path(tempfile.mkdtemp(dir=shm))
    try:
        runs = copy / "paper-sweep" / "runs"
        shutil.rmtree(runs / "00001")
        shutil.rmtree(runs / ".work")
        (runs / ".work").symlink_to(elsewhere)
        code, stdout, err = _resume(cli, copy)
        assert code == 0 and f"{RUNS} of {RUNS} runs" in stdout, err  # today: exit 0 with 15 rows of 16
        assert "runs/.work: is a symbolic link" in caplog.text
        assert (copy / "paper-sweep" / "summary.csv").read_bytes() == (done / "paper-sweep" / "summary.csv").read_bytes()
    finally:
        shutil.rmtree(elsewhere)


# -- 13: resume with other seeds or another base --------------------------------------------


def test_a_resume_with_other_seeds_is_refused(cli, copy: Path) -> None:
    code, _, err = _resume(cli, copy, "--seed-list", "3")
    assert code == 2 and "holds another sweep (the seeds differ)" in _one_line(err), err
    assert sorted(p.name for p in (copy / "paper-sweep" / "runs").iterdir()) == [".work", *(f"{r:05d}" for r in range(RUNS))]


def test_a_resume_with_another_set_base_is_refused(cli, copy: Path) -> None:
    code, _, err = _resume(cli, copy, "--set", "run.tolerance=1")
    assert code == 2 and "holds another sweep (the base scenario differs)" in _one_line(err), err
    assert sorted(p.name for p in (copy / "paper-sweep" / "runs").iterdir()) == [".work", *(f"{r:05d}" for r in range(RUNS))]


# -- 5: a full disk ---------------------------------------------------------------------------


def test_a_full_disk_writing_the_tables_is_one_line_and_exit_3(cli, tmp_path, monkeypatch) -> None:
    from uavform.atomic_files import write_text_atomically
    from uavform.orchestrator.cli.exit_codes import EXIT_IO
    from uavform.orchestrator.sweeps import engine

    def full(path: Path, text: str) -> Path:
        if Path(path).name == "summary.csv":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return write_text_atomically(path, text)

    monkeypatch.setattr(engine, "write_text_atomically", full)
    code, _, err = cli("sweep", *SWEEP, "--out", str(tmp_path))
    assert code == EXIT_IO == 3, err
    line = _one_line(err)
    assert f"summary.csv: No space left on device; 0 of {RUNS} runs are kept in" in line and "rerun the same command" in line
    assert not (tmp_path / "paper-sweep" / ".lock").exists()  # the lock is released
