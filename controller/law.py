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

Integral action (beyond the paper; gains n x 3n ``[K_q, K_p, K_v]`` from Theorem 1 on the
integral model, :func:`uavform.controller.model.integral_error_model`):

    u_i = theta_i Kr [q_i; p~_i; v~_i] + sum_j w_ij Kc [q_ij; p~_i - p~_j; v~_i - v~_j],

where every integral is one UAV i forms itself from what it uses anyway: ``q_i`` integrates its
position error against its received leader (theta_i = 1), ``q_ij`` the relative error
``p_i - h_i - (p_j - h_j)`` (minus the leaders' planned relative motion between groups) of the
state received from j, after the age handling above; no integral of an absolute error is
needed by a follower. As the gains are constant, the law integrates the gain-weighted sum

    s_i = theta_i Kr_q p~_i + sum_j w_ij Kc_q (p~_i - p~_j),     I_i = integral of s_i  (m/s^2),

one integrator of n entries per UAV, ``I_i = theta_i Kr_q q_i + sum_j w_ij Kc_q q_ij``
exactly: the state count of the model, where an integrator per term would add ``n`` modes per
extra term that the command never sees (pure integrators, which drift for ever under a
constant delay; docs/synthesis.md). A term missing from what was received adds nothing to
``s_i`` while it is missing (its past share of ``I_i`` is kept). ``I_i`` advances by
``(t_k - t_{k-1}) s_i(t_k)`` at each call (rectangle rule with the current sample; 0 at the
first call, after :meth:`FormationLaws.reset`).

Anti-windup (``command_limit`` L, m/s^2, one for every axis or one per axis; None: none, the
integrators always run): the law saturates each axis of its command to ``|u_i,a| <= L_a`` and
integrates conditionally, axis by axis: UAV i's integrator on axis a holds while its command on
that axis without this step's increment is at the limit (``|u_i,a| >= L_a``) and the increment
points outwards (``s_i,a u_i,a > 0``); it runs again as soon as the command is inside the limit
or the error turns the increment back (so it passes the limit by at most one step's increment,
which the saturation clips). Per axis, because the tilt-rotor makes each horizontal axis's
acceleration with its own pair of tilting rotors (docs/plant.md: about 3.4 m/s^2 per axis at
hover) and the gains act on each axis alone.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from uavform.controller.graph import CommGraph
from uavform.errors import KeyedError

__all__ = ["COMPENSATIONS", "FormationLaw", "FormationLaws", "FormationPlan", "LeaderPlan", "PlanError",
           "RelativeMotion", "check_command_limit"]

State = tuple[np.ndarray, np.ndarray]  # (position m, velocity m/s), the n formation axes

#: How a law uses a received state of a given age: "none" as received (the paper's law, the
#: default), "predict" extrapolated at constant velocity to the time of use (module docstring).
COMPENSATIONS = ("none", "predict")


@dataclass(frozen=True)
class LeaderPlan:
    """A virtual leader moving at constant velocity: ``p(t) = position + velocity t`` (m, m/s)."""

    position: tuple[float, ...]
    velocity: tuple[float, ...]

    def state(self, t: float) -> State:
        """``(p_vl(t), v_vl)`` at simulation time ``t`` (s)."""
        v = np.asarray(self.velocity, dtype=float)
        return np.asarray(self.position, dtype=float) + v * t, v

    def positions(self, times: np.ndarray) -> np.ndarray:
        """``p_vl(t)`` (m) at each of ``times`` (s), one row each: the rows of :meth:`state`."""
        v = np.asarray(self.velocity, dtype=float)
        return np.asarray(self.position, dtype=float) + v * np.asarray(times, dtype=float)[:, None]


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
        # Looked up once (the plan is fixed): each UAV's leader (0-based), the leaders' p0 and v.
        object.__setattr__(self, "_leader_of", np.array(self.groups, dtype=int) - 1)
        object.__setattr__(self, "_leader_p0", np.array([lp.position for lp in self.leaders], float).reshape(-1, n))
        object.__setattr__(self, "_leader_v", np.array([lp.velocity for lp in self.leaders], float).reshape(-1, n))

    def offset(self, uav: int) -> np.ndarray:
        """``h_p,i`` of UAV ``uav`` (m)."""
        return np.asarray(self.offsets[uav - 1], dtype=float)

    def leader_relative(self, i: int | np.ndarray, j: int | np.ndarray, t: float) -> State:
        """``xi_vl(i) - xi_vl(j)`` at time ``t`` (s): relative position (m) and velocity (m/s),
        ENU, of UAV ``i``'s leader to UAV ``j``'s; ``i`` and ``j`` may be arrays of UAV numbers
        (then one row per pair)."""
        return self.relative_motion(i, j)(t)

    def relative_motion(self, i: int | np.ndarray, j: int | np.ndarray) -> RelativeMotion:
        """:meth:`leader_relative` of the UAV pairs ``(i, j)`` as a function of time, the
        leaders looked up once (for a law evaluated at every step)."""
        gi, gj = self._leader_of[np.asarray(i) - 1], self._leader_of[np.asarray(j) - 1]
        p0, v = self._leader_p0, self._leader_v
        return RelativeMotion(p0[gi], v[gi], p0[gj], v[gj])


@dataclass(frozen=True, eq=False)
class RelativeMotion:
    """``xi_vl(i) - xi_vl(j)`` of two constant-velocity leaders (or rows of pairs): ``p0_i``,
    ``v_i``, ``p0_j``, ``v_j`` (m, m/s, ENU) at t = 0."""

    p0_i: np.ndarray
    v_i: np.ndarray
    p0_j: np.ndarray
    v_j: np.ndarray

    def __call__(self, t: float) -> State:
        """Relative position (m) and velocity (m/s) at time ``t`` (s)."""
        return (self.p0_i + self.v_i * t) - (self.p0_j + self.v_j * t), self.v_i - self.v_j


def check_command_limit(command_limit: float | Sequence[float] | None, n: int) -> np.ndarray | None:
    """``command_limit`` (m/s^2) as one limit per axis (n,), or None; ValueError unless it is
    None, a finite number > 0 or n of them."""
    if command_limit is None:
        return None
    values = list(command_limit) if isinstance(command_limit, (list, tuple, np.ndarray)) else [command_limit] * n
    if len(values) != n or not all(
            not isinstance(v, bool) and isinstance(v, (int, float, np.floating, np.integer)) and np.isfinite(v) and v > 0
            for v in values):
        raise ValueError(f"command_limit must be None, a finite number > 0 (m/s^2) or {n} of them (one per axis), "
                         f"got {command_limit!r}")
    return np.array(values, dtype=float)


class FormationLaws:
    """Eq. 4 for the UAVs ``uavs`` (default: every UAV of ``graph``) at once, with gains ``Kr``,
    ``Kc`` (n x 2n; n x 3n with integral action, module docstring) on ``graph`` with ``plan``:
    one evaluation per step for the whole formation. ``command_limit`` (m/s^2, one or one per
    axis; integral gains only): the saturation of the command and the anti-windup (module
    docstring).

    What the UAVs receive is laid out in *terms*, one row each: first a *slot* per edge
    ``i <- j`` of a UAV i of ``uavs`` (:attr:`slots`, by receiver in ``uavs`` order, then in
    the graph's edge order), then a *leader row* per UAV with theta_i = 1 (:attr:`informed`,
    in ``uavs`` order): its virtual leader's state.

    Order of operations, the same for every UAV whatever the size of the formation: the
    leader's term, then the in-neighbours' in edge order, each gain-vector product a stacked
    ``numpy.matmul`` (bit for bit the product of one gain and one vector, which the tests
    check), so that a UAV's command does not depend on how many UAVs are evaluated with it.
    """

    def __init__(self, graph: CommGraph, Kr: np.ndarray, Kc: np.ndarray, plan: FormationPlan,
                 compensation: str = COMPENSATIONS[0], uavs: Sequence[int] | None = None, *,
                 command_limit: float | None = None) -> None:
        if compensation not in COMPENSATIONS:
            raise ValueError(f"compensation must be one of {', '.join(COMPENSATIONS)}, got {compensation!r}")
        Kr, Kc = np.asarray(Kr, dtype=float), np.asarray(Kc, dtype=float)
        n = Kr.shape[0] if Kr.ndim == 2 else 0
        integral = n > 0 and Kr.shape == (n, 3 * n) and Kc.shape == (n, 3 * n)
        if not integral and (n == 0 or Kr.shape != (n, 2 * n) or Kc.shape != (n, 2 * n)):
            raise ValueError(f"Kr and Kc must both be n x 2n (or both n x 3n: integral action), "
                             f"got {Kr.shape} and {Kc.shape}")
        limit = check_command_limit(command_limit, max(n, 1))
        if limit is not None and not integral:
            raise ValueError("command_limit is the anti-windup of integral action: it needs n x 3n gains")
        self.n, self.Kr, self.Kc, self.plan, self.compensation = n, Kr, Kc, plan, compensation
        self.integral: bool = integral
        """Whether the gains have integral action (n x 3n, module docstring)."""
        self.command_limit: np.ndarray | None = limit
        """The saturation of each axis of the command (n,), m/s^2; None: none (module docstring)."""
        self.uavs: tuple[int, ...] = tuple(range(1, graph.N + 1)) if uavs is None else tuple(uavs)
        row_of = {i: r for r, i in enumerate(self.uavs)}
        edges = sorted((e for e in graph.edges if e.receiver in row_of), key=lambda e: row_of[e.receiver])
        self.slots: tuple[tuple[int, int], ...] = tuple((e.receiver, e.sender) for e in edges)
        """(receiver i, sender j) of each slot."""
        self.informed: tuple[int, ...] = tuple(i for i in self.uavs if graph.theta[i - 1])
        """The UAVs with theta_i = 1, one leader row each after the slots."""
        self.weights = np.array([e.weight for e in edges], dtype=float).reshape(-1, 1)
        """w_ij of each slot, (slots, 1)."""
        slots, terms = len(self.slots), len(self.slots) + len(self.informed)
        # Per term: the receiver's row, the weight (w_ij; 1 for a leader row: exact) and what is
        # taken off the received state ([h_j, 0] for a slot; 0 for a leader row: exact).
        self._row = np.array([row_of[i] for i, _ in self.slots] + [row_of[i] for i in self.informed], dtype=int)
        self._w = np.concatenate([self.weights, np.ones((len(self.informed), 1))])
        self._h = np.array([[*plan.offset(i), *np.zeros(n)] for i in self.uavs]).reshape(-1, 2 * n)  # [h_i, 0]
        self._h_sent = np.zeros((terms, 2 * n))
        self._h_sent[:slots] = np.array([[*plan.offset(j), *np.zeros(n)] for _, j in self.slots]).reshape(-1, 2 * n)
        # Each UAV's terms in the order they are added (its leader row, then its slots in
        # edge order), padded with the index of a zero row (adding +0.0 changes no partial sum:
        # the sum starts at 0.0 + the first term, which is never -0.0).
        order = [[*(slots + k for k, j in enumerate(self.informed) if j == i),
                  *(k for k, (r, _) in enumerate(self.slots) if r == i)] for i in self.uavs]
        width = max((len(o) for o in order), default=0)
        self._order = np.array([o + [terms] * (width - len(o)) for o in order], dtype=int).reshape(len(order), width)
        self._terms = np.zeros((terms + 1, n))  # the weighted products, then the zero row
        # Slots between groups also remove the leaders' relative motion (module docstring).
        group = plan.groups
        self._across = np.array([k for k, (i, j) in enumerate(self.slots) if group[i - 1] != group[j - 1]], dtype=int)
        self._across_motion = plan.relative_motion(np.array([self.slots[k][0] for k in self._across], dtype=int),
                                                   np.array([self.slots[k][1] for k in self._across], dtype=int))
        if integral:  # [K_q, K_p, K_v]: K_q on the position errors (the integrands), [K_p, K_v] on [p~; v~]
            self._Kr_q, self._Kr_pv = Kr[:, :n], Kr[:, n:]
            self._Kc_q, self._Kc_pv = Kc[:, :n], Kc[:, n:]
            self._integrand = np.zeros((terms + 1, n))
            self.reset()

    def reset(self) -> None:
        """Integral action: every integrator to 0 and the next call counted as the first (no
        effect without integral gains)."""
        if self.integral:
            self._I = np.zeros((len(self.uavs), self.n))
            self._frozen = np.zeros((len(self.uavs), self.n), dtype=bool)
            self._t: float | None = None

    @property
    def integrators(self) -> np.ndarray:
        """Integral action: ``I_i`` of every UAV of :attr:`uavs` (UAVs, n; m/s^2), the integral part
        of its command (module docstring). A copy."""
        if not self.integral:
            raise AttributeError("the law has no integral action (n x 2n gains)")
        return self._I.copy()

    @property
    def frozen(self) -> np.ndarray:
        """Integral action: which UAVs' integrators held at the last call, per axis (UAVs, n;
        anti-windup). A copy."""
        if not self.integral:
            raise AttributeError("the law has no integral action (n x 2n gains)")
        return self._frozen.copy()

    def commands(self, t: float, own: np.ndarray, received: np.ndarray, present: np.ndarray,
                 ages: np.ndarray | None = None) -> np.ndarray:
        """``u_i`` (m/s^2, n axes) of every UAV of :attr:`uavs` at time ``t`` (s): rows (UAVs, n).

        ``own`` (UAVs, 2n): each UAV's ``[p, v]`` (m, m/s, the n formation axes, ENU);
        ``received`` (terms, 2n): per term (the slots, then the leader rows of
        :attr:`informed`) the state received there (a neighbour's, or the UAV's leader's), used
        where ``present`` (terms,) is True (a missing one contributes nothing). ``ages``
        (terms,) (s): how old the received states are; used only with ``compensation =
        "predict"`` (None: 0).

        With integral action the law has a state: each call advances the integrators by the time
        since the previous call (``t`` must not decrease; ValueError) and ``own`` and ``received``
        are ``[p, v]`` all the same (the law forms its integrals itself).
        """
        if self.compensation == "predict":  # p(t) ~ p(t - age) + v(t - age) age
            received = _extrapolated(received, ages, present, self.n)
        e = own - self._h  # xi_i - h_i
        rel = received - self._h_sent  # xi_j - h_j (a leader row: xi_vl(i)), then + xi_vl(i) - xi_vl(j) between groups
        if self._across.size:
            rel[self._across] = rel[self._across] + np.hstack(self._across_motion(t))
        d = e[self._row] - rel
        if self.integral:
            return self._integral_commands(t, d, present)
        # Kr xi~_i (leader rows) and w_ij Kc (xi~_i - xi~_j) (slots), then each UAV's sum in order.
        terms = self._terms
        slots = len(self.slots)
        terms[:slots], terms[slots:-1] = _products(self.Kc, d[:slots]), _products(self.Kr, d[slots:])
        np.multiply(self._w, terms[:-1], out=terms[:-1])
        np.copyto(terms[:-1], 0.0, where=~present[:, None])
        added = terms[self._order]  # (UAVs, terms per UAV, n)
        u = added[:, 0] + 0.0 if added.shape[1] else np.zeros((len(self.uavs), self.n))
        for k in range(1, added.shape[1]):
            u += added[:, k]
        return u

    def _integral_commands(self, t: float, d: np.ndarray, present: np.ndarray) -> np.ndarray:
        """The law with integral action (module docstring) from the terms' errors ``d``."""
        t = float(t)
        if self._t is not None and not t >= self._t:
            raise ValueError(f"time must not decrease between calls of a law with integral action: "
                             f"{t!r} after {self._t!r} s")
        dt = 0.0 if self._t is None else t - self._t
        slots = len(self.slots)
        terms, integrand = self._terms, self._integrand
        terms[:slots], terms[slots:-1] = _products(self._Kc_pv, d[:slots]), _products(self._Kr_pv, d[slots:])
        integrand[:slots] = _products(self._Kc_q, d[:slots, :self.n])
        integrand[slots:-1] = _products(self._Kr_q, d[slots:, :self.n])
        proportional, s = (self._sum_per_uav(x, present) for x in (terms, integrand))
        candidate = self._I + dt * s
        if self.command_limit is None:
            self._I = candidate
            self._frozen[:] = False
            u = proportional + self._I
        else:
            limit = self.command_limit
            before = proportional + self._I  # the command without this step's increment
            self._frozen = (np.abs(before) >= limit) & (s * before > 0)
            self._I = np.where(self._frozen, self._I, candidate)
            u = np.clip(proportional + self._I, -limit, limit)
        self._t = t
        return u

    def _sum_per_uav(self, products: np.ndarray, present: np.ndarray) -> np.ndarray:
        """Each UAV's sum, in its order, of the terms' ``products`` (terms + 1, n: the last row
        zero) weighted by w_ij (a missing term adds nothing); ``products`` is overwritten."""
        np.multiply(self._w, products[:-1], out=products[:-1])
        np.copyto(products[:-1], 0.0, where=~present[:, None])
        added = products[self._order]
        u = added[:, 0] + 0.0 if added.shape[1] else np.zeros((len(self.uavs), self.n))
        for k in range(1, added.shape[1]):
            u += added[:, k]
        return u


def _products(K: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``K d`` for every row ``d`` of ``d`` (rows, 2n) -> (rows, n): a stacked matmul over ``K``
    itself (broadcast, so in its own memory layout: synthesized gains are Fortran-ordered,
    and a copy in another layout takes another BLAS path, with other bits), which gives each
    row the bits of ``K @ d_row``."""
    return np.matmul(K[None], d[:, :, None])[:, :, 0]


def _extrapolated(states: np.ndarray, ages: np.ndarray | None, present: np.ndarray, n: int) -> np.ndarray:
    """Rows ``[p, v]`` sampled ``ages`` s ago, extrapolated at constant velocity to now (only
    the ``present`` rows: the others may hold nothing, of infinite age)."""
    if ages is None:
        return states
    rows = np.flatnonzero(present)
    out = states.copy()
    out[rows, :n] = states[rows, :n] + states[rows, n:] * np.asarray(ages, dtype=float)[rows].reshape(-1, 1)
    return out


class FormationLaw:
    """Eq. 4 for UAV ``uav`` with gains ``Kr``, ``Kc`` (n x 2n; n x 3n with integral action) on
    ``graph`` with ``plan``: the per-UAV view of :class:`FormationLaws` (the same arithmetic, the
    same integrator and ``command_limit``), for one controller."""

    def __init__(self, uav: int, graph: CommGraph, Kr: np.ndarray, Kc: np.ndarray, plan: FormationPlan,
                 compensation: str = COMPENSATIONS[0], *, command_limit: float | None = None) -> None:
        self._laws = FormationLaws(graph, Kr, Kc, plan, compensation, uavs=(uav,), command_limit=command_limit)
        self.uav = uav
        self.n = self._laws.n
        self.Kr, self.Kc, self.plan, self.compensation = self._laws.Kr, self._laws.Kc, plan, compensation
        self.theta = bool(graph.theta[uav - 1])
        self.weights: dict[int, float] = {j: float(w) for (_, j), w in zip(self._laws.slots, self._laws.weights[:, 0])}
        self.integral = self._laws.integral

    def reset(self) -> None:
        """Integral action: the integrator to 0 (:meth:`FormationLaws.reset`)."""
        self._laws.reset()

    @property
    def integrator(self) -> np.ndarray:
        """Integral action: ``I_i`` (n, m/s^2), the integral part of the command."""
        return self._laws.integrators[0]

    def command(self, t: float, own: State, neighbours: Mapping[int, State], leader: State | None, *,
                ages: Mapping[int, float] | None = None, leader_age: float = 0.0) -> np.ndarray:
        """``u_i`` (m/s^2, n entries) from the own state, received neighbour states and the
        received leader state (``None`` when not received; ignored unless theta_i = 1).

        ``ages`` (s, per neighbour) and ``leader_age`` (s): how old the received states are;
        used only with ``compensation = "predict"`` (a missing age counts as 0)."""
        n = self.n

        def row(state: State) -> np.ndarray:
            return np.concatenate([np.asarray(state[0], float)[:n], np.asarray(state[1], float)[:n]])

        senders = list(self.weights)
        received = np.zeros((len(senders) + self.theta, 2 * n))  # the slots, then the leader row if theta_i = 1
        present = np.zeros(len(received), dtype=bool)
        term_ages = np.zeros(len(received))
        for k, j in enumerate(senders):
            if j in neighbours:
                received[k], present[k] = row(neighbours[j]), True
            term_ages[k] = (ages or {}).get(j, 0.0)
        if self.theta and leader is not None:
            received[-1], present[-1], term_ages[-1] = row(leader), True, leader_age
        return self._laws.commands(t, row(own)[None, :], received, present, ages=term_ages)[0]
