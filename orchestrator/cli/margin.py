"""``uavform margin``: the predicted delay margin and steady lag of a scenario, as lines or one
JSON object (:mod:`uavform.orchestrator.analysis.margin_report`)."""

from __future__ import annotations

import argparse
import json

from uavform.orchestrator.cli.arguments import AddCommand, json_argument, scenario_argument, set_argument
from uavform.orchestrator.cli.exit_codes import EXIT_OK, InputError, exit_for
from uavform.orchestrator.cli.inputs import scenario_of
from uavform.plant.responses import MEASUREMENT_AMPLITUDE, PLANT_RESPONSES

__all__ = ["margin_command", "register"]


def margin_command(args: argparse.Namespace) -> int:
    """The margin of each ``--plant`` response (``both``: all of them)."""
    from uavform.orchestrator.analysis.margin_report import check_amplitude, margin_report

    try:
        amplitude = check_amplitude(MEASUREMENT_AMPLITUDE if args.amplitude is None else args.amplitude)
    except ValueError as exc:
        raise InputError(f"--amplitude: {exc}") from None
    scenario = scenario_of(args)
    plants = PLANT_RESPONSES if args.plant == "both" else (args.plant,)
    try:
        report = margin_report(scenario, plants, amplitude)
    except Exception as exc:  # noqa: BLE001 - exit_for re-raises what its table does not know
        return exit_for(exc, args.command, scenario.name)
    print(json.dumps(report.as_dict()) if args.json else "\n".join(report.lines()))
    return EXIT_OK


def register(add: AddCommand) -> None:
    """``uavform margin [SCENARIO] [--set KEY=VALUE ...] [--plant P] [--amplitude A] [--json]``."""
    margin = add(
        "margin", margin_command,
        help="predict the delay margin and the steady lag under a uniform communication delay",
        description="Predict, from the linearised closed loop of a scenario's graph and flight gains "
        "with one delay on every received state (own state undelayed), the delay margin (exact "
        "frequency-domain method; 'none' when stability does not depend on the delay) and its "
        "crossing frequency for each plant acceleration response, and each UAV's steady lag per "
        "second of delay at its leader's speed (docs/analysis.md).",
    )
    scenario_argument(margin)
    every = f"{', '.join(PLANT_RESPONSES[:-1])} and {PLANT_RESPONSES[-1]}"
    margin.add_argument("--plant", choices=(*PLANT_RESPONSES, "both"), default="both",
                        help="plant acceleration response: ideal (double integrator), model (linear "
                        "prediction of the inner loops), measured (describing functions on the FMU), "
                        f"both (default: {every})")
    margin.add_argument("--amplitude", type=float, default=None, metavar="A",
                        help="command amplitude of the measured describing functions, m/s^2 "
                        f"(default {MEASUREMENT_AMPLITUDE:g})")
    set_argument(margin, "override a scenario key (TOML value), as for run, e.g. --set plant.tilt_ref_bandwidth=20")
    json_argument(margin)
