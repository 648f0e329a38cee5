"""Bad FMU input (issue 9): ``uavform check-fmu`` on files that are not FMUs, and the FMI 2.0 C
layer (plant/c/fmi2_cosimulation.c) on arguments and states it must refuse. The C layer is
driven through FMPy's low-level FMU2Slave on the real tilt-rotor FMU built by the project (the
suite's ``tiltrotor_fmu_path`` and ``tiltrotor_fmu`` fixtures)."""

from __future__ import annotations

import math
import os
import re
import struct
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2Error

from uavform.plant.fmu_build import value_references
from uavform.plant.fmu_toolchain import host_platform
from uavform.plant.tiltrotor_fmu import tiltrotor_spec

FMI2_LAST_SUCCESSFUL_TIME = 2  # fmi2StatusKind
MODE_STEP_COMPLETE = 2  # instance_mode_t of fmi2_cosimulation.c
BINARY = f"binaries/{host_platform().name}/TiltRotorUAV{host_platform().library_suffix}"  # in the FMU


# --- C. check-fmu on files that are not FMUs ----------------------------------------------------


@pytest.fixture
def check_fmu(cli):
    """``uavform check-fmu PATH`` in this process: (exit code, stdout, stderr)."""
    return lambda path: cli("check-fmu", str(path))


def _zip(path: Path, entries: dict[str, bytes | str]) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    return path


def _replaced(fmu_path: Path, target: Path, name: str, data: bytes | None) -> Path:
    """A copy of the real FMU with entry ``name`` replaced by ``data`` (None: removed)."""
    with zipfile.ZipFile(fmu_path) as src, zipfile.ZipFile(target, "w") as dst:
        for info in src.infolist():
            if info.filename != name:
                dst.writestr(info, src.read(info))
        if data is not None:
            dst.writestr(name, data)
    return target


_MD = ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="{v}" '
       'modelName="x" guid="{{0}}"{extra}>{body}<ModelVariables/></fmiModelDescription>\n')


def _bad_files(tmp: Path, fmu_path: Path) -> dict[str, tuple[Path, list[str]]]:
    """name -> (path, fragments of the one-line error)."""
    real_md = zipfile.ZipFile(fmu_path).read("modelDescription.xml")
    (tmp / "a-directory.fmu").mkdir()
    os.mkfifo(tmp / "fifo.fmu")
    (tmp / "empty.fmu").write_bytes(b"")
    (tmp / "random.fmu").write_bytes(bytes((k * 97 + 13) % 256 for k in range(4096)))
    return {
        "directory": (tmp / "a-directory.fmu", ["is a directory"]),
        "fifo": (tmp / "fifo.fmu", ["not a regular file"]),
        "empty file": (tmp / "empty.fmu", ["the file is empty"]),
        "random binary": (tmp / "random.fmu", ["not a zip archive"]),
        "zip of something else": (_zip(tmp / "notes.zip", {"hello.txt": "hi"}),
                                  ["no modelDescription.xml"]),
        "zip without modelDescription.xml": (
            _replaced(fmu_path, tmp / "no-md.fmu", "modelDescription.xml", None),
            ["no modelDescription.xml"]),
        "wrong root element": (_zip(tmp / "root.fmu", {"modelDescription.xml": "<foo/>"}),
                               ["modelDescription.xml", "<foo>", "fmiModelDescription"]),
        "no fmiVersion": (_zip(tmp / "noversion.fmu", {"modelDescription.xml":
                                                       "<fmiModelDescription/>"}),
                          ["modelDescription.xml", "fmiVersion", "2.0"]),
        "FMI 3.0": (_zip(tmp / "fmi3.fmu", {"modelDescription.xml": _MD.format(
            v="3.0", extra="", body='<CoSimulation modelIdentifier="x"/>')}),
            ["fmiVersion", "3.0", "2.0"]),
        "Model Exchange only": (_zip(tmp / "me.fmu", {"modelDescription.xml": _MD.format(
            v="2.0", extra="", body='<ModelExchange modelIdentifier="x"/>')}),
            ["not a Co-Simulation FMU"]),
        "truncated modelDescription.xml": (
            _replaced(fmu_path, tmp / "truncated.fmu", "modelDescription.xml", real_md[:300]),
            ["modelDescription.xml is not well-formed XML", "line"]),
        "schema-invalid modelDescription.xml": (
            _replaced(fmu_path, tmp / "invalid.fmu", "modelDescription.xml",
                      real_md.replace(b'valueReference="0"', b'valueReference="zero"', 1)),
            ["modelDescription.xml is invalid", "valueReference"]),
        "no binary": (
            _replaced(fmu_path, tmp / "nobinary.fmu", BINARY, None),
            [BINARY]),
    }


def test_check_fmu_on_files_that_are_not_fmus(tmp_path: Path, tiltrotor_fmu_path: Path, check_fmu) -> None:
    for case, (path, fragments) in _bad_files(tmp_path, tiltrotor_fmu_path).items():
        code, stdout, stderr = check_fmu(path)
        lines = stderr.strip().splitlines()
        assert code == 2, (case, stderr)
        assert stdout == "" and len(lines) == 1, (case, stderr)
        assert lines[0].startswith(f"uavform: error: {path}: "), (case, lines[0])
        for fragment in fragments:
            assert fragment in lines[0], (case, lines[0])


def test_extracted_fmu_raises_value_error_and_leaves_no_directory(tmp_path: Path, tiltrotor_fmu_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    import tempfile

    from uavform.plant.fmu_runner import ExtractedFMU

    # A temporary directory of this test's own: other tests (another pytest-xdist worker) extract
    # FMUs into the shared one at the same time.
    own = tmp_path / "tmp"
    own.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(own))
    bad = _replaced(tiltrotor_fmu_path, tmp_path / "nobinary.fmu", BINARY, None)
    with pytest.raises(ValueError, match=re.escape(BINARY)):
        ExtractedFMU(bad)
    assert list(own.iterdir()) == []


# --- D. the C layer -----------------------------------------------------------------------------


@pytest.fixture
def slave(tiltrotor_fmu, fmi2_log):
    """An instance of the tilt-rotor FMU (not yet initialized) and its logger (``fmi2_log``)."""
    unzipdir = str(tiltrotor_fmu.directory)
    md = read_model_description(unzipdir)
    instance = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                         modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bad-input")
    instance.instantiate(callbacks=fmi2_log.callbacks)
    yield instance, fmi2_log
    instance.freeInstance()


def _initialize(instance: FMU2Slave, start: float = 0.0, **parameters: float) -> None:
    vr = value_references(tiltrotor_spec())
    instance.setupExperiment(startTime=start)
    instance.enterInitializationMode()
    if parameters:
        instance.setReal([vr[k] for k in parameters], list(parameters.values()))
    instance.exitInitializationMode()


def _outputs(instance: FMU2Slave) -> list[float]:
    vr = value_references(tiltrotor_spec())
    return instance.getReal([vr[o.name] for o in tiltrotor_spec().outputs])


@pytest.mark.parametrize("h", [1e19, 1000.001, 0.0, -0.01, math.nan, math.inf])
def test_do_step_refuses_bad_step_sizes(slave, h: float) -> None:
    instance, logged = slave
    _initialize(instance)
    before = _outputs(instance)
    with pytest.raises(FMICallException) as info:
        instance.doStep(currentCommunicationPoint=0.0, communicationStepSize=h)
    assert info.value.status == fmi2Error
    assert any("communicationStepSize" in m for m in logged.errors()), logged.messages
    assert _outputs(instance) == before  # nothing was integrated
    assert instance.getRealStatus(FMI2_LAST_SUCCESSFUL_TIME) == 0.0
    instance.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)  # still usable


def test_do_step_bound_is_logged_with_its_reason(slave) -> None:
    instance, logged = slave
    _initialize(instance)
    with pytest.raises(FMICallException):
        instance.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e19)
    assert any("at most 1000000 inner steps" in m and "1000 s" in m for m in logged.errors()), \
        logged.messages


def test_do_step_refuses_a_communication_point_off_the_fmu_time(slave) -> None:
    instance, logged = slave
    _initialize(instance)
    with pytest.raises(FMICallException):
        instance.doStep(currentCommunicationPoint=0.5, communicationStepSize=0.01)
    assert any("does not match the FMU time" in m for m in logged.errors()), logged.messages


def test_do_step_refuses_a_step_below_the_time_resolution(slave) -> None:
    instance, logged = slave
    _initialize(instance, start=1e17)  # doubles there are 16 s apart: t + 0.01 == t
    before = _outputs(instance)
    with pytest.raises(FMICallException):
        instance.doStep(currentCommunicationPoint=1e17, communicationStepSize=0.01)
    assert any("resolution" in m for m in logged.errors()), logged.messages
    assert _outputs(instance) == before


def test_inverted_force_limits_are_refused_at_initialization(slave) -> None:
    instance, logged = slave
    with pytest.raises(FMICallException) as info:
        _initialize(instance, f_min=15.0, f_max=10.0)
    assert info.value.status == fmi2Error
    assert any("f_min = 15 must be <= f_max = 10" in m for m in logged.errors()), logged.messages


def test_equal_force_limits_are_a_valid_clamp(slave) -> None:
    instance, _ = slave
    _initialize(instance, f_min=10.0, f_max=10.0)
    instance.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    vr = value_references(tiltrotor_spec())
    assert instance.getReal([vr["f1"], vr["f2"], vr["f3"], vr["f4"]]) == [10.0] * 4


def _state_layout(blob: bytes, t: float) -> int:
    """Offset of model_state_t in a serialized state: found by its first two fields, the time
    (double) and the mode (int, "step complete"), so the test does not hard-code the header."""
    marker = struct.pack("<di", t, MODE_STEP_COMPLETE)
    offset = blob.find(marker)
    assert offset > 0 and blob.find(marker, offset + 1) == -1
    return offset


def _tampered(blob: bytes, offset: int, fmt: str, value: object) -> bytes:
    data = bytearray(blob)
    struct.pack_into(fmt, data, offset, value)
    return bytes(data)


def test_deserialize_refuses_a_corrupt_state(slave) -> None:
    instance, logged = slave
    spec = tiltrotor_spec()
    _initialize(instance)
    for k in range(5):
        instance.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
    t = instance.getRealStatus(FMI2_LAST_SUCCESSFUL_TIME)
    state = instance.getFMUstate()
    blob = instance.serializeFMUstate(state)
    s = _state_layout(blob, t)  # model_state_t: time, mode, outputs_stale, x, u, p, act
    x0 = s + 16
    p0 = x0 + 8 * (spec.n_x + spec.n_u)
    mass = p0 + 8 * [v.name for v in spec.parameters].index("mass")
    f_min = p0 + 8 * [v.name for v in spec.parameters].index("f_min")
    cases = {
        "mode -5": (_tampered(blob, s + 8, "<i", -5), "mode"),
        "mode 10^6": (_tampered(blob, s + 8, "<i", 10**6), "mode"),
        "outputs_stale 7": (_tampered(blob, s + 12, "<i", 7), "outputs_stale"),
        "time nan": (_tampered(blob, s, "<d", math.nan), "time"),
        "time inf": (_tampered(blob, s, "<d", math.inf), "time"),
        "x[0] nan": (_tampered(blob, x0, "<d", math.nan), "x[0]"),
        "mass -1": (_tampered(blob, mass, "<d", -1.0), "mass"),
        "f_min > f_max": (_tampered(blob, f_min, "<d", 25.0), "f_min"),
        "header (version)": (_tampered(blob, 64, "<I", 0xDEADBEEF), "version"),
        "truncated": (blob[:-8], "bytes"),
        "GUID": (b"x" + blob[1:], "different FMU"),
    }
    for case, (bad, fragment) in cases.items():
        logged.messages.clear()
        with pytest.raises(FMICallException):
            instance.deSerializeFMUstate(bad)
        assert any(fragment in m for m in logged.errors()), (case, logged.messages)
    # the untouched state still round-trips, and the instance still steps from it
    restored = instance.deSerializeFMUstate(blob)
    instance.setFMUstate(restored)
    assert instance.getRealStatus(FMI2_LAST_SUCCESSFUL_TIME) == t
    instance.doStep(currentCommunicationPoint=t, communicationStepSize=0.01)
    instance.freeFMUstate(restored)
    instance.freeFMUstate(state)


def test_generated_config_declares_the_force_pair() -> None:
    from uavform.plant.fmu_build import generate_sources

    config = generate_sources(tiltrotor_spec())["sources/model_config.h"].decode()
    names = [v.name for v in tiltrotor_spec().parameters]
    assert "#define MODEL_N_ORDERED_PAIRS 1" in config
    assert f"/* f_min <= f_max */ {{{names.index('f_min')}, {names.index('f_max')}}}," in config

