"""The sweep figures map the verdicts (orchestrator/analysis/plots.py): the heatmap colours each
grid point by its runs' most frequent verdict (the worse on a tie) and says it, the line plots
stack the fraction of each verdict; ``sweep_metrics``' ``verdict`` and ``verdicts`` columns.
On a synthetic sweep table whose verdicts are set by hand."""

from __future__ import annotations

import matplotlib
import numpy as np
import pandas as pd
import pytest

matplotlib.use("Agg")

from uavform.orchestrator.analysis import sweep_metrics  # noqa: E402
from uavform.orchestrator.analysis.plots import (  # noqa: E402
    VERDICT_COLOURS,
    heatmap_figure,
    metric_vs_key_figure,
)
from uavform.orchestrator.sweeps.rows import VERDICTS  # noqa: E402

DELAY, LOSS = "comms.default.delay", "comms.default.loss"
#: (delay, loss) -> the verdicts of its three seeds
VERDICTS_BY_POINT = {
    (0.0, 0.0): ["converged"] * 3,
    (0.1, 0.0): ["steady offset"] * 3,
    (0.0, 0.3): ["converged", "oscillating", "oscillating"],
    (0.1, 0.3): ["steady offset", "oscillating", "failed"],  # a three-way tie: the worst, failed
}


def table() -> pd.DataFrame:
    rows = []
    for (delay, loss), verdicts in VERDICTS_BY_POINT.items():
        for seed, verdict in enumerate(verdicts):
            rows.append({DELAY: delay, LOSS: loss, "seed": seed, "status": "failed" if verdict == "failed" else
                         "completed", "converged": verdict == "converged", "verdict": verdict,
                         "max_rms_position_error": 0.1 + delay, "max_position_error_window": 0.2,
                         "max_command_std_window": 0.5 if verdict == "oscillating" else 0.01,
                         "max_steady_offset_window": 0.244 if verdict == "steady offset" else 0.01,
                         "limit_cycle_hz": 1.8 if verdict == "oscillating" else np.nan})
    frame = pd.DataFrame(rows)
    frame.attrs.update(swept=[DELAY, LOSS], seeds=[0, 1, 2])
    return frame


def test_sweep_metrics_names_the_verdicts_of_each_point() -> None:
    agg = sweep_metrics(table(), metrics=["max_rms_position_error"]).set_index([DELAY, LOSS])
    assert agg.loc[(0.1, 0.0), "verdict"] == "steady offset" and agg.loc[(0.1, 0.0), "verdicts"] == "3 steady offset"
    assert agg.loc[(0.0, 0.3), "verdict"] == "oscillating"
    assert agg.loc[(0.0, 0.3), "verdicts"] == "2 oscillating, 1 converged"
    assert agg.loc[(0.1, 0.3), "verdict"] == "failed"  # tie: the later of VERDICTS


def test_the_heatmap_colours_and_names_each_point_s_verdict() -> None:
    fig = heatmap_figure(table(), DELAY, LOSS, "verdict")
    ax, bar = fig.axes[0], fig.axes[1]
    assert [t.get_text() for t in bar.get_yticklabels()] == list(VERDICTS)
    texts = {t.get_text() for t in ax.texts}
    assert {"converged", "steady offset\n0.244 m", "oscillating 2/3\n1.8 Hz", "failed 1/3"} <= texts
    mesh = ax.collections[0]
    colours = mesh.cmap(mesh.norm(mesh.get_array()))
    expected = {(0, 0): "converged", (0, 1): "steady offset", (1, 0): "oscillating", (1, 1): "failed"}  # (loss, delay)
    for (j, i), verdict in expected.items():
        assert matplotlib.colors.to_hex(colours.reshape(2, 2, 4)[j, i]) == VERDICT_COLOURS[verdict]


def test_the_line_plots_stack_the_verdicts() -> None:
    fig = metric_vs_key_figure(table(), DELAY, "max_rms_position_error")
    bottom = fig.axes[1]
    heights = {}
    for container in bottom.containers:
        heights[container.get_label()] = [bar.get_height() for bar in container]
    # over the loss values and the seeds: delay 0 has 4 converged and 2 oscillating of 6 runs
    assert heights["converged"] == pytest.approx([4 / 6, 0.0]) and heights["oscillating"] == pytest.approx([2 / 6, 1 / 6])
    assert heights["steady offset"] == pytest.approx([0.0, 4 / 6]) and heights["failed"] == pytest.approx([0.0, 1 / 6])
    assert "verdicts" in bottom.get_ylabel()
