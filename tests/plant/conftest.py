"""Fixtures of the plant tests (the tilt-rotor FMU itself is the suite's ``tiltrotor_fmu`` and
``tiltrotor_fmu_path``, tests/conftest.py)."""

from __future__ import annotations

import pytest
from fmpy import calloc, free
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Error,
)


class Fmi2Log:
    """FMI 2.0 callbacks for FMPy's low-level ``FMU2Slave.instantiate(callbacks=...)`` whose
    logger keeps every (status, category, message) the FMU sends."""

    def __init__(self) -> None:
        self.messages: list[tuple[int, str, str]] = []
        self._logger = fmi2CallbackLoggerTYPE(self._log)  # keep a reference: C holds a pointer
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)

    def _log(self, env, instance_name, status, category, message) -> None:  # noqa: ANN001
        self.messages.append((status, (category or b"").decode(), (message or b"").decode()))

    def errors(self) -> list[str]:
        """The messages sent with status fmi2Error."""
        return [m for s, _, m in self.messages if s == fmi2Error]


@pytest.fixture
def fmi2_log() -> Fmi2Log:
    """Fresh FMI 2.0 callbacks whose logger keeps the FMU's messages (``.callbacks``,
    ``.messages``: (status, category, message), ``.errors()``)."""
    return Fmi2Log()
