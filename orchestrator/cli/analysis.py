"""``uavform analyze``, ``compare`` and ``runs``: the tables (and plots) of run and sweep
directories (docs/analysis.md). A refused directory is a ValueError: exit code 2."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

from uavform.orchestrator.cli.arguments import (
    AddCommand,
    figure_format_argument,
    statistics_arguments,
    table_format_argument,
)
from uavform.orchestrator.cli.exit_codes import EXIT_OK, InputError
from uavform.orchestrator.cli.tables import Estimate, Spread, print_run_table, render_table, run_table, write_table
from uavform.orchestrator.runs.figure_formats import DEFAULT_FIGURE_FORMAT

if TYPE_CHECKING:
    import pandas as pd

    from uavform.orchestrator.analysis import RunData

__all__ = ["SWEEP_TABLE_METRICS", "analyze_command", "compare_command", "register", "runs_command", "sweep_table"]

#: Sweep metrics that ``uavform analyze`` prints for a sweep, and their short headers.
SWEEP_TABLE_METRICS = {
    "max_rms_position_error": "rms_m", "max_position_error_window": "max_W_m",
    "max_command_std_window": "u_std_W", "max_settling_time": "settle_s", "min_separation": "min_sep_m",
}


def _show(table: pd.DataFrame, fmt: str, text: Callable[[], None], readable: Callable[[], pd.DataFrame], *,
          index: bool = False, draw: Callable[[ModuleType], Sequence[Path]] | None = None, unwritable: str = "",
          label: str = "plots") -> int:
    """The skeleton of the three commands: draw the plots (``draw``, given
    :mod:`uavform.orchestrator.analysis.plots`; an OSError is bad input, ``unwritable`` the
    start of its message), then print, in format ``fmt`` (:data:`TABLE_FORMATS`), ``table``
    as CSV or the ``readable`` table as Markdown or LaTeX (nothing else on stdout), or as
    ``text`` with the plots written (``label: a.png, b.png``)."""
    plots: Sequence[Path] = ()
    if draw is not None:
        from uavform.orchestrator.analysis import plots as plots_module

        try:
            plots = draw(plots_module)
        except OSError as exc:
            raise InputError(f"{unwritable}: {exc.strerror or exc}") from None
    if fmt != "text":
        write_table(table, readable() if fmt != "csv" else table, fmt, index=index)
        return EXIT_OK
    text()
    if plots:
        print(f"{label}: {', '.join(str(p) for p in plots)}")
    return EXIT_OK


def analyze_command(args: argparse.Namespace) -> int:
    """A run's or a sweep's metrics table, and its plots unless ``--no-plots``."""
    from uavform.orchestrator import analysis

    unwritable = f"{args.path}: cannot write the plots"
    fmt = args.figure_format or DEFAULT_FIGURE_FORMAT
    if analysis.directory_kind(args.path) == "run":
        run = analysis.load_run(args.path)
        if run.summary is None:
            analysis.run_metrics(args.path)  # raises: names the missing summary.csv
        return _show(run.summary, args.format, lambda: _print_run(run), lambda: run_table(run.summary),
                     unwritable=unwritable,
                     draw=None if args.no_plots else lambda plots: plots.ensure_run_figures(run, fmt))
    sweep = analysis.load_sweep(args.path)
    given = {name: value for name in ("stat", "ci") if (value := getattr(args, name)) is not None}
    table = analysis.sweep_metrics(sweep, **given)  # sweep_metrics' defaults unless --stat / --ci
    return _show(table, args.format, lambda: _print_sweep(args.path, sweep, table), lambda: sweep_table(table),
                 unwritable=unwritable,
                 draw=None if args.no_plots else lambda plots: plots.plot_sweep(sweep, figure_format=fmt))


def _print_run(run: RunData) -> None:
    from uavform.orchestrator.runs.verdict import verdict_line

    verdict = run.verdict
    print(f"{run.path}: {verdict_line(run.status, verdict)}")
    if verdict is not None:
        print_run_table(run.summary, verdict)


def sweep_table(table: pd.DataFrame) -> pd.DataFrame:
    """The readable table of ``sweep_metrics``' ``table``: its keys, ``conv`` (converged / runs),
    :data:`SWEEP_TABLE_METRICS` under their short headers as ``median [min, max]`` cells
    (:class:`Spread`) or, with ``stat="mean"``, ``mean +- half-width (n)`` (:class:`Estimate`),
    ``never_settled`` (runs in which a UAV never settled) and ``verdicts`` (the runs by verdict
    category)."""
    import pandas as pd

    keys = list(table.attrs["by"])
    columns = {**{k: table[k] for k in keys}, "conv": table["converged"].astype(str) + "/" + table["runs"].astype(str)}
    mean = table.attrs.get("stat") == "mean"
    for metric, short in SWEEP_TABLE_METRICS.items():
        if mean:
            half = (table[f"{metric}_ci_high"] - table[f"{metric}_ci_low"]) / 2.0
            columns[short] = [Estimate(*v) for v in zip(table[f"{metric}_mean"], half, table[f"{metric}_n"], strict=True)]
        else:
            columns[short] = [Spread(*v) for v in zip(table[f"{metric}_median"], table[f"{metric}_min"],
                                                      table[f"{metric}_max"], strict=True)]
        if metric == "max_settling_time":
            columns["never_settled"] = table["never_settled"]
    columns["verdicts"] = table["verdicts"]
    return pd.DataFrame(columns, index=table.index)


def _print_sweep(path: str, sweep: pd.DataFrame, table: pd.DataFrame) -> None:
    a = sweep.attrs
    cells = (f"mean +- half-width of its {100 * table.attrs['ci']:.4g} % t-interval (n runs with a value; "
             f"settle_s: those that settled)" if table.attrs["stat"] == "mean" else "median [min, max]")
    print(f"{path}: {len(sweep)}/{a['runs']} runs, {len(a['seeds'])} seed(s) per grid point; cells: {cells} over "
          f"the seeds (columns: docs/analysis.md)")
    if len(table):
        print(render_table(sweep_table(table), "text"), end="")
    else:
        print("no run has finished yet")


def _compare_plot(args: argparse.Namespace) -> Path:
    """Where ``compare`` writes its plot: ``--plot`` (its suffix names the format), else
    ``compare_errors.<--figure-format>``; InputError when the two disagree."""
    from uavform.orchestrator.runs.figure_formats import figure_format_of

    if args.plot is None:
        return Path(f"compare_errors.{args.figure_format or DEFAULT_FIGURE_FORMAT}")
    try:
        suffix = figure_format_of(args.plot)
    except ValueError as exc:
        raise InputError(f"--plot {exc}") from None
    if args.figure_format is not None and suffix != args.figure_format:
        raise InputError(f"--plot {args.plot}: a .{suffix} file, but --figure-format {args.figure_format}; "
                         f"give one of them, or a --plot ending in .{args.figure_format}")
    return Path(args.plot)


def compare_command(args: argparse.Namespace) -> int:
    """Runs side by side under their labels: the scenario keys that differ, their metrics, their
    errors overlaid."""
    from uavform.orchestrator import analysis

    def text() -> None:
        print(f"{len(table)} runs; scenario keys that differ: {', '.join(table.attrs['differing']) or 'none'}")
        print(render_table(by_label(), "text", index=True), end="")

    def by_label() -> pd.DataFrame:
        """One column per run, headed by its label, its path first."""
        shown = table.drop(columns="label").set_axis(table["label"], axis=0)
        shown.insert(0, "run", list(table.index))
        return shown.T

    plot = None if args.no_plots else _compare_plot(args)
    labels = None if args.labels is None else args.labels.split(",")
    table = analysis.compare_runs(args.runs, labels)
    return _show(table, args.format, text, by_label, index=True, unwritable=f"--plot {plot}: cannot write",
                 label="plot", draw=None if plot is None else lambda plots: [
                     plots.plot_compare_errors(args.runs, plot, list(table["label"]))])


def runs_command(args: argparse.Namespace) -> int:
    """The index of the run and sweep directories under ``DIR``."""
    from uavform.orchestrator import analysis

    def text() -> None:
        if index.empty:
            print(f"{args.root}: no run or sweep directories")
        else:
            print(render_table(index.drop(columns=["path"]), "text"), end="")
        if skipped := index.attrs.get("skipped"):
            print(f"{len(skipped)} entr{'y' if len(skipped) == 1 else 'ies'} skipped (cannot be read): "
                  f"{', '.join(skipped)}")

    index = analysis.run_index(args.root)
    return _show(index, args.format, text, lambda: index.drop(columns=["path"]))


def register(add: AddCommand) -> None:
    """``uavform analyze PATH``, ``uavform compare RUN RUN ...`` and ``uavform runs [DIR]``."""
    analyze = add(
        "analyze", analyze_command, help="metrics table and plots of a run or sweep directory",
        description="Print the metrics of a run directory (one row per UAV) or of a sweep directory "
        "(one row per grid point over the seeds: median [min, max], or with --stat mean the mean and "
        "its t-interval, and the non-convergence rate) and "
        "write the plots next to the data: a sweep's heatmaps and metrics against each swept key, a "
        "run's figures if they are missing (docs/analysis.md). Exit 2 when PATH is neither.",
    )
    analyze.add_argument("path", metavar="PATH", help="a run directory (run.json) or a sweep directory (sweep.json)")
    table_format_argument(analyze, "the table", csv_alias=True)
    statistics_arguments(analyze)
    analyze.add_argument("--no-plots", action="store_true", help="write no plots")
    figure_format_argument(analyze, "the plots")
    compare = add(
        "compare", compare_command, help="runs side by side: differing scenario keys, metrics, overlaid errors",
        description="Print the scenario keys in which the runs differ and their worst-case metrics "
        "side by side, and plot their position errors overlaid (docs/analysis.md).",
    )
    compare.add_argument("runs", nargs="+", metavar="RUN", help="two or more run directories")
    table_format_argument(compare, "the table (csv: one row per run)", csv_alias=True)
    compare.add_argument("--labels", default=None, metavar="L1,L2,...",
                         help="the runs' names in the table and the plot, one per run (default: the values of the "
                         "scenario keys in which they differ, e.g. 'delay=0.1, loss=0.3')")
    compare.add_argument("--plot", default=None, metavar="PATH",
                         help="where to write the overlaid error plot, .png, .pdf or .svg (default: "
                         "compare_errors.<figure format> here)")
    compare.add_argument("--no-plots", action="store_true", help="write no plot")
    figure_format_argument(compare, "the plot")
    runs = add(
        "runs", runs_command, help="index of the run and sweep directories under results/",
        description="List the run and sweep directories directly under DIR (default: results): name, "
        "date (UTC), scenario, overrides, status and verdict (docs/analysis.md).",
    )
    runs.add_argument("root", nargs="?", default="results", metavar="DIR",
                      help="the output root to index (default: results)")
    table_format_argument(runs, "the index (csv: with the path, cells in full)", csv_alias=True)
