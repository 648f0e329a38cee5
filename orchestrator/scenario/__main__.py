"""``python -m uavform.orchestrator.scenario``: rewrite the generated [plant] table of docs/scenario.md."""

from uavform.orchestrator.scenario.docs import update_plant_docs

update_plant_docs()
