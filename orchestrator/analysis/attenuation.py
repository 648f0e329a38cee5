"""``uavform attenuation``: the gain from the disturbance Omega to the performance output z,
measured on the co-simulation (FMUs, links, laws) frequency by frequency, beside the linear
predictions and the gamma that Theorem 1 certifies (docs/robustness.md).

At each frequency ``w`` the flight gets Omega along the worst-case input direction ``v`` of the
linear closed loop with the plant model of ``uavform margin`` (the right singular vector of
``sigma_max G(j w)``, :func:`uavform.controller.attenuation.worst_case`), as ``command``
disturbances, the paper's ``Bd = B``: on UAV i and axis a, ``A |v_ia| sin(w t + arg v_ia +
pi/2)`` from t = 0 (w = 0: the step ``A v_ia``), so that ``||Omega|| = A`` (``--amplitude``,
the 2-norm of the stacked amplitudes). Every run starts at its planned positions
(``run.initial_spread = 0``) and one more run flies with no disturbance at all: the
*reference*, whose z is subtracted sample by sample, which removes the start transient (the
UAVs start at rest while the leaders move) and whatever the scenario's own wind does. The
first harmonic of the difference and of Omega is fitted over whole periods after the settling
time (:data:`SETTLE_TIME_CONSTANTS` time constants of the slowest closed-loop mode), and the
measured gain is ``||Z|| / ||W||`` (:func:`uavform.controller.attenuation.measured_gain`).

The runs are a sweep (:mod:`uavform.orchestrator.sweeps`): one zipped axis over
``disturbances``, ``run.duration`` and ``run.log_rate``, the same workers, Dask and resume.
The scenario's own ``[[disturbances]]`` are replaced; its wind stays (in the reference too).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavform.atomic_files import write_text_atomically
from uavform.controller.attenuation import (
    WorstCase,
    disturbance_response,
    measured_gain,
    peak_gain,
    sine_terms,
    worst_case,
)
from uavform.controller.closed_loop import closed_loop
from uavform.controller.margin import IDEAL
from uavform.orchestrator.analysis.margin_report import model_responses
from uavform.orchestrator.runs.fields import NO_UNIT, CsvTable, column
from uavform.orchestrator.scenario import Scenario
from uavform.orchestrator.scenario.bounds import MAX_DURATION
from uavform.orchestrator.sweeps.spec import Axis, SweepSpec

__all__ = [
    "ATTENUATION_TABLE",
    "DEFAULT_AMPLITUDE",
    "AttenuationDesign",
    "AttenuationReport",
    "attenuation_figure",
    "default_frequencies",
    "design_attenuation",
    "measure_attenuation",
    "parse_frequencies",
]

log = logging.getLogger(__name__)

#: The norm of the stacked disturbance amplitudes, m/s^2: small enough that no actuator nears
#: its limit on the paper scenario, large enough to stand far above the numerical noise.
DEFAULT_AMPLITUDE = 0.5
#: The largest ``--amplitude``, m/s^2 (a disturbance beyond this is no small-signal test).
MAX_AMPLITUDE = 20.0
#: The fit starts this many time constants of the slowest closed-loop mode after t = 0, where
#: the switch-on transient is below e^-6 = 0.25 % of its start.
SETTLE_TIME_CONSTANTS = 6.0
#: The shortest fit window, s (whole periods, at least one).
MIN_FIT_WINDOW = 10.0
#: Logged samples per period the log rate is chosen for (the fit needs 8).
SAMPLES_PER_PERIOD = 12
#: The slowest log rate, Hz.
MIN_LOG_RATE = 2.0
#: At most this many frequencies per command.
MAX_FREQUENCIES = 50
#: The swept keys: one zipped axis.
KEYS = ("disturbances", "run.duration", "run.log_rate")


def default_frequencies() -> tuple[float, ...]:
    """DC and 12 log-spaced frequencies from 0.05 to 20 rad/s (4 significant digits)."""
    return (0.0, *(float(f"{w:.4g}") for w in np.geomspace(0.05, 20.0, 12)))


def parse_frequencies(text: str, step: float) -> tuple[float, ...]:
    """``--frequencies W1,W2,...`` (rad/s): each finite, >= 0 and at most the rate at which a
    period still holds 8 steps of ``step`` s, none twice, at most :data:`MAX_FREQUENCIES`;
    sorted. ValueError (one line) naming the bad value."""
    top = 2 * math.pi / (8 * step)
    values = []
    for item in (part.strip() for part in text.split(",")):
        try:
            w = float(item)
        except ValueError:
            raise ValueError(f"--frequencies: {item!r} is not a number (rad/s)") from None
        if not (math.isfinite(w) and 0 <= w <= top):
            raise ValueError(f"--frequencies: each must be in [0, {top:.4g}] rad/s (8 steps of run.step = "
                             f"{step:g} s per period), got {item!r}")
        values.append(w)
    if len(set(values)) != len(values):
        raise ValueError(f"--frequencies: a frequency is given twice in {text!r}")
    if not 1 <= len(values) <= MAX_FREQUENCIES:
        raise ValueError(f"--frequencies: 1 to {MAX_FREQUENCIES} frequencies, got {len(values)}")
    return tuple(sorted(values))


def check_amplitude(amplitude: float) -> float:
    """``--amplitude`` (m/s^2) if finite and in (0, :data:`MAX_AMPLITUDE`], else ValueError."""
    value = float(amplitude)
    if not (math.isfinite(value) and 0 < value <= MAX_AMPLITUDE):
        raise ValueError(f"--amplitude: must be in (0, {MAX_AMPLITUDE:g}] m/s^2, got {amplitude!r}")
    return value


@dataclass(frozen=True)
class _Point:
    """One frequency's run: its worst case (model plant), the ideal plant's gain, the flight's
    duration (s) and log rate (Hz)."""

    case: WorstCase
    ideal: float
    duration: float
    log_rate: float


@dataclass(frozen=True)
class AttenuationDesign:
    """Everything decided before the runs: the flight gains, gamma, the linear predictions,
    and per frequency the run (sweep point ``k`` is frequency ``k``; the last one the reference)."""

    scenario: Scenario
    Kr: np.ndarray
    Kc: np.ndarray
    gains: dict[str, Any]
    gamma: float | None
    hinf_norm: tuple[float, float]
    model_peak: tuple[float, float]
    amplitude: float
    settle: float
    points: tuple[_Point, ...]
    reference: tuple[float, float]

    def starts(self) -> list[list[float]]:
        """Every UAV's planned position at t = 0 (m, ENU; n = 2: x, y)."""
        plan = self.scenario.formation
        return [[float(v) for v in np.asarray(plan.leaders[plan.groups[i - 1] - 1].position) + plan.offset(i)]
                for i in range(1, self.scenario.graph.N + 1)]

    def fixed(self) -> dict[str, str]:
        """The overrides every run gets on top of the user's: planned starts, no spread."""
        return {"run.initial_spread": "0", "run.initial_positions": json.dumps(self.starts())}

    def _disturbances(self, case: WorstCase) -> list[dict[str, Any]]:
        n = self.scenario.formation.dimension
        entries = []
        for uav, amps, phases in sine_terms(case, self.amplitude, n):
            amplitude = [*amps, *(0.0,) * (3 - n)]
            entry: dict[str, Any] = {"kind": "command", "uavs": [uav], "amplitude": amplitude}
            if case.omega > 0:
                entry.update(shape="sine", frequency=case.omega, phase=[*phases, *(0.0,) * (3 - n)])
            entries.append(entry)
        return entries

    def spec(self) -> SweepSpec:
        """The sweep: one zipped axis of :data:`KEYS`, the frequencies then the reference."""
        rows = [(self._disturbances(p.case), p.duration, p.log_rate) for p in self.points]
        rows.append(([], *self.reference))
        return SweepSpec(axes=(Axis(KEYS, tuple(rows)),), seeds=(self.scenario.seed,))


def _log_steps(step: float, omega: float) -> int:
    """Steps per logged sample: as many as keep :data:`SAMPLES_PER_PERIOD` samples per period
    at ``omega`` (rad/s) and at least :data:`MIN_LOG_RATE`."""
    rate = max(MIN_LOG_RATE, SAMPLES_PER_PERIOD * omega / (2 * math.pi))
    return max(1, int(math.floor(1.0 / (rate * step) + 1e-9)))


def _duration(settle: float, omega: float, interval: float) -> float:
    """Settling plus whole periods covering :data:`MIN_FIT_WINDOW` (one at least), rounded up to
    whole log intervals (``interval`` s), so that the last step is logged and the window ends there."""
    window = MIN_FIT_WINDOW
    if omega > 0:
        period = 2 * math.pi / omega
        window = max(1, math.ceil(MIN_FIT_WINDOW / period)) * period
    return round(math.ceil((settle + window) / interval + 1e-9) * interval, 9)


def design_attenuation(scenario: Scenario, frequencies: Sequence[float],
                       amplitude: float = DEFAULT_AMPLITUDE) -> AttenuationDesign:
    """The runs and predictions of the attenuation test of ``scenario`` (its flight gains,
    ``synthesis.gains``) at ``frequencies`` (rad/s) with ``||Omega|| = amplitude`` (m/s^2).
    ValueError (one line) for a frequency whose flight would exceed the longest run."""
    from uavform.controller.gain_bound import lmi_bound
    from uavform.orchestrator.cosim.gains import flight_gains

    amplitude = check_amplitude(amplitude)
    if scenario.controller.integral and scenario.formation.dimension == 3:
        raise ValueError("attenuation: integral action in 3-D has 9 components of z, more than the log's z1..z6")
    Kr, Kc, info = flight_gains(scenario)
    graph, weights, step = scenario.graph, scenario.design_weights(), scenario.run.step
    if info.get("source") == "synthesized" and info.get("gain_scale") == 1.0:
        gamma: float | None = float(info["gamma"])
    else:  # given or scaled gains: the bound Theorem 1's LMI certifies for what flies
        bound = lmi_bound(graph, weights, Kr, Kc)
        gamma = None if bound is None else float(bound.gamma)
    slowest = -max(np.linalg.eigvals(closed_loop(graph, weights, Kr, Kc).A).real)
    if not slowest > 0:
        raise ValueError(f"the closed loop with these gains is not stable (spectral abscissa {-slowest:.3g} "
                         f"1/s): no attenuation to measure")
    settle = math.ceil(SETTLE_TIME_CONSTANTS / slowest)
    model = model_responses(scenario)
    cases = worst_case(graph, weights, Kr, Kc, frequencies, model)
    ideal = [c.gain for c in worst_case(graph, weights, Kr, Kc, frequencies, IDEAL)]
    steps = [_log_steps(step, w) for w in frequencies]
    finest = min(steps)
    points = []
    for w, case, g, k in zip(frequencies, cases, ideal, steps, strict=True):
        every = finest * (k // finest)  # a multiple of the reference's: its samples are the reference's
        duration = _duration(settle, w, every * step)
        if duration > MAX_DURATION:
            raise ValueError(f"--frequencies: {w:g} rad/s needs a flight of {duration:.4g} s, longer than "
                             f"{MAX_DURATION:g} s")
        points.append(_Point(case, g, duration, 1.0 / (every * step)))
    reference = (max(p.duration for p in points), 1.0 / (finest * step))
    gains = {"source": info["source"], "gain_scale": info["gain_scale"],
             "Kr": np.asarray(Kr).tolist(), "Kc": np.asarray(Kc).tolist()}
    return AttenuationDesign(scenario, np.asarray(Kr), np.asarray(Kc), gains, gamma,
                             peak_gain(graph, weights, Kr, Kc, IDEAL), peak_gain(graph, weights, Kr, Kc, model),
                             amplitude, float(settle), tuple(points), reference)


_GAIN = "mixed"  # z per m/s^2 of Omega: z's components are the design weights' (docs/results.md, z1 ... z6)

#: ``attenuation.csv`` described (its sweep directory's ``datapackage.json``).
ATTENUATION_TABLE = CsvTable("attenuation.csv", "The gain from Omega to z at every frequency: one row per frequency, "
                             "ascending, beside the linear predictions (docs/robustness.md).", (
    column("frequency", "number", "rad/s", "Frequency w of the disturbance Omega (0: a step, DC)."),
    column("ideal", "number", _GAIN, "sigma_max of the linear closed loop's response from Omega to z at w, "
           "with the ideal plant (a double integrator)."),
    column("model", "number", _GAIN, "The same with the plant model of `uavform margin` (tilt-reference filter, "
           "the hold of the communication step, half an inner step)."),
    column("measured", "number", _GAIN, "The gain measured on the co-simulation, `||Z|| / ||W||` of the first "
           "harmonics fitted after settling, the reference run's z subtracted; empty when the run was not measured."),
    column("measured_over_model", "number", "1", "`measured / model`; empty when not measured."),
    column("duration", "number", "s", "The run's `run.duration`: the settling time and whole periods."),
    column("log_rate", "number", "Hz", "The run's `run.log_rate`."),
    column("run", "integer", NO_UNIT, "The sweep run of this frequency: `runs/<run:05d>`."),
    column("status", "string", NO_UNIT, "That run's status (its run.json's), `missing` when it has none."),
), primary_key=("frequency",), home="uavform.orchestrator.analysis.attenuation")


@dataclass(frozen=True)
class AttenuationReport:
    """The measured table (``rows``: frequency rad/s, ideal, model, measured, measured / model,
    the run) and what it is judged against."""

    design: AttenuationDesign
    rows: tuple[dict[str, Any], ...]
    directory: Path

    @property
    def exceeded(self) -> list[float]:
        """The frequencies (rad/s) where the measured gain exceeds gamma (every one if gamma is
        unknown or a run failed)."""
        gamma = self.design.gamma
        return [r["frequency"] for r in self.rows
                if r["measured"] is None or gamma is None or r["measured"] > gamma]

    def peak(self) -> dict[str, float] | None:
        """The largest measured gain and its frequency (rad/s)."""
        measured = [r for r in self.rows if r["measured"] is not None]
        if not measured:
            return None
        top = max(measured, key=lambda r: r["measured"])
        return {"frequency": top["frequency"], "measured": top["measured"]}

    def as_dict(self) -> dict[str, Any]:
        """``attenuation.json``."""
        d = self.design
        dc = next((r["measured"] for r in self.rows if r["frequency"] == 0.0), None)
        return {"scenario": d.scenario.name, "gains": d.gains, "gamma": d.gamma,
                "hinf_norm": {"gain": d.hinf_norm[0], "frequency": d.hinf_norm[1]},
                "model_peak": {"gain": d.model_peak[0], "frequency": d.model_peak[1]},
                "amplitude": d.amplitude, "settle": d.settle, "dc_gain": dc, "peak": self.peak(),
                "exceeds_gamma": bool(self.exceeded), "directory": str(self.directory),
                "points": [dict(r) for r in self.rows]}

    def frame(self) -> pd.DataFrame:
        """``attenuation.csv``: one row per frequency."""
        return pd.DataFrame(self.rows, columns=[n for spec in ATTENUATION_TABLE.columns for n in spec.names])

    def lines(self) -> list[str]:
        """The table as printed, then one verdict line."""
        d = self.design
        gamma = "none" if d.gamma is None else f"{d.gamma:.4f}"
        out = [f"{d.scenario.name}: gain from Omega to z, |Omega| = {d.amplitude:g} m/s^2 along the worst direction "
               f"(plant model), gains {d.gains['source']}",
               f"{'w (rad/s)':>10}  {'ideal':>8}  {'model':>8}  {'measured':>8}  {'meas/model':>10}  {'gamma':>8}"]
        for r in self.rows:
            measured = "failed" if r["measured"] is None else f"{r['measured']:.4f}"
            ratio = "-" if r["measured_over_model"] is None else f"{r['measured_over_model']:.4f}"
            out.append(f"{r['frequency']:>10.4g}  {r['ideal']:>8.4f}  {r['model']:>8.4f}  {measured:>8}  "
                       f"{ratio:>10}  {gamma:>8}")
        peak = self.peak()
        if peak is not None:
            out.append(f"peak measured {peak['measured']:.4f} at {peak['frequency']:g} rad/s; H-infinity norm "
                       f"(ideal plant) {d.hinf_norm[0]:.4f} at {d.hinf_norm[1]:.3g} rad/s; gamma {gamma}")
        bad = self.exceeded
        out.append(f"ABOVE gamma at {', '.join(f'{w:g}' for w in bad)} rad/s: {self.directory}" if bad
                   else f"every measured gain below gamma: {self.directory}")
        return out

    def write(self) -> list[Path]:
        """attenuation.csv, attenuation.json and attenuation.png in the sweep directory."""
        from uavform.orchestrator.runs.csv_files import csv_text

        csv = write_text_atomically(self.directory / "attenuation.csv", csv_text(self.frame()))
        meta = write_text_atomically(self.directory / "attenuation.json",
                                     json.dumps(self.as_dict(), indent=2, allow_nan=False) + "\n")
        return [csv, meta, attenuation_figure(self, self.directory / "attenuation.png")]


def _stacked(path: Path, columns: Sequence[str], n_uavs: int) -> tuple[np.ndarray, np.ndarray]:
    """``(t, values)`` of a trajectories.csv: the times (s) and, per time, ``columns`` of every
    UAV stacked per UAV (UAV 1's columns first)."""
    frame = pd.read_csv(path, usecols=["time", "uav", *columns])
    frame = frame.sort_values(["time", "uav"], kind="stable")
    t = frame["time"].to_numpy()[::n_uavs]
    values = frame[list(columns)].to_numpy().reshape(len(t), n_uavs * len(columns))
    return t, values


def measure_attenuation(design: AttenuationDesign, directory: Path) -> AttenuationReport:
    """The measured gain of every frequency's run in the sweep ``directory`` (runs/NNNNN), its
    reference subtracted (module docstring)."""
    scenario = design.scenario
    n, N, step = scenario.formation.dimension, scenario.graph.N, scenario.run.step
    z_cols = [f"z{k}" for k in range(1, scenario.design_weights().m + 1)]  # 2n, or 3n with integral action
    omega_cols = ["omega_x", "omega_y", "omega_z"][:n]
    runs = directory / "runs"
    reference_path = runs / f"{len(design.points):05d}" / "trajectories.csv"
    t_ref, z_ref = _stacked(reference_path, z_cols, N) if reference_path.is_file() else (None, None)
    rows = []
    for k, point in enumerate(design.points):
        w = point.case.omega
        row: dict[str, Any] = {"frequency": w, "ideal": point.ideal, "model": point.case.gain, "measured": None,
                               "measured_over_model": None, "duration": point.duration,
                               "log_rate": point.log_rate, "run": k, "status": _status(runs / f"{k:05d}")}
        path = runs / f"{k:05d}" / "trajectories.csv"
        if row["status"] == "completed" and path.is_file() and t_ref is not None:
            t, z = _stacked(path, z_cols, N)
            _, omega = _stacked(path, omega_cols, N)
            index = np.rint(t_ref / step).astype(np.int64)
            at = np.searchsorted(index, np.rint(t / step).astype(np.int64))
            if at.max(initial=0) < len(index) and np.array_equal(index[np.minimum(at, len(index) - 1)],
                                                                  np.rint(t / step).astype(np.int64)):
                try:
                    gain = measured_gain(t, z - z_ref[at], omega, w, settle=design.settle)
                except ValueError as exc:  # a log too short for the fit: no measurement, said so
                    log.warning("run %d (%g rad/s): not measured: %s", k, w, exc)
                else:
                    row["measured"], row["measured_over_model"] = gain, gain / point.case.gain
            else:
                log.warning("run %d: its log times are not the reference's; not measured", k)
        rows.append(row)
    return AttenuationReport(design, tuple(rows), directory)


def _status(run_dir: Path) -> str:
    try:
        return str(json.loads((run_dir / "run.json").read_text(encoding="utf-8")).get("status", "missing"))
    except (OSError, ValueError):
        return "missing"


def attenuation_figure(report: AttenuationReport, path: Path) -> Path:
    """Gain against frequency: the linear predictions (ideal plant, plant model) as lines, the
    measured gains as markers, gamma as a horizontal line; DC drawn at the left edge."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uavform.orchestrator.runs.figures import save_figure

    d = report.design
    positive = [r["frequency"] for r in report.rows if r["frequency"] > 0]
    low = min(positive, default=0.05) / 3
    high = max(positive, default=20.0) * 2
    grid = np.geomspace(low, high, 300)
    graph, weights = d.scenario.graph, d.scenario.design_weights()
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for label, responses, style in (("linear, ideal plant", IDEAL, "--"),
                                    ("linear, plant model", model_responses(d.scenario), "-")):
        G = disturbance_response(graph, weights, d.Kr, d.Kc, grid, responses)
        ax.semilogx(grid, np.linalg.norm(G, ord=2, axis=(1, 2)), style, label=label)
    measured = [(max(r["frequency"], low), r["measured"]) for r in report.rows if r["measured"] is not None]
    if measured:
        ax.semilogx(*zip(*measured), "o", color="k", label="measured (co-simulation)")
    if d.gamma is not None:
        ax.axhline(d.gamma, color="r", lw=1, label=f"gamma = {d.gamma:.3f} (Theorem 1)")
    ax.set_xlabel("disturbance frequency w (rad/s); DC at the left edge")
    ax.set_ylabel("gain from Omega to z, sigma_max")
    ax.set_title(f"{d.scenario.name}: disturbance attenuation, |Omega| = {d.amplitude:g} m/s^2")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)

