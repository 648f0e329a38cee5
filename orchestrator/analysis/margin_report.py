"""The predicted delay margin and steady lag of a scenario (``uavform margin``).

For the scenario's graph and flight gains (:func:`uavform.orchestrator.cosim.gains.flight_gains`), with
one uniform delay on every received state (neighbour and leader) and the own state undelayed:

* the delay margin and its crossing frequency (:func:`uavform.controller.margin.delay_margin`)
  for each plant acceleration response asked for: ``ideal`` (the double integrator, P = 1),
  ``model`` (the linear prediction :func:`uavform.plant.frequency_response.linear_response`
  with the scenario's ``[plant]`` parameters and communication step) and ``measured``
  (describing functions measured on a real FMU with those parameters, interpolated);
* the steady lag each UAV accumulates per second of delay at its leader's velocity
  (:func:`uavform.controller.delay.steady_delay_lag`). It is the same for every plant
  response: in steady flight the command is zero, so only ``P(0) != 0`` matters.

The measurement (horizontal axes; taken on x, the y axis responds the same) is a small-signal
one by default (:data:`uavform.plant.responses.MEASUREMENT_AMPLITUDE`): the onset of an
oscillation from a settled formation. It covers the frequencies the margin can depend on: a logarithmic grid from
:data:`LOWEST_FREQUENCY` up to the margin's high-frequency limit (above which no crossing is
possible), at most a quarter of the sampling frequency (the hold's first harmonic stops
meaning much beyond), and then points around the crossing found (and below the grid when it
falls there), after which the margin is computed again. For a 3-D formation the vertical axis
uses the linear model in both plant rows (the thrust acts at once: only the holds remain).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavform.controller.delay import steady_delay_lag
from uavform.controller.graph import CommGraph
from uavform.controller.margin import (
    IDEAL,
    DelayMargin,
    PlantResponse,
    axis_loops,
    delay_margin,
    tabulated_response,
)
from uavform.orchestrator.scenario import Scenario
from uavform.plant.frequency_response import linear_response, measure_point
from uavform.plant.responses import FREQUENCIES, MEASUREMENT_AMPLITUDE, PLANT_RESPONSES

__all__ = [
    "LOWEST_FREQUENCY",
    "MEASUREMENT_AMPLITUDE",
    "PLANT_RESPONSES",
    "MarginReport",
    "check_amplitude",
    "margin_report",
    "measured_response",
]

log = logging.getLogger(__name__)

#: Lowest measured frequency, rad/s: that of the acceptance table (0.1).
LOWEST_FREQUENCY = FREQUENCIES[0]
#: Frequencies of the first measurement pass.
BASE_POINTS = 12
#: Extra measured frequencies around a crossing, as factors of its frequency.
REFINE_FACTORS = (0.85, 0.93, 1.07, 1.15)


def check_amplitude(amplitude: float) -> float:
    """The describing function's command amplitude (m/s^2) if finite and > 0, else ValueError."""
    value = float(amplitude)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"the measurement amplitude must be a finite number > 0 m/s^2, got {amplitude!r}")
    return value


@dataclass(frozen=True)
class MarginReport:
    """What ``uavform margin`` reports (module docstring).

    ``margins``: one :class:`~uavform.controller.margin.DelayMargin` per plant response;
    ``responses``: how each was obtained (plain JSON, the measurement with its points and wall
    time); ``lag``: N x n, each UAV's steady position error per second of delay (m/s of delay,
    ENU, negative = behind); ``speed``: each UAV's leader speed (m/s).
    """

    scenario: str
    gains: dict[str, Any]
    margins: tuple[DelayMargin, ...]
    responses: tuple[dict[str, Any], ...]
    lag: np.ndarray
    speed: np.ndarray
    seconds: float

    def lag_magnitude(self) -> np.ndarray:
        """|lag| per UAV, m per s of delay."""
        return np.linalg.norm(self.lag, axis=1)

    def prediction(self) -> dict[str, Any]:
        """What a plot against a delay draws (:class:`uavform.orchestrator.analysis.plots.Prediction`): the finite margins
        by plant response (s; a delay-independent response has none to draw) and the worst
        UAV's steady lag per second of delay (m/s)."""
        margins = {f"{m.response} plant": float(m.margin) for m in self.margins
                   if m.margin is not None and np.isfinite(m.margin)}
        return {"margin_s": margins, "lag_per_s": float(self.lag_magnitude().max())}

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON form (one object)."""
        return {
            "scenario": self.scenario,
            "gains": self.gains,
            "assumptions": "linearised; uniform delay on every received state (neighbour and leader), "
                           "own state undelayed; no loss; per axis",
            "responses": [{**m.as_dict(), **info} for m, info in zip(self.margins, self.responses)],
            "lag_per_second": [{"uav": i + 1, "leader_speed": float(self.speed[i]),
                                "lag_m_per_s": float(mag), "error_m_per_s": self.lag[i].tolist()}
                               for i, mag in enumerate(self.lag_magnitude())],
            "seconds": self.seconds,
        }

    def lines(self) -> list[str]:
        """The report as a table, one string per line."""
        g = self.gains
        out = [f"Predicted delay margin of scenario '{self.scenario}' (gains: {g['source']}, "
               f"gain_scale {g['gain_scale']:g})",
               "uniform delay on every received state (neighbour and leader), own state undelayed; "
               "linearised, per axis",
               f"  {'plant response':<15} {'delay margin':<26} {'crossing':<14} {'at tau = 0'}"]
        for m in self.margins:
            if not m.stable_at_zero:
                margin, at = "0 (unstable without delay)", "-"
            elif m.margin is None:
                margin, at = "none (delay-independent)", "-"
            else:
                margin, at = f"{m.margin:.4g} s", f"{m.omega:.4g} rad/s"
            zero = "stable" if m.stable_at_zero else f"{m.unstable_at_zero} unstable roots"
            out.append(f"  {m.response:<15} {margin:<26} {at:<14} {zero}")
        for info in self.responses:
            if info["response"] == "measured":
                meas = info["measurement"]
                out.append(f"  measured: describing functions on the FMU, {meas['axis']} axis, amplitude "
                           f"{meas['amplitude']:g} m/s^2, {len(meas['points']['omega'])} frequencies "
                           f"{meas['band'][0]:.3g}-{meas['band'][1]:.3g} rad/s, {meas['seconds']:.2f} s")
        out.append("Steady lag per second of delay at the leaders' speed (every plant response: the "
                   "steady command is zero)")
        axes = "xyz"[: self.lag.shape[1]]
        out.append(f"  {'uav':>3}  {'speed m/s':>9}  {'lag m per s':>11}  " + "  ".join(f"{'e' + a:>7}" for a in axes))
        for i, mag in enumerate(self.lag_magnitude()):
            out.append(f"  {i + 1:>3}  {self.speed[i]:>9.4g}  {mag:>11.4g}  "
                       + "  ".join(f"{v:>7.4g}" for v in self.lag[i]))
        out.append(f"time {self.seconds:.2f} s")
        return out


def _bracketed(omegas: Sequence[float], wc: float, within: float = 1.1) -> bool:
    """Measured points on both sides of ``wc`` (rad/s), each within a factor ``within``."""
    w = np.asarray(omegas)
    return bool(np.any((w <= wc) & (w >= wc / within)) and np.any((w >= wc) & (w <= wc * within)))


def _per_axis(horizontal: PlantResponse, vertical: PlantResponse | None, n: int) -> list[PlantResponse]:
    """The horizontal response on x and y; the vertical one on z (n = 3)."""
    return [horizontal] * min(n, 2) + ([vertical or horizontal] if n == 3 else [])


def measured_response(scenario: Scenario, graph: CommGraph, Kr: np.ndarray, Kc: np.ndarray,
                      amplitude: float = MEASUREMENT_AMPLITUDE,
                      vertical: PlantResponse | None = None) -> PlantResponse:
    """The measured response of the scenario's plant (module docstring) for gains ``Kr``, ``Kc``
    (n x 2n) on ``graph``; ``vertical``: the z axis's response while locating the crossing
    (n = 3). Its ``info["measurement"]`` records the amplitude (m/s^2), the band and the points
    (rad/s, gain, deg) and the wall time (s)."""
    from uavform.plant.fmu_build import build_fmu
    from uavform.plant.fmu_runner import ExtractedFMU
    from uavform.plant.tiltrotor_fmu import tiltrotor_spec

    amplitude = check_amplitude(amplitude)
    h = scenario.run.step
    parameters = scenario.plant_parameters()
    loops = axis_loops(graph, Kr, Kc)
    ceiling = math.pi / (2 * h)
    points: list = []

    def top(gain_bound: float) -> float:
        return min(ceiling, max(loop.high_frequency_limit(gain_bound) for loop in loops))

    def tabulate(info: dict[str, Any]) -> PlantResponse:
        ordered = sorted(points, key=lambda p: p.omega)
        return tabulated_response("measured", [p.omega for p in ordered], [p.gain for p in ordered],
                                  [p.phase_deg for p in ordered], info)

    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="uavform-margin-") as tmp:
        with ExtractedFMU(build_fmu(tiltrotor_spec(), Path(tmp))) as fmu:
            def measure(frequencies: Sequence[float]) -> None:
                points.extend(measure_point(fmu, "x", amplitude, float(w), h=h, parameters=parameters)
                              for w in frequencies)

            hi = top(1.0)
            measure(np.geomspace(LOWEST_FREQUENCY, hi, BASE_POINTS))
            if top(tabulate({}).gain_bound) > hi * 1.001:  # a measured gain above 1: look higher
                measure(np.geomspace(hi, top(tabulate({}).gain_bound), 4)[1:])
            for _ in range(2):  # measured points around the first crossing, then the margin again
                found = delay_margin(graph, Kr, Kc, _per_axis(tabulate({}), vertical, len(loops))).crossings
                have = [p.omega for p in points]
                if not found or found[0].omega > ceiling or _bracketed(have, found[0].omega):
                    break
                wc = found[0].omega
                extra = [wc * f for f in REFINE_FACTORS if wc * f <= ceiling]
                if wc < min(have):
                    extra += list(np.geomspace(wc / 2, min(have), 4)[:-1])
                measure(sorted(extra))
    seconds = time.perf_counter() - started
    if top(tabulate({}).gain_bound) >= ceiling * 0.999:
        log.warning("%s: the measured band stops at %.4g rad/s (a quarter of the sampling frequency), below "
                    "the margin's high-frequency limit; above it the response is extrapolated",
                    scenario.name, ceiling)
    log.info("%s: measured %d describing-function points in %.2f s", scenario.name, len(points), seconds)
    ordered = sorted(points, key=lambda p: p.omega)
    record = {"axis": "x", "amplitude": amplitude, "communication_step": h, "seconds": seconds,
              "band": [ordered[0].omega, ordered[-1].omega],
              "max_distortion": max(p.distortion for p in points),
              "points": {"omega": [p.omega for p in ordered], "gain": [p.gain for p in ordered],
                         "phase_deg": [p.phase_deg for p in ordered]}}
    return tabulate({"measurement": record})


def _formula(name: str, at: Any, info: dict[str, Any]) -> PlantResponse:
    """A response given by a formula; its gain bound is taken on a dense grid up to 10^4 rad/s."""
    grid = np.concatenate([[0.0], np.geomspace(1e-3, 1e4, 4000)])
    return PlantResponse(name, at, max(1.0, float(np.max(np.abs(at(grid))))), info)


def model_responses(scenario: Scenario) -> list[PlantResponse]:
    """The ``model`` plant response of each of the scenario's n formation axes (ENU x, y[, z]):
    :func:`uavform.plant.frequency_response.linear_response` with its common ``[plant]`` and
    ``run.step``; the vertical axis (n = 3) only the holds."""
    n = scenario.formation.dimension
    h = scenario.run.step
    parameters = scenario.plant_parameters()
    record = {"model": "tilt-reference filter, hold of the communication step, half an inner step",
              "tilt_ref_bandwidth": parameters.get("tilt_ref_bandwidth"),
              "tilt_ref_damping": parameters.get("tilt_ref_damping"), "communication_step": h}
    horizontal = _formula("model", lambda w: linear_response(w, parameters, h=h), record)
    vertical = None
    if n == 3:
        vertical = _formula("model (vertical)", lambda w: linear_response(w, parameters, h=h, axis="z"),
                            {"model": "hold of the communication step and half an inner step "
                                      "(the thrust acts at once)"})
    return _per_axis(horizontal, vertical, n)


def margin_report(scenario: Scenario, plants: Sequence[str] = PLANT_RESPONSES,
                  amplitude: float = MEASUREMENT_AMPLITUDE) -> MarginReport:
    """Delay margins (one per plant response in ``plants``, a subset of
    :data:`PLANT_RESPONSES`) and the steady lag for ``scenario`` (module docstring).
    ``amplitude``: the measured describing functions' command amplitude (m/s^2)."""
    from uavform.orchestrator.cosim.gains import flight_gains

    unknown = [p for p in plants if p not in PLANT_RESPONSES]
    if unknown or not plants:
        raise ValueError(f"unknown plant response(s) {unknown or list(plants)}; allowed: "
                         f"{', '.join(PLANT_RESPONSES)}")
    amplitude = check_amplitude(amplitude)
    started = time.perf_counter()
    graph = scenario.graph
    Kr, Kc, info = flight_gains(scenario)
    n = scenario.formation.dimension
    model = model_responses(scenario)
    vertical = model[2] if n == 3 else None
    margins, records = [], []
    for name in (p for p in PLANT_RESPONSES if p in plants):
        if name == "ideal":
            record: dict[str, Any] = dict(IDEAL.info)
            per_axis = [IDEAL] * n
        else:
            if name == "model":
                response = model[0]
                record = dict(response.info)
            else:
                response = measured_response(scenario, graph, Kr, Kc, amplitude, vertical)
                record = dict(response.info)
            per_axis = _per_axis(response, vertical, n)
            if vertical is not None:
                record["vertical_axis"] = vertical.info["model"]
        margins.append(dataclasses.replace(delay_margin(graph, Kr, Kc, per_axis), response=name))
        records.append({"response": name, **record})
    plan = scenario.formation
    velocities = np.array([plan.leaders[g - 1].velocity for g in plan.groups], dtype=float)
    lag = steady_delay_lag(graph, Kr, Kc, velocities, 1.0)
    gains = {"source": info["source"], "gain_scale": info["gain_scale"],
             "Kr": np.asarray(Kr).tolist(), "Kc": np.asarray(Kc).tolist()}
    return MarginReport(scenario.name, gains, tuple(margins), tuple(records), lag,
                        np.linalg.norm(velocities, axis=1), time.perf_counter() - started)
