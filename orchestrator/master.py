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
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from uavform.comms.network import CommsNetwork
from uavform.controller.graph import CommGraph
from uavform.controller.law import COMPENSATIONS, FormationLaw, FormationPlan
from uavform.orchestrator.columns import COMMANDS, LOG_COLUMNS, PLANT_OUTPUTS
from uavform.plant.fmu_runner import ExtractedFMU, PlantError, PlantInstance

__all__ = ["FlightLog", "fly"]

log = logging.getLogger(__name__)


@dataclass
class FlightLog:
    """How the flight ended, and its rows of :data:`uavform.orchestrator.columns.LOG_COLUMNS`
    (one per UAV per logged step).

    With a ``sink``, each logged step's rows go to it (for example a file writer) and none is
    kept, so a long flight's memory stays flat; without one they are kept in ``rows``.
    """

    rows: list[list[float]] = field(default_factory=list)
    status: str = "running"
    message: str = ""
    sink: Callable[[np.ndarray], None] | None = None
    steps_logged: int = 0

    def array(self) -> np.ndarray:
        """The rows as an array (steps * UAVs, len(LOG_COLUMNS))."""
        return np.array(self.rows, dtype=float).reshape(-1, len(LOG_COLUMNS))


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
    log_sink: Callable[[np.ndarray], None] | None = None,
    on_step: Callable[[float], None] | None = None,
    timers: dict[str, float] | None = None,
    mirror: Callable[[float, Callable[[Sequence[str]], dict[int, np.ndarray]]], None] | None = None,
    compensation: str = COMPENSATIONS[0],
) -> FlightLog:
    """Fly the formation for ``duration`` s in steps of ``step`` s; return the log.

    ``initial_positions``: UAV id -> (x, y, z) at t = 0 (m, ENU), at rest. The dimension n of
    the formation is the plan's (:attr:`FormationPlan.dimension`); ``Kr``, ``Kc`` are n x 2n.
    ``altitude`` (m) is the altitude reference for n = 2 (unused for n = 3).
    ``plant_parameters`` go to every FMU (``Scenario.plant_parameters()``: its ``alt_hold``
    must be 0 for n = 3); the master adds each UAV's start ``x0``, ``y0``, ``z0``.
    The flight stops early with status ``"diverged"`` on a non-finite output, a UAV farther
    than ``max_distance`` m from its planned position (norm over the n formation axes), or a
    UAV below the ground (z < 0).
    ``timers``, if given, accumulates wall time (s) per phase: ``plant`` (FMU get/set/step),
    ``links`` (publish and deliver), ``controllers`` (views and Eq. 4), ``logging``, ``ground``
    (the ``mirror``).
    ``on_step(t)`` is called after every step (progress bars, real-time pacing);
    ``mirror(t, read)`` is called at every step after the delivery (the ground-station stream:
    ``gcs.tlog`` and live MAVLink output); ``read(names)`` returns every UAV's FMU outputs
    ``names`` at ``t`` (UAV -> array; SI, ENU world frame, FLU body rates), read only if called.
    ``log_sink(rows)``, if given, receives every logged step's rows instead of the returned log,
    as an array (UAVs, len(LOG_COLUMNS)) that it may keep.
    ``compensation``: how the laws use the received states' ages (``controller/law.py``,
    ``COMPENSATIONS``; the scenario's ``controller.compensation``).
    """
    n = plan.dimension
    if np.shape(Kr) != (n, 2 * n) or np.shape(Kc) != (n, 2 * n):
        raise ValueError(f"Kr and Kc must be {n} x {2 * n} for a formation of dimension {n}, "
                         f"got {np.shape(Kr)} and {np.shape(Kc)}")
    params = dict(plant_parameters or {})
    if n == 3 and params.get("alt_hold") != 0.0:
        raise ValueError("a 3-D formation commands z itself: plant_parameters must set alt_hold = 0")
    clock = timers if timers is not None else {}
    for phase in ("plant", "links", "controllers", "logging", "ground"):
        clock.setdefault(phase, 0.0)
    now = time.perf_counter
    uav_ids = list(range(1, graph.N + 1))
    laws = {i: FormationLaw(i, graph, Kr, Kc, plan, compensation) for i in uav_ids}
    commanded = COMMANDS[:n]
    uavs = {}
    for i in uav_ids:
        x0, y0, z0 = initial_positions[i]
        # n = 3: z_ref is unused (alt_hold = 0); set to the start so that it means something.
        uavs[i] = PlantInstance(fmu, f"uav{i}", {**params, "x0": x0, "y0": y0, "z0": z0},
                                {"z_ref": altitude if n == 2 else z0, "az_cmd": 0.0})
    flight = FlightLog(sink=log_sink)
    n_steps = int(round(duration / step))
    # The plan in 3-D, looked up once: each UAV's leader and offset (n = 2: at zero height).
    leader_index = np.array([plan.groups[i - 1] - 1 for i in uav_ids])
    offsets = np.array([[*plan.offset(i), 0.0][:3] for i in uav_ids])  # (UAVs, 3), m
    layout = _LogLayout(uav_ids, n)

    def read_outputs(names: Sequence[str]) -> dict[int, np.ndarray]:
        return {i: uavs[i].get(names) for i in uav_ids}

    try:
        for k in range(n_steps + 1):
            t = k * step
            t0 = now()
            Y = {i: uavs[i].get(PLANT_OUTPUTS) for i in uav_ids}
            t1 = now()
            for i in uav_ids:  # 1. publish
                network.publish_uav_state(t, i, Y[i][0:3], Y[i][3:6])
            references = [_as_3d(leader.state(t), altitude) for leader in plan.leaders]
            for number, (p, v) in enumerate(references, start=1):
                network.publish_leader_state(t, number, p, v)
            network.deliver(t)  # 2. links
            t2 = now()
            clock["links"] += t2 - t1
            if mirror is not None:
                mirror(t, read_outputs)
                t2, t2g = now(), t2
                clock["ground"] += t2 - t2g
            commands = {}
            for i in uav_ids:  # 3. controllers: only what was received
                neighbours, ages = {}, {}
                leader = None  # the first leader in the view (a UAV has one at most)
                for node, s in network.view(i, t).items():  # one pass (three comprehensions cost 2x)
                    if node.kind == "uav":
                        neighbours[node.number] = (s.position_enu, s.velocity_enu)
                        ages[node.number] = s.age
                    elif leader is None:
                        leader = s
                commands[i] = laws[i].command(t, (Y[i][0:n], Y[i][3:3 + n]), neighbours,
                                              None if leader is None else (leader.position_enu, leader.velocity_enu),
                                              ages=ages, leader_age=0.0 if leader is None else leader.age)
            t3 = now()
            outputs = np.array([Y[i] for i in uav_ids])  # (UAVs, PLANT_OUTPUTS)
            # ground truth, logging only: every UAV's planned position (m) and velocity (m/s)
            planned_p = np.array([r[0] for r in references])[leader_index] + offsets
            planned_v = np.array([r[1] for r in references])[leader_index]
            status = _check(t, uav_ids, outputs, planned_p, max_distance, n)
            _log_rows(flight, layout.rows(t, outputs, [commands[i] for i in uav_ids], planned_p, planned_v))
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
            for i in uav_ids:  # 4. plants
                uavs[i].set(dict(zip(commanded, commands[i])))
                try:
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
        for uav in uavs.values():
            uav.close()


def _as_3d(state: tuple[np.ndarray, np.ndarray], altitude: float) -> tuple[np.ndarray, np.ndarray]:
    """A formation-plane state in 3-D (m, m/s, ENU): n = 2 gets z = altitude, vz = 0."""
    p, v = state
    if len(p) == 3:
        return p, v
    return np.array([p[0], p[1], altitude]), np.array([v[0], v[1], 0.0])


def _check(t: float, uav_ids: Sequence[int], outputs: np.ndarray, planned_p: np.ndarray, max_distance: float,
           n: int) -> str:
    """Why the flight must stop at ``t`` (the first UAV at fault), or "": a non-finite output,
    a UAV below the ground, or farther than ``max_distance`` m from its planned position."""
    distance = np.sqrt(np.sum((outputs[:, 0:n] - planned_p[:, 0:n]) ** 2, axis=1))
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


class _LogLayout:
    """Where each part of a step's log rows goes (:data:`LOG_COLUMNS`), for one flight."""

    def __init__(self, uav_ids: Sequence[int], n: int) -> None:
        self.ids = np.array(uav_ids, dtype=float)
        self.n = n
        self.y = LOG_COLUMNS.index(PLANT_OUTPUTS[0])
        self.u = LOG_COLUMNS.index(COMMANDS[0])
        self.e = LOG_COLUMNS.index("ex")

    def rows(self, t: float, outputs: np.ndarray, commands: Sequence[np.ndarray], planned_p: np.ndarray,
             planned_v: np.ndarray) -> np.ndarray:
        """The step's rows (UAVs, len(LOG_COLUMNS)): t, UAV, outputs, commands (0 beyond the
        formation's n axes), ground-truth errors of position (m) and velocity (m/s), ENU."""
        block = np.empty((len(self.ids), len(LOG_COLUMNS)))
        y, u, e = self.y, self.u, self.e
        block[:, 0] = t
        block[:, 1] = self.ids
        block[:, y:y + outputs.shape[1]] = outputs
        block[:, u:u + self.n] = commands
        block[:, u + self.n:u + len(COMMANDS)] = 0.0
        block[:, e:e + 3] = outputs[:, 0:3] - planned_p
        block[:, e + 3:e + 6] = outputs[:, 3:6] - planned_v
        return block


def _log_rows(flight: FlightLog, rows: np.ndarray) -> None:
    flight.steps_logged += 1
    if flight.sink is not None:
        flight.sink(rows)
    else:
        flight.rows.extend(rows.tolist())
