"""The one-line ScenarioError of a scenario that must be rejected (shared by the scenario tests)."""

from __future__ import annotations

from pathlib import Path

import pytest

from uavform.orchestrator.scenario import ScenarioError, load_scenario


def error_of(path: Path | None, overrides: dict[str, str] | None = None) -> str:
    """The message of the ScenarioError that loading ``path`` with ``overrides`` raises; it
    must be one line."""
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, overrides)
    message = str(info.value)
    assert "\n" not in message
    return message
