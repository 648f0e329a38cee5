"""``uavform scenarios``, ``uavform scenarios show``, ``uavform init``, ``--version`` and
bundled scenario names as SCENARIO arguments (the CLI in process)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

import uavform
from uavform.orchestrator.cli import main
from uavform.orchestrator.scenario import (
    BUNDLED_DIR,
    PAPER_SCENARIO,
    ScenarioError,
    bundled_scenario,
    bundled_scenarios,
    load_scenario,
    resolve_scenario,
)


def one_line_error(capsys, *needles: str) -> None:
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavform: error: "), err
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_bundled_scenarios_are_package_data() -> None:
    assert BUNDLED_DIR == PAPER_SCENARIO.parent and BUNDLED_DIR.name == "scenarios"
    assert BUNDLED_DIR.parent == Path(uavform.__file__).parent
    assert list(bundled_scenarios()) == ["formation10", "paper", "paper3d", "ring6"]
    for name, path in bundled_scenarios().items():
        assert load_scenario(path).name == name
    with pytest.raises(ScenarioError, match=r"^unknown scenario 'nope' \(bundled scenarios: formation10, paper, paper3d, ring6\)$"):
        bundled_scenario("nope")


def test_resolve_scenario(tmp_path, monkeypatch) -> None:
    assert resolve_scenario(None) is None
    assert resolve_scenario("paper3d") == bundled_scenarios()["paper3d"]
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper3d").write_text("# a user's file of that name wins\n")
    assert resolve_scenario("paper3d") == tmp_path.joinpath("paper3d").relative_to(tmp_path)
    assert resolve_scenario("missing.toml").name == "missing.toml"


def test_version(capsys) -> None:
    assert isinstance(uavform.__version__, str) and uavform.__version__
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"uavform {uavform.__version__}"


def test_scenarios_list(capsys) -> None:
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == ["formation10", "paper", "paper3d", "ring6"]
    assert "Section 4 of the paper: 6 UAVs" in lines[1]
    assert "3-D" in lines[2]


def test_scenarios_show(capsys) -> None:
    assert main(["scenarios", "show", "paper3d"]) == 0
    assert capsys.readouterr().out == bundled_scenarios()["paper3d"].read_text(encoding="utf-8")
    assert main(["scenarios", "show", "nope"]) == 2
    one_line_error(capsys, "unknown scenario 'nope'", "paper, paper3d")


def test_init_writes_an_editable_copy_and_never_overwrites(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["init", "mine"]) == 0
    assert "mine.toml" in capsys.readouterr().out
    text = (tmp_path / "mine.toml").read_text(encoding="utf-8")
    assert tomllib.loads(text)["name"] == "mine"
    assert text.replace('name = "mine"', 'name = "paper"', 1) == PAPER_SCENARIO.read_text(encoding="utf-8")
    assert load_scenario(tmp_path / "mine.toml").name == "mine"

    (tmp_path / "mine.toml").write_text("# edited\n")
    assert main(["init", "mine", "--from", "paper3d"]) == 2
    one_line_error(capsys, "mine.toml already exists")
    assert (tmp_path / "mine.toml").read_text() == "# edited\n"

    assert main(["init", "high", "--from", "paper3d"]) == 0
    capsys.readouterr()
    assert load_scenario(tmp_path / "high.toml").formation.dimension == 3


@pytest.mark.parametrize(("argv", "needles"), [
    (["init", "x", "--from", "nope"], ["init --from: unknown scenario 'nope'"]),
    (["init", "../x"], ["invalid scenario name '../x'"]),
    (["init", ".hidden"], ["invalid scenario name '.hidden'"]),
])
def test_init_errors(argv, needles, tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    one_line_error(capsys, *needles)
    assert list(tmp_path.iterdir()) == []


def test_bundled_name_as_scenario_argument(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    # The bundled 3-D scenario is the one loaded: the paper's planar gains do not apply to it.
    assert main(["synthesize", "paper3d", "--gains", "paper"]) == 2
    one_line_error(capsys, "formation.dimension = 3")
    assert main(["synthesize", "nope", "--gains", "paper"]) == 2
    one_line_error(capsys, "nope: cannot read scenario file")
