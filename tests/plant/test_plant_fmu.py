"""The tilt-rotor plant FMU: built by the project's own builder, loaded and stepped by FMPy (the
suite's ``tiltrotor_fmu_path`` and ``tiltrotor_fmu`` fixtures)."""

from __future__ import annotations

import functools
import hashlib
import os
import subprocess
import sys
from importlib import metadata

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

import uavform
from tests import REPO
from uavform.plant import checks
from uavform.plant.checks import CHECKS, OUT, simulate
from uavform.plant.fmu_build import build_fmu
from uavform.plant.fmu_runner import PlantInstance
from uavform.plant.reference import reference_run
from uavform.plant.tiltrotor import INPUTS, OUTPUTS, parameter_vector
from uavform.plant.tiltrotor_fmu import tiltrotor_spec


#: The outcome of each check on an FMU file, by (check, sha256 of the file): a check reads the
#: FMU file and nothing else (check_deterministic: the same file, the same outputs), so the
#: two ``uavform check-fmu`` tests below (the session's FMU and the cached build, the same
#: bytes) print the results test_fmu_check got for those bytes instead of running every check
#: again (6 s each); an FMU with other bytes, or a check not run yet, runs for real. A check
#: that raises is not remembered.
_CHECKED: dict[tuple[str, str], object] = {}


def _remembered(check):
    """``check`` run once per FMU file content in this module (see :data:`_CHECKED`)."""
    @functools.wraps(check)
    def run(fmu):
        key = (check.__name__, hashlib.sha256(fmu.path.read_bytes()).hexdigest())
        if key not in _CHECKED:
            _CHECKED[key] = check(fmu)
        return _CHECKED[key]
    return run


@pytest.fixture
def checks_run_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """``run_checks`` (what ``uavform check-fmu`` calls) runs the checks through :func:`_remembered`."""
    monkeypatch.setattr(checks, "CHECKS", tuple(_remembered(c) for c in CHECKS))


@pytest.mark.parametrize("check", [pytest.param(c, marks=pytest.mark.slow) if c.__name__ == "check_acceleration_tracking" else c
                                   for c in CHECKS], ids=lambda c: c.__name__)
def test_fmu_check(tiltrotor_fmu, check) -> None:
    """Every check of ``uavform check-fmu`` (must show 5), run as a test."""
    result = _remembered(check)(tiltrotor_fmu)
    assert result.passed, f"{result.name}: {result.detail}"


def test_simulate_fmu_hover(tiltrotor_fmu_path) -> None:
    """Must show 1: fmpy.simulate_fmu, 30 s of hover, inputs unchanged."""
    res = simulate_fmu(str(tiltrotor_fmu_path), stop_time=30.0, output_interval=0.01,
                       output=["x", "y", "z", "f1", "f2", "f3", "f4"])
    assert res["time"][-1] == pytest.approx(30.0)
    drift = np.sqrt(res["x"] ** 2 + res["y"] ** 2 + (res["z"] - 1.0) ** 2).max()
    assert drift < 0.01
    hover = 2.5 * 9.81 / 4
    for f in ("f1", "f2", "f3", "f4"):
        assert np.all(np.abs(res[f] - hover) < 0.01 * hover)


def test_model_comparison_can_fail(tiltrotor_fmu) -> None:
    """The 1e-9 agreement is meaningful: a model with 1 % more mass is far from the FMU."""
    h, n = 0.01, 100
    command = {"ax_cmd": 1.0, "z_ref": 1.0}
    U = np.tile([command.get(i.name, i.start) for i in INPUTS], (n, 1))
    fmu_out = simulate(tiltrotor_fmu, lambda t: dict(zip([i.name for i in INPUTS], U[0])), n * h)
    same = reference_run(parameter_vector(), U, h)
    heavier = reference_run(parameter_vector(mass=2.525), U, h)
    assert np.max(np.abs(fmu_out - same)) <= 1e-9
    assert np.max(np.abs(fmu_out - heavier)) > 1e-4


def test_outputs_are_enu(tiltrotor_fmu) -> None:
    """A positive ay_cmd moves the UAV north (+y) and a positive z_ref step moves it up (+z)."""
    Y = simulate(tiltrotor_fmu, lambda t: {"ay_cmd": 1.0, "z_ref": 2.0}, 2.0)
    assert Y[-1, OUT.index("y")] > 0.5 and Y[-1, OUT.index("vy")] > 0.5
    assert Y[-1, OUT.index("z")] > 1.3
    assert abs(Y[-1, OUT.index("x")]) < 1e-3


def test_bound_calls_read_and_set_the_same_values_as_by_name(tiltrotor_fmu) -> None:
    """``output_reader``/``input_writer`` (what the master calls every step) read and set what
    ``get``/``set`` by name do, straight into and out of the given rows; a wrong array is refused."""
    a, b = PlantInstance(tiltrotor_fmu, "by-name", {"x0": 1.0}), PlantInstance(tiltrotor_fmu, "bound", {"x0": 1.0})
    try:
        outputs, commands = np.zeros((3, len(OUT))), np.zeros((2, 2))
        read, write = b.output_reader(OUT, outputs[1]), b.input_writer(("ax_cmd", "ay_cmd"), commands[1])
        for k in range(50):
            commands[1] = (0.3 * np.sin(0.1 * k), -0.2)
            a.set({"ax_cmd": commands[1, 0], "ay_cmd": commands[1, 1]})
            write()
            a.step(0.01)
            b.step(0.01)
            read()
            assert np.array_equal(outputs[1], a.get(OUT)) and not outputs[[0, 2]].any()
        assert outputs[1, OUT.index("vx")] > 0.0
        for bad in (np.zeros(len(OUT) + 1), np.zeros(len(OUT), dtype=np.float32), np.zeros((len(OUT), 2))[:, 0]):
            with pytest.raises(ValueError, match="C-contiguous float64 array"):
                b.output_reader(OUT, bad)
    finally:
        a.close()
        b.close()


def test_vertical_acceleration_command(tiltrotor_fmu) -> None:
    """az_cmd (ENU up): alone with alt_hold = 0, a feed-forward the altitude PID corrects with 1."""
    alone = simulate(tiltrotor_fmu, lambda t: {"az_cmd": 1.0 if t < 1.0 else 0.0}, 2.0, parameters={"alt_hold": 0.0})
    z, vz = alone[:, OUT.index("z")], alone[:, OUT.index("vz")]
    # 1 m/s^2 for 1 s: +1 m/s, then coasting at it (no altitude hold).
    assert abs(vz[100] - 1.0) < 0.02 and abs(vz[-1] - vz[100]) < 0.02 and z[-1] > 2.4
    held = simulate(tiltrotor_fmu, lambda t: {"az_cmd": 1.0 if t < 1.0 else 0.0}, 8.0)
    assert held[100, OUT.index("vz")] > 0.05 and abs(held[-1, OUT.index("z")] - 1.0) < 0.05


def test_model_description_metadata(tiltrotor_fmu_path) -> None:
    """Author, version (the package's), licence and copyright line (LICENSE's), the generating
    tool, and every output listed in ModelStructure/Outputs with no input dependency."""
    md = read_model_description(str(tiltrotor_fmu_path), validate_model_structure=True)
    assert md.version == uavform.__version__ and md.generationTool == f"uavform {uavform.__version__}"
    assert md.license == "MIT" == metadata.metadata("uavform")["License-Expression"]
    license_lines = (REPO / "LICENSE").read_text().splitlines()
    assert md.copyright in license_lines and md.author == "the uavform authors"
    assert [(u.variable.name, u.dependencies) for u in md.outputs] == [(o.name, []) for o in OUTPUTS]


@pytest.mark.slow
def test_build_is_reproducible(tiltrotor_fmu_path, tmp_path) -> None:
    again = build_fmu(tiltrotor_spec(), tmp_path / "again.fmu", cache_dir=tmp_path / "cache")
    assert again.read_bytes() == tiltrotor_fmu_path.read_bytes()


def _cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "uavform", *args], capture_output=True, text=True,
                          timeout=600, env=env)


@pytest.mark.slow
def test_cli_check_fmu(tiltrotor_fmu_path, cli, checks_run_once) -> None:
    code, out, err = cli("check-fmu", str(tiltrotor_fmu_path))
    assert code == 0, out + err
    assert out.count("PASS") == len(CHECKS) and "FAIL" not in out


@pytest.mark.slow
def test_cli_check_fmu_without_path_writes_nothing_here(tmp_path, monkeypatch, cli, checks_run_once) -> None:
    """Without PATH, check-fmu checks the cached build: the current directory stays empty."""
    monkeypatch.chdir(tmp_path)
    code, out, err = cli("check-fmu")
    assert code == 0, out + err
    assert out.count("PASS") == len(CHECKS) and "FAIL" not in out
    assert list(tmp_path.iterdir()) == []


def test_cli_check_fmu_without_compiler(tmp_path, monkeypatch, cli) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("CC", "false")
    code, out, err = cli("check-fmu")
    assert (code, out) == (2, "")
    assert err == ("uavform: error: C compiler 'false' does not work: `false --version` failed (exit 1); "
                   "set CC or install gcc or clang\n")
    assert list(tmp_path.iterdir()) == []


def test_cli_run_without_compiler(tmp_path, monkeypatch, cli) -> None:
    """A host problem, not a failed run: exit 2 with the one line, no run directory left."""
    monkeypatch.setenv("CC", "false")
    code, out, err = cli("run", "--set", "run.duration=1", "--quiet", "--out", str(tmp_path))
    assert code == 2 and err.count("\n") == 1 and "C compiler 'false' does not work" in err
    assert list(tmp_path.iterdir()) == []


def test_cli_build_fmu(tmp_path, cli) -> None:
    out = tmp_path / "plant.fmu"
    code, stdout, err = cli("build-fmu", "--out", str(out))
    assert code == 0, err
    assert out.is_file() and "sha256" in stdout


def test_cli_missing_compiler(tmp_path) -> None:
    env = {**os.environ, "CC": "/nonexistent/cc", "XDG_CACHE_HOME": str(tmp_path / "empty-cache")}
    proc = _cli("build-fmu", "--out", str(tmp_path / "x.fmu"), env=env)
    assert proc.returncode == 2
    assert proc.stderr == ("uavform: error: no C compiler found: CC = '/nonexistent/cc' is not a program; "
                           "set CC or install gcc or clang\n")
    assert not (tmp_path / "x.fmu").exists()


def test_cli_check_fmu_bad_path(tmp_path, cli) -> None:
    code, _, err = cli("check-fmu", str(tmp_path / "missing.fmu"))
    assert code == 2 and "no FMU at" in err


def test_model_card_lists_every_parameter() -> None:
    """docs/plant.md's parameter table matches uavform.plant.tiltrotor.PARAMETERS (name, default,
    unit) and FLIGHT_RANGES (the range a scenario accepts; assumed_<name> has <name>'s)."""

    from uavform.plant.tiltrotor import FLIGHT_RANGES, PARAMETERS

    rows = {}
    for line in (REPO / "docs" / "plant.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 7 and cells[0].startswith("`"):
            rows[cells[0].strip("`")] = cells
    assert set(rows) == {p.name for p in PARAMETERS}
    for p in PARAMETERS:
        assert float(rows[p.name][1]) == pytest.approx(p.default) and rows[p.name][2] == p.unit
        flies = FLIGHT_RANGES.get(p.name.removeprefix("assumed_"))
        assert rows[p.name][4] == ("-" if flies is None else f"[{flies[0]:g}, {flies[1]:g}]"), p.name


def test_an_airframe_heavier_than_its_model_realises_less_acceleration(tiltrotor_fmu) -> None:
    """True mass 3 kg, the inner loops' model 2.5 kg: a 1 m/s^2 lateral step realises m_a / m =
    0.833 m/s^2; with the model exact (assumed_mass set with mass) it realises 1 m/s^2."""
    def realised(parameters: dict[str, float]) -> float:
        Y = simulate(tiltrotor_fmu, lambda t: {"ax_cmd": 1.0}, 2.0, parameters=parameters)
        vx = Y[:, OUT.index("vx")]
        return float((vx[150] - vx[100]) / 0.5)  # mean acceleration over [1.0, 1.5] s

    assert realised({"mass": 3.0}) == pytest.approx(2.5 / 3.0, rel=0.01)
    assert realised({"mass": 3.0, "assumed_mass": 3.0}) == pytest.approx(1.0, rel=0.01)
    assert realised({"assumed_mass": 3.0}) == pytest.approx(3.0 / 2.5, rel=0.01)
