"""``python -m uavform.orchestrator.runs``: rewrite the generated column tables of docs/results.md."""

from uavform.orchestrator.runs.fields import update_results_docs

update_results_docs()
