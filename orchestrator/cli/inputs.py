"""The scenario a command line names: ``SCENARIO`` (a file or a bundled name) and ``--set``."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import TYPE_CHECKING

from uavform.orchestrator.cli.exit_codes import InputError

if TYPE_CHECKING:
    from uavform.orchestrator.scenario import Scenario

__all__ = ["check_backend", "overrides_of", "scenario_of"]


def overrides_of(items: Sequence[str]) -> dict[str, str]:
    """``--set KEY=VALUE`` items as {key: TOML value text}; :class:`InputError` for one that
    is not ``KEY=VALUE``."""
    overrides = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(f"--set expects KEY=VALUE, got {item!r}")
        overrides[key.strip()] = value.strip()
    return overrides


def scenario_of(args: argparse.Namespace) -> Scenario:
    """The scenario ``args.scenario`` names, with its ``--set`` overrides if the command has
    them; :class:`InputError` (a bad override) or ScenarioError (unreadable or invalid)."""
    from uavform.orchestrator.scenario import load_scenario, resolve_scenario

    overrides = overrides_of(getattr(args, "overrides", None) or ())
    return load_scenario(resolve_scenario(args.scenario), overrides)


def check_backend(args: argparse.Namespace) -> None:
    """``--workers`` only with local workers or ``--dask local``: a cluster has its own."""
    if args.dask not in (None, "local") and args.workers is not None:
        raise InputError(f"--workers is for local workers or --dask local; the cluster at --dask {args.dask} "
                         f"has its own workers")
