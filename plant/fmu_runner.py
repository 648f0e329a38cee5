"""Drive one instance of a plant FMU by variable name (FMPy's FMI 2.0 Co-Simulation API).

``PlantInstance`` is the thin layer that the FMU checks, the benchmarks and the co-simulation
master use: it extracts the FMU once, instantiates it with a logger that keeps the FMU's
messages, sets parameters and inputs by name, steps, and reads outputs by name. Units and
frames are those of the FMU's model description (ENU world frame, SI units).
"""

from __future__ import annotations

import logging
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

__all__ = ["ExtractedFMU", "PlantError", "PlantInstance"]

log = logging.getLogger(__name__)

_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


class PlantError(RuntimeError):
    """The FMU refused a call; the message is the FMU's own (from its logger) when it sent one."""


class ExtractedFMU:
    """An FMU unzipped once into a temporary directory; instances share it."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.model_description = read_model_description(str(self.path))
        self.directory = Path(extract(str(self.path), unzipdir=tempfile.mkdtemp(prefix="uavform-fmu-")))
        self.vr = {v.name: v.valueReference for v in self.model_description.modelVariables}
        self.start = {v.name: float(v.start) for v in self.model_description.modelVariables
                      if v.start is not None and v.type == "Real"}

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

    def set(self, values: Mapping[str, float]) -> None:
        """Set real variables by name (parameters before initialization, inputs any time)."""
        if not values:
            return
        self._slave.setReal(self.vrs(list(values)), [float(v) for v in values.values()])

    def get(self, names: Sequence[str]) -> np.ndarray:
        """Current values of the named real variables."""
        return np.array(self._slave.getReal(self.vrs(names)))

    def step(self, h: float) -> None:
        """Advance by one communication step of ``h`` seconds; :class:`PlantError` with the FMU's
        own message when it refuses (for example a state that became non-finite)."""
        try:
            self._slave.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        except FMICallException as exc:
            raise PlantError(self.last_error(default=str(exc))) from None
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
