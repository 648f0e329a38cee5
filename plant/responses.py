"""The plant acceleration responses by name, and the grid they are measured on.

Plain constants, no numpy: the command line's parser reads them at ``--help`` time.
:mod:`uavform.plant.frequency_response` measures describing functions on :data:`AMPLITUDES`
x :data:`FREQUENCIES` (the acceptance table); :mod:`uavform.orchestrator.analysis.margin_report`
predicts the delay margin for each of :data:`PLANT_RESPONSES`.
"""

from __future__ import annotations

__all__ = ["AMPLITUDES", "FREQUENCIES", "MEASUREMENT_AMPLITUDE", "PLANT_RESPONSES"]

#: Command amplitudes of the acceptance table, m/s^2.
AMPLITUDES: tuple[float, ...] = (0.05, 0.2, 1.0, 2.0)
#: Frequencies of the acceptance table, rad/s (0.1 to 20, the formation loop's crossover).
FREQUENCIES: tuple[float, ...] = (0.1, 0.3, 1.0, 3.0, 6.0, 10.0, 15.0, 20.0)
#: The plant acceleration responses a delay-margin report can use, in the order they are
#: reported: ``ideal`` (the double integrator), ``model`` (the linear prediction of the inner
#: loops), ``measured`` (describing functions measured on the FMU).
PLANT_RESPONSES: tuple[str, ...] = ("ideal", "model", "measured")
#: Command amplitude of the measured describing functions, m/s^2: the smallest of the
#: acceptance table (0.05), a small-signal measurement.
MEASUREMENT_AMPLITUDE: float = AMPLITUDES[0]
