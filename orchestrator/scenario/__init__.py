"""Scenario files: loading and validating the TOML description of one formation run."""

from uavform.orchestrator.scenario.schema import *  # noqa: F403
from uavform.orchestrator.scenario.schema import (  # noqa: F401
    MAX_NAME_LENGTH,
    SCENARIO_DOCS,
    plant_docs_table,
    update_plant_docs,
)
from uavform.orchestrator.scenario.schema import __all__  # noqa: F401
