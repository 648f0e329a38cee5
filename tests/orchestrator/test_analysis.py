"""Result analysis (orchestrator/analysis/: runs, sweeps, index, plots; ``uavform analyze``, ``compare``,
``runs``) on real runs: the ``short_run`` fixture, and a sweep directory in the sweep format
(docs/analysis.md, orchestrator/sweeps/rows.py) made of four real 1-s flights by
:func:`build_sweep_directory`, so that these tests do not wait for the sweep engine."""

from __future__ import annotations

import csv
import io
import itertools
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uavform.orchestrator import analysis
from uavform.orchestrator.analysis import (
    compare_runs,
    link_latencies,
    load_run,
    load_sweep,
    run_index,
    run_metrics,
    scenario_differences,
    scenario_keys,
    sweep_metrics,
)
from uavform.orchestrator.analysis.plots import Prediction
from uavform.orchestrator.runs.csv_files import FLOAT_FORMAT
from uavform.orchestrator.sweeps.rows import METRICS, sweep_columns, sweep_row

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
#: The first bytes of a file of each figure format.
MAGIC = {"png": PNG_MAGIC, "pdf": b"%PDF-", "svg": b"<?xml"}
#: The base scenario of the test sweep: the paper's, 1 s, with the published gains (no synthesis).
SWEEP_BASE = {"run.duration": "1", "synthesis.gains": '"paper"'}
SWEEP_AXES = [{"keys": ["comms.default.delay"], "values": [[0.0], [0.05]]},
              {"keys": ["comms.default.loss"], "values": [[0.0], [0.3]]}]
SWEEP_SEEDS = [0]


def build_sweep_directory(root: Path, axes: list[dict], seeds: list[int], base: dict[str, str]) -> tuple[Path, Path]:
    """A sweep directory ``root/paper-sweep`` in the sweep format (docs/analysis.md), written
    here from REAL runs (``run_scenario`` on each point of the product of ``axes`` and
    ``seeds``) with :mod:`uavform.orchestrator.sweeps.rows`; and the directory holding the
    full run directories (the sweep keeps only run.json and summary.csv of each)."""
    from uavform.orchestrator.runs.metadata import plain_data
    from uavform.orchestrator.runs.run import run_scenario
    from uavform.orchestrator.scenario import load_scenario

    out, flown = root / "paper-sweep", root / "flown"
    keys = [k for a in axes for k in a["keys"]]
    points = []
    for run, (*rows, seed) in enumerate(itertools.product(*(a["values"] for a in axes), seeds)):
        overrides = dict(zip(keys, [v for row in rows for v in row], strict=True))
        points.append({"run": run, "overrides": overrides, "seed": seed})
    summary_rows, timing_rows = [], []
    for point in points:
        text = {k: json.dumps(v) for k, v in point["overrides"].items()}
        scenario = load_scenario(None, {**base, **text, "seed": str(point["seed"])})
        outcome = run_scenario(scenario, flown, figures=False)  # a sweep keeps no figures
        meta = json.loads((outcome.path / "run.json").read_text())
        summary = pd.read_csv(outcome.path / "summary.csv")
        summary_rows.append(sweep_row(point["run"], point["overrides"], point["seed"], summary, meta))
        timing_rows.append({"run": point["run"], "wall_seconds": 1.0, "flight_wall_seconds": meta["flight_wall_seconds"],
                            "worker": os.getpid()})
        kept = out / "runs" / f"{point['run']:05d}"
        kept.mkdir(parents=True)
        for name in ("run.json", "summary.csv"):
            shutil.copy(outcome.path / name, kept / name)
    table = pd.DataFrame(summary_rows, columns=sweep_columns(keys))
    table.to_csv(out / "summary.csv", index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    pd.DataFrame(timing_rows).to_csv(out / "timings.csv", index=False, lineterminator="\n")
    base_scenario = plain_data(load_scenario(None, base))
    (out / "sweep.json").write_text(json.dumps({
        "label": out.name, "scenario": json.loads(json.dumps(base_scenario)), "axes": axes, "seeds": seeds,
        "runs": len(points), "points": points, "versions": {}, "git": None, "workers": 1,
        "backend": "processes"}, indent=2))
    return out, flown


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory) -> tuple[Path, Path]:
    """Four real 1-s runs: delay 0 / 50 ms x loss 0 / 30 %, seed 0."""
    return build_sweep_directory(tmp_path_factory.mktemp("sweep"), SWEEP_AXES, SWEEP_SEEDS, SWEEP_BASE)


@pytest.fixture
def run_copy(short_run, tmp_path) -> Path:
    """A copy of the short run (tests may change it)."""
    return Path(shutil.copytree(short_run.path, tmp_path / "results" / short_run.path.name))


def one_line_error(code: int, out: str, err: str, *needles: str) -> None:
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavform: error: "), err
    for needle in needles:
        assert needle in lines[0], lines[0]


# ------------------------------------------------------------------------------ runs

@pytest.mark.slow
def test_load_run_and_run_metrics(short_run) -> None:
    run = load_run(short_run.path)
    assert run.status == "completed" and run.converged == short_run.verdict.converged
    assert run.scenario["run"]["duration"] == 20.0
    expected = pd.read_csv(short_run.path / "summary.csv")
    pd.testing.assert_frame_equal(run_metrics(short_run.path), expected, check_dtype=False)
    assert run.summary["uav"].dtype == np.int64 and run.summary["converged"].dtype == bool
    traj = run.trajectories(["ex", "ey"], max_steps=100)
    assert list(traj.columns) == ["time", "uav", "ex", "ey"] and traj["time"].nunique() <= 100


@pytest.mark.slow
def test_link_latencies_is_the_full_distribution(short_run) -> None:
    """latencies.csv sums to comms.csv's latency_count, link by link; on the short run's ideal
    links (nothing duplicated) that is every delivered packet."""
    latencies = link_latencies(short_run.path)
    assert list(latencies.columns) == ["sender", "receiver", "latency_s", "count"]
    comms = load_run(short_run.path).comms()
    sums = latencies.groupby(["sender", "receiver"], sort=False)["count"].sum()
    assert len(sums) == len(comms)
    for _, link in comms.iterrows():
        total = sums[(link["sender"], link["receiver"])]
        assert total == link["latency_count"] == link["delivered"] > 0
        rows = latencies[(latencies["sender"] == link["sender"]) & (latencies["receiver"] == link["receiver"])]
        mean = float(np.dot(rows["latency_s"], rows["count"]) / total)
        assert mean == pytest.approx(link["latency_mean"], abs=1e-9)
        assert rows["latency_s"].max() == pytest.approx(link["latency_max"], abs=1e-9)


@pytest.mark.slow
def test_analyze_a_run_prints_its_table_and_redraws_missing_figures(cli, run_copy) -> None:
    (run_copy / "fig5_errors.png").unlink()
    code, out, err = cli("analyze", str(run_copy), "--no-plots")
    assert code == 0, err
    assert not (run_copy / "fig5_errors.png").exists()
    assert out.startswith(f"{run_copy}: completed, ") and "max_W_m" in out
    assert len([line for line in out.splitlines() if line.split()[:1] in (["1"], ["6"])]) == 2
    code, out, err = cli("analyze", str(run_copy))
    assert code == 0, err
    assert (run_copy / "fig5_errors.png").read_bytes()[:8] == PNG_MAGIC and "fig5_errors.png" in out
    assert out.splitlines()[-1] == f"plots: {run_copy / 'fig5_errors.png'}"  # the figures there are not drawn again
    code, out, err = cli("analyze", str(run_copy), "--csv", "--no-plots")
    assert code == 0, err
    assert out == (run_copy / "summary.csv").read_text()  # the same table, the same text


# ------------------------------------------------------------------------------ sweeps

@pytest.mark.slow
def test_load_sweep_is_typed(sweep_dir) -> None:
    sweep = load_sweep(sweep_dir[0])
    assert sweep.attrs["swept"] == ["comms.default.delay", "comms.default.loss"]
    assert sweep.attrs["runs"] == len(sweep) == 4 and sweep.attrs["seeds"] == SWEEP_SEEDS
    assert list(sweep.columns) == sweep_columns(sweep.attrs["swept"])
    assert sweep["run"].tolist() == [0, 1, 2, 3]
    assert sweep["comms.default.delay"].tolist() == [0.0, 0.0, 0.05, 0.05]
    assert sweep["comms.default.loss"].tolist() == [0.0, 0.3, 0.0, 0.3]
    assert sweep["converged"].dtype == bool and set(sweep["status"]) == {"completed"}
    assert all(sweep[m].dtype == float for m in METRICS)
    # 30 % loss drops messages; none are dropped on the ideal link
    assert (sweep["messages_dropped"] > 0).tolist() == [False, True, False, True]


@pytest.mark.slow
def test_load_sweep_without_summary_rebuilds_it_from_the_runs(sweep_dir, tmp_path) -> None:
    copy = Path(shutil.copytree(sweep_dir[0], tmp_path / "sweep"))
    (copy / "summary.csv").unlink()
    shutil.rmtree(copy / "runs" / "00002")  # not finished yet
    rebuilt = load_sweep(copy)
    whole = load_sweep(sweep_dir[0])
    assert rebuilt["run"].tolist() == [0, 1, 3]
    pd.testing.assert_frame_equal(rebuilt.reset_index(drop=True), whole[whole["run"] != 2].reset_index(drop=True),
                                  rtol=1e-9)


@pytest.mark.slow
def test_a_sweep_before_its_first_run_finished_has_an_empty_table(cli, sweep_dir, tmp_path) -> None:
    copy = tmp_path / "sweep"
    copy.mkdir()
    shutil.copy(sweep_dir[0] / "sweep.json", copy / "sweep.json")
    code, out, err = cli("analyze", str(copy))
    assert code == 0, err
    assert out.startswith(f"{copy}: 0/4 runs") and out.endswith("\nno run has finished yet\n")
    assert not list(copy.glob("*.png"))
    assert list(sweep_metrics(copy).columns[:4]) == ["comms.default.delay", "comms.default.loss", "runs", "converged"]


@pytest.mark.slow
def test_sweep_metrics_aggregate_over_the_other_runs(sweep_dir) -> None:
    sweep = load_sweep(sweep_dir[0])
    per_point = sweep_metrics(sweep)
    assert len(per_point) == 4 and (per_point["runs"] == 1).all()
    assert per_point["max_rms_position_error_median"].tolist() == sweep["max_rms_position_error"].tolist()
    by_delay = sweep_metrics(sweep, by=["comms.default.delay"], metrics=["max_rms_position_error"])
    assert by_delay["comms.default.delay"].tolist() == [0.0, 0.05] and (by_delay["runs"] == 2).all()
    for delay, row in by_delay.set_index("comms.default.delay").iterrows():
        values = sweep.loc[sweep["comms.default.delay"] == delay, "max_rms_position_error"]
        assert row["max_rms_position_error_median"] == pytest.approx(values.median())
        assert (row["max_rms_position_error_min"], row["max_rms_position_error_max"]) == (values.min(), values.max())
        assert row["non_convergence_rate"] == 1.0 - sweep.loc[values.index, "converged"].mean()
    with pytest.raises(ValueError, match="unknown column.*nonsense"):
        sweep_metrics(sweep, by=["nonsense"])


@pytest.mark.slow
def test_sweep_statistics_on_the_real_sweep(sweep_dir) -> None:
    """Mean, std, n and the 95 % t-interval over the two runs of each delay, against scipy;
    over one run (each grid point): no interval."""
    from scipy import stats

    sweep = load_sweep(sweep_dir[0])
    metric = "max_rms_position_error"
    by_delay = sweep_metrics(sweep, by=["comms.default.delay"], metrics=[metric], stat="mean").set_index(
        "comms.default.delay")
    for delay, row in by_delay.iterrows():
        values = sweep.loc[sweep["comms.default.delay"] == delay, metric].to_numpy()
        assert len(values) == row[f"{metric}_n"] == 2 and values[0] != values[1]
        assert row[f"{metric}_mean"] == pytest.approx(values.sum() / 2, rel=1e-12)
        assert row[f"{metric}_std"] == pytest.approx(abs(values[0] - values[1]) / np.sqrt(2), rel=1e-12)
        interval = stats.ttest_1samp(values, 0.0).confidence_interval(0.95)
        assert (row[f"{metric}_ci_low"], row[f"{metric}_ci_high"]) == pytest.approx((interval.low, interval.high))
        assert row[f"{metric}_median"] == pytest.approx(np.median(values))  # the columns of before, unchanged
    per_point = sweep_metrics(sweep)
    assert (per_point[f"{metric}_n"] == 1).all() and per_point[f"{metric}_ci_low"].isna().all()
    assert per_point[f"{metric}_mean"].tolist() == sweep[metric].tolist()


def _field(path: Path, column: str) -> list[str]:
    """A column of a CSV file as the text written."""
    table = pd.read_csv(path, dtype=str, keep_default_na=False)
    return table[column].tolist()


@pytest.mark.slow
def test_never_settled_is_inf_in_every_file_table_and_api(cli, sweep_dir, tmp_path) -> None:
    """The test sweep's 1-s flights from the spread starts never settle into 5 cm: one
    representation, inf, from the run's summary.csv to the sweep's, analyze and compare."""
    out, flown = sweep_dir
    runs = sorted(p for p in flown.iterdir() if p.is_dir())
    tolerance = json.loads((runs[0] / "run.json").read_text())["verdict"]["tolerance"]
    for run in runs:  # the flights end outside the tolerance: never settled
        assert (run_metrics(run)["final_position_error"] >= tolerance).all()
        assert set(_field(run / "summary.csv", "settling_time")) == {"inf"}
        assert np.isposinf(load_run(run).summary["settling_time"]).all()
    assert set(_field(out / "summary.csv", "max_settling_time")) == {"inf"}
    sweep = load_sweep(out)
    assert np.isposinf(sweep["max_settling_time"]).all()
    table = sweep_metrics(sweep)
    assert (table["never_settled"] == table["runs"]).all() and np.isposinf(table["max_settling_time_median"]).all()
    assert np.isposinf(table["max_settling_time_mean"]).all() and (table["max_settling_time_n"] == 0).all()
    code, text, err = cli("analyze", str(runs[0]), "--no-plots")
    assert code == 0, err
    settle = text.splitlines()[2].split().index("settle_s")
    assert {line.split()[settle] for line in text.splitlines()[3:]} == {"inf"}
    code, text, err = cli("analyze", str(out), "--no-plots", "--stat", "mean", "--format", "md")
    assert code == 0, err
    header, *rows = [line.strip("|").split(" | ") for line in text.splitlines() if not line.startswith("| ---")]
    header = [h.strip() for h in header]
    assert {r[header.index("settle_s")].strip() for r in rows} == {"inf"}
    assert {r[header.index("never_settled")].strip() for r in rows} == {"1"}
    code, text, err = cli("compare", str(runs[0]), str(runs[1]), "--no-plots")
    assert code == 0, err
    assert [line.split()[1:] for line in text.splitlines() if line.startswith("max_settling_time ")] == [["inf", "inf"]]
    code, text, err = cli("compare", str(runs[0]), str(runs[1]), "--no-plots", "--csv")
    assert code == 0, err
    assert np.isposinf(pd.read_csv(io.StringIO(text))["max_settling_time"]).all()
    assert np.isposinf(compare_runs([runs[0], runs[1]])["max_settling_time"]).all()


@pytest.mark.slow
def test_files_of_earlier_versions_read_never_settled_as_inf(sweep_dir, tmp_path) -> None:
    """Earlier versions wrote "never settled" as an empty cell: read as inf, in a run's table and
    a sweep's; a failed run's empty metrics stay NaN (no value)."""
    out, flown = sweep_dir
    run = Path(shutil.copytree(min(p for p in flown.iterdir() if p.is_dir()), tmp_path / "run"))
    old = pd.read_csv(run / "summary.csv", dtype=str, keep_default_na=False)
    old["settling_time"] = ""
    old.to_csv(run / "summary.csv", index=False, lineterminator="\n")
    assert np.isposinf(run_metrics(run)["settling_time"]).all()
    assert np.isposinf(compare_runs([run, run])["max_settling_time"]).all()
    sweep = Path(shutil.copytree(out, tmp_path / "sweep"))
    old = pd.read_csv(sweep / "summary.csv", dtype=str, keep_default_na=False)
    old["max_settling_time"] = ""
    metrics = [c for c in old.columns if c in METRICS]
    old.loc[3, ["status", "reason", *metrics]] = ["failed", "FMU refused the step", *[""] * len(metrics)]
    old.to_csv(sweep / "summary.csv", index=False, lineterminator="\n")
    settle = load_sweep(sweep)["max_settling_time"]
    assert np.isposinf(settle[:3]).all() and np.isnan(settle[3])
    table = sweep_metrics(sweep, by=[])
    assert (table.loc[0, "never_settled"], table.loc[0, "failed"], table.loc[0, "max_settling_time_n"]) == (3, 1, 0)


@pytest.fixture(scope="module")
def analyzed_sweep(sweep_dir, tmp_path_factory) -> tuple[Path, int, str, str]:
    """``uavform analyze`` (in this process) on a copy of the test sweep: (the copy, exit code,
    stdout, stderr). Its plots are those of ``plot_sweep`` without a prediction (the sweep has
    no prediction.json), as PNG. Read only."""
    import contextlib

    from uavform.orchestrator.cli import main

    copy = Path(shutil.copytree(sweep_dir[0], tmp_path_factory.mktemp("analyzed") / "sweep"))
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["analyze", str(copy)])
    return copy, code, out.getvalue(), err.getvalue()


@pytest.mark.slow
def test_analyze_a_sweep_prints_the_table_and_writes_the_plots(cli, analyzed_sweep) -> None:
    copy, code, out, err = analyzed_sweep
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith(f"{copy}: 4/4 runs, 1 seed(s)") and "rms_m" in lines[1] and "conv" in lines[1]
    assert len(lines) == 2 + 4 + 1 and lines[-1].startswith("plots: ")
    names = ["heatmap_max_rms_position_error.png", "heatmap_verdict.png",
             *(f"{m}_vs_comms.default.{k}.png" for k in ("delay", "loss")
               for m in ("max_rms_position_error", "max_position_error_window"))]
    for name in names:
        assert (copy / name).read_bytes()[:8] == PNG_MAGIC, name
    code, out, err = cli("analyze", str(copy), "--csv", "--no-plots")
    assert code == 0, err
    table = pd.read_csv(io.StringIO(out))
    assert list(table.columns[:6]) == ["comms.default.delay", "comms.default.loss", "runs", "converged", "failed",
                                       "non_convergence_rate"]
    assert table["max_rms_position_error_median"].tolist() == pytest.approx(
        load_sweep(copy)["max_rms_position_error"].tolist())


#: The prediction of :func:`svg_sweep` (a sweep's ``prediction.json``), and a text of each kind it draws.
PREDICTION = {"margin_s": {"ideal plant": 0.03, "measured plant": 0.02}, "lag_per_s": -2.4}
MARGIN_TEXT, LAG_TEXT = "delay margin, ideal plant: 0.03 s", "predicted steady lag: 2.4 m per s of delay"


@pytest.fixture(scope="module")
def svg_sweep(sweep_dir, tmp_path_factory) -> tuple[Path, int, str, str]:
    """``uavform analyze --figure-format svg`` (in this process) on a copy of the test sweep with
    :data:`PREDICTION` as its ``prediction.json``: (the copy, exit code, stdout, stderr). The
    format test checks the SVG files; the prediction test where the prediction is drawn, from
    the texts an SVG keeps beside its glyphs (one drawing of the sweep's plots for both)."""
    import contextlib

    from uavform.orchestrator.analysis import PREDICTION_FILE
    from uavform.orchestrator.cli import main

    copy = Path(shutil.copytree(sweep_dir[0], tmp_path_factory.mktemp("svg") / "sweep"))
    (copy / PREDICTION_FILE).write_text(json.dumps(PREDICTION))
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["analyze", str(copy), "--figure-format", "svg"])
    return copy, code, out.getvalue(), err.getvalue()


@pytest.mark.slow
def test_the_prediction_is_drawn_against_a_delay(svg_sweep) -> None:
    copy, code, _, err = svg_sweep
    assert code == 0, err
    texts = {p.name.removesuffix(".svg"): p.read_text(encoding="utf-8") for p in copy.glob("*.svg")}
    assert len(texts) == 8
    # drawn on the plots against the delay and on the heatmaps (delay on x); not against the loss
    assert {name for name, text in texts.items() if MARGIN_TEXT in text} == {
        "heatmap_max_rms_position_error", "heatmap_verdict", "max_rms_position_error_vs_comms.default.delay",
        "max_position_error_window_vs_comms.default.delay", "max_command_std_window_vs_comms.default.delay"}
    assert {name for name, text in texts.items() if LAG_TEXT in text} == {"max_position_error_window_vs_comms.default.delay"}
    assert not any("delay margin" in text or "steady lag" in text for name, text in texts.items() if "loss" in name)


@pytest.mark.parametrize("value, needle", [
    ({"margin_s": -0.1}, "margin_s['predicted'] = -0.1"),
    ({"margin_s": {"ideal": float("nan")}}, "margin_s['ideal'] = nan"),
    ({"margin_s": 0.1, "lag_per_s": "fast"}, "lag_per_s = 'fast'"),
    ({"margin": 0.1}, "expected a Prediction or a dict with margin_s and lag_per_s"),
])
def test_a_bad_prediction_is_one_line(value, needle) -> None:
    with pytest.raises(ValueError) as caught:
        Prediction.of(value)
    assert needle in str(caught.value) and "\n" not in str(caught.value)


# ------------------------------------------------------------------------------ compare, index

def test_scenario_keys_and_differences() -> None:
    a = {"run": {"duration": 1.0}, "graph": {"edges": [{"sender": 1, "weight": 1.0}]}, "formation": {"groups": [1, 2]}}
    b = {"run": {"duration": 2.0}, "graph": {"edges": [{"sender": 1, "weight": 0.5}]}, "formation": {"groups": [1, 2]}}
    assert scenario_keys(a) == {"run.duration": 1.0, "graph.edges[0].sender": 1, "graph.edges[0].weight": 1.0,
                                "formation.groups": [1, 2]}
    assert scenario_differences([a, b]) == {"run.duration": [1.0, 2.0], "graph.edges[0].weight": [1.0, 0.5]}


@pytest.mark.slow
def test_compare_names_the_differing_keys_and_overlays_the_errors(cli, short_run, sweep_dir, tmp_path) -> None:
    flown = sorted(p for p in sweep_dir[1].iterdir() if p.is_dir())
    runs = [str(short_run.path), str(flown[3])]
    table = compare_runs(runs)
    assert {"run.duration", "run.tolerance", "run.verdict_window", "synthesis.gains", "comms.default.delay",
            "comms.default.loss"} <= set(table.attrs["differing"])
    assert "seed" not in table.attrs["differing"] and table.loc[runs[1], "comms.default.delay"] == 0.05
    plot = tmp_path / "errors.svg"  # --plot's suffix names the format (--figure-format: test_compare_labels_the_runs)
    code, out, err = cli("compare", *runs, "--plot", str(plot))
    assert code == 0, err
    assert "comms.default.delay" in out.splitlines()[0] and plot.read_bytes().startswith(MAGIC["svg"])
    assert out.splitlines()[-1] == f"plot: {plot}"
    assert any(line.startswith("max_rms_position_error ") for line in out.splitlines())
    code, out, err = cli("compare", *runs, "--csv", "--no-plots")
    assert code == 0, err
    csv = pd.read_csv(io.StringIO(out), index_col="run")
    assert csv.loc[runs[1], "run.duration"] == 1.0 and csv.loc[runs[0], "run.duration"] == 20.0
    # a sweep's runs (run.json and summary.csv only) compare too, without a plot
    kept = [str(sweep_dir[0] / "runs" / f"{i:05d}") for i in (0, 1)]
    code, out, err = cli("compare", *kept, "--plot", str(tmp_path / "none.png"))
    assert code == 0, err
    assert out.splitlines()[0] == "2 runs; scenario keys that differ: comms.default.loss"
    assert not (tmp_path / "none.png").exists()


@pytest.mark.slow
def test_runs_indexes_runs_and_sweeps(cli, run_copy, sweep_dir) -> None:
    root = run_copy.parent
    shutil.copytree(sweep_dir[0], root / "paper-sweep")
    (root / "notes").mkdir()
    (root / ".paper-seed0-2.partial").mkdir()
    index = run_index(root)
    assert sorted(index["name"]) == ["paper-seed0", "paper-sweep"]  # not notes, not the partial directory
    assert index["date"].tolist() == sorted(index["date"])  # oldest first
    run = index.set_index("name").loc["paper-seed0"]
    assert run["kind"] == "run" and run["scenario"] == "paper" and run["status"] == "completed"
    assert run["overrides"] == "run.duration=20.0, run.tolerance=1.0, run.verdict_window=5.0"
    sweep = index.set_index("name").loc["paper-sweep"]
    assert sweep["kind"] == "sweep" and sweep["status"] == "4/4 runs: 4 completed"
    assert sweep["overrides"] == "comms.default.delay (2 values); comms.default.loss (2 values); seeds (1)"
    assert sweep["verdict"] == "4 not settled"
    code, out, err = cli("runs", str(root))
    assert code == 0, err
    assert out.splitlines()[0].split()[:3] == ["name", "kind", "date"] and len(out.splitlines()) == 3
    code, out, err = cli("runs", str(root), "--csv")
    assert code == 0, err
    assert pd.read_csv(io.StringIO(out), keep_default_na=False)["overrides"].tolist() == index["overrides"].tolist()
    # an unreadable entry is listed as such, not fatal
    (root / "paper-seed0" / "run.json").write_text("{not json")
    assert run_index(root).set_index("name").loc["paper-seed0", "status"] == "unreadable"


# ------------------------------------------------------------------------------ figures for a paper



@pytest.mark.slow
def test_the_sweep_figures_are_labelled_in_words_with_units(sweep_dir) -> None:
    """The Figures plot_sweep writes: axes, colour bar and title in words with units, not column
    names; every heatmap cell annotated with the digits that tell the values apart."""
    import matplotlib.pyplot as plt
    from uavform.orchestrator.analysis.plots import cell_digits, heatmap_figure, metric_vs_key_figure

    sweep = load_sweep(sweep_dir[0])
    fig = heatmap_figure(sweep, "comms.default.delay", "comms.default.loss", "max_rms_position_error")
    ax, bar = fig.axes
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("communication delay [s]", "packet loss probability")
    assert bar.get_ylabel().replace("\n", " ") == "RMS position error, worst UAV [m], median over the seeds"
    assert ax.get_title().splitlines()[0] == "RMS position error, worst UAV" and "_" not in ax.get_title()
    values = sweep.set_index(["comms.default.delay", "comms.default.loss"])["max_rms_position_error"]
    digits = cell_digits(values.to_numpy())
    assert digits >= 3
    assert sorted(t.get_text() for t in ax.texts) == sorted(f"{v:.{digits}g}" for v in values)
    plt.close(fig)
    fig = metric_vs_key_figure(sweep, "comms.default.delay", "max_position_error_window",
                               group_by=["comms.default.loss"])
    top, bottom = fig.axes
    assert bottom.get_xlabel() == "communication delay [s]"
    assert top.get_ylabel().replace("\n", " ") == "max position error over the verdict window, worst UAV [m]"
    assert [t.get_text() for t in top.get_legend().get_texts()] == ["loss=0", "loss=0.3"]
    assert "against communication delay" in top.get_title() and "_" not in top.get_title()
    plt.close(fig)


@pytest.mark.slow
def test_analyze_writes_the_figures_in_the_format_asked(cli, capsys, svg_sweep, run_copy) -> None:
    """A sweep's plots as SVG (the label text inside), a run's figures as SVG beside its PNGs, the
    axes in words with units (an SVG keeps each label's text as a comment beside its glyphs).
    PDF: compare's plot here; plot_run's PDFs in tests/orchestrator/runs/test_figures.py."""
    copy, code, out, err = svg_sweep
    assert code == 0, err
    written = out.splitlines()[-1].removeprefix("plots: ").split(", ")
    assert len(written) == 8 and all(w.endswith(".svg") for w in written) and not list(copy.glob("*.png"))
    heatmap = (copy / "heatmap_max_rms_position_error.svg").read_text(encoding="utf-8")
    assert heatmap.startswith("<?xml") and "<svg" in heatmap
    assert "communication delay [s]" in heatmap and "packet loss probability" in heatmap
    pngs = {p.name: p.stat().st_mtime_ns for p in run_copy.glob("*.png")}
    code, out, err = cli("analyze", str(run_copy), "--figure-format", "svg")
    assert code == 0, err
    svgs = sorted(p.name for p in run_copy.glob("*.svg"))
    assert svgs == ["fig4_trajectories.svg", "fig5_errors.svg", "fig6_forces.svg", "fig7_torques.svg"]
    assert all((run_copy / name).read_bytes().startswith(MAGIC["svg"]) for name in svgs)
    errors = (run_copy / "fig5_errors.svg").read_text(encoding="utf-8")
    assert "<svg" in errors[:2000] and "time [s]" in errors and "$e_x$ [m]" in errors
    assert f"plots: {run_copy / svgs[0]}" in out
    assert {p.name: p.stat().st_mtime_ns for p in run_copy.glob("*.png")} == pngs  # no PNG written
    code, out, err = cli("analyze", str(run_copy), "--figure-format", "svg")  # all there: none drawn again
    assert code == 0 and "plots:" not in out, err
    with pytest.raises(SystemExit) as stop:  # argparse's choices: exit 2, one line
        cli("analyze", str(run_copy), "--figure-format", "jpg")
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "invalid choice: 'jpg'" in err and err.count("\n") == 1, err


@pytest.mark.slow
def test_compare_labels_the_runs(cli, sweep_dir, tmp_path, monkeypatch) -> None:
    """By default the values of the keys that differ name the runs, in the table, the CSV and the
    plot's legend; --labels names them; the plot takes --figure-format or --plot's suffix."""
    from uavform.orchestrator.analysis.plots import compare_errors_figure

    flown = sorted(str(p) for p in sweep_dir[1].iterdir() if p.is_dir())
    runs = [flown[0], flown[3]]  # delay 0, loss 0 and delay 0.05, loss 0.3
    table = compare_runs(runs)
    assert table["label"].tolist() == ["delay=0 s, loss=0", "delay=0.05 s, loss=0.3"]
    fig = compare_errors_figure(runs, list(table["label"]))
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == table["label"].tolist()
    assert fig.axes[1].get_xlabel() == "time [s]" and fig.axes[0].get_ylabel() == "position error, worst UAV [m]"
    import matplotlib.pyplot as plt

    plt.close(fig)
    code, out, err = cli("compare", *runs, "--no-plots")  # --plot's suffix: test_compare_names_the_differing_keys...
    assert code == 0, err
    header = out.splitlines()[1]
    assert "delay=0 s, loss=0" in header and "delay=0.05 s, loss=0.3" in header and runs[0] not in header
    code, out, err = cli("compare", *runs, "--labels", "ideal,$50 ms$", "--csv", "--no-plots")
    assert code == 0, err
    csv = pd.read_csv(io.StringIO(out))
    assert list(csv.columns[:2]) == ["run", "label"] and csv["label"].tolist() == ["ideal", "$50 ms$"]
    monkeypatch.chdir(tmp_path)  # the default plot is written into the current directory
    code, out, err = cli("compare", *runs, "--labels", "ideal,$50 ms$", "--figure-format", "svg")
    assert code == 0 and out.splitlines()[-1] == "plot: compare_errors.svg", err
    svg = (tmp_path / "compare_errors.svg").read_text(encoding="utf-8")
    assert svg.startswith("<?xml") and "ideal" in svg and "$50 ms$" in svg  # a $ is no mathtext
    for argv, needle in ((["--labels", "one"], "--labels: 1 label for 2 runs"),
                         (["--labels", "a,a"], "'a' names two runs"),
                         (["--plot", "e.jpg"], "--plot e.jpg: a figure file must end in .png, .pdf, .svg"),
                         (["--plot", "e.png", "--figure-format", "pdf"], "a .png file, but --figure-format pdf")):
        one_line_error(*cli("compare", *runs, *argv), needle)


# ------------------------------------------------------------------------------ bad input

def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 40])


@pytest.fixture
def bad_paths(tmp_path, run_copy, sweep_dir) -> dict[str, Path]:
    """A missing path, a file, a directory that is neither, a sweep and a run with a truncated
    summary.csv, a run with a FIFO for summary.csv, a run.json nested too deep."""
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "neither").mkdir()
    sweep = Path(shutil.copytree(sweep_dir[0], tmp_path / "truncated-sweep"))
    _truncate(sweep / "summary.csv")
    truncated_run = Path(shutil.copytree(run_copy, tmp_path / "truncated-run"))
    _truncate(truncated_run / "summary.csv")
    fifo_run = Path(shutil.copytree(run_copy, tmp_path / "fifo-run"))
    (fifo_run / "summary.csv").unlink()
    os.mkfifo(fifo_run / "summary.csv")
    deep = Path(shutil.copytree(run_copy, tmp_path / "deep-run"))
    (deep / "run.json").write_text("[" * 100_000 + "]" * 100_000)
    return {"missing": tmp_path / "missing", "file": tmp_path / "file.txt", "neither": tmp_path / "neither",
            "truncated-sweep": sweep, "truncated-run": truncated_run, "fifo-run": fifo_run, "deep-run": deep}


@pytest.mark.parametrize("case, needle", [
    ("missing", "no such directory"), ("file", "not a directory"), ("neither", "neither a run nor a sweep"),
    ("truncated-sweep", "summary.csv: does not end with a line end (truncated?)"),
    ("truncated-run", "summary.csv: does not end with a line end (truncated?)"),
    ("fifo-run", "summary.csv: not a regular file"), ("deep-run", "run.json: not valid JSON"),
])
@pytest.mark.slow
def test_analyze_a_bad_path_exits_2_with_one_line(cli, bad_paths, case, needle) -> None:
    path = bad_paths[case]
    code, out, err = cli("analyze", str(path))
    one_line_error(code, out, err, str(path), needle)


@pytest.mark.slow
def test_compare_and_runs_bad_paths_exit_2_with_one_line(cli, bad_paths, run_copy) -> None:
    for case in ("missing", "file", "neither", "truncated-run"):
        code, out, err = cli("compare", str(run_copy), str(bad_paths[case]))
        one_line_error(code, out, err, str(bad_paths[case]))
    one_line_error(*cli("compare", str(run_copy)), "at least two run directories")
    for case, needle in (("missing", "no such directory"), ("file", "not a directory")):
        one_line_error(*cli("runs", str(bad_paths[case])), str(bad_paths[case]), needle)


@pytest.mark.slow
def test_a_cut_row_and_a_foreign_header_are_refused(sweep_dir, tmp_path, monkeypatch) -> None:
    sweep = Path(shutil.copytree(sweep_dir[0], tmp_path / "sweep"))
    lines = (sweep / "summary.csv").read_text().splitlines(keepends=True)
    cut = io.StringIO()
    csv.writer(cut, lineterminator="\n").writerow(next(csv.reader([lines[-1]]))[:10])  # the last row cut to 10 fields
    (sweep / "summary.csv").write_text("".join(lines[:-1]) + cut.getvalue())
    with pytest.raises(ValueError, match=r"line 5 has 10 fields, the header \d+ \(truncated or corrupt\)"):
        load_sweep(sweep)
    (sweep / "summary.csv").write_text(lines[0].replace("seed", "sd") + "".join(lines[1:]))
    with pytest.raises(ValueError, match="column 4 is 'sd', expected 'seed'"):
        load_sweep(sweep)
    (sweep / "summary.csv").write_text("".join(lines))
    monkeypatch.setattr(analysis.reading, "MAX_TABLE_BYTES", 100)
    with pytest.raises(ValueError, match="more than the 100 read"):
        load_sweep(sweep)
