"""Planning a sweep: every point validated (its overrides on the scenario file's text, read once,
with the validation of ``--set``: :class:`~uavform.orchestrator.scenario.files.ScenarioVariants`;
each distinct scenario once, not once per seed), the sweep directory
chosen (or an existing one checked for resume: its ``sweep.json`` read bounded, as a regular
file, and compared) and, for Dask, the cluster connected, before anything runs.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import math
import os
import stat
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uavform.orchestrator.cosim.gains import synthesis_key
from uavform.orchestrator.runs.directory import RunDirectoryError, check_root
from uavform.orchestrator.runs.metadata import plain_data
from uavform.orchestrator.runs.provenance import source_revision, versions
from uavform.orchestrator.scenario import Scenario
from uavform.orchestrator.scenario.files import ScenarioVariants
from uavform.orchestrator.scenario.errors import toml_literal
from uavform.orchestrator.scenario.schema import NAME, NAME_RULE
from uavform.orchestrator.sweeps.spec import Point, SweepSpec

#: How long ``--dask ADDRESS`` may take to connect (s).
DASK_CONNECT_TIMEOUT = 3.0


#: Seconds between two calls of a validation's ``progress`` (:func:`plan_sweep`).
PROGRESS_SECONDS = 5.0

#: At most this many bytes of a sweep.json are read per run of the plan, above
#: :data:`~uavform.orchestrator.analysis.reading.MAX_JSON_BYTES` (a point takes 100 to 200
#: bytes of its indented JSON: 18 MB for 100,000 points of three keys).
SWEEP_JSON_BYTES_PER_RUN = 1024

#: What a sweep directory may hold before its ``sweep.json`` is written (a sweep stopped
#: between its ``mkdir`` and its first write); anything else there is not a sweep's.
_FRESH = {"runs", ".lock"}

#: The rate (Hz) at most of the trajectory every run of a sweep keeps (``run.log_rate``, every
#: k-th step) when neither the scenario, ``--set`` nor an axis sets ``run.log_rate``: enough for
#: ``uavform compare`` and its error plot on any sweep run, a tenth of the 100 Hz log. The
#: metrics are computed from every step whatever the rate (summary.csv does not change).
SWEEP_LOG_RATE = 10.0
#: The key whose value (a point's own, else the base scenario's) decides whether a run keeps
#: its trajectories.csv, and at what rate.
LOG_RATE_KEY = "run.log_rate"


class SweepError(ValueError):
    """A sweep that cannot start (one-line message): a bad point, output directory or cluster."""


class SweepIOError(OSError):
    """A sweep's own file (sweep.json, summary.csv, timings.csv, a directory) could not be
    written: a full disk, a read-only or failing file system (one-line message; what was
    written is kept and the same command resumes)."""


#: ``progress(done, total)``: called as the distinct scenarios of a plan are validated.
Progress = Callable[[int, int], None]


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
    defaults: Mapping[str, str] = field(default_factory=dict)
    """What the sweep sets for every point that its scenario, ``--set`` and axes leave unset
    (:func:`sweep_defaults`: the run.log_rate of :data:`SWEEP_LOG_RATE`)."""
    client: Any = field(default=None, repr=False)
    cluster: Any = field(default=None, repr=False)
    scenarios: dict[int, str] = field(default_factory=dict, repr=False)
    """For a resumed sweep: the :func:`scenario_fingerprint` of each grid point's scenario, by the
    run number of its first seed (the run directories found are checked against it)."""
    variants: ScenarioVariants | None = field(default=None, repr=False)
    """The scenario file's text as the plan read it (once), to load every point's scenario
    from (:meth:`scenario`); None: read ``source`` again."""
    validated: dict[int, Scenario] = field(default_factory=dict, repr=False)
    """The scenarios the plan validated, by run (the first seed of each grid point), until the
    sweep's pre-flight has used them (:meth:`scenario`, :meth:`forget_validated`)."""

    @property
    def runs_dir(self) -> Path:
        return self.directory / "runs"

    def overrides_of(self, point: Point) -> dict[str, str]:
        """Every override of ``point``'s run: the sweep's defaults, the fixed ones, then its swept values."""
        return {**self.defaults, **self.fixed, **point.override_texts()}

    def scenario(self, point: Point) -> Scenario:
        """``point``'s scenario (:meth:`overrides_of` on the plan's scenario text), validated:
        the one the plan validated if it still holds it, else loaded."""
        if (validated := self.validated.get(point.run)) is not None:
            return validated
        if self.variants is None:
            self.variants = ScenarioVariants.read(self.source)
        return self.variants.load(self.overrides_of(point))

    def forget_validated(self) -> None:
        """Drop the scenarios the plan validated (:attr:`validated`): a point's scenario is
        loaded again when asked for."""
        self.validated.clear()

    def fingerprint(self, point: Point) -> str | None:
        """The :func:`scenario_fingerprint` of ``point``'s scenario (resumed sweeps only)."""
        return self.scenarios.get(point.run - point.run % len(self.spec.seeds))

    def description(self) -> dict[str, Any]:
        """``sweep.json``."""
        return {"label": self.directory.name, "scenario": plain_data(self.base), "set": dict(self.fixed),
                "defaults": dict(self.defaults),
                "axes": [a.as_dict() for a in self.spec.axes], "seeds": list(self.spec.seeds),
                "runs": len(self.points), "points": [p.as_dict() for p in self.points],
                "versions": versions(), "git": source_revision(), "workers": self.workers,
                "backend": "dask" if self.dask else "processes"}


def sweep_defaults(base: Scenario, swept: set[str] | frozenset[str], keep_runs: bool = False) -> dict[str, str]:
    """What a sweep sets for every run unless told otherwise (key -> TOML value text): when
    neither the ``base`` scenario (the file and ``--set``) nor a ``swept`` key sets
    ``run.log_rate``, nor is ``run.step`` swept, nor are the runs kept whole (``keep_runs``:
    their trajectories at every step, as ``uavform run`` writes them), the fastest rate of at
    most :data:`SWEEP_LOG_RATE` that is a whole number of ``run.step``: 10 Hz at the default
    0.01 s (every 10th step), every step when the step is 0.1 s or longer."""
    if keep_runs or base.run.log_rate is not None or LOG_RATE_KEY in swept or "run.step" in swept:
        return {}
    step = base.run.step
    every = max(1, math.ceil(1.0 / (SWEEP_LOG_RATE * step) - 1e-9))
    return {LOG_RATE_KEY: repr(1.0 / (every * step))}


def normalised_json(data: Any) -> Any:
    """``data`` as it reads back from JSON."""
    return json.loads(json.dumps(data, default=str))


def scenario_fingerprint(scenario: Any) -> str:
    """A digest of a resolved scenario as run.json holds it (``normalised_json(plain_data(s))``),
    its ``seed`` left out: equal for the runs of one grid point."""
    data = {k: v for k, v in scenario.items() if k != "seed"} if isinstance(scenario, dict) else scenario
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def _checked_out(out: str | Path) -> Path:
    """``--out`` checked by the one output-path check of run and sweep
    (:func:`~uavform.orchestrator.runs.directory.check_root`), as a :class:`SweepError`."""
    try:
        return check_root(out)
    except RunDirectoryError as exc:
        raise SweepError(f"--out {exc}") from None


#: How a file type found where another is expected is named in messages.
FILE_KINDS = {stat.S_IFLNK: "a symbolic link", stat.S_IFREG: "a file", stat.S_IFDIR: "a directory",
              stat.S_IFIFO: "a FIFO", stat.S_IFSOCK: "a socket", stat.S_IFCHR: "a device", stat.S_IFBLK: "a device"}


def entry_type(path: Path) -> int | None:
    """``path``'s own file type (``stat.S_IFMT`` of its lstat: a symlink is a symlink, never
    followed), None when nothing is there; OSError when it cannot be looked at."""
    try:
        return stat.S_IFMT(os.lstat(path).st_mode)
    except FileNotFoundError:
        return None


def _entry_type(path: Path) -> int | None:
    """:func:`entry_type`, as a :class:`SweepError` when ``path`` cannot be looked at."""
    try:
        return entry_type(path)
    except OSError as exc:
        raise SweepError(f"{path}: cannot inspect: {exc.strerror or exc}") from None


def _sweep_directory(base: Scenario, out: str | Path | None, label: str | None) -> tuple[Path, bool]:
    """``(directory, resumed)``: ``--out DIR`` holding a sweep.json is that sweep; else
    ``DIR/<label>`` (resumed if it holds one); without ``--out``, a new ``results/<label>``
    (suffix -2, -3 ... if taken). Whatever is named ``sweep.json`` there (a FIFO, a directory,
    a symlink) makes it a resume, checked by :func:`_check_resumable`; an existing directory
    without one must hold nothing but an empty ``runs/``."""
    name = label or f"{base.name}-sweep"
    if NAME.fullmatch(name) is None or name.startswith("."):
        raise SweepError(f"--name: must be {NAME_RULE}, got {name!r}")
    if out is not None:
        root = _checked_out(out)
        if _entry_type(root / "sweep.json") is not None:
            return root, True
        directory = root / name
        _checked_out(directory)
        if _entry_type(directory / "sweep.json") is not None:
            return directory, True
        _check_fresh(directory)
        return directory, False
    root = _checked_out(Path("results"))
    for k in range(1, 10_000):
        candidate = root / (name if k == 1 else f"{name}-{k}")
        if not os.path.lexists(candidate):
            return candidate, False
    raise SweepError(f"{root}: no free sweep directory name for {name!r}")


def _check_fresh(directory: Path) -> None:
    """A directory without sweep.json may be a new sweep's only if it holds at most an empty
    ``runs/`` (and a lock): runs found there would be taken as this sweep's."""
    if _entry_type(directory) != stat.S_IFDIR:
        return  # absent (check_root judged its parent)
    try:
        entries = {e.name: e for e in os.scandir(directory)}
        runs = directory / "runs"
        empty_runs = _entry_type(runs) == stat.S_IFDIR and not [e for e in os.scandir(runs)
                                                                if e.name != ".work"]
    except OSError as exc:
        raise SweepError(f"--out {directory}: cannot list: {exc.strerror or exc}") from None
    if set(entries) - _FRESH or ("runs" in entries and not empty_runs):
        raise SweepError(f"--out {directory}: the directory exists and is not a sweep directory (it has no "
                         f"sweep.json); give another --out or --name")


def plan_sweep(source: Path | None, spec: SweepSpec, *, out: str | Path | None = None, label: str | None = None,
               workers: int | None = None, dask: str | None = None, keep_runs: bool = False,
               fixed: Mapping[str, str] | None = None, progress: Progress | None = None) -> SweepPlan:
    """Validate every point of ``spec`` on the scenario ``source`` (with the ``fixed``
    overrides, key -> TOML value text, applied to every point) and prepare the sweep
    directory; connect to Dask if asked. Raises :class:`SweepError` or ``ScenarioError`` (one
    line) before anything runs.

    The points of one grid point that differ only by their seed share a scenario but for
    ``seed`` (checked by the spec): each distinct scenario is loaded once. ``progress(done,
    total)`` (distinct scenarios) is called before the first and then every
    :data:`PROGRESS_SECONDS`."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SweepError(f"--workers: must be an integer >= 1, got {workers!r}")
    workers = workers or os.cpu_count() or 1
    fixed = dict(fixed or {})
    if both := sorted(set(fixed) & {k for axis in spec.axes for k in axis.keys}):
        raise SweepError(f"--set {both[0]}: the key is also swept; set it in one place")
    variants = ScenarioVariants.read(source)  # one text for every point, even if the file changes meanwhile
    base = variants.load(fixed)
    defaults = sweep_defaults(base, {k for axis in spec.axes for k in axis.keys}, keep_runs)
    if defaults:  # what load_scenario(source, {**defaults, **fixed}) gives, without validating it again
        base = dataclasses.replace(base, run=dataclasses.replace(base.run, log_rate=float(defaults[LOG_RATE_KEY])))
    directory, resumed = _sweep_directory(base, out, label)
    points = spec.points
    scenarios: dict[int, str] | None = {} if resumed else None
    validated: dict[int, Scenario] = {}
    synthesis = _validate(variants, {**defaults, **fixed}, points, len(spec.seeds), progress, scenarios, validated)
    representative: dict[str, int] = {}
    for point in points:
        representative.setdefault(synthesis[point.run], point.run)
    plan = SweepPlan(source, base, spec, points, synthesis, representative, directory, resumed, workers, dask,
                     keep_runs, fixed, defaults, scenarios=scenarios or {}, variants=variants, validated=validated)
    if resumed:
        _check_resumable(plan)
    if dask is not None:
        plan.client, plan.cluster = _dask_client(dask, workers)
    return plan


def _validate(variants: ScenarioVariants, fixed: Mapping[str, str], points: list[Point], seeds: int,
              progress: Progress | None, scenarios: dict[int, str] | None,
              validated: dict[int, Scenario]) -> dict[int, str]:
    """Every point's synthesis key, each distinct scenario (a grid point: ``seeds`` consecutive
    points, seeds innermost) loaded once (into ``validated``, by run); ``ScenarioError`` naming
    the first bad point. With ``scenarios`` (a resume), each grid point's
    :func:`scenario_fingerprint` is put there."""
    synthesis: dict[int, str] = {}
    total = len(points) // seeds
    last = time.monotonic()
    if progress is not None:
        progress(0, total)
    for done, first in enumerate(range(0, len(points), seeds)):
        point = points[first]
        try:
            scenario = variants.load({**fixed, **point.override_texts()})
        except ValueError as exc:  # ScenarioError: the scenario's own message, naming the key
            shown = ", ".join(f"{k}={toml_literal(v)}" for k, v in point.overrides.items())
            raise type(exc)(f"{exc} (sweep run {point.run}: {shown}, seed {point.seed})") from None
        validated[first] = scenario
        key = synthesis_key(scenario)  # the seed is no synthesis input
        if scenarios is not None:
            scenarios[first] = scenario_fingerprint(normalised_json(plain_data(scenario)))
        for run in range(first, first + seeds):
            synthesis[run] = key
        if progress is not None and time.monotonic() - last >= PROGRESS_SECONDS:
            last = time.monotonic()
            progress(done + 1, total)
    return synthesis


def _check_resumable(plan: SweepPlan) -> None:
    """The sweep.json found is a regular file (not a symlink, FIFO, device or directory), at most
    :data:`~uavform.orchestrator.analysis.reading.MAX_JSON_BYTES` plus
    :data:`SWEEP_JSON_BYTES_PER_RUN` per run, a UTF-8 JSON object with the fields a sweep
    writes, and describes this sweep: the same axes, seeds and base scenario."""
    # Imported here: the analysis package imports this module (its sweeps read SWEEP_JSON_BYTES_PER_RUN).
    from uavform.orchestrator.analysis.reading import MAX_JSON_BYTES
    from uavform.orchestrator.analysis.reading import _read_bytes as read_bytes  # the one bounded reader

    path = plan.directory / "sweep.json"
    kind = _entry_type(path)
    if kind != stat.S_IFREG:
        raise SweepError(f"{path}: {FILE_KINDS.get(kind, 'not a regular file')}, not the sweep.json a sweep "
                         f"writes; give another --out")
    try:
        limit = MAX_JSON_BYTES + SWEEP_JSON_BYTES_PER_RUN * len(plan.points)
        before = json.loads(read_bytes(path, limit).decode("utf-8"))
    except (ValueError, RecursionError) as exc:  # too large, not UTF-8, not JSON
        first = (str(exc).splitlines() or [type(exc).__name__])[0][:200]
        raise SweepError(f"cannot resume: {path}: not a sweep.json ({first}); give another --out") from None
    if not isinstance(before, dict):
        raise SweepError(f"cannot resume: {path}: expected a JSON object, got {type(before).__name__}; "
                         f"give another --out")
    kinds = {"axes": list, "seeds": list, "scenario": dict, "points": list}
    if bad := [k for k, t in kinds.items() if not isinstance(before.get(k), t)]:
        raise SweepError(f"{path}: not a sweep's sweep.json (its {bad[0]!r} is missing or of the wrong type); "
                         f"give another --out")
    now = normalised_json(plan.description())
    differ = [k for k in ("axes", "seeds", "scenario") if before.get(k) != now[k]]
    if differ:
        what = {"axes": "the grid differs", "seeds": "the seeds differ", "scenario": "the base scenario differs"}
        raise SweepError(f"{plan.directory}: holds another sweep ({', '.join(what[k] for k in differ)}); "
                         f"resume it with its own grid, seeds and --set, or give another --out")


def io_error(path: Path, exc: OSError, done: str = "") -> SweepIOError:
    """The :class:`SweepIOError` of ``exc`` writing ``path``: one line, naming the path and the
    system's reason (``No space left on device``), and what was kept (``done``)."""
    reason = exc.strerror or str(exc)
    hint = " (free some space, then rerun the same command to resume)" if exc.errno in (
        errno.ENOSPC, errno.EDQUOT) else " (rerun the same command to resume)"
    return SweepIOError(f"cannot write {path}: {reason}{done and f'; {done}'}{hint}")


def _dask_client(address: str, workers: int) -> tuple[Any, Any]:
    """A Dask ``Client`` on ``address``, or on a new ``LocalCluster`` for ``"local"``."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise SweepError("--dask needs dask.distributed, which is not installed: install uavform[cluster] "
                         "(pip install 'uavform[cluster]')") from None
    if address == "local":
        import dask

        from uavform.orchestrator.sweeps.remote import CPU_BOUND_DASK_CONFIG

        with dask.config.set(CPU_BOUND_DASK_CONFIG):  # the nannies hand it to their workers
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        return Client(cluster), cluster
    try:
        return Client(address, timeout=DASK_CONNECT_TIMEOUT), None
    except (OSError, TimeoutError, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise SweepError(f"--dask {address}: cannot reach the Dask scheduler within "
                         f"{DASK_CONNECT_TIMEOUT:g} s: {first}") from None

