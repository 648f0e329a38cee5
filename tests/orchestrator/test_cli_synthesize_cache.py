"""``uavform synthesize`` goes through the synthesis cache, as ``uavform run`` does: a second
call is a hit with the same gains, and an explicit ``--solver`` is part of the key."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import uavform.controller.synthesis_cache as synthesis_cache


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> str:
    """The paper's scenario without its default pole disk (``max_frequency = inf``): one solve
    a miss instead of the constrained one and then the free one (the disk is inactive on the
    paper's graph). What is checked here is the cache's plumbing through the command, not the
    constrained synthesis (tests/controller/test_constraints.py, test_synthesis_cache.py)."""
    from uavform.orchestrator.scenario import resolve_scenario

    text = Path(resolve_scenario("paper")).read_text()
    assert "\n[synthesis]\n" in text
    path = tmp_path_factory.mktemp("scenario") / "paper_nodisk.toml"
    path.write_text(text.replace("\n[synthesis]\n", "\n[synthesis]\nmax_frequency = inf\n", 1))
    return str(path)


def _no_solve(*args, **kwargs):
    raise AssertionError("solved again: not a cache hit")


@pytest.mark.slow
def test_a_second_synthesize_is_a_cache_hit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, cli, scenario) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    cache = tmp_path / "uavform" / "synthesis"
    code, out, err = cli("synthesize", scenario, "--json")
    assert code == 0, err
    first = json.loads(out)
    assert len(list(cache.glob("*.json"))) == 1  # filled
    monkeypatch.setattr(synthesis_cache, "synthesize", _no_solve)
    code, out, err = cli("synthesize", scenario, "--json")
    assert code == 0, err
    second = json.loads(out)
    assert {k: second[k] for k in ("Kr", "Kc", "mu")} == {k: first[k] for k in ("Kr", "Kc", "mu")}
    assert second["solver"] == first["solver"] == "casadi"  # auto's result, its backend
    code, out, _ = cli("synthesize", scenario)  # the table too
    assert code == 0 and "PASSED" in out


@pytest.mark.slow
def test_an_explicit_solver_has_its_own_entry(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, cli, scenario) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    cache = tmp_path / "uavform" / "synthesis"
    solvers = []
    for solver in ("clarabel", "casadi", "auto"):
        code, out, err = cli("synthesize", scenario, "--solver", solver, "--json")
        assert code == 0, err
        solvers.append(json.loads(out)["solver"])
    assert solvers == ["clarabel", "casadi", "casadi"]  # no clarabel result for --solver casadi
    assert len(list(cache.glob("*.json"))) == 3
    monkeypatch.setattr(synthesis_cache, "synthesize", _no_solve)
    code, out, _ = cli("synthesize", scenario, "--solver", "clarabel", "--json")
    assert code == 0 and json.loads(out)["solver"] == "clarabel"
