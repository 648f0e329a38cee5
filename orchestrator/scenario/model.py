"""The validated scenario (:class:`Scenario`) and what the run builds from it."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uavform.caches import LastResult
from uavform.comms.emulation import LinkImpairment, Outage
from uavform.comms.ground_station import GeoOrigin
from uavform.comms.messages import NodeId

if TYPE_CHECKING:
    from uavform.controller.constraints import DesignConstraints
    from uavform.controller.graph import CommGraph
    from uavform.controller.law import FormationPlan
    from uavform.controller.model import DesignWeights


@dataclass(frozen=True)
class SaturationSpec:
    """Actuator ranges (lower, upper): propeller force (N), rotor-tilt torque (N.m); the
    defaults are the plant's (``f_min``, ``f_max``, ``tau_max``), through :data:`SCHEMA`."""

    propeller_force: tuple[float, float]
    tilt_torque: tuple[float, float]


@dataclass(frozen=True)
class GustSpec:
    """One ``[[wind.gusts]]`` entry: the 1-cosine gust ``amplitude / 2 (1 - cos(2 pi (t - start)
    / duration))`` (m/s per ENU axis) over ``[start, start + duration)`` (s), on ``uavs``."""

    start: float
    duration: float
    amplitude: tuple[float, float, float]
    uavs: tuple[int, ...]

    def profile(self, t: float) -> float:
        """The dimensionless 1-cosine profile at ``t`` (s): 0 outside the gust, 1 at its middle."""
        tau = t - self.start
        if not 0.0 <= tau < self.duration:
            return 0.0
        return 0.5 * (1.0 - math.cos(2.0 * math.pi * tau / self.duration))


#: The MIL-F-8785C low-altitude turbulence intensities (``uavform.orchestrator.cosim.turbulence.INTENSITIES``
#: has their W20; tested equal).
TURBULENCE_INTENSITIES = ("light", "moderate", "severe")
#: Stream of the seed that draws the turbulence: ``SeedSequence(seed, spawn_key=(2,))``.
TURBULENCE_STREAM: int = 2


@dataclass(frozen=True)
class TurbulenceSpec:
    """The ``[wind.turbulence]`` table, resolved: the Dryden ``sigma`` (m/s) and ``length_scale``
    (m) of the (u, v, w) components (from ``intensity`` at ``altitude`` m, or given), the
    ``airspeed`` (m/s) the frozen field is swept at, the horizontal ``direction`` of u (a unit
    (east, north) vector), one field for all UAVs or one each (``correlated``), and ``start`` (s)."""

    sigma: tuple[float, float, float]
    length_scale: tuple[float, float, float]
    airspeed: float
    direction: tuple[float, float]
    correlated: bool
    start: float
    intensity: str | None
    altitude: float | None


@dataclass(frozen=True)
class WindSpec:
    """The ``[wind]`` table: ``steady``, the wind velocity (m/s, ENU world frame: east, north,
    up) every UAV flies in, the same everywhere and at every time, the ``gusts`` and the
    ``turbulence`` added to it (its default, calm, is in :data:`SCHEMA`)."""

    steady: tuple[float, float, float]
    gusts: tuple[GustSpec, ...] = ()
    turbulence: TurbulenceSpec | None = None

    @property
    def calm(self) -> bool:
        """No wind at all."""
        return not any(self.steady) and not self.gusts and self.turbulence is None


#: Where a disturbance enters: ``command`` adds Omega to the commanded acceleration (the paper's
#: Bd = B), ``force`` is a force mass * Omega on the airframe (the FMU's dist inputs).
DISTURBANCE_KINDS = ("command", "force")
#: The time profile of a disturbance between its start and its stop.
DISTURBANCE_SHAPES = ("step", "sine", "chirp")


@dataclass(frozen=True)
class DisturbanceSpec:
    """One ``[[disturbances]]`` entry: ``kind`` (:data:`DISTURBANCE_KINDS`), the ``uavs`` it acts
    on, its ``shape`` (:data:`DISTURBANCE_SHAPES`), ``amplitude`` (m/s^2 per ENU axis), the
    ``frequencies`` (rad/s: one for a sine, the start and end of a linear chirp, none for a
    step) and its window ``[start, stop)`` (s; stop inf: to the end of the flight); a sine's
    ``phase`` per axis (rad): ``amplitude_a sin(w (t - start) + phase_a)``."""

    kind: str
    uavs: tuple[int, ...]
    shape: str
    amplitude: tuple[float, float, float]
    frequencies: tuple[float, ...]
    start: float
    stop: float
    phase: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def vector(self, t: float) -> np.ndarray:
        """Omega of this entry at ``t`` (s) per ENU axis (m/s^2): ``amplitude * profile(t)``, or
        for a sine with phases ``amplitude_a sin(w (t - start) + phase_a)``; 0 outside the window."""
        if self.shape != "sine" or not any(self.phase):
            return self.profile(t) * np.asarray(self.amplitude, dtype=float)
        if not self.start <= t < self.stop:
            return np.zeros(3)
        return np.asarray(self.amplitude, dtype=float) * np.sin(self.frequencies[0] * (t - self.start)
                                                                 + np.asarray(self.phase, dtype=float))

    def profile(self, t: float) -> float:
        """The dimensionless profile at ``t`` (s): 1 (step), sin(w tau) (sine) or
        sin(w0 tau + (w1 - w0) tau^2 / (2 T)) (chirp over T = stop - start), tau = t - start;
        0 outside the window."""
        if not self.start <= t < self.stop:
            return 0.0
        tau = t - self.start
        if self.shape == "step":
            return 1.0
        if self.shape == "sine":
            return math.sin(self.frequencies[0] * tau)
        w0, w1 = self.frequencies
        return math.sin(w0 * tau + (w1 - w0) * tau * tau / (2.0 * (self.stop - self.start)))


@dataclass(frozen=True)
class ControllerSpec:
    """The ``[controller]`` settings: ``compensation``, one of
    :data:`uavform.controller.law.COMPENSATIONS`, and integral action (``integral``, its weight
    ``integral_weight`` c_q, 1/s); their defaults are in :data:`SCHEMA`."""

    compensation: str
    integral: bool = False
    integral_weight: float = 0.3


@dataclass(frozen=True, eq=False)
class SynthesisSpec:
    """Synthesis settings; ``C``, ``D``, ``Dd`` are read-only arrays or None (model defaults)."""

    solver: str
    C: np.ndarray | None
    D: np.ndarray | None
    Dd: np.ndarray | None
    gains: str
    max_gamma: float | None
    gain_scale: float
    max_gain: float | None = None
    min_decay: float = 0.0
    max_frequency: float = math.inf
    """Resolved: the scenario's, or the plant's tilt-reference bandwidth over
    :data:`uavform.controller.constraints.TIMESCALE_SEPARATION`; inf: no bound."""
    min_damping: float = 0.0
    depth_weight: float | None = None
    """The Lyapunov matrix's depth weight (None: automatic), :mod:`uavform.controller.lmi`."""

    def _matrices(self) -> tuple[np.ndarray | None, ...]:
        return (self.C, self.D, self.Dd)

    def _scalars(self) -> tuple[Any, ...]:
        return (self.solver, self.gains, self.max_gamma, self.gain_scale, self.max_gain, self.min_decay,
                self.max_frequency, self.min_damping, self.depth_weight)

    def constraints(self) -> DesignConstraints:
        """The design constraints of Theorem 1 (:mod:`uavform.controller.constraints`)."""
        from uavform.controller.constraints import DesignConstraints

        return DesignConstraints(self.max_gain, self.min_decay, self.max_frequency, self.min_damping)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SynthesisSpec):
            return NotImplemented
        return self._scalars() == other._scalars() and all(
            (a is None and b is None)
            or (a is not None and b is not None and a.shape == b.shape and np.array_equal(a, b))
            for a, b in zip(self._matrices(), other._matrices(), strict=True)
        )

    def __hash__(self) -> int:
        return hash(self._scalars() + tuple(
            None if m is None else (m.shape, m.tobytes()) for m in self._matrices()
        ))


@dataclass(frozen=True)
class CommsSpec:
    """The ``[comms]`` settings, with every per-link and per-sender override fully resolved.

    Nodes are :class:`uavform.comms.messages.NodeId`. ``links`` holds ``(sender, receiver, impairment)``
    for each ``[[comms.links]]`` entry (inheriting from the sender's override, then from
    ``default``: :func:`uavform.comms.plan.impairment_of`); ``senders`` holds ``(sender, impairment)`` for each ``[[comms.senders]]`` entry
    (inheriting from ``default``); ``node_outages`` holds ``(node, outages)``. ``key`` is the
    signing key (None: a fresh random key per run, never written); it is left out of ``repr``.
    """

    rate: float
    """Hz, state publication rate (simulation time)."""
    heartbeat_rate: float
    """Hz, HEARTBEAT rate (simulation time)."""
    signing: bool
    key: bytes | None = field(repr=False)
    stale_policy: str
    stale_timeout: float
    """s, age after which a neighbour is stale (``stale_policy = "drop"``)."""
    default: LinkImpairment
    links: tuple[tuple[NodeId, NodeId, LinkImpairment], ...]
    senders: tuple[tuple[NodeId, LinkImpairment], ...]
    node_outages: tuple[tuple[NodeId, tuple[Outage, ...]], ...]


@dataclass(frozen=True)
class RunSpec:
    """Co-simulation settings (s, m, m/s^2, ENU); their defaults are in :data:`SCHEMA`.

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
    preflight: str
    """The pre-flight check's mode: "refuse", "warn" or "off" (uavform.orchestrator.analysis.preflight)."""
    log_rate: float | None = None
    """Hz, rate of the logged trajectory rows (None: every step)."""
    duration_auto: bool = False
    """``run.duration = "auto"``: ``duration`` is ``bounds.AUTO_DURATION_LIMIT`` until the run
    resolves it from the predicted settling time."""

    @property
    def log_every(self) -> int:
        """Steps between two logged rows: round(1 / (log_rate * step)) (1: every step)."""
        return 1 if self.log_rate is None else max(1, int(round(1.0 / (self.log_rate * self.step))))



def leaders_of(graph: CommGraph, formation: FormationPlan) -> dict[int, int]:
    """UAV id -> number of the virtual leader it follows, for the leader-informed UAVs of
    ``graph`` (theta = 1): the leaders' routes of the network."""
    return {i: formation.groups[i - 1] for i in graph.leader_informed}


#: Stream of the seed that draws ``run.initial_spread``: ``SeedSequence(seed, spawn_key=(1,))``,
#: apart from the link streams of ``uavform.comms.emulation`` (``SeedSequence([seed, sender, receiver])``).
INITIAL_SPREAD_STREAM: int = 1
#: Default start relative to the planned position at t = 0 (m, ENU x, y, z).
DEFAULT_START_SHIFT: tuple[float, float, float] = (-2.0, 0.5, 0.0)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (:func:`load_scenario` fills in every default); ``source`` is the
    file it was loaded from."""

    name: str
    description: str
    graph: CommGraph
    """The communication graph (UAV ids 1..N, theta, edges), as the formation law uses it."""
    formation: FormationPlan
    """Dimension n, groups, offsets h_i (m, ENU) and the virtual leaders' trajectories."""
    saturation: SaturationSpec
    synthesis: SynthesisSpec
    source: Path | None
    comms: CommsSpec
    seed: int
    """The run's seed: every random choice derives from it."""
    run: RunSpec
    plant: Mapping[str, float] = field(hash=False)
    """Every ``[plant]`` parameter (defaults filled in), by name, SI units."""
    origin: GeoOrigin
    """Where the ENU origin is on Earth (WGS-84), for the ground-station stream only."""
    controller: ControllerSpec
    """How the formation laws use what they receive."""
    wind: WindSpec
    """The wind the UAVs fly in (ENU, m/s); the FMUs' wind inputs."""
    disturbances: tuple[DisturbanceSpec, ...]
    """The external disturbances Omega (m/s^2, ENU), in file order."""
    plant_uav: Mapping[int, Mapping[str, float]] = field(default_factory=dict, hash=False)
    """Per UAV whose plant differs (``[plant.uav.N]``): the FMU parameters that differ from
    :attr:`plant` (true values by name, the inner loops' model as ``assumed_<name>``), SI."""

    def network_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :class:`uavform.comms.network.CommsNetwork` for this scenario.

        Everything but ``tlog_dir`` and ``trace``: ``CommsNetwork(**s.network_kwargs())``.
        ``link_impairments`` and ``sender_impairments`` are fully resolved (inheritance applied).
        """
        c = self.comms
        return {
            "graph": self.graph,
            "leader_of": leaders_of(self.graph, self.formation),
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

    def network_plan(self) -> Any:
        """The :class:`uavform.comms.plan.NetworkPlan` of this scenario: every directed link with
        its resolved impairment (link override over sender override over ``comms.default``)."""
        from uavform.comms.plan import NetworkPlan

        def build() -> Any:
            kwargs = self.network_kwargs()
            return NetworkPlan.build(kwargs["graph"], kwargs["leader_of"], impairment=kwargs["impairment"],
                                     link_impairments=kwargs["link_impairments"],
                                     sender_impairments=kwargs["sender_impairments"])

        return _LAST_NETWORK_PLAN.get((self.graph, self.formation, self.comms), build)  # what it reads (frozen)

    def plant_parameters(self, uav: int | None = None) -> dict[str, float]:
        """Every FMU parameter the scenario sets (SI): ``[plant]`` (and ``[plant.uav.N]`` for
        ``uav`` N; None: the common plant), the saturations (N, N.m) and ``alt_hold`` (1: the
        plant holds run.altitude, n = 2; 0: the law commands z, n = 3). The master adds each
        UAV's start (x0, y0, z0)."""
        sat = self.saturation
        own = self.plant_uav.get(uav, {}) if uav is not None else {}
        return {**self.plant, **own,
                "f_min": sat.propeller_force[0], "f_max": sat.propeller_force[1],
                "tau_max": max(-sat.tilt_torque[0], sat.tilt_torque[1]),
                "alt_hold": 1.0 if self.formation.dimension == 2 else 0.0}

    def base_positions(self) -> dict[int, tuple[float, float, float]]:
        """UAV id -> (x, y, z) start before the spread (m, ENU): ``run.initial_positions``
        (z = run.altitude for n = 2), else the planned position at t = 0 shifted by
        :data:`DEFAULT_START_SHIFT` (z = run.altitude for n = 2)."""
        n = self.formation.dimension
        altitude = self.run.altitude

        def positions() -> dict[int, tuple[float, float, float]]:
            if self.run.initial_positions is not None:
                rows = [tuple(float(v) for v in r) for r in self.run.initial_positions]
            else:
                rows = [tuple(float(v) for v in np.asarray(self.formation.leaders[g - 1].position) + np.asarray(h)
                              + np.asarray(DEFAULT_START_SHIFT[:n]))
                        for g, h in zip(self.formation.groups, self.formation.offsets, strict=True)]
            return {i + 1: (r[0], r[1], r[2] if n == 3 else altitude) for i, r in enumerate(rows)}

        return dict(_LAST_BASE_POSITIONS.get((self.formation, self.run), positions))  # what it reads (frozen)

    def spread_offsets(self) -> np.ndarray:
        """(N, 3) offsets of the starts (m, ENU x, y, z), drawn in UAV order from the seed's own
        stream (:data:`INITIAL_SPREAD_STREAM`), uniform in a disc (n = 2, horizontal, z = 0:
        r = R sqrt(U1), phi = 2 pi U2) or in a ball (n = 3: r = R U1^(1/3), cos(polar) =
        1 - 2 U3, phi = 2 pi U2) of radius R = ``run.initial_spread``."""
        n_uavs, radius = self.graph.n_uavs, self.run.initial_spread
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
        """The H-infinity weights C, D, Dd: the scenario's, or the documented defaults; with
        ``controller.integral`` those for the integral model (``integral_weight`` on q~)."""
        from uavform.controller.model import DesignWeights

        defaults = DesignWeights.default(self.formation.dimension)
        spec = self.synthesis
        weights = DesignWeights(
            C=defaults.C if spec.C is None else spec.C,
            D=defaults.D if spec.D is None else spec.D,
            Dd=defaults.Dd if spec.Dd is None else spec.Dd,
        )
        # With integral action: z gains the block c_q q~ (DesignWeights.with_integral)
        return weights.with_integral(self.controller.integral_weight) if self.controller.integral else weights


#: :meth:`Scenario.base_positions`' last positions, by the formation and the run.
_LAST_BASE_POSITIONS: LastResult[dict[int, tuple[float, float, float]]] = LastResult()
#: :meth:`Scenario.network_plan`'s last plan (a frozen value), by the graph, formation and comms.
_LAST_NETWORK_PLAN: LastResult[Any] = LastResult()
