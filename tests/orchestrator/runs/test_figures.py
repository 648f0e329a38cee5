"""Tests for orchestrator/runs/figures.py (``plot_run``) on a small synthetic run directory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uavform.orchestrator.runs.figures import plot_run

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _make_run(run_dir: Path) -> None:
    """Three UAVs converging exponentially onto offsets from two leaders, 5 s."""
    t = np.linspace(0.0, 5.0, 51)
    offsets = {1: (0.0, 2.0), 2: (-2.0, -1.0), 3: (2.0, -1.0)}
    leader_of = {1: 1, 2: 1, 3: 2}
    leaders = {1: (1.0, 0.5), 2: (1.0, 0.3)}  # leader velocity (vx, vy)
    rows, lrows = [], []
    for lid, (lvx, lvy) in leaders.items():
        for ti in t:
            lrows.append({"time": ti, "leader": lid, "x": lvx * ti, "y": lvy * ti,
                          "vx": lvx, "vy": lvy})
    for uav, (hx, hy) in offsets.items():
        lvx, lvy = leaders[leader_of[uav]]
        e0x, e0y = 3.0 * uav - 6.0, 2.0 - uav
        for ti in t:
            decay = np.exp(-1.2 * ti)
            ex, ey = e0x * decay, e0y * decay
            row = {
                "time": ti, "uav": uav,
                "x": lvx * ti + hx + ex, "y": lvy * ti + hy + ey, "z": 10.0,
                "vx": lvx - 1.2 * ex, "vy": lvy - 1.2 * ey, "vz": 0.0,
                "roll": 0.0, "pitch": 0.0, "yaw": 0.0,
                "ax_cmd": 1.44 * ex, "ay_cmd": 1.44 * ey, "az_cmd": 0.0,
                "ex": ex, "ey": ey, "ez": 0.5 * ex, "evx": -1.2 * ex, "evy": -1.2 * ey, "evz": -0.6 * ex,
            }
            for i in range(1, 5):
                row[f"f{i}"] = 5.0 + 3.0 * decay * np.cos(i * ti)
                row[f"tau{i}"] = 2.0 * decay * np.sin(i * ti)
                row[f"alpha{i}"] = 0.1 * decay
            rows.append(row)
    pd.DataFrame(rows).to_csv(run_dir / "trajectories.csv", index=False)
    pd.DataFrame(lrows).to_csv(run_dir / "leaders.csv", index=False)


LIMITS = {"force_limits": (0.0, 20.0), "torque_limits": (-5.0, 5.0)}
NAMES = ["fig4_trajectories.png", "fig5_errors.png", "fig6_forces.png", "fig7_torques.png"]


@pytest.fixture(scope="module")
def planar(tmp_path_factory) -> tuple[Path, list[Path]]:
    """A synthetic run directory plotted as a planar (n = 2) run, and the figures' paths."""
    run_dir = tmp_path_factory.mktemp("planar")
    _make_run(run_dir)
    return run_dir, plot_run(run_dir, dimension=2, **LIMITS)


@pytest.mark.slow
def test_plot_run_writes_four_pngs(planar) -> None:
    tmp_path, paths = planar
    assert [p.name for p in paths] == NAMES
    for p in paths:
        assert p.parent == tmp_path and p.is_file()
        data = p.read_bytes()
        assert data.startswith(PNG_MAGIC)
        assert 10_000 < len(data) < 5_000_000
    # no temporary files left behind
    assert not [f for f in tmp_path.iterdir() if ".tmp" in f.name]


def test_plot_run_draws_only_the_figures_asked(tmp_path: Path) -> None:
    """``only``: just those of the names (the trajectories, the figure of one panel); a name that
    is not one of the run's figures is refused before anything is read or drawn."""
    with pytest.raises(ValueError, match=r"not a figure of this run: altitude\.png"):
        plot_run(tmp_path, dimension=2, **LIMITS, only=["altitude.png"])  # no trajectories.csv: not read
    _make_run(tmp_path)
    paths = plot_run(tmp_path, dimension=2, **LIMITS, only=[NAMES[0]])
    assert paths == [tmp_path / NAMES[0]] and [p.name for p in tmp_path.glob("*.png")] == [NAMES[0]]
    assert paths[0].read_bytes().startswith(PNG_MAGIC)


def test_plot_run_missing_column(tmp_path: Path) -> None:
    _make_run(tmp_path)
    df = pd.read_csv(tmp_path / "trajectories.csv").drop(columns=["tau3"])
    df.to_csv(tmp_path / "trajectories.csv", index=False)
    with pytest.raises(ValueError, match="tau3"):
        plot_run(tmp_path, dimension=2, **LIMITS)
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.slow
def test_plot_run_3d_adds_the_altitudes_and_z_errors(tmp_path: Path, planar) -> None:
    _make_run(tmp_path)
    two, _ = planar
    paths = plot_run(tmp_path, dimension=3, **LIMITS)
    assert [p.name for p in paths] == [*NAMES, "altitude.png"]
    assert all(p.read_bytes().startswith(PNG_MAGIC) for p in paths)
    assert not (two / "altitude.png").exists()
    # Fig. 5 has a third column of panels (ez, evz) for n = 3: a wider figure.
    import matplotlib.image as mpimg

    wide, narrow = mpimg.imread(tmp_path / "fig5_errors.png"), mpimg.imread(two / "fig5_errors.png")
    assert wide.shape[1] == pytest.approx(1.5 * narrow.shape[1], rel=0.01) and wide.shape[0] == narrow.shape[0]


#: The first bytes of a file of each figure format.
MAGIC = {"png": (PNG_MAGIC,), "pdf": (b"%PDF-",), "svg": (b"<?xml", b"<svg")}


def test_figure_names_take_the_format() -> None:
    from uavform.orchestrator.runs.figures import figure_names

    assert figure_names(2) == tuple(NAMES)
    assert figure_names(3, "svg") == tuple(n.replace(".png", ".svg") for n in NAMES) + ("altitude.svg",)
    with pytest.raises(ValueError, match=r"figure format 'jpg': allowed png, pdf, svg"):
        figure_names(2, "jpg")


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["pdf"])
def test_plot_run_writes_each_format(tmp_path: Path, fmt: str) -> None:
    """Real files of the format (magic bytes) under the format's names, the axes in words with
    units (an SVG keeps each label's text as a comment beside its glyphs). SVG: a real run's
    figures through ``uavform analyze --figure-format svg`` (tests/orchestrator/test_analysis.py:
    the same names, magic bytes, label texts and no PNG written), and save_figure's test below."""
    _make_run(tmp_path)
    paths = plot_run(tmp_path, dimension=2, **LIMITS, figure_format=fmt)
    assert [p.name for p in paths] == [n.replace(".png", f".{fmt}") for n in NAMES]
    for p in paths:
        assert p.read_bytes().lstrip().startswith(MAGIC[fmt]), p.name
    assert not list(tmp_path.glob("*.png"))
    if fmt == "svg":
        text = paths[1].read_text(encoding="utf-8")
        assert "<svg" in text[:2000] and "time [s]" in text and "$e_x$ [m]" in text


def test_save_figure_writes_the_format_its_path_names_reproducibly(tmp_path: Path) -> None:
    """Each format's file (magic bytes), the same bytes when drawn twice (no creation date, fixed
    SVG ids); another suffix is one line and closes the figure, writing nothing."""
    import matplotlib.pyplot as plt
    from uavform.orchestrator.runs.figures import save_figure

    def draw(path: Path) -> bytes:
        fig, ax = plt.subplots()
        ax.plot([0, 1, 2], [0, 1, 4], label="UAV 1")
        ax.set_xlabel("time [s]")
        ax.legend()
        return save_figure(fig, path).read_bytes()

    for fmt, magic in MAGIC.items():
        first = draw(tmp_path / f"a.{fmt}")
        assert first.startswith(magic[0]) and draw(tmp_path / f"b.{fmt}") == first, fmt
        assert b"CreationDate" not in first and b"<dc:date>" not in first, fmt  # equal also a second later
    fig = plt.figure()
    with pytest.raises(ValueError, match=r"c\.jpg: a figure file must end in \.png, \.pdf, \.svg"):
        save_figure(fig, tmp_path / "c.jpg")
    assert not plt.fignum_exists(fig.number) and not (tmp_path / "c.jpg").exists()


def test_run_scenario_refuses_another_format_before_anything(tmp_path: Path) -> None:
    from uavform.orchestrator.runs.run import run_scenario
    from uavform.orchestrator.scenario import load_scenario

    with pytest.raises(ValueError, match=r"^figure format 'jpg': allowed png, pdf, svg$"):
        run_scenario(load_scenario(None, {"run.duration": "1"}), tmp_path / "out", figure_format="jpg")
    assert not (tmp_path / "out").exists()
