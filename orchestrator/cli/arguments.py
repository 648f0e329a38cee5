"""What the subcommands' parsers share: the one-line error format, ``-v`` after the subcommand,
and the SCENARIO, ``--set``, ``--json``, ``--format``, ``--figure-format`` and statistics arguments. Each command
module's ``register(add)``
adds its subcommands through ``add`` (:data:`AddCommand`, :func:`uavform.orchestrator.cli.parser.build_parser`)."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from uavform.orchestrator.cli.exit_codes import EXIT_USAGE
from uavform.orchestrator.runs.figure_formats import DEFAULT_FIGURE_FORMAT, FIGURE_FORMATS

__all__ = ["AddCommand", "CommandParser", "figure_format_argument", "json_argument", "scenario_argument",
           "set_argument", "statistics_arguments", "table_format_argument", "verbose_parent", "workers_arguments"]

#: ``add(name, handler, help=..., description=...)``: a new subcommand whose ``args.handler`` is ``handler``.
AddCommand = Callable[..., argparse.ArgumentParser]


class CommandParser(argparse.ArgumentParser):
    """argparse with the project's one-line error format (exit code 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"uavform: error: {message}\n")


def verbose_parent() -> argparse.ArgumentParser:
    """The parent of every subcommand: -v also after it (``uavform run -v``); SUPPRESS keeps
    the top-level value when absent."""
    verbose = argparse.ArgumentParser(add_help=False)
    verbose.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                         help="log progress to stderr")
    return verbose


def scenario_argument(command: argparse.ArgumentParser, default: str = "the paper's") -> None:
    """The optional SCENARIO positional (a file or a bundled name)."""
    command.add_argument("scenario", nargs="?", default=None,
                         help=f"scenario TOML file or bundled scenario name (default: {default})")


def set_argument(command: argparse.ArgumentParser, help: str) -> None:  # noqa: A002 - argparse's name
    """``--set KEY=VALUE`` (repeatable), into ``args.overrides``."""
    command.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help)


def json_argument(command: argparse.ArgumentParser) -> None:
    """``--json``: print exactly one JSON object."""
    command.add_argument("--json", action="store_true", help="print exactly one JSON object")


def workers_arguments(command: argparse.ArgumentParser) -> None:
    """``--workers W`` and ``--dask ADDRESS|local``: where a sweep's runs execute."""
    command.add_argument("--workers", type=int, default=None, metavar="W",
                         help="local worker processes, or the workers of --dask local (default: the number of cores)")
    command.add_argument("--dask", default=None, metavar="ADDRESS|local",
                         help="run on the Dask cluster at ADDRESS (tcp://host:8786), or 'local' for a new "
                         "LocalCluster of W workers (needs uavform[cluster])")


def table_format_argument(command: argparse.ArgumentParser, what: str, csv_alias: bool = False) -> None:
    """``--format text|csv|md|latex`` (``args.format``, :data:`~uavform.orchestrator.cli.tables.TABLE_FORMATS`),
    and with ``csv_alias`` ``--csv``, the same as ``--format csv``."""
    from uavform.orchestrator.cli.tables import TABLE_FORMATS

    formats = command.add_mutually_exclusive_group()
    formats.add_argument("--format", choices=TABLE_FORMATS, default="text", metavar="|".join(TABLE_FORMATS),
                         help=f"how to print {what}: text (default), csv (every column, full names), md (a "
                         f"Markdown pipe table), latex (a booktabs tabular); not text: only the table on stdout")
    if csv_alias:
        formats.add_argument("--csv", dest="format", action="store_const", const="csv", default="text",
                             help=argparse.SUPPRESS)  # the same as --format csv (kept for scripts: docs/analysis.md)


def _stat(text: str) -> str:
    """``--stat``'s value, checked as ``sweep_metrics`` checks ``stat`` (imported only when given)."""
    from uavform.orchestrator.analysis.sweeps import check_stat

    try:
        return check_stat(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("stat ")) from None


def _confidence_level(text: str) -> float:
    """``--ci``'s value, checked as ``sweep_metrics`` checks ``ci`` (imported only when given)."""
    from uavform.orchestrator.analysis.sweeps import check_level

    try:
        return check_level(float(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a confidence level strictly between 0 and 1 (e.g. 0.95), "
                                         f"got {text!r}") from None


def statistics_arguments(command: argparse.ArgumentParser) -> None:
    """``--stat median|mean`` and ``--ci LEVEL`` (``args.stat``, ``args.ci``; None when not given:
    ``sweep_metrics``' defaults): what a sweep's table shows over the seeds."""
    command.add_argument("--stat", type=_stat, default=None, metavar="median|mean",
                         help="a sweep's cells: median [min, max] (default) or mean +- the half-width of its "
                         "t-interval (n)")
    command.add_argument("--ci", type=_confidence_level, default=None, metavar="LEVEL",
                         help="the level of the mean's t-interval, strictly between 0 and 1 (default: 0.95)")
def figure_format_argument(command: argparse.ArgumentParser, what: str) -> None:
    """``--figure-format png|pdf|svg``: the file format of the figures ``what`` names, into
    ``args.figure_format`` (None when not given: :data:`DEFAULT_FIGURE_FORMAT`)."""
    command.add_argument("--figure-format", choices=FIGURE_FORMATS, default=None, metavar="|".join(FIGURE_FORMATS),
                         help=f"the file format of {what} (default: {DEFAULT_FIGURE_FORMAT}; pdf and svg are vector "
                         f"files for a paper)")
