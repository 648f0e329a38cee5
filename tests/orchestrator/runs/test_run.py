"""orchestrator/runs/run.py: the options of run_scenario a sweep uses: precomputed gains, no
figures, which files to keep (``uavform run`` end to end: tests/orchestrator/test_run.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uavform.orchestrator.runs.files import RUN_FILES
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.cosim.gains import design_gains, synthesis_key
from uavform.orchestrator.scenario import load_scenario

SHORT = {"run.duration": "1", "run.verdict_window": "1", "run.tolerance": "5"}


def test_no_figures_from_the_command_line(tmp_path, cli) -> None:
    code, out, err = cli("run", "--set", "run.duration=1", "--set", 'synthesis.gains="paper"', "--quiet",
                         "--no-figures", "--out", str(tmp_path))
    assert "completed" in out, err
    (run,) = tmp_path.iterdir()
    assert not list(run.glob("*.png"))
    assert json.loads((run / "run.json").read_text())["files_omitted"] == ["figures"]


def test_designed_gains_are_scaled_and_files_left_out(tmp_path) -> None:
    scenario = load_scenario(None, {**SHORT, "synthesis.gain_scale": "0.5", 'synthesis.gains': '"paper"'})
    Kr, Kc, info = design_gains(scenario)
    designed = (2 * Kr, 2 * Kc, {**info, "source": "given"})  # not what the scenario would design
    outcome = run_scenario(scenario, tmp_path, designed=designed, figures=False, keep=(), name="00007")
    assert outcome.path.name == "00007"
    assert sorted(p.name for p in outcome.path.iterdir()) == ["datapackage.json", "run.json", "summary.csv"]
    meta = json.loads((outcome.path / "run.json").read_text())
    assert np.allclose(meta["gains"]["Kr"], Kr) and meta["gains"]["source"] == "given"
    assert meta["gains"]["gain_scale"] == 0.5
    assert meta["files_omitted"] == [*RUN_FILES, "figures"] and meta["files_missing"] == []


def test_unknown_kept_file_is_refused(tmp_path) -> None:
    with pytest.raises(ValueError, match="unknown run files"):
        run_scenario(load_scenario(None, SHORT), tmp_path, keep=("trajectory.csv",), figures=False)


def test_synthesis_key_ignores_gain_scale_and_seed_only() -> None:
    base = synthesis_key(load_scenario(None))
    assert synthesis_key(load_scenario(None, {"synthesis.gain_scale": "2", "seed": "5",
                                              "comms.default.delay": "0.1"})) == base
    assert synthesis_key(load_scenario(None, {"graph.edges[0].weight": "2"})) != base
    assert synthesis_key(load_scenario(None, {"synthesis.solver": '"clarabel"'})) != base
