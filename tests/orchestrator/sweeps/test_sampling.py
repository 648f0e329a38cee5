"""Sampled axes of a sweep (orchestrator/sweeps/sampling.py): Latin hypercube and Sobol designs
through the distributions' quantiles, seeded; bad input one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import norm

from uavform.orchestrator.sweeps.sampling import parse_sample, sampled_axis
from uavform.orchestrator.sweeps.spec import SweepSpecError, sweep_spec


def _column(axis, j: int) -> np.ndarray:
    return np.array([row[j] for row in axis.rows], dtype=float)


def _strata(u: np.ndarray) -> list[int]:
    """Which of len(u) equal-probability strata each unit value falls in."""
    return sorted(np.floor(u * len(u)).astype(int).tolist())


@pytest.mark.parametrize("sampler, k", [("lhs", 7), ("lhs", 50), ("sobol", 16)])
def test_every_key_fills_its_strata(sampler: str, k: int) -> None:
    """A Latin hypercube puts one sample in each of the K equal-probability strata of every key,
    a Sobol sequence of 2^m points too; through the quantile function, for any distribution."""
    pairs = [parse_sample("plant.mass=uniform(2.0, 3.0)"), parse_sample("plant.drag=normal(0.25, 0.05)")]
    axis = sampled_axis(pairs, k, sampler, seed=3)
    assert axis.keys == ("plant.mass", "plant.drag") and len(axis.rows) == k
    mass, drag = _column(axis, 0), _column(axis, 1)
    assert _strata((mass - 2.0) / 1.0) == list(range(k))
    assert _strata(norm.cdf(drag, 0.25, 0.05)) == list(range(k))
    assert all(isinstance(v, float) for row in axis.rows for v in row)
    assert axis.sampled == {"sampler": sampler, "samples": k, "seed": 3,
                            "distributions": {"plant.mass": "uniform(2.0, 3.0)", "plant.drag": "normal(0.25, 0.05)"}}


def test_the_same_seed_gives_the_same_samples_and_another_seed_others() -> None:
    pairs = [parse_sample("comms.default.delay=uniform(0, 0.2)")]
    assert sampled_axis(pairs, 10, "lhs", 0).rows == sampled_axis(pairs, 10, "lhs", 0).rows
    assert sampled_axis(pairs, 10, "lhs", 0).rows != sampled_axis(pairs, 10, "lhs", 1).rows
    assert sampled_axis(pairs, 8, "lhs", 0).rows != sampled_axis(pairs, 8, "sobol", 0).rows


def test_a_choice_takes_its_values_equally_often() -> None:
    key, dist = parse_sample('comms.stale_policy=choice("hold", "drop", hold)')
    assert key == "comms.stale_policy" and dist.parameters == ("hold", "drop", "hold")
    axis = sampled_axis([parse_sample("controller.compensation=choice(none, predict)")], 6, "lhs", 0)
    values = [row[0] for row in axis.rows]
    assert sorted(values) == ["none"] * 3 + ["predict"] * 3


def test_the_sampled_axis_multiplies_with_the_grids_and_seeds() -> None:
    spec = sweep_spec(["comms.default.delay=0,0.1"], samples=["plant.mass=uniform(2.4, 2.6)"], n_samples=3,
                      seeds=2)
    assert spec.keys == ["comms.default.delay", "plant.mass"]
    points = spec.points
    assert len(points) == 2 * 3 * 2
    masses = sorted({p.overrides["plant.mass"] for p in points})
    assert len(masses) == 3 and all(2.4 <= m < 2.6 for m in masses)
    assert json.loads(json.dumps(spec.axes[1].as_dict()))["sampled"]["distributions"] == {
        "plant.mass": "uniform(2.4, 2.6)"}


@pytest.mark.parametrize("kwargs, message", [
    ({"samples": ["plant.mass=uniform(3, 2)"], "n_samples": 4}, "uniform(a, b) needs a < b"),
    ({"samples": ["plant.mass=normal(2.5, 0)"], "n_samples": 4}, "needs a standard deviation s > 0"),
    ({"samples": ["plant.mass=beta(1, 2)"], "n_samples": 4}, "expected uniform(a, b), normal(m, s) or choice"),
    ({"samples": ["plant.mass=uniform(2)"], "n_samples": 4}, "uniform takes two finite numbers"),
    ({"samples": ["plant.mass=uniform(2, inf)"], "n_samples": 4}, "uniform takes two finite numbers"),
    ({"samples": ["plant.mass=choice()"], "n_samples": 4}, "empty value list"),
    ({"samples": ["plant.mass=choice(1, true)"], "n_samples": 4}, "values of mixed types"),
    ({"samples": ["plant.mass"], "n_samples": 4}, "expects KEY=DIST"),
    ({"samples": ["seed=uniform(0, 9)"], "n_samples": 4}, "not sampled"),
    ({"samples": ["plant.mass=uniform(2, 3)"]}, "--sample KEY=DIST and --samples K go together"),
    ({"n_samples": 4, "grids": ["run.duration=1"]}, "--samples K needs at least one --sample"),
    ({"samples": ["plant.mass=uniform(2, 3)"], "n_samples": 0}, "--samples: must be an integer in [1, 100000]"),
    ({"samples": ["plant.mass=uniform(2, 3)"], "n_samples": 10, "sampler": "sobol"}, "e.g. 8 or 16"),
    ({"samples": ["plant.mass=uniform(2, 3)"], "n_samples": 4, "sampler": "random"}, "--sampler: must be one of"),
    ({"samples": ["plant.mass=uniform(2, 3)"], "n_samples": 4, "sample_seed": -1}, "--sample-seed: must be"),
    ({"samples": ["plant.mass=uniform(2, 3)", "plant.mass=normal(2.5, 0.1)"], "n_samples": 4}, "sampled twice"),
    ({"samples": ["plant.mass=uniform(2, 3)"], "n_samples": 4, "grids": ["plant.mass=2.5,2.6"]}, "swept twice"),
])
def test_bad_samples_are_one_line_errors(kwargs: dict, message: str) -> None:
    grids = kwargs.pop("grids", ())
    with pytest.raises(SweepSpecError, match=None) as raised:
        sweep_spec(grids, **kwargs)
    assert message in str(raised.value) and "\n" not in str(raised.value), str(raised.value)


def test_a_bad_sample_on_the_command_line_exits_2_and_writes_nothing(cli, tmp_path) -> None:
    code, out, err = cli("sweep", "--sample", "plant.mass=uniform(3, 2)", "--samples", "4", "--out", str(tmp_path))
    assert code == 2 and err.count("\n") == 1 and "uniform(a, b) needs a < b" in err, err
    assert not list(tmp_path.iterdir())


@pytest.mark.slow  # a real sweep: 2 sampled points of 0.5 s flights, one worker
def test_a_sampled_sweep_flies_and_its_values_are_columns(cli, tmp_path) -> None:
    code, out, err = cli("sweep", "--sample", "plant.tilt_ref_bandwidth=uniform(60, 140)", "--samples", "2",
                         "--set", "run.duration=0.5", "--set", 'synthesis.gains="paper"', "--workers", "1",
                         "--quiet", "--no-plots", "--out", str(tmp_path))
    assert code == 0, err
    import pandas as pd

    summary = pd.read_csv(tmp_path / "paper-sweep" / "summary.csv")
    meta = json.loads((tmp_path / "paper-sweep" / "sweep.json").read_text())
    values = [v for (v,) in meta["axes"][0]["values"]]
    assert summary["plant.tilt_ref_bandwidth"].tolist() == pytest.approx(values)
    assert sorted(np.floor((np.array(values) - 60) / 40).astype(int).tolist()) == [0, 1]
    assert meta["axes"][0]["sampled"]["sampler"] == "lhs" and (summary["status"] == "completed").all()
