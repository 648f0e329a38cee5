"""The steady position offset a scenario predicts (docs/results.md, "Verdict"): what the linear
model of Eq. 6 says each UAV's error ``e_i = p_i - p_vl(i) - h_i`` settles at, so that a flight
that settles away from the formation can be told apart from one that does not settle.

Two causes are predicted, and added (the model is linear):

* **delay**: every UAV-to-UAV link with one age ``tau_n`` and every leader link with one age
  ``tau_l`` (s): the link's ``delay`` plus the mean of its jitter ``sigma sqrt(2 / pi)`` (the
  half-normal's) plus half the publication hold (:func:`~uavform.orchestrator.analysis.preflight.publication_hold`),
  through :func:`uavform.controller.delay.steady_delay_lag`. ``controller.compensation =
  "predict"`` extrapolates the states by their age: no lag is predicted. Links whose ages
  differ (overrides in ``[[comms.links]]`` or ``[[comms.senders]]``) have no prediction here.
* **constant disturbances**: the steady wind, as ``Omega_i = (c_d,i / m_i) w`` in the formation
  plane (leaders at rest: the airspeed is the wind), and the ``[[disturbances]]`` of shape
  ``step`` that act to the end of the flight (``stop`` = inf), through
  :func:`uavform.controller.closed_loop.steady_error` (``xi~ = -A^-1 B Omega``; zero position
  offset with integral action).

Gusts, turbulence, sines and chirps have no steady part and are left out. The prediction is
the ideal inner loops' (Eq. 6): the residual between it and the measured offset is what the
plant, the saturations and the holds add.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavform.controller.closed_loop import closed_loop, steady_error
from uavform.controller.delay import steady_delay_lag
from uavform.orchestrator.scenario import Scenario

__all__ = ["SteadyPrediction", "link_ages", "steady_prediction"]

#: Mean of |N(0, sigma)| in units of sigma: the mean extra age that a link's jitter adds.
HALF_NORMAL_MEAN = math.sqrt(2.0 / math.pi)
#: Two link ages closer than this (s) are the same age.
AGE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class SteadyPrediction:
    """The predicted steady error of every UAV (``offsets``: N x n, m, ENU formation plane;
    row i-1 is UAV i) and what explains it (``causes``: e.g. ``"delay 0.1 s"``,
    ``"steady wind"``; empty: nothing predicts an offset, the offsets are 0). ``unpredicted``:
    causes present in the scenario that the model does not cover (e.g. links of different
    delays), one line each."""

    offsets: np.ndarray
    causes: tuple[str, ...]
    unpredicted: tuple[str, ...] = ()

    def offset(self, uav: int) -> np.ndarray:
        """UAV ``uav``'s predicted steady error (n, m, ENU)."""
        return self.offsets[uav - 1]

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON (run.json's ``verdict.prediction``)."""
        return {"causes": list(self.causes), "unpredicted": list(self.unpredicted),
                "offsets": np.asarray(self.offsets, dtype=float).tolist()}


def link_ages(scenario: Scenario) -> tuple[float | None, float | None, str]:
    """``(tau_n, tau_l, why)``: the one mean age (s) of every UAV-to-UAV link's received states
    and of every leader link's (module docstring; None: no such link), or None for both and
    ``why`` when the links' ages differ."""
    from uavform.orchestrator.analysis.preflight import publication_hold

    plan = scenario.network_plan()
    hold = publication_hold(scenario) / 2.0
    ages: dict[str, list[float]] = {"uav": [], "leader": []}
    for link in plan.links:
        imp = link.impairment
        ages["uav" if link.sender.kind == "uav" else "leader"].append(imp.delay + HALF_NORMAL_MEAN * imp.jitter + hold)
    for kind, values in ages.items():
        if values and max(values) - min(values) > AGE_TOLERANCE:
            return None, None, (f"the {'UAV-to-UAV' if kind == 'uav' else 'leader'} links' mean ages differ "
                                f"({min(values):.3g} to {max(values):.3g} s)")
    return (ages["uav"][0] if ages["uav"] else None), (ages["leader"][0] if ages["leader"] else None), ""


def _constant_disturbance(scenario: Scenario) -> tuple[np.ndarray, list[str]]:
    """``Omega`` (N x n, m/s^2, ENU) of the steady wind and the step disturbances acting to the
    end, and the names of what contributes."""
    N, n = scenario.graph.N, scenario.formation.dimension
    omega = np.zeros((N, n))
    causes = []
    wind = np.asarray(scenario.wind.steady, dtype=float)[:n]
    if np.any(wind):
        for i in range(1, N + 1):
            p = scenario.plant_parameters(i)
            omega[i - 1] += p["drag"] / p["mass"] * wind
        causes.append("steady wind")
    for k, d in enumerate(scenario.disturbances):
        if d.shape == "step" and math.isinf(d.stop) and d.start < scenario.run.duration:
            for i in d.uavs:
                omega[i - 1] += np.asarray(d.amplitude, dtype=float)[:n]
            causes.append(f"disturbances[{k}]")
    return omega, causes


def steady_prediction(scenario: Scenario, Kr: np.ndarray, Kc: np.ndarray) -> SteadyPrediction:
    """The steady errors that ``scenario`` flown with ``Kr``, ``Kc`` (n x 2n or n x 3n, the
    flight gains) predicts (module docstring). ValueError when the loop has no unique steady
    state."""
    graph, plan = scenario.graph, scenario.formation
    N, n = graph.N, plan.dimension
    offsets = np.zeros((N, n))
    causes: list[str] = []
    unpredicted: list[str] = []
    tau_n, tau_l, why = link_ages(scenario)
    velocities = np.array([plan.leaders[g - 1].velocity for g in plan.groups], dtype=float)
    if why:
        unpredicted.append(why)
    elif scenario.controller.compensation != "predict" and ((tau_n or 0.0) > 0 or (tau_l or 0.0) > 0) \
            and np.any(velocities):
        offsets += steady_delay_lag(graph, Kr, Kc, velocities, tau_n or 0.0, tau_l or 0.0)
        n_age, l_age = tau_n or 0.0, tau_l or 0.0
        causes.append(f"delay {n_age:.3g} s" if abs(n_age - l_age) <= AGE_TOLERANCE
                      else f"delay {n_age:.3g} s (UAV links), {l_age:.3g} s (leader links)")
    omega, disturbed = _constant_disturbance(scenario)
    if disturbed:
        loop = closed_loop(graph, scenario.design_weights(), Kr, Kc)
        block = loop.A.shape[0] // N  # [position; velocity] (2n) or [integral; position; velocity] (3n)
        first = n if block == 3 * n else 0
        offsets += steady_error(loop, omega.reshape(-1)).reshape(N, block)[:, first:first + n]
        causes.extend(disturbed)
    return SteadyPrediction(offsets, tuple(causes), tuple(unpredicted))
