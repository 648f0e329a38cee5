"""Drive one instance of a plant FMU by variable name (FMPy's FMI 2.0 Co-Simulation API).

``PlantInstance`` is the thin layer that the FMU checks, the benchmarks and the co-simulation
master use: it extracts the FMU once, instantiates it with a logger that keeps the FMU's
messages, sets parameters and inputs by name, steps, and reads outputs by name. Units and
frames are those of the FMU's model description (ENU world frame, SI units).
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import shutil
import stat
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

__all__ = ["ExtractedFMU", "PlantError", "PlantInstance"]

log = logging.getLogger(__name__)

_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]
_WARNING = 1  # fmi2Warning: a larger status is a failure (FMPy's rule too)

# The per-step calls (fmi2GetReal, fmi2SetReal, fmi2DoStep) go through raw ctypes with buffers
# preallocated once per list of names: FMPy's getReal builds two ctypes arrays and a list per
# call and goes through its call-logging wrapper, 7.3 us for 24 values against 1.4 us this way
# (measured for issue 12). Loading, instantiation and initialization stay FMPy's.
_GET_REAL = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t,
                             ctypes.POINTER(ctypes.c_double))
_DO_STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)


class PlantError(RuntimeError):
    """The FMU refused a call; the message is the FMU's own (from its logger) when it sent one."""


#: Largest modelDescription.xml read, bytes (the tilt-rotor's is about 30 kB).
_MAX_MODEL_DESCRIPTION_BYTES = 16 << 20


def _one_line(exc: BaseException) -> str:
    """A one-line summary of ``exc``: FMPy's schema errors come as a header line and one
    ``- ERROR (line l, column c): ...`` line per problem; keep the first problem."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    if not lines:
        return type(exc).__name__
    problems = [ln.lstrip("- ") for ln in lines[1:] if ln.startswith("- ")]
    text = problems[0] if problems and lines[0].endswith(":") else lines[0]
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return (text if len(text) <= 300 else f"{text[:297]}...") + more


def _check_fmu_file(path: Path) -> Any:
    """FMPy's model description of the FMU at ``path``, after checking that ``path`` is a
    regular file holding an FMI 2.0 Co-Simulation FMU with a binary for this platform;
    ValueError (one line: ``<path>: <problem>``) otherwise. The checks come before FMPy reads the
    file, since FMPy's own errors for a zip that is not an FMU are not messages (``'NoneType'
    object has no attribute 'startswith'``). The file is opened non-blocking, so that a FIFO
    cannot hang the open."""
    from fmpy import platform, sharedLibraryExtension

    def fail(problem: str) -> ValueError:
        return ValueError(f"{path}: {problem}")

    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        raise fail(f"cannot open: {getattr(exc, 'strerror', None) or exc}") from None
    with contextlib.ExitStack() as stack:
        stack.callback(os.close, fd)
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise fail("is a directory, not an FMU file")
        if not stat.S_ISREG(info.st_mode):
            raise fail("not a regular file (a FIFO, socket or device), not an FMU file")
        if info.st_size == 0:
            raise fail("not an FMU: the file is empty (an FMU is a zip archive)")
        fh = stack.enter_context(os.fdopen(os.dup(fd), "rb"))
        try:
            archive = stack.enter_context(zipfile.ZipFile(fh))
            names = set(archive.namelist())
        except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
            raise fail(f"not an FMU: not a zip archive ({_one_line(exc)})") from None
        if "modelDescription.xml" not in names:
            raise fail("not an FMU: the zip archive has no modelDescription.xml at its root")
        entry = archive.getinfo("modelDescription.xml")
        if entry.file_size > _MAX_MODEL_DESCRIPTION_BYTES:
            raise fail(f"modelDescription.xml is {entry.file_size} bytes, more than "
                       f"{_MAX_MODEL_DESCRIPTION_BYTES >> 20} MiB")
        try:
            xml = archive.read(entry)
        except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as exc:
            raise fail(f"modelDescription.xml cannot be read from the archive: {_one_line(exc)}") from None
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise fail(f"modelDescription.xml is not well-formed XML: {exc}") from None
    if root.tag != "fmiModelDescription":
        raise fail(f"modelDescription.xml has the root element <{root.tag}>, not "
                   f"<fmiModelDescription>")
    version = root.get("fmiVersion")
    if version != "2.0":
        got = "no fmiVersion" if version is None else f"fmiVersion {version!r}"
        raise fail(f"modelDescription.xml declares {got}; uavform drives FMI 2.0 (fmiVersion "
                   f"\"2.0\") Co-Simulation FMUs")
    co_simulation = root.find("CoSimulation")
    if co_simulation is None:
        raise fail("not a Co-Simulation FMU (modelDescription.xml has no <CoSimulation> element)")
    try:
        description = read_model_description(str(path))  # with FMPy's schema validation
    except Exception as exc:  # noqa: BLE001 - FMPy raises many kinds for a bad description
        raise fail(f"modelDescription.xml is invalid: {_one_line(exc)}") from None
    binary = f"binaries/{platform}/{co_simulation.get('modelIdentifier')}{sharedLibraryExtension}"
    if binary not in names:
        raise fail(f"has no binary {binary} for this platform ({platform})")
    return description


class ExtractedFMU:
    """An FMU unzipped once into a temporary directory; instances share it."""

    def __init__(self, path: str | Path, unzip_in: Path | None = None) -> None:
        """Check and extract the FMU at ``path`` into a new directory of ``unzip_in`` (default:
        the system's temporary directory). ValueError with a one-line message
        ``<path>: <problem>`` when it is not a readable FMI 2.0 Co-Simulation FMU for this
        platform (a directory, a FIFO, an empty or non-zip file, no or a malformed
        modelDescription.xml, no binary); nothing is left behind then."""
        self.path = Path(path)
        self.model_description = _check_fmu_file(self.path)
        directory = tempfile.mkdtemp(prefix="uavform-fmu-", dir=unzip_in)
        try:
            self.directory = Path(extract(str(self.path), unzipdir=directory))
            self.vr = {v.name: v.valueReference for v in self.model_description.modelVariables}
            self.start = {v.name: float(v.start) for v in self.model_description.modelVariables
                          if v.start is not None and v.type == "Real"}
        except Exception as exc:  # noqa: BLE001 - extraction or a start value FMPy let through
            shutil.rmtree(directory, ignore_errors=True)
            raise ValueError(f"{self.path}: cannot be extracted or read: {_one_line(exc)}") from None

    def close(self) -> None:
        """Remove the extracted files."""
        shutil.rmtree(self.directory, ignore_errors=True)

    def __enter__(self) -> ExtractedFMU:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class PlantInstance:
    """One FMU instance, initialized with ``parameters`` (name -> SI value).

    ``messages`` collects ``(status, message)`` pairs the FMU sent to its logger.
    """

    def __init__(self, fmu: ExtractedFMU, name: str = "uav", parameters: Mapping[str, float] | None = None,
                 inputs: Mapping[str, float] | None = None) -> None:
        self.fmu = fmu
        self._vr_cache: dict[tuple[str, ...], list[int]] = {}
        self._reads: dict[tuple[str, ...], tuple[Any, int, np.ndarray, Any]] = {}
        self._writes: dict[tuple[str, ...], tuple[Any, int, Any]] = {}
        self.messages: list[tuple[str, str]] = []
        md = fmu.model_description
        self._slave = FMU2Slave(guid=md.guid, unzipDirectory=str(fmu.directory),
                                modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self._callbacks.freeMemory = defaultCallbacks.freeMemory
        # The project's FMUs send fully formatted messages, so a plain ctypes logger suffices
        # (FMPy's logger proxy keeps one global callback and must not be used per instance).
        self._slave.instantiate(callbacks=self._callbacks, loggingOn=False)
        dll = self._slave.dll
        self._component = self._slave.component
        self._get_real = _GET_REAL(("fmi2GetReal", dll))
        self._set_real = _GET_REAL(("fmi2SetReal", dll))  # the same signature
        self._do_step = _DO_STEP(("fmi2DoStep", dll))
        self.time = 0.0
        self._slave.setupExperiment(startTime=0.0)
        self._slave.enterInitializationMode()
        try:
            self.set({**(parameters or {}), **(inputs or {})})
            self._slave.exitInitializationMode()
        except Exception as exc:
            self._slave.freeInstance()
            raise PlantError(self.last_error(default=str(exc))) from None

    def _log(self, env, instance, status, category, message) -> None:  # noqa: ANN001 - ctypes callback
        text = message.decode("utf-8", "replace") if message else ""
        self.messages.append((_STATUS[status] if 0 <= status < len(_STATUS) else str(status), text))

    def last_error(self, default: str = "") -> str:
        """The FMU's most recent ERROR or FATAL message (``default`` if none)."""
        for status, text in reversed(self.messages):
            if status in ("ERROR", "FATAL"):
                return text
        return default

    def vrs(self, names: Sequence[str]) -> list[int]:
        """Value references of ``names`` (KeyError naming an unknown variable); resolved once
        per list of names, since the master asks for the same ones every step."""
        key = tuple(names)
        refs = self._vr_cache.get(key)
        if refs is None:
            try:
                refs = self._vr_cache[key] = [self.fmu.vr[n] for n in key]
            except KeyError as exc:
                raise KeyError(f"the FMU has no variable {exc.args[0]!r}") from None
        return refs

    def _failed(self, function: str, status: int) -> PlantError:
        """The error for an FMI call that returned ``status`` > fmi2Warning: the FMU's own
        message when it sent one, else the call and its status."""
        label = _STATUS[status].lower() if 0 <= status < len(_STATUS) else "illegal return code"
        return PlantError(self.last_error(default=f"{function} failed with status {status} ({label})."))

    def set(self, values: Mapping[str, float]) -> None:
        """Set real variables by name (parameters before initialization, inputs any time)."""
        if not values:
            return
        key = tuple(values)
        write = self._writes.get(key)
        if write is None:
            refs = self.vrs(key)
            write = self._writes[key] = ((ctypes.c_uint * len(refs))(*refs), len(refs),
                                         (ctypes.c_double * len(refs))())
        vr, count, buffer = write
        buffer[:] = [float(v) for v in values.values()]
        status = self._set_real(self._component, vr, count, buffer)
        if status > _WARNING:
            raise self._failed("fmi2SetReal", status)

    def get(self, names: Sequence[str]) -> np.ndarray:
        """Current values of the named real variables (a new array)."""
        key = names if type(names) is tuple else tuple(names)
        read = self._reads.get(key)
        if read is None:
            refs = self.vrs(key)
            out = np.zeros(len(refs))
            read = self._reads[key] = ((ctypes.c_uint * len(refs))(*refs), len(refs), out,
                                       out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        vr, count, out, pointer = read
        status = self._get_real(self._component, vr, count, pointer)
        if status > _WARNING:
            raise self._failed("fmi2GetReal", status)
        return out.copy()

    def output_reader(self, names: Sequence[str], out: np.ndarray) -> Callable[[], None]:
        """A call that reads the named real variables into ``out`` (a C-contiguous float64
        array of ``len(names)`` values, e.g. one row of a preallocated table), bound once: the
        master reads every UAV's outputs every step without a new array or a name lookup."""
        return self._bound(self._get_real, "fmi2GetReal", names, out)

    def input_writer(self, names: Sequence[str], values: np.ndarray) -> Callable[[], None]:
        """A call that sets the named real variables to the current ``values`` (a C-contiguous
        float64 array of ``len(names)`` values, read at each call), bound once."""
        return self._bound(self._set_real, "fmi2SetReal", names, values)

    def _bound(self, function: Any, label: str, names: Sequence[str], array: np.ndarray) -> Callable[[], None]:
        """``function`` (fmi2GetReal or fmi2SetReal) on ``names`` and ``array``, as a call."""
        vr, count, pointer = self._bind(names, array)
        component, failed = self._component, self._failed

        def call() -> None:
            status = function(component, vr, count, pointer)
            if status > _WARNING:
                raise failed(label, status)

        return call

    def _bind(self, names: Sequence[str], array: np.ndarray) -> tuple[Any, int, Any]:
        """(value references, count, pointer to ``array``'s data) for a bound call; ValueError
        unless ``array`` is a C-contiguous float64 array of one value per name."""
        refs = self.vrs(names)
        if (not isinstance(array, np.ndarray) or array.dtype != np.float64 or array.shape != (len(refs),)
                or not array.flags.c_contiguous):
            raise ValueError(f"expected a C-contiguous float64 array of shape ({len(refs)},), got "
                             f"{getattr(array, 'dtype', type(array).__name__)} {getattr(array, 'shape', '')}")
        return (ctypes.c_uint * len(refs))(*refs), len(refs), array.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def step(self, h: float) -> None:
        """Advance by one communication step of ``h`` seconds; :class:`PlantError` with the FMU's
        own message when it refuses (for example a state that became non-finite)."""
        status = self._do_step(self._component, self.time, h, 1)  # noSetFMUStatePriorToCurrentPoint
        if status > _WARNING:
            raise self._failed("fmi2DoStep", status)
        self.time += h

    def reset(self, parameters: Mapping[str, float] | None = None) -> None:
        """fmi2Reset and initialize again (time back to 0)."""
        self._slave.reset()
        self.time = 0.0
        self._slave.setupExperiment(startTime=0.0)
        self._slave.enterInitializationMode()
        if parameters:
            self.set(parameters)
        self._slave.exitInitializationMode()

    def close(self) -> None:
        """Terminate and free the instance."""
        try:
            self._slave.terminate()
        finally:
            self._slave.freeInstance()
