"""The ``uavform`` argument parser: the subcommands each command module registers, in the order
``uavform --help`` lists them. Light to import (``uavform --help`` loads no numpy): a command
module imports its heavy modules only when its handler runs."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from uavform.orchestrator.cli import analysis, attenuation, fmu, margin, run, scenarios, sweep, synthesize
from uavform.orchestrator.cli.arguments import CommandParser, verbose_parent

__all__ = ["build_parser"]

#: The command modules, in the order of their subcommands in ``uavform --help``.
COMMAND_MODULES = (synthesize, run, sweep, scenarios, analysis, fmu, margin, attenuation)


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``uavform``: ``args.handler(args)`` runs the subcommand given."""
    from uavform import __version__

    parser = CommandParser(prog="uavform", description="Robust multi-UAV formation control toolkit.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    parser.add_argument("--version", action="version", version=f"uavform {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=CommandParser)
    verbose = verbose_parent()

    def add(name: str, handler: Callable[[argparse.Namespace], int], **kwargs: Any) -> argparse.ArgumentParser:
        command = commands.add_parser(name, parents=[verbose], **kwargs)
        command.set_defaults(handler=handler)
        return command

    for module in COMMAND_MODULES:
        module.register(add)
    return parser
