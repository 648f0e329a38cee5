"""The one table from an exception to its exit code and message (``uavform.orchestrator.cli.exit_codes``)."""

from __future__ import annotations

import importlib
import os
import signal
import time

import pytest

from uavform.controller.synthesis import InfeasibleSynthesis, SynthesisError
from uavform.orchestrator.analysis.preflight import PreflightRefused
from uavform.orchestrator.cli.exit_codes import (
    ERROR_EXITS,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    InputError,
    error_exit,
    exit_for,
    interrupted,
)
from uavform.orchestrator.runs import signals
from uavform.orchestrator.runs.directory import RunDirectoryError
from uavform.orchestrator.scenario import ScenarioError
from uavform.orchestrator.sweeps.plan import SweepError
from uavform.orchestrator.sweeps.spec import SweepSpecError
from uavform.plant.fmu_errors import BuildHostError, FmuBuildError, NoCompilerError, UnsupportedPlatformError


@pytest.mark.parametrize("entry", ERROR_EXITS, ids=lambda e: f"{e.error}:{','.join(e.commands) or '*'}")
def test_every_entry_names_an_exception_type(entry) -> None:
    module, _, name = entry.error.rpartition(".")
    cls = getattr(importlib.import_module(module), name)
    assert isinstance(cls, type) and issubclass(cls, Exception)
    assert f"{cls.__module__}.{cls.__qualname__}" == entry.error  # the name the lookup compares


@pytest.mark.parametrize("exc, command, code, message", [
    (InputError("--set expects KEY=VALUE, got 'x'"), "run", EXIT_USAGE, "--set expects KEY=VALUE, got 'x'"),
    (ScenarioError("s.toml: run.duration: must be > 0"), "run", EXIT_USAGE, "s.toml: run.duration: must be > 0"),
    (SweepSpecError("nothing to sweep"), "sweep", EXIT_USAGE, "nothing to sweep"),
    (SweepError("--workers: must be >= 1"), "sweep", EXIT_USAGE, "--workers: must be >= 1"),
    (RunDirectoryError("out: not a directory"), "run", EXIT_USAGE, "--out out: not a directory"),
    (RunDirectoryError("runs: not a directory"), "sweep", EXIT_USAGE, "runs: not a directory"),
    (InfeasibleSynthesis("infeasible"), "synthesize", EXIT_USAGE, "paper: infeasible"),
    (InfeasibleSynthesis("infeasible"), "run", EXIT_USAGE, "paper: infeasible"),
    (SynthesisError("no backend"), "synthesize", EXIT_FAILED, "paper: synthesis failed: no backend"),
    (SynthesisError("no backend"), "run", EXIT_FAILED, "paper: no backend"),
    (SynthesisError("no backend"), "margin", EXIT_FAILED, "paper: no backend"),
    (PreflightRefused("pre-flight: unstable"), "run", EXIT_USAGE, "pre-flight: unstable"),
    (PreflightRefused("sweep run 2 (seed 0): pre-flight: unstable"), "sweep", EXIT_USAGE,
     "sweep run 2 (seed 0): pre-flight: unstable"),
    (BuildHostError("no C compiler"), "run", EXIT_USAGE, "no C compiler"),
    (NoCompilerError("no C compiler"), "build-fmu", EXIT_USAGE, "no C compiler"),
    (UnsupportedPlatformError("no platform"), "check-fmu", EXIT_USAGE, "no platform"),
    (FmuBuildError("compiling failed"), "run", EXIT_FAILED, "paper: compiling failed"),
    (FmuBuildError("compiling failed"), "build-fmu", EXIT_FAILED, "compiling failed"),
    (OSError("disk full"), "build-fmu", EXIT_USAGE, "cannot write the FMU: disk full"),
    (ValueError("got 3 plant responses"), "margin", EXIT_USAGE, "paper: got 3 plant responses"),
    (ValueError("x.fmu: not an FMU"), "check-fmu", EXIT_USAGE, "x.fmu: not an FMU"),
])
def test_each_error_has_its_code_and_message(exc, command, code, message, capsys) -> None:
    subject = "paper" if command in ("synthesize", "run", "margin") else None
    assert error_exit(exc, command).code == code
    assert exit_for(exc, command, subject) == code
    assert capsys.readouterr().err == f"uavform: error: {message}\n"


@pytest.mark.parametrize("exc, command", [(RuntimeError("a bug"), "run"), (OSError("a bug"), "run"),
                                          (KeyError("a bug"), "synthesize")])
def test_an_error_the_table_does_not_know_propagates(exc, command, capsys) -> None:
    assert error_exit(exc, command) is None
    with pytest.raises(type(exc)):
        exit_for(exc, command)
    assert capsys.readouterr().err == ""


def test_an_interrupt_exits_with_130_or_143_by_signal() -> None:
    with signals.handle_termination():
        assert interrupted() == EXIT_INTERRUPTED == 130  # no signal seen: Ctrl-C's code
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises at once
        assert interrupted() == 143


def test_main_ends_with_the_tables_code(cli) -> None:
    code, out, err = cli("sweep", "--workers", "2", "--dask", "tcp://127.0.0.1:1")
    assert (code, out) == (EXIT_USAGE, "")
    assert err == ("uavform: error: --workers is for local workers or --dask local; the cluster at --dask "
                   "tcp://127.0.0.1:1 has its own workers\n")
    code, _, err = cli("scenarios", "show", "nope")
    assert code == EXIT_USAGE and err == "uavform: error: unknown scenario 'nope' (bundled scenarios: formation10, paper, paper3d, ring6)\n"
