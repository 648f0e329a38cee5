"""The index of an output root (``uavform runs``): one row per run or sweep directory under it.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from uavform.orchestrator.analysis.runs import ABSENT, directory_kind, load_run, modified_utc, scenario_keys
from uavform.orchestrator.analysis.sweeps import load_sweep, read_sweep_meta
from uavform.orchestrator.runs.verdict import category_of
from uavform.orchestrator.sweeps.rows import STATUSES

log = logging.getLogger(__name__)

#: ``run_index`` looks at no more than this many entries of the output root.
MAX_INDEX_ENTRIES = 10_000


def _source_keys(source: str, cache: dict[str, dict[str, Any] | None]) -> dict[str, Any] | None:
    """The flattened plain form of the scenario file ``source`` as it loads now (None if it
    does not), as ``run.json`` would hold it."""
    if source not in cache:
        from uavform.orchestrator.runs.metadata import plain_data
        from uavform.orchestrator.scenario import ScenarioError, load_scenario

        try:
            cache[source] = scenario_keys(json.loads(json.dumps(plain_data(load_scenario(source)))))
        except (ScenarioError, OSError, TypeError, ValueError) as exc:
            log.info("%s: not loadable (%s); its runs' overrides are unknown", source, exc)
            cache[source] = None
    return cache[source]


def _value_text(value: Any) -> str:
    return json.dumps(value) if isinstance(value, (list, dict, bool)) or value is None else str(value)


def _run_overrides(meta: Mapping[str, Any], cache: dict[str, dict[str, Any] | None]) -> str:
    """``key=value, ...``: where the run's scenario differs from its source file as it loads now."""
    source = meta["scenario"].get("source")
    if not source:
        return ""
    base = _source_keys(str(source), cache)
    if base is None:
        return f"? ({source} does not load)"
    flat = scenario_keys(meta["scenario"])
    keys = [k for k in dict.fromkeys([*flat, *base]) if k != "source"]
    return ", ".join(f"{k}={_value_text(flat.get(k))}" for k in keys if flat.get(k, ABSENT) != base.get(k, ABSENT))


#: Columns of :func:`run_index`.
INDEX_COLUMNS = ("name", "kind", "date", "scenario", "overrides", "status", "verdict", "path")


def _run_entry(path: Path, cache: dict[str, dict[str, Any] | None]) -> dict[str, Any]:
    run = load_run(path)
    missing = run.meta.get("files_missing") or []
    status = run.status + (f" (missing: {', '.join(map(str, missing))})" if missing else "")
    verdict = run.verdict
    judged = "no verdict" if verdict is None else category_of(verdict) + (
        f" ({verdict['reason']})" if verdict.get("reason") else "")
    return {"kind": "run", "date": modified_utc(path / "run.json"), "scenario": str(run.scenario.get("name", "")),
            "overrides": _run_overrides(run.meta, cache), "status": status, "verdict": judged}


def _sweep_entry(path: Path) -> dict[str, Any]:
    meta = read_sweep_meta(path)
    axes = "; ".join(f"{'+'.join(a['keys'])} ({len(a['values'])} values)" for a in meta["axes"])
    frame = load_sweep(path)
    counts = frame["status"].value_counts()
    done = ", ".join(f"{int(counts[s])} {s}" for s in STATUSES if s in counts)
    scenario = meta.get("scenario") if isinstance(meta.get("scenario"), dict) else {}
    return {"kind": "sweep", "date": modified_utc(path / "sweep.json"), "scenario": str(scenario.get("name", "")),
            "overrides": f"{axes + '; ' if axes else ''}seeds ({len(meta['seeds'])})",
            "status": f"{len(frame)}/{meta['runs']} runs" + (f": {done}" if done else ""),
            "verdict": ", ".join(f"{int(n)} {v}" for v, n in frame["verdict"].value_counts().items()) or "no run"}


def run_index(root: str | Path = "results") -> pd.DataFrame:
    """The run and sweep directories directly under ``root`` (default ``results``), oldest
    first: ``name``, ``kind`` (run, sweep), ``date`` (UTC, of run.json / sweep.json),
    ``scenario`` (name), ``overrides`` (a run: the keys where its scenario differs from its
    source file as that loads now; a sweep: its axes and seeds), ``status``, ``verdict``,
    ``path``. An entry that cannot be read is listed with status ``unreadable`` and why;
    hidden entries (``.*``, e.g. partial runs) and other directories are left out. An entry
    that cannot even be looked at (a symlink loop, a dangling or unreadable mount) is skipped
    with a warning (naming why) and its name is in ``attrs["skipped"]``: the rest is listed."""
    root = Path(root)
    if not root.is_dir():
        what = "no such directory" if not root.exists() else "not a directory"
        raise ValueError(f"{root}: {what} (expected an output root holding run or sweep directories, e.g. results)")
    entries: list[Path] = []
    skipped: list[tuple[str, str]] = []
    try:
        with os.scandir(root) as scan:
            for n, entry in enumerate(scan):
                if n >= MAX_INDEX_ENTRIES:
                    log.warning("%s: more than %d entries; the index lists the first %d read", root, MAX_INDEX_ENTRIES,
                                MAX_INDEX_ENTRIES)
                    break
                if entry.name.startswith("."):
                    continue
                try:
                    if entry.is_dir():
                        entries.append(Path(entry.path))
                except OSError as exc:  # a symlink loop (ELOOP), a stale mount...
                    skipped.append((entry.name, str(exc.strerror or exc)))
    except OSError as exc:
        raise ValueError(f"{root}: cannot read the directory: {exc.strerror or exc}") from None
    cache: dict[str, dict[str, Any] | None] = {}
    rows = []
    for path in sorted(entries):
        try:
            kind = directory_kind(path)
        except ValueError:
            continue
        except OSError as exc:
            skipped.append((path.name, str(exc.strerror or exc)))
            continue
        try:
            row = _sweep_entry(path) if kind == "sweep" else _run_entry(path, cache)
        except (ValueError, OSError) as exc:
            why = str(exc) if isinstance(exc, ValueError) else f"{path}: cannot read: {exc.strerror or exc}"
            row = {"kind": kind, "date": "", "scenario": "", "overrides": "", "status": "unreadable",
                   "verdict": why}
        rows.append({"name": path.name, **row, "path": str(path)})
    if skipped:
        log.warning("%s: %d entr%s skipped, cannot be read: %s", root, len(skipped), "y" if len(skipped) == 1 else "ies",
                    "; ".join(f"{name} ({why})" for name, why in sorted(skipped)[:5]) + ("; ..." if len(skipped) > 5 else ""))
    frame = pd.DataFrame(rows, columns=list(INDEX_COLUMNS))
    frame = frame.sort_values(["date", "name"], kind="stable", ignore_index=True)
    frame.attrs["skipped"] = sorted(name for name, _ in skipped)
    return frame
