"""Fixtures of the orchestrator tests."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from uavform.orchestrator.scenario import ScenarioError, load_scenario


@pytest.fixture(scope="session")
def error_of() -> Callable[..., str]:
    """``error_of(path, overrides=None)``: the message of the ScenarioError that loading ``path``
    (None: the bundled paper scenario) with ``overrides`` raises; it must be one line."""

    def message_of(path: Path | None, overrides: dict[str, str] | None = None) -> str:
        with pytest.raises(ScenarioError) as info:
            load_scenario(path, overrides)
        message = str(info.value)
        assert "\n" not in message
        return message

    return message_of
