"""The pre-flight check of a run (``run.preflight``, docs/analysis.md, "Pre-flight check").

Before anything is written or bound, ``uavform run`` (and ``uavform sweep``, for each of its
points) predicts from the scenario and its flight gains, without flying and without the FMU:

* whether the loop with the ``model`` plant response (what ``uavform margin --plant model``
  analyses: :func:`uavform.orchestrator.analysis.margin_report.model_responses`) is stable
  without delay (:func:`uavform.controller.margin.unstable_roots`, through
  :func:`uavform.controller.margin.delay_margin`), and its delay margin (s; None:
  delay-independent; 0: unstable);
* the largest delay on a link whose state feeds back, UAV to UAV (:func:`largest_link_delay`:
  ``delay + 3 jitter`` of each link's resolved impairment; the leaders' links are left out:
  a leader's state enters the loop as a known signal, its delay shifts where the UAVs settle,
  not whether they do);
* the time to settle (:func:`settling_time`) from the slowest closed-loop mode of Eq. 6 (its
  spectral abscissa alpha < 0, 1/s) and the largest initial position error e0 (m):
  ``ln(e0 / run.tolerance) / |alpha|``.

The run is refused (:class:`PreflightRefused`, one line) when the loop is unstable or its
margin is not above the largest delay, unless ``run.preflight = "warn"`` (the reason becomes a
warning) or ``"off"`` (no check). ``run.duration`` shorter than the predicted settling time plus
``run.verdict_window`` is a warning in every mode but ``"off"``.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavform.caches import LastResult
from uavform.controller.closed_loop import closed_loop
from uavform.controller.margin import delay_margin
from uavform.orchestrator.scenario import Scenario

__all__ = ["JITTER_FACTOR", "LoopPrediction", "PreflightRefused", "PreflightReport", "auto_duration", "checked_preflight",
           "initial_error", "largest_link_delay", "loop_key", "predict_loop", "preflight", "settling_time"]

log = logging.getLogger(__name__)

#: The jitter counted into a link's largest delay, in units of its ``jitter`` (sigma of the
#: half-normal |N(0, sigma)| added to ``delay``): exceeded by 0.27 % of the packets.
JITTER_FACTOR = 3.0
#: The delay margin must exceed the largest link delay by this many communication steps.
MARGIN_FLOOR_STEPS = 0.1
#: How to turn the refusal into a warning, the tail of its message.
FLY_ANYWAY = 'set run.preflight = "warn" to fly anyway'


class PreflightRefused(ValueError):
    """A run (or a sweep point) that the pre-flight check refuses: its one-line reason."""


def _ms(seconds: float) -> str:
    """A duration for messages: ``3.7 ms`` below 1 s, ``1.25 s`` above."""
    return f"{seconds * 1e3:.3g} ms" if abs(seconds) < 1.0 else f"{seconds:.3g} s"


@dataclass(frozen=True)
class LoopPrediction:
    """What the check predicts of the closed loop itself (the part that costs: cached by
    :func:`loop_key` in sweeps).

    ``unstable_roots``: right-half-plane roots with the model plant at zero delay (None: not
    counted, see ``margin_error``); ``delay_margin`` (s, None: delay-independent, 0: unstable)
    and its ``crossing_frequency`` (rad/s); ``margin_error``: why the margin could not be
    computed (None when it was); ``spectral_abscissa`` (1/s): the slowest mode of Eq. 6
    (ideal plant); ``seconds``: wall time.
    """

    unstable_roots: int | None
    delay_margin: float | None
    crossing_frequency: float | None
    margin_error: str | None
    spectral_abscissa: float
    seconds: float

    @property
    def stable(self) -> bool:
        """Stable without delay: with the model plant, or on Eq. 6 when that could not be judged."""
        if self.unstable_roots is not None:
            return self.unstable_roots == 0
        return self.spectral_abscissa < 0


def loop_key(scenario: Scenario, Kr: np.ndarray, Kc: np.ndarray) -> str:
    """Everything :func:`predict_loop` reads, as one string: the flight gains, the graph, the
    common plant parameters, the communication step and the formation's dimension."""
    from uavform.orchestrator.runs.metadata import plain_data

    def key() -> str:
        return json.dumps({"Kr": np.asarray(Kr, dtype=float).tolist(), "Kc": np.asarray(Kc, dtype=float).tolist(),
                           "graph": plain_data(scenario.graph), "plant": scenario.plant_parameters(),
                           "step": scenario.run.step, "dimension": scenario.formation.dimension}, sort_keys=True)

    # What it reads: the gain arrays, and the parts Scenario.plant_parameters reads (the run for its step)
    return _LAST_LOOP_KEY.get((Kr, Kc, scenario.graph, scenario.plant, scenario.saturation, scenario.formation,
                               scenario.run), key)


#: :func:`loop_key`'s last key, by what it reads.
_LAST_LOOP_KEY: LastResult[str] = LastResult()


def predict_loop(scenario: Scenario, Kr: np.ndarray, Kc: np.ndarray) -> LoopPrediction:
    """Stability, delay margin with the ``model`` plant response, and Eq. 6's slowest mode for
    the flight gains ``Kr``, ``Kc`` (n x 2n) on the scenario (module docstring)."""
    from uavform.orchestrator.analysis.margin_report import model_responses

    started = time.perf_counter()
    A = closed_loop(scenario.graph, scenario.design_weights(), Kr, Kc).A
    alpha = float(np.max(np.linalg.eigvals(A).real))
    try:
        found = delay_margin(scenario.graph, Kr, Kc, model_responses(scenario))
        unstable, margin, omega, error = found.unstable_at_zero, found.margin, found.omega, None
    except ValueError as exc:  # gains that couple the axes, a root on the imaginary axis
        unstable, margin, omega, error = None, None, None, str(exc)
        if alpha >= 0:
            margin = 0.0
    seconds = time.perf_counter() - started
    return LoopPrediction(unstable, margin, omega, error, alpha, seconds)


def largest_link_delay(scenario: Scenario) -> tuple[float, str]:
    """``(delay s, source)``: the largest ``delay + JITTER_FACTOR * jitter`` over the links from
    a UAV to a UAV, each with its resolved impairment (link override over sender override over
    ``comms.default``: :mod:`uavform.comms.plan`); ``source`` names the keys that set it
    (``comms.default.delay``, ``comms.links[2].delay + 3 comms.links[2].jitter``...), empty
    when no UAV receives from another."""
    plan = scenario.network_plan()
    comms = scenario.comms
    link_keys = {(s, r): (f"comms.links[{k}]", imp) for k, (s, r, imp) in enumerate(comms.links)}
    sender_keys = {s: (f"comms.senders[{k}]", imp) for k, (s, imp) in enumerate(comms.senders)}
    largest, source = 0.0, ""
    for link in plan.links:
        if link.sender.kind != "uav":
            continue
        imp = link.impairment
        value = imp.delay + JITTER_FACTOR * imp.jitter
        if value <= largest and source:
            continue
        # Who set each: the first of (link, sender, default) whose value differs from what it
        # inherits, else comms.default.
        chain = [entry for entry in (link_keys.get((link.sender, link.receiver)), sender_keys.get(link.sender))
                 if entry is not None] + [("comms.default", comms.default)]

        def setter(name: str, chain: list = chain) -> str:
            return next((k for (k, a), (_, b) in itertools.pairwise(chain)
                         if getattr(a, name) != getattr(b, name)), chain[-1][0])

        largest = value
        source = f"{setter('delay')}.delay" + (f" + {JITTER_FACTOR:g} {setter('jitter')}.jitter" if imp.jitter else "")
    hold = publication_hold(scenario)
    if hold > 0 and source:  # a received state is also up to a publication interval old when the law uses it
        largest += hold
        source += " + the publication interval 1 / comms.rate"
    return largest, source


def publication_hold(scenario: Scenario) -> float:
    """How old (s) a received state can be at use beyond its link's delay: states are published
    every ``1 / comms.rate`` and the law holds the latest until the next, so up to ``1 / comms.rate
    - run.step``; 0 with ``controller.compensation = "predict"`` (the law extrapolates the held
    state by its age)."""
    if scenario.controller.compensation == "predict":
        return 0.0
    return max(0.0, 1.0 / scenario.comms.rate - scenario.run.step)


def initial_error(scenario: Scenario) -> float:
    """The largest distance (m, norm over the n formation axes) between a UAV's start
    (:meth:`Scenario.initial_positions`: ``run.initial_positions`` or the default, plus
    ``run.initial_spread``) and its planned position at t = 0."""
    plan = scenario.formation
    n = plan.dimension

    def error() -> float:
        errors = [float(np.linalg.norm(np.asarray(start[:n]) - np.asarray(plan.leaders[plan.groups[i - 1] - 1].position)
                                       - np.asarray(plan.offsets[i - 1])))
                  for i, start in scenario.initial_positions().items()]
        return max(errors, default=0.0)

    # What it reads: the formation, and the parts Scenario.initial_positions reads
    return _LAST_INITIAL_ERROR.get((plan, scenario.run, scenario.graph, scenario.seed), error)


#: :func:`initial_error`'s last error, by what it reads.
_LAST_INITIAL_ERROR: LastResult[float] = LastResult()


def settling_time(spectral_abscissa: float, error: float, tolerance: float) -> float | None:
    """``ln(error / tolerance) / |alpha|`` (s): how long the slowest mode ``alpha`` (1/s) takes
    to bring an ``error`` (m) into ``tolerance`` (m); 0 when it starts inside; None when
    ``alpha >= 0`` (nothing settles)."""
    if not spectral_abscissa < 0:
        return None
    if error <= tolerance:
        return 0.0
    return math.log(error / tolerance) / -spectral_abscissa


@dataclass(frozen=True)
class PreflightReport:
    """The pre-flight check of one scenario and its flight gains (module docstring): what
    ``run.json``'s ``preflight`` holds (:meth:`as_dict`, docs/results.md).

    ``mode``: ``run.preflight``; ``stable``: the loop with the model plant without delay;
    ``unstable_roots`` (None: not counted); ``delay_margin`` (s, None: delay-independent, 0:
    unstable), ``crossing_frequency`` (rad/s), ``margin_error``; ``largest_delay`` (s) and
    ``largest_delay_source`` (the keys); ``spectral_abscissa`` (1/s); ``initial_error`` (m);
    ``predicted_settling_time`` (s, None when the loop is not stable); ``refusal``: why the
    check fails, one line (None: it passes), whatever the mode; ``warnings``: what the run
    flies with (the refusal in mode ``"warn"``, the duration, a margin not computed);
    ``seconds``: wall time of the check.
    """

    mode: str
    stable: bool
    unstable_roots: int | None
    delay_margin: float | None
    crossing_frequency: float | None
    margin_error: str | None
    largest_delay: float
    largest_delay_source: str
    spectral_abscissa: float
    initial_error: float
    predicted_settling_time: float | None
    refusal: str | None
    warnings: tuple[str, ...]
    seconds: float

    @property
    def ok(self) -> bool:
        """The loop check passes (the duration warning aside)."""
        return self.refusal is None

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON form (``run.json``'s ``preflight``)."""
        return {**{f.name: getattr(self, f.name) for f in dataclasses.fields(self)}, "warnings": list(self.warnings)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PreflightReport:
        """The report of :meth:`as_dict` (a sweep hands it to its workers)."""
        return cls(**{**data, "warnings": tuple(data["warnings"])})


def _refusal(loop: LoopPrediction, largest: float, source: str, floor: float) -> str | None:
    """Why the loop check fails, one line, or None: unstable, or a delay margin not above the
    largest link delay plus ``floor`` (s, :data:`MARGIN_FLOOR_STEPS` communication steps): a
    margin of a sliver, like Theorem 1's unconstrained ring of 6 with 0.13 ms, is no margin: that
    ring limit-cycles in flight with ideal links (while the published gains with a 9.41 ms margin
    on a slowed plant fly and converge with 0 and 5 ms of delay)."""
    if not loop.stable:
        if loop.unstable_roots is not None:
            what = (f"the loop with the plant model is unstable without delay ({loop.unstable_roots} roots in "
                    f"the right half plane: uavform margin --plant model)")
        else:
            what = (f"the closed loop of Eq. 6 is not stable (spectral abscissa {loop.spectral_abscissa:.4g} 1/s; "
                    f"with the plant model: {loop.margin_error})")
        return f"pre-flight: {what}"
    margin = loop.delay_margin
    if margin is not None and margin <= largest + floor:
        what = f"the largest link delay {_ms(largest)} ({source})" if source else "no link delay"
        relation = "below" if margin < largest else "not above"
        return (f"pre-flight: the delay margin with the plant model is {_ms(margin)}, {relation} {what}"
                + (f" plus {_ms(floor)} ({MARGIN_FLOOR_STEPS:g} run.step)" if margin > largest else ""))
    return None


def preflight(scenario: Scenario, Kr: np.ndarray, Kc: np.ndarray, loop: LoopPrediction | None = None) -> PreflightReport:
    """The pre-flight check of ``scenario`` flown with ``Kr``, ``Kc`` (n x 2n, the flight gains,
    ``gain_scale`` applied; module docstring). ``loop``: :func:`predict_loop` already made for
    the same :func:`loop_key` (a sweep's cache). Judges only; :func:`checked_preflight` acts
    on the verdict as ``run.preflight`` says."""
    if loop is None:
        loop = predict_loop(scenario, Kr, Kc)
    started = time.perf_counter()
    largest, source = largest_link_delay(scenario)
    error = initial_error(scenario)
    run = scenario.run
    settle = settling_time(loop.spectral_abscissa, error, run.tolerance) if loop.stable else None
    refusal = _refusal(loop, largest, source, MARGIN_FLOOR_STEPS * run.step)
    warnings = []
    if refusal is not None and run.preflight == "warn":
        warnings.append(refusal)
    if loop.margin_error is not None and loop.stable:
        warnings.append(f"pre-flight: no delay margin with the plant model ({loop.margin_error}); stability "
                        f"judged on Eq. 6 without the plant")
    if settle is not None and run.duration < settle + run.verdict_window:
        warnings.append(f"pre-flight: run.duration {run.duration:g} s is shorter than the predicted settling time "
                        f"{settle:.3g} s plus run.verdict_window {run.verdict_window:g} s (slowest mode "
                        f"{loop.spectral_abscissa:.4g} 1/s, start error up to {error:.3g} m, run.tolerance "
                        f"{run.tolerance:g} m)")
    seconds = loop.seconds + time.perf_counter() - started
    return PreflightReport(run.preflight, loop.stable, loop.unstable_roots, loop.delay_margin,
                           loop.crossing_frequency, loop.margin_error, largest, source, loop.spectral_abscissa,
                           error, settle, refusal, tuple(warnings), seconds)


def auto_duration(scenario: Scenario, Kr: np.ndarray, Kc: np.ndarray,
                  report: PreflightReport | None = None) -> Scenario:
    """``scenario`` with ``run.duration = "auto"`` resolved (``scenario`` itself otherwise): the
    predicted settling time (``report``'s, or :func:`predict_loop`'s for these gains) times
    ``AUTO_DURATION_MARGIN`` plus ``run.verdict_window``, rounded up to a whole second and to a
    whole number of ``run.step``, at most ``AUTO_DURATION_LIMIT`` s. :class:`PreflightRefused`
    when the loop is not stable (nothing settles)."""
    from uavform.orchestrator.scenario.bounds import AUTO_DURATION_LIMIT, AUTO_DURATION_MARGIN

    run = scenario.run
    if not run.duration_auto:
        return scenario
    if report is not None:
        settle = report.predicted_settling_time
    else:
        loop = predict_loop(scenario, Kr, Kc)
        settle = settling_time(loop.spectral_abscissa, initial_error(scenario), run.tolerance) if loop.stable else None
    if settle is None:
        raise PreflightRefused('run.duration = "auto": the closed loop is not stable, so it has no settling time '
                               "to fly to; set run.duration in s")
    wanted = min(math.ceil(AUTO_DURATION_MARGIN * settle + run.verdict_window), AUTO_DURATION_LIMIT)
    duration = math.ceil(wanted / run.step - 1e-9) * run.step
    log.info("%s: run.duration auto: %.6g s (predicted settling time %.3g s)", scenario.name, duration, settle)
    return dataclasses.replace(scenario, run=dataclasses.replace(run, duration=duration))


def checked_preflight(scenario: Scenario, Kr: np.ndarray, Kc: np.ndarray,
                      report: PreflightReport | None = None) -> PreflightReport | None:
    """The check as ``run.preflight`` says: None for ``"off"``; else the report (``report``:
    already made, e.g. by a sweep; otherwise :func:`preflight`, its warnings logged). Raises
    :class:`PreflightRefused` with the one-line reason when the check fails and the mode is
    ``"refuse"``."""
    if scenario.run.preflight == "off":
        return None
    given = report is not None
    if report is None:
        report = preflight(scenario, Kr, Kc)
    if report.refusal is not None and scenario.run.preflight == "refuse":
        raise PreflightRefused(f"{report.refusal}; {FLY_ANYWAY}")
    if not given:
        for warning in report.warnings:
            log.warning("%s: %s", scenario.name, warning)
    log.info("%s: pre-flight check in %.1f ms", scenario.name, report.seconds * 1e3)
    return report
