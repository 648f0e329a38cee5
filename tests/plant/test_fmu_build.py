"""FMU packaging of a CasADi model (plant.fmu_build) with a toy model that follows the contract.

The toy model is a 1-D mass ``m`` under the PD position loop ``F = kp (x_ref - x) - kd v``,
integrated with RK4 in the ``step`` Function (inner step 1 ms). Every FMU result is compared
with the same CasADi Functions iterated in Python.
"""

from __future__ import annotations

import logging
import math
import os
import stat
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import casadi as ca
import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2Error
from fmpy.validation import validate_fmu
from lxml import etree

import uavform

from uavform.plant.fmu_build import FmuBuildError, build_fmu, fmu_sha256, generate_sources, value_references
from uavform.plant.fmu_errors import BuildHostError, NoCompilerError, UnsupportedPlatformError
from uavform.plant.fmu_spec import ModelSpec, Variable
from uavform.plant.fmu_toolchain import host_platform, select_platform

INNER = 1e-3  # s
DEFAULTS = {"mass": 2.0, "kp": 8.0, "kd": 4.0, "x0": 0.5}
PARAM_ORDER = ("mass", "kp", "kd", "x0")
METADATA = {"author": "uavform tests", "version": "0.3", "license": "MIT",
            "copyright": "Copyright (c) 2026 uavform tests"}


def toy_spec(identifier: str = "ToyMass") -> ModelSpec:
    """1-D mass with a PD position loop: states (x, v), input x_ref, actuator F."""
    x, u, p, dt = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 4), ca.SX.sym("dt")
    m, kp, kd, x0 = p[0], p[1], p[2], p[3]

    def force(s: ca.SX) -> ca.SX:
        return kp * (u[0] - s[0]) - kd * s[1]

    def rhs(s: ca.SX) -> ca.SX:
        return ca.vertcat(s[1], force(s) / m)

    k1 = rhs(x)
    k2 = rhs(x + dt / 2 * k1)
    k3 = rhs(x + dt / 2 * k2)
    k4 = rhs(x + dt * k3)
    x_next = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ModelSpec(
        model_identifier=identifier,
        model_name="Toy mass",
        description="1-D mass with a PD position loop (test model)",
        inner_step=INNER,
        inputs=(Variable("x_ref", "position reference", "m", start=0.0),),
        outputs=(
            Variable("x", "position", "m", source="state", index=0),
            Variable("v", "velocity", "m/s", source="state", index=1),
            Variable("force", "force applied by the loop", "N", source="actuator", index=0),
        ),
        parameters=(
            Variable("mass", "mass", "kg", start=DEFAULTS["mass"], min=0.0, min_exclusive=True),
            Variable("kp", "position gain", "N/m", start=DEFAULTS["kp"], min=0.0, max=1e4),
            Variable("kd", "damping gain", "N.s/m", start=DEFAULTS["kd"], min=0.0),
            Variable("x0", "initial position", "m", start=DEFAULTS["x0"]),
        ),
        init=ca.Function("init", [p], [ca.vertcat(x0, 0)]),
        step=ca.Function("step", [x, u, p, dt], [x_next, force(x)]),
        actuators=ca.Function("actuators", [x, u, p], [force(x)]),
        default_experiment=(0.0, 1.0, 0.01),
        **METADATA,
    )


def reference(spec: ModelSpec, params: dict[str, float], x_ref: float, steps: list[float]) -> np.ndarray:
    """Rows (x, v, force) after initialization and after each communication step, in Python."""
    p = [params.get(name, DEFAULTS[name]) for name in PARAM_ORDER]
    x = spec.init(p)
    act = spec.actuators(x, x_ref, p)
    rows = [[float(x[0]), float(x[1]), float(act[0])]]
    for h in steps:
        n = math.floor(h / INNER + 1e-9)
        dts = [INNER] * n
        if h - n * INNER > 1e-12:
            dts.append(h - n * INNER)
        for dt in dts:
            x, act = spec.step(x, x_ref, p, dt)
        rows.append([float(x[0]), float(x[1]), float(act[0])])
    return np.array(rows)


@pytest.fixture(scope="module")
def spec() -> ModelSpec:
    return toy_spec()


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fmu-cache")


@pytest.fixture(scope="module")
def fmu(spec: ModelSpec, cache: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_fmu(spec, tmp_path_factory.mktemp("out") / "ToyMass.fmu", cache_dir=cache)


@pytest.fixture(scope="module")
def unzipdir(fmu: Path, tmp_path_factory: pytest.TempPathFactory) -> str:
    return extract(str(fmu), str(tmp_path_factory.mktemp("unzipped")))


def make_slave(unzipdir: str, name: str, logged=None) -> FMU2Slave:
    """An instance of the FMU extracted at ``unzipdir``; ``logged``: the ``fmi2_log`` fixture,
    whose logger keeps the FMU's messages (None: FMPy's default callbacks)."""
    md = read_model_description(unzipdir)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate(callbacks=logged.callbacks if logged is not None else None)
    return slave


def initialize(slave: FMU2Slave, vr: dict[str, int], params: dict[str, float], x_ref: float) -> None:
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    if params:
        slave.setReal([vr[k] for k in params], list(params.values()))
    slave.setReal([vr["x_ref"]], [x_ref])
    slave.exitInitializationMode()


def run(slave: FMU2Slave, vr: dict[str, int], steps: list[float], t0: float = 0.0) -> np.ndarray:
    """Outputs (x, v, force) now and after each communication step of ``steps`` (s) from ``t0``."""
    outs = [vr["x"], vr["v"], vr["force"]]
    rows, t = [slave.getReal(outs)], t0
    for h in steps:
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t += h
        rows.append(slave.getReal(outs))
    return np.array(rows)


# --- tests ------------------------------------------------------------------------------------------


def test_validate_fmu_reports_no_problems(fmu: Path) -> None:
    assert validate_fmu(str(fmu)) == []


def test_model_description_layout(fmu: Path, spec: ModelSpec) -> None:
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "2.0"
    assert md.coSimulation.modelIdentifier == "ToyMass"
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert not md.coSimulation.canBeInstantiatedOnlyOncePerProcess
    by_name = {v.name: v for v in md.modelVariables}
    assert {n: v.valueReference for n, v in by_name.items()} == value_references(spec)
    assert [v.name for v in md.modelVariables] == ["x", "v", "force", "x_ref", "mass", "kp", "kd", "x0"]
    assert (by_name["mass"].causality, by_name["mass"].variability) == ("parameter", "fixed")
    assert by_name["mass"].min == "0.0" and by_name["kp"].max == "10000.0"
    assert (by_name["x_ref"].causality, by_name["x_ref"].variability) == ("input", "continuous")
    assert (by_name["force"].causality, by_name["force"].initial) == ("output", "calculated")
    assert [u.variable.name for u in md.outputs] == ["x", "v", "force"]
    assert md.defaultExperiment.stopTime == "1.0"


def test_model_description_metadata(fmu: Path) -> None:
    """The model's author, version, licence and copyright, and the tool (with its version)."""
    md = read_model_description(str(fmu))
    assert md.generationTool == f"uavform {uavform.__version__}"
    assert {k: getattr(md, k) for k in METADATA} == METADATA


def test_model_description_omits_metadata_not_given() -> None:
    spec = ModelSpec(**{**toy_spec().__dict__, **dict.fromkeys(METADATA, "")})
    root = ET.fromstring(generate_sources(spec)["modelDescription.xml"])
    assert not set(METADATA) & set(root.attrib)
    assert root.get("generationTool") == f"uavform {uavform.__version__}"


def test_model_description_matches_the_fmi2_schema(fmu: Path) -> None:
    """Against FMPy's copy of the FMI 2.0 XML schema, directly (FMPy's reader does the same)."""
    schema = etree.XMLSchema(file=str(Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"))
    with zipfile.ZipFile(fmu) as zf:
        root = etree.fromstring(zf.read("modelDescription.xml"))
    assert schema.validate(root), [str(e) for e in schema.error_log]


def test_outputs_have_no_direct_feedthrough(fmu: Path, unzipdir: str, spec: ModelSpec) -> None:
    """ModelStructure: every output depends on no input in step mode (dependencies=""); at
    initialization it may depend on all of them (InitialUnknowns without dependencies)."""
    md = read_model_description(str(fmu), validate_model_structure=True)
    assert [(u.variable.name, u.dependencies) for u in md.outputs] == [("x", []), ("v", []), ("force", [])]
    assert [(u.variable.name, u.dependencies) for u in md.initialUnknowns] == [("x", None), ("v", None),
                                                                                ("force", None)]
    # and the FMU behaves so: an input set between steps changes no output until the next step
    vr = value_references(spec)
    outs = [vr["x"], vr["v"], vr["force"]]
    slave = make_slave(unzipdir, "feedthrough")
    try:
        initialize(slave, vr, {}, x_ref=0.0)
        run(slave, vr, [0.01] * 5)
        before = slave.getReal(outs)
        slave.setReal([vr["x_ref"]], [1.0])
        assert slave.getReal(outs) == before
        slave.doStep(currentCommunicationPoint=0.05, communicationStepSize=0.01)
        assert slave.getReal(outs)[2] != before[2]
    finally:
        slave.terminate()
        slave.freeInstance()


def test_simulate_fmu_matches_python(fmu: Path, spec: ModelSpec) -> None:
    params = {"mass": 1.5, "kd": 3.0}
    result = simulate_fmu(str(fmu), start_values={"x_ref": 1.0, **params}, stop_time=1.0,
                          output_interval=0.01, output=["x", "v", "force"])
    assert len(result) == 101
    np.testing.assert_allclose(result["time"], np.linspace(0.0, 1.0, 101), atol=1e-12)
    expected = reference(spec, params, 1.0, [0.01] * 100)
    got = np.column_stack([result["x"], result["v"], result["force"]])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert abs(got[-1, 0] - 1.0) < 0.2  # the loop pulls x towards x_ref


def test_step_not_a_multiple_of_the_inner_step(unzipdir: str, spec: ModelSpec) -> None:
    vr = value_references(spec)
    slave = make_slave(unzipdir, "odd-step")
    try:
        initialize(slave, vr, {}, x_ref=2.0)
        got = run(slave, vr, [0.0105] * 20)
        # 10 steps of 1 ms + one of 0.5 ms each time
        np.testing.assert_allclose(got, reference(spec, {}, 2.0, [0.0105] * 20), rtol=0, atol=1e-12)
        # and it differs from stepping 1 ms only (the remainder was really taken)
        assert abs(got[-1, 0] - reference(spec, {}, 2.0, [0.010] * 20)[-1, 0]) > 1e-6
        assert slave.getRealStatus(2) == pytest.approx(0.21, abs=1e-12)  # fmi2LastSuccessfulTime
    finally:
        slave.terminate()
        slave.freeInstance()


def test_two_instances_are_independent(unzipdir: str, spec: ModelSpec) -> None:
    vr = value_references(spec)
    params_a, params_b = {"mass": 1.0, "kp": 5.0}, {"mass": 4.0, "kp": 20.0, "x0": -1.0}
    a, b = make_slave(unzipdir, "a"), make_slave(unzipdir, "b")
    try:
        initialize(a, vr, params_a, x_ref=1.0)
        initialize(b, vr, params_b, x_ref=-2.0)
        outs = [vr["x"], vr["v"], vr["force"]]
        rows_a, rows_b = [a.getReal(outs)], [b.getReal(outs)]
        for k in range(50):  # interleaved
            a.doStep(k * 0.02, 0.02)
            b.doStep(k * 0.02, 0.02)
            rows_a.append(a.getReal(outs))
            rows_b.append(b.getReal(outs))
        np.testing.assert_allclose(rows_a, reference(spec, params_a, 1.0, [0.02] * 50), rtol=0, atol=1e-12)
        np.testing.assert_allclose(rows_b, reference(spec, params_b, -2.0, [0.02] * 50), rtol=0, atol=1e-12)
    finally:
        for s in (a, b):
            s.terminate()
            s.freeInstance()


def test_out_of_range_parameter_is_rejected_and_logged(unzipdir: str, spec: ModelSpec, fmi2_log) -> None:
    vr = value_references(spec)
    slave = make_slave(unzipdir, "bad-mass", fmi2_log)
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        with pytest.raises(FMICallException) as info:
            slave.setReal([vr["mass"]], [-1.0])
        assert info.value.status == fmi2Error
        assert (fmi2Error, "logStatusError", "parameter mass = -1 is out of range: must be > 0 (kg)") \
            in fmi2_log.messages
        with pytest.raises(FMICallException):
            slave.setReal([vr["kp"]], [float("nan")])
        assert any("parameter kp = nan" in m for _, _, m in fmi2_log.messages)
        with pytest.raises(FMICallException):
            slave.setReal([12345], [1.0])
        assert any("unknown value reference 12345" in m for _, _, m in fmi2_log.messages)
        assert slave.getReal([vr["mass"], vr["kp"]]) == [DEFAULTS["mass"], DEFAULTS["kp"]]  # old values kept
        # the instance still works
        slave.setReal([vr["mass"], vr["x_ref"]], [3.0, 1.0])
        slave.exitInitializationMode()
        with pytest.raises(FMICallException):
            slave.setReal([vr["mass"]], [1.0])  # fixed parameter after initialization
        assert any("cannot be set after initialization" in m for _, _, m in fmi2_log.messages)
        got = run(slave, vr, [0.01] * 10)
        np.testing.assert_allclose(got, reference(spec, {"mass": 3.0}, 1.0, [0.01] * 10), rtol=0, atol=1e-12)
    finally:
        slave.terminate()
        slave.freeInstance()


def test_reset_repeats_the_trajectory_bit_identically(unzipdir: str, spec: ModelSpec) -> None:
    vr = value_references(spec)
    slave = make_slave(unzipdir, "reset")
    try:
        params = {"mass": 0.7, "kd": 1.0}
        initialize(slave, vr, params, x_ref=1.0)
        first = run(slave, vr, [0.01] * 30 + [0.0033] * 5)
        slave.terminate()
        slave.reset()
        assert slave.getReal([vr["mass"], vr["x_ref"]]) == [DEFAULTS["mass"], 0.0]  # start values again
        initialize(slave, vr, params, x_ref=1.0)
        second = run(slave, vr, [0.01] * 30 + [0.0033] * 5)
        assert np.array_equal(first, second)
    finally:
        slave.terminate()
        slave.freeInstance()


def test_fmu_state_round_trip(unzipdir: str, spec: ModelSpec) -> None:
    vr = value_references(spec)
    slave = make_slave(unzipdir, "state")
    try:
        initialize(slave, vr, {}, x_ref=1.0)
        run(slave, vr, [0.01] * 5)  # to t = 0.05 s
        state = slave.getFMUstate()
        blob = slave.serializeFMUstate(state)
        after = run(slave, vr, [0.01] * 5, t0=0.05)
        restored = slave.deSerializeFMUstate(blob)
        slave.setFMUstate(restored)
        assert np.array_equal(run(slave, vr, [0.01] * 5, t0=0.05), after)
        slave.setFMUstate(state)
        assert np.array_equal(run(slave, vr, [0.01] * 5, t0=0.05), after)
        slave.freeFMUstate(state)
        slave.freeFMUstate(restored)
    finally:
        slave.terminate()
        slave.freeInstance()


def test_outputs_before_initialization_follow_the_parameters(unzipdir: str, spec: ModelSpec) -> None:
    vr = value_references(spec)
    slave = make_slave(unzipdir, "pre-init")
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setReal([vr["x0"], vr["x_ref"]], [0.25, 1.0])
        x, v, force = slave.getReal([vr["x"], vr["v"], vr["force"]])
        assert (x, v) == (0.25, 0.0) and force == pytest.approx(DEFAULTS["kp"] * 0.75, abs=1e-12)
        slave.exitInitializationMode()
    finally:
        slave.terminate()
        slave.freeInstance()


def test_non_finite_state_is_an_error(tmp_path: Path, cache: Path, fmi2_log) -> None:
    base = toy_spec("ToyBlowUp")
    x, u, p, dt = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 4), ca.SX.sym("dt")
    # the position is multiplied by 1e200 each step: overflows to inf within two steps
    step = ca.Function("step", [x, u, p, dt], [ca.vertcat(x[0] * 1e200, x[1]), u[0] - x[0]])
    spec = ModelSpec(**{**base.__dict__, "step": step})
    fmu = build_fmu(spec, tmp_path / "ToyBlowUp.fmu", cache_dir=cache)
    vr = value_references(spec)
    slave = make_slave(extract(str(fmu), str(tmp_path / "u")), "blow-up", fmi2_log)
    try:
        initialize(slave, vr, {}, x_ref=0.0)
        with pytest.raises(FMICallException):
            slave.doStep(0.0, 0.01)
        assert any("became non-finite" in m for _, _, m in fmi2_log.messages)
        assert math.isfinite(slave.getReal([vr["x"]])[0])  # the last finite state is kept
    finally:
        slave.freeInstance()


def test_mx_functions_with_sparse_outputs(tmp_path: Path, cache: Path) -> None:
    """MX Functions work too; a structurally zero output entry is densified for the wrapper."""
    base = toy_spec("ToyMX")
    p = ca.MX.sym("p", 4)
    init = ca.Function("init", [p], [ca.vertcat(p[3], ca.MX(1, 1))])  # x0[1] is a structural zero
    assert init.sparsity_out(0).nnz() == 1

    def mx(fn: ca.Function) -> ca.Function:
        args = fn.mx_in()
        return ca.Function(fn.name(), args, fn.call(args))

    spec = ModelSpec(**{**base.__dict__, "init": init, "step": mx(base.step),
                        "actuators": mx(base.actuators)})
    fmu = build_fmu(spec, tmp_path / "ToyMX.fmu", cache_dir=cache)
    assert validate_fmu(str(fmu)) == []
    result = simulate_fmu(str(fmu), start_values={"x_ref": 1.0}, stop_time=0.2, output_interval=0.01,
                          output=["x", "v", "force"])
    got = np.column_stack([result["x"], result["v"], result["force"]])
    np.testing.assert_allclose(got, reference(base, {}, 1.0, [0.01] * 20), rtol=0, atol=1e-12)


def test_rebuild_is_reproducible_and_hits_the_cache(
    spec: ModelSpec, fmu: Path, cache: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.INFO, logger="uavform.plant.fmu_build"):
        again = build_fmu(toy_spec(), tmp_path / "again.fmu", cache_dir=cache)
    assert any("cache hit" in r.getMessage() for r in caplog.records)
    assert not any("cache miss" in r.getMessage() for r in caplog.records)
    assert fmu_sha256(again) == fmu_sha256(fmu)

    # a fresh cache compiles again and still produces the identical file
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="uavform.plant.fmu_build"):
        fresh = build_fmu(toy_spec(), tmp_path / "fresh.fmu", cache_dir=tmp_path / "other-cache")
    assert any("cache miss" in r.getMessage() for r in caplog.records)
    assert not any(r.levelno >= logging.WARNING for r in caplog.records)  # wrapper compiles cleanly
    assert fmu_sha256(fresh) == fmu_sha256(fmu)
    assert generate_sources(toy_spec()) == generate_sources(spec)
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave nothing behind
    mask = os.umask(0o022)
    os.umask(mask)
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o666 & ~mask  # usual permissions, not mkstemp's 0600


def test_missing_compiler_raises_one_line_error(spec: ModelSpec, tmp_path: Path) -> None:
    with pytest.raises(NoCompilerError) as info:
        build_fmu(spec, tmp_path / "x.fmu", cache_dir=tmp_path / "cache", cc="/nonexistent/cc")
    assert str(info.value) == ("no C compiler found: the cc argument = '/nonexistent/cc' is not a program; "
                               "set CC or install gcc or clang")
    assert isinstance(info.value, BuildHostError) and isinstance(info.value, FmuBuildError)
    assert not (tmp_path / "x.fmu").exists() and not (tmp_path / "cache").exists()


def test_cc_naming_a_missing_program(spec: ModelSpec, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    missing = tmp_path / "no-such-cc"
    monkeypatch.setenv("CC", str(missing))
    with pytest.raises(NoCompilerError) as info:
        build_fmu(spec, tmp_path / "x.fmu", cache_dir=tmp_path / "cache")
    assert str(info.value) == f"no C compiler found: CC = '{missing}' is not a program; set CC or install gcc or clang"


def test_cc_that_is_not_a_compiler(spec: ModelSpec, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """CC=false: the program exists but answers --version with exit 1."""
    monkeypatch.setenv("CC", "false")
    with pytest.raises(NoCompilerError) as info:
        build_fmu(spec, tmp_path / "x.fmu", cache_dir=tmp_path / "cache")
    assert str(info.value) == ("C compiler 'false' does not work: `false --version` failed (exit 1); "
                               "set CC or install gcc or clang")
    assert not (tmp_path / "cache").exists()


def test_no_compiler_on_path(spec: ModelSpec, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty directory: no cc, gcc or clang
    with pytest.raises(NoCompilerError) as info:
        build_fmu(spec, tmp_path / "x.fmu", cache_dir=tmp_path / "cache")
    assert str(info.value) == ("no C compiler found: none of cc, gcc, clang is on PATH; "
                               "set CC or install gcc or clang")


@pytest.mark.parametrize(("system", "machine", "name", "suffix", "link"), [
    ("Linux", "x86_64", "linux64", ".so", "-shared"),
    ("Linux", "aarch64", "linux64", ".so", "-shared"),
    ("Darwin", "arm64", "darwin64", ".dylib", "-dynamiclib"),
    ("Darwin", "x86_64", "darwin64", ".dylib", "-dynamiclib"),
])
def test_select_platform(system: str, machine: str, name: str, suffix: str, link: str) -> None:
    platform = select_platform(system, machine, 64)
    assert (platform.name, platform.library_suffix) == (name, suffix)
    assert link in platform.cflags and "-fvisibility=hidden" in platform.cflags and "-lm" in platform.ldflags
    assert ("-Wl,--build-id=none" in platform.ldflags) == (name == "linux64")  # GNU ld only


@pytest.mark.parametrize(("system", "machine", "bits", "label"), [
    ("Windows", "AMD64", 64, "Windows AMD64 (win64)"),
    ("Linux", "i686", 32, "Linux i686 (linux32)"),
    ("FreeBSD", "amd64", 64, "FreeBSD amd64 (64-bit)"),
])
def test_unsupported_platform_is_one_line(system: str, machine: str, bits: int, label: str) -> None:
    with pytest.raises(UnsupportedPlatformError) as info:
        select_platform(system, machine, bits)
    assert str(info.value) == f"platform {label} is not supported: uavform builds FMUs for linux64, darwin64"
    assert isinstance(info.value, BuildHostError)
    with pytest.raises(ValueError, match="pointer_bits must be 32 or 64, got 16"):
        select_platform(system, machine, 16)


def test_binary_for_the_host_platform(fmu: Path) -> None:
    """The host's platform folder and library suffix are those FMPy looks for."""
    host = host_platform()
    assert (host.name, host.library_suffix) == (fmpy.platform, fmpy.sharedLibraryExtension)
    with zipfile.ZipFile(fmu) as zf:
        binaries = [i for i in zf.infolist() if i.filename.startswith("binaries/")]
    assert [i.filename for i in binaries] == [f"binaries/{host.name}/ToyMass{host.library_suffix}"]
    assert stat.S_IMODE(binaries[0].external_attr >> 16) == 0o755


def test_compile_error_reports_first_error_line(spec: ModelSpec, tmp_path: Path) -> None:
    fake_cc = tmp_path / "fake-cc"
    fake_cc.write_text(
        "#!/bin/sh\n"
        'if [ "$1" = "--version" ]; then echo "fake-cc 1.0"; exit 0; fi\n'
        'echo "fmi2_cosimulation.c:1:1: error: something is wrong" >&2\n'
        'echo "second line" >&2\n'
        "exit 1\n"
    )
    fake_cc.chmod(0o755)
    with pytest.raises(FmuBuildError, match=r"fmi2_cosimulation\.c:1:1: error: something is wrong$"):
        build_fmu(spec, tmp_path / "x.fmu", cache_dir=tmp_path / "cache", cc=str(fake_cc))


def test_spec_validation() -> None:
    base = toy_spec()
    fields = dict(base.__dict__)
    with pytest.raises(ValueError, match="C identifier"):
        ModelSpec(**{**fields, "model_identifier": "Toy-Mass"})
    with pytest.raises(ValueError, match="more than once"):
        ModelSpec(**{**fields, "inputs": (Variable("x", "dup", "m", start=0.0),)})
    with pytest.raises(ValueError, match="index 2 is out of range"):
        ModelSpec(**{**fields, "outputs": (Variable("q", "q", "m", source="state", index=2),)})
    with pytest.raises(ValueError, match="source must be"):
        ModelSpec(**{**fields, "outputs": (Variable("q", "q", "m"),)})
    with pytest.raises(ValueError, match="needs a start value"):
        ModelSpec(**{**fields, "parameters": base.parameters[:3] + (Variable("x0", "x0", "m"),)})
    with pytest.raises(ValueError, match="start = 0 is out of range"):
        bad_mass = Variable("mass", "mass", "kg", start=0.0, min=0.0, min_exclusive=True)
        ModelSpec(**{**fields, "parameters": (bad_mass,) + base.parameters[1:]})
    with pytest.raises(ValueError, match=r"input 2 \(p\) has 4 entries, expected 3"):
        p = ca.SX.sym("p", 3)
        ModelSpec(**{**fields, "init": ca.Function("init", [p], [ca.vertcat(p[0], 0)])})
    with pytest.raises(ValueError, match="x_next"):
        x, u, p, dt = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 4), ca.SX.sym("dt")
        ModelSpec(**{**fields, "step": ca.Function("step", [x, u, p, dt], [x[0], u])})
    for field in METADATA:
        with pytest.raises(ValueError, match=f"{field} must be a string without control characters, got 3"):
            ModelSpec(**{**fields, field: 3})
    with pytest.raises(ValueError, match="author must be a string without control characters"):
        ModelSpec(**{**fields, "author": "a\nb"})
    assert (base.n_x, base.n_u, base.n_p, base.n_act) == (2, 1, 4, 1)


def test_step_size_bound_is_inclusive(unzipdir: str, spec: ModelSpec, fmi2_log) -> None:
    """1e6 inner steps per fmi2DoStep (1000 s at 1 kHz) are taken; one more inner step is not."""
    vr = value_references(spec)
    slave = make_slave(unzipdir, "bound", fmi2_log)
    try:
        initialize(slave, vr, {}, x_ref=1.0)
        with pytest.raises(FMICallException):
            slave.doStep(0.0, 1000.001)
        assert any("at most 1000000 inner steps" in m for _, _, m in fmi2_log.messages)
        slave.doStep(0.0, 1000.0)
        assert slave.getRealStatus(2) == 1000.0  # fmi2LastSuccessfulTime
        assert slave.getReal([vr["x"]])[0] == pytest.approx(1.0, abs=1e-9)  # long settled at x_ref
    finally:
        slave.terminate()
        slave.freeInstance()


def test_ordered_pairs_are_validated() -> None:
    fields = dict(toy_spec().__dict__)
    assert toy_spec().ordered_pairs == ()  # a model without pairs needs no change
    assert ModelSpec(**{**fields, "ordered_pairs": (("kd", "kp"),)}).ordered_pairs == (("kd", "kp"),)
    with pytest.raises(ValueError, match="ordered pair .*'k_p'.* is not a parameter"):
        ModelSpec(**{**fields, "ordered_pairs": (("kd", "k_p"),)})
    with pytest.raises(ValueError, match="ordered pair .* names 'kp' twice"):
        ModelSpec(**{**fields, "ordered_pairs": (("kp", "kp"),)})
    with pytest.raises(ValueError, match="ordered pair .*'x_ref'.* is not a parameter"):
        ModelSpec(**{**fields, "ordered_pairs": (("x_ref", "kp"),)})
