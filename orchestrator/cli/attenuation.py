"""``uavform attenuation``: the gain from Omega to z measured on the co-simulation at each
frequency, beside the linear predictions and gamma (:mod:`uavform.orchestrator.analysis.attenuation`)."""

from __future__ import annotations

import argparse
import json
import logging
import sys

from uavform.orchestrator.cli.arguments import (
    AddCommand,
    json_argument,
    scenario_argument,
    set_argument,
    workers_arguments,
)
from uavform.orchestrator.cli.exit_codes import EXIT_FAILED, EXIT_OK, InputError, interrupted
from uavform.orchestrator.cli.inputs import check_backend, overrides_of

__all__ = ["attenuation_command", "register"]

log = logging.getLogger(__name__)

#: The default of ``--amplitude``, m/s^2 (its home: ``analysis.attenuation.DEFAULT_AMPLITUDE``; a
#: plain number here so that ``--help`` imports nothing heavy; tested equal).
DEFAULT_AMPLITUDE_TEXT = "0.5"


def attenuation_command(args: argparse.Namespace) -> int:
    """Exit 0 when every measured gain is below gamma, 1 when one is not (or a run failed, or no
    gamma is certified), 130/143 when interrupted, 2 on bad input."""
    from uavform.orchestrator.analysis.attenuation import (
        ATTENUATION_TABLE,
        check_amplitude,
        default_frequencies,
        design_attenuation,
        measure_attenuation,
        parse_frequencies,
    )
    from uavform.orchestrator.scenario import load_scenario, resolve_scenario
    from uavform.orchestrator.sweeps.datapackage import sweep_tables, write_sweep_package
    from uavform.orchestrator.sweeps.engine import run_sweep
    from uavform.orchestrator.sweeps.plan import plan_sweep

    check_backend(args)
    fixed = overrides_of(args.overrides)
    if args.gains is not None:
        fixed["synthesis.gains"] = json.dumps(args.gains)
    swept = {"disturbances", "run.duration", "run.log_rate", "run.initial_spread", "run.initial_positions"}
    if taken := sorted(swept & set(fixed)):
        raise InputError(f"--set {taken[0]}: attenuation sets it for every run; leave it out")
    source = resolve_scenario(args.scenario)
    scenario = load_scenario(source, fixed)
    try:
        amplitude = check_amplitude(float(args.amplitude))
        frequencies = (default_frequencies() if args.frequencies is None
                       else parse_frequencies(args.frequencies, scenario.run.step))
    except ValueError as exc:
        raise InputError(str(exc)) from None
    design = design_attenuation(scenario, frequencies, amplitude)
    plan = plan_sweep(source, design.spec(), out=args.out, label=args.name or f"{scenario.name}-attenuation",
                      workers=args.workers, dask=args.dask, keep_runs=False, fixed={**fixed, **design.fixed()})
    result = run_sweep(plan, progress=not args.quiet and sys.stderr.isatty())
    if result.interrupted:
        print(result.line)
        return interrupted()
    report = measure_attenuation(design, plan.directory)
    report.write()
    write_sweep_package(plan, (*sweep_tables(plan), ATTENUATION_TABLE))  # with attenuation.csv
    print(json.dumps(report.as_dict()) if args.json else "\n".join(report.lines()))
    return EXIT_FAILED if report.exceeded else EXIT_OK


def register(add: AddCommand) -> None:
    """``uavform attenuation [SCENARIO] [--set ...] [--gains paper] [--frequencies W,...] ...``."""
    command = add(
        "attenuation", attenuation_command,
        help="measure the gain from the disturbance Omega to z on the co-simulation against gamma",
        description="Fly the scenario with a sinusoidal disturbance Omega (added to the commanded "
        "acceleration, the paper's Bd = B) along the linear closed loop's worst-case direction at each "
        "frequency, and once undisturbed; fit the first harmonic of z (reference subtracted) over whole "
        "periods after settling, and print the measured gain beside the linear predictions (ideal plant, "
        "plant model) and gamma (docs/robustness.md). The runs are a sweep (same --out resumes). Writes "
        "attenuation.csv, attenuation.json and attenuation.png in the sweep directory. Exit code 0 when "
        "every measured gain is below gamma, 1 when one is not or a run failed, 2 on bad input.",
    )
    scenario_argument(command)
    set_argument(command, "override a scenario key for every run (as for run), e.g. --set plant.drag=0.3")
    command.add_argument("--gains", choices=("paper", "synthesize"), default=None,
                         help="fly the paper's published gains or Theorem 1's (default: the scenario's synthesis.gains)")
    command.add_argument("--frequencies", default=None, metavar="W1,W2,...",
                         help="angular frequencies, rad/s, 0 for DC (default: DC and 12 log-spaced from 0.05 to 20)")
    command.add_argument("--amplitude", default=DEFAULT_AMPLITUDE_TEXT, metavar="A",
                         help=f"the norm of the stacked disturbance amplitudes, m/s^2 (default {DEFAULT_AMPLITUDE_TEXT})")
    workers_arguments(command)
    command.add_argument("--out", default=None, metavar="DIR",
                         help="the sweep directory, or its parent (default: a new results/<scenario>-attenuation)")
    command.add_argument("--name", default=None, metavar="LABEL", help="the sweep's label")
    command.add_argument("--quiet", action="store_true", help="no progress bar")
    json_argument(command)
