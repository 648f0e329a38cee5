"""Sweep planning (orchestrator/sweeps/spec.py and plan.py): grids, zipped axes, seeds, sweep
files, and bad input (no run is flown)."""

from __future__ import annotations

import sys

import pytest

from uavform.orchestrator.sweeps.spec import SweepSpecError, parse_assignment, sweep_spec


def test_grid_values_are_toml_literals_split_at_top_level_commas() -> None:
    assert parse_assignment("comms.default.delay=0,0.05,1e-1") == ("comms.default.delay", [0, 0.05, 0.1])
    assert parse_assignment("leaders[0].velocity=[1.0, 0.2],[2.0, 0.4]") == (
        "leaders[0].velocity", [[1.0, 0.2], [2.0, 0.4]])
    assert parse_assignment("comms.stale_policy=hold,\"drop\"") == ("comms.stale_policy", ["hold", "drop"])


def test_points_are_the_product_with_seeds_innermost_and_zips_together() -> None:
    spec = sweep_spec(["comms.default.loss=0,0.1"], ["comms.default.delay=0,0.05,0.1",
                                                     "comms.default.jitter=0,0.01,0.02"], seeds=2)
    assert spec.keys == ["comms.default.loss", "comms.default.delay", "comms.default.jitter"]
    points = spec.points
    assert len(points) == 2 * 3 * 2 and [p.run for p in points] == list(range(12))
    assert [(p.overrides["comms.default.loss"], p.overrides["comms.default.delay"], p.seed) for p in points[:4]] == [
        (0, 0, 0), (0, 0, 1), (0, 0.05, 0), (0, 0.05, 1)]
    assert all(p.overrides["comms.default.jitter"] == p.overrides["comms.default.delay"] / 5 for p in points)
    assert points[3].override_texts() == {"comms.default.loss": "0", "comms.default.delay": "0.05",
                                          "comms.default.jitter": "0.01", "seed": "1"}


def test_seed_list_and_default_seed() -> None:
    assert sweep_spec(["run.tolerance=1"], seed_list="3,7").seeds == (3, 7)
    assert sweep_spec(["run.tolerance=1"], default_seed=5).seeds == (5,)


def test_sweep_file_grid_zip_and_seeds(tmp_path) -> None:
    path = tmp_path / "sweep.toml"
    path.write_text('[sweep]\nseeds = [1, 2]\n[sweep.grid]\n"comms.default.loss" = [0.0, 0.2]\n'
                    'comms.stale_policy = ["hold", "drop"]\n'
                    '[[sweep.zip]]\n"comms.default.delay" = [0.0, 0.1]\n"comms.default.jitter" = [0.0, 0.02]\n')
    spec = sweep_spec(file=path)
    assert [a.keys for a in spec.axes] == [("comms.default.loss",), ("comms.stale_policy",),
                                           ("comms.default.delay", "comms.default.jitter")]
    assert spec.seeds == (1, 2) and len(spec.points) == 2 * 2 * 2 * 2
    assert sweep_spec(file=path, seeds=1).seeds == (0,)  # the command line's seeds win


@pytest.mark.parametrize("grids, zips, kwargs, fragment", [
    (["comms.default.delay="], [], {}, "comms.default.delay: empty value list"),
    (["comms.default.delay=0,,0.1"], [], {}, "empty value in '0,,0.1'"),
    (["comms.default.delay=0,true"], [], {}, "values of mixed types (boolean, number)"),
    (["comms.default.delay"], [], {}, "--grid expects KEY=V1,V2,..., got 'comms.default.delay'"),
    (["seed=1,2"], [], {}, "the seeds are given by --seeds K or --seed-list"),
    (["comms.default.delay=0,0.1", "comms.default.delay=0.2"], [], {}, "comms.default.delay: swept twice"),
    (["comms.default.delay=0"], ["comms.default.delay=0,0.1", "comms.default.jitter=0,0.1"], {}, "swept twice"),
    ([], ["comms.default.delay=0,0.1", "comms.default.jitter=0"], {},
     "zipped keys need as many values each, got comms.default.delay has 2, comms.default.jitter has 1"),
    ([], [], {}, "nothing to sweep"),
    (["run.tolerance=1"], [], {"seeds": 0}, "--seeds: must be an integer in [1, 100000], got 0"),
    (["run.tolerance=1"], [], {"seed_list": "1,x"}, "--seed-list: each seed must be an integer"),
    (["run.tolerance=1"], [], {"seed_list": "1,1"}, "a seed is given twice"),
])
def test_bad_specs_are_one_line_errors(grids, zips, kwargs, fragment) -> None:
    with pytest.raises(SweepSpecError) as err:
        sweep_spec(grids, zips, **kwargs)
    assert fragment in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("argv, fragment", [
    (["--grid", "comms.default.dealy=0,0.1"], "unknown key comms.default.dealy"),
    (["--grid", "comms.default.loss=0,1.5"], "comms.default.loss (set by override): must be in [0, 1], got 1.5"),
    (["--grid", "comms.stale_policy=hold,hurry"], "comms.stale_policy"),
    (["--grid", "comms.default.delay=0,x"], "comms.default.delay: values of mixed types"),
    (["--grid", "run.log_rate=3"], "run.log_rate"),
    (["--grid", "run.tolerance=1", "--name", "../x"], "--name: must be"),
    (["--set", "comms.default.delay=0.1", "--grid", "comms.default.delay=0,0.2"], "--set comms.default.delay: the key is also swept"),
    (["--set", "run.duration", "--grid", "comms.default.loss=0"], "--set expects KEY=VALUE"),
    (["--set", "run.duraton=1", "--grid", "comms.default.loss=0"], "unknown key run.duraton"),
])
def test_bad_grids_fail_before_any_run(cli, tmp_path, argv, fragment) -> None:
    code, out, err = cli("sweep", *argv, "--out", str(tmp_path / "sw"))
    assert code == 2, err
    assert fragment in err and err.count("\n") == 1, err
    assert not (tmp_path / "sw").exists()


def test_did_you_mean_for_an_unknown_grid_key(cli, tmp_path) -> None:
    code, _, err = cli("sweep", "--grid", "comms.default.dealy=0,0.1", "--out", str(tmp_path))
    assert code == 2 and "did you mean 'delay'?" in err


@pytest.mark.slow
def test_unreachable_dask_address(cli, tmp_path, monkeypatch) -> None:
    """A real connection attempt, refused until the timeout, shortened from the 3 s a user waits
    (idle seconds here, the same code path)."""
    from uavform.orchestrator.sweeps import plan

    monkeypatch.setattr(plan, "DASK_CONNECT_TIMEOUT", 0.5)
    code, _, err = cli("sweep", "--grid", "run.tolerance=1", "--dask", "tcp://127.0.0.1:9", "--out", str(tmp_path))
    assert code == 2 and "--dask tcp://127.0.0.1:9: cannot reach the Dask scheduler within 0.5 s" in err, err
    assert err.count("\n") == 1 and not list(tmp_path.iterdir())


def test_workers_with_a_dask_address(cli, tmp_path) -> None:
    code, _, err = cli("sweep", "--grid", "run.tolerance=1", "--dask", "tcp://127.0.0.1:9", "--workers", "2",
                       "--out", str(tmp_path))
    assert code == 2 and "has its own workers" in err and err.count("\n") == 1, err


def test_dask_without_the_extra(cli, tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if dask.distributed were not installed
    code, _, err = cli("sweep", "--grid", "run.tolerance=1", "--dask", "local", "--out", str(tmp_path))
    assert code == 2 and "install uavform[cluster]" in err and err.count("\n") == 1, err


def test_set_applies_to_every_point(tmp_path) -> None:
    """--set fixes a key for the whole sweep: the base scenario and every run's overrides."""
    from uavform.orchestrator.sweeps.plan import plan_sweep
    from uavform.orchestrator.sweeps.spec import sweep_spec

    spec = sweep_spec(["comms.default.loss=0,0.1"], [], seeds=2, default_seed=0)
    plan = plan_sweep(None, spec, out=tmp_path / "sw", fixed={"run.duration": "7", "plant.tilt_ref_bandwidth": "50"})
    assert plan.base.run.duration == 7.0 and plan.base.plant["tilt_ref_bandwidth"] == 50.0
    assert [plan.overrides_of(p) for p in plan.points][-1] == {"run.log_rate": "10.0", "run.duration": "7",
                                                               "plant.tilt_ref_bandwidth": "50",
                                                               "comms.default.loss": "0.1", "seed": "1"}
    assert plan.description()["set"] == {"run.duration": "7", "plant.tilt_ref_bandwidth": "50"}
    assert plan.description()["defaults"] == {"run.log_rate": "10.0"} and plan.base.run.log_every == 10


@pytest.mark.parametrize("argv, fixed, keep_runs, expected", [
    (["run.tolerance=1,2"], {}, False, {"run.log_rate": "10.0"}),
    (["run.tolerance=1,2"], {"run.step": "0.03"}, False, {"run.log_rate": "8.333333333333334"}),  # every 4th step
    (["run.tolerance=1,2"], {"run.step": "0.2", "run.duration": "10"}, False, {"run.log_rate": "5.0"}),
    (["run.tolerance=1,2"], {"run.log_rate": "25"}, False, {}),  # the user's rate
    (["run.log_rate=5,10"], {}, False, {}),  # swept
    (["run.step=0.01,0.02"], {}, False, {}),  # no rate suits every step
    (["run.tolerance=1,2"], {}, True, {}),  # --keep-runs: whole runs, every step
])
def test_a_sweep_keeps_a_decimated_trajectory_unless_told_otherwise(tmp_path, argv, fixed, keep_runs,
                                                                    expected) -> None:
    from uavform.orchestrator.sweeps.plan import plan_sweep
    from uavform.orchestrator.sweeps.spec import sweep_spec

    plan = plan_sweep(None, sweep_spec(argv, [], default_seed=0), out=tmp_path / "sw", fixed=fixed,
                      keep_runs=keep_runs)
    assert dict(plan.defaults) == expected
    if expected:  # the rate the runs fly: at most 10 Hz, a whole number of steps
        run = plan.base.run
        assert run.log_rate <= 10.0 and run.log_every * run.step * run.log_rate == pytest.approx(1)
        assert all(plan.overrides_of(p)["run.log_rate"] == expected["run.log_rate"] for p in plan.points)


def test_a_delay_key_is_one_whose_last_part_is_delay() -> None:
    from uavform.orchestrator.sweeps.spec import is_delay_key

    assert all(map(is_delay_key, ("comms.default.delay", "comms.links[0].delay", "comms.senders[1].delay")))
    assert not any(map(is_delay_key, ("comms.default.duplicate_delay", "comms.default.reorder_delay",
                                      "comms.default.jitter", "delayed", "run.duration")))
