"""Figures 4-7 of the paper from a run's ``trajectories.csv`` and ``leaders.csv``, and for a 3-D
formation (n = 3) the altitudes of the UAVs against their planned altitudes; the one writer of
every figure (:func:`save_figure`: PNG, PDF or SVG, :mod:`.figure_formats`)."""

from __future__ import annotations

import logging
from collections.abc import Callable, Collection, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from uavform.orchestrator.runs.figure_formats import (
    DEFAULT_FIGURE_FORMAT,
    checked_figure_format,
    figure_format_of,
)

from uavform.atomic_files import write_atomically  # noqa: E402

logger = logging.getLogger(__name__)

TRAJ_COLUMNS: tuple[str, ...] = (
    "time", "uav", "x", "y", "z", "ex", "ey", "ez", "evx", "evy", "evz",
    "f1", "f2", "f3", "f4", "tau1", "tau2", "tau3", "tau4",
)
LEADER_COLUMNS: tuple[str, ...] = ("time", "leader", "x", "y")


#: zlib level of the PNGs: 1 encodes these line plots about twice as fast as the default 6, files ~30 % larger.
PNG_COMPRESS_LEVEL = 1

#: Resolution of the PNGs (dots per inch); PDF and SVG are vector files.
PNG_DPI = 120

#: What each format is written with: no creation date (PDF, SVG) and fixed SVG element ids, so
#: that the same data give the same bytes in every format; fonts embedded as TrueType (Type 42)
#: in PDFs, which publishers' checks accept (matplotlib's default Type 3 is often refused), and
#: drawn as paths in SVGs (the text of each label is kept as a comment beside its glyphs).
SAVE_OPTIONS: dict[str, dict[str, object]] = {
    "png": {"dpi": PNG_DPI, "pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}},
    "pdf": {"metadata": {"CreationDate": None}},
    "svg": {"metadata": {"Date": None}},
}
SAVE_RC: dict[str, dict[str, object]] = {"png": {}, "pdf": {"pdf.fonttype": 42}, "svg": {"svg.hashsalt": "uavform"}}

#: At most this many time steps are drawn; longer runs are decimated (every k-th step).
MAX_PLOTTED_STEPS = 20_000

#: At most about this many rows (time steps x UAVs) are drawn: a run of many UAVs is decimated
#: further, so that reading a ``trajectories.csv`` of any size for the figures (``uavform
#: analyze``) takes bounded memory (docs/analysis.md).
MAX_PLOTTED_ROWS = 400_000

#: Rows of every column read at a time (a chunk of ``trajectories.csv`` is about 40 MB in memory).
READ_CHUNK_ROWS = 100_000


def read_decimated(path: Path, required: Sequence[str], *, columns: Sequence[str] | None = None,
                   max_steps: int | None = MAX_PLOTTED_STEPS, max_rows: int | None = None) -> pd.DataFrame:
    """Read a CSV with a ``time`` column (s), check the ``required`` columns, and keep every k-th
    time step so that at most ``max_steps`` steps (None: every step, every row) and about
    ``max_rows`` rows (default :data:`MAX_PLOTTED_ROWS`) are left; read in chunks, so a long run
    never has all its rows in memory. ``columns``: read only these (default: all)."""
    max_rows = MAX_PLOTTED_ROWS if max_rows is None else max_rows
    header = pd.read_csv(path, nrows=0).columns
    for col in required:
        if col not in header:
            raise ValueError(f"{path.name}: missing required column '{col}'")
    usecols = None if columns is None else list(dict.fromkeys(["time", *columns]))
    if max_steps is None:
        return pd.concat(pd.read_csv(path, usecols=usecols, chunksize=READ_CHUNK_ROWS), ignore_index=True)
    # One pass while every step is kept (the usual case); a second pass only to decimate.
    chunks: list[pd.DataFrame] = []
    seen: set[float] = set()
    rows = 0
    for chunk in pd.read_csv(path, usecols=usecols, chunksize=READ_CHUNK_ROWS):
        seen.update(chunk["time"].unique().tolist())
        rows += len(chunk)
        if len(seen) > max(1, max_steps) or rows > max(1, max_rows):
            break
        chunks.append(chunk)
    else:
        if chunks:
            return pd.concat(chunks)
    chunks.clear()
    seen.clear()
    times, rows = [], 0
    for part in pd.read_csv(path, usecols=["time"], chunksize=500_000):
        times.append(part["time"].drop_duplicates())
        rows += len(part)
    kept = pd.concat(times).drop_duplicates().to_numpy()
    del times
    stride = max(1, -(-len(kept) // max(1, max_steps)), -(-rows // max(1, max_rows)))
    kept = kept[::stride]
    return pd.concat(c[c["time"].isin(kept)] for c in pd.read_csv(path, usecols=usecols, chunksize=READ_CHUNK_ROWS))


def fixed_margins(fig: Figure, *, left: float = 0.9, right: float = 0.25, bottom: float = 0.6, top: float = 0.45,
                  wgap: float = 0.9, hgap: float = 0.45) -> None:
    """Place the subplot grid of ``fig`` with fixed margins and gaps, in inches: no layout
    engine measures the drawn text (``tight_layout`` took more time than drawing). The defaults
    leave room for tick labels of up to about 8 characters, an axis label and a title."""
    width, height = fig.get_size_inches()
    nrows, ncols = fig.axes[0].get_subplotspec().get_gridspec().get_geometry() if fig.axes else (1, 1)
    axes_w = (width - left - right - (ncols - 1) * wgap) / ncols
    axes_h = (height - bottom - top - (nrows - 1) * hgap) / nrows
    fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height, top=1 - top / height,
                        wspace=wgap / axes_w, hspace=hgap / axes_h)


def save_figure(fig: Figure, path: Path, figure_format: str | None = None) -> Path:
    """Write a figure atomically (temporary file, then os.replace) as ``path``, in
    ``figure_format`` (default: the format ``path``'s suffix names, :func:`figure_format_of`);
    ValueError (one line) for a format that is not one of
    :data:`~uavform.orchestrator.runs.figure_formats.FIGURE_FORMATS`. The figure is closed."""
    try:
        fmt = checked_figure_format(figure_format) if figure_format is not None else figure_format_of(path)

        def write(tmp: Path) -> None:
            with matplotlib.rc_context(SAVE_RC[fmt]):
                fig.savefig(tmp, format=fmt, **SAVE_OPTIONS[fmt])

        write_atomically(path, write)
    finally:
        plt.close(fig)
    logger.info("wrote %s", path)
    return path


def _fig_trajectories(traj: pd.DataFrame, leaders: pd.DataFrame | None) -> Figure:
    """Fig. 4: x-y paths of UAVs and virtual leaders, final formation shape."""
    fig, ax = plt.subplots(figsize=(7, 6))
    finals = []
    for uav, g in traj.groupby("uav", sort=True):
        g = g.sort_values("time")
        (line,) = ax.plot(g["x"], g["y"], label=f"UAV {uav}")
        ax.plot(g["x"].iloc[0], g["y"].iloc[0], "o", color=line.get_color(), mfc="none")
        ax.plot(g["x"].iloc[-1], g["y"].iloc[-1], "s", color=line.get_color())
        finals.append((g["x"].iloc[-1], g["y"].iloc[-1]))
    if leaders is not None:
        for k, (lid, g) in enumerate(leaders.groupby("leader", sort=True)):
            g = g.sort_values("time")
            ax.plot(g["x"], g["y"], "k--", lw=1.0,
                    label="virtual leaders" if k == 0 else None)
    if len(finals) >= 2:
        xs = [p[0] for p in finals] + ([finals[0][0]] if len(finals) > 2 else [])
        ys = [p[1] for p in finals] + ([finals[0][1]] if len(finals) > 2 else [])
        ax.plot(xs, ys, ":", color="grey", lw=1.0, label="formation at final time")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (East) [m]")
    ax.set_ylabel("y (North) [m]")
    ax.set_title("UAV trajectories in the x-y plane (o start, \u25a0 end)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fixed_margins(fig)
    return fig


def _fig_errors(traj: pd.DataFrame, dimension: int) -> Figure:
    """Fig. 5: position and velocity formation errors, one column per formation axis; with
    integral action (nonzero ``ax_int``...) a third row, the integral part of the command."""
    axes_names = ("x", "y", "z")[:dimension]
    integral = all(f"a{a}_int" in traj for a in axes_names) and bool(
        traj[[f"a{a}_int" for a in axes_names]].abs().to_numpy().max(initial=0.0) > 0)
    rows = 3 if integral else 2
    fig, axes = plt.subplots(rows, dimension, figsize=(5 * dimension, 3.5 * rows), sharex=True, squeeze=False)
    for col_index, a in enumerate(axes_names):
        panels = ((f"e{a}", f"Position error $e_{a}$", f"$e_{a}$ [m]"),
                  (f"ev{a}", f"Velocity error $e_{{v{a}}}$", f"$e_{{v{a}}}$ [m/s]"))
        if integral:
            panels += ((f"a{a}_int", f"Integral part of the command $a_{{{a},int}}$", f"$a_{{{a},int}}$ [m/s$^2$]"),)
        for row_index, (col, title, ylabel) in enumerate(panels):
            ax = axes[row_index, col_index]
            for uav, g in traj.groupby("uav", sort=True):
                g = g.sort_values("time")
                ax.plot(g["time"], g[col], label=f"UAV {uav}")
            ax.set_title(title)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(loc="best", fontsize="small")
    fig.suptitle("Formation tracking errors" + (" and integral action" if integral else ""))
    fixed_margins(fig, top=0.8)
    return fig


def _fig_altitude(traj: pd.DataFrame) -> Figure:
    """Altitude z of every UAV (solid) and its planned altitude z - ez (dashed), ENU up."""
    fig, ax = plt.subplots(figsize=(8, 5))
    for uav, g in traj.groupby("uav", sort=True):
        g = g.sort_values("time")
        (line,) = ax.plot(g["time"], g["z"], label=f"UAV {uav}")
        ax.plot(g["time"], g["z"] - g["ez"], "--", color=line.get_color(), lw=1.0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("z (Up) [m]")
    ax.set_title("Altitudes (dashed: planned)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fixed_margins(fig)
    return fig


def _fig_actuators(
    traj: pd.DataFrame,
    prefix: str,
    limits: tuple[float, float],
    title: str,
    ylabel: str,
) -> Figure:
    """Figs. 6-7: four actuator signals per UAV, one panel per UAV, with limits."""
    uavs = sorted(traj["uav"].unique())
    n = max(len(uavs), 1)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.2 * n + 1), sharex=True, sharey=True,
                             squeeze=False)
    for ax, uav in zip(axes[:, 0], uavs):
        g = traj[traj["uav"] == uav].sort_values("time")
        for i in range(1, 5):
            ax.plot(g["time"], g[f"{prefix}{i}"], label=f"{prefix}{i}")
        for lim in limits:
            ax.axhline(lim, color="r", ls="--", lw=1.0)
        ax.set_ylabel(ylabel)
        ax.set_title(f"UAV {uav}", fontsize="medium")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize="small", ncol=4)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"{title} (dashed: saturation limits)")
    fixed_margins(fig, top=0.75, hgap=0.35)
    return fig


#: The paper's figures, drawn for every run (docs/results.md): file names without their suffix.
PAPER_FIGURES = ("fig4_trajectories", "fig5_errors", "fig6_forces", "fig7_torques")
#: The altitudes' figure, drawn for a 3-D formation (n = 3) only.
ALTITUDE_FIGURE = "altitude"


def figure_names(dimension: int, figure_format: str = DEFAULT_FIGURE_FORMAT) -> tuple[str, ...]:
    """The files :func:`plot_run` writes for a formation of ``dimension`` n in ``figure_format``,
    in order (``fig4_trajectories.png`` ...)."""
    fmt = checked_figure_format(figure_format)
    return tuple(f"{stem}.{fmt}" for stem in PAPER_FIGURES + ((ALTITUDE_FIGURE,) if dimension == 3 else ()))


def plot_run(
    run_dir: Path,
    *,
    dimension: int,
    force_limits: tuple[float, float],
    torque_limits: tuple[float, float],
    figure_format: str = DEFAULT_FIGURE_FORMAT,
    only: Collection[str] | None = None,
) -> list[Path]:
    """Write the :func:`figure_names` files (fig4..fig7, and ``altitude`` for ``dimension`` 3) in
    ``figure_format`` (png, pdf or svg) into ``run_dir`` and return their paths in order;
    ``force_limits`` in N, ``torque_limits`` in N.m. ``only``: just these of the names (e.g. the
    missing ones; ValueError for a name that is not one of them); default every one."""
    run_dir = Path(run_dir)
    names = figure_names(dimension, figure_format)  # a bad format before any reading
    if only is not None:
        if unknown := sorted(set(only) - set(names)):
            raise ValueError(f"not a figure of this run: {', '.join(unknown)}; its figures are {', '.join(names)}")
        names = tuple(name for name in names if name in only)
    traj = read_decimated(run_dir / "trajectories.csv", TRAJ_COLUMNS)
    leaders_path = run_dir / "leaders.csv"
    leaders = read_decimated(leaders_path, LEADER_COLUMNS) if leaders_path.exists() else None
    if leaders is None:
        logger.warning("%s not found: leaders not drawn", leaders_path)

    # Titles at a fixed height (axes.titley): matplotlib otherwise measures every axis's tick
    # labels to place them, about a third of the drawing time; these axes have none on top.
    with matplotlib.rc_context({"axes.titley": 1.0}):
        return _draw_run(run_dir, names, traj, leaders, dimension, force_limits, torque_limits)


def _draw_run(run_dir: Path, names: tuple[str, ...], traj: pd.DataFrame, leaders: pd.DataFrame | None,
              dimension: int, force_limits: tuple[float, float], torque_limits: tuple[float, float]) -> list[Path]:
    """Draw and write each of ``names`` (file names of :func:`figure_names`), in their order."""
    draw: dict[str, Callable[[], Figure]] = {
        PAPER_FIGURES[0]: lambda: _fig_trajectories(traj, leaders),
        PAPER_FIGURES[1]: lambda: _fig_errors(traj, dimension),
        PAPER_FIGURES[2]: lambda: _fig_actuators(traj, "f", force_limits, "Propeller forces", "force [N]"),
        PAPER_FIGURES[3]: lambda: _fig_actuators(traj, "tau", torque_limits, "Rotor tilt torques", "torque [N.m]"),
        ALTITUDE_FIGURE: lambda: _fig_altitude(traj),
    }
    return [save_figure(draw[Path(name).stem](), run_dir / name) for name in names]
