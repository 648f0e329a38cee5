"""``uavform run``: fly a scenario into a new run directory; print its summary table and the line
with how the flight ended and its verdict."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uavform.orchestrator.cli.arguments import (
    AddCommand,
    figure_format_argument,
    scenario_argument,
    set_argument,
    table_format_argument,
)
from uavform.orchestrator.cli.exit_codes import EXIT_FAILED, EXIT_IO, FLIGHT_EXITS, exit_for, fail, interrupted
from uavform.orchestrator.cli.inputs import scenario_of
from uavform.orchestrator.cli.tables import print_run_table
from uavform.orchestrator.runs.figure_formats import DEFAULT_FIGURE_FORMAT

__all__ = ["register", "run_command"]


def run_command(args: argparse.Namespace) -> int:
    """Exit by the verdict (:data:`FLIGHT_EXITS`: 0 converged, 1 diverged, 4 steady offset, 5
    oscillating, 6 not settled), 3 when its results could not all be written (the line, on
    stderr, names what is missing), 130/143 interrupted."""
    from uavform.orchestrator.runs.directory import check_root
    from uavform.orchestrator.runs.run import run_scenario

    scenario = scenario_of(args)
    out_root = Path("results") if args.out is None else check_root(args.out)  # --out '' refused
    mavlink_out = None
    if args.mavlink_out:
        from uavform.orchestrator.cosim.live import parse_host_port

        mavlink_out = parse_host_port(args.mavlink_out)  # ValueError: bad input
    try:
        outcome = run_scenario(scenario, out_root, progress=not args.quiet and sys.stderr.isatty(), realtime=args.realtime,
                               mavlink_out=mavlink_out, keep_partial=args.keep_partial, figures=not args.no_figures,
                               figure_format=args.figure_format or DEFAULT_FIGURE_FORMAT)
    except Exception as exc:  # noqa: BLE001 - exit_for re-raises what its table does not know
        return exit_for(exc, args.command, scenario.name)
    if not args.quiet and outcome.verdict is not None:
        print_run_table(outcome.summary, outcome.verdict.as_dict(), args.format)
    line_to = sys.stdout if args.format == "text" else sys.stderr  # --format md > table.md: only the table
    if outcome.status == "interrupted":
        print(outcome.line, file=line_to)
        return interrupted()
    if outcome.write_error:  # a full disk: what was written is kept, the line names what is missing
        return fail(outcome.line, EXIT_IO)
    print(outcome.line, file=line_to)
    if outcome.files_missing:
        return interrupted()
    judged = outcome.verdict
    if outcome.status == "completed" and judged.category == "converged" and not judged.converged:
        return EXIT_FAILED  # judged converged, but the OS lost datagrams: not the scenario's flight
    return FLIGHT_EXITS.get(judged.category, EXIT_FAILED)


def register(add: AddCommand) -> None:
    """``uavform run [SCENARIO] [--set KEY=VALUE ...] [--out DIR] ...``."""
    run = add(
        "run", run_command, help="fly a scenario: FMUs, formation controllers and MAVLink links in lockstep",
        description="Fly the formation of a scenario (default: the paper's) in lockstep "
        "co-simulation and write a new run directory with CSV results, run.json, MAVLink "
        "telemetry logs (tlogs/<node>.tlog, gcs.tlog) and the paper's figures. Exit code by the verdict (the "
        "scenario's run.tolerance, run.oscillation_tolerance over run.verdict_window): 0 converged, 1 "
        "diverged, 4 a steady offset, 5 oscillating, 6 not settled; 130 when interrupted, 2 on bad input or a loop the pre-flight check "
        "refuses (run.preflight), 3 when the results could not all be written (a full disk: what was written "
        "is kept, run.json's files_missing names the rest).",
    )
    scenario_argument(run)
    set_argument(run, "override a scenario key (TOML value), e.g. --set run.duration=10")
    run.add_argument("--out", default=None, help="directory that receives the run directory (default: results/)")
    run.add_argument("--realtime", action="store_true", help="pace the flight to the wall clock")
    run.add_argument("--mavlink-out", default=None, metavar="HOST:PORT",
                     help="send the ground-station stream (gcs.tlog: every UAV's HEARTBEAT, origin, home, "
                     "positions and attitude) live to this UDP address")
    run.add_argument("--quiet", action="store_true", help="no progress bar and no summary table (the bar draws only when stderr is a terminal)")
    run.add_argument("--no-figures", action="store_true", help="do not draw the paper's figures (faster)")
    figure_format_argument(run, "the paper's figures")
    table_format_argument(run, "the per-UAV table (csv: summary.csv's columns; not text: the line on stderr)")
    run.add_argument("--keep-partial", action="store_true",
                     help="keep stale partial run directories left by processes that are gone "
                     "(by default they are reported and removed)")
