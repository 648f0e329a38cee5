"""The ``uavform`` command line.

``uavform synthesize [SCENARIO] [--solver auto|casadi|clarabel] [--gains paper] [--json]``
designs (or, with ``--gains paper``, evaluates) the formation gains of Theorem 1 for a
scenario (default: the paper's, the bundled ``paper``).

``uavform run [SCENARIO] [--set KEY=VALUE ...] [--out DIR] [--realtime] [--mavlink-out HOST:PORT]
[--quiet] [--no-figures]`` flies a scenario into a new run directory and prints a summary table and one line
with how the flight ended and its verdict (``completed, converged: <dir>`` or
``<status>, NOT converged (<reason>): <dir>``).

``uavform sweep [SCENARIO] --grid KEY=V1,V2,... [--zip ...] [--file SWEEP.toml] [--seeds K |
--seed-list ...] [--workers W | --dask ADDRESS|local] [--out DIR] [--keep-runs] [--name LABEL]``
flies the points of a grid (docs/sweeps.md) and prints one line with the runs done by outcome.

``uavform scenarios`` lists the bundled scenarios (name and description), ``uavform scenarios
show NAME`` prints one, ``uavform init NAME [--from SCENARIO]`` writes an editable copy ``NAME.toml``
of one (default: the paper's) into the current directory, never overwriting a file. Wherever a
SCENARIO is expected, a file path or the name of a bundled scenario (``paper3d``) is accepted.

``uavform build-fmu [--out PATH]`` builds the tilt-rotor plant FMU (cached);
``uavform check-fmu [PATH]`` runs the FMU unit checks on it (or on any FMU at PATH).

Exit codes: 0 success (``run``: the flight completed and converged), 1 failure (the solvers
produced no certified result; ``run``: the flight diverged or did not converge), 2 bad input
(a rejected scenario, bad arguments, an infeasible problem), 130 interrupted by SIGINT (Ctrl-C),
143 by SIGTERM (both handled alike: what was flown is kept). Errors are one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from uavform.orchestrator.scenario import Scenario

# Every subcommand imports what it needs when it runs (numpy, pandas, scipy, casadi, matplotlib,
# dask...): `uavform --help` and the start of every command stay light (tests/orchestrator/test_cli_imports.py).
__all__ = ["main"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130

#: Columns of summary.csv that ``uavform run`` prints, and their short headers (docs/results.md).
SUMMARY_COLUMNS = {
    "uav": "uav", "converged": "converged", "final_position_error": "final_m", "rms_position_error": "rms_m",
    "max_position_error_window": "max_W_m", "settling_time": "settle_s", "command_std_window": "u_std_W",
    "force_saturation_fraction": "f_sat", "force_saturation_fraction_after_5s": "f_sat_5s",
    "tilt_saturation_fraction": "tilt_sat", "tilt_saturation_fraction_after_5s": "tilt_sat_5s",
    "min_separation": "min_sep_m", "max_force": "max_f_N", "max_abs_torque": "max_tau_Nm",
    "messages_delivered": "delivered", "messages_dropped": "dropped", "messages_rejected": "rejected",
}


class _Parser(argparse.ArgumentParser):
    """argparse with the project's one-line error format (exit code 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"uavform: error: {message}\n")


def _build_parser() -> argparse.ArgumentParser:
    from uavform import __version__

    parser = _Parser(prog="uavform", description="Robust multi-UAV formation control toolkit.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    parser.add_argument("--version", action="version", version=f"uavform {__version__}")
    # -v also after the subcommand (`uavform run -v`): SUPPRESS keeps the top-level value when absent.
    verbose = argparse.ArgumentParser(add_help=False)
    verbose.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                         help="log progress to stderr")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    def add(name: str, **kwargs: Any) -> argparse.ArgumentParser:
        return commands.add_parser(name, parents=[verbose], **kwargs)
    synth = add(
        "synthesize",
        help="design the formation gains (H-infinity, Theorem 1) and certify them",
        description="Design the formation gains Kr, Kc of Theorem 1 for a scenario and certify "
        "them independently (LMI eigenvalues, closed-loop stability, true H-infinity norm).",
    )
    synth.add_argument("scenario", nargs="?", default=None,
                       help="scenario TOML file or bundled scenario name (default: the paper's scenario)")
    synth.add_argument("--solver", choices=("auto", "casadi", "clarabel"), default=None,
                       help="LMI backend (default: the scenario's synthesis.solver, 'auto')")
    synth.add_argument("--gains", choices=("paper",), default=None,
                       help="evaluate the paper's published gains (Eqs. 25-26) instead of "
                       "synthesizing")
    synth.add_argument("--json", action="store_true", help="print exactly one JSON object")
    synth.set_defaults(handler=_synthesize)

    run = add(
        "run", help="fly a scenario: FMUs, formation controllers and MAVLink links in lockstep",
        description="Fly the formation of a scenario (default: the paper's) in lockstep "
        "co-simulation and write a new run directory with CSV results, run.json, MAVLink "
        "telemetry logs (tlogs/<node>.tlog, gcs.tlog) and the paper's figures. Exit code 0 when the flight completed and converged (the "
        "scenario's run.tolerance, run.oscillation_tolerance over run.verdict_window), 1 when "
        "it diverged or did not converge, 130 when interrupted, 2 on bad input.",
    )
    run.add_argument("scenario", nargs="?", default=None, help="scenario TOML file or bundled scenario name (default: the paper's)")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scenario key (TOML value), e.g. --set run.duration=10")
    run.add_argument("--out", default=None, help="directory that receives the run directory (default: results/)")
    run.add_argument("--realtime", action="store_true", help="pace the flight to the wall clock")
    run.add_argument("--mavlink-out", default=None, metavar="HOST:PORT",
                     help="send the ground-station stream (gcs.tlog: every UAV's HEARTBEAT, origin, home, "
                     "positions and attitude) live to this UDP address")
    run.add_argument("--quiet", action="store_true", help="no progress bar and no summary table (the bar draws only when stderr is a terminal)")
    run.add_argument("--no-figures", action="store_true", help="do not draw the four PNG figures (faster)")
    run.add_argument("--keep-partial", action="store_true",
                     help="keep stale partial run directories left by processes that are gone "
                     "(by default they are reported and removed)")
    run.set_defaults(handler=_run)

    sweep = add(
        "sweep", help="fly a scenario over a grid of keys and seeds, on local workers or a Dask cluster",
        description="Run the cartesian product of the grids (times the seeds), each point a full "
        "co-simulation as 'uavform run' flies it, and write summary.csv (one row per run), "
        "timings.csv and sweep.json (docs/sweeps.md). Every point is validated before any run "
        "starts. The same command with the same --out resumes an interrupted sweep. Exit code 0 "
        "when every run has its row, 1 when a run failed, 130/143 when interrupted, 2 on bad input.",
    )
    sweep.add_argument("scenario", nargs="?", default=None,
                       help="scenario TOML file or bundled scenario name (default: the paper's)")
    sweep.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scenario key for every run (as for run), e.g. --set run.duration=30")
    sweep.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                       help="one axis: a scenario key and its values (TOML literals, as for run --set), "
                       "e.g. --grid comms.default.delay=0,0.05,0.1; several --grid multiply")
    sweep.add_argument("--zip", action="append", default=[], metavar="KEY=V1,V2,...",
                       help="keys varied together: all --zip options form one axis (as many values each)")
    sweep.add_argument("--file", default=None, metavar="SWEEP.toml",
                       help="a sweep file with a [sweep] table (grid, zip, seeds) instead of --grid/--zip")
    seeds = sweep.add_mutually_exclusive_group()
    seeds.add_argument("--seeds", type=int, default=None, metavar="K", help="seeds 0..K-1 for every point")
    seeds.add_argument("--seed-list", default=None, metavar="S1,S2,...", help="these seeds for every point")
    sweep.add_argument("--workers", type=int, default=None, metavar="W",
                       help="local worker processes, or the workers of --dask local (default: the number of cores)")
    sweep.add_argument("--dask", default=None, metavar="ADDRESS|local",
                       help="run on the Dask cluster at ADDRESS (tcp://host:8786), or 'local' for a new "
                       "LocalCluster of W workers (needs uavform[cluster])")
    sweep.add_argument("--out", default=None, metavar="DIR",
                       help="the sweep directory, or its parent (default: a new results/<label>); "
                       "an existing sweep there is resumed")
    sweep.add_argument("--keep-runs", action="store_true",
                       help="keep every run's full directory (CSV files, tlogs; figures are never drawn)")
    sweep.add_argument("--name", default=None, metavar="LABEL",
                       help="the sweep's label (default: <scenario name>-sweep)")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar (drawn only when stderr is a terminal)")
    sweep.set_defaults(handler=_sweep)

    scen = add(
        "scenarios", help="list the bundled scenarios, or print one (scenarios show NAME)",
        description="List the scenario files bundled with uavform (name and description), or "
        "print one with 'scenarios show NAME'. A bundled name can be given wherever a scenario "
        "file is expected; 'uavform init' makes an editable copy.",
    )
    scen_commands = scen.add_subparsers(dest="action", metavar="ACTION", parser_class=_Parser)
    show = scen_commands.add_parser("show", parents=[verbose], help="print a bundled scenario file",
                                    description="Print the bundled scenario file NAME.")
    show.add_argument("name", metavar="NAME", help="bundled scenario name (see 'uavform scenarios')")
    scen.set_defaults(handler=_scenarios)

    init = add(
        "init", help="write an editable copy NAME.toml of a bundled scenario here",
        description="Write NAME.toml into the current directory: a copy of a bundled scenario "
        "(default: the paper's) with its name set to NAME. An existing file is never overwritten.",
    )
    init.add_argument("name", metavar="NAME", help="name of the new scenario (and of its file)")
    init.add_argument("--from", dest="source", default="paper", metavar="SCENARIO",
                      help="bundled scenario to copy (default: paper)")
    init.set_defaults(handler=_init)

    analyze = add(
        "analyze", help="metrics table and plots of a run or sweep directory",
        description="Print the metrics of a run directory (one row per UAV) or of a sweep directory "
        "(one row per grid point: median [min, max] over the seeds, the non-convergence rate) and "
        "write the plots next to the data: a sweep's heatmaps and metrics against each swept key, a "
        "run's figures if they are missing (docs/analysis.md). Exit 2 when PATH is neither.",
    )
    analyze.add_argument("path", metavar="PATH", help="a run directory (run.json) or a sweep directory (sweep.json)")
    analyze.add_argument("--csv", action="store_true", help="print the table as CSV (every column, full names)")
    analyze.add_argument("--no-plots", action="store_true", help="write no plots")
    analyze.set_defaults(handler=_analyze)

    compare = add(
        "compare", help="runs side by side: differing scenario keys, metrics, overlaid errors",
        description="Print the scenario keys in which the runs differ and their worst-case metrics "
        "side by side, and plot their position errors overlaid (docs/analysis.md).",
    )
    compare.add_argument("runs", nargs="+", metavar="RUN", help="two or more run directories")
    compare.add_argument("--csv", action="store_true", help="print the table as CSV (one row per run)")
    compare.add_argument("--plot", default="compare_errors.png", metavar="PATH",
                         help="where to write the overlaid error plot (default: compare_errors.png here)")
    compare.add_argument("--no-plots", action="store_true", help="write no plot")
    compare.set_defaults(handler=_compare)

    runs = add(
        "runs", help="index of the run and sweep directories under results/",
        description="List the run and sweep directories directly under DIR (default: results): name, "
        "date (UTC), scenario, overrides, status and verdict (docs/analysis.md).",
    )
    runs.add_argument("root", nargs="?", default="results", metavar="DIR",
                      help="the output root to index (default: results)")
    runs.add_argument("--csv", action="store_true", help="print the index as CSV (cells in full)")
    runs.set_defaults(handler=_runs)

    build = add(
        "build-fmu", help="build the tilt-rotor plant FMU (FMI 2.0 Co-Simulation)",
        description="Generate the plant's C code from its CasADi model, compile it with the "
        "system C compiler and package it as an FMI 2.0 Co-Simulation FMU (cached by a hash "
        "of the generated sources).",
    )
    build.add_argument("--out", default=None, help="where to write the FMU (default: build/TiltRotorUAV.fmu)")
    build.set_defaults(handler=_build_fmu)

    check = add(
        "check-fmu", help="run the FMU unit checks and print a pass/fail table",
        description="Run the plant FMU checks (validation, lifecycle, hover, lateral steps, "
        "saturations, independence, determinism, agreement with the CasADi model, parameter "
        "range) on the FMU at PATH, or on the tilt-rotor FMU in the build cache (built if needed).",
    )
    check.add_argument("path", nargs="?", default=None,
                       help="FMU file (default: the tilt-rotor FMU from the build cache, built if needed)")
    check.set_defaults(handler=_check_fmu)

    margin = add(
        "margin", help="predict the delay margin and the steady lag under a uniform communication delay",
        description="Predict, from the linearised closed loop of a scenario's graph and flight gains "
        "with one delay on every received state (own state undelayed), the delay margin (exact "
        "frequency-domain method; 'none' when stability does not depend on the delay) and its "
        "crossing frequency for each plant acceleration response, and each UAV's steady lag per "
        "second of delay at its leader's speed (docs/analysis.md).",
    )
    margin.add_argument("scenario", nargs="?", default=None,
                        help="scenario TOML file or bundled scenario name (default: the paper's)")
    margin.add_argument("--plant", choices=("ideal", "model", "measured", "both"), default="both",
                        help="plant acceleration response: ideal (double integrator), model (linear "
                        "prediction of the inner loops), measured (describing functions on the FMU), "
                        "both (default: ideal, model and measured)")
    margin.add_argument("--amplitude", type=float, default=None, metavar="A",
                        help="command amplitude of the measured describing functions, m/s^2 "
                        "(default 0.05)")
    margin.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario key (TOML value), as for run, e.g. --set plant.tilt_ref_bandwidth=20")
    margin.add_argument("--json", action="store_true", help="print exactly one JSON object")
    margin.set_defaults(handler=_margin)
    return parser


def _fail(message: str, code: int) -> int:
    print(f"uavform: error: {message}", file=sys.stderr)
    return code


def _matrix_rows(K: np.ndarray) -> list[str]:
    import numpy as np

    K = np.where(np.abs(K) < 5e-5, 0.0, K)  # print solver round-off as 0, not -0.0000
    return ["[" + "  ".join(f"{v:9.4f}" for v in row) + " ]" for row in K]


def _frequency(omega: float | None) -> str:
    if omega is None or omega < 1e-6:
        return "0 rad/s (DC)"
    return f"{omega:.4g} rad/s"


def _print_table(title: str, rows: list[tuple[str, str]]) -> None:
    width = max(len(k) for k, _ in rows)
    print(title)
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")


def _synthesize(args: argparse.Namespace) -> int:
    from uavform.controller.certificate import analyse_gains
    from uavform.controller.paper_gains import PAPER_KC, PAPER_KR
    from uavform.controller.synthesis import InfeasibleSynthesis, SynthesisError, synthesize

    scenario = _scenario(args)
    if isinstance(scenario, str):
        return _fail(scenario, EXIT_USAGE)
    graph = scenario.graph
    spec = scenario.synthesis
    n = scenario.formation.dimension
    weights = scenario.design_weights()
    gains = args.gains or ("paper" if spec.gains == "paper" else None)

    if gains == "paper":
        if n != 2:
            return _fail(f"the paper's gains are for a planar formation (n = 2); this scenario "
                         f"has formation.dimension = {n}", EXIT_USAGE)
        start = time.perf_counter()
        analysis = analyse_gains(graph, weights, PAPER_KR, PAPER_KC)
        seconds = time.perf_counter() - start
        if args.json:
            print(json.dumps({
                "Kr": PAPER_KR.tolist(), "Kc": PAPER_KC.tolist(), "mu": None, "gamma": None,
                "solver": "paper", "fallback_reason": None,
                "certificate": {"lmi_max_eig": None, "J_min_eig": None,
                                "spectral_abscissa": analysis.spectral_abscissa,
                                "hinf_norm": analysis.hinf_norm},
                "stable": analysis.stable, "seconds": seconds,
            }))
        else:
            _print_table(f"Published gains of the paper (Eqs. 25-26) on scenario '{scenario.name}'", [
                ("Kr", _matrix_rows(PAPER_KR)[0]), ("", _matrix_rows(PAPER_KR)[1]),
                ("Kc", _matrix_rows(PAPER_KC)[0]), ("", _matrix_rows(PAPER_KC)[1]),
                ("closed loop", "stable" if analysis.stable else "UNSTABLE"),
                ("spectral abscissa", f"{analysis.spectral_abscissa:.6f} 1/s"),
                ("slowest time constant", f"{analysis.slowest_time_constant:.3f} s"),
                ("H-inf norm Omega -> z", "unbounded" if analysis.hinf_norm is None
                 else f"{analysis.hinf_norm:.6f} (peak at {_frequency(analysis.peak_frequency)})"),
            ])
        return EXIT_OK if analysis.stable else EXIT_FAILED

    try:
        result = synthesize(graph, weights, solver=args.solver or spec.solver,
                            max_gamma=spec.max_gamma)
    except InfeasibleSynthesis as exc:
        return _fail(f"{scenario.name}: {exc}", EXIT_USAGE)
    except SynthesisError as exc:
        return _fail(f"{scenario.name}: synthesis failed: {exc}", EXIT_FAILED)
    if args.json:
        print(json.dumps(result.as_dict()))
        return EXIT_OK
    cert = result.certificate
    _print_table(f"H-infinity formation gains (Theorem 1) for scenario '{scenario.name}'", [
        ("Kr", _matrix_rows(result.Kr)[0]), *[("", r) for r in _matrix_rows(result.Kr)[1:]],
        ("Kc", _matrix_rows(result.Kc)[0]), *[("", r) for r in _matrix_rows(result.Kc)[1:]],
        ("mu", f"{result.mu:.6f}"),
        ("gamma = sqrt(mu)", f"{result.gamma:.6f}"),
        ("backend", result.solver + (f" (fallback: {result.fallback_reason})"
                                     if result.fallback_reason else "")),
        ("certificate", "PASSED" if cert.passed else "FAILED: " + "; ".join(cert.failures)),
        ("  LMI max eigenvalue", f"{cert.lmi_max_eig:.3e}  (< 0)"),
        ("  J min eigenvalue", f"{cert.J_min_eig:.3e}  (> 0)"),
        ("  spectral abscissa", f"{cert.spectral_abscissa:.6f} 1/s  (< 0)"),
        ("  true H-inf norm", f"{cert.hinf_norm:.6f}  (<= gamma)"),
        ("time", f"{result.seconds:.3f} s"),
    ])
    return EXIT_OK


def _overrides(items: Sequence[str]) -> dict[str, str] | str:
    """``--set KEY=VALUE`` items as {key: TOML value text}, or the one-line error."""
    overrides = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            return f"--set expects KEY=VALUE, got {item!r}"
        overrides[key.strip()] = value.strip()
    return overrides


def _scenario(args: argparse.Namespace) -> Scenario | str:
    """The scenario ``args.scenario`` names, with its ``--set`` overrides if the command has
    them, or the one-line error (bad override, unreadable or invalid scenario)."""
    from uavform.orchestrator.scenario import ScenarioError, load_scenario, resolve_scenario

    overrides = _overrides(getattr(args, "overrides", None) or ())
    if isinstance(overrides, str):
        return overrides
    try:
        return load_scenario(resolve_scenario(args.scenario), overrides)
    except ScenarioError as exc:
        return str(exc)


def _run(args: argparse.Namespace) -> int:
    from uavform.controller.synthesis import InfeasibleSynthesis, SynthesisError
    from uavform.orchestrator.runs import signals
    from uavform.orchestrator.runs.directory import RunDirectoryError
    from uavform.orchestrator.runs.run import run_scenario
    from uavform.plant.fmu_build import BuildHostError, FmuBuildError

    scenario = _scenario(args)
    if isinstance(scenario, str):
        return _fail(scenario, EXIT_USAGE)
    out_root = Path(args.out) if args.out else Path("results")
    mavlink_out = None
    if args.mavlink_out:
        from uavform.orchestrator.cosim.live import parse_host_port

        try:
            mavlink_out = parse_host_port(args.mavlink_out)
        except ValueError as exc:
            return _fail(str(exc), EXIT_USAGE)
    try:
        outcome = run_scenario(scenario, out_root, progress=not args.quiet and sys.stderr.isatty(), realtime=args.realtime,
                               mavlink_out=mavlink_out, keep_partial=args.keep_partial, figures=not args.no_figures)
    except InfeasibleSynthesis as exc:
        return _fail(f"{scenario.name}: {exc}", EXIT_USAGE)
    except RunDirectoryError as exc:
        return _fail(f"--out {exc}", EXIT_USAGE)
    except BuildHostError as exc:  # no usable compiler, unsupported platform: fix the host
        return _fail(str(exc), EXIT_USAGE)
    except (SynthesisError, FmuBuildError) as exc:
        return _fail(f"{scenario.name}: {exc}", EXIT_FAILED)
    if not args.quiet and outcome.verdict is not None:
        _print_run_table(outcome.summary, outcome.verdict.as_dict())
    print(outcome.line)
    if outcome.status == "interrupted" or outcome.files_missing:
        return signals.exit_code(EXIT_INTERRUPTED)
    return EXIT_OK if outcome.status == "completed" and outcome.verdict.converged else EXIT_FAILED


def _print_run_table(summary: Any, verdict: dict[str, Any]) -> None:
    """The per-UAV table with short headers (:data:`SUMMARY_COLUMNS`), after a line with the
    verdict's criterion (``verdict``: run.json's)."""
    print(f"W = the last {verdict['window']:g} s; converged: max_W_m < {verdict['tolerance']:g} m and u_std_W < "
          f"{verdict['oscillation_tolerance']:g} m/s^2 (columns: docs/results.md)")
    table = summary[[c for c in SUMMARY_COLUMNS if c in summary]].rename(columns=SUMMARY_COLUMNS)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))


#: Sweep metrics that ``uavform analyze`` prints for a sweep, and their short headers.
SWEEP_TABLE_METRICS = {
    "max_rms_position_error": "rms_m", "max_position_error_window": "max_W_m",
    "max_command_std_window": "u_std_W", "max_settling_time": "settle_s", "min_separation": "min_sep_m",
}
#: Longest cell ``uavform runs`` and ``compare`` print (``--csv`` prints them whole).
MAX_CELL = 60


def _cell(value: Any) -> str:
    """A table cell: whole floats (counts) as integers, other floats to 4 significant digits,
    long text cut to :data:`MAX_CELL`."""
    if isinstance(value, float):
        text = f"{value:.0f}" if value.is_integer() and abs(value) < 1e15 else f"{value:.4g}"
    else:
        text = str(value)
    return text if len(text) <= MAX_CELL else text[:MAX_CELL - 3] + "..."


def _spread(median: float, low: float, high: float) -> str:
    """``median [min, max]`` (just the median when they are all one value)."""
    if low == high or math.isnan(median):
        return f"{median:.3g}"
    return f"{median:.3g} [{low:.3g}, {high:.3g}]"


def _analyze(args: argparse.Namespace) -> int:
    import pandas as pd

    from uavform.orchestrator import analysis
    from uavform.orchestrator.runs.csv_files import FLOAT_FORMAT

    try:
        kind = analysis.directory_kind(args.path)
        if kind == "run":
            run = analysis.load_run(args.path)
            if run.summary is None:
                analysis.run_metrics(args.path)  # raises: names the missing summary.csv
        else:
            sweep = analysis.load_sweep(args.path)
            table = analysis.sweep_metrics(sweep)
    except ValueError as exc:
        return _fail(str(exc), EXIT_USAGE)
    plots: list[Path] = []
    if not args.no_plots:
        from uavform.orchestrator.analysis import plots as analysis_plots

        try:
            plots = (analysis_plots.ensure_run_figures(run) if kind == "run"
                     else analysis_plots.plot_sweep(sweep))
        except ValueError as exc:
            return _fail(str(exc), EXIT_USAGE)
        except OSError as exc:
            return _fail(f"{args.path}: cannot write the plots: {exc.strerror or exc}", EXIT_USAGE)
    if args.csv:
        (run.summary if kind == "run" else table).to_csv(sys.stdout, index=False, float_format=FLOAT_FORMAT,
                                                         lineterminator="\n")
        return EXIT_OK
    if kind == "run":
        verdict = run.verdict
        judged = ("no verdict" if verdict is None else "converged" if verdict["converged"]
                  else f"NOT converged ({verdict['reason']})")
        print(f"{run.path}: {run.status}, {judged}")
        if verdict is not None:
            _print_run_table(run.summary, verdict)
    else:
        a = sweep.attrs
        print(f"{args.path}: {len(sweep)}/{a['runs']} runs, {len(a['seeds'])} seed(s) per grid point; cells: median "
              f"[min, max] over the seeds (columns: docs/analysis.md)")
        keys = list(table.attrs["by"])
        rows = {**{k: table[k] for k in keys}, "conv": table["converged"].astype(str) + "/" + table["runs"].astype(str)}
        for metric, short in SWEEP_TABLE_METRICS.items():
            rows[short] = [_spread(*v) for v in zip(table[f"{metric}_median"], table[f"{metric}_min"],
                                                    table[f"{metric}_max"], strict=True)]
        print(pd.DataFrame(rows).to_string(index=False) if len(table) else "no run has finished yet")
    if plots:
        print(f"plots: {', '.join(str(p) for p in plots)}")
    return EXIT_OK


def _compare(args: argparse.Namespace) -> int:
    from uavform.orchestrator import analysis
    from uavform.orchestrator.runs.csv_files import FLOAT_FORMAT

    try:
        table = analysis.compare_runs(args.runs)
    except ValueError as exc:
        return _fail(str(exc), EXIT_USAGE)
    plot = None
    if not args.no_plots:
        from uavform.orchestrator.analysis.plots import plot_compare_errors

        try:
            plot = plot_compare_errors(args.runs, Path(args.plot))
        except ValueError as exc:
            return _fail(str(exc), EXIT_USAGE)
        except OSError as exc:
            return _fail(f"--plot {args.plot}: cannot write: {exc.strerror or exc}", EXIT_USAGE)
    if args.csv:
        table.to_csv(sys.stdout, float_format=FLOAT_FORMAT, lineterminator="\n")
        return EXIT_OK
    differing = table.attrs["differing"]
    print(f"{len(table)} runs; scenario keys that differ: {', '.join(differing) or 'none'}")
    print(table.T.map(_cell).to_string())
    if plot is not None:
        print(f"plot: {plot}")
    return EXIT_OK


def _runs(args: argparse.Namespace) -> int:
    from uavform.orchestrator import analysis
    from uavform.orchestrator.runs.csv_files import FLOAT_FORMAT

    try:
        index = analysis.run_index(args.root)
    except ValueError as exc:
        return _fail(str(exc), EXIT_USAGE)
    if args.csv:
        index.to_csv(sys.stdout, index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
        return EXIT_OK
    if index.empty:
        print(f"{args.root}: no run or sweep directories")
        return EXIT_OK
    shown = index.drop(columns=["path"]).map(_cell)
    print(shown.to_string(index=False))
    return EXIT_OK


def _sweep(args: argparse.Namespace) -> int:
    from uavform.orchestrator.runs import signals
    from uavform.orchestrator.runs.directory import RunDirectoryError
    from uavform.orchestrator.scenario import ScenarioError, load_scenario, resolve_scenario
    from uavform.orchestrator.sweeps.plan import SweepError, plan_sweep
    from uavform.orchestrator.sweeps.engine import run_sweep
    from uavform.orchestrator.sweeps.figures import sweep_figures
    from uavform.orchestrator.sweeps.spec import SweepSpecError, sweep_spec
    from uavform.plant.fmu_build import BuildHostError, FmuBuildError

    if args.dask not in (None, "local") and args.workers is not None:
        return _fail(f"--workers is for local workers or --dask local; the cluster at --dask {args.dask} "
                     f"has its own workers", EXIT_USAGE)
    workers = args.workers
    fixed = _overrides(args.overrides)
    if isinstance(fixed, str):
        return _fail(fixed, EXIT_USAGE)
    try:
        source = resolve_scenario(args.scenario)
        spec = sweep_spec(args.grid, args.zip, file=args.file, seeds=args.seeds, seed_list=args.seed_list,
                          default_seed=load_scenario(source, fixed).seed)
        plan = plan_sweep(source, spec, out=args.out, label=args.name, workers=workers, dask=args.dask,
                          keep_runs=args.keep_runs, fixed=fixed)
    except (ScenarioError, SweepSpecError, SweepError) as exc:
        return _fail(str(exc), EXIT_USAGE)
    try:
        result = run_sweep(plan, progress=not args.quiet and sys.stderr.isatty())
    except (SweepError, RunDirectoryError, BuildHostError) as exc:
        return _fail(str(exc), EXIT_USAGE)
    except FmuBuildError as exc:
        return _fail(str(exc), EXIT_FAILED)
    if not result.interrupted and result.done:
        try:
            sweep_figures(plan)
        except (OSError, ValueError) as exc:
            logging.getLogger(__name__).warning("%s: figures not written: %s", plan.directory, exc)
    print(result.line)
    if result.interrupted:
        return signals.exit_code(EXIT_INTERRUPTED)
    return EXIT_FAILED if result.statuses.get("failed") else EXIT_OK


def _scenarios(args: argparse.Namespace) -> int:
    import tomllib

    from uavform.orchestrator.scenario import ScenarioError, bundled_scenario, bundled_scenarios

    if args.action == "show":
        try:
            path = bundled_scenario(args.name)
        except ScenarioError as exc:
            return _fail(str(exc), EXIT_USAGE)
        sys.stdout.write(path.read_text(encoding="utf-8"))
        return EXIT_OK
    found = bundled_scenarios()
    width = max((len(name) for name in found), default=0)
    for name, path in found.items():
        try:
            description = str(tomllib.loads(path.read_text(encoding="utf-8")).get("description", ""))
        except (OSError, ValueError) as exc:
            description = f"(unreadable: {exc})"
        print(f"{name:<{width}}  {description}".rstrip())
    return EXIT_OK


def _init(args: argparse.Namespace) -> int:
    import re

    from uavform.orchestrator.scenario import (
        MAX_NAME_LENGTH,
        ScenarioError,
        bundled_scenario,
    )

    name = args.name
    if not re.fullmatch(rf"[A-Za-z0-9_-][A-Za-z0-9._-]{{0,{MAX_NAME_LENGTH - 1}}}", name, re.ASCII):
        return _fail(f"init: invalid scenario name {name!r} (1 to {MAX_NAME_LENGTH} characters: "
                     "ASCII letters, digits, '.', '_', '-'; not starting with '.')", EXIT_USAGE)
    try:
        source = bundled_scenario(args.source)
    except ScenarioError as exc:
        return _fail(f"init --from: {exc}", EXIT_USAGE)
    target = Path(f"{name}.toml")
    text = source.read_text(encoding="utf-8")
    # The copy's name is NAME (its run directories are NAME-seed<seed>), the rest is verbatim.
    text, count = re.subn(r'^name = "[^"]*"', f'name = "{name}"', text, count=1, flags=re.M)
    if count == 0:
        text = f'name = "{name}"\n' + text
    try:
        with open(target, "x", encoding="utf-8") as fh:  # "x": never overwrite
            fh.write(text)
    except FileExistsError:
        return _fail(f"init: {target} already exists (not overwritten)", EXIT_USAGE)
    except OSError as exc:
        return _fail(f"init: cannot write {target}: {exc.strerror or exc}", EXIT_USAGE)
    print(f"wrote {target} (a copy of the bundled scenario {args.source!r}); "
          f"run it with: uavform run {target}")
    return EXIT_OK


def _built_fmu(out: str | None) -> Path:
    from uavform.plant.fmu_build import build_fmu
    from uavform.plant.tiltrotor_fmu import tiltrotor_spec

    return build_fmu(tiltrotor_spec(), Path(out) if out else None)


def _build_fmu(args: argparse.Namespace) -> int:
    from uavform.plant.fmu_build import BuildHostError, FmuBuildError, fmu_sha256

    try:
        path = _built_fmu(args.out)
    except BuildHostError as exc:  # no usable compiler, unsupported platform
        return _fail(str(exc), EXIT_USAGE)
    except FmuBuildError as exc:
        return _fail(str(exc), EXIT_FAILED)
    except OSError as exc:
        return _fail(f"cannot write the FMU: {exc}", EXIT_USAGE)
    print(f"{path}  sha256 {fmu_sha256(path)}")
    return EXIT_OK


def _check_fmu(args: argparse.Namespace) -> int:
    from uavform.plant.checks import run_checks
    from uavform.plant.fmu_build import BuildHostError, FmuBuildError, cached_fmu
    from uavform.plant.fmu_runner import ExtractedFMU
    from uavform.plant.tiltrotor_fmu import tiltrotor_spec

    if args.path is None:
        try:
            path = cached_fmu(tiltrotor_spec())  # checked where it is: nothing written here
        except BuildHostError as exc:  # no usable compiler, unsupported platform
            return _fail(str(exc), EXIT_USAGE)
        except FmuBuildError as exc:
            return _fail(str(exc), EXIT_FAILED)
    else:
        path = Path(args.path)
        if not path.exists() and not path.is_symlink():
            return _fail(f"no FMU at {path}", EXIT_USAGE)
    try:
        fmu = ExtractedFMU(path)  # checks the file first: ValueError "<path>: <problem>"
    except ValueError as exc:
        return _fail(str(exc), EXIT_USAGE)
    except Exception as exc:  # noqa: BLE001 - FMPy raises many kinds for a bad file
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        return _fail(f"{path}: not a readable FMU: {first}", EXIT_USAGE)
    with fmu:
        results = run_checks(fmu)
    width = max(len(r.name) for r in results)
    print(f"FMU checks of {path}")
    for r in results:
        print(f"  {'PASS' if r.passed else 'FAIL'}  {r.name:<{width}}  {r.detail}")
    failed = sum(not r.passed for r in results)
    print(f"{len(results) - failed} passed, {failed} failed")
    return EXIT_OK if failed == 0 else EXIT_FAILED


def _margin(args: argparse.Namespace) -> int:
    from uavform.controller.synthesis import InfeasibleSynthesis, SynthesisError
    from uavform.orchestrator.analysis.margin_report import (
        MEASUREMENT_AMPLITUDE,
        PLANT_RESPONSES,
        check_amplitude,
        margin_report,
    )
    from uavform.plant.fmu_build import FmuBuildError

    try:
        amplitude = check_amplitude(MEASUREMENT_AMPLITUDE if args.amplitude is None else args.amplitude)
    except ValueError as exc:
        return _fail(f"--amplitude: {exc}", EXIT_USAGE)
    scenario = _scenario(args)
    if isinstance(scenario, str):
        return _fail(scenario, EXIT_USAGE)
    plants = PLANT_RESPONSES if args.plant == "both" else (args.plant,)
    try:
        report = margin_report(scenario, plants, amplitude)
    except InfeasibleSynthesis as exc:
        return _fail(f"{scenario.name}: {exc}", EXIT_USAGE)
    except (SynthesisError, FmuBuildError) as exc:
        return _fail(f"{scenario.name}: {exc}", EXIT_FAILED)
    except ValueError as exc:  # gains the per-axis analysis cannot take, an unresolved root count
        return _fail(f"{scenario.name}: {exc}", EXIT_USAGE)
    if args.json:
        print(json.dumps(report.as_dict()))
    else:
        print("\n".join(report.lines()))
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``uavform`` console script; returns the exit code."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="uavform: %(levelname)s: %(message)s", stream=sys.stderr)
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    from uavform.orchestrator.runs import signals

    with signals.handle_termination():  # SIGTERM interrupts like Ctrl-C: same clean-up, exit 143
        try:
            return int(args.handler(args))
        except KeyboardInterrupt:
            return _fail("interrupted", signals.exit_code(EXIT_INTERRUPTED))
