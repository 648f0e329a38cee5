"""Planning a sweep: every point validated (``load_scenario`` with its overrides, the same
validation as ``--set``), the sweep directory chosen (or an existing one checked for resume)
and, for Dask, the cluster connected, before anything runs.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uavform.orchestrator.cosim.gains import synthesis_key
from uavform.orchestrator.runs.metadata import plain_data
from uavform.orchestrator.runs.provenance import source_revision, versions
from uavform.orchestrator.scenario import Scenario, load_scenario
from uavform.orchestrator.scenario.errors import toml_literal
from uavform.orchestrator.scenario.schema import NAME, NAME_RULE
from uavform.orchestrator.sweeps.spec import Point, SweepSpec

#: How long ``--dask ADDRESS`` may take to connect (s).
DASK_CONNECT_TIMEOUT = 3.0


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


def normalised_json(data: Any) -> Any:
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
        before = json.loads((plan.directory / "sweep.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SweepError(f"{plan.directory}: unreadable sweep.json: {exc}") from None
    now = normalised_json(plan.description())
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

