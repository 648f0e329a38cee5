"""Scenario files: loading and validating the TOML description of one formation run.

A scenario names the run's seed, the communication graph, the formation (groups and offsets),
the virtual leaders' trajectories, the actuator saturations, the plant's parameters
(``[plant]``, one key per entry of ``uavform.plant.tiltrotor.PARAMETERS``), the H-infinity synthesis
settings, the co-simulation with its starts and verdict (``[run]``) and the MAVLink network
(``[comms]``: rates, signing, stale policy, link impairments). Every key, its type, unit,
frame, default and allowed values is listed once, in :data:`SCHEMA`; ``docs/scenario.md``
documents the same table (a test checks that they agree; its ``[plant]`` rows are generated,
``python -m uavform.orchestrator.scenario`` rewrites them).

Positions and velocities are in metres and metres per second in the ENU world frame (x east,
y north, z up). UAV ids and leader numbers are 1-based, as in the paper. Indices in key paths
(``graph.edges[2].weight``) are 0-based, as in Python; where an array is per UAV or per leader
the message adds the id, e.g. ``formation.offsets[2] (UAV 3)``.

Every problem raises :class:`ScenarioError` with a one-line message
``<file>: <dotted.key>: <problem>, got <value>``.
"""

from __future__ import annotations

import dataclasses
import difflib
import logging
import math
import os
import re
import stat
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from enum import Enum
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from uavform.comms.emulation import GilbertElliott, LinkImpairment, Outage
from uavform.comms.messages import NodeId
from uavform.plant.tiltrotor import PARAMETERS, Parameter

if TYPE_CHECKING:
    from uavform.controller.graph import CommGraph
    from uavform.controller.law import FormationPlan
    from uavform.controller.model import DesignWeights

__all__ = [
    "DEFAULT_START_SHIFT",
    "INITIAL_SPREAD_STREAM",
    "BUNDLED_DIR",
    "PAPER_SCENARIO",
    "PLANT_KEYS",
    "PLANT_SET_ELSEWHERE",
    "SCHEMA",
    "CommsSpec",
    "EdgeSpec",
    "FormationSpec",
    "GraphSpec",
    "KeySpec",
    "LeaderSpec",
    "SaturationSpec",
    "Scenario",
    "RunSpec",
    "ScenarioError",
    "SynthesisSpec",
    "bundled_scenario",
    "bundled_scenarios",
    "load_scenario",
    "resolve_scenario",
]

logger = logging.getLogger(__name__)

def _bundled_dir() -> Path:
    # Package data of ``uavform`` (uavform/scenarios/ in the repository and in the wheel), read
    # through importlib.resources; uavform is a regular package installed as files, so the
    # traversable is a real directory (a scenario's path is reported in errors and run.json).
    return Path(str(resources.files("uavform").joinpath("scenarios")))


#: Folder of the scenario files bundled with uavform (``uavform scenarios`` lists them).
BUNDLED_DIR: Path = _bundled_dir()
#: The paper's scenario (Section 4), bundled as ``uavform/scenarios/paper.toml``.
PAPER_SCENARIO: Path = BUNDLED_DIR / "paper.toml"


def bundled_scenarios() -> dict[str, Path]:
    """The bundled scenario files by name (the file's stem), sorted by name."""
    if not BUNDLED_DIR.is_dir():
        return {}
    return {p.stem: p for p in sorted(BUNDLED_DIR.glob("*.toml")) if p.is_file()}


def bundled_scenario(name: str) -> Path:
    """The bundled scenario file called ``name``; ScenarioError (one line) if there is none."""
    found = bundled_scenarios()
    if name not in found:
        known = ", ".join(found) or "none"
        raise ScenarioError(f"unknown scenario {name!r} (bundled scenarios: {known})")
    return found[name]


def resolve_scenario(arg: str | Path | None) -> Path | None:
    """A scenario argument as a file: None stays None (the paper's), an existing path is itself,
    else the name of a bundled scenario (``paper3d``) is that file; anything else is returned as a
    path, so that loading it reports the missing file."""
    if arg is None:
        return None
    path = Path(arg)
    if not path.exists() and isinstance(arg, str) and arg in bundled_scenarios():
        return bundled_scenarios()[arg]
    return path

# Bounds of the physical keys (docs/scenario.md, "Bounds", gives the reasons). Every one is far
# beyond a real formation flight; they exist so that a typo or a hostile file fails here, in
# one line, instead of overflowing a float32 MAVLink field, the FMU or a loop downstream.
#: Largest scenario file read, bytes (the paper's is 5 kB).
MAX_FILE_BYTES: int = 1 << 20
#: Longest scenario name (it names the run directory, ``<name>-seed<seed>``).
MAX_NAME_LENGTH: int = 64
#: |position|, |offset|, |start| per axis, m (ENU): float32 keeps 8 mm resolution there.
MAX_POSITION: float = 1e5
#: Distance of every planned position from the origin over the flight, m (norm, ENU).
MAX_PLANNED_DISTANCE: float = 1e6
#: |leader velocity| per axis, m/s.
MAX_SPEED: float = 100.0
#: run.altitude, m.
MAX_ALTITUDE: float = 1e4
#: run.max_distance and run.tolerance, m.
MAX_DISTANCE: float = 1e6
#: run.duration, run.verdict_window and outage instants, s (27.8 h).
MAX_DURATION: float = 1e5
#: run.step range, s.
MIN_STEP: float = 1e-4
MAX_STEP: float = 1.0
#: Communication steps of one flight (duration / step).
MAX_STEPS: int = 10**7
#: run.initial_spread, m.
MAX_SPREAD: float = 1e3
#: run.oscillation_tolerance, m/s^2.
MAX_ACCELERATION: float = 1e4
#: Link latencies (delay, jitter, duplicate_delay, reorder_delay) and comms.stale_timeout, s.
MAX_DELAY: float = 60.0
#: comms.rate and comms.heartbeat_rate, Hz (time_boot_ms has 1 ms resolution).
MAX_RATE: float = 1000.0
#: Upper propeller force limit, N.
MAX_FORCE: float = 1e4
#: Tilt torque limit, N.m.
MAX_TORQUE: float = 1e3
#: graph.edges[].weight (dimensionless).
MAX_WEIGHT: float = 1e3
#: |synthesis.gain_scale| (dimensionless).
MAX_GAIN_SCALE: float = 100.0
#: seed: the largest TOML integer.
MAX_SEED: int = 2**63 - 1
#: Relative tolerance of "run.duration is a whole number of run.step" (float rounding).
WHOLE_STEPS_RTOL: float = 1e-9


def _bound(value: float) -> str:
    """A bound as written in messages and in the allowed text: ``1e5``, ``100``, ``2^63 - 1``."""
    if value == MAX_SEED:
        return "2^63 - 1"
    if value >= 1e4 and math.log10(value).is_integer():
        return f"1e{int(math.log10(value))}"
    return f"{value:g}"


class ScenarioError(ValueError):
    """An unreadable or invalid scenario; the one-line message names the file and the key."""


# --------------------------------------------------------------------------------------------
# The key schema: the single list of allowed keys
# --------------------------------------------------------------------------------------------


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
    checks that involve other keys.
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

    @property
    def default_repr(self) -> str:
        """The default as written in the docs."""
        if self.default_text:
            return self.default_text
        if self.default is REQUIRED:
            return "required"
        if self.default is None:
            return "absent"
        return _toml_literal(self.default)


_ENU = "ENU world frame"
_NAME_RULE = (f"1 to {MAX_NAME_LENGTH} characters: ASCII letters, digits, '.', '_', '-'; "
              "not starting with '.'")
#: A scenario name is one plain path component: :data:`_NAME_RULE` (the leading '.' is checked
#: apart; it also rules out "." and "..").
_NAME = re.compile(rf"[A-Za-z0-9._-]{{1,{MAX_NAME_LENGTH}}}", re.ASCII)

_PROBABILITY = "in [0, 1]"
_DURATION = f"in [0, {_bound(MAX_DELAY)}]"
_POSITIONS = f"each in [-{_bound(MAX_POSITION)}, {_bound(MAX_POSITION)}]"
_INSTANT = {"unit": "s", "maximum": MAX_DURATION}
_START = f"in [0, {_bound(MAX_DURATION)}]"
_END = f"> start, <= {_bound(MAX_DURATION)}"
_INHERIT = "inherited (per-sender override, else comms.default)"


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
        KeySpec(f"{p}.delay", Kind.NUMBER, **default(0.0), unit="s", allowed=_DURATION,
                maximum=MAX_DELAY, doc="Constant one-way latency (simulation time)."),
        KeySpec(f"{p}.jitter", Kind.NUMBER, **default(0.0), unit="s", allowed=_DURATION,
                maximum=MAX_DELAY,
                doc="Extra latency abs(N(0, jitter)): jitter is the std. dev. of the normal whose "
                    "absolute value is added."),
        KeySpec(f"{p}.loss", Kind.NUMBER, **default(0.0), unit="probability",
                allowed=_PROBABILITY,
                doc="Bernoulli loss probability per packet (on top of gilbert_elliott)."),
        KeySpec(f"{p}.duplicate", Kind.NUMBER, **default(0.0), unit="probability",
                allowed=_PROBABILITY,
                doc="Probability that a delivered packet is delivered twice."),
        KeySpec(f"{p}.duplicate_delay", Kind.NUMBER, **default(0.001), unit="s",
                allowed=_DURATION, maximum=MAX_DELAY,
                doc="Delay of the duplicate copy after the original."),
        KeySpec(f"{p}.reorder", Kind.NUMBER, **default(0.0), unit="probability",
                allowed=_PROBABILITY,
                doc="Probability that a delivered packet gets the extra latency reorder_delay."),
        KeySpec(f"{p}.reorder_delay", Kind.NUMBER, **default(0.02), unit="s", allowed=_DURATION,
                maximum=MAX_DELAY,
                doc="Extra latency of a reordered packet (later packets can overtake it)."),
        KeySpec(f"{p}.gilbert_elliott", Kind.TABLE, **default(None, "absent: no bursty loss"),
                doc="Bursty loss: a good/bad Markov chain stepped once per packet, starting "
                    "good (inline table; replaces the inherited one as a whole)."),
        KeySpec(f"{p}.gilbert_elliott.p_good_to_bad", Kind.NUMBER, REQUIRED,
                unit="probability", allowed=_PROBABILITY,
                doc="Probability per packet of moving good -> bad."),
        KeySpec(f"{p}.gilbert_elliott.p_bad_to_good", Kind.NUMBER, REQUIRED,
                unit="probability", allowed=_PROBABILITY,
                doc="Probability per packet of moving bad -> good."),
        KeySpec(f"{p}.gilbert_elliott.loss_good", Kind.NUMBER, 0.0, unit="probability",
                allowed=_PROBABILITY, doc="Loss probability in the good state."),
        KeySpec(f"{p}.gilbert_elliott.loss_bad", Kind.NUMBER, 1.0, unit="probability",
                allowed=_PROBABILITY, doc="Loss probability in the bad state."),
        KeySpec(f"{p}.outages", Kind.TABLES, **default((), "[] (none)"),
                doc="Link outages: packets sent in [start, end) on the link are lost (an array "
                    "replaces the inherited one; [] clears it)."),
        KeySpec(f"{p}.outages[].start", Kind.NUMBER, REQUIRED, allowed=_START, minimum=0,
                **_INSTANT, doc="First instant of the outage (simulation time)."),
        KeySpec(f"{p}.outages[].end", Kind.NUMBER, REQUIRED, allowed=_END, **_INSTANT,
                doc="End of the outage (excluded)."),
    )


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
}
#: The plant parameters ``[plant]`` can set, by name, as the model declares them.
PLANT_KEYS: Mapping[str, Parameter] = {p.name: p for p in PARAMETERS
                                       if p.name not in PLANT_SET_ELSEWHERE}


def _plant_keys() -> tuple[KeySpec, ...]:
    """``[plant]``: one number key per entry of ``uavform.plant.tiltrotor.PARAMETERS`` not set elsewhere."""
    return (
        KeySpec("plant", Kind.TABLE, {}, default_text="all defaults (the model's)",
                doc="Parameters of every UAV's plant FMU (uavform.plant.tiltrotor.PARAMETERS, docs/plant.md)."),
        *(KeySpec(f"plant.{p.name}", Kind.NUMBER, float(p.default), unit=p.unit,
                  allowed=", ".join(filter(None, (p.range_text(), "finite"))),
                  doc=p.description[:1].upper() + p.description[1:]
                  + ("; assumed value." if p.assumed else "."))
          for p in PLANT_KEYS.values()),
    )


SCHEMA: tuple[KeySpec, ...] = (
    KeySpec("name", Kind.STRING, DERIVED, allowed=_NAME_RULE,
            doc="Short name of the scenario, used in result directory names.",
            default_text="the file name without .toml"),
    KeySpec("description", Kind.STRING, "", doc="Free text describing the scenario."),
    KeySpec("seed", Kind.INTEGER, 0, allowed=f">= 0, <= {_bound(MAX_SEED)}", minimum=0,
            maximum=MAX_SEED, reason="the largest TOML integer",
            doc="Seed of the run: every random choice (link emulation, initial spread) "
                "derives from it."),
    # [graph]
    KeySpec("graph", Kind.TABLE, REQUIRED, doc="Communication graph between the UAVs."),
    KeySpec("graph.uavs", Kind.INTEGER, REQUIRED, allowed=">= 1", minimum=1,
            doc="Number of UAVs N; UAV ids are 1..N."),
    KeySpec("graph.theta", Kind.INTEGERS, REQUIRED, allowed="N entries, each 0 or 1",
            choices=(0, 1),
            doc="theta[i-1] = 1 when UAV i receives its virtual leader's state (Theta_N, Eq. 5)."),
    KeySpec("graph.edges", Kind.TABLES, (), default_text="[] (no links)",
            allowed="no duplicate receiver/sender pairs; every UAV reachable from a UAV with "
                    "theta = 1",
            doc="Directed links: UAV `receiver` receives information from UAV `sender`."),
    KeySpec("graph.edges[].receiver", Kind.INTEGER, REQUIRED, allowed="UAV id in 1..N",
            doc="UAV i of w_ij: the UAV that receives."),
    KeySpec("graph.edges[].sender", Kind.INTEGER, REQUIRED, allowed="UAV id in 1..N, != receiver",
            doc="UAV j of w_ij: the UAV that sends."),
    KeySpec("graph.edges[].weight", Kind.NUMBER, 1.0, allowed=f"> 0, <= {_bound(MAX_WEIGHT)}",
            maximum=MAX_WEIGHT,
            doc="Weight w_ij of the link in the Laplacian."),
    # [formation]
    KeySpec("formation", Kind.TABLE, REQUIRED,
            doc="Groups and geometric offsets of the formation."),
    KeySpec("formation.dimension", Kind.INTEGER, 2, allowed="2 or 3", choices=(2, 3),
            doc="Dimension n of the formation law (2: planar x, y, the plant holds "
                "run.altitude; 3: x, y, z, the law commands the altitude too)."),
    KeySpec("formation.groups", Kind.INTEGERS, DERIVED, allowed="N entries, each a leader number "
            "1..L", minimum=1, default_text="every UAV in group 1",
            doc="groups[i-1] = number of the virtual leader UAV i follows."),
    KeySpec("formation.offsets", Kind.ROWS, REQUIRED, unit="m",
            allowed=f"N rows of n numbers, {_POSITIONS}", magnitude=MAX_POSITION,
            doc=f"offsets[i-1] = h_i, UAV i's desired position relative to its group's virtual "
                f"leader ({_ENU})."),
    # [[leaders]]
    KeySpec("leaders", Kind.TABLES, REQUIRED, allowed="at least one; each used by a group",
            doc="Virtual leaders, numbered 1..L in file order: p_vl(t) = position + velocity * t."),
    KeySpec("leaders[].position", Kind.NUMBERS, REQUIRED, unit="m",
            allowed=f"n numbers, {_POSITIONS}", magnitude=MAX_POSITION,
            doc=f"Leader position at t = 0 ({_ENU})."),
    KeySpec("leaders[].velocity", Kind.NUMBERS, DERIVED, unit="m/s",
            allowed=f"n numbers, each in [-{_bound(MAX_SPEED)}, {_bound(MAX_SPEED)}]",
            magnitude=MAX_SPEED,
            default_text="zeros (a fixed leader)", doc=f"Constant leader velocity ({_ENU})."),
    # [saturation]
    KeySpec("saturation", Kind.TABLE, {}, default_text="all defaults",
            doc="Actuator limits of every UAV's inner loop."),
    KeySpec("saturation.propeller_force", Kind.NUMBERS, (0.0, 20.0), unit="N",
            allowed=f"[lower, upper], 0 <= lower < upper <= {_bound(MAX_FORCE)}",
            doc="Thrust range of each propeller (rotor frame, along the rotor axis)."),
    KeySpec("saturation.tilt_torque", Kind.NUMBERS, (-5.0, 5.0), unit="N.m",
            allowed=f"[-t, t] (symmetric), 0 < t <= {_bound(MAX_TORQUE)}",
            doc="Range of each rotor-inclination (tilt) torque, about the tilt axis."),
    # [plant]: generated from the model's parameter list
    *_plant_keys(),
    # [synthesis]
    KeySpec("synthesis", Kind.TABLE, {}, default_text="all defaults",
            doc="H-infinity gain synthesis (Theorem 1)."),
    KeySpec("synthesis.solver", Kind.STRING, "auto", allowed='"auto", "casadi" or "clarabel"',
            choices=("auto", "casadi", "clarabel"), doc="SDP solver for the LMI of Theorem 1."),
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
            doc='"synthesize": solve Theorem 1; "paper": use the published Kr, Kc (Eqs. 25-26).'),
    KeySpec("synthesis.gain_scale", Kind.NUMBER, 1.0,
            allowed=f"in [-{_bound(MAX_GAIN_SCALE)}, {_bound(MAX_GAIN_SCALE)}]",
            magnitude=MAX_GAIN_SCALE,
            doc="Factor applied to Kr and Kc before flight (1: as designed; for robustness "
                "studies, e.g. -1 to check that a destabilised run is caught)."),
    KeySpec("synthesis.max_gamma", Kind.NUMBER, None, allowed="> 0, finite",
            default_text="absent: no bound (gamma < 1000)",
            doc="Required H-infinity level: synthesis fails as infeasible when no gains reach "
                "gamma <= max_gamma."),
    # [run]
    KeySpec("run", Kind.TABLE, {}, default_text="all defaults",
            doc="Co-simulation settings: duration, steps, altitude, initial conditions, bounds, "
                "verdict."),
    KeySpec("run.duration", Kind.NUMBER, 60.0, unit="s",
            allowed=f"> 0, <= {_bound(MAX_DURATION)}; a whole number of run.step",
            maximum=MAX_DURATION,
            doc="Simulated time of the flight."),
    KeySpec("run.step", Kind.NUMBER, 0.01, unit="s",
            allowed=f"in [{_bound(MIN_STEP)}, {_bound(MAX_STEP)}], <= duration; at most "
                    f"{_bound(MAX_STEPS)} steps (duration / step)",
            doc="Communication step of the master (publish, deliver, control, step every FMU)."),
    KeySpec("run.altitude", Kind.NUMBER, 1.0, unit="m", allowed=f"> 0, <= {_bound(MAX_ALTITUDE)}",
            maximum=MAX_ALTITUDE,
            doc="n = 2: altitude reference z_ref of every UAV (ENU up), held by the plant's "
                "altitude loop; the UAVs start at rest at it. Not used for n = 3."),
    KeySpec("run.initial_positions", Kind.ROWS, DERIVED, unit="m",
            allowed=f"N rows of n numbers, {_POSITIONS}; z > 0 for n = 3",
            magnitude=MAX_POSITION,
            default_text="each UAV's planned position at t = 0 shifted by (-2, +0.5) m",
            doc=f"initial_positions[i-1] = (x, y) (n = 2, at run.altitude) or (x, y, z) (n = 3) "
                f"of UAV i at t = 0 ({_ENU}), at rest; run.initial_spread is added."),
    KeySpec("run.initial_spread", Kind.NUMBER, 0.0, unit="m",
            allowed=f"in [0, {_bound(MAX_SPREAD)}]", minimum=0, maximum=MAX_SPREAD,
            doc="Radius of a seeded random offset added to every UAV's start: uniform in a "
                "horizontal disc for n = 2 (altitudes not spread), in a ball for n = 3."),
    KeySpec("run.max_distance", Kind.NUMBER, 1000.0, unit="m",
            allowed=f"> 0, <= {_bound(MAX_DISTANCE)}", maximum=MAX_DISTANCE,
            doc="A UAV farther than this from its planned position (norm over the n formation "
                "axes) stops the run as diverged."),
    KeySpec("run.verdict_window", Kind.NUMBER, 10.0, unit="s",
            allowed=f"> 0, <= {_bound(MAX_DURATION)}", maximum=MAX_DURATION,
            doc="The verdict judges the last verdict_window seconds of the flight (the whole "
                "flight when it is shorter)."),
    KeySpec("run.tolerance", Kind.NUMBER, 0.05, unit="m",
            allowed=f"> 0, <= {_bound(MAX_DISTANCE)}", maximum=MAX_DISTANCE,
            doc="Converged needs every UAV's position error below this over the verdict window; "
                "also the band of the settling time."),
    KeySpec("run.oscillation_tolerance", Kind.NUMBER, 0.1, unit="m/s^2",
            allowed=f"> 0, <= {_bound(MAX_ACCELERATION)}", maximum=MAX_ACCELERATION,
            doc="Converged needs every UAV's command std. dev. over the verdict window below "
                "this (no sustained oscillation)."),
    # [comms]
    KeySpec("comms", Kind.TABLE, {}, default_text="all defaults (the paper's ideal network)",
            doc="The MAVLink network between the UAVs and the virtual leaders "
                "(uavform.comms.network.CommsNetwork)."),
    KeySpec("comms.rate", Kind.NUMBER, 100.0, unit="Hz", allowed=f"> 0, <= {_bound(MAX_RATE)}",
            maximum=MAX_RATE, reason="time_boot_ms has 1 ms resolution",
            doc="State publication rate of every node, in simulation time."),
    KeySpec("comms.heartbeat_rate", Kind.NUMBER, 1.0, unit="Hz",
            allowed=f"> 0, <= {_bound(MAX_RATE)}", maximum=MAX_RATE,
            doc="HEARTBEAT rate of every node, in simulation time."),
    KeySpec("comms.signing", Kind.BOOLEAN, True, allowed="true or false",
            doc="MAVLink 2 signing on every link, and rejection of unauthenticated packets."),
    KeySpec("comms.key", Kind.STRING, None, allowed="64 hex digits (32 bytes)",
            default_text="absent: a fresh random key per run",
            doc="The 32-byte MAVLink 2 signing key, only for byte-identical .tlog files: anyone who "
                "has the scenario file can then forge packets (docs/security.md). Never written to "
                "results in clear (only its sha256 fingerprint)."),
    KeySpec("comms.stale_policy", Kind.STRING, "hold", allowed='"hold" or "drop"',
            choices=("hold", "drop"),
            doc='"hold": keep the last state of a neighbour, however old; "drop": leave it out '
                "of the view once older than stale_timeout."),
    KeySpec("comms.stale_timeout", Kind.NUMBER, 0.5, unit="s",
            allowed=f"> 0, <= {_bound(MAX_DELAY)}", maximum=MAX_DELAY,
            doc='Age after which a neighbour is stale (used by stale_policy = "drop").'),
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
              doc=spec.doc, default_text="inherited (comms.default)" if spec.default is DERIVED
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

_BY_PATH: dict[str, KeySpec] = {spec.path: spec for spec in SCHEMA}


def _children(pattern: str) -> dict[str, KeySpec]:
    """The keys directly inside the table ``pattern`` ("" for the top level)."""
    prefix = f"{pattern}." if pattern else ""
    return {
        spec.path[len(prefix):]: spec
        for spec in SCHEMA
        if spec.path.startswith(prefix) and "." not in spec.path[len(prefix):]
    }


# --------------------------------------------------------------------------------------------
# The validated scenario
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EdgeSpec:
    """Link ``receiver <- sender``: UAV ``receiver`` receives from UAV ``sender`` (w_ij > 0)."""

    receiver: int
    sender: int
    weight: float = 1.0


@dataclass(frozen=True)
class GraphSpec:
    """Communication graph: N UAVs (ids 1..N), leader-informed flags theta (0/1), edges."""

    uavs: int
    theta: tuple[int, ...]
    edges: tuple[EdgeSpec, ...]


@dataclass(frozen=True)
class FormationSpec:
    """Formation plan: dimension n, 1-based leader number per UAV, offsets h_i (m, ENU)."""

    dimension: int
    groups: tuple[int, ...]
    offsets: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class LeaderSpec:
    """Virtual leader ``p_vl(t) = position + velocity * t`` (m, m/s, ENU world frame)."""

    position: tuple[float, ...]
    velocity: tuple[float, ...]

    def at(self, t: float) -> np.ndarray:
        """Leader position (m, ENU) at time ``t`` (s)."""
        return np.asarray(self.position) + np.asarray(self.velocity) * t


@dataclass(frozen=True)
class SaturationSpec:
    """Actuator ranges (lower, upper): propeller force (N), rotor-tilt torque (N.m)."""

    propeller_force: tuple[float, float] = (0.0, 20.0)
    tilt_torque: tuple[float, float] = (-5.0, 5.0)


@dataclass(frozen=True, eq=False)
class SynthesisSpec:
    """Synthesis settings; ``C``, ``D``, ``Dd`` are read-only arrays or None (model defaults)."""

    solver: str = "auto"
    C: np.ndarray | None = None
    D: np.ndarray | None = None
    Dd: np.ndarray | None = None
    gains: str = "synthesize"
    max_gamma: float | None = None
    gain_scale: float = 1.0

    def _matrices(self) -> tuple[np.ndarray | None, ...]:
        return (self.C, self.D, self.Dd)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SynthesisSpec):
            return NotImplemented
        return (self.solver, self.gains, self.max_gamma, self.gain_scale) == (
            other.solver, other.gains, other.max_gamma, other.gain_scale) and all(
            (a is None and b is None)
            or (a is not None and b is not None and a.shape == b.shape and np.array_equal(a, b))
            for a, b in zip(self._matrices(), other._matrices(), strict=True)
        )

    def __hash__(self) -> int:
        return hash((self.solver, self.gains, self.max_gamma, self.gain_scale) + tuple(
            None if m is None else (m.shape, m.tobytes()) for m in self._matrices()
        ))


@dataclass(frozen=True)
class CommsSpec:
    """The ``[comms]`` settings, with every per-link and per-sender override fully resolved.

    Nodes are :class:`uavform.comms.messages.NodeId`. ``links`` holds ``(sender, receiver, impairment)``
    for each ``[[comms.links]]`` entry (inheriting from the sender's override, then from
    ``default``); ``senders`` holds ``(sender, impairment)`` for each ``[[comms.senders]]`` entry
    (inheriting from ``default``); ``node_outages`` holds ``(node, outages)``. ``key`` is the
    signing key (None: a fresh random key per run, never written); it is left out of ``repr``.
    """

    rate: float = 100.0
    """Hz, state publication rate (simulation time)."""
    heartbeat_rate: float = 1.0
    """Hz, HEARTBEAT rate (simulation time)."""
    signing: bool = True
    key: bytes | None = field(default=None, repr=False)
    stale_policy: str = "hold"
    stale_timeout: float = 0.5
    """s, age after which a neighbour is stale (``stale_policy = "drop"``)."""
    default: LinkImpairment = field(default_factory=LinkImpairment)
    links: tuple[tuple[NodeId, NodeId, LinkImpairment], ...] = ()
    senders: tuple[tuple[NodeId, LinkImpairment], ...] = ()
    node_outages: tuple[tuple[NodeId, tuple[Outage, ...]], ...] = ()

    @property
    def ideal(self) -> bool:
        """True when no link is impaired and no node has an outage."""
        return (self.default.ideal and all(imp.ideal for *_, imp in self.links)
                and all(imp.ideal for _, imp in self.senders) and not self.node_outages)


@dataclass(frozen=True)
class RunSpec:
    """Co-simulation settings (s, m, m/s^2, ENU); defaults: :data:`SCHEMA` (:meth:`default`).

    ``initial_positions`` is None for the default starts (rows of n numbers otherwise).
    """

    duration: float
    step: float
    altitude: float
    initial_positions: tuple[tuple[float, ...], ...] | None
    initial_spread: float
    max_distance: float
    verdict_window: float
    tolerance: float
    oscillation_tolerance: float

    @classmethod
    def default(cls) -> RunSpec:
        """Every ``[run]`` key at its default from :data:`SCHEMA`."""
        return cls(**{f.name: _schema_default(f"run.{f.name}") for f in dataclasses.fields(cls)})


def _schema_default(path: str) -> Any:
    """The default of ``path`` in :data:`SCHEMA` (None for a derived default)."""
    default = _BY_PATH[path].default
    return None if default is DERIVED else default


def _default_plant() -> Mapping[str, float]:
    return MappingProxyType({name: float(p.default) for name, p in PLANT_KEYS.items()})


#: Stream of the seed that draws ``run.initial_spread``: ``SeedSequence(seed, spawn_key=(1,))``,
#: apart from the link streams of ``uavform.comms.emulation`` (``SeedSequence([seed, sender, receiver])``).
INITIAL_SPREAD_STREAM: int = 1
#: Default start relative to the planned position at t = 0 (m, ENU x, y, z).
DEFAULT_START_SHIFT: tuple[float, float, float] = (-2.0, 0.5, 0.0)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; ``source`` is the file it was loaded from (None if built in code)."""

    name: str
    description: str
    graph: GraphSpec
    formation: FormationSpec
    leaders: tuple[LeaderSpec, ...]
    saturation: SaturationSpec
    synthesis: SynthesisSpec
    source: Path | None = None
    comms: CommsSpec = field(default_factory=CommsSpec)
    seed: int = 0
    """The run's seed: every random choice derives from it."""
    run: RunSpec = field(default_factory=RunSpec.default)
    plant: Mapping[str, float] = field(default_factory=_default_plant, hash=False)
    """Every ``[plant]`` parameter (defaults filled in), by name, SI units."""

    def leader_of(self) -> dict[int, int]:
        """UAV id -> number of its virtual leader, for the leader-informed UAVs (theta = 1)."""
        return {i + 1: group for i, (theta, group)
                in enumerate(zip(self.graph.theta, self.formation.groups, strict=True)) if theta}

    def network_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :class:`uavform.comms.network.CommsNetwork` for this scenario.

        Everything but ``tlog_path`` and ``trace``: ``CommsNetwork(**s.network_kwargs())``.
        ``link_impairments`` and ``sender_impairments`` are fully resolved (inheritance applied).
        """
        c = self.comms
        return {
            "uav_ids": list(range(1, self.graph.uavs + 1)),
            "edges": [(e.receiver, e.sender) for e in self.graph.edges],
            "leader_of": self.leader_of(),
            "seed": self.seed,
            "impairment": c.default,
            "link_impairments": {(s, r): imp for s, r, imp in c.links},
            "sender_impairments": dict(c.senders),
            "node_outages": dict(c.node_outages),
            "rate_hz": c.rate,
            "heartbeat_hz": c.heartbeat_rate,
            "signing": c.signing,
            "key": c.key,
            "stale_policy": c.stale_policy,
            "stale_timeout": c.stale_timeout,
        }

    def formation_plan(self) -> FormationPlan:
        """What every UAV knows before flight: offsets, groups and the leaders' trajectories."""
        from uavform.controller.law import FormationPlan, LeaderPlan

        return FormationPlan(self.formation.offsets, self.formation.groups,
                             tuple(LeaderPlan(l.position, l.velocity) for l in self.leaders))

    def plant_parameters(self) -> dict[str, float]:
        """Every FMU parameter the scenario sets (SI): ``[plant]``, the saturations (N, N.m)
        and ``alt_hold`` (1: the plant holds run.altitude, n = 2; 0: the law commands z, n = 3).
        The master adds each UAV's start (x0, y0, z0)."""
        sat = self.saturation
        return {**self.plant,
                "f_min": sat.propeller_force[0], "f_max": sat.propeller_force[1],
                "tau_max": max(-sat.tilt_torque[0], sat.tilt_torque[1]),
                "alt_hold": 1.0 if self.formation.dimension == 2 else 0.0}

    def base_positions(self) -> dict[int, tuple[float, float, float]]:
        """UAV id -> (x, y, z) start before the spread (m, ENU): ``run.initial_positions``
        (z = run.altitude for n = 2), else the planned position at t = 0 shifted by
        :data:`DEFAULT_START_SHIFT` (z = run.altitude for n = 2)."""
        n = self.formation.dimension
        altitude = self.run.altitude
        if self.run.initial_positions is not None:
            rows = [tuple(float(v) for v in r) for r in self.run.initial_positions]
        else:
            rows = [tuple(float(v) for v in np.asarray(self.leaders[g - 1].position) + np.asarray(h)
                          + np.asarray(DEFAULT_START_SHIFT[:n]))
                    for g, h in zip(self.formation.groups, self.formation.offsets, strict=True)]
        return {i + 1: (r[0], r[1], r[2] if n == 3 else altitude) for i, r in enumerate(rows)}

    def spread_offsets(self) -> np.ndarray:
        """(N, 3) offsets of the starts (m, ENU x, y, z), drawn in UAV order from the seed's own
        stream (:data:`INITIAL_SPREAD_STREAM`), uniform in a disc (n = 2, horizontal, z = 0:
        r = R sqrt(U1), phi = 2 pi U2) or in a ball (n = 3: r = R U1^(1/3), cos(polar) =
        1 - 2 U3, phi = 2 pi U2) of radius R = ``run.initial_spread``."""
        n_uavs, radius = self.graph.uavs, self.run.initial_spread
        if radius == 0.0:
            return np.zeros((n_uavs, 3))
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(INITIAL_SPREAD_STREAM,)))
        if self.formation.dimension == 2:
            u = rng.random((n_uavs, 2))
            r, phi = radius * np.sqrt(u[:, 0]), 2.0 * np.pi * u[:, 1]
            return np.column_stack([r * np.cos(phi), r * np.sin(phi), np.zeros(n_uavs)])
        u = rng.random((n_uavs, 3))
        r, phi, cos_polar = radius * np.cbrt(u[:, 0]), 2.0 * np.pi * u[:, 1], 1.0 - 2.0 * u[:, 2]
        sin_polar = np.sqrt(1.0 - cos_polar**2)
        return np.column_stack([r * sin_polar * np.cos(phi), r * sin_polar * np.sin(phi), r * cos_polar])

    def initial_positions(self) -> dict[int, tuple[float, float, float]]:
        """UAV id -> (x, y, z) at t = 0 (m, ENU), at rest: :meth:`base_positions` plus
        :meth:`spread_offsets`."""
        offsets = self.spread_offsets()
        return {i: tuple(float(c) for c in np.asarray(base) + offsets[i - 1])
                for i, base in self.base_positions().items()}

    def design_weights(self) -> DesignWeights:
        """The H-infinity weights C, D, Dd: the scenario's, or the documented defaults."""
        from uavform.controller.model import DesignWeights

        defaults = DesignWeights.default(self.formation.dimension)
        spec = self.synthesis
        return DesignWeights(
            C=defaults.C if spec.C is None else spec.C,
            D=defaults.D if spec.D is None else spec.D,
            Dd=defaults.Dd if spec.Dd is None else spec.Dd,
        )

    def comm_graph(self) -> CommGraph:
        """The graph as a :class:`uavform.controller.graph.CommGraph` (checks reachability).

        Raises :class:`ScenarioError` (prefixed with the file and ``graph:``) when
        ``uavform.controller.graph`` rejects it.
        """
        from uavform.controller.graph import CommGraph, Edge, GraphError

        edges = [Edge(e.receiver, e.sender, e.weight) for e in self.graph.edges]
        try:
            return CommGraph(n_uavs=self.graph.uavs, edges=edges, theta=self.graph.theta)
        except GraphError as exc:
            label = str(self.source) if self.source is not None else "<scenario>"
            raise ScenarioError(f"{label}: graph: {exc}") from exc


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


def load_scenario(
    path: str | Path | None = None, overrides: Mapping[str, str] | None = None
) -> Scenario:
    """Load, override and validate a scenario TOML file (None: the paper's scenario).

    ``overrides`` maps dotted keys (``"synthesis.solver"``, ``"leaders[1].velocity"``) to TOML
    literals (``"[1.0, 0.0]"``); text that is not a TOML literal is taken as a bare string.
    The result passes every check, including ``uavform.controller.graph``'s reachability check.
    """
    if path is None:
        if not PAPER_SCENARIO.is_file():
            raise ScenarioError(
                f"{PAPER_SCENARIO}: the paper's scenario file is missing; it ships as package "
                "data in uavform/scenarios/ (reinstall uavform)"
            )
        path = PAPER_SCENARIO
    source = Path(path)
    label = str(path)
    text = _read_scenario_text(source, label)
    try:
        raw = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer of more than 4300 digits
        raise ScenarioError(f"{label}: invalid TOML: {_first_line(exc)}") from exc

    overridden: list[str] = []
    for key, value_text in (overrides or {}).items():
        _apply_override(raw, key, value_text, label)
        overridden.append(key)
    if overridden:
        logger.info("scenario %s: overrides %s", label, ", ".join(overridden))

    checker = _Checker(label, overridden)
    scenario = checker.build(raw, default_name=source.stem, source=source)
    scenario.comm_graph()
    logger.debug("loaded scenario %r from %s", scenario.name, label)
    return scenario


def _first_line(exc: BaseException) -> str:
    """The first line of ``exc``'s message, at most 200 characters."""
    text = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
    return text if len(text) <= 200 else f"{text[:197]}..."


def _read_scenario_text(source: Path, label: str) -> str:
    """The text of the scenario file ``source``: a regular file of at most
    :data:`MAX_FILE_BYTES` bytes, UTF-8. It is opened non-blocking, so that a FIFO does not
    hang the open, and checked with fstat on the open descriptor (no race with a rename)."""

    def fail(problem: str) -> ScenarioError:
        return ScenarioError(f"{label}: {problem}")

    try:
        fd = os.open(source, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        raise fail(f"cannot read scenario file: {getattr(exc, 'strerror', None) or exc}") from exc
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise fail("cannot read scenario file: it is a directory, not a TOML file")
        if not stat.S_ISREG(mode):
            raise fail("cannot read scenario file: not a regular file (a FIFO, socket or "
                       "device); give a TOML file")
        chunks, size = [], 0
        while size <= MAX_FILE_BYTES:  # at most MAX_FILE_BYTES + 1 bytes are read
            chunk = os.read(fd, MAX_FILE_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        data = b"".join(chunks)
    except OSError as exc:
        raise fail(f"cannot read scenario file: {exc.strerror or exc}") from exc
    finally:
        os.close(fd)
    if len(data) > MAX_FILE_BYTES:
        raise fail(f"scenario file is larger than {MAX_FILE_BYTES >> 20} MiB; a scenario is a few "
                   f"kB of TOML")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise fail(f"not a UTF-8 text file: {exc}") from exc


# --------------------------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------------------------

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_-]*)((?:\[\d+\])*)")
_INDEX = re.compile(r"\[(\d+)\]")


def _parse_key(key: str, label: str) -> list[str | int]:
    """``"graph.edges[2].weight"`` -> ``["graph", "edges", 2, "weight"]``."""
    parts: list[str | int] = []
    for segment in key.strip().split("."):
        match = _SEGMENT.fullmatch(segment)
        if match is None:
            raise ScenarioError(
                f"{label}: override {key!r}: not a key path (expected e.g. synthesis.solver or "
                "graph.edges[0].weight)"
            )
        parts.append(match.group(1))
        parts.extend(int(i) for i in _INDEX.findall(match.group(2)))
    return parts


def _parse_value(text: str) -> Any:
    """A TOML literal (``3``, ``[1.0, 2.0]``, ``"x"``, ``true``) or, failing that, the bare text."""
    try:
        parsed = tomllib.loads(f"v = {text}")
    except ValueError:  # TOMLDecodeError, or an integer of more than 4300 digits
        return text.strip()
    if set(parsed) != {"v"}:
        return text.strip()
    return parsed["v"]


def _apply_override(raw: dict[str, Any], key: str, value_text: str, label: str) -> None:
    """Set ``key`` in the parsed TOML ``raw``; the key must be in :data:`SCHEMA`."""
    parts = _parse_key(key, label)
    # Check the path against the schema: names must be keys; an index may follow an array of
    # tables (then a key), or an array-valued key (then only more indices).
    pattern = ""
    spec: KeySpec | None = None
    for k, part in enumerate(parts):
        if isinstance(part, int):
            if spec is None or spec.kind not in (Kind.TABLES, Kind.INTEGERS, Kind.NUMBERS,
                                                 Kind.ROWS, Kind.MATRIX):
                raise ScenarioError(
                    f"{label}: override {key!r}: {_path(parts[:k])} is not an array"
                )
            if spec.kind is Kind.TABLES:
                pattern += "[]"
            continue
        if spec is not None and spec.kind is Kind.TABLES and not pattern.endswith("[]"):
            raise ScenarioError(
                f"{label}: override {key!r}: {_path(parts[:k])} is an array of tables; index it, "
                f"e.g. {_path(parts[:k])}[0].{part}"
            )
        if spec is not None and spec.kind not in (Kind.TABLE, Kind.TABLES):
            raise ScenarioError(f"{label}: override {key!r}: {_path(parts[:k])} has no keys")
        candidates = _children(pattern)
        if part not in candidates and _set_elsewhere(pattern, part):
            raise ScenarioError(f"{label}: override {key!r}: {_path(parts[:k + 1])}: "
                                f"{_set_elsewhere(pattern, part)}")
        if part not in candidates:
            raise ScenarioError(
                f"{label}: override {key!r}: unknown key {_path(parts[:k + 1])}"
                f"{_suggestion(part, candidates, pattern)}"
            )
        spec = candidates[part]
        pattern = spec.path
    # Walk the parsed document, creating missing tables on the way.
    node: Any = raw
    for k, part in enumerate(parts):
        here = parts[:k]
        last = k == len(parts) - 1
        if isinstance(part, int):
            _index(node, part, here, key, label)
        elif not isinstance(node, dict):
            raise ScenarioError(f"{label}: override {key!r}: {_path(here)} is not a table")
        if last:
            node[part] = _parse_value(value_text)
            return
        if isinstance(part, str) and part not in node:
            nxt = parts[k + 1]
            if isinstance(nxt, int):
                raise ScenarioError(
                    f"{label}: override {key!r}: {_path(parts[:k + 1])} is not set, so it has no "
                    f"element [{nxt}]"
                )
            node[part] = {}
        node = node[part]


def _index(node: Any, i: int, parts: list[str | int], key: str, label: str) -> Any:
    if not isinstance(node, list):
        raise ScenarioError(f"{label}: override {key!r}: {_path(parts)} is not an array")
    if not node:
        raise ScenarioError(f"{label}: override {key!r}: {_path(parts)} is empty, got index {i}")
    if i >= len(node):
        raise ScenarioError(
            f"{label}: override {key!r}: {_path(parts)} has {len(node)} element(s) "
            f"(indices 0..{len(node) - 1}), got index {i}"
        )
    return node[i]


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


def _path(parts: list[str | int] | tuple[str | int, ...]) -> str:
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def _set_elsewhere(pattern: str, name: str) -> str:
    """Why ``name`` is no key of the table ``pattern`` although the plant has it ("" if not)."""
    if pattern == "plant" and name in PLANT_SET_ELSEWHERE:
        return f"not a [plant] key: {PLANT_SET_ELSEWHERE[name]}"
    return ""


def _suggestion(name: str, candidates: Mapping[str, KeySpec], pattern: str) -> str:
    if pattern.endswith("[]"):
        where = f"in each {pattern[:-2]} entry"
    else:
        where = f"in [{pattern}]" if pattern else "at the top level"
    close = difflib.get_close_matches(name, list(candidates), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f" (allowed {where}: {', '.join(candidates)}){hint}"


def _toml_literal(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_literal(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_literal(v)}" for k, v in value.items()) + "}"
    return repr(value)


def _given(value: Any) -> str:
    """How a wrong value is shown in a message: its TOML type and (short) literal."""
    if isinstance(value, bool):
        kind = "boolean"
    elif isinstance(value, int):
        kind = "integer"
    elif isinstance(value, float):
        kind = "float"
    elif isinstance(value, str):
        kind = "string"
    elif isinstance(value, list):
        kind = "array"
    elif isinstance(value, dict):
        kind = "table"
    else:
        kind = type(value).__name__
    text = _toml_literal(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{kind} {text}"


def _short(value: Any) -> str:
    """``repr(value)``, shortened to 60 characters (a 4000-digit integer stays one short line)."""
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:57]}..."


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


class _Checker:
    """Validates a parsed document against :data:`SCHEMA`, then the cross-key rules."""

    def __init__(self, label: str, overridden: list[str]) -> None:
        self.label = label
        self.overridden = overridden

    def fail(self, key: str, problem: str, who: str = "") -> ScenarioError:
        """The error for ``key``; ``who`` names the UAV or leader of a per-UAV/leader entry."""
        notes = [who] if who else []
        if any(key == o or key.startswith((f"{o}.", f"{o}["))
               or o.startswith((f"{key}.", f"{key}[")) for o in self.overridden):
            notes.append("set by override")
        note = f" ({', '.join(notes)})" if notes else ""
        return ScenarioError(f"{self.label}: {key}{note}: {problem}")

    # -- generic pass: keys, types, simple ranges -----------------------------------------

    def table(self, raw: Any, key: str, pattern: str) -> dict[str, Any]:
        """Check one table: unknown keys, required keys, types; fill plain defaults."""
        if not isinstance(raw, dict):
            raise self.fail(key or "<top level>", f"expected a table, got {_given(raw)}")
        children = _children(pattern)
        for name in raw:
            if name not in children:
                where = f"{key}.{name}" if key else name
                elsewhere = _set_elsewhere(pattern, name)
                if elsewhere:
                    raise self.fail(where, elsewhere)
                raise self.fail(where, f"unknown key{_suggestion(name, children, pattern)}")
        out: dict[str, Any] = {}
        for name, spec in children.items():
            where = f"{key}.{name}" if key else name
            if name not in raw:
                if spec.default is REQUIRED:
                    what = "table" if spec.kind in (Kind.TABLE, Kind.TABLES) else "key"
                    raise self.fail(where, f"required {what} is missing")
                if spec.default is DERIVED:
                    continue
                if spec.kind is Kind.TABLE and spec.default is not None:
                    out[name] = self.table({}, where, spec.path)
                else:
                    out[name] = spec.default
                continue
            out[name] = self.value(raw[name], where, spec)
        return out

    def value(self, raw: Any, key: str, spec: KeySpec) -> Any:
        kind = spec.kind
        if kind is Kind.TABLE:
            return self.table(raw, key, spec.path)
        if kind is Kind.TABLES:
            if not isinstance(raw, list):
                raise self.fail(key, f"expected an array of tables, got {_given(raw)}")
            return tuple(self.table(item, f"{key}[{i}]", f"{spec.path}[]")
                         for i, item in enumerate(raw))
        if kind is Kind.BOOLEAN:
            if not isinstance(raw, bool):
                raise self.fail(key, f"expected a boolean (true or false), got {_given(raw)}")
            return raw
        if kind is Kind.STRING:
            if not isinstance(raw, str):
                raise self.fail(key, f"expected a string, got {_given(raw)}")
            self.range(raw, key, spec)
            return raw
        if kind in (Kind.INTEGER, Kind.NUMBER):
            return self.scalar(raw, key, spec)
        if kind in (Kind.INTEGERS, Kind.NUMBERS):
            if not isinstance(raw, list):
                raise self.fail(key, f"expected an {kind.value}, got {_given(raw)}")
            return tuple(self.scalar(item, f"{key}[{i}]", spec) for i, item in enumerate(raw))
        # ROWS and MATRIX
        if not isinstance(raw, list) or not all(isinstance(row, list) for row in raw):
            raise self.fail(key, f"expected an {Kind.ROWS.value}, got {_given(raw)}")
        rows = tuple(tuple(self.scalar(x, f"{key}[{i}][{j}]", spec) for j, x in enumerate(row))
                     for i, row in enumerate(raw))
        if kind is Kind.MATRIX:
            if not rows or not rows[0]:
                raise self.fail(key, f"expected a non-empty matrix, got {_given(raw)}")
            for i, row in enumerate(rows):
                if len(row) != len(rows[0]):
                    raise self.fail(key, f"ragged matrix: row {i} has {len(row)} entries but row 0 "
                                         f"has {len(rows[0])}")
        return rows

    def scalar(self, raw: Any, key: str, spec: KeySpec) -> int | float:
        integer = spec.kind in (Kind.INTEGER, Kind.INTEGERS)
        if integer and not _is_integer(raw):
            raise self.fail(key, f"expected an integer, got {_given(raw)}")
        if not integer and not _is_number(raw):
            raise self.fail(key, f"expected a number, got {_given(raw)}")
        if not integer:
            raw = float(raw)
            if not math.isfinite(raw):
                raise self.fail(key, f"must be a finite number, got {raw!r}")
        self.range(raw, key, spec)
        return raw

    def range(self, value: Any, key: str, spec: KeySpec) -> None:
        if spec.choices is not None and value not in spec.choices:
            literals = [_toml_literal(c) for c in spec.choices]
            allowed = (" or ".join(literals) if len(literals) == 2
                       else f"one of {', '.join(literals)}")
            raise self.fail(key, f"must be {allowed}, got {_toml_literal(value)}")
        if spec.minimum is not None and value < spec.minimum:
            raise self.fail(key, f"must be >= {spec.minimum}, got {value!r}")
        unit = f" {spec.unit}" if spec.unit else ""
        if spec.magnitude is not None and not abs(value) <= spec.magnitude:
            bound = _bound(spec.magnitude)
            raise self.fail(key, f"must be in [-{bound}, {bound}]{unit}, got {value!r}")
        if spec.maximum is not None and not value <= spec.maximum:
            reason = f" ({spec.reason})" if spec.reason else ""
            raise self.fail(key, f"must be <= {_bound(spec.maximum)}{unit}{reason}, got "
                                 f"{_short(value)}")

    # -- cross-key rules --------------------------------------------------------------------

    def build(self, raw: Any, default_name: str, source: Path | None) -> Scenario:
        doc = self.table(raw, "", "")
        name = self.name(doc.get("name"), default_name)
        graph = self.graph(doc["graph"])
        n_uavs = graph.uavs
        formation_raw = doc["formation"]
        n = formation_raw["dimension"]
        leaders = self.leaders(doc["leaders"], n)
        formation = self.formation(formation_raw, n_uavs, len(leaders))
        comms = self.comms(doc["comms"], graph, formation, len(leaders))
        saturation = self.saturation(doc["saturation"])
        run = self.run(doc["run"], n_uavs, n)
        scenario = Scenario(
            name=name,
            description=doc["description"],
            graph=graph,
            formation=formation,
            leaders=leaders,
            saturation=saturation,
            synthesis=self.synthesis(doc["synthesis"], n),
            source=source,
            comms=comms,
            seed=doc["seed"],
            run=run,
            plant=self.plant(doc["plant"], saturation),
        )
        self.planned_extent(scenario)
        if n == 3:
            for i, (_, _, z) in scenario.initial_positions().items():
                if not z > 0:
                    key = "run.initial_spread" if run.initial_spread > 0 else "run.initial_positions"
                    raise self.fail(key, f"UAV {i} would start at or below the ground (z = {z:.3g} m, "
                                         f"planned or given start plus the spread); raise the start or "
                                         f"lower run.initial_spread")
        return scenario

    def planned_extent(self, scenario: Scenario) -> None:
        """Every UAV's planned position (m, ENU; z = run.altitude for n = 2) stays within
        :data:`MAX_PLANNED_DISTANCE` of the origin over the flight. The plan moves linearly in
        t, so its largest norm is at t = 0 or t = run.duration."""
        run, n = scenario.run, scenario.formation.dimension
        for i, (group, offset) in enumerate(zip(scenario.formation.groups,
                                                scenario.formation.offsets, strict=True)):
            leader = scenario.leaders[group - 1]
            for t in (0.0, run.duration):
                planned = leader.at(t) + np.asarray(offset)
                distance = float(np.linalg.norm(planned if n == 3 else (*planned, run.altitude)))
                if distance > MAX_PLANNED_DISTANCE:
                    raise self.fail("run.duration", f"UAV {i + 1}'s planned position (leader "
                                                    f"{group}'s, plus its offset) is {distance:.3g} m "
                                                    f"from the origin at t = {t:g} s; planned "
                                                    f"positions must stay within "
                                                    f"{_bound(MAX_PLANNED_DISTANCE)} m over the "
                                                    f"flight (MAVLink receivers drop states beyond)")

    def name(self, given: str | None, default_name: str) -> str:
        """The scenario's name: ``given``, or the file's stem; one plain path component
        (:data:`_NAME_RULE`), since the run directory ``<out>/<name>-seed<seed>`` is made from it
        (first as ``.<name>-seed<seed>.partial``)."""
        name = default_name if given is None else given
        if given is not None and not name.strip():
            raise self.fail("name", "must not be empty")
        if _NAME.fullmatch(name) is not None and not name.startswith("."):
            return name
        shown = repr(name) if len(name) <= 70 else f"{name[:67]!r}... ({len(name)} characters)"
        if given is None:
            raise self.fail("name", f"the scenario has no name key and its file name gives "
                                    f"{shown}, which is not a valid name: {_NAME_RULE}; add a "
                                    f'key name = "..." or rename the file')
        raise self.fail("name", f"must be {_NAME_RULE} (it names the run directory), got {shown}")

    def run(self, raw: dict[str, Any], n_uavs: int, n: int) -> RunSpec:
        for name in ("duration", "step", "altitude", "max_distance", "verdict_window", "tolerance",
                     "oscillation_tolerance"):
            if not raw[name] > 0:
                raise self.fail(f"run.{name}", f"must be > 0, got {raw[name]!r}")
        duration, step = raw["duration"], raw["step"]
        if not MIN_STEP <= step <= MAX_STEP:
            side = f">= {_bound(MIN_STEP)} s" if step < MIN_STEP else f"<= {_bound(MAX_STEP)} s"
            raise self.fail("run.step", f"must be {side} (allowed: in [{_bound(MIN_STEP)}, "
                                        f"{_bound(MAX_STEP)}] s), got {step!r}")
        if step > duration:
            raise self.fail("run.step", f"must be <= run.duration ({duration!r} s), got {step!r}")
        steps = duration / step  # <= 1e5 / 1e-4 = 1e9: no overflow
        if round(steps) > MAX_STEPS:
            raise self.fail("run.step", f"run.duration / run.step = {duration:g} s / {step:g} s = "
                                        f"{steps:.4g} steps; a flight takes at most "
                                        f"{_bound(MAX_STEPS)} steps (raise run.step or lower "
                                        f"run.duration)")
        if abs(steps - round(steps)) > WHOLE_STEPS_RTOL * steps:
            below, above = math.floor(steps) * step, math.ceil(steps) * step
            nearest = " and ".join(f"{t:.6g} s" for t in (below, above) if t > 0)
            raise self.fail("run.duration", f"must be a whole number of run.step ({step:g} s): "
                                            f"{duration:g} s is {steps:.4g} steps (the flight "
                                            f"would stop short); the nearest are {nearest}")
        positions = raw.get("initial_positions")
        if positions is not None:
            self.per_uav(positions, "run.initial_positions", n_uavs)
            names = "(x, y)" if n == 2 else "(x, y, z)"
            for i, row in enumerate(positions):
                key, who = f"run.initial_positions[{i}]", f"UAV {i + 1}"
                if len(row) != n:
                    raise self.fail(key, f"expected {n} numbers {names} (formation.dimension = {n}), "
                                         f"got {len(row)}", who)
                if n == 3 and not row[2] > 0:
                    raise self.fail(key, f"start at or below the ground: z must be > 0 m, "
                                         f"got {row[2]!r}", who)
        return RunSpec(**{f.name: raw.get(f.name) for f in dataclasses.fields(RunSpec)})

    def plant(self, raw: dict[str, Any], saturation: SaturationSpec) -> Mapping[str, float]:
        values: dict[str, float] = {}
        for name, parameter in PLANT_KEYS.items():
            value = raw[name]
            if not parameter.in_range(value):
                unit = f" ({parameter.unit})" if parameter.unit not in ("", "1") else ""
                raise self.fail(f"plant.{name}", f"must be {parameter.range_text()}{unit}, "
                                                 f"got {value!r}")
            values[name] = value
        if "mass" in values and "gravity" in values:
            per_propeller = values["mass"] * values["gravity"] / 4
            f_max = saturation.propeller_force[1]
            if per_propeller >= f_max:
                changed = [k for k in ("mass", "gravity") if values[k] != PLANT_KEYS[k].default]
                key = f"plant.{changed[0]}" if changed else "saturation.propeller_force"
                raise self.fail(key, f"the plant cannot hover: mass * gravity / 4 = "
                                     f"{per_propeller:.4g} N per propeller >= the upper propeller "
                                     f"force limit {f_max:g} N (saturation.propeller_force)")
        return MappingProxyType(values)

    def graph(self, raw: dict[str, Any]) -> GraphSpec:
        n_uavs: int = raw["uavs"]
        theta: tuple[int, ...] = raw["theta"]
        self.per_uav(theta, "graph.theta", n_uavs)
        edges: list[EdgeSpec] = []
        seen: dict[tuple[int, int], int] = {}
        for k, edge in enumerate(raw["edges"]):
            key = f"graph.edges[{k}]"
            for role in ("receiver", "sender"):
                if not 1 <= edge[role] <= n_uavs:
                    raise self.fail(f"{key}.{role}", f"must be a UAV id in 1..{n_uavs} "
                                                     f"(graph.uavs = {n_uavs}), got {edge[role]}")
            pair = (edge["receiver"], edge["sender"])
            if pair[0] == pair[1]:
                raise self.fail(key, f"self-loop {pair[0]} <- {pair[1]} is not allowed "
                                     "(receiver and sender must differ)")
            if pair in seen:
                raise self.fail(key, f"duplicate edge {pair[0]} <- {pair[1]} "
                                     f"(also graph.edges[{seen[pair]}])")
            seen[pair] = k
            if not edge["weight"] > 0:
                raise self.fail(f"{key}.weight", f"must be > 0, got {edge['weight']!r}")
            edges.append(EdgeSpec(edge["receiver"], edge["sender"], edge["weight"]))
        return GraphSpec(uavs=n_uavs, theta=theta, edges=tuple(edges))

    def per_uav(self, values: tuple[Any, ...], key: str, n_uavs: int) -> None:
        if len(values) != n_uavs:
            raise self.fail(key, f"expected {n_uavs} entries (one per UAV, graph.uavs = {n_uavs}), "
                                 f"got {len(values)}")

    def vector(self, values: tuple[float, ...], key: str, n: int, who: str) -> tuple[float, ...]:
        if len(values) != n:
            raise self.fail(key, f"expected {n} numbers (formation.dimension = {n}), "
                                 f"got {len(values)}", who)
        return values

    def leaders(self, raw: tuple[dict[str, Any], ...], n: int) -> tuple[LeaderSpec, ...]:
        if not raw:
            raise self.fail("leaders", "at least one [[leaders]] table is required, got none")
        out = []
        for k, leader in enumerate(raw):
            key, who = f"leaders[{k}]", f"leader {k + 1}"
            position = self.vector(leader["position"], f"{key}.position", n, who)
            velocity = self.vector(leader.get("velocity", (0.0,) * n), f"{key}.velocity", n, who)
            out.append(LeaderSpec(position=position, velocity=velocity))
        return tuple(out)

    def formation(self, raw: dict[str, Any], n_uavs: int, n_leaders: int) -> FormationSpec:
        n: int = raw["dimension"]
        groups: tuple[int, ...] = raw.get("groups", (1,) * n_uavs)
        self.per_uav(groups, "formation.groups", n_uavs)
        for i, group in enumerate(groups):
            if group > n_leaders:
                raise self.fail(f"formation.groups[{i}]",
                                f"leader {group} does not exist (there are {n_leaders} "
                                f"[[leaders]], numbered 1..{n_leaders})", f"UAV {i + 1}")
        for k in range(1, n_leaders + 1):
            if k not in groups:
                raise self.fail(f"leaders[{k - 1}]",
                                f"not used by any group (formation.groups = "
                                f"{_toml_literal(groups)})", f"leader {k}")
        offsets: tuple[tuple[float, ...], ...] = raw["offsets"]
        self.per_uav(offsets, "formation.offsets", n_uavs)
        for i, offset in enumerate(offsets):
            self.vector(offset, f"formation.offsets[{i}]", n, f"UAV {i + 1}")
        return FormationSpec(dimension=n, groups=groups, offsets=offsets)

    def saturation(self, raw: dict[str, Any]) -> SaturationSpec:
        bounds: dict[str, tuple[float, float]] = {}
        for name, unit in (("propeller_force", "N"), ("tilt_torque", "N.m")):
            key = f"saturation.{name}"
            pair = tuple(raw[name])
            if len(pair) != 2:
                raise self.fail(key, f"expected [lower, upper] ({unit}), got {len(pair)} numbers")
            lower, upper = pair
            if not lower < upper:
                raise self.fail(key, f"lower bound must be < upper bound, got "
                                     f"[{lower!r}, {upper!r}] {unit}")
            bounds[name] = (lower, upper)
        lower, upper = bounds["propeller_force"]
        if lower < 0:
            raise self.fail("saturation.propeller_force",
                            f"lower bound must be >= 0 N (propellers only push), got {lower!r}")
        if upper > MAX_FORCE:
            raise self.fail("saturation.propeller_force", f"upper bound must be <= "
                                                          f"{_bound(MAX_FORCE)} N, got {upper!r}")
        lower, upper = bounds["tilt_torque"]
        if lower != -upper:
            # The plant takes one limit, tau_max, and clamps to [-tau_max, tau_max] (the
            # paper's limits are symmetric too); an asymmetric range would fly one range and
            # plot another.
            raise self.fail("saturation.tilt_torque",
                            f"must be symmetric, [-t, t] (the plant takes one limit, tau_max), "
                            f"got [{lower!r}, {upper!r}] N.m")
        if upper > MAX_TORQUE:
            raise self.fail("saturation.tilt_torque", f"upper bound must be <= "
                                                      f"{_bound(MAX_TORQUE)} N.m, got {upper!r}")
        return SaturationSpec(**bounds)

    def synthesis(self, raw: dict[str, Any], n: int) -> SynthesisSpec:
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
                raise self.fail(f"synthesis.{name}", f"expected a {rows} x {cols} matrix "
                                                     f"({text}, n = {n}), got {got[0]} x {got[1]}")
            array = np.array(value, dtype=float)
            array.setflags(write=False)
            matrices[name] = array
        max_gamma = raw["max_gamma"]
        if max_gamma is not None and not max_gamma > 0:
            raise self.fail("synthesis.max_gamma", f"must be > 0, got {max_gamma!r}")
        return SynthesisSpec(solver=raw["solver"], gains=raw["gains"], max_gamma=max_gamma,
                             gain_scale=raw["gain_scale"], **matrices)


    # -- [comms] ---------------------------------------------------------------------------

    def comms(self, raw: dict[str, Any], graph: GraphSpec, formation: FormationSpec,
              n_leaders: int) -> CommsSpec:
        for name, unit in (("rate", "Hz"), ("heartbeat_rate", "Hz"), ("stale_timeout", "s")):
            if not raw[name] > 0:
                raise self.fail(f"comms.{name}", f"must be > 0 {unit}, got {raw[name]!r}")
        key: bytes | None = None
        if raw["key"] is not None:
            text = raw["key"]
            if re.fullmatch(r"[0-9A-Fa-f]{64}", text) is None:
                # The value is a secret (or nearly one): never echo it.
                raise self.fail("comms.key", f"expected 64 hex digits (a 32-byte key), got a "
                                             f"string of {len(text)} characters (not shown)")
            key = bytes.fromhex(text)

        n_uavs = graph.uavs
        from uavform.comms.messages import SystemIdError, check_system_ids

        try:  # UAVs 1..N and leaders 254 downward must not share a MAVLink system id
            check_system_ids(n_uavs, n_leaders)
        except SystemIdError as exc:
            raise self.fail("graph.uavs", str(exc)) from exc
        leader_of = {i + 1: g for i, (t, g) in enumerate(zip(graph.theta, formation.groups))
                     if t}
        senders_of: dict[NodeId, list[NodeId]] = {NodeId.uav(i): [] for i in range(1, n_uavs + 1)}
        for e in graph.edges:
            senders_of[NodeId.uav(e.receiver)].append(NodeId.uav(e.sender))
        for i, k in leader_of.items():
            senders_of[NodeId.uav(i)].append(NodeId.leader(k))
        informed_leaders = set(leader_of.values())

        default = self.impairment(raw["default"], "comms.default", LinkImpairment())

        senders: dict[NodeId, LinkImpairment] = {}
        where_sender: dict[NodeId, str] = {}
        for k, entry in enumerate(raw["senders"]):
            key_k = f"comms.senders[{k}]"
            node = self.node(entry, key_k, "sender", "sender_leader", n_uavs, n_leaders,
                             informed_leaders)
            if node in senders:
                raise self.fail(key_k, f"{node.label} already has an override "
                                       f"({where_sender[node]})")
            where_sender[node] = key_k
            senders[node] = self.impairment(entry, key_k, default)

        links: dict[tuple[NodeId, NodeId], LinkImpairment] = {}
        where_link: dict[tuple[NodeId, NodeId], str] = {}
        for k, entry in enumerate(raw["links"]):
            key_k = f"comms.links[{k}]"
            receiver_id = entry["receiver"]
            if not 1 <= receiver_id <= n_uavs:
                raise self.fail(f"{key_k}.receiver", f"must be a UAV id in 1..{n_uavs} "
                                                     f"(graph.uavs = {n_uavs}), got {receiver_id}")
            sender = self.node(entry, key_k, "sender", "sender_leader", n_uavs, n_leaders, None)
            receiver = NodeId.uav(receiver_id)
            if sender not in senders_of[receiver]:
                existing = ", ".join(f"{_describe(s)} -> UAV {receiver_id}"
                                     for s in senders_of[receiver]) or "none"
                raise self.fail(key_k, f"no link {_describe(sender)} -> UAV {receiver_id} in the "
                                       f"routing (graph.edges, graph.theta, formation.groups); "
                                       f"links to UAV {receiver_id}: {existing}")
            pair = (sender, receiver)
            if pair in links:
                raise self.fail(key_k, f"link {_describe(sender)} -> UAV {receiver_id} already has "
                                       f"an override ({where_link[pair]})")
            where_link[pair] = key_k
            links[pair] = self.impairment(entry, key_k, senders.get(sender, default))

        outages: dict[NodeId, list[Outage]] = {}
        for k, entry in enumerate(raw["node_outages"]):
            key_k = f"comms.node_outages[{k}]"
            node = self.node(entry, key_k, "node", "leader", n_uavs, n_leaders, informed_leaders)
            outages.setdefault(node, []).append(self.outage(entry, key_k))

        return CommsSpec(
            rate=raw["rate"], heartbeat_rate=raw["heartbeat_rate"], signing=raw["signing"],
            key=key, stale_policy=raw["stale_policy"], stale_timeout=raw["stale_timeout"],
            default=default,
            links=tuple((s, r, imp) for (s, r), imp in links.items()),
            senders=tuple(senders.items()),
            node_outages=tuple((n, tuple(o)) for n, o in outages.items()),
        )

    def node(self, entry: dict[str, Any], key: str, uav_key: str, leader_key: str, n_uavs: int,
             n_leaders: int, informed_leaders: set[int] | None) -> NodeId:
        """The node named by exactly one of ``entry[uav_key]`` (UAV id), ``entry[leader_key]``.

        With ``informed_leaders``, a leader must be followed by a UAV with theta = 1 (otherwise
        it is not a node of the network).
        """
        uav, leader = entry[uav_key], entry[leader_key]
        if (uav is None) == (leader is None):
            given = "both" if uav is not None else "neither"
            raise self.fail(key, f"give exactly one of {uav_key} (UAV id) and {leader_key} "
                                 f"(leader number), got {given}")
        if uav is not None:
            if not 1 <= uav <= n_uavs:
                raise self.fail(f"{key}.{uav_key}", f"must be a UAV id in 1..{n_uavs} "
                                                    f"(graph.uavs = {n_uavs}), got {uav}")
            return NodeId.uav(uav)
        if not 1 <= leader <= n_leaders:
            raise self.fail(f"{key}.{leader_key}", f"leader {leader} does not exist (there are "
                                                   f"{n_leaders} [[leaders]], numbered "
                                                   f"1..{n_leaders})")
        if informed_leaders is not None and leader not in informed_leaders:
            raise self.fail(f"{key}.{leader_key}", f"leader {leader} sends to no UAV (no UAV with "
                                                   f"theta = 1 follows it), so it is not a node "
                                                   f"of the network")
        return NodeId.leader(leader)

    def outage(self, entry: dict[str, Any], key: str) -> Outage:
        start, end = entry["start"], entry["end"]
        if not start < end:
            raise self.fail(key, f"start must be < end, got start = {start!r} s, end = {end!r} s")
        return Outage(start, end)

    def impairment(self, entry: dict[str, Any], key: str, base: LinkImpairment) -> LinkImpairment:
        """``base`` with the impairment keys given in ``entry`` (checked) replaced."""
        changes: dict[str, Any] = {}
        for name in ("loss", "duplicate", "reorder"):
            if name in entry:
                changes[name] = self.probability(entry[name], f"{key}.{name}")
        for name in ("delay", "jitter", "duplicate_delay", "reorder_delay"):
            if name in entry:
                value = entry[name]
                if not value >= 0:
                    raise self.fail(f"{key}.{name}", f"must be >= 0 s, got {value!r}")
                changes[name] = value
        if entry.get("gilbert_elliott") is not None:
            ge_key = f"{key}.gilbert_elliott"
            ge = entry["gilbert_elliott"]
            changes["gilbert_elliott"] = GilbertElliott(**{
                name: self.probability(ge[name], f"{ge_key}.{name}")
                for name in ("p_good_to_bad", "p_bad_to_good", "loss_good", "loss_bad")})
        if "outages" in entry:
            changes["outages"] = tuple(self.outage(o, f"{key}.outages[{k}]")
                                       for k, o in enumerate(entry["outages"]))
        values = {name: getattr(base, name) for name in (
            "delay", "jitter", "loss", "gilbert_elliott", "outages", "duplicate",
            "duplicate_delay", "reorder", "reorder_delay")}
        values.update(changes)
        try:
            return LinkImpairment(**values)
        except (TypeError, ValueError) as exc:  # not expected after the checks above
            raise self.fail(key, str(exc)) from exc

    def probability(self, value: float, key: str) -> float:
        if not 0.0 <= value <= 1.0:
            raise self.fail(key, f"must be in [0, 1], got {value!r}")
        return value


def _describe(node: NodeId) -> str:
    """``"UAV 3"`` or ``"leader 1"``, as in messages."""
    return f"UAV {node.number}" if node.kind == "uav" else f"leader {node.number}"


# --------------------------------------------------------------------------------------------
# The generated part of docs/scenario.md
# --------------------------------------------------------------------------------------------

#: Markers around the generated ``[plant]`` rows in ``docs/scenario.md``.
PLANT_DOCS_BEGIN = ("<!-- [plant] keys: generated from uavform.plant.tiltrotor.PARAMETERS by "
                    "`python -m uavform.orchestrator.scenario`; do not edit -->")
PLANT_DOCS_END = "<!-- end of the generated [plant] keys -->"
SCENARIO_DOCS: Path = Path(__file__).resolve().parents[2] / "docs" / "scenario.md"


def docs_row(spec: KeySpec) -> str:
    """The row of ``spec`` in the key tables of ``docs/scenario.md``."""
    cells = (f"`{spec.path}`", spec.kind.value, spec.unit or "-", spec.default_repr,
             spec.allowed or "-", spec.doc)
    return "| " + " | ".join(cells) + " |"


def plant_docs_table() -> str:
    """The ``[plant]`` key table of ``docs/scenario.md``, generated from :data:`SCHEMA`."""
    header = "| Key | Type | Unit, frame | Default | Allowed | Meaning |\n|---|---|---|---|---|---|"
    rows = [docs_row(spec) for spec in SCHEMA if spec.path == "plant" or spec.path.startswith("plant.")]
    return "\n".join([PLANT_DOCS_BEGIN, header, *rows, PLANT_DOCS_END])


def update_plant_docs(path: Path = SCENARIO_DOCS) -> bool:
    """Rewrite the generated ``[plant]`` table in ``path``; True if the file changed."""
    text = path.read_text(encoding="utf-8")
    start, end = text.index(PLANT_DOCS_BEGIN), text.index(PLANT_DOCS_END) + len(PLANT_DOCS_END)
    new = text[:start] + plant_docs_table() + text[end:]
    if new != text:
        path.write_text(new, encoding="utf-8")
        logger.info("updated the [plant] keys in %s", path)
    return new != text

