"""``uavform sweep``: fly the points of a grid (docs/sweeps.md) and print the runs done by outcome."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable

from uavform.orchestrator.cli.arguments import (
    AddCommand,
    figure_format_argument,
    scenario_argument,
    set_argument,
    workers_arguments,
)
from uavform.orchestrator.cli.exit_codes import EXIT_FAILED, EXIT_IO, EXIT_OK, fail, interrupted
from uavform.orchestrator.cli.inputs import check_backend, overrides_of
from uavform.orchestrator.runs.figure_formats import DEFAULT_FIGURE_FORMAT
from uavform.orchestrator.sweeps.sampling import MAX_SAMPLES, SAMPLERS

__all__ = ["register", "sweep_command"]

log = logging.getLogger(__name__)

#: A plan of at least this many distinct scenarios to validate (about 0.3 ms each) is announced
#: on stderr before its validation starts; any validation longer than a few seconds reports its
#: progress (:data:`uavform.orchestrator.sweeps.plan.PROGRESS_SECONDS`).
ANNOUNCE_POINTS = 500


def _announcer(runs: int, shape: str) -> Callable[[int, int], None]:
    """``progress(done, total)`` for :func:`~uavform.orchestrator.sweeps.plan.plan_sweep`: one
    line on stderr before a large validation, then one per progress call."""

    def progress(done: int, total: int) -> None:
        if done == 0:
            if total >= ANNOUNCE_POINTS:
                print(f"uavform: sweep of {runs} runs ({shape}): validating {total} distinct scenarios",
                      file=sys.stderr, flush=True)
        else:
            print(f"uavform: sweep: validated {done} of {total} scenarios", file=sys.stderr, flush=True)

    return progress


def _quiet_dask() -> None:
    """Dask's own loggers at WARNING: distributed sets its ``distributed`` logger to INFO when
    imported, and its records reach the root handler (``uavform: INFO: Start Nanny at ...``)."""
    try:
        import distributed  # noqa: F401 - the import configures its loggers; set them after it
    except ImportError:
        return  # plan_sweep says how to install it
    for name in ("distributed", "dask"):
        logging.getLogger(name).setLevel(logging.WARNING)


def sweep_command(args: argparse.Namespace) -> int:
    """Exit 0 when every run has its row, 1 when a run failed or has no row (its Dask scheduler
    lost), 3 when a run or a file could not be written (a full disk), 130/143 when interrupted."""
    from uavform.orchestrator.scenario import load_scenario, resolve_scenario
    from uavform.orchestrator.sweeps.engine import run_sweep
    from uavform.orchestrator.sweeps.figures import sweep_figures, sweep_prediction
    from uavform.orchestrator.sweeps.plan import plan_sweep
    from uavform.orchestrator.sweeps.spec import sweep_spec

    check_backend(args)
    if args.dask is not None and not getattr(args, "verbose", False):
        _quiet_dask()
    fixed = overrides_of(args.overrides)
    source = resolve_scenario(args.scenario)
    spec = sweep_spec(args.grid, args.zip, file=args.file, seeds=args.seeds, seed_list=args.seed_list,
                      default_seed=load_scenario(source, fixed).seed, samples=args.sample, n_samples=args.samples,
                      sampler=args.sampler, sample_seed=args.sample_seed)
    plan = plan_sweep(source, spec, out=args.out, label=args.name, workers=args.workers, dask=args.dask,
                      keep_runs=args.keep_runs, fixed=fixed, progress=_announcer(spec.size, spec.shape))
    result = run_sweep(plan, progress=not args.quiet and sys.stderr.isatty())
    if not result.interrupted and not result.stopped and result.done:
        try:
            sweep_prediction(plan) if args.no_plots else sweep_figures(plan, args.figure_format or DEFAULT_FIGURE_FORMAT)
        except (OSError, ValueError) as exc:
            log.warning("%s: figures not written: %s", plan.directory, exc)
    print(result.line)
    if result.interrupted:
        return interrupted()
    if result.stopped:  # the Dask scheduler went away
        return fail(f"{result.stopped}: {result.done} of {result.runs} runs are kept in {result.directory}; start the "
                    f"scheduler again and rerun the same command to resume", EXIT_FAILED)
    if result.lost:
        first, why = next(iter(sorted(result.lost.items())))
        more = f" ({len(result.lost) - 1} more)" if len(result.lost) > 1 else ""
        return fail(f"{len(result.lost)} of {result.runs} runs have no row: sweep run {first}: {why}{more}; "
                    f"rerun the same command to fly them", EXIT_IO if result.lost_to_io else EXIT_FAILED)
    return EXIT_FAILED if result.statuses.get("failed") else EXIT_OK


def register(add: AddCommand) -> None:
    """``uavform sweep [SCENARIO] --grid KEY=V1,V2,... [--zip ...] [--file SWEEP.toml] ...``."""
    sweep = add(
        "sweep", sweep_command,
        help="fly a scenario over a grid of keys and seeds, on local workers or a Dask cluster",
        description="Run the cartesian product of the grids (times the seeds), each point a full "
        "co-simulation as 'uavform run' flies it, and write summary.csv (one row per run), "
        "timings.csv and sweep.json (docs/sweeps.md). Every point is validated before any run "
        "starts. The same command with the same --out resumes an interrupted sweep. Exit code 0 "
        "when every run has its row, 1 when a run failed (or has no row: the Dask scheduler lost), 2 on bad input, "
        "3 when a run "
        "or a file could not be written (a full disk; what was written is kept), 130/143 when interrupted.",
    )
    scenario_argument(sweep)
    set_argument(sweep, "override a scenario key for every run (as for run), e.g. --set run.duration=30")
    sweep.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                       help="one axis: a scenario key and its values (TOML literals, as for run --set), "
                       "e.g. --grid comms.default.delay=0,0.05,0.1; several --grid multiply")
    sweep.add_argument("--zip", action="append", default=[], metavar="KEY=V1,V2,...",
                       help="keys varied together: all --zip options form one axis (as many values each)")
    sweep.add_argument("--file", default=None, metavar="SWEEP.toml",
                       help="a sweep file with a [sweep] table (grid, zip, seeds) instead of --grid/--zip")
    sweep.add_argument("--sample", action="append", default=[], metavar="KEY=DIST",
                       help="an uncertain key: DIST is uniform(a,b), normal(m,s) or choice(v1,v2,...); all "
                       "--sample options form one axis of --samples points (docs/sweeps.md)")
    sweep.add_argument("--samples", type=int, default=None, metavar="K",
                       help=f"the number of sampled points (at most {MAX_SAMPLES})")
    sweep.add_argument("--sampler", choices=SAMPLERS, default=SAMPLERS[0],
                       help=f"the space-filling design of the samples (default: {SAMPLERS[0]}, a Latin hypercube; "
                       "sobol: a scrambled Sobol sequence, K a power of 2)")
    sweep.add_argument("--sample-seed", type=int, default=0, metavar="S",
                       help="the seed of the sampling (default 0; recorded in sweep.json)")
    seeds = sweep.add_mutually_exclusive_group()
    seeds.add_argument("--seeds", type=int, default=None, metavar="K", help="seeds 0..K-1 for every point")
    seeds.add_argument("--seed-list", default=None, metavar="S1,S2,...", help="these seeds for every point")
    workers_arguments(sweep)
    sweep.add_argument("--out", default=None, metavar="DIR",
                       help="the sweep directory, or its parent (default: a new results/<label>); "
                       "an existing sweep there is resumed")
    sweep.add_argument("--keep-runs", action="store_true",
                       help="keep every run's full directory (CSV files, tlogs; figures are never drawn); "
                       "without it a run keeps run.json, summary.csv and a decimated trajectories.csv")
    sweep.add_argument("--name", default=None, metavar="LABEL",
                       help="the sweep's label (default: <scenario name>-sweep)")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar (drawn only when stderr is a terminal)")
    sweep.add_argument("--no-plots", action="store_true",
                       help="draw no figures (prediction.json is still written when a delay is swept)")
    figure_format_argument(sweep, "the sweep's figures")
