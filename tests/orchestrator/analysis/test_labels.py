"""Words and units of the figures (orchestrator/analysis/labels.py) from the homes of the names:
the sweep metrics (orchestrator/sweeps/rows.py) and the scenario schema; and the runs' labels
of ``uavform compare``. No flight."""

from __future__ import annotations

import numpy as np
import pytest
from uavform.orchestrator.analysis.labels import (
    MAX_LABEL_CHARS,
    axis_label,
    checked_labels,
    quantity,
    run_labels,
    short_keys,
    unit_text,
    value_text,
)
from uavform.orchestrator.analysis.plots import cell_digits
from uavform.orchestrator.scenario.schema import SCHEMA, key_spec
from uavform.orchestrator.sweeps.rows import METRIC_LABELS, METRICS


@pytest.mark.parametrize("name, label", [
    ("comms.default.delay", "communication delay [s]"),
    ("comms.default.loss", "packet loss probability"),
    ("comms.senders[0].delay", "communication delay (comms.senders[0]) [s]"),
    ("comms.links[2].jitter", "delay jitter (std. dev.) (comms.links[2]) [s]"),
    ("plant.mass", "total mass [kg]"),
    ("plant.uav.3.tilt_ref_bandwidth", "natural frequency of the tilt-reference filter (plant.uav.3) [rad/s]"),
    ("run.oscillation_tolerance", "oscillation tolerance [m/s\u00b2]"),
    ("wind.steady", "steady wind [m/s]"),
    ("synthesis.gain_scale", "gain scale"),
    ("comms.links", "comms.links"),  # a key without a label: itself
    ("no.such.key", "no.such.key"),  # unknown: itself
    ("max_rms_position_error", "RMS position error, worst UAV [m]"),
    ("max_command_std_window", "command std. dev. over the verdict window (oscillation), worst UAV [m/s\u00b2]"),
    ("max_settling_time", "settling time, slowest UAV [s]"),
    ("non_convergence_rate", "fraction of runs not converged"),
])
def test_axis_labels_are_words_with_units(name: str, label: str) -> None:
    assert axis_label(name) == label


def test_every_metric_has_words_and_a_unit_and_the_swept_keys_have_labels() -> None:
    assert set(METRICS) <= set(METRIC_LABELS)
    assert all(words and words != name for name, (words, _) in METRIC_LABELS.items())
    for key in ("comms.default.delay", "comms.default.jitter", "comms.default.loss", "synthesis.gain_scale",
                "run.duration", "comms.rate", "graph.edges[0].weight", "comms.senders[1].loss"):
        assert quantity(key)[0] != key, key
    # the per-sender copies of the impairment keys keep their labels and units
    assert {s.label for s in SCHEMA if s.path.startswith("comms.senders[].")} >= {"communication delay"}


def test_key_spec_finds_indexed_and_per_uav_keys() -> None:
    assert key_spec("comms.senders[3].delay").path == "comms.senders[].delay"
    assert key_spec("plant.uav.2.mass").path == "plant.uav.<N>.mass"
    assert key_spec("leaders[1].velocity[0]").path == "leaders[].velocity"
    assert key_spec("run.duration.x") is None and key_spec("comms.nope") is None and key_spec("") is None


def test_units_as_drawn() -> None:
    assert [unit_text(u) for u in ("m/s^2", "m/s2, ENU world frame", "kg.m2", "1/s3", "Hz", "probability", "1", "")] \
        == ["m/s\u00b2", "m/s\u00b2", "kg.m\u00b2", "1/s\u00b3", "Hz", "", "", ""]


def test_run_labels_default_to_the_keys_that_differ() -> None:
    differing = {"comms.default.delay": [0.1, 0.2], "comms.default.loss": [0.3, 0.0]}
    assert run_labels(differing, 2, ["a", "b"]) == ["delay=0.1 s, loss=0.3", "delay=0.2 s, loss=0"]
    # two keys ending alike are named in full; more than three keys: the first three, then ...
    assert short_keys(["comms.default.delay", "comms.senders[0].delay", "run.duration"]) == {
        "comms.default.delay": "comms.default.delay", "comms.senders[0].delay": "comms.senders[0].delay",
        "run.duration": "duration"}
    four = {"run.duration": [1.0, 2.0], "synthesis.gains": ["paper", "synthesize"], "seed": [0, 1],
            "comms.default.loss": [0.0, 0.1]}
    assert run_labels(four, 2, ["a", "b"]) == ["duration=1 s, gains=paper, seed=0, ...",
                                               "duration=2 s, gains=synthesize, seed=1, ..."]
    # nothing differs, or the labels would not tell the runs apart: the fallback
    assert run_labels({}, 2, ["a", "b"]) == ["a", "b"]
    same = {"run.duration": [1.0, 1.0, 2.0], "synthesis.gains": ["paper"] * 3, "seed": [0] * 3, "x.y": [1, 2, 3]}
    assert run_labels(same, 3, ["a", "b", "c"]) == ["a", "b", "c"]
    assert value_text("comms.default.delay", np.float64(0.05)) == "0.05 s"
    assert value_text("graph.edges[0].weight", [1.0, 2.0]) == "[1.0, 2.0]"
    assert value_text("comms.signing", True) == "true" and value_text("x", None) == "absent"
    assert value_text("x", "a" * 40) == "a" * 13 + "..."


@pytest.mark.parametrize("labels, needle", [
    (["a"], "1 label for 2 runs; give one per run"),
    (["a", "b", "c"], "3 labels for 2 runs"),
    (["a", " "], "'': a label must be 1 to 80 printable characters"),
    (["a", "x" * (MAX_LABEL_CHARS + 1)], "a label must be 1 to 80"),
    (["a", "b\x1b[2J"], "printable"),
    (["a", "a"], "'a' names two runs"),
])
def test_bad_labels_are_one_line(labels: list[str], needle: str) -> None:
    with pytest.raises(ValueError) as caught:
        checked_labels(labels, 2)
    assert needle in str(caught.value) and "\n" not in str(caught.value)


def test_checked_labels_strip() -> None:
    assert checked_labels([" ideal", "100 ms "], 2) == ["ideal", "100 ms"]


def test_heatmap_cells_get_the_digits_that_tell_values_apart() -> None:
    assert cell_digits(np.array([0.0099, 0.131, 0.253])) == 3
    assert cell_digits(np.array([[1.0291, 1.0349], [np.nan, np.inf]])) == 4  # 1.03 twice at 3 digits
    assert cell_digits(np.array([0.2530001, 0.2530002])) == 6  # at most 6
    assert cell_digits(np.array([np.nan])) == 3


def test_a_categorical_map_draws_through_draw_heatmap() -> None:
    """The heatmap is drawn by a function of a grid of any column: categories as their codes,
    a colour per category, the colour bar and the cells naming them."""
    import matplotlib.pyplot as plt
    import pandas as pd
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from uavform.orchestrator.analysis.plots import draw_heatmap, heatmap_grid

    names = ["converged", "steady offset", "oscillating"]
    table = pd.DataFrame({"comms.default.delay": [0.0, 0.0, 0.1, 0.1], "comms.default.loss": [0.0, 0.3, 0.0, 0.3],
                          "category": ["converged", "converged", "steady offset", "oscillating"]})
    table["code"] = table["category"].map(names.index)
    xs, ys, grid = heatmap_grid(table, "comms.default.delay", "comms.default.loss", "code")
    assert (xs, ys) == ([0.0, 0.1], [0.0, 0.3]) and grid.tolist() == [[0, 1], [0, 2]]
    fig = draw_heatmap(grid, xs, ys, "comms.default.delay", "comms.default.loss",
                       norm=BoundaryNorm([-0.5, 0.5, 1.5, 2.5], 3), cmap=ListedColormap(["green", "gold", "red"]),
                       colorbar_label="verdict", title="verdict", cell_text=lambda v: names[int(v)],
                       colorbar_ticks=dict(enumerate(names)))
    ax, bar = fig.axes
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("communication delay [s]", "packet loss probability")
    assert [t.get_text() for t in bar.get_yticklabels()] == names
    assert sorted(t.get_text() for t in ax.texts) == sorted(table["category"])
    plt.close(fig)
