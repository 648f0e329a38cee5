"""The figures of a finished sweep, with the delay prediction drawn in when a delay is swept.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from uavform.atomic_files import write_text_atomically
from uavform.orchestrator.runs.figure_formats import DEFAULT_FIGURE_FORMAT, checked_figure_format
from uavform.orchestrator.scenario import load_scenario
from uavform.orchestrator.sweeps.plan import SweepPlan
from uavform.orchestrator.sweeps.spec import is_delay_key

log = logging.getLogger(__name__)

def sweep_prediction(plan: SweepPlan) -> Path | None:
    """When a delay is swept (:func:`~uavform.orchestrator.sweeps.spec.is_delay_key`), the
    prediction for the scenario of the sweep's first point, the delay margins of the ideal and
    the measured plant and the steady lag per second of delay (``uavform margin``), into
    ``prediction.json`` (its path; None when no delay is swept). Link impairments do not enter
    the prediction; another swept key that does (gains, the plant) is taken at its first value.
    A prediction that cannot be made (e.g. an infeasible synthesis) is logged and left out."""
    from uavform.orchestrator.analysis import PREDICTION_FILE
    from uavform.orchestrator.analysis.margin_report import margin_report

    if not any(is_delay_key(key) for axis in plan.spec.axes for key in axis.keys):
        return None
    try:
        first = load_scenario(plan.source, plan.overrides_of(plan.points[0]))
        report = margin_report(first, ("ideal", "measured"))
    except Exception as exc:  # noqa: BLE001 - the figures do without the prediction
        log.warning("%s: no delay prediction for the figures: %s", plan.directory, exc)
        return None
    path = plan.directory / PREDICTION_FILE
    write_text_atomically(path, json.dumps(report.prediction(), indent=2, sort_keys=True) + "\n")
    return path


def sweep_figures(plan: SweepPlan, figure_format: str = DEFAULT_FIGURE_FORMAT) -> list[Path]:
    """The sweep's figures (:func:`uavform.orchestrator.analysis.plots.plot_sweep`) in
    ``figure_format`` (png, pdf or svg), after it ran, with the delay prediction of
    :func:`sweep_prediction` drawn in."""
    from uavform.orchestrator.analysis.plots import plot_sweep

    figure_format = checked_figure_format(figure_format)
    sweep_prediction(plan)
    return plot_sweep(plan.directory, figure_format=figure_format)
