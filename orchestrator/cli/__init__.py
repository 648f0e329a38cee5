"""The ``uavform`` command line.

``uavform synthesize [SCENARIO] [--solver auto|casadi|clarabel] [--gains paper] [--json]``
designs (or, with ``--gains paper``, evaluates) the formation gains of Theorem 1 for a
scenario (default: the paper's, the bundled ``paper``).

``uavform run [SCENARIO] [--set KEY=VALUE ...] [--out DIR] [--realtime] [--mavlink-out HOST:PORT]
[--quiet] [--no-figures] [--figure-format png|pdf|svg] [--format text|csv|md|latex]`` flies a scenario into a new run directory and prints a summary table and one line
with how the flight ended and its verdict (``completed, converged: <dir>``, ``completed,
<category> (<reason>): <dir>`` or ``diverged (<reason>): <dir>``).

``uavform sweep [SCENARIO] --grid KEY=V1,V2,... [--zip ...] [--file SWEEP.toml] [--seeds K |
--seed-list ...] [--workers W | --dask ADDRESS|local] [--out DIR] [--keep-runs] [--name LABEL]
[--figure-format png|pdf|svg]`` flies the points of a grid (docs/sweeps.md) and prints one line with
the runs done by outcome.

``uavform scenarios`` lists the bundled scenarios (name and description), ``uavform scenarios
show NAME`` prints one, ``uavform init NAME [--from SCENARIO]`` writes an editable copy ``NAME.toml``
of one (default: the paper's) into the current directory, never overwriting a file. Wherever a
SCENARIO is expected, a file path or the name of a bundled scenario (``paper3d``) is accepted.

``uavform build-fmu [--out PATH]`` builds the tilt-rotor plant FMU (cached);
``uavform check-fmu [PATH]`` runs the FMU unit checks on it (or on any FMU at PATH).

Exit codes: 0 success (``run``: the flight completed and converged), 1 failure (the solvers
produced no certified result; ``run``: the flight diverged), 4 / 5 / 6 (``run``: a steady
offset / oscillating / not settled), 2 bad input
(a rejected scenario, bad arguments, an infeasible problem), 3 results that could not all be
written (``run`` on a full disk: what was written is kept, ``files_missing`` names the rest), 130
interrupted by SIGINT (Ctrl-C), 143 by SIGTERM (both handled alike: what was flown is kept), 141
when the reader of stdout went away (``uavform analyze ... | head``: no message, as Unix tools
do). Errors are one line on stderr.

The package: :mod:`.parser` (the subcommands and their options), :mod:`.exit_codes` (the codes
and the one table from an error to its code and message), :mod:`.inputs` (SCENARIO and
``--set``), :mod:`.tables` (printing), and a module per command or family: :mod:`.synthesize`,
:mod:`.run`, :mod:`.sweep`, :mod:`.scenarios` (scenarios, init), :mod:`.analysis` (analyze,
compare, runs), :mod:`.fmu` (build-fmu, check-fmu), :mod:`.margin`. Every subcommand imports
what it needs when it runs (numpy, pandas, scipy, casadi, matplotlib, dask...): ``uavform
--help`` and the start of every command stay light (tests/orchestrator/test_cli_imports.py).
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Sequence

from uavform.orchestrator.cli.exit_codes import EXIT_BROKEN_PIPE, EXIT_USAGE, exit_for, fail, interrupted
from uavform.orchestrator.cli.parser import build_parser

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``uavform`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="uavform: %(levelname)s: %(message)s", stream=sys.stderr)
    _show_progress(quiet=bool(getattr(args, "quiet", False)))
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    from uavform.orchestrator.runs import signals

    with signals.handle_termination():  # SIGTERM interrupts like Ctrl-C: same clean-up, exit 143
        try:
            code = int(args.handler(args))
            sys.stdout.flush()  # a closed pipe shows here, not at the interpreter's exit
            return code
        except BrokenPipeError:  # `uavform analyze ... | head`: the reader is gone; end quietly
            return _stdout_gone()
        except KeyboardInterrupt:
            return fail("interrupted", interrupted())
        except Exception as exc:  # noqa: BLE001 - exit_for re-raises what its table does not know
            return exit_for(exc, args.command)


def _show_progress(quiet: bool) -> None:
    """Progress lines of long work (:mod:`uavform.progress`) on stderr, also without ``-v``;
    none with ``--quiet``."""
    from uavform.progress import progress

    progress.propagate = False
    progress.handlers.clear()
    if quiet:
        progress.setLevel(logging.WARNING)
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("uavform: %(message)s"))
    progress.addHandler(handler)
    progress.setLevel(logging.INFO)


def _stdout_gone() -> int:
    """What a Unix tool does when its reader closed the pipe: no message, stdout pointed at
    /dev/null (so that the flush at exit does not fail again), exit code 141 (128 + SIGPIPE)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout without a file descriptor (captured)
        pass
    return EXIT_BROKEN_PIPE
