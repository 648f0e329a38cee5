"""uavform attenuation: the gain from Omega to z measured on the co-simulation (real FMUs,
links and sweep workers) against the plant model's prediction and gamma."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from uavform.orchestrator.analysis.attenuation import (
    DEFAULT_AMPLITUDE,
    default_frequencies,
    design_attenuation,
    parse_frequencies,
)
from uavform.orchestrator.cli.attenuation import DEFAULT_AMPLITUDE_TEXT
from uavform.orchestrator.scenario import load_scenario

#: Two UAVs following one leader and each other: the cheapest formation with both terms of Eq. 4.
PAIR = """
name = "pair"
[graph]
uavs = 2
theta = [1, 1]
edges = [{ receiver = 1, sender = 2 }, { receiver = 2, sender = 1 }]
[formation]
groups = [1, 1]
offsets = [[0.0, 0.0], [1.0, -1.0]]
[[leaders]]
position = [0.0, 0.0]
velocity = [1.0, 0.2]
[synthesis]
gains = "paper"
"""


def test_the_defaults() -> None:
    assert float(DEFAULT_AMPLITUDE_TEXT) == DEFAULT_AMPLITUDE
    frequencies = default_frequencies()
    assert frequencies[0] == 0.0 and len(frequencies) == 13
    assert frequencies[1] == 0.05 and frequencies[-1] == 20.0


def test_the_design_is_the_worst_direction_and_whole_periods() -> None:
    """Per frequency: Omega of norm A along the model's worst direction (as command
    disturbances, one per UAV), a flight of settling plus whole periods, a log rate whose
    samples are the reference's; the reference is the longest, undisturbed."""
    scenario = load_scenario(None)
    design = design_attenuation(scenario, (0.0, 0.5, 5.0), 0.5)
    assert design.settle == 53.0  # 6 / 0.1145 1/s, the slowest mode of the synthesized paper loop
    spec = design.spec()
    (axis,) = spec.axes
    rows = axis.rows
    assert len(rows) == 4 and rows[-1][0] == [] and rows[-1][1] == max(r[1] for r in rows)
    for point, (entries, duration, rate) in zip(design.points, rows, strict=False):
        amplitudes = [a for e in entries for a in e["amplitude"][:2]]
        assert sum(a * a for a in amplitudes) == pytest.approx(0.25)  # ||Omega|| = A
        assert [e["uavs"] for e in entries] == [[i] for i in range(1, 7)]
        assert all(e["kind"] == "command" for e in entries)
        w = point.case.omega
        if w:
            assert all(e["shape"] == "sine" and e["frequency"] == w for e in entries)
            periods = (duration - design.settle) * w / (2 * 3.141592653589793)
            assert periods >= 1 and duration - design.settle >= 10.0
        assert (1 / rate) / (1 / rows[-1][2]) == pytest.approx(round((1 / rate) / (1 / rows[-1][2])))
    assert design.gamma == pytest.approx(3.1898, abs=1e-4)


@pytest.mark.parametrize("argv, message", [
    (["--frequencies", "0,x"], "--frequencies: 'x' is not a number (rad/s)"),
    (["--frequencies", "1,1"], "a frequency is given twice"),
    (["--frequencies", "-1"], "--frequencies: each must be in [0, 78.54] rad/s"),
    (["--frequencies", "1e-6"], "needs a flight of"),
    (["--amplitude", "0"], "--amplitude: must be in (0, 20] m/s^2, got 0.0"),
    (["--amplitude", "nan"], "--amplitude: must be in (0, 20] m/s^2"),
    (["--set", "run.duration=10"], "--set run.duration: attenuation sets it for every run"),
    (["--set", "disturbances=[]"], "--set disturbances: attenuation sets it"),
    (["--set", "plant.mas=3"], "unknown key plant.mas"),
])
def test_bad_input_is_one_line_and_writes_nothing(cli, tmp_path: Path, argv: list[str], message: str) -> None:
    code, out, err = cli("attenuation", *argv, "--out", str(tmp_path / "a"))
    assert code == 2 and message in err and err.count("\n") == 1, err
    assert not (tmp_path / "a").exists()


def test_parse_frequencies_sorts() -> None:
    assert parse_frequencies("5, 0,0.5", 0.01) == (0.0, 0.5, 5.0)


@pytest.mark.slow  # three flights of 63 s of two UAVs
def test_the_measured_gain_is_the_plant_model_s(cli, tmp_path: Path) -> None:
    """DC and 10 rad/s on a pair with the paper's gains: measured within 2 % of the plant model's
    sigma_max (at 10 rad/s 8 % above the ideal plant's), below gamma: exit 0, the table, the
    JSON and the figure; the same command resumes with nothing to fly and the same table."""
    scenario = tmp_path / "pair.toml"
    scenario.write_text(PAIR)
    argv = ("attenuation", str(scenario), "--frequencies", "0,10", "--out", str(tmp_path / "a"), "--workers", "2",
            "--quiet", "--json")
    code, out, err = cli(*argv)
    assert code == 0, err
    report = json.loads(out)
    dc, ten = report["points"]
    for point in (dc, ten):
        assert point["status"] == "completed"
        assert point["measured"] == pytest.approx(point["model"], rel=0.02)
        assert point["measured"] < report["gamma"]
    assert ten["model"] > 1.07 * ten["ideal"]  # the tilt-reference filter and the holds: measured too
    assert abs(ten["measured"] - ten["model"]) < 0.25 * abs(ten["measured"] - ten["ideal"])
    assert report["dc_gain"] == dc["measured"] and not report["exceeds_gamma"]
    directory = Path(report["directory"])
    table = pd.read_csv(directory / "attenuation.csv")
    assert table["measured"].tolist() == pytest.approx([dc["measured"], ten["measured"]], rel=1e-9)
    assert (directory / "attenuation.png").stat().st_size > 10_000
    assert json.loads((directory / "attenuation.json").read_text()) == report
    again = cli(*argv)
    assert again[0] == 0 and json.loads(again[1]) == report
    described = json.loads((directory / "datapackage.json").read_text())["resources"]
    assert [r["path"] for r in described] == ["summary.csv", "timings.csv", "attenuation.csv"]
    import frictionless  # the test extra's: never skipped
    validated = frictionless.validate(directory / "datapackage.json")
    assert validated.valid, validated.flatten(["type", "rowNumber", "fieldName", "note"])
