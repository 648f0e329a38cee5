"""The key schema: the single list of allowed scenario keys (:data:`SCHEMA`), with their types,
units, defaults and allowed values, and the lookups the validation and the overrides share."""

from __future__ import annotations

import math

import dataclasses
import difflib
import functools
import re
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any

from uavform.comms.emulation import GilbertElliott, LinkImpairment
from uavform.comms.ground_station import DEFAULT_ORIGIN
from uavform.comms.messages import MAX_SYSTEM_ID
from uavform.comms.neighbours import DEFAULT_STALE_POLICY, DEFAULT_STALE_TIMEOUT, STALE_POLICIES
from uavform.comms.network import DEFAULT_HEARTBEAT_HZ, DEFAULT_RATE_HZ, DEFAULT_SIGNING
from uavform.controller.constraints import TIMESCALE_SEPARATION
from uavform.controller.formation_shapes import DEFAULT_SPACING, SHAPES
from uavform.controller.graph import TOPOLOGIES, Edge
from uavform.controller.law import COMPENSATIONS
from uavform.controller.model import DEFAULT_INTEGRAL_WEIGHT
from uavform.controller.solvers import DEFAULT_SOLVER, SOLVERS
from uavform.orchestrator.scenario.bounds import (
    AUTO_DURATION_LIMIT, AUTO_DURATION_MARGIN, MAX_ACCELERATION, MAX_ALTITUDE, MAX_DELAY, MAX_DISTANCE, MAX_DURATION, MAX_FORCE,
    MAX_GAIN_SCALE, MAX_NAME_LENGTH, MAX_POSITION, MAX_RATE, MAX_SEED, MAX_SPEED, MAX_SPREAD,
    MAX_STEP, MAX_STEPS, MAX_TORQUE, MAX_WEIGHT, MAX_WIND, MIN_STEP, MAX_DISTURBANCE_FREQUENCY,
    MAX_TURBULENCE_ALTITUDE, MAX_TURBULENCE_SCALE, MIN_TURBULENCE_AIRSPEED,
)
from uavform.orchestrator.scenario.errors import bound, toml_literal
from uavform.orchestrator.scenario.model import DISTURBANCE_KINDS, DISTURBANCE_SHAPES, TURBULENCE_INTENSITIES
from uavform.plant.tiltrotor import MODELLED, PARAMETERS, Parameter, flight_parameter


class Kind(Enum):
    """The TOML type a key must have."""

    STRING = "string"
    BOOLEAN = "boolean"
    INTEGER = "integer"
    NUMBER = "number"
    INTEGERS = "array of integers"
    NUMBERS = "array of numbers"
    ROWS = "array of arrays of numbers"
    MATRIX = "matrix (array of rows of numbers)"
    TABLE = "table"
    TABLES = "array of tables"


class _Marker(Enum):
    REQUIRED = "required"
    DERIVED = "derived"


#: Default of a key that must be present.
REQUIRED = _Marker.REQUIRED
#: Default of a key whose default depends on other keys (described in ``KeySpec.default_text``).
DERIVED = _Marker.DERIVED


@dataclass(frozen=True)
class KeySpec:
    """One allowed scenario key.

    ``path`` is dotted; ``[]`` marks the elements of an array of tables (``graph.edges[]``).
    ``choices``, ``minimum``, ``maximum`` (both inclusive) and ``magnitude`` (|value| <=
    magnitude) apply to a scalar or to each element of an array; ``reason`` is added to the
    message of a value above ``maximum``. ``allowed`` is the human-readable range, including
    checks that involve other keys. ``label``: the quantity in a few words, without its unit
    (``"communication delay"``), for the axes and legends of figures
    (:mod:`uavform.orchestrator.analysis.labels`); empty: the figures show the key itself.
    """

    path: str
    kind: Kind
    default: Any = REQUIRED
    unit: str = ""
    allowed: str = ""
    doc: str = ""
    choices: tuple[Any, ...] | None = None
    minimum: int | float | None = None
    default_text: str = ""
    maximum: int | float | None = None
    magnitude: float | None = None
    reason: str = ""
    unbounded: bool = False
    """A number key that also takes ``inf`` (TOML's infinity): no bound."""
    words: tuple[str, ...] = ()
    """Strings a number key also takes (``run.duration = "auto"``)."""
    label: str = ""

    @property
    def default_repr(self) -> str:
        """The default as written in the docs."""
        if self.default_text:
            return self.default_text
        if self.default is REQUIRED:
            return "required"
        if self.default is None:
            return "absent"
        return toml_literal(self.default)


_ENU = "ENU world frame"
NAME_RULE = (f"1 to {MAX_NAME_LENGTH} characters: ASCII letters, digits, '.', '_', '-'; "
              "not starting with '.'")
#: A scenario name is one plain path component: :data:`NAME_RULE` (the leading '.' is checked
#: apart; it also rules out "." and "..").
NAME = re.compile(rf"[A-Za-z0-9._-]{{1,{MAX_NAME_LENGTH}}}", re.ASCII)

_PROBABILITY = "in [0, 1]"
_DURATION = f"in [0, {bound(MAX_DELAY)}]"
_POSITIONS = f"each in [-{bound(MAX_POSITION)}, {bound(MAX_POSITION)}]"
_INSTANT = {"unit": "s", "maximum": MAX_DURATION}
_START = f"in [0, {bound(MAX_DURATION)}]"
_END = f"> start, <= {bound(MAX_DURATION)}"
_INHERIT = "inherited (per-sender override, else comms.default)"
# Defaults of the domain (one home each: the module the concept belongs to).
_IDEAL = LinkImpairment()
_PLANT = {p.name: p for p in PARAMETERS}


def _field_default(cls: type, name: str) -> Any:
    """The default of the dataclass field ``cls.name``, its one home."""
    return next(f.default for f in dataclasses.fields(cls) if f.name == name)


def _either(choices: tuple[str, ...]) -> str:
    """``'"a", "b" or "c"'``: the allowed text of a string key with these choices."""
    literals = [toml_literal(c) for c in choices]
    return f"{', '.join(literals[:-1])} or {literals[-1]}"


def _impairment_keys(prefix: str, inherited: bool) -> tuple[KeySpec, ...]:
    """The link-impairment keys (``uavform.comms.emulation.LinkImpairment``) of the table ``prefix``.

    In ``[comms.default]`` every key has the ideal link's default; in a per-link or per-sender
    override an absent key is inherited (:data:`DERIVED`).
    """

    def default(value: Any, text: str = "") -> dict[str, Any]:
        if inherited:
            return {"default": DERIVED, "default_text": _INHERIT}
        return {"default": value, "default_text": text}

    p = prefix
    return (
        KeySpec(f"{p}.delay", Kind.NUMBER, **default(_IDEAL.delay), unit="s", allowed=_DURATION,
                maximum=MAX_DELAY, doc="Constant one-way latency (simulation time).", label="communication delay"),
        KeySpec(f"{p}.jitter", Kind.NUMBER, **default(_IDEAL.jitter), unit="s", allowed=_DURATION,
                maximum=MAX_DELAY,
                doc="Extra latency abs(N(0, jitter)): jitter is the std. dev. of the normal whose "
                    "absolute value is added.", label="delay jitter (std. dev.)"),
        KeySpec(f"{p}.loss", Kind.NUMBER, **default(_IDEAL.loss), unit="probability",
                allowed=_PROBABILITY,
                doc="Bernoulli loss probability per packet (on top of gilbert_elliott).",
                label="packet loss probability"),
        KeySpec(f"{p}.duplicate", Kind.NUMBER, **default(_IDEAL.duplicate), unit="probability",
                allowed=_PROBABILITY,
                doc="Probability that a delivered packet is delivered twice.", label="packet duplication probability"),
        KeySpec(f"{p}.duplicate_delay", Kind.NUMBER, **default(_IDEAL.duplicate_delay), unit="s",
                allowed=_DURATION, maximum=MAX_DELAY,
                doc="Delay of the duplicate copy after the original.", label="delay of a duplicate"),
        KeySpec(f"{p}.reorder", Kind.NUMBER, **default(_IDEAL.reorder), unit="probability",
                allowed=_PROBABILITY,
                doc="Probability that a delivered packet gets the extra latency reorder_delay.",
                label="packet reordering probability"),
        KeySpec(f"{p}.reorder_delay", Kind.NUMBER, **default(_IDEAL.reorder_delay), unit="s", allowed=_DURATION,
                maximum=MAX_DELAY,
                doc="Extra latency of a reordered packet (later packets can overtake it).",
                label="extra delay of a reordered packet"),
        KeySpec(f"{p}.gilbert_elliott", Kind.TABLE, **default(_IDEAL.gilbert_elliott, "absent: no bursty loss"),
                doc="Bursty loss: a good/bad Markov chain stepped once per packet, starting "
                    "good (inline table; replaces the inherited one as a whole)."),
        KeySpec(f"{p}.gilbert_elliott.p_good_to_bad", Kind.NUMBER, REQUIRED,
                unit="probability", allowed=_PROBABILITY,
                doc="Probability per packet of moving good -> bad.", label="burst-loss probability good -> bad"),
        KeySpec(f"{p}.gilbert_elliott.p_bad_to_good", Kind.NUMBER, REQUIRED,
                unit="probability", allowed=_PROBABILITY,
                doc="Probability per packet of moving bad -> good.", label="burst-loss probability bad -> good"),
        KeySpec(f"{p}.gilbert_elliott.loss_good", Kind.NUMBER, _field_default(GilbertElliott, "loss_good"), unit="probability",
                allowed=_PROBABILITY, doc="Loss probability in the good state.", label="loss probability, good state"),
        KeySpec(f"{p}.gilbert_elliott.loss_bad", Kind.NUMBER, _field_default(GilbertElliott, "loss_bad"), unit="probability",
                allowed=_PROBABILITY, doc="Loss probability in the bad state.", label="loss probability, bad state"),
        KeySpec(f"{p}.outages", Kind.TABLES, **default(_IDEAL.outages, "[] (none)"),
                doc="Link outages: packets sent in [start, end) on the link are lost (an array "
                    "replaces the inherited one; [] clears it)."),
        KeySpec(f"{p}.outages[].start", Kind.NUMBER, REQUIRED, allowed=_START, minimum=0,
                **_INSTANT, doc="First instant of the outage (simulation time)."),
        KeySpec(f"{p}.outages[].end", Kind.NUMBER, REQUIRED, allowed=_END, **_INSTANT,
                doc="End of the outage (excluded)."),
    )


#: The name, in a key path, of a table named by a UAV id (``plant.uav.<N>``: ``[plant.uav.3]``).
UAV_ID = "<N>"

#: FMU parameters (``uavform.plant.tiltrotor.PARAMETERS``) that a scenario sets somewhere else than in
#: ``[plant]``: name -> where they belong (quoted in the error for ``plant.<name>``).
PLANT_SET_ELSEWHERE: Mapping[str, str] = {
    "x0": "each UAV's start is run.initial_positions (and run.initial_spread), set by the master",
    "y0": "each UAV's start is run.initial_positions (and run.initial_spread), set by the master",
    "z0": "each UAV's start is run.initial_positions (n = 3) or run.altitude (n = 2), set by the "
          "master",
    "yaw0": "the initial yaw is set by the master (every UAV starts at yaw 0)",
    "f_min": "the propeller force range is saturation.propeller_force",
    "f_max": "the propeller force range is saturation.propeller_force",
    "tau_max": "the tilt torque range is saturation.tilt_torque",
    "alt_hold": "it is derived from formation.dimension (1 for n = 2, 0 for n = 3)",
    **{f"assumed_{name}": f"what the inner loops assume is plant.assumed.{name}" for name in MODELLED},
}
#: The plant parameters ``[plant]`` can set, by name, as the model declares them but with the
#: range measured to fly (``uavform.plant.tiltrotor.FLIGHT_RANGES``), not the model's.
PLANT_KEYS: Mapping[str, Parameter] = {p.name: flight_parameter(p.name) for p in PARAMETERS
                                       if p.name not in PLANT_SET_ELSEWHERE}


def _plant_number(path: str, name: str, default: Any, default_text: str, doc: str) -> KeySpec:
    """The key ``path`` of the plant parameter ``name``: its unit, range and label are the model's."""
    parameter = PLANT_KEYS[name]
    return KeySpec(path, Kind.NUMBER, default, unit=parameter.unit, default_text=default_text, label=parameter.description,
                   allowed=", ".join(filter(None, (parameter.range_text(), "finite"))), doc=doc)


def _plant_keys() -> tuple[KeySpec, ...]:
    """``[plant]``: one number key per entry of ``uavform.plant.tiltrotor.PARAMETERS`` not set
    elsewhere; ``[plant.assumed]``: one per parameter the inner loops model; ``[plant.uav.N]``
    and ``[plant.uav.N.assumed]``: both again, for UAV N."""
    uav = f"plant.uav.{UAV_ID}"
    return (
        KeySpec("plant", Kind.TABLE, {}, default_text="all defaults (the model's)",
                doc="Parameters of every UAV's plant FMU (uavform.plant.tiltrotor.PARAMETERS, docs/plant.md)."),
        *(_plant_number(f"plant.{p.name}", p.name, float(p.default), "",
                        p.description[:1].upper() + p.description[1:] + ("; assumed value." if p.assumed else "."))
          for p in PLANT_KEYS.values()),
        KeySpec("plant.assumed", Kind.TABLE, {}, default_text="the true values ([plant])",
                doc="The inner loops' model of the airframe (their drag compensation, allocation and "
                    "feed-forwards): absent keys are the [plant] values, a model that is exact."),
        *(_plant_number(f"plant.assumed.{name}", name, DERIVED, f"plant.{name}",
                        f"The {name} the inner loops assume; the airframe has plant.{name}.")
          for name in MODELLED),
        KeySpec("plant.uav", Kind.TABLE, {}, default_text="none (every UAV has [plant])",
                allowed="tables named by UAV id, 1..N",
                doc="Per-UAV plants: [plant.uav.N] and [plant.uav.N.assumed] override [plant] and "
                    "[plant.assumed] for UAV N alone."),
        KeySpec(uav, Kind.TABLE, DERIVED, default_text="absent: UAV N has [plant]", allowed="N a UAV id in 1..N",
                doc="UAV N's airframe: absent keys are [plant]'s."),
        *(_plant_number(f"{uav}.{name}", name, DERIVED, f"plant.{name}", f"UAV N's {name}.") for name in PLANT_KEYS),
        KeySpec(f"{uav}.assumed", Kind.TABLE, DERIVED, default_text="absent: [plant.assumed]",
                doc="What UAV N's inner loops assume: absent keys are [plant.assumed]'s, else UAV N's "
                    "true values."),
        *(_plant_number(f"{uav}.assumed.{name}", name, DERIVED, f"plant.assumed.{name}, else plant.uav.N.{name}",
                        f"The {name} UAV N's inner loops assume.")
          for name in MODELLED),
    )


SCHEMA: tuple[KeySpec, ...] = (
    KeySpec("name", Kind.STRING, DERIVED, allowed=NAME_RULE,
            doc="Short name of the scenario, used in result directory names.",
            default_text="the file name without .toml"),
    KeySpec("description", Kind.STRING, "", doc="Free text describing the scenario."),
    KeySpec("seed", Kind.INTEGER, 0, allowed=f">= 0, <= {bound(MAX_SEED)}", minimum=0,
            maximum=MAX_SEED, reason="the largest TOML integer",
            doc="Seed of the run: every random choice (link emulation, initial spread) "
                "derives from it.", label="seed"),
    # [origin]
    KeySpec("origin", Kind.TABLE, {}, default_text="PX4 SITL's home (Zurich)",
            doc="Where the ENU origin (0, 0, 0) is on Earth, for the ground-station stream "
                "(gcs.tlog, --mavlink-out: GLOBAL_POSITION_INT, GPS_GLOBAL_ORIGIN, HOME_POSITION); "
                "the flight itself is in local ENU coordinates and does not depend on it."),
    KeySpec("origin.lat", Kind.NUMBER, DEFAULT_ORIGIN.lat, unit="deg", allowed="in [-90, 90]",
            minimum=-90.0, maximum=90.0, doc="WGS-84 latitude of the ENU origin."),
    KeySpec("origin.lon", Kind.NUMBER, DEFAULT_ORIGIN.lon, unit="deg", allowed="in [-180, 180]",
            minimum=-180.0, maximum=180.0, doc="WGS-84 longitude of the ENU origin."),
    KeySpec("origin.alt", Kind.NUMBER, DEFAULT_ORIGIN.alt, unit="m", allowed="in [-11000, 100000]",
            minimum=-11000.0, maximum=100000.0,
            doc="Altitude of the ENU origin above mean sea level (z = 0 m; gcs.tlog's alt = origin.alt + z)."),
    # [graph]
    KeySpec("graph", Kind.TABLE, REQUIRED, doc="Communication graph between the UAVs."),
    KeySpec("graph.uavs", Kind.INTEGER, REQUIRED, allowed=f">= 1, <= {MAX_SYSTEM_ID - 1}; N + L <= {MAX_SYSTEM_ID}",
            minimum=1, maximum=MAX_SYSTEM_ID - 1, reason=f"MAVLink system ids: N + leaders <= {MAX_SYSTEM_ID}",
            doc="Number of UAVs N; UAV ids are 1..N."),
    KeySpec("graph.topology", Kind.STRING, None, allowed=f"{_either(TOPOLOGIES)}; not with graph.edges",
            choices=TOPOLOGIES, default_text="absent: graph.edges as given",
            doc="A named graph instead of graph.edges: its edges receiver <- sender and, when graph.theta is absent, "
                "its leader-informed UAVs (\"Formation shorthand\" below)."),
    KeySpec("graph.weight", Kind.NUMBER, DERIVED, default_text=f"{_field_default(Edge, 'weight')!r}",
            allowed=f"> 0, <= {bound(MAX_WEIGHT)}; with graph.topology only", maximum=MAX_WEIGHT,
            doc="Weight w_ij of every edge of graph.topology."),
    KeySpec("graph.theta", Kind.INTEGERS, DERIVED, allowed="N entries, each 0 or 1",
            choices=(0, 1), default_text='required without graph.topology; with it: UAV 1 ("paper": UAVs 1 and 2)',
            doc="theta[i-1] = 1 when UAV i receives its virtual leader's state (Theta_N, Eq. 5)."),
    KeySpec("graph.edges", Kind.TABLES, DERIVED, default_text="[] (no links); with graph.topology: its edges",
            allowed="no duplicate receiver/sender pairs; every UAV reachable from a UAV with "
                    "theta = 1; not with graph.topology",
            doc="Directed links: UAV `receiver` receives information from UAV `sender`."),
    KeySpec("graph.edges[].receiver", Kind.INTEGER, REQUIRED, allowed="UAV id in 1..N",
            doc="UAV i of w_ij: the UAV that receives."),
    KeySpec("graph.edges[].sender", Kind.INTEGER, REQUIRED, allowed="UAV id in 1..N, != receiver",
            doc="UAV j of w_ij: the UAV that sends."),
    KeySpec("graph.edges[].weight", Kind.NUMBER, _field_default(Edge, "weight"), allowed=f"> 0, <= {bound(MAX_WEIGHT)}",
            maximum=MAX_WEIGHT,
            doc="Weight w_ij of the link in the Laplacian.", label="link weight"),
    # [formation]
    KeySpec("formation", Kind.TABLE, REQUIRED,
            doc="Groups and geometric offsets of the formation."),
    KeySpec("formation.dimension", Kind.INTEGER, 2, allowed="2 or 3", choices=(2, 3),
            doc="Dimension n of the formation law (2: planar x, y, the plant holds "
                "run.altitude; 3: x, y, z, the law commands the altitude too)."),
    KeySpec("formation.groups", Kind.INTEGERS, DERIVED, allowed="N entries, each a leader number "
            "1..L", minimum=1, default_text="every UAV in group 1",
            doc="groups[i-1] = number of the virtual leader UAV i follows."),
    KeySpec("formation.offsets", Kind.ROWS, DERIVED, unit="m",
            allowed=f"N rows of n numbers, {_POSITIONS}; not with formation.shape", magnitude=MAX_POSITION,
            default_text="required without formation.shape; with it: the shape's",
            doc=f"offsets[i-1] = h_i, UAV i's desired position relative to its group's virtual "
                f"leader ({_ENU}).", label="formation offsets"),
    KeySpec("formation.shape", Kind.STRING, None, allowed=f"{_either(SHAPES)}; not with formation.offsets",
            choices=SHAPES, default_text="absent: formation.offsets as given",
            doc="The offsets of each group's UAVs, in id order, as a line, circle, grid or V around their leader "
                "(\"Formation shorthand\" below).", label="formation shape"),
    KeySpec("formation.spacing", Kind.NUMBER, DERIVED, unit="m", default_text=f"{DEFAULT_SPACING!r}",
            allowed=f"> 0, finite; with formation.shape only; every offset within [-{bound(MAX_POSITION)}, "
                    f"{bound(MAX_POSITION)}]",
            doc="Distance between neighbouring UAVs of formation.shape (the smallest within a group).",
            label="formation spacing"),
    # [[leaders]]
    KeySpec("leaders", Kind.TABLES, REQUIRED, allowed="at least one; each used by a group",
            doc="Virtual leaders, numbered 1..L in file order: p_vl(t) = position + velocity * t."),
    KeySpec("leaders[].position", Kind.NUMBERS, REQUIRED, unit="m",
            allowed=f"n numbers, {_POSITIONS}", magnitude=MAX_POSITION,
            doc=f"Leader position at t = 0 ({_ENU}).", label="leader position"),
    KeySpec("leaders[].velocity", Kind.NUMBERS, DERIVED, unit="m/s",
            allowed=f"n numbers, each in [-{bound(MAX_SPEED)}, {bound(MAX_SPEED)}]",
            magnitude=MAX_SPEED,
            default_text="zeros (a fixed leader)", doc=f"Constant leader velocity ({_ENU}).", label="leader velocity"),
    # [saturation]
    KeySpec("saturation", Kind.TABLE, {}, default_text="all defaults",
            doc="Actuator limits of every UAV's inner loop."),
    KeySpec("saturation.propeller_force", Kind.NUMBERS, (_PLANT["f_min"].default, _PLANT["f_max"].default),
            unit="N",
            allowed=f"[lower, upper], 0 <= lower < upper <= {bound(MAX_FORCE)}",
            doc="Thrust range of each propeller (rotor frame, along the rotor axis).", label="propeller force range"),
    KeySpec("saturation.tilt_torque", Kind.NUMBERS, (-_PLANT["tau_max"].default, _PLANT["tau_max"].default),
            unit="N.m",
            allowed=f"[-t, t] (symmetric), 0 < t <= {bound(MAX_TORQUE)}",
            doc="Range of each rotor-inclination (tilt) torque, about the tilt axis.", label="tilt torque range"),
    # [plant]: generated from the model's parameter list
    *_plant_keys(),
    # [controller]
    KeySpec("controller", Kind.TABLE, {}, default_text="all defaults",
            doc="How each UAV's formation law (Eq. 4) uses what it receives."),
    KeySpec("controller.compensation", Kind.STRING, COMPENSATIONS[0],
            allowed=", ".join(f'"{c}"' for c in COMPENSATIONS), choices=COMPENSATIONS,
            doc='"none": received neighbour and leader states are used as they are (the paper\'s '
                'law); "predict": each is extrapolated at constant velocity by its age (the '
                "sender's sampling time travels in the message), which removes the steady lag "
                "of a communication delay (beyond the paper).", label="delay compensation"),
    KeySpec("controller.integral", Kind.BOOLEAN, False,
            doc="Integral action (beyond the paper): each UAV's law also integrates the position errors it forms "
                "from its own and received states, with gains from Theorem 1 on the integral model "
                "(docs/synthesis.md), so a constant disturbance or a steady wind leaves no offset; the "
                "anti-windup holds an axis's integrator while its command is at the plant's limit.",
                label="integral action"),
    KeySpec("controller.integral_weight", Kind.NUMBER, DEFAULT_INTEGRAL_WEIGHT, unit="1/s",
            allowed="finite, > 0", minimum=0,
            doc="Weight c_q of the integral state in the performance output (z gains a block c_q q~; with "
                "controller.integral only).", label="integral weight"),
    # [wind]
    KeySpec("wind", Kind.TABLE, {}, default_text="calm",
            doc="The wind the UAVs fly in (the FMUs' wind inputs: translational drag acts on the "
                "air-relative velocity, docs/plant.md); the inner loops see it only through their feedback."),
    KeySpec("wind.steady", Kind.NUMBERS, [0.0, 0.0, 0.0], unit=f"m/s, {_ENU}",
            allowed=f"3 numbers [east, north, up], each in [-{bound(MAX_WIND)}, {bound(MAX_WIND)}]",
            magnitude=MAX_WIND,
            doc="Steady wind velocity, the same for every UAV at every time. With the inner loop's drag "
                "compensation of the ground velocity, it acts on each UAV as a constant acceleration "
                "disturbance (drag / mass) * wind.", label="steady wind"),
    KeySpec("wind.turbulence", Kind.TABLE, None, default_text="absent: no turbulence",
            doc="Dryden turbulence (MIL-F-8785C, low altitude, as MATLAB's Dryden Wind Turbulence Model block) added "
                "to the steady wind, drawn from the seed's own stream (docs/robustness.md): intensity, or sigma "
                "and length_scale."),
    KeySpec("wind.turbulence.intensity", Kind.STRING, None, choices=TURBULENCE_INTENSITIES,
            allowed=f"{_either(TURBULENCE_INTENSITIES)}; or sigma and length_scale, not both",
            default_text="absent: sigma and length_scale",
            doc="MIL-F-8785C low-altitude intensity: W20 (the wind 20 ft above ground) of 15, 30, 45 knots; "
                "sigma and the length scales follow from it and the altitude.", label="turbulence intensity"),
    KeySpec("wind.turbulence.sigma", Kind.NUMBERS, None, unit="m/s",
            allowed=f"3 numbers [u, v, w], each in [0, {bound(MAX_WIND)}]; with length_scale, without intensity",
            minimum=0, maximum=MAX_WIND, default_text="from intensity",
            doc="Standard deviations of the longitudinal (along the mean airflow), lateral and vertical "
                "components.", label="turbulence std. dev."),
    KeySpec("wind.turbulence.length_scale", Kind.NUMBERS, None, unit="m",
            allowed=f"3 numbers [L_u, L_v, L_w], each in (0, {bound(MAX_TURBULENCE_SCALE)}]; with sigma",
            maximum=MAX_TURBULENCE_SCALE, default_text="from intensity",
            doc="Dryden length scales of the three components.", label="turbulence length scale"),
    KeySpec("wind.turbulence.altitude", Kind.NUMBER, DERIVED, unit="m",
            allowed=f"in (0, {bound(MAX_TURBULENCE_ALTITUDE)}] (the low-altitude form, below 1000 ft)",
            default_text="run.altitude (n = 2), else the highest planned altitude at t = 0",
            doc="Altitude above ground the intensity's sigma and length scales are taken at (below 10 ft: 10 ft, "
                "as MATLAB)."),
    KeySpec("wind.turbulence.airspeed", Kind.NUMBER, DERIVED, unit="m/s", allowed=f"in (0, {bound(MAX_SPEED)}]",
            default_text=f"the fastest leader's speed relative to wind.steady, at least {MIN_TURBULENCE_AIRSPEED:g}",
            doc="The speed V at which the frozen field is swept past the UAVs (Taylor): the filters' time "
                "constants are L / V. u lies along the mean airflow (leader velocity minus steady wind; east if "
                "none), v to its left, w up."),
    KeySpec("wind.turbulence.correlated", Kind.BOOLEAN, True,
            doc="true: one field for the whole formation (its size is small against the length scales); false: "
                "an independent field per UAV."),
    KeySpec("wind.turbulence.start", Kind.NUMBER, 0.0, unit="s", allowed=_START, minimum=0, maximum=MAX_DURATION,
            doc="When it starts blowing (simulation time); the field is stationary from then."),
    KeySpec("wind.gusts", Kind.TABLES, (), default_text="[] (none)",
            doc="1-cosine gusts added to the steady wind: amplitude / 2 (1 - cos(2 pi (t - start) / duration)) "
                "over [start, start + duration)."),
    KeySpec("wind.gusts[].start", Kind.NUMBER, REQUIRED, allowed=_START, minimum=0, **_INSTANT,
            doc="When the gust starts (simulation time)."),
    KeySpec("wind.gusts[].duration", Kind.NUMBER, REQUIRED, unit="s", allowed=f"> 0, <= {bound(MAX_DURATION)}",
            maximum=MAX_DURATION, doc="How long it blows (its peak is at the middle).", label="gust duration"),
    KeySpec("wind.gusts[].amplitude", Kind.NUMBERS, REQUIRED, unit=f"m/s, {_ENU}",
            allowed=f"3 numbers [east, north, up], each in [-{bound(MAX_WIND)}, {bound(MAX_WIND)}]",
            magnitude=MAX_WIND, doc="Peak gust velocity per axis.", label="gust amplitude"),
    KeySpec("wind.gusts[].uavs", Kind.INTEGERS, DERIVED, default_text="every UAV",
            allowed="UAV ids in 1..N, each once", doc="The UAVs it reaches."),
    # [[disturbances]]
    KeySpec("disturbances", Kind.TABLES, (), default_text="[] (none)",
            doc="External disturbances Omega on the UAVs (beyond the wind), added up where several act."),
    KeySpec("disturbances[].kind", Kind.STRING, REQUIRED, allowed=_either(DISTURBANCE_KINDS),
            choices=DISTURBANCE_KINDS,
            doc='"command": Omega added to the commanded acceleration on its way to the FMU, the paper\'s '
                'Bd = B (trajectories.csv logs the law\'s command without it); "force": a force mass * Omega on '
                "the airframe (the FMU's dist inputs), which the inner loops see only through their feedback."),
    KeySpec("disturbances[].uavs", Kind.INTEGERS, DERIVED, default_text="every UAV",
            allowed="UAV ids in 1..N, each once", doc="The UAVs it acts on."),
    KeySpec("disturbances[].shape", Kind.STRING, DISTURBANCE_SHAPES[0], allowed=_either(DISTURBANCE_SHAPES),
            choices=DISTURBANCE_SHAPES,
            doc='"step": amplitude from start to stop; "sine": amplitude * sin(frequency * (t - start)); '
                '"chirp": a sine whose frequency sweeps linearly from frequencies[0] to frequencies[1] over '
                "[start, stop)."),
    KeySpec("disturbances[].amplitude", Kind.NUMBERS, REQUIRED, unit=f"m/s2, {_ENU}",
            allowed=f"3 numbers [east, north, up], each in [-{bound(MAX_ACCELERATION)}, {bound(MAX_ACCELERATION)}]; "
                    'up = 0 for kind "command" with formation.dimension = 2',
            magnitude=MAX_ACCELERATION, doc="Amplitude of Omega per axis.", label="disturbance amplitude"),
    KeySpec("disturbances[].frequency", Kind.NUMBER, None, unit="rad/s",
            allowed=f'in (0, {bound(MAX_DISTURBANCE_FREQUENCY)}]; shape "sine" only (required there)',
            doc="Angular frequency of a sine.", label="disturbance frequency"),
    KeySpec("disturbances[].phase", Kind.NUMBERS, [0.0, 0.0, 0.0], unit="rad",
            allowed='3 numbers [east, north, up], each in [-2 pi, 2 pi]; shape "sine" only',
            magnitude=2 * math.pi,
            doc="Phase of the sine per axis: amplitude * sin(frequency * (t - start) + phase) (a worst-case "
                "direction has its own phase on every UAV and axis)."),
    KeySpec("disturbances[].frequencies", Kind.NUMBERS, None, unit="rad/s",
            allowed=f'[w0, w1], each in (0, {bound(MAX_DISTURBANCE_FREQUENCY)}]; shape "chirp" only (required '
                    "there, with a stop)",
            doc="Start and end angular frequency of a chirp."),
    KeySpec("disturbances[].start", Kind.NUMBER, 0.0, unit="s", allowed=_START, minimum=0,
            maximum=MAX_DURATION, doc="When it starts (simulation time)."),
    KeySpec("disturbances[].stop", Kind.NUMBER, None, unit="s", default_text="absent: the end of the flight",
            allowed=_END, maximum=MAX_DURATION, doc="When it stops (simulation time; it acts in [start, stop))."),
    # [synthesis]
    KeySpec("synthesis", Kind.TABLE, {}, default_text="all defaults",
            doc="H-infinity gain synthesis (Theorem 1)."),
    KeySpec("synthesis.solver", Kind.STRING, DEFAULT_SOLVER, allowed=_either(SOLVERS), choices=SOLVERS,
            doc="SDP solver for the LMI of Theorem 1.", label="SDP solver"),
    KeySpec("synthesis.C", Kind.MATRIX, None, allowed="2n x 2n, finite",
            default_text="absent: controller.model defaults (diag(I_n, 1.75 I_n), docs/synthesis.md)",
            doc="Weight of the error state in z = C xi~ + D u + Dd Omega."),
    KeySpec("synthesis.D", Kind.MATRIX, None, allowed="2n x n, finite",
            default_text="absent: controller.model defaults ([I_n; 1.5 I_n], docs/synthesis.md)",
            doc="Weight of the command u in z."),
    KeySpec("synthesis.Dd", Kind.MATRIX, None, allowed="2n x n, finite",
            default_text="absent: controller.model defaults (0, docs/synthesis.md)",
            doc="Weight of the disturbance Omega in z."),
    KeySpec("synthesis.gains", Kind.STRING, "synthesize", allowed='"synthesize" or "paper"',
            choices=("synthesize", "paper"),
            doc='"synthesize": solve Theorem 1; "paper": use the published Kr, Kc (Eqs. 25-26).', label="gains"),
    KeySpec("synthesis.gain_scale", Kind.NUMBER, 1.0,
            allowed=f"in [-{bound(MAX_GAIN_SCALE)}, {bound(MAX_GAIN_SCALE)}]",
            magnitude=MAX_GAIN_SCALE,
            doc="Factor applied to Kr and Kc before flight (1: as designed; for robustness "
                "studies, e.g. -1 to check that a destabilised run is caught).", label="gain scale"),
    KeySpec("synthesis.max_gamma", Kind.NUMBER, None, allowed="> 0, finite",
            default_text="absent: no bound (gamma < 1000)",
            doc="Required H-infinity level: synthesis fails as infeasible when no gains reach "
                "gamma <= max_gamma.", label="bound on the H-infinity level"),
    KeySpec("synthesis.max_gain", Kind.NUMBER, None, allowed="> 0, finite", minimum=0,
            default_text="absent: no bound",
            doc="Bound on the gains' norm ||[Kr; Kc]||_2 (per axis: the 2 x 2 matrix of position and velocity "
                "gains, 1/s^2 and 1/s), imposed in Theorem 1's LMI (docs/synthesis.md).",
                label="bound on the gain norm"),
    KeySpec("synthesis.min_decay", Kind.NUMBER, 0.0, unit="1/s", allowed="finite, >= 0, below max_frequency",
            minimum=0, doc="Pole region: every closed-loop eigenvalue has Re(lambda) <= -min_decay (0: none). "
                           "Alone it lets the gains grow without bound; use it with max_frequency.",
                           label="minimum decay rate"),
    KeySpec("synthesis.max_frequency", Kind.NUMBER, DERIVED, unit="rad/s", allowed="> 0, or inf (no bound)",
            unbounded=True,
            default_text=f"plant.tilt_ref_bandwidth / {TIMESCALE_SEPARATION:g} (25 with the default plant)",
            doc="Pole region: every closed-loop eigenvalue has |lambda| <= max_frequency, so that the formation "
                "loop stays slower than the inner loops its double-integrator model assumes ideal.",
                label="maximum pole frequency"),
    KeySpec("synthesis.min_damping", Kind.NUMBER, 0.0, allowed="in [0, 1)", minimum=0,
            doc="Pole region: every closed-loop eigenvalue has a damping ratio -Re(lambda) / |lambda| >= "
                "min_damping (a conic sector; 0: none).", label="minimum damping ratio"),
    KeySpec("synthesis.depth_weight", Kind.NUMBER, None, allowed="in (0, 1]", minimum=0, maximum=1,
            default_text="absent: automatic (1, the paper's Theorem 1; a search below 1 only when that has no "
                         "certified design)",
            doc="Weight rho of the Lyapunov matrix by each UAV's hops from a leader-informed UAV (P = "
                "diag(rho^(d_i - d_max)) (x) J^-1): below 1 it makes deep graphs such as long chains "
                "synthesizable (docs/synthesis.md, \"Deep graphs\").", label="depth weight"),
    # [run]
    KeySpec("run", Kind.TABLE, {}, default_text="all defaults",
            doc="Co-simulation settings: duration, steps, altitude, initial conditions, bounds, "
                "verdict."),
    KeySpec("run.duration", Kind.NUMBER, 60.0, unit="s",
            allowed=f'> 0, <= {bound(MAX_DURATION)}; a whole number of run.step; or "auto"',
            maximum=MAX_DURATION, words=("auto",),
            doc='Simulated time of the flight. "auto": the predicted settling time (docs/analysis.md, '
                f'"Pre-flight check") times {AUTO_DURATION_MARGIN:g} plus run.verdict_window, rounded up to a '
                f"whole second, at most {bound(AUTO_DURATION_LIMIT)} s; run.json's duration says what was flown.",
            label="flight duration"),
    KeySpec("run.step", Kind.NUMBER, 0.01, unit="s",
            allowed=f"in [{bound(MIN_STEP)}, {bound(MAX_STEP)}], <= duration; at most "
                    f"{bound(MAX_STEPS)} steps (duration / step)",
            doc="Communication step of the master (publish, deliver, control, step every FMU).",
            label="communication step"),
    KeySpec("run.log_rate", Kind.NUMBER, None, unit="Hz",
            allowed="> 0, <= 1 / run.step; 1 / (log_rate * run.step) a whole number of steps",
            default_text="absent: every step",
            doc="Rate of the rows of trajectories.csv (and leaders.csv): every k-th step is logged, "
                "k = 1 / (log_rate * run.step), from t = 0. The summary and the verdict are "
                "computed from every step whatever the rate.", label="log rate"),
    KeySpec("run.altitude", Kind.NUMBER, 1.0, unit="m", allowed=f"> 0, <= {bound(MAX_ALTITUDE)}",
            maximum=MAX_ALTITUDE,
            doc="n = 2: altitude reference z_ref of every UAV (ENU up), held by the plant's "
                "altitude loop; the UAVs start at rest at it. Not used for n = 3.", label="altitude reference"),
    KeySpec("run.initial_positions", Kind.ROWS, DERIVED, unit="m",
            allowed=f"N rows of n numbers, {_POSITIONS}; z > 0 for n = 3",
            magnitude=MAX_POSITION,
            default_text="each UAV's planned position at t = 0 shifted by (-2, +0.5) m",
            doc=f"initial_positions[i-1] = (x, y) (n = 2, at run.altitude) or (x, y, z) (n = 3) "
                f"of UAV i at t = 0 ({_ENU}), at rest; run.initial_spread is added."),
    KeySpec("run.initial_spread", Kind.NUMBER, 0.0, unit="m",
            allowed=f"in [0, {bound(MAX_SPREAD)}]", minimum=0, maximum=MAX_SPREAD,
            doc="Radius of a seeded random offset added to every UAV's start: uniform in a "
                "horizontal disc for n = 2 (altitudes not spread), in a ball for n = 3.", label="initial spread"),
    KeySpec("run.max_distance", Kind.NUMBER, 1000.0, unit="m",
            allowed=f"> 0, <= {bound(MAX_DISTANCE)}", maximum=MAX_DISTANCE,
            doc="A UAV farther than this from its planned position (norm over the n formation "
                "axes) stops the run as diverged.", label="divergence distance"),
    KeySpec("run.verdict_window", Kind.NUMBER, 10.0, unit="s",
            allowed=f"> 0, <= {bound(MAX_DURATION)}", maximum=MAX_DURATION,
            doc="The verdict judges the last verdict_window seconds of the flight (the whole "
                "flight when it is shorter).", label="verdict window"),
    KeySpec("run.tolerance", Kind.NUMBER, 0.05, unit="m",
            allowed=f"> 0, <= {bound(MAX_DISTANCE)}", maximum=MAX_DISTANCE,
            doc="Converged needs every UAV's position error below this over the verdict window; "
                "also the band of the settling time.", label="position tolerance"),
    KeySpec("run.oscillation_tolerance", Kind.NUMBER, 0.1, unit="m/s^2",
            allowed=f"> 0, <= {bound(MAX_ACCELERATION)}", maximum=MAX_ACCELERATION,
            doc="Converged needs every UAV's command std. dev. over the verdict window below "
                "this (no sustained oscillation).", label="oscillation tolerance"),
    KeySpec("run.preflight", Kind.STRING, "refuse", allowed='"refuse", "warn" or "off"',
            choices=("refuse", "warn", "off"),
            doc='Pre-flight check before anything is written (docs/analysis.md): "refuse" a loop that '
                "is unstable with the plant model or whose delay margin is not above the largest "
                'UAV-to-UAV link delay (exit 2); "warn": fly, with the warning in run.json; "off": no '
                "check. A run.duration shorter than the predicted settling time plus verdict_window "
                'is a warning unless "off".'),
    # [comms]
    KeySpec("comms", Kind.TABLE, {}, default_text="all defaults (the paper's ideal network)",
            doc="The MAVLink network between the UAVs and the virtual leaders "
                "(uavform.comms.network.CommsNetwork)."),
    KeySpec("comms.rate", Kind.NUMBER, DEFAULT_RATE_HZ, unit="Hz", allowed=f"> 0, <= {bound(MAX_RATE)}",
            maximum=MAX_RATE, reason="time_boot_ms has 1 ms resolution",
            doc="State publication rate of every node, in simulation time.", label="state publication rate"),
    KeySpec("comms.heartbeat_rate", Kind.NUMBER, DEFAULT_HEARTBEAT_HZ, unit="Hz",
            allowed=f"> 0, <= {bound(MAX_RATE)}", maximum=MAX_RATE,
            doc="HEARTBEAT rate of every node, in simulation time.", label="heartbeat rate"),
    KeySpec("comms.signing", Kind.BOOLEAN, DEFAULT_SIGNING, allowed="true or false",
            doc="MAVLink 2 signing on every link, and rejection of unauthenticated packets.", label="MAVLink signing"),
    KeySpec("comms.key", Kind.STRING, None, allowed="64 hex digits (32 bytes)",
            default_text="absent: a fresh random key per run",
            doc="The 32-byte MAVLink 2 signing key, only for byte-identical .tlog files: anyone who "
                "has the scenario file can then forge packets (docs/security.md). Never written to "
                "results in clear (only its sha256 fingerprint)."),
    KeySpec("comms.stale_policy", Kind.STRING, DEFAULT_STALE_POLICY, allowed=_either(STALE_POLICIES),
            choices=STALE_POLICIES,
            doc='"hold": keep the last state of a neighbour, however old; "drop": leave it out '
                "of the view once older than stale_timeout.", label="stale-neighbour policy"),
    KeySpec("comms.stale_timeout", Kind.NUMBER, DEFAULT_STALE_TIMEOUT, unit="s",
            allowed=f"> 0, <= {bound(MAX_DELAY)}", maximum=MAX_DELAY,
            doc='Age after which a neighbour is stale (used by stale_policy = "drop").', label="stale timeout"),
    KeySpec("comms.default", Kind.TABLE, {}, default_text="all defaults (ideal links)",
            doc="Impairment of every link without an override."),
    *_impairment_keys("comms.default", inherited=False),
    KeySpec("comms.links", Kind.TABLES, (), default_text="[] (none)",
            allowed="each an existing link; no link twice",
            doc="Per-link overrides; absent keys inherit from the sender's override, else from "
                "comms.default."),
    KeySpec("comms.links[].sender", Kind.INTEGER, None, allowed="UAV id in 1..N; exactly one of "
            "sender, sender_leader", doc="UAV that sends on the link."),
    KeySpec("comms.links[].sender_leader", Kind.INTEGER, None, allowed="leader number in 1..L",
            doc="Virtual leader that sends on the link (a leader -> UAV link)."),
    KeySpec("comms.links[].receiver", Kind.INTEGER, REQUIRED,
            allowed="UAV id in 1..N that receives from the sender",
            doc="UAV that receives: it has a graph.edges entry from sender, or theta = 1 and "
                "follows sender_leader."),
    *_impairment_keys("comms.links[]", inherited=True),
    KeySpec("comms.senders", Kind.TABLES, (), default_text="[] (none)",
            allowed="no sender twice",
            doc="Per-sender overrides: for every link out of the sender; absent keys inherit "
                "from comms.default."),
    KeySpec("comms.senders[].sender", Kind.INTEGER, None, allowed="UAV id in 1..N; exactly one "
            "of sender, sender_leader", doc="UAV whose outgoing links are overridden."),
    KeySpec("comms.senders[].sender_leader", Kind.INTEGER, None,
            allowed="leader number in 1..L, followed by a UAV with theta = 1",
            doc="Virtual leader whose outgoing links are overridden."),
    *(KeySpec(spec.path, spec.kind, spec.default, unit=spec.unit, allowed=spec.allowed,
              doc=spec.doc, label=spec.label, default_text="inherited (comms.default)" if spec.default is DERIVED
              else spec.default_text)
      for spec in _impairment_keys("comms.senders[]", inherited=True)),
    KeySpec("comms.node_outages", Kind.TABLES, (), default_text="[] (none)",
            doc="Node outages: during [start, end) the node neither sends nor receives."),
    KeySpec("comms.node_outages[].node", Kind.INTEGER, None, allowed="UAV id in 1..N; exactly "
            "one of node, leader", doc="UAV that is down."),
    KeySpec("comms.node_outages[].leader", Kind.INTEGER, None,
            allowed="leader number in 1..L, followed by a UAV with theta = 1",
            doc="Virtual leader that is down."),
    KeySpec("comms.node_outages[].start", Kind.NUMBER, REQUIRED, allowed=_START, minimum=0,
            **_INSTANT, doc="First instant of the outage (simulation time)."),
    KeySpec("comms.node_outages[].end", Kind.NUMBER, REQUIRED, allowed=_END, **_INSTANT,
            doc="End of the outage (excluded)."),
)

def child(pattern: str, name: str) -> KeySpec | None:
    """The key ``name`` of the table ``pattern``, or None: a table whose keys are UAV ids
    (:data:`UAV_ID`, ``[plant.uav.3]``) takes any decimal id, checked against N later."""
    keys = _children(pattern)  # read only
    if name in keys:
        return keys[name]
    if UAV_ID in keys and name.isascii() and name.isdigit() and not name.startswith("0"):
        return keys[UAV_ID]
    return None


_KEY_PART = re.compile(r"([^.\[\]]+)((?:\[\d+\])*)")


def key_spec(key: str) -> KeySpec | None:
    """The :data:`SCHEMA` entry of a dotted key as ``--set`` spells it (``comms.default.delay``,
    ``comms.senders[0].delay``, ``plant.uav.3.mass``; an element of an array key, ``[1]``, is
    the array's entry), or None when it is no key. Not a validation (:mod:`.overrides` is)."""
    pattern, spec = "", None
    for part in key.split("."):
        match = _KEY_PART.fullmatch(part)
        if match is None or (spec is not None and spec.kind not in (Kind.TABLE, Kind.TABLES)):
            return None
        spec = child(pattern, match.group(1))
        if spec is None:
            return None
        pattern = spec.path + ("[]" if spec.kind is Kind.TABLES and match.group(2) else "")
    return spec


def children(pattern: str) -> dict[str, KeySpec]:
    """The keys directly inside the table ``pattern`` ("" for the top level); a new dict."""
    return dict(_children(pattern))


def table_keys(pattern: str) -> Mapping[str, KeySpec]:
    """:func:`children`, not copied: not to be changed."""
    return _children(pattern)


@functools.lru_cache(maxsize=None)
def _children(pattern: str) -> dict[str, KeySpec]:
    # Cached: the schema is a constant, and a scenario's validation asks this for every table
    # it checks (70 % of validating a sweep's 100,000 distinct scenarios was this scan).
    prefix = f"{pattern}." if pattern else ""
    return {
        spec.path[len(prefix):]: spec
        for spec in SCHEMA
        if spec.path.startswith(prefix) and "." not in spec.path[len(prefix):]
    }


def set_elsewhere(pattern: str, name: str) -> str:
    """Why ``name`` is no key of the table ``pattern`` although the plant has it ("" if not)."""
    if pattern in ("plant", f"plant.uav.{UAV_ID}") and name in PLANT_SET_ELSEWHERE:
        return f"not a [plant] key: {PLANT_SET_ELSEWHERE[name]}"
    return ""


def suggestion(name: str, candidates: Mapping[str, KeySpec], pattern: str) -> str:
    """The tail of an unknown-key message: the keys allowed in ``pattern``, and the closest one."""
    if pattern.endswith("[]"):
        where = f"in each {pattern[:-2]} entry"
    else:
        where = f"in [{pattern}]" if pattern else "at the top level"
    close = difflib.get_close_matches(name, list(candidates), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f" (allowed {where}: {', '.join(candidates)}){hint}"
