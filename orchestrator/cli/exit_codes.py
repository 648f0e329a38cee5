"""The exit codes of ``uavform`` and the one table from an error to its exit code and message.

Exit codes: :data:`EXIT_OK` 0, :data:`EXIT_FAILED` 1 (no certified result, a flight that
diverged, a failed FMU check), 4 / 5 / 6 a flight that settled with a steady offset / oscillates /
had not settled (:data:`FLIGHT_EXITS`), :data:`EXIT_USAGE` 2 (bad input: arguments, a rejected scenario,
an infeasible problem, a loop the pre-flight check refuses, a host that cannot build the FMU), :data:`EXIT_IO` 3
(results that could not all be written: a full disk, an I/O error; what was written is kept and
``run.json``'s ``files_missing`` names the rest), 130 / 143 interrupted by SIGINT / SIGTERM
(:func:`interrupted`), :data:`EXIT_BROKEN_PIPE` 141 when the reader of stdout went away (``| head``;
no message). An error is one line on stderr, ``uavform: error: <message>``
(:func:`fail`); a raised exception gets its code and message from :data:`ERROR_EXITS`
(:func:`exit_for`), and one that the table does not know propagates (a bug: its traceback).

The table names the exception types by their import path, so that reading it imports nothing
(``uavform --help`` stays light); an exception matches the entry of its most derived class.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

__all__ = ["ERROR_EXITS", "EXIT_BROKEN_PIPE", "FLIGHT_EXITS", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_IO", "EXIT_OK", "EXIT_USAGE",
           "ErrorExit",
           "InputError", "error_exit", "exit_for", "fail", "interrupted"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
#: Results that could not all be written (a full disk, an I/O error): one line names what is missing.
EXIT_IO = 3

#: ``uavform run``'s exit code by the verdict's category (docs/results.md, "Verdict"): 0 converged,
#: 1 diverged, 4 a steady offset, 5 oscillating, 6 not settled; a flight whose verdict is not its
#: category's (datagrams lost by the OS) exits 1.
FLIGHT_EXITS = {"converged": EXIT_OK, "diverged": EXIT_FAILED, "steady offset": 4, "oscillating": 5, "not settled": 6}

#: stdout's reader went away (``uavform analyze ... | head``): 128 + SIGPIPE, as a shell reports a
#: tool that SIGPIPE ended; no message.
EXIT_BROKEN_PIPE = 141


class InputError(ValueError):
    """A bad argument or input file of a command, as its one-line message (exit code 2)."""


@dataclass(frozen=True)
class ErrorExit:
    """How an exception type ends a command.

    ``error``: the type's import path (``module.Class``); ``code``: the exit code; ``prefix``:
    text before the exception's own; ``subject``: the message starts with ``"<subject>: "``
    when the command names one (the scenario whose synthesis or FMU failed); ``commands``:
    the commands the entry is for (empty: every command)."""

    error: str
    code: int
    prefix: str = ""
    subject: bool = False
    commands: tuple[str, ...] = ()

    def message(self, exc: BaseException, subject: str | None = None) -> str:
        """The one-line message for ``exc`` (the error line's text after ``uavform: error: ``)."""
        named = f"{subject}: " if self.subject and subject else ""
        return f"{named}{self.prefix}{exc}"


#: Every exception a command ends with, and how (the first entry of the exception's most
#: derived class that is for the command).
ERROR_EXITS: tuple[ErrorExit, ...] = (
    ErrorExit(f"{__name__}.InputError", EXIT_USAGE),
    ErrorExit("uavform.orchestrator.scenario.errors.ScenarioError", EXIT_USAGE),
    ErrorExit("uavform.orchestrator.sweeps.spec.SweepSpecError", EXIT_USAGE),
    ErrorExit("uavform.orchestrator.sweeps.plan.SweepError", EXIT_USAGE),
    ErrorExit("uavform.orchestrator.sweeps.plan.SweepIOError", EXIT_IO),
    ErrorExit("uavform.orchestrator.runs.directory.RunDirectoryError", EXIT_USAGE, "--out ", commands=("run",)),
    ErrorExit("uavform.orchestrator.runs.directory.RunDirectoryError", EXIT_USAGE),
    ErrorExit("uavform.controller.synthesis.InfeasibleSynthesis", EXIT_USAGE, subject=True),
    # The pre-flight check refused the loop (run.preflight = "refuse"): nothing was written.
    ErrorExit("uavform.orchestrator.analysis.preflight.PreflightRefused", EXIT_USAGE),
    ErrorExit("uavform.controller.synthesis.SynthesisError", EXIT_FAILED, "synthesis failed: ", subject=True,
              commands=("synthesize",)),
    ErrorExit("uavform.controller.synthesis.SynthesisError", EXIT_FAILED, subject=True),
    # No usable C compiler, an unsupported platform: the host is to be fixed, not the scenario.
    ErrorExit("uavform.plant.fmu_errors.BuildHostError", EXIT_USAGE),
    ErrorExit("uavform.plant.fmu_errors.FmuBuildError", EXIT_FAILED, subject=True),
    ErrorExit("builtins.OSError", EXIT_USAGE, "cannot write the FMU: ", commands=("build-fmu",)),
    # A run's files that cannot be written (the FMU copy on a full disk, a run that cannot be
    # renamed into place): one line, what was written kept.
    ErrorExit("uavform.orchestrator.runs.directory.RunWriteError", EXIT_IO),
    # Any other refused input: an FMU file, gains the margin analysis cannot take, a --mavlink-out address...
    ErrorExit("builtins.ValueError", EXIT_USAGE, subject=True),
)


def fail(message: str, code: int) -> int:
    """Print ``uavform: error: <message>`` on stderr; returns ``code``."""
    print(f"uavform: error: {message}", file=sys.stderr)
    return code


def error_exit(exc: BaseException, command: str) -> ErrorExit | None:
    """The entry of :data:`ERROR_EXITS` for ``exc`` raised by ``command``, or None."""
    for cls in type(exc).__mro__:
        name = f"{cls.__module__}.{cls.__qualname__}"
        for entry in ERROR_EXITS:
            if entry.error == name and (not entry.commands or command in entry.commands):
                return entry
    return None


def exit_for(exc: Exception, command: str, subject: str | None = None) -> int:
    """Print the error line of ``exc`` raised by ``command`` (about ``subject``, a scenario's
    name, if given) and return its exit code (:data:`ERROR_EXITS`); re-raise ``exc`` when the
    table has no entry for it."""
    entry = error_exit(exc, command)
    if entry is None:
        raise exc
    return fail(entry.message(exc, subject), entry.code)


def interrupted() -> int:
    """The exit code of an interrupted command: 130 for SIGINT, 143 for SIGTERM."""
    from uavform.orchestrator.runs import signals

    return signals.exit_code(EXIT_INTERRUPTED)
