"""The leader-follower + consensus formation law of Eq. 4, one instance per UAV.

    u_i = theta_i Kr xi~_i + sum_j w_ij Kc (xi~_i - xi~_j),    xi~_i = xi_i - xi_vl(i) - h_i

with ``xi = [p; v]`` (m, m/s) on the n formation axes of the world frame (ENU x, y for n = 2;
x, y, z for n = 3) and ``h_i = [h_p,i; 0]``. ``u_i`` is the commanded acceleration (m/s^2,
same frame and axes).

Information structure (``docs/paper.md``): UAV i uses its own state, the formation
plan (every UAV's offset and group and the relative motion of the virtual leaders, known
before flight), the states it receives from its in-neighbours j (w_ij > 0), and its virtual
leader's state only when theta_i = 1. For two UAVs of different groups,

    xi~_i - xi~_j = (xi_i - h_i) - (xi_j - h_j) - (xi_vl(i) - xi_vl(j)),

where the last term, the relative motion of the two leaders, is part of the plan; so no leader
state is needed for the consensus term. A neighbour or leader missing from what was received
(for example dropped as stale by the link layer) contributes nothing.

Delay compensation (beyond the paper; ``compensation = "predict"``): every received state is
``age`` seconds old when it is used (the sender's sampling time travels in the message), so the
law may extrapolate it at constant velocity to the time of use,

    p_j(t) ~ p_j(t - age) + v_j(t - age) age,      v_j(t) ~ v_j(t - age),

which is exact for a UAV or leader in steady flight (constant velocity) and removes the steady
lag a delay causes (``controller/delay.py``); the own state is measured, never extrapolated.
With ``"none"`` (the paper's law) received states are used as they are.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from uavform.controller.graph import CommGraph
from uavform.errors import KeyedError

__all__ = ["COMPENSATIONS", "FormationLaw", "FormationPlan", "LeaderPlan", "PlanError", "predicted"]

State = tuple[np.ndarray, np.ndarray]  # (position m, velocity m/s), the n formation axes

#: How a law uses a received state of a given age: "none" as received (the paper's law, the
#: default), "predict" extrapolated at constant velocity to the time of use (module docstring).
COMPENSATIONS = ("none", "predict")


def predicted(state: State, age: float) -> State:
    """``state`` (m, m/s) sampled ``age`` s ago, extrapolated at constant velocity to now."""
    p, v = np.asarray(state[0], dtype=float), np.asarray(state[1], dtype=float)
    return p + v * age, v


@dataclass(frozen=True)
class LeaderPlan:
    """A virtual leader moving at constant velocity: ``p(t) = position + velocity t`` (m, m/s)."""

    position: tuple[float, ...]
    velocity: tuple[float, ...]

    def __post_init__(self) -> None:
        # As arrays once (read-only: state() hands out the velocity itself), not per call.
        for name, value in (("_p0", self.position), ("_v", self.velocity)):
            array = np.array(value, dtype=float)
            array.flags.writeable = False
            object.__setattr__(self, name, array)

    def state(self, t: float) -> State:
        """``(p_vl(t), v_vl)`` at simulation time ``t`` (s); the velocity array is read-only."""
        return self._p0 + self._v * t, self._v


class PlanError(KeyedError):
    """A formation plan whose parts do not fit together (keyed: ``dimension``, ``groups[i]``,
    ``offsets[i]``, ``leaders[k].position``, ...)."""

    INPUTS = ("dimension", "offsets", "groups", "leaders")

    def __init__(self, key: str, problem: str) -> None:
        super().__init__("FormationPlan", key, problem)


@dataclass(frozen=True)
class FormationPlan:
    """What every UAV knows before flight: offsets ``h_i`` (m), groups, and the leaders' plan.

    ``offsets[i-1]`` and ``groups[i-1]`` (1-based leader number) belong to UAV i; ``dimension``
    n is the number of formation axes (2: ENU x, y; 3: x, y, z), the length of every offset
    and of every leader's position and velocity. Only the relative motion of the leaders
    (:meth:`leader_relative`) is used by the law.

    Raises :class:`PlanError` for another dimension, a vector of another length, a group per
    offset missing, or a group naming no leader.
    """

    offsets: tuple[tuple[float, ...], ...]
    groups: tuple[int, ...]
    leaders: tuple[LeaderPlan, ...]
    dimension: int

    def __post_init__(self) -> None:
        n = self.dimension
        if n not in (2, 3):
            raise PlanError("dimension", f"must be 2 or 3, got {n!r}")
        vectors = [*((f"leaders[{k}].{part}", getattr(leader, part)) for k, leader in enumerate(self.leaders)
                     for part in ("position", "velocity")),
                   *((f"offsets[{i}]", offset) for i, offset in enumerate(self.offsets))]
        if len(self.groups) != len(self.offsets):
            raise PlanError("groups", f"expected {len(self.offsets)} entries (one per offset), "
                                      f"got {len(self.groups)}")
        count = len(self.leaders)
        for i, group in enumerate(self.groups):
            if not 1 <= group <= count:
                raise PlanError(f"groups[{i}]", f"leader {group} does not exist (there are {count} "
                                                f"leaders, numbered 1..{count})")
        for key, vector in vectors:
            if len(vector) != n:
                raise PlanError(key, f"expected {n} numbers ({{dimension}} = {n}), got {len(vector)}")

    def offset(self, uav: int) -> np.ndarray:
        """``h_p,i`` of UAV ``uav`` (m)."""
        return np.asarray(self.offsets[uav - 1], dtype=float)

    def leader_relative(self, i: int, j: int, t: float) -> State:
        """``xi_vl(i) - xi_vl(j)`` at time ``t``: relative position (m) and velocity (m/s)."""
        pi, vi = self.leaders[self.groups[i - 1] - 1].state(t)
        pj, vj = self.leaders[self.groups[j - 1] - 1].state(t)
        return pi - pj, vi - vj


class FormationLaw:
    """Eq. 4 for UAV ``uav`` with gains ``Kr``, ``Kc`` (n x 2n) on ``graph`` with ``plan``."""

    def __init__(self, uav: int, graph: CommGraph, Kr: np.ndarray, Kc: np.ndarray, plan: FormationPlan,
                 compensation: str = COMPENSATIONS[0]) -> None:
        if compensation not in COMPENSATIONS:
            raise ValueError(f"compensation must be one of {', '.join(COMPENSATIONS)}, got {compensation!r}")
        self.compensation = compensation
        self.uav = uav
        self.Kr = np.asarray(Kr, dtype=float)
        self.Kc = np.asarray(Kc, dtype=float)
        n = self.Kr.shape[0]
        if self.Kr.shape != (n, 2 * n) or self.Kc.shape != (n, 2 * n):
            raise ValueError(f"Kr and Kc must both be n x 2n, got {self.Kr.shape} and {self.Kc.shape}")
        self.n = n
        self.theta = bool(graph.theta[uav - 1])
        self.weights: dict[int, float] = {e.sender: e.weight for e in graph.edges if e.receiver == uav}
        self.plan = plan
        # The plan is fixed before flight: offsets h_j, and for each in-neighbour the two
        # leaders whose relative motion its term removes (None: same group), looked up once.
        self._h_i = plan.offset(uav)
        self._terms = tuple((j, w, plan.offset(j),
                             None if plan.groups[j - 1] == plan.groups[uav - 1]
                             else (plan.leaders[plan.groups[uav - 1] - 1], plan.leaders[plan.groups[j - 1] - 1]))
                            for j, w in self.weights.items())

    def command(self, t: float, own: State, neighbours: Mapping[int, State], leader: State | None, *,
                ages: Mapping[int, float] | None = None, leader_age: float = 0.0) -> np.ndarray:
        """``u_i`` (m/s^2, n entries) from the own state, received neighbour states and the
        received leader state (``None`` when not received; ignored unless theta_i = 1).

        ``ages`` (s, per neighbour) and ``leader_age`` (s): how old the received states are;
        used only with ``compensation = "predict"`` (a missing age counts as 0)."""
        if self.compensation == "predict":
            neighbours = {j: predicted(x, (ages or {}).get(j, 0.0)) for j, x in neighbours.items()}
            leader = None if leader is None else predicted(leader, leader_age)
        n = self.n
        concatenate = np.concatenate
        e_i = concatenate((np.asarray(own[0], float)[:n] - self._h_i, np.asarray(own[1], float)[:n]))  # xi_i - h_i
        u = np.zeros(n)
        if self.theta and leader is not None:
            xi_vl = concatenate((np.asarray(leader[0], float)[:n], np.asarray(leader[1], float)[:n]))
            u += self.Kr @ (e_i - xi_vl)  # theta_i Kr xi~_i
        for j, w, h_j, leaders in self._terms:
            received = neighbours.get(j)
            if received is None:
                continue
            pj, vj = received
            rel = concatenate((np.asarray(pj, float)[:n] - h_j, np.asarray(vj, float)[:n]))
            if leaders is not None:  # xi~_i - xi~_j also removes the leaders' relative motion
                (pi_vl, vi_vl), (pj_vl, vj_vl) = leaders[0].state(t), leaders[1].state(t)
                rel = rel + concatenate((pi_vl - pj_vl, vi_vl - vj_vl))  # plan.leader_relative(i, j, t)
            u += w * (self.Kc @ (e_i - rel))  # w_ij Kc (xi~_i - xi~_j)
        return u
