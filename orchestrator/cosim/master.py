"""The co-simulation master: FMUs, formation controllers and MAVLink links in lockstep.

Coupling scheme, at every communication step ``t_k = k h`` (h = 10 ms by default):

1. every UAV reads its plant outputs (FMU, ENU) and publishes its state; every virtual leader
   publishes its reference (the network decides whether a sample is due at its rate);
2. the links deliver everything due by ``t_k`` (real UDP datagrams, emulated impairments);
3. every controller computes ``u_i`` (Eq. 4) from its own state and what it has received;
4. the commands are set as the FMUs' inputs and every FMU steps from ``t_k`` to ``t_k + h``.

The formation has dimension n (the plan's): n = 2 is planar, the law commands ``ax_cmd``,
``ay_cmd`` and the plant's altitude loop holds ``z_ref`` = the altitude (``alt_hold`` = 1,
``az_cmd`` = 0); n = 3 commands ``ax_cmd``, ``ay_cmd``, ``az_cmd`` and the plant holds no
altitude (``alt_hold`` = 0). Every UAV publishes its 3-D state either way.

Simulation time only (lockstep): the same scenario and seed give identical results. The
ground-truth formation errors ``xi~_i = xi_i - xi_vl(i) - h_i`` are computed here for logging
only, in 3-D (n = 2: the planned altitude is the altitude reference, its velocity 0); no
controller sees them.

This module holds the loop; scenario wiring and result files build on :func:`fly`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from uavform.comms.network import CommsNetwork
from uavform.controller.graph import CommGraph
from uavform.controller.law import COMPENSATIONS, FormationLaws, FormationPlan
from uavform.controller.model import DesignWeights
from uavform.orchestrator.cosim.columns import (
    COMMANDS,
    DISTURBANCE_COLUMNS,
    INTEGRAL_COLUMNS,
    LOG_COLUMNS,
    PERFORMANCE_COLUMNS,
    PLANT_OUTPUTS,
)
from uavform.orchestrator.cosim.disturbances import DisturbanceField
from uavform.orchestrator.runs.signals import deferred
from uavform.plant.fmu_runner import ExtractedFMU, PlantError, PlantInstance

if TYPE_CHECKING:
    from uavform.orchestrator.scenario import DisturbanceSpec
    from uavform.orchestrator.scenario.model import GustSpec, TurbulenceSpec

__all__ = ["FlightLog", "fly"]

log = logging.getLogger(__name__)


#: Logged steps per block handed to a ``log_sink`` (or kept): filling a preallocated block
#: and handing it over whole costs a fraction of a call and an array per step.
LOG_BLOCK_STEPS = 250


@dataclass
class FlightLog:
    """How the flight ended, and its rows of :data:`uavform.orchestrator.cosim.columns.LOG_COLUMNS`
    (one per UAV per logged step).

    With a ``sink``, the logged rows go to it in blocks of whole steps (for example a file
    writer) and none is kept, so a long flight's memory stays flat; without one they are kept
    in ``blocks``.
    """

    blocks: list[np.ndarray] = field(default_factory=list)
    status: str = "running"
    message: str = ""
    sink: Callable[[np.ndarray], None] | None = None
    steps_logged: int = 0

    def array(self) -> np.ndarray:
        """The kept rows as an array (steps * UAVs, len(LOG_COLUMNS))."""
        if not self.blocks:
            return np.empty((0, len(LOG_COLUMNS)))
        return np.concatenate(self.blocks)


def fly(
    fmu: ExtractedFMU,
    graph: CommGraph,
    Kr: np.ndarray,
    Kc: np.ndarray,
    plan: FormationPlan,
    network: CommsNetwork,
    initial_positions: Mapping[int, tuple[float, float, float]],
    *,
    duration: float,
    step: float,
    altitude: float,
    max_distance: float,
    plant_parameters: Mapping[str, float] | None = None,
    uav_parameters: Mapping[int, Mapping[str, float]] | None = None,
    log_sink: Callable[[np.ndarray], None] | None = None,
    on_step: Callable[[float], None] | None = None,
    timers: dict[str, float] | None = None,
    mirror: Callable[[float, Callable[[Sequence[str]], dict[int, np.ndarray]]], None] | None = None,
    compensation: str = COMPENSATIONS[0],
    wind: Sequence[float] = (0.0, 0.0, 0.0),
    disturbances: Sequence[DisturbanceSpec] = (),
    gusts: Sequence[GustSpec] = (),
    turbulence: TurbulenceSpec | None = None,
    seed: int = 0,
    weights: DesignWeights | None = None,
    command_limit: Sequence[float] | None = None,
) -> FlightLog:
    """Fly the formation for ``duration`` s in steps of ``step`` s; return the log.

    ``initial_positions``: UAV id -> (x, y, z) at t = 0 (m, ENU), at rest. The dimension n of
    the formation is the plan's (:attr:`FormationPlan.dimension`); ``Kr``, ``Kc`` are n x 2n.
    ``altitude`` (m) is the altitude reference for n = 2 (unused for n = 3).
    ``plant_parameters`` go to every FMU (``Scenario.plant_parameters()``: its ``alt_hold``
    must be 0 for n = 3); ``uav_parameters`` (UAV id -> parameters) override them for single
    UAVs (``Scenario.plant_uav``); the master adds each UAV's start ``x0``, ``y0``, ``z0``.
    The flight stops early with status ``"diverged"`` on a non-finite output, a UAV farther
    than ``max_distance`` m from its planned position (norm over the n formation axes), or a
    UAV below the ground (z < 0).
    ``timers``, if given, accumulates wall time (s) per phase: ``plant`` (FMU get/set/step),
    ``links`` (publish and deliver), ``controllers`` (the received states and Eq. 4), ``logging``, ``ground``
    (the ``mirror``).
    ``on_step(t)`` is called after every step (progress bars, real-time pacing);
    ``mirror(t, read)`` is called at every step after the delivery (the ground-station stream:
    ``gcs.tlog`` and live MAVLink output); ``read(names)`` returns every UAV's FMU outputs
    ``names`` at ``t`` (UAV -> array; SI, ENU world frame, FLU body rates), read only if called.
    ``log_sink(rows)``, if given, receives the logged rows instead of the returned log, in
    blocks of whole steps in time order (:data:`LOG_BLOCK_STEPS` steps, the last block
    shorter; also when the flight stops early or is interrupted), as an array
    (steps * UAVs, len(LOG_COLUMNS)) that it may keep.
    ``compensation``: how the laws use the received states' ages (``controller/law.py``,
    ``COMPENSATIONS``; the scenario's ``controller.compensation``).
    ``wind``: the steady wind (m/s, ENU) every UAV flies in, on its FMU's wind inputs; ``gusts``
    add to it where and while they blow, and so does the ``turbulence`` (drawn from the stream of
    ``seed`` of :mod:`uavform.orchestrator.cosim.disturbances`; the wind inputs then set at every step).
    ``disturbances``: the external disturbances Omega (:mod:`uavform.orchestrator.cosim.disturbances`),
    sampled at every step and held over it; the log's commands are the law's, without them.
    ``weights``: the design weights (C, D, Dd) of the performance output z the log holds
    (None: :meth:`uavform.controller.model.DesignWeights.default`; for n x 3n gains, integral
    action, the integral model's, its q~ the master's integral of the ground-truth error).
    ``command_limit`` (m/s^2 per formation axis): with integral gains, the law's saturation and
    anti-windup (:class:`uavform.controller.law.FormationLaws`); unused otherwise.
    """
    n = plan.dimension
    if not (np.shape(Kr) == np.shape(Kc) and np.shape(Kr) in ((n, 2 * n), (n, 3 * n))):
        raise ValueError(f"Kr and Kc must be {n} x {2 * n} (or {n} x {3 * n}: integral action) for a formation "
                         f"of dimension {n}, got {np.shape(Kr)} and {np.shape(Kc)}")
    params = dict(plant_parameters or {})
    if n == 3 and params.get("alt_hold") != 0.0:
        raise ValueError("a 3-D formation commands z itself: plant_parameters must set alt_hold = 0")
    clock = timers if timers is not None else {}
    for phase in ("plant", "links", "controllers", "logging", "ground"):
        clock.setdefault(phase, 0.0)
    now = time.perf_counter
    uav_ids = list(range(1, graph.N + 1))
    integral = np.shape(Kr) == (n, 3 * n)
    laws = FormationLaws(graph, Kr, Kc, plan, compensation, uavs=uav_ids,
                         command_limit=command_limit if integral else None)
    commanded = COMMANDS[:n]
    uavs = _plant_instances(fmu, uav_ids, params, uav_parameters or {}, initial_positions, altitude, n, wind)
    flight = FlightLog(sink=log_sink)
    n_steps = int(round(duration / step))
    reference = _Reference.of(plan, altitude, uav_ids)
    leader_p0, leader_v, leader_index = reference.leader_p0, reference.leader_v, reference.leader_index
    offsets, planned_v = reference.offsets, reference.planned_v
    leader_numbers = range(1, len(plan.leaders) + 1)
    # This step's plant outputs (UAVs, PLANT_OUTPUTS; ENU, SI) and commands (UAVs, n; m/s^2),
    # read and set through calls bound once to their rows.
    outputs = np.zeros((len(uav_ids), len(PLANT_OUTPUTS)))
    inputs = np.zeros((len(uav_ids), n))
    read_plants = [uavs[i].output_reader(PLANT_OUTPUTS, outputs[k]) for k, i in enumerate(uav_ids)]
    omega = DisturbanceField(disturbances, uav_ids, n, gusts, wind, turbulence=turbulence, seed=seed, step=step)
    applied = np.zeros_like(inputs) if omega.has_command else inputs  # what the FMUs are given: u + Omega
    write_plants = [uavs[i].input_writer(commanded, applied[k]) for k, i in enumerate(uav_ids)]
    write_forces = ([uavs[i].input_writer(("dist_ax", "dist_ay", "dist_az"), omega.force[k])
                     for k, i in enumerate(uav_ids)] if omega.has_force else [])
    write_winds = ([uavs[i].input_writer(("wind_x", "wind_y", "wind_z"), omega.wind[k])
                    for k, i in enumerate(uav_ids)] if omega.varying_wind else [])
    disturbed = omega.has_command or omega.has_force or omega.varying_wind
    own_columns = [*range(n), *range(3, 3 + n)]  # [p, v] on the n formation axes
    received = _Received(network, laws, own_columns)
    log_block = _LogBlock(uav_ids, n, flight, weights or DesignWeights.default(n), omega, disturbed,
                          laws if integral else None)

    def read_outputs(names: Sequence[str]) -> dict[int, np.ndarray]:
        return {i: uavs[i].get(names) for i in uav_ids}

    try:
        for k in range(n_steps + 1):
            t = k * step
            t0 = now()
            for read in read_plants:
                read()
            t1 = now()
            for row, i in enumerate(uav_ids):  # 1. publish
                network.publish_uav_state(t, i, outputs[row, 0:3], outputs[row, 3:6])
            leader_p = leader_p0 + leader_v * t  # (leaders, 3), m, ENU
            for number, p, v in zip(leader_numbers, leader_p, leader_v):
                network.publish_leader_state(t, number, p, v)
            network.deliver(t)  # 2. links
            t2 = now()
            clock["links"] += t2 - t1
            if mirror is not None:
                mirror(t, read_outputs)
                t2, t2g = now(), t2
                clock["ground"] += t2 - t2g
            # 3. controllers: only what was received
            states, present, ages = received(t)
            inputs[:] = laws.commands(t, outputs[:, own_columns], states, present, ages)
            t3 = now()
            # ground truth, logging only: every UAV's planned position (m) and velocity (m/s)
            error_p = outputs[:, 0:3] - (leader_p[leader_index] + offsets)
            error_v = outputs[:, 3:6] - planned_v
            status = _check(t, uav_ids, outputs, error_p, max_distance, n)
            if disturbed:  # Omega at t, held over the step
                omega.at(t)
            log_block.add(t, outputs, inputs, error_p, error_v)
            t4 = now()
            clock["plant"] += t1 - t0
            clock["controllers"] += t3 - t2
            clock["logging"] += t4 - t3
            if status:
                flight.status, flight.message = "diverged", status
                log.warning("flight diverged at t = %.2f s: %s", t, status)
                return flight
            if k == n_steps:
                break
            t5 = now()
            if omega.has_command:
                np.add(inputs, omega.command, out=applied)
            for row, i in enumerate(uav_ids):  # 4. plants
                try:
                    write_plants[row]()
                    if write_forces:
                        write_forces[row]()
                    if write_winds:
                        write_winds[row]()
                    uavs[i].step(step)
                except PlantError as exc:  # the FMU refused the step: the run ends here
                    flight.status = "diverged"
                    flight.message = f"UAV {i}: the plant FMU failed at t = {t:.2f} s: {exc}"
                    log.warning("flight diverged: %s", flight.message)
                    return flight
            clock["plant"] += now() - t5
            if on_step is not None:
                on_step(t)
        flight.status = "completed"
        return flight
    except KeyboardInterrupt:
        flight.status, flight.message = "interrupted", f"interrupted at t = {t:.2f} s"
        return flight
    finally:
        try:
            log_block.flush()  # whatever ended the flight, the steps flown reach the log
        except KeyboardInterrupt:  # held back over that hand-over, delivered after it: all is logged
            if flight.status in ("running", "completed"):
                flight.status, flight.message = "interrupted", f"interrupted at t = {t:.2f} s"
        finally:
            for uav in uavs.values():
                uav.close()


def _plant_instances(fmu: ExtractedFMU, uav_ids: Sequence[int], params: Mapping[str, float],
                     own: Mapping[int, Mapping[str, float]], initial_positions: Mapping[int, tuple[float, float, float]],
                     altitude: float, n: int, wind: Sequence[float]) -> dict[int, PlantInstance]:
    """One FMU instance per UAV, ``params`` (with the UAV's ``own`` overrides) and its start
    (x0, y0, z0; m, ENU) set, at rest,
    commanding no vertical acceleration, in the steady ``wind`` (m/s, ENU: held on the wind
    inputs for the whole flight); n = 2 holds ``altitude`` (m)."""
    steady = dict(zip(("wind_x", "wind_y", "wind_z"), map(float, wind), strict=True)) if any(wind) else {}
    uavs = {}
    for i in uav_ids:
        x0, y0, z0 = initial_positions[i]
        # n = 3: z_ref is unused (alt_hold = 0); set to the start so that it means something.
        uavs[i] = PlantInstance(fmu, f"uav{i}", {**params, **own.get(i, {}), "x0": x0, "y0": y0, "z0": z0},
                                {"z_ref": altitude if n == 2 else z0, "az_cmd": 0.0, **steady})
    return uavs


@dataclass(frozen=True)
class _Reference:
    """The plan in 3-D, looked up once: p_vl(t) = ``leader_p0`` + ``leader_v`` t (leaders, 3; m,
    m/s, ENU; n = 2: at the altitude, vz = 0), each UAV's leader (``leader_index``, 0-based)
    and offset (UAVs, 3; m; n = 2: at zero height), and its planned velocity (UAVs, 3; m/s: its
    leader's, constant)."""

    leader_p0: np.ndarray
    leader_v: np.ndarray
    leader_index: np.ndarray
    offsets: np.ndarray
    planned_v: np.ndarray

    @classmethod
    def of(cls, plan: FormationPlan, altitude: float, uav_ids: Sequence[int]) -> _Reference:
        at_start = [_as_3d((np.array(lp.position, float), np.array(lp.velocity, float)), altitude)
                    for lp in plan.leaders]
        leader_p0 = np.array([p for p, _ in at_start]).reshape(-1, 3)
        leader_v = np.array([v for _, v in at_start]).reshape(-1, 3)
        leader_index = np.array([plan.groups[i - 1] - 1 for i in uav_ids])
        offsets = np.array([[*plan.offset(i), 0.0][:3] for i in uav_ids])
        return cls(leader_p0, leader_v, leader_index, offsets, leader_v[leader_index])


class _Received:
    """What the laws may use at a step, per term of the laws (their slots i <- j, then the leader
    rows of the UAVs with theta_i = 1), from the arrays the network keeps as it accepts states
    (:meth:`uavform.comms.network.CommsNetwork.received_states`)."""

    def __init__(self, network: CommsNetwork, laws: FormationLaws, columns: Sequence[int]) -> None:
        leader_of = {i: next((s for s in network.senders_of(i) if s.kind == "leader"), None) for i in laws.informed}
        terms = [*laws.slots, *((i, leader_of[i]) for i in laws.informed)]
        linked = [k for k, (_, sender) in enumerate(terms) if sender is not None]  # a leader may be left out
        self.store = network.received_states([terms[k] for k in linked])
        self.columns = None if list(columns) == list(range(6)) else list(columns)
        self.linked = None if len(linked) == len(terms) else np.array(linked, dtype=int)
        self.states = np.zeros((len(terms), len(columns)))
        self.present, self.ages = np.zeros(len(terms), dtype=bool), np.zeros(len(terms))

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At sim time ``t`` (s), per term: the state ``[p, v]`` received there (the laws' n
        axes), whether it may be used, and its age (s)
        (:meth:`uavform.controller.law.FormationLaws.commands`' arguments)."""
        present, ages = self.store.usable(t)
        states = self.store.states if self.columns is None else self.store.states[:, self.columns]
        if self.linked is None:
            return states, present, ages
        self.states[self.linked], self.present[self.linked], self.ages[self.linked] = states, present, ages
        return self.states, self.present, self.ages


def _as_3d(state: tuple[np.ndarray, np.ndarray], altitude: float) -> tuple[np.ndarray, np.ndarray]:
    """A formation-plane state in 3-D (m, m/s, ENU): n = 2 gets z = altitude, vz = 0."""
    p, v = state
    if len(p) == 3:
        return p, v
    return np.array([p[0], p[1], altitude]), np.array([v[0], v[1], 0.0])


def _check(t: float, uav_ids: Sequence[int], outputs: np.ndarray, error_p: np.ndarray, max_distance: float,
           n: int) -> str:
    """Why the flight must stop at ``t`` (the first UAV at fault), or "": a non-finite output,
    a UAV below the ground, or farther than ``max_distance`` m from its planned position
    (``error_p``: position minus planned position, m, ENU; the norm over the n formation axes)."""
    # Fast path, every step: a finite sum means every output is finite, and a squared distance
    # clearly inside the bound means every distance is (the exact test below decides the rest).
    if (math.isfinite(outputs.sum()) and outputs[:, 2].min() >= 0.0
            and (error_p[:, 0:n] ** 2).sum(axis=1).max() < max_distance ** 2 * (1.0 - 1e-9)):
        return ""
    distance = np.sqrt(np.sum(error_p[:, 0:n] ** 2, axis=1))
    bad = ~np.isfinite(outputs).all(axis=1) | (outputs[:, 2] < 0.0) | (distance > max_distance)
    if not bad.any():
        return ""
    k = int(np.flatnonzero(bad)[0])
    i, y = uav_ids[k], outputs[k]
    if not np.all(np.isfinite(y)):
        return f"UAV {i}: non-finite plant output at t = {t:.2f} s"
    if y[2] < 0.0:
        return f"UAV {i}: below the ground (z = {y[2]:.2f} m) at t = {t:.2f} s"
    return f"UAV {i}: {distance[k]:.1f} m from its planned position (bound {max_distance:g} m) at t = {t:.2f} s"


class _LogBlock:
    """Buffers the logged steps' rows (:data:`LOG_COLUMNS`) and hands them to the flight's log
    in blocks of :data:`LOG_BLOCK_STEPS` whole steps (one array per block, never reused), each
    hand-over with SIGINT and SIGTERM held back (:func:`uavform.orchestrator.runs.signals.deferred`),
    so that an interrupt never cuts a block in two."""

    def __init__(self, uav_ids: Sequence[int], n: int, flight: FlightLog, weights: DesignWeights,
                 field: DisturbanceField, varying: bool, laws: FormationLaws | None = None) -> None:
        self.ids = np.array(uav_ids, dtype=float)
        self.n = n
        self.flight = flight
        self.y = LOG_COLUMNS.index(PLANT_OUTPUTS[0])
        self.u = LOG_COLUMNS.index(COMMANDS[0])
        self.e = LOG_COLUMNS.index("ex")
        self.w = LOG_COLUMNS.index(DISTURBANCE_COLUMNS[0])
        self.z = LOG_COLUMNS.index(PERFORMANCE_COLUMNS[0])
        # z_i = C xi~_i + D u_i + Dd Omega_i (Eq. 2) on rows, filled per block (:meth:`_performance`)
        self.Ct, self.Dt, self.Ddt = (np.array(m, dtype=float).T for m in (weights.C, weights.D, weights.Dd))
        e, u, w = self.e, self.u, self.w
        self.xi_columns = [*range(e, e + n), *range(e + 3, e + 3 + n)]  # xi~ = [p~; v~] on the n axes
        self.u_columns, self.omega_columns = slice(u, u + n), slice(w + 3, w + 3 + n)
        # Integral action: the law's integrators (the integral part of each command) are logged, and
        # z = C [q~; p~; v~] + D u with q~ the integral of the ground-truth error (rectangle rule,
        # as the law's); its 3n components fit the z columns for n = 2 only (n = 3: NaN).
        # The disturbance columns come from ``field``: copied at every step where it ``varying``,
        # else constant (the steady wind, no Omega), filled once per block.
        self.field, self.varying = field, varying
        self.laws = laws
        self.i = LOG_COLUMNS.index(INTEGRAL_COLUMNS[0])
        self.q = np.zeros((len(uav_ids), n))
        self.t_prev: float | None = None
        self.rows = self._new()
        self.used = 0

    def _new(self) -> np.ndarray:
        rows = np.empty((LOG_BLOCK_STEPS, len(self.ids), len(LOG_COLUMNS)))
        rows[:, :, 1] = self.ids
        rows[:, :, self.u + self.n:self.u + len(COMMANDS)] = 0.0  # commands beyond the n axes
        integrated = 0 if self.laws is None else self.n
        rows[:, :, self.i + integrated:self.i + len(INTEGRAL_COLUMNS)] = 0.0  # no integral action, or beyond n
        rows[:, :, self.z + 2 * self.n:self.z + len(PERFORMANCE_COLUMNS)] = 0.0  # z beyond 2n
        if not self.varying:
            self._disturbances(rows)
        return rows

    def _disturbances(self, rows: np.ndarray) -> None:
        """Copy the field's wind (m/s), Omega (m/s^2) and flag into ``rows`` (..., UAVs, columns)."""
        w, field = self.w, self.field
        rows[..., w:w + 3] = field.wind
        rows[..., w + 3:w + 6] = field.omega
        rows[..., w + 6] = field.acting

    def add(self, t: float, outputs: np.ndarray, commands: np.ndarray, error_p: np.ndarray,
            error_v: np.ndarray) -> None:
        """One step's rows: t, UAV, outputs, commands (0 beyond the formation's n axes),
        ground-truth errors of position (m) and velocity (m/s), ENU, the wind (m/s), Omega
        (m/s^2) and whether a disturbance acts (the field, as it is at ``t``), and z (Eq. 2)."""
        block = self.rows[self.used]
        y, u, e, n = self.y, self.u, self.e, self.n
        field = self.field
        block[:, 0] = t
        block[:, y:y + outputs.shape[1]] = outputs
        block[:, u:u + n] = commands
        block[:, e:e + 3] = error_p
        block[:, e + 3:e + 6] = error_v
        if self.varying:
            self._disturbances(block)
        if self.laws is not None:
            block[:, self.i:self.i + n] = self.laws.integrators
            if self.t_prev is not None:
                self.q += (t - self.t_prev) * error_p[:, :n]
            self.t_prev = t
            width = len(PERFORMANCE_COLUMNS)
            if 3 * n <= width:
                xi = np.hstack([self.q, error_p[:, :n], error_v[:, :n]])
                block[:, self.z:self.z + 3 * n] = xi @ self.Ct + commands @ self.Dt + field.omega[:, :n] @ self.Ddt
            else:
                block[:, self.z:self.z + width] = np.nan
        self.used += 1
        if self.used == LOG_BLOCK_STEPS:
            self.flush()

    def _performance(self, rows: np.ndarray) -> None:
        """Fill z (Eq. 2) of ``rows`` from their errors, commands and Omega, all rows at once
        (integral action: filled step by step in :meth:`add`)."""
        if self.laws is not None:
            return
        rows[:, self.z:self.z + 2 * self.n] = (rows[:, self.xi_columns] @ self.Ct + rows[:, self.u_columns] @ self.Dt
                                               + rows[:, self.omega_columns] @ self.Ddt)

    def flush(self) -> None:
        """Hand the buffered steps to the flight's sink (or keep them in its blocks)."""
        if not self.used:
            return
        rows = self.rows[:self.used].reshape(-1, len(LOG_COLUMNS))
        self._performance(rows)
        flight = self.flight
        with deferred():  # an interrupt waits for the block to be handed over whole
            if flight.sink is not None:
                flight.sink(rows)
            else:
                flight.blocks.append(rows)
            flight.steps_logged += self.used
            self.rows, self.used = self._new(), 0
