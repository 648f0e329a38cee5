"""The rules of [run], [plant], [saturation] and [synthesis]."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from uavform.controller.constraints import TIMESCALE_SEPARATION, DesignConstraints
from uavform.controller.lmi import check_depth_weight
from uavform.controller.synthesis import check_max_gamma
from uavform.orchestrator.scenario.bounds import (
    AUTO_DURATION_LIMIT,
    MAX_DISTURBANCE_FREQUENCY,
    MAX_FORCE,
    MAX_STEP,
    MAX_STEPS,
    MAX_TORQUE,
    MAX_TURBULENCE_ALTITUDE,
    MIN_STEP,
    MIN_TURBULENCE_AIRSPEED,
    WHOLE_STEPS_RTOL,
)
from uavform.orchestrator.scenario.checker import Checker
from uavform.orchestrator.scenario.errors import bound
from uavform.orchestrator.scenario.model import (
    DisturbanceSpec,
    GustSpec,
    RunSpec,
    SaturationSpec,
    SynthesisSpec,
    TurbulenceSpec,
    WindSpec,
)
from uavform.orchestrator.scenario.schema import PLANT_KEYS
from uavform.plant.tiltrotor import MODELLED, Parameter

if TYPE_CHECKING:
    from uavform.controller.law import FormationPlan


def check_run(c: Checker, raw: dict[str, Any], n_uavs: int, n: int) -> RunSpec:
    """``[run]``: positive settings, a step that divides the duration, the starts (m, ENU).
    ``duration = "auto"`` is checked as :data:`AUTO_DURATION_LIMIT` (the longest it can be) and
    resolved before the flight (:func:`uavform.orchestrator.analysis.preflight.auto_duration`)."""
    auto = raw["duration"] == "auto"
    if auto:
        raw = {**raw, "duration": AUTO_DURATION_LIMIT}
    for name in ("duration", "step", "altitude", "max_distance", "verdict_window", "tolerance",
                 "oscillation_tolerance"):
        if not raw[name] > 0:
            raise c.fail(f"run.{name}", f"must be > 0, got {raw[name]!r}")
    duration, step = raw["duration"], raw["step"]
    if not MIN_STEP <= step <= MAX_STEP:
        side = f">= {bound(MIN_STEP)} s" if step < MIN_STEP else f"<= {bound(MAX_STEP)} s"
        raise c.fail("run.step", f"must be {side} (allowed: in [{bound(MIN_STEP)}, "
                                 f"{bound(MAX_STEP)}] s), got {step!r}")
    if step > duration:
        raise c.fail("run.step", f"must be <= run.duration ({duration!r} s), got {step!r}")
    steps = duration / step  # <= 1e5 / 1e-4 = 1e9: no overflow
    if round(steps) > MAX_STEPS:
        raise c.fail("run.step", f"run.duration / run.step = {duration:g} s / {step:g} s = "
                                 f"{steps:.4g} steps; a flight takes at most "
                                 f"{bound(MAX_STEPS)} steps (raise run.step or lower "
                                 f"run.duration)")
    if abs(steps - round(steps)) > WHOLE_STEPS_RTOL * steps:
        below, above = math.floor(steps) * step, math.ceil(steps) * step
        nearest = " and ".join(f"{t:.6g} s" for t in (below, above) if t > 0)
        raise c.fail("run.duration", f"must be a whole number of run.step ({step:g} s): "
                                     f"{duration:g} s is {steps:.4g} steps (the flight "
                                     f"would stop short); the nearest are {nearest}")
    log_rate = raw.get("log_rate")
    if log_rate is not None:
        every = 1.0 / (log_rate * step) if log_rate > 0 else math.inf
        if not (math.isfinite(every) and every >= 1.0 - WHOLE_STEPS_RTOL
                and abs(every - round(every)) <= WHOLE_STEPS_RTOL * every):
            step_rate = 1.0 / step
            raise c.fail("run.log_rate", f"must be > 0 and divide the step rate 1 / run.step = "
                                         f"{step_rate:g} Hz into a whole number of steps (e.g. "
                                         f"{step_rate:g}, {step_rate / 2:g}, {step_rate / 10:g} Hz), "
                                         f"got {log_rate!r}")
    positions = raw.get("initial_positions")
    if positions is not None:
        c.per_uav(positions, "run.initial_positions", n_uavs)
        names = "(x, y)" if n == 2 else "(x, y, z)"
        for i, row in enumerate(positions):
            key, who = f"run.initial_positions[{i}]", f"UAV {i + 1}"
            if len(row) != n:
                raise c.fail(key, f"expected {n} numbers {names} (formation.dimension = {n}), "
                                  f"got {len(row)}", who)
            if n == 3 and not row[2] > 0:
                raise c.fail(key, f"start at or below the ground: z must be > 0 m, "
                                  f"got {row[2]!r}", who)
    return RunSpec(**{f.name: raw.get(f.name) for f in dataclasses.fields(RunSpec) if f.name != "duration_auto"},
                   duration_auto=auto)


def check_plant(c: Checker, raw: dict[str, Any], saturation: SaturationSpec,
                n_uavs: int) -> tuple[Mapping[str, float], Mapping[int, Mapping[str, float]]]:
    """``[plant]`` and ``[plant.uav.N]``: each parameter in the model's range, and plants that
    can hover. Returns every UAV's FMU parameters (``[plant]`` with the inner loops' model as
    ``assumed_<name>``) and, per UAV whose plant differs, the parameters that differ."""
    values: dict[str, float] = {}
    for name, parameter in PLANT_KEYS.items():
        values[name] = _plant_value(c, f"plant.{name}", parameter, raw[name])
    for name in MODELLED:  # the inner loops' model: as given, else the true value
        given = raw["assumed"].get(name)
        values[f"assumed_{name}"] = (values[name] if given is None
                                     else _plant_value(c, f"plant.assumed.{name}", PLANT_KEYS[name], given))
    _can_hover(c, values, saturation, "plant", "UAV")
    per_uav: dict[int, Mapping[str, float]] = {}
    for label, table in sorted(raw["uav"].items(), key=lambda item: int(item[0])):
        uav, key = int(label), f"plant.uav.{label}"
        if uav > n_uavs:
            raise c.fail(key, f"no such UAV: the graph has UAVs 1..{n_uavs}, got {uav}")
        own = dict(values)
        for name, given in table.items():
            if name != "assumed":
                own[name] = _plant_value(c, f"{key}.{name}", PLANT_KEYS[name], given)
        for name in MODELLED:  # UAV N's assumed, else [plant.assumed], else UAV N's true value
            given = table.get("assumed", {}).get(name, raw["assumed"].get(name))
            where = f"{key}.assumed.{name}" if name in table.get("assumed", {}) else f"plant.assumed.{name}"
            own[f"assumed_{name}"] = own[name] if given is None else _plant_value(c, where, PLANT_KEYS[name], given)
        _can_hover(c, own, saturation, key, f"UAV {uav}")
        differ = {name: value for name, value in own.items() if value != values[name]}
        if differ:
            per_uav[uav] = MappingProxyType(differ)
    return MappingProxyType(values), MappingProxyType(per_uav)


def _can_hover(c: Checker, values: Mapping[str, float], saturation: SaturationSpec, table: str, who: str) -> None:
    """The plant of ``values`` (``table``'s, for ``who``) can hover below the propeller force limit."""
    per_propeller = values["mass"] * values["gravity"] / 4
    f_max = saturation.propeller_force[1]
    if per_propeller >= f_max:
        changed = [k for k in ("mass", "gravity") if values[k] != PLANT_KEYS[k].default]
        key = f"{table}.{changed[0]}" if changed else "saturation.propeller_force"
        raise c.fail(key, f"the plant cannot hover: mass * gravity / 4 = "
                          f"{per_propeller:.4g} N per propeller >= the upper propeller "
                          f"force limit {f_max:g} N (saturation.propeller_force)", "" if table == "plant" else who)


def _plant_value(c: Checker, key: str, parameter: Parameter, value: float) -> float:
    """``value`` of the plant ``parameter`` (named ``key`` in errors), in the model's range."""
    if not parameter.in_range(value):
        unit = f" ({parameter.unit})" if parameter.unit not in ("", "1") else ""
        raise c.fail(key, f"must be {parameter.range_text()}{unit}, got {value!r}")
    return value


def check_saturation(c: Checker, raw: dict[str, Any]) -> SaturationSpec:
    """``[saturation]``: ordered pairs, forces >= 0 N, a symmetric tilt torque range (N.m)."""
    bounds: dict[str, tuple[float, float]] = {}
    for name, unit in (("propeller_force", "N"), ("tilt_torque", "N.m")):
        key = f"saturation.{name}"
        pair = tuple(raw[name])
        if len(pair) != 2:
            raise c.fail(key, f"expected [lower, upper] ({unit}), got {len(pair)} numbers")
        lower, upper = pair
        if not lower < upper:
            raise c.fail(key, f"lower bound must be < upper bound, got "
                              f"[{lower!r}, {upper!r}] {unit}")
        bounds[name] = (lower, upper)
    lower, upper = bounds["propeller_force"]
    if lower < 0:
        raise c.fail("saturation.propeller_force",
                     f"lower bound must be >= 0 N (propellers only push), got {lower!r}")
    if upper > MAX_FORCE:
        raise c.fail("saturation.propeller_force", f"upper bound must be <= "
                                                   f"{bound(MAX_FORCE)} N, got {upper!r}")
    lower, upper = bounds["tilt_torque"]
    if lower != -upper:
        # The plant takes one limit, tau_max, and clamps to [-tau_max, tau_max] (the
        # paper's limits are symmetric too); an asymmetric range would fly one range and
        # plot another.
        raise c.fail("saturation.tilt_torque",
                     f"must be symmetric, [-t, t] (the plant takes one limit, tau_max), "
                     f"got [{lower!r}, {upper!r}] N.m")
    if upper > MAX_TORQUE:
        raise c.fail("saturation.tilt_torque", f"upper bound must be <= "
                                               f"{bound(MAX_TORQUE)} N.m, got {upper!r}")
    return SaturationSpec(**bounds)


def check_synthesis(c: Checker, raw: dict[str, Any], n: int, plant: Mapping[str, float]) -> SynthesisSpec:
    """``[synthesis]``: weight matrices of the formation's dimension ``n``, max_gamma > 0, the
    design constraints (the default max_frequency from the ``plant``'s tilt-reference bandwidth)."""
    shapes = {"C": (2 * n, 2 * n, "2n x 2n"), "D": (2 * n, n, "2n x n"),
              "Dd": (2 * n, n, "2n x n")}
    matrices: dict[str, np.ndarray | None] = {}
    for name, (rows, cols, text) in shapes.items():
        value = raw[name]
        if value is None:
            matrices[name] = None
            continue
        got = (len(value), len(value[0]))
        if got != (rows, cols):
            raise c.fail(f"synthesis.{name}", f"expected a {rows} x {cols} matrix "
                                              f"({text}, n = {n}), got {got[0]} x {got[1]}")
        array = np.array(value, dtype=float)
        array.setflags(write=False)
        matrices[name] = array
    max_gamma = raw["max_gamma"]
    c.build("synthesis", check_max_gamma, max_gamma)  # the rule synthesize() applies
    frequency = raw.get("max_frequency", plant["tilt_ref_bandwidth"] / TIMESCALE_SEPARATION)
    constraints = {"max_gain": raw["max_gain"], "min_decay": raw["min_decay"], "max_frequency": frequency,
                   "min_damping": raw["min_damping"]}
    c.build("synthesis", DesignConstraints, **constraints)  # the rules synthesize() applies
    depth_weight = raw["depth_weight"]
    if depth_weight is not None:
        c.build("synthesis", check_depth_weight, depth_weight)
    return SynthesisSpec(solver=raw["solver"], gains=raw["gains"], max_gamma=max_gamma,
                         gain_scale=raw["gain_scale"], **matrices, **constraints, depth_weight=depth_weight)


def _three(c: Checker, key: str, values: Any, unit: str) -> tuple[float, float, float]:
    """Three numbers [east, north, up] (``unit``, ENU; their range is the schema's)."""
    out = tuple(float(v) for v in values)
    if len(out) != 3:
        raise c.fail(key, f"expected 3 numbers [east, north, up] ({unit}, ENU), got {len(out)}")
    return out  # type: ignore[return-value]


def _uavs(c: Checker, key: str, entry: dict[str, Any], n_uavs: int) -> tuple[int, ...]:
    """The entry's ``uavs`` (default: every UAV), each an id of 1..N once."""
    uavs = tuple(entry["uavs"]) if "uavs" in entry else tuple(range(1, n_uavs + 1))
    for uav in uavs:
        if not 1 <= uav <= n_uavs:
            raise c.fail(f"{key}.uavs", f"UAV {uav} does not exist (graph.uavs = {n_uavs})")
    if len(set(uavs)) != len(uavs) or not uavs:
        raise c.fail(f"{key}.uavs", f"expected UAV ids, each once, got {list(uavs)}")
    return uavs


def check_wind(c: Checker, raw: dict[str, Any], n_uavs: int, formation: FormationPlan, run: RunSpec) -> WindSpec:
    """``[wind]``: the steady wind and each gust: three components (m/s, ENU), a duration > 0,
    UAV ids once each; the turbulence (:func:`_turbulence`)."""
    gusts = []
    for k, entry in enumerate(raw["gusts"]):
        key = f"wind.gusts[{k}]"
        if not entry["duration"] > 0:
            raise c.fail(f"{key}.duration", f"must be > 0 s, got {entry['duration']!r}")
        gusts.append(GustSpec(float(entry["start"]), float(entry["duration"]),
                              _three(c, f"{key}.amplitude", entry["amplitude"], "m/s"), _uavs(c, key, entry, n_uavs)))
    steady = _three(c, "wind.steady", raw["steady"], "m/s")
    turbulence = None if raw["turbulence"] is None else _turbulence(c, raw["turbulence"], steady, formation, run)
    return WindSpec(steady, tuple(gusts), turbulence)


def _turbulence(c: Checker, raw: dict[str, Any], steady: tuple[float, float, float], formation: FormationPlan,
                run: RunSpec) -> TurbulenceSpec:
    """``[wind.turbulence]``: an intensity, or sigma and length_scale (three each); the altitude
    of the intensity's scales (default: where the formation flies), the airspeed and the
    direction of u (default: the fastest leader's velocity relative to the steady wind)."""
    from uavform.orchestrator.cosim.turbulence import DrydenParameters

    key = "wind.turbulence"
    intensity, sigma, scale = raw["intensity"], raw["sigma"], raw["length_scale"]
    if intensity is not None and (sigma is not None or scale is not None):
        raise c.fail(f"{key}.intensity", "give an intensity or sigma and length_scale, not both")
    if intensity is None and (sigma is None or scale is None):
        raise c.fail(key, 'needs an intensity ("light", "moderate" or "severe") or both sigma and length_scale')
    altitude = raw.get("altitude")
    if intensity is not None:
        if altitude is None:
            altitude = run.altitude if formation.dimension == 2 else max(
                float(formation.leaders[g - 1].position[2] + h[2]) for g, h in zip(formation.groups, formation.offsets))
        if not 0 < altitude <= MAX_TURBULENCE_ALTITUDE:
            where = f"{key}.altitude" if "altitude" in raw else key
            raise c.fail(where, f"the low-altitude Dryden form needs an altitude in (0, {bound(MAX_TURBULENCE_ALTITUDE)}]"
                                f" m, got {altitude!r}")
        parameters = DrydenParameters.low_altitude(intensity, altitude)
        sigma, scale = parameters.sigma, parameters.length_scale
    elif altitude is not None:
        raise c.fail(f"{key}.altitude", "sets the scales of an intensity; sigma and length_scale are given")
    else:
        sigma, scale = _three(c, f"{key}.sigma", sigma, "m/s"), _three(c, f"{key}.length_scale", scale, "m")
        for k, value in enumerate(scale):
            if not value > 0:
                raise c.fail(f"{key}.length_scale[{k}]", f"must be > 0 m, got {value!r}")
    relative = [np.array([*leader.velocity, 0.0][:3], dtype=float) - np.asarray(steady) for leader in formation.leaders]
    fastest = max(relative, key=lambda v: float(np.linalg.norm(v)))
    airspeed = raw.get("airspeed")
    if airspeed is None:
        airspeed = max(float(np.linalg.norm(fastest)), MIN_TURBULENCE_AIRSPEED)
    elif not airspeed > 0:
        raise c.fail(f"{key}.airspeed", f"must be > 0 m/s, got {airspeed!r}")
    horizontal = float(np.hypot(fastest[0], fastest[1]))
    direction = (1.0, 0.0) if horizontal == 0 else (float(fastest[0] / horizontal), float(fastest[1] / horizontal))
    return TurbulenceSpec(tuple(float(v) for v in sigma), tuple(float(v) for v in scale),  # type: ignore[arg-type]
                          float(airspeed), direction, bool(raw["correlated"]), float(raw["start"]), intensity,
                          None if intensity is None else float(altitude))


def check_disturbances(c: Checker, raw: list[dict[str, Any]], n_uavs: int, n: int) -> tuple[DisturbanceSpec, ...]:
    """``[[disturbances]]``: per entry, three amplitude components (no vertical one for a
    command on a planar formation), UAV ids once each, the frequencies its shape needs (and no
    other), and a window ``start < stop`` (s; no stop: to the end of the flight)."""
    out = []
    for k, entry in enumerate(raw):
        key = f"disturbances[{k}]"
        amplitude = _three(c, f"{key}.amplitude", entry["amplitude"], "m/s^2")
        if entry["kind"] == "command" and n == 2 and amplitude[2] != 0.0:
            raise c.fail(f"{key}.amplitude", f"a command disturbance on a planar formation (formation.dimension "
                                             f"= 2) acts on east and north only: up must be 0, got {amplitude[2]!r}")
        uavs = _uavs(c, key, entry, n_uavs)
        shape, frequency, frequencies = entry["shape"], entry["frequency"], entry["frequencies"]
        needs = {"step": (), "sine": ("frequency",), "chirp": ("frequencies",)}[shape]
        for name, given in (("frequency", frequency), ("frequencies", frequencies)):
            if (given is not None) != (name in needs):
                problem = "needs" if given is None else "takes no"
                raise c.fail(f"{key}.{name}" if given is not None else key,
                             f'shape "{shape}" {problem} {name}')
        values = (frequency,) if frequency is not None else tuple(frequencies or ())
        if shape == "chirp" and len(values) != 2:
            raise c.fail(f"{key}.frequencies", f"expected [w0, w1] (rad/s), got {len(values)} numbers")
        for w in values:
            if not 0 < w <= MAX_DISTURBANCE_FREQUENCY:
                raise c.fail(f"{key}.{'frequency' if shape == 'sine' else 'frequencies'}",
                             f"must be in (0, {bound(MAX_DISTURBANCE_FREQUENCY)}] rad/s, got {w!r}")
        start, stop = entry["start"], entry["stop"]
        if shape == "chirp" and stop is None:
            raise c.fail(key, 'shape "chirp" needs a stop (its sweep runs from start to stop)')
        if stop is not None and not stop > start:
            raise c.fail(f"{key}.stop", f"must be > start ({start!r} s), got {stop!r}")
        phase = _three(c, f"{key}.phase", entry["phase"], "rad")
        if shape != "sine" and any(phase):
            raise c.fail(f"{key}.phase", f'shape "{shape}" takes no phase (a sine only), got {list(phase)}')
        out.append(DisturbanceSpec(entry["kind"], uavs, shape, amplitude,  # type: ignore[arg-type]
                                   tuple(float(w) for w in values), float(start),
                                   math.inf if stop is None else float(stop), phase))
    return tuple(out)
