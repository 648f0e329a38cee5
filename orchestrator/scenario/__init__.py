"""Scenario files: loading and validating the TOML description of one formation run.

A scenario names the run's seed, the communication graph, the formation (groups and offsets),
the virtual leaders' trajectories, the actuator saturations, the plant's parameters
(``[plant]``, one key per entry of ``uavform.plant.tiltrotor.PARAMETERS``), the H-infinity synthesis
settings, the co-simulation with its starts and verdict (``[run]``) and the MAVLink network
(``[comms]``: rates, signing, stale policy, link impairments). Every key, its type, unit,
frame, default and allowed values is listed once, in :data:`SCHEMA`; ``docs/scenario.md``
documents the same table (a test checks that they agree; its ``[plant]`` rows are generated,
``python -m uavform.orchestrator.scenario`` rewrites them).

Positions and velocities are in metres and metres per second in the ENU world frame (x east,
y north, z up). UAV ids and leader numbers are 1-based, as in the paper. Indices in key paths
(``graph.edges[2].weight``) are 0-based, as in Python; where an array is per UAV or per leader
the message adds the id, e.g. ``formation.offsets[2] (UAV 3)``.

The formation shorthand ``graph.topology`` and ``formation.shape`` expands inside the same
validation (:mod:`.check_formation`) into the objects the explicit edges, theta and offsets give.

Every problem raises :class:`ScenarioError` with a one-line message
``<file>: <dotted.key>: <problem>, got <value>``.

Modules: :mod:`.schema` (the keys), :mod:`.bounds`, :mod:`.errors` (messages),
:mod:`.files` (bundled files, reading, :func:`load_scenario`, :class:`ScenarioVariants`: one text's
variants, a sweep's points), :mod:`.overrides` (``--set``),
:mod:`.validation` with :mod:`.checker` and the ``check_*`` rules of each table, :mod:`.model`
(the validated :class:`Scenario`) and :mod:`.docs` (the generated docs table).
"""

from uavform.orchestrator.scenario.bounds import MAX_NAME_LENGTH
from uavform.orchestrator.scenario.docs import SCENARIO_DOCS, plant_docs_table, update_plant_docs
from uavform.orchestrator.scenario.errors import ScenarioError
from uavform.orchestrator.scenario.files import (
    BUNDLED_DIR,
    PAPER_SCENARIO,
    ScenarioVariants,
    bundled_scenario,
    bundled_scenarios,
    load_scenario,
    resolve_scenario,
    scenario_from_text,
)
from uavform.orchestrator.scenario.model import (
    DEFAULT_START_SHIFT,
    INITIAL_SPREAD_STREAM,
    CommsSpec,
    DisturbanceSpec,
    RunSpec,
    SaturationSpec,
    Scenario,
    SynthesisSpec,
    WindSpec,
)
from uavform.orchestrator.scenario.schema import PLANT_KEYS, PLANT_SET_ELSEWHERE, SCHEMA, KeySpec

__all__ = [
    "BUNDLED_DIR",
    "DEFAULT_START_SHIFT",
    "INITIAL_SPREAD_STREAM",
    "MAX_NAME_LENGTH",
    "PAPER_SCENARIO",
    "PLANT_KEYS",
    "PLANT_SET_ELSEWHERE",
    "SCENARIO_DOCS",
    "SCHEMA",
    "CommsSpec",
    "DisturbanceSpec",
    "KeySpec",
    "RunSpec",
    "SaturationSpec",
    "Scenario",
    "ScenarioError",
    "ScenarioVariants",
    "SynthesisSpec",
    "WindSpec",
    "bundled_scenario",
    "bundled_scenarios",
    "load_scenario",
    "plant_docs_table",
    "resolve_scenario",
    "scenario_from_text",
    "update_plant_docs",
]
