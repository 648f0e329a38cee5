"""``sweep_metrics``' statistics over the seeds (issue 22: mean, std, n, Student-t interval beside
the median and range; never-settled runs) on synthetic sweep tables, checked against an
independent computation: numpy by hand and scipy.stats' own t-interval and one-sample t-test.
The same on a real sweep: tests/orchestrator/test_analysis.py."""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from uavform.orchestrator.analysis import sweep_metrics
from uavform.orchestrator.analysis.sweeps import METRIC_STATS, STATS

KEY = "comms.default.delay"


def synthetic(points: dict[float, list[float]], settle: dict[float, list[float]] | None = None) -> pd.DataFrame:
    """A sweep table as ``load_sweep`` gives it: per grid point (a delay) one row per seed with
    the metric ``max_rms_position_error`` (NaN: a failed run) and ``max_settling_time``."""
    rows = []
    for delay, values in points.items():
        times = (settle or {}).get(delay, [1.0] * len(values))
        for value, time in zip(values, times, strict=True):
            rows.append({KEY: delay, "status": "failed" if math.isnan(value) else "completed", "converged": False,
                         "max_rms_position_error": value, "max_settling_time": time})
    frame = pd.DataFrame(rows)
    frame.attrs["swept"] = [KEY]
    return frame


def by_hand(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1) written out."""
    n = len(values)
    mean = sum(values) / n
    return mean, math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))


@pytest.mark.parametrize("ci", [0.5, 0.9, 0.95, 0.99])
def test_mean_std_n_and_t_interval_against_scipy(ci: float) -> None:
    rng = np.random.default_rng(22)
    points = {0.0: [1.0, 1.5], 0.05: list(rng.normal(3.0, 0.4, 3)), 0.1: list(rng.normal(5.0, 1.0, 7)),
              0.2: list(rng.lognormal(0.0, 1.0, 30))}
    table = sweep_metrics(synthetic(points), metrics=["max_rms_position_error"], ci=ci).set_index(KEY)
    for delay, values in points.items():
        row = table.loc[delay]
        mean, std = by_hand(values)
        n = len(values)
        assert row["max_rms_position_error_n"] == n
        assert row["max_rms_position_error_mean"] == pytest.approx(mean, rel=1e-12)
        assert row["max_rms_position_error_std"] == pytest.approx(std, rel=1e-12)
        low, high = stats.t.interval(ci, n - 1, loc=mean, scale=std / math.sqrt(n))
        assert (row["max_rms_position_error_ci_low"], row["max_rms_position_error_ci_high"]) == \
            pytest.approx((low, high), rel=1e-10)
        test = stats.ttest_1samp(values, 0.0).confidence_interval(ci)
        assert (row["max_rms_position_error_ci_low"], row["max_rms_position_error_ci_high"]) == \
            pytest.approx((test.low, test.high), rel=1e-10)
        assert row["max_rms_position_error_median"] == np.median(values)
    # two runs at 95 %: t = 12.706, the interval 1.25 +- 12.706 * 0.3536 / sqrt(2) = 1.25 +- 3.18
    if ci == 0.95:
        assert table.loc[0.0, "max_rms_position_error_ci_high"] == pytest.approx(1.25 + 12.7062 * 0.25, rel=1e-4)


def test_one_run_gives_no_interval_and_equal_runs_a_zero_width_one() -> None:
    table = sweep_metrics(synthetic({0.0: [2.5], 0.1: [0.1, 0.1, 0.1, 0.1]}),
                          metrics=["max_rms_position_error"]).set_index(KEY)
    one = table.loc[0.0]
    assert one["max_rms_position_error_n"] == 1 and one["max_rms_position_error_mean"] == 2.5
    assert np.isnan([one["max_rms_position_error_std"], one["max_rms_position_error_ci_low"],
                     one["max_rms_position_error_ci_high"]]).all()
    same = table.loc[0.1]
    assert same["max_rms_position_error_std"] == 0.0 and same["max_rms_position_error_mean"] == 0.1
    assert same["max_rms_position_error_ci_low"] == same["max_rms_position_error_ci_high"] == 0.1


def test_failed_and_never_settled_runs() -> None:
    """A failed run (NaN) has no value; a never-settled one (inf) counts in ``never_settled``, in
    the median, min and max, not in the mean; with no settled run the mean is inf."""
    sweep = synthetic({0.0: [1.0, math.nan, 2.0, 3.0], 0.1: [1.0, 1.0, 1.0]},
                      settle={0.0: [30.0, math.nan, 34.0, math.inf], 0.1: [math.inf] * 3})
    table = sweep_metrics(sweep, metrics=["max_rms_position_error", "max_settling_time"]).set_index(KEY)
    mixed, never = table.loc[0.0], table.loc[0.1]
    assert (mixed["runs"], mixed["failed"], mixed["never_settled"], never["never_settled"]) == (4, 1, 1, 3)
    assert mixed["max_rms_position_error_n"] == 3 and mixed["max_rms_position_error_mean"] == 2.0
    assert mixed["max_settling_time_n"] == 2 and mixed["max_settling_time_mean"] == 32.0
    assert mixed["max_settling_time_std"] == pytest.approx(by_hand([30.0, 34.0])[1])
    assert (mixed["max_settling_time_median"], mixed["max_settling_time_max"]) == (34.0, math.inf)
    assert never["max_settling_time_n"] == 0 and never["max_settling_time_mean"] == math.inf
    assert never["max_settling_time_median"] == math.inf and np.isnan(never["max_settling_time_std"])


def test_the_columns_of_earlier_versions_come_first_unchanged() -> None:
    sweep = synthetic({0.0: [1.0, 2.0], 0.1: [4.0, 8.0, 9.0]})
    metrics = ["max_rms_position_error", "max_settling_time"]
    table = sweep_metrics(sweep, metrics=metrics)
    before = [KEY, "runs", "converged", "failed", "non_convergence_rate",
              *(f"{m}_{s}" for m in metrics for s in ("median", "min", "max"))]
    assert list(table.columns) == [*before, "never_settled", *(f"{m}_{s}" for m in metrics
                                                               for s in ("mean", "std", "n", "ci_low", "ci_high"))]
    assert METRIC_STATS[:3] == ("median", "min", "max")
    assert table["max_rms_position_error_median"].tolist() == [1.5, 8.0]
    assert table["max_rms_position_error_min"].tolist() == [1.0, 4.0]
    assert table["max_rms_position_error_n"].dtype == np.int64 and table["never_settled"].dtype == np.int64
    assert table.attrs["stat"] == "median" and table.attrs["ci"] == 0.95
    mean = sweep_metrics(sweep, metrics=metrics, stat="mean", ci=0.9)
    assert (mean.attrs["stat"], mean.attrs["ci"]) == ("mean", 0.9)
    pd.testing.assert_frame_equal(mean.drop(columns=[c for c in mean if "ci_" in c]),
                                  table.drop(columns=[c for c in table if "ci_" in c]))  # stat: only the headline
    assert STATS == ("median", "mean")


@pytest.mark.parametrize("ci", [0, 1, 0.0, 1.0, -0.5, 1.5, 95, math.nan, math.inf, True, "0.95", None])
def test_a_bad_confidence_level_is_one_line(ci) -> None:
    with pytest.raises(ValueError) as caught:
        sweep_metrics(synthetic({0.0: [1.0, 2.0]}), metrics=["max_rms_position_error"], ci=ci)
    message = str(caught.value)
    assert "\n" not in message and message.startswith("ci must be a confidence level strictly between 0 and 1")
    assert message.endswith(f"got {ci!r}")


@pytest.mark.parametrize("stat", ["avg", "", "MEAN", None, 1])
def test_a_bad_stat_is_one_line(stat) -> None:
    with pytest.raises(ValueError, match=rf"^stat must be one of median, mean, got {re.escape(repr(stat))}$"):
        sweep_metrics(synthetic({0.0: [1.0]}), metrics=["max_rms_position_error"], stat=stat)


@pytest.mark.parametrize("argv, needle", [
    (["--ci", "1.5"], "argument --ci: must be a confidence level strictly between 0 and 1 (e.g. 0.95), got '1.5'"),
    (["--ci", "nan"], "argument --ci: "),
    (["--ci", "ninety"], "got 'ninety'"),
    (["--stat", "avg"], "argument --stat: must be one of median, mean, got 'avg'"),
    (["--csv", "--format", "md"], "argument --format: not allowed with argument --csv"),
    (["--format", "html"], "argument --format: invalid choice: 'html'"),
])
def test_bad_statistics_and_format_options_exit_2_with_one_line(tmp_path, capsys, argv, needle) -> None:
    from uavform.orchestrator.cli import main

    with pytest.raises(SystemExit) as stop:  # argparse's usage errors end the process with their code
        main(["analyze", str(tmp_path), *argv])
    out, err = capsys.readouterr()
    assert stop.value.code == 2 and out == "", (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavform: error: ") and needle in lines[0], err
