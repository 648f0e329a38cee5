"""Figures of the analysis (docs/analysis.md): a sweep's heatmaps over two swept keys and its
metrics against one key (median and min-max band over the seeds), with the predicted delay
margin and steady lag drawn in against a delay; runs' errors overlaid for ``uavform compare``;
a run's paper figures when missing (:func:`uavform.orchestrator.runs.figures.plot_run`).

Axes, titles and legends in words with units (:mod:`.labels`). Each ``*_figure`` function
builds a matplotlib Figure, its ``plot_*`` twin writes it. matplotlib's Agg backend,
constrained layout (the compare figure: fixed margins), lines decimated to what a figure shows; every figure written atomically
next to the data, as PNG, PDF or SVG (:func:`uavform.orchestrator.runs.figures.save_figure`).
"""

from __future__ import annotations

import logging
import math
import re
import textwrap
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import BoundaryNorm, Colormap, ListedColormap, LogNorm, Normalize  # noqa: E402
from matplotlib.figure import Figure

from uavform.orchestrator.analysis import RunData, load_run, load_sweep, sweep_metrics  # noqa: E402
from uavform.orchestrator.analysis.labels import axis_label, short_keys, value_text, words
from uavform.orchestrator.runs.figure_formats import (
    DEFAULT_FIGURE_FORMAT,
    checked_figure_format,
    figure_format_of,
)
from uavform.orchestrator.runs.figures import figure_names, fixed_margins, plot_run, save_figure  # noqa: E402
from uavform.orchestrator.sweeps.rows import VERDICTS  # noqa: E402
from uavform.orchestrator.sweeps.spec import is_delay_key  # noqa: E402

__all__ = ["HEATMAP_METRICS", "LINE_METRICS", "Prediction", "cell_digits", "compare_errors_figure", "draw_heatmap",
           "ensure_run_figures", "heatmap_figure", "heatmap_grid", "metric_vs_key_figure", "plot_compare_errors",
           "plot_heatmap", "plot_metric_vs_key", "plot_sweep"]

log = logging.getLogger(__name__)

#: Heatmaps of a sweep (over two swept keys): ``heatmap_<metric>.png``.
HEATMAP_METRICS = ("max_rms_position_error", "verdict")
#: The colour of each verdict on the sweep figures (:data:`~uavform.orchestrator.sweeps.rows.VERDICTS`):
#: green what settled, warm what did not, grey what did not fly to an end.
VERDICT_COLOURS = {"converged": "#1a9850", "steady offset": "#a6d96a", "oscillating": "#f46d43",
                   "not settled": "#fee08b", "diverged": "#a50026", "interrupted": "#bababa", "failed": "#4d4d4d",
                   "not converged": "#e0e0e0"}
#: Metrics drawn against each swept key: ``<metric>_vs_<key>.png``.
LINE_METRICS = ("max_rms_position_error", "max_position_error_window", "max_command_std_window")
#: The steady lag is drawn on this metric's plot (the error over the verdict window).
LAG_METRIC = "max_position_error_window"
#: Against one key, the other keys' combinations get a line each up to this many; beyond, aggregated.
MAX_LINES = 6
#: Cells of a heatmap annotated with their value up to this many.
MAX_ANNOTATED_CELLS = 225
#: Significant digits of a heatmap cell's value: at least the first, more (up to the second)
#: while two distinct values would read the same (:func:`cell_digits`).
CELL_DIGITS = (3, 6)
#: Time steps drawn per run in the compare figure (a figure is about 1000 pixels wide).
MAX_COMPARE_STEPS = 2_000


@dataclass(frozen=True)
class Prediction:
    """What the linear model predicts for a scenario (``controller/margin.py``): ``margin_s``,
    label -> delay margin in s (e.g. ``{"ideal plant": 0.21, "measured plant": 0.16}``), and
    ``lag_per_s``, the worst UAV's steady position lag per second of delay (m/s: m of lag per s
    of delay; None if not known). Drawn in on plots against a delay key."""

    margin_s: Mapping[str, float] = field(default_factory=dict)
    lag_per_s: float | None = None

    def __post_init__(self) -> None:
        for label, value in self.margin_s.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"prediction: margin_s[{label!r}] = {value!r}; expected a finite delay >= 0 s")
        lag = self.lag_per_s
        if lag is not None and not (isinstance(lag, (int, float)) and math.isfinite(lag)):
            raise ValueError(f"prediction: lag_per_s = {lag!r}; expected a finite number (m per s of delay) or None")

    @classmethod
    def of(cls, value: Prediction | Mapping[str, Any]) -> Prediction:
        """A Prediction from itself or a dict ``{"margin_s": s | {label: s}, "lag_per_s": m/s}``."""
        if isinstance(value, Prediction):
            return value
        if not isinstance(value, Mapping) or set(value) - {"margin_s", "lag_per_s"}:
            raise ValueError(f"prediction: {value!r}; expected a Prediction or a dict with margin_s and lag_per_s")
        margin = value.get("margin_s") or {}
        margins = dict(margin) if isinstance(margin, Mapping) else {"predicted": margin}
        return cls(margins, value.get("lag_per_s"))


def _varying(sweep: pd.DataFrame) -> list[str]:
    """The first key of each axis whose values vary in ``sweep`` (an axis of several keys sets
    them together: its first key stands for it)."""
    return [a["keys"][0] for a in sweep.attrs.get("axes", []) if sweep[a["keys"][0]].nunique() > 1]


def _file_part(key: str) -> str:
    """A dotted key as part of a file name: ``leaders[1].velocity`` -> ``leaders_1_.velocity``."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", key)


def _ordered(values: pd.Series) -> list[Any]:
    """A swept key's distinct values: ascending if numbers, else in sweep order."""
    distinct = list(dict.fromkeys(values.tolist()))
    return sorted(distinct) if pd.api.types.is_numeric_dtype(values) else distinct


def _text(text: str) -> str:
    """Text that matplotlib draws as written: a ``$`` of a label or value is no mathtext."""
    return text.replace("$", r"\$")


#: Axis labels longer than this many characters are wrapped onto several lines.
LABEL_WIDTH = 42


def _axis_text(name: str) -> str:
    """:func:`~uavform.orchestrator.analysis.labels.axis_label` of ``name`` as drawn: wrapped at
    :data:`LABEL_WIDTH` characters, no mathtext."""
    return _text(textwrap.fill(axis_label(name), LABEL_WIDTH))


def _seeds(sweep: pd.DataFrame) -> str:
    """``3 seeds``, ``1 seed``, ``? seeds``."""
    n = len(sweep.attrs.get("seeds", []))
    return f"{n} seed" if n == 1 else f"{n or '?'} seeds"


def _tick(value: Any) -> str:
    return f"{value:g}" if isinstance(value, (int, float, np.number)) else _text(str(value)[:14])


def _positions(values: Sequence[Any], order: Sequence[Any], numeric: bool) -> np.ndarray:
    """x coordinates: the values themselves for a numeric key, else their index in ``order``."""
    return np.asarray(values, dtype=float) if numeric else np.array([order.index(v) for v in values], dtype=float)


def _margins_on(ax: Any, prediction: Prediction | None, *, vertical: bool = True,
                scale: Any = None) -> None:
    """The predicted delay margins as dashed lines (``scale`` maps s to the axis' coordinate)."""
    if prediction is None:
        return
    for (label, margin), style in zip(prediction.margin_s.items(), ("--", ":", "-.", (0, (5, 1))), strict=False):
        where = margin if scale is None else scale(margin)
        if where is None:
            continue
        line = ax.axvline if vertical else ax.axhline
        line(where, color="crimson", ls=style, lw=1.4, label=_text(f"delay margin, {label}: {margin:.3g} s"))


def _aggregated_note(sweep: pd.DataFrame, shown: Sequence[str]) -> str:
    """``; aggregated over <the other varying keys, in words>`` ("" when none)."""
    others = [words(k) for k in _varying(sweep) if k not in shown]
    return _text(f"; aggregated over {', '.join(others)}") if others else ""


def cell_digits(values: np.ndarray, digits: tuple[int, int] = CELL_DIGITS) -> int:
    """The significant digits that write every two distinct finite ``values`` differently:
    ``digits[0]`` (3) if they do, else more, at most ``digits[1]``."""
    finite = np.unique(np.asarray(values, dtype=float)[np.isfinite(values)])
    least, most = digits
    for n in range(least, most):
        if len({f"{v:.{n}g}" for v in finite}) == len(finite):
            return n
    return most


def heatmap_grid(table: pd.DataFrame, x_key: str, y_key: str, column: str) -> tuple[list[Any], list[Any], np.ndarray]:
    """``(x values, y values, grid)``: ``column`` of ``table`` (one row per combination of
    ``x_key`` and ``y_key``, e.g. :func:`~uavform.orchestrator.analysis.sweep_metrics` by both)
    on the grid of their values (:func:`_ordered`), ``grid[j, i]`` at ``ys[j]``, ``xs[i]``;
    NaN where no row. A categorical column (a verdict's category) is mapped to numbers (its
    codes) by the caller first, and drawn by :func:`draw_heatmap` with its names."""
    xs, ys = _ordered(table[x_key]), _ordered(table[y_key])
    grid = np.full((len(ys), len(xs)), np.nan)
    for x, y, v in zip(table[x_key], table[y_key], table[column], strict=True):
        grid[ys.index(y), xs.index(x)] = v
    return xs, ys, grid


def draw_heatmap(grid: np.ndarray, xs: Sequence[Any], ys: Sequence[Any], x_key: str, y_key: str, *,
                 norm: Normalize, colorbar_label: str, title: str, cmap: str | Colormap = "viridis",
                 cell_text: Callable[[float], str] | None = None,
                 colorbar_ticks: Mapping[float, str] | None = None) -> Figure:
    """A heatmap Figure of ``grid`` (:func:`heatmap_grid`) over ``xs`` x ``ys``: the axes labelled
    in words with units (:func:`~uavform.orchestrator.analysis.labels.axis_label` of ``x_key``,
    ``y_key``), grey where NaN, ``cmap`` through ``norm``, a colour bar labelled
    ``colorbar_label`` (with ``colorbar_ticks``, value -> text, for a categorical map: e.g. a
    ``BoundaryNorm`` and a ``ListedColormap``), and each cell annotated with ``cell_text(v)``
    (default: :func:`cell_digits` significant digits) up to :data:`MAX_ANNOTATED_CELLS` cells."""
    fig, ax = plt.subplots(figsize=(max(5.0, 0.7 * len(xs) + 3), max(4.0, 0.45 * len(ys) + 2.5)),
                           layout="constrained")
    colours = (plt.get_cmap(cmap) if isinstance(cmap, str) else cmap).with_extremes(bad="0.8")
    mesh = ax.pcolormesh(np.arange(len(xs) + 1) - 0.5, np.arange(len(ys) + 1) - 0.5,
                         np.ma.masked_invalid(grid), cmap=colours, norm=norm)
    bar = fig.colorbar(mesh, ax=ax, label=_text(textwrap.fill(colorbar_label, LABEL_WIDTH)))
    if colorbar_ticks is not None:
        bar.set_ticks(list(colorbar_ticks), labels=[_text(t) for t in colorbar_ticks.values()])
    if grid.size <= MAX_ANNOTATED_CELLS:
        digits = cell_digits(grid)
        text_of = cell_text if cell_text is not None else lambda v: f"{v:.{digits}g}"
        for (j, i), v in np.ndenumerate(grid):
            if not np.isnan(v):
                dark = np.isfinite(v) and norm(v) < 0.5
                ax.text(i, j, _text(text_of(v)), ha="center", va="center", fontsize="x-small",
                        color="white" if dark else "black")
    for values, set_ticks in ((xs, ax.set_xticks), (ys, ax.set_yticks)):
        step = max(1, -(-len(values) // 20))
        set_ticks(range(0, len(values), step), [_tick(v) for v in values[::step]])
    ax.set_xlabel(_axis_text(x_key))
    ax.set_ylabel(_axis_text(y_key))
    ax.set_title(title, fontsize="medium")
    return fig


def verdict_heatmap_figure(sweep: pd.DataFrame, x_key: str, y_key: str) -> tuple[Figure, pd.DataFrame]:
    """The map of the verdicts over ``x_key`` x ``y_key``: each cell coloured by its runs' most
    frequent verdict (the worse on a tie, :func:`~uavform.orchestrator.analysis.sweeps.verdict_of`)
    and annotated with it, its count when the seeds disagree, and for a steady offset the median
    offset (m), for an oscillation the median limit-cycle frequency (Hz). With the grid point's
    table (:func:`~uavform.orchestrator.analysis.sweeps.sweep_metrics` by both keys)."""
    agg = sweep_metrics(sweep, by=[x_key, y_key], metrics=["max_steady_offset_window", "limit_cycle_hz"])
    code = {v: k for k, v in enumerate(VERDICTS)}
    xs, ys, grid = heatmap_grid(agg.assign(_code=agg["verdict"].map(code).astype(float)), x_key, y_key, "_code")
    fig = draw_heatmap(grid, xs, ys, x_key, y_key, norm=BoundaryNorm(np.arange(len(VERDICTS) + 1) - 0.5, len(VERDICTS)),
                       cmap=ListedColormap([VERDICT_COLOURS[v] for v in VERDICTS]), colorbar_label="verdict",
                       colorbar_ticks={float(code[v]): v for v in VERDICTS}, cell_text=lambda v: "",
                       title=f"What the runs did (the most frequent verdict)\nover {_seeds(sweep)}"
                             f"{_aggregated_note(sweep, (x_key, y_key))}")
    if grid.size <= MAX_ANNOTATED_CELLS:
        ax = fig.axes[0]
        for _, row in agg.iterrows():
            verdict, n = row["verdict"], int(row["runs"])
            agree = int(sweep.loc[(sweep[x_key] == row[x_key]) & (sweep[y_key] == row[y_key]), "verdict"]
                        .eq(verdict).sum())
            text = verdict + (f" {agree}/{n}" if agree != n else "")
            if verdict == "steady offset" and np.isfinite(row["max_steady_offset_window_median"]):
                text += f"\n{row['max_steady_offset_window_median']:.3g} m"
            if verdict == "oscillating" and np.isfinite(row["limit_cycle_hz_median"]):
                text += f"\n{row['limit_cycle_hz_median']:.3g} Hz"
            ax.text(xs.index(row[x_key]), ys.index(row[y_key]), _text(text), ha="center", va="center",
                    fontsize="x-small", color="white" if verdict in ("diverged", "failed") else "black")
    return fig, agg


def heatmap_figure(sweep: pd.DataFrame, x_key: str, y_key: str, metric: str,
                   prediction: Prediction | None = None) -> Figure:
    """The Figure of :func:`plot_heatmap`."""
    if metric == "verdict":
        fig, agg = verdict_heatmap_figure(sweep, x_key, y_key)
        xs, ys = _ordered(agg[x_key]), _ordered(agg[y_key])
    else:
        column = metric if metric == "non_convergence_rate" else f"{metric}_median"
        agg = sweep_metrics(sweep, by=[x_key, y_key], metrics=[] if metric == "non_convergence_rate" else [metric])
        xs, ys, grid = heatmap_grid(agg, x_key, y_key, column)
        finite = grid[np.isfinite(grid)]
        if metric == "non_convergence_rate":
            norm: Normalize = Normalize(0.0, 1.0)
        elif finite.size and finite.min() > 0 and finite.max() / finite.min() > 20:
            norm = LogNorm(finite.min(), finite.max())
        elif finite.size:
            norm = Normalize(finite.min(), finite.max())
        else:
            norm = Normalize(0.0, 1.0)
        bar = axis_label(metric) + ("" if metric == "non_convergence_rate" else ", median over the seeds")
        fig = draw_heatmap(grid, xs, ys, x_key, y_key, norm=norm, colorbar_label=bar,
                           title=f"{_text(words(metric))}\nover {_seeds(sweep)}{_aggregated_note(sweep, (x_key, y_key))}")
    ax = fig.axes[0]
    for key, values, vertical in ((x_key, xs, True), (y_key, ys, False)):
        if is_delay_key(key) and pd.api.types.is_numeric_dtype(agg[key]) and len(values) > 1:
            def scale(s: float, values: list[Any] = values) -> float | None:
                return float(np.interp(s, values, np.arange(len(values)))) if values[0] <= s <= values[-1] else None
            _margins_on(ax, prediction, vertical=vertical, scale=scale)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize="x-small")
    return fig


def plot_heatmap(sweep: pd.DataFrame, x_key: str, y_key: str, metric: str, path: Path,
                 prediction: Prediction | None = None) -> Path:
    """``metric`` (a sweep metric's median over the seeds, or ``non_convergence_rate``) over the
    grid of ``x_key`` x ``y_key``, aggregated over any other swept key (said in the title);
    grey: no run; each cell annotated (:func:`cell_digits`). Against a delay key the predicted
    margins are drawn in. Written as ``path`` (its suffix names the format: png, pdf, svg)."""
    return save_figure(heatmap_figure(sweep, x_key, y_key, metric, prediction), path)


def metric_vs_key_figure(sweep: pd.DataFrame, key: str, metric: str, prediction: Prediction | None = None,
                         group_by: Sequence[str] = ()) -> Figure:
    """The Figure of :func:`plot_metric_vs_key`."""
    agg = sweep_metrics(sweep, by=[key, *group_by], metrics=[metric])
    numeric = pd.api.types.is_numeric_dtype(agg[key])
    order = _ordered(agg[key])
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 6), sharex=True, height_ratios=(3, 1),
                                      layout="constrained")
    groups = agg.groupby(list(group_by), sort=False) if group_by else [((), agg)]
    short = short_keys(list(group_by))
    for label, g in groups:
        g = g.assign(_x=_positions(g[key].tolist(), order, numeric)).sort_values("_x")
        name = ", ".join(f"{short[k]}={value_text(k, v)}" for k, v in zip(group_by, label if isinstance(label, tuple)
                                                                          else (label,), strict=True)) or "median"
        (line,) = top.plot(g["_x"], g[f"{metric}_median"], "o-", ms=3, label=_text(name))
        top.fill_between(g["_x"], g[f"{metric}_min"], g[f"{metric}_max"], color=line.get_color(), alpha=0.2,
                         lw=0)
    delay = is_delay_key(key) and numeric
    if delay and prediction is not None:
        _margins_on(top, prediction)
        _margins_on(bottom, prediction)
        if metric == LAG_METRIC and prediction.lag_per_s is not None:
            d = np.linspace(0.0, max(order), 50)
            top.plot(d, abs(prediction.lag_per_s) * d, color="k", ls="--", lw=1.0,
                     label=f"predicted steady lag: {abs(prediction.lag_per_s):.3g} m per s of delay")
    if not numeric:
        bottom.set_xticks(range(len(order)), [_tick(v) for v in order])
    _verdict_bars(bottom, sweep, key, order, numeric)
    top.set_ylabel(_axis_text(metric))
    top.grid(True, alpha=0.3)
    top.legend(loc="best", fontsize="x-small")
    bottom.set_ylabel("verdicts\n(fraction of runs)")
    bottom.set_ylim(0.0, 1.0)
    bottom.set_xlabel(_axis_text(key))
    bottom.grid(True, alpha=0.3)
    top.set_title(f"{_text(words(metric))}\nagainst {_text(words(key))}: median and min-max band over "
                  f"{_seeds(sweep)}{_aggregated_note(sweep, (key, *group_by))}", fontsize="medium")
    return fig


def _verdict_bars(ax: Any, sweep: pd.DataFrame, key: str, order: list[Any], numeric: bool) -> None:
    """Stacked bars on ``ax``: at each value of ``key``, the fraction of the runs of each verdict
    (:data:`VERDICT_COLOURS`), over every other swept key and the seeds."""
    counts = sweep.groupby(key)["verdict"].value_counts().unstack(fill_value=0)
    fractions = counts.div(counts.sum(axis=1), axis=0)
    x = np.asarray(_positions(list(fractions.index), order, numeric), dtype=float)
    spacing = np.diff(np.unique(x))
    width = 0.7 * (spacing.min() if spacing.size else max(abs(x[0]) * 0.2, 0.05)) if numeric else 0.7
    below = np.zeros(len(x))
    for verdict in VERDICTS:
        if verdict in fractions:
            share = fractions[verdict].to_numpy(dtype=float)
            ax.bar(x, share, width, bottom=below, color=VERDICT_COLOURS[verdict], label=verdict, edgecolor="white",
                   linewidth=0.5)
            below += share
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="x-small")


def plot_metric_vs_key(sweep: pd.DataFrame, key: str, metric: str, path: Path,
                       prediction: Prediction | None = None, group_by: Sequence[str] = ()) -> Path:
    """``metric`` against the swept ``key``: the median over the seeds (line) and its min-max
    band, one line per combination of ``group_by`` keys (the rest aggregated, said in the
    title), and below the fraction of the runs of each verdict (stacked bars). Against a delay key: the predicted margins
    (vertical lines) and, on :data:`LAG_METRIC`, the steady lag ``lag_per_s * delay``. Written
    as ``path`` (its suffix names the format: png, pdf, svg)."""
    return save_figure(metric_vs_key_figure(sweep, key, metric, prediction, group_by), path)


def plot_sweep(sweep: pd.DataFrame | str | Path, out_dir: str | Path | None = None,
               prediction: Prediction | Mapping[str, Any] | None = None,
               figure_format: str = DEFAULT_FIGURE_FORMAT) -> list[Path]:
    """Every figure of a sweep (:func:`~uavform.orchestrator.analysis.load_sweep`, or its path)
    into ``out_dir`` (default: the sweep directory) in ``figure_format`` (png, pdf or svg): with
    two or more varying axes, ``heatmap_<metric>.<format>`` of :data:`HEATMAP_METRICS` over the
    first two (the first key of each; further axes aggregated); for each varying axis,
    ``<metric>_vs_<key>.<format>`` of :data:`LINE_METRICS` (a line per combination of the other
    axes' values up to :data:`MAX_LINES`, else aggregated). ``prediction``: see
    :class:`Prediction` (default: the sweep's ``prediction.json``, if it has one)."""
    fmt = checked_figure_format(figure_format)
    frame = sweep if isinstance(sweep, pd.DataFrame) else load_sweep(sweep)
    out = Path(out_dir if out_dir is not None else frame.attrs["path"])
    if prediction is None:
        prediction = frame.attrs.get("prediction")  # the sweep's prediction.json, if any
    predicted = None if prediction is None else Prediction.of(prediction)
    if frame.empty:
        log.warning("%s: no finished run to plot", out)
        return []
    varying = _varying(frame)
    paths = []
    if len(varying) >= 2:
        for metric in HEATMAP_METRICS:
            paths.append(plot_heatmap(frame, varying[0], varying[1], metric, out / f"heatmap_{metric}.{fmt}",
                                      predicted))
    else:
        log.info("%s: fewer than two varying swept keys (%s): no heatmap", out, ", ".join(varying) or "none")
    for key in varying:
        others = [k for k in varying if k != key]
        combos = len(frame[others].drop_duplicates()) if others else 1
        group_by = others if combos <= MAX_LINES else []
        for metric in LINE_METRICS:
            paths.append(plot_metric_vs_key(frame, key, metric, out / f"{metric}_vs_{_file_part(key)}.{fmt}",
                                            predicted, group_by))
    return paths


def _error_norms(run: RunData) -> pd.DataFrame:
    """Per logged time (decimated): the worst UAV's and the RMS over the UAVs of the position
    error (m, the formation's n axes)."""
    n = int(run.scenario.get("formation", {}).get("dimension", 2))
    axes = [f"e{a}" for a in ("x", "y", "z")[:n]]
    traj = run.trajectories(["uav", *axes], max_steps=MAX_COMPARE_STEPS)
    squared = (traj[axes].to_numpy(dtype=float) ** 2).sum(axis=1)
    by_time = pd.Series(squared, index=traj["time"].to_numpy()).groupby(level=0, sort=True)
    return pd.DataFrame({"worst": np.sqrt(by_time.max()), "rms": np.sqrt(by_time.mean())})


def compare_errors_figure(paths: Sequence[str | Path], labels: Sequence[str] | None = None) -> Figure | None:
    """The Figure of :func:`plot_compare_errors` (None if no run has a ``trajectories.csv``)."""
    if labels is not None and len(labels) != len(paths):
        raise ValueError(f"{len(labels)} labels for {len(paths)} runs; give one per run")
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    drawn = 0
    for i, path in enumerate(paths):
        run = load_run(path)
        if not (run.path / "trajectories.csv").is_file():
            log.warning("%s: no trajectories.csv; left out of the error plot", run.path)
            continue
        errors = _error_norms(run)
        label = _text(labels[i] if labels is not None else str(path))
        top.plot(errors.index, errors["worst"], lw=1.0, label=label)
        bottom.plot(errors.index, errors["rms"], lw=1.0, label=label)
        drawn += 1
    if not drawn:
        plt.close(fig)
        return None
    for ax, what in ((top, "worst UAV"), (bottom, "RMS over the UAVs")):
        ax.set_yscale("log")
        ax.set_ylabel(f"position error, {what} [m]")
        ax.grid(True, which="both", alpha=0.3)
    top.legend(loc="best", fontsize="x-small")
    bottom.set_xlabel("time [s]")
    top.set_title("Formation position errors")
    # Fixed margins, not constrained layout (which drew the figure twice and measured every tick
    # label of the log axes, half the drawing time): the labels are fixed texts, the tick labels
    # powers of ten.
    fixed_margins(fig, left=0.85, right=0.2, bottom=0.55, top=0.4, hgap=0.25)
    return fig


def plot_compare_errors(paths: Sequence[str | Path], out: str | Path,
                        labels: Sequence[str] | None = None) -> Path | None:
    """Position errors of several runs overlaid (``uavform compare``): the worst UAV's and the
    RMS over the UAVs against time, one line per run (``labels``, one per run, default the
    paths as given), log scale; runs without ``trajectories.csv`` are left out (None if none has
    one). Written as ``out``, whose suffix names the format (png, pdf, svg: ValueError before
    any run is read for another)."""
    figure_format_of(out)
    fig = compare_errors_figure(paths, labels)
    return None if fig is None else save_figure(fig, Path(out))


def ensure_run_figures(run: RunData, figure_format: str = DEFAULT_FIGURE_FORMAT) -> list[Path]:
    """Write those of a run's figures in ``figure_format`` that are missing in that format
    (:func:`~uavform.orchestrator.runs.figures.plot_run`, with the dimension and the saturation
    limits from ``run.json``; a run drawn as PNG gets its PDFs; the figures there are not drawn
    again); the paths written (none if all are there or the run has no ``trajectories.csv``)."""
    scenario = run.scenario
    n = int(scenario.get("formation", {}).get("dimension", 2))
    missing = [name for name in figure_names(n, figure_format) if not (run.path / name).is_file()]
    if not missing:
        return []
    if not (run.path / "trajectories.csv").is_file():
        log.warning("%s: no trajectories.csv: the figures cannot be drawn", run.path)
        return []
    try:
        sat = scenario["saturation"]
        force, torque = tuple(map(float, sat["propeller_force"])), tuple(map(float, sat["tilt_torque"]))
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{run.path / 'run.json'}: no saturation.propeller_force and tilt_torque pairs "
                         "in its scenario") from None
    return plot_run(run.path, dimension=n, force_limits=force, torque_limits=torque, figure_format=figure_format,
                    only=missing)
