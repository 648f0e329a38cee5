"""The tilt-rotor UAV with its inner loops, written once as CasADi expressions.

This module is the single source of truth of the plant: the FMU's C code is generated from
the functions built here (:func:`tiltrotor_functions`), and the Python-side reference
simulation calls the same functions. ``docs/plant.md`` is the model card.

Frames
    World: ENU (x east, y north, z up), gravity along -z. Body: FLU (x forward, y left,
    z up), origin at the centre of mass. Attitude: ZYX Euler angles (roll phi, pitch theta,
    yaw psi), ``R = Rz(psi) Ry(theta) Rx(phi)`` maps body to world. The attitude loop holds
    roll and pitch near zero (the tilting rotors make the horizontal force), so Euler angles
    stay far from their singularity at |theta| = 90 deg and keep the sliding surfaces in
    the angles the GSTSMC is written in.

Rotors ("+" configuration, arms of length l)
    Rotor 1 at (+l, 0, 0), 2 at (0, +l, 0), 3 at (-l, 0, 0), 4 at (0, -l, 0) in the body
    frame. Rotors 1 and 3 (x arms) tilt about the body x axis by alpha_i, their axis
    ``n_i = Rx(alpha_i) e_z = (0, -sin a, cos a)`` (lateral force along y); rotors 2 and 4
    (y arms) tilt about the body y axis, ``n_i = Ry(alpha_i) e_z = (sin a, 0, cos a)``
    (force along x). Thrust ``f_i n_i``; drag torque ``sigma_i k_tau f_i n_i`` with spin
    signs ``sigma = (+1, -1, +1, -1)``; tilt torque tau_i drives the tilt inertia and reacts
    on the body with ``-tau_i`` about the tilt axis.

State vector x (36 entries, see :data:`STATE_NAMES`), input u = (ax_cmd, ay_cmd, az_cmd,
z_ref, yaw_ref, wind_x, wind_y, wind_z, dist_ax, dist_ay, dist_az), actuators act = (f1..f4,
tau1..tau4). The wind (m/s, ENU) and the external disturbance (m/s^2, ENU: a force m dist on the
airframe) act on the physics only: the inner loops see them through their feedback alone. One call of the step function is one inner
step: the digital inner loops sample x and u, compute saturated actuator commands and update
their own states (explicit Euler), then the physics is integrated with RK4 over ``dt`` with
the commands held (zero-order hold).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from uavform.plant.fmu_spec import in_range, range_text

__all__ = [
    "ACTUATOR_NAMES",
    "FLIGHT_RANGES",
    "INNER_STEP",
    "INPUTS",
    "INPUT_NAMES",
    "MODELLED",
    "OUTPUTS",
    "PARAMETERS",
    "STATE_NAMES",
    "Parameter",
    "Signal",
    "acceleration_limits",
    "flight_parameter",
    "parameter_vector",
    "tiltrotor_functions",
]

STATE_NAMES: tuple[str, ...] = (
    "x", "y", "z",                      # position, m, ENU world
    "vx", "vy", "vz",                   # velocity, m/s, ENU world
    "roll", "pitch", "yaw",             # ZYX Euler angles, rad
    "p", "q", "r",                      # body rates, rad/s, FLU body
    "alpha1", "alpha2", "alpha3", "alpha4",          # rotor tilt angles, rad
    "alpha_dot1", "alpha_dot2", "alpha_dot3", "alpha_dot4",  # tilt rates, rad/s
    "z_integral",                       # altitude PID integral of (z_ref - z), m.s
    "w_roll", "w_pitch", "w_yaw",       # GSTSMC integral terms of the attitude loops, rad/s^2
    "w_tilt1", "w_tilt2", "w_tilt3", "w_tilt4",      # GSTSMC integral terms of the tilt loops, rad/s^2
    "alpha_f1", "alpha_f2", "alpha_f3", "alpha_f4",  # filtered tilt references, rad
    "alpha_f_dot1", "alpha_f_dot2", "alpha_f_dot3", "alpha_f_dot4",  # their rates, rad/s
)
ACTUATOR_NAMES: tuple[str, ...] = ("f1", "f2", "f3", "f4", "tau1", "tau2", "tau3", "tau4")

SIGMA = (1.0, -1.0, 1.0, -1.0)  # rotor spin directions (drag-torque signs)

#: Inner step of the plant, s (1 kHz): the length ``dt`` of one call of the step function
#: that the FMU and the reference simulation take (a communication step is cut into these).
INNER_STEP = 1e-3


@dataclass(frozen=True)
class Signal:
    """An input or output of the plant: SI unit, meaning, and (outputs) where it is read from."""

    name: str
    unit: str
    description: str
    source: str = ""  # outputs: "state" (x[index]) or "actuator" (act[index])
    index: int = 0
    start: float = 0.0  # inputs: start value


INPUTS: tuple[Signal, ...] = (
    Signal("ax_cmd", "m/s2", "commanded horizontal acceleration along x (ENU east)"),
    Signal("ay_cmd", "m/s2", "commanded horizontal acceleration along y (ENU north)"),
    Signal("az_cmd", "m/s2", "commanded vertical acceleration along z (ENU up); added to the "
           "altitude PID's demand, or alone when alt_hold = 0"),
    Signal("z_ref", "m", "altitude reference (ENU up)", start=1.0),
    Signal("yaw_ref", "rad", "yaw reference (ZYX, 0 = body x along east)"),
    Signal("wind_x", "m/s", "wind velocity along x (ENU east): translational drag acts on the air-relative "
           "velocity"),
    Signal("wind_y", "m/s", "wind velocity along y (ENU north)"),
    Signal("wind_z", "m/s", "wind velocity along z (ENU up)"),
    Signal("dist_ax", "m/s2", "external disturbance along x (ENU east): a force mass * dist_ax on the airframe, "
           "seen by the inner loops only through their feedback"),
    Signal("dist_ay", "m/s2", "external disturbance along y (ENU north)"),
    Signal("dist_az", "m/s2", "external disturbance along z (ENU up)"),
)
INPUT_NAMES: tuple[str, ...] = tuple(i.name for i in INPUTS)
_STATE_OUTPUTS = (
    ("x", "m", "position, ENU east"), ("y", "m", "position, ENU north"), ("z", "m", "altitude, ENU up"),
    ("vx", "m/s", "velocity, ENU east"), ("vy", "m/s", "velocity, ENU north"),
    ("vz", "m/s", "velocity, ENU up"),
    ("roll", "rad", "roll angle (ZYX Euler)"), ("pitch", "rad", "pitch angle (ZYX Euler)"),
    ("yaw", "rad", "yaw angle (ZYX Euler), 0 = body x along east"),
    ("p", "rad/s", "body rate about body x (FLU)"), ("q", "rad/s", "body rate about body y (FLU)"),
    ("r", "rad/s", "body rate about body z (FLU)"),
)
OUTPUTS: tuple[Signal, ...] = (
    *(Signal(name, unit, text, "state", k) for k, (name, unit, text) in enumerate(_STATE_OUTPUTS)),
    *(Signal(f"f{i + 1}", "N", f"thrust of propeller {i + 1} (saturated command)", "actuator", i)
      for i in range(4)),
    *(Signal(f"tau{i + 1}", "N.m", f"tilt torque of rotor {i + 1} (saturated command)", "actuator", 4 + i)
      for i in range(4)),
    *(Signal(f"alpha{i + 1}", "rad", f"tilt angle of rotor {i + 1}", "state", 12 + i) for i in range(4)),
)


@dataclass(frozen=True)
class Parameter:
    """A model parameter: SI unit, default, allowed range, and whether its value is assumed."""

    name: str
    default: float
    unit: str
    description: str
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    assumed: bool = True

    def range_text(self) -> str:
        """The allowed range in words, e.g. ``"> 0"`` (the FMU enforces the same range)."""
        return range_text(self.min, self.max, self.min_exclusive)

    def in_range(self, value: float) -> bool:
        """True if ``value`` is finite and in the allowed range."""
        return in_range(value, self.min, self.max, self.min_exclusive)


_P = Parameter
PARAMETERS: tuple[Parameter, ...] = (
    # initial conditions
    _P("x0", 0.0, "m", "initial position x (ENU east)", assumed=False),
    _P("y0", 0.0, "m", "initial position y (ENU north)", assumed=False),
    _P("z0", 1.0, "m", "initial altitude z (ENU up)", assumed=False),
    _P("yaw0", 0.0, "rad", "initial yaw (ZYX), 0 = body x along east", -np.pi, np.pi, assumed=False),
    # rigid body
    _P("mass", 2.5, "kg", "total mass", 0.0, None, True),
    _P("arm_length", 0.25, "m", "distance from the centre of mass to each rotor hub", 0.0, None, True),
    _P("Ixx", 0.03, "kg.m2", "body inertia about x", 0.0, None, True),
    _P("Iyy", 0.03, "kg.m2", "body inertia about y", 0.0, None, True),
    _P("Izz", 0.05, "kg.m2", "body inertia about z", 0.0, None, True),
    _P("gravity", 9.81, "m/s2", "gravitational acceleration", 0.0, None, True, assumed=False),
    _P("drag", 0.25, "N.s/m", "linear translational drag coefficient", 0.0),
    _P("rot_drag", 0.01, "N.m.s/rad", "linear rotational drag coefficient", 0.0),
    _P("k_tau", 0.016, "m", "rotor drag torque per unit thrust", 0.0),
    # tilt mechanism (a direct-drive rotor assembly: motor, propeller and mount, see docs/plant.md)
    _P("tilt_inertia", 2e-4, "kg.m2", "inertia of a rotor assembly about its tilt axis", 0.0, None, True),
    _P("tilt_damping", 0.002, "N.m.s/rad", "viscous damping of the tilt joint", 0.0),
    _P("tilt_limit", 0.6981, "rad", "mechanical end stop of the tilt angle (40 deg)", 0.0, 1.5, True),
    _P("stop_stiffness", 20.0, "N.m/rad", "stiffness of the tilt end stop", 0.0),
    _P("stop_damping", 0.05, "N.m.s/rad", "damping of the tilt end stop", 0.0),
    # saturations (paper, Section 4)
    _P("f_min", 0.0, "N", "lower propeller force limit", 0.0, assumed=False),
    _P("f_max", 20.0, "N", "upper propeller force limit", 0.0, None, True, assumed=False),
    _P("tau_max", 5.0, "N.m", "tilt torque limit (symmetric)", 0.0, None, True, assumed=False),
    # altitude PID (with clamping anti-windup)
    _P("alt_hold", 1.0, "1", "weight of the altitude PID in the vertical demand (1: hold z_ref, "
       "az_cmd a feed-forward; 0: az_cmd alone, for 3-D formations)", 0.0, 1.0, assumed=False),
    _P("alt_kp", 6.0, "1/s2", "altitude PID proportional gain", 0.0),
    _P("alt_ki", 1.5, "1/s3", "altitude PID integral gain", 0.0),
    _P("alt_kd", 5.0, "1/s", "altitude PID derivative gain (on -vz)", 0.0),
    _P("alt_i_max", 2.0, "m.s", "clamp of the altitude integral (anti-windup)", 0.0),
    # attitude GSTSMC: s = e_rate + lambda e, u = -k1 phi1(s) + w, dw/dt = -k2 phi2(s)
    _P("att_lambda", 10.0, "1/s", "attitude sliding-surface slope", 0.0, None, True),
    _P("att_k1", 4.0, "", "attitude GSTSMC gain k1", 0.0, None, True),
    _P("att_k2", 6.0, "", "attitude GSTSMC gain k2", 0.0, None, True),
    _P("att_beta", 2.0, "", "attitude GSTSMC linear-term weight beta", 0.0, None, True),
    _P("yaw_lambda", 4.0, "1/s", "yaw sliding-surface slope", 0.0, None, True),
    _P("yaw_k1", 2.0, "", "yaw GSTSMC gain k1", 0.0, None, True),
    _P("yaw_k2", 2.0, "", "yaw GSTSMC gain k2", 0.0, None, True),
    _P("yaw_beta", 1.0, "", "yaw GSTSMC linear-term weight beta", 0.0, None, True),
    # tilt-angle loop: second-order reference filter, then GSTSMC on the filtered reference
    _P("tilt_ref_bandwidth", 100.0, "rad/s", "natural frequency of the tilt-reference filter", 0.0, 400.0, True),
    _P("tilt_ref_damping", 0.7, "1", "damping ratio of the tilt-reference filter", 0.0, 2.0, True),
    _P("tilt_lambda", 50.0, "1/s", "tilt sliding-surface slope", 0.0, None, True),
    _P("tilt_k1", 6.0, "", "tilt GSTSMC gain k1", 0.0, None, True),
    _P("tilt_k2", 20.0, "", "tilt GSTSMC gain k2", 0.0, None, True),
    _P("tilt_beta", 2.0, "", "tilt GSTSMC linear-term weight beta", 0.0, None, True),
    _P("tilt_ref_limit", 0.6109, "rad", "limit of the commanded tilt angle (35 deg)", 0.0, 1.5, True),
)
#: The airframe parameters the inner loops use in their model of the vehicle (drag compensation,
#: allocation, feed-forwards). The inner loops read ``assumed_<name>`` for each, the physics
#: ``<name>``: a plant that differs from its inner loop's model is two values of one name.
MODELLED: tuple[str, ...] = ("mass", "arm_length", "Ixx", "Iyy", "Izz", "drag", "rot_drag", "k_tau", "tilt_inertia",
                             "tilt_damping")
PARAMETERS += tuple(
    Parameter(f"assumed_{p.name}", p.default, p.unit, f"{p.description}, as the inner loops assume it (set it with "
              f"{p.name} unless the airframe is to differ from its model)", p.min, p.max, p.min_exclusive, p.assumed)
    for p in PARAMETERS if p.name in MODELLED)
_INDEX = {p.name: k for k, p in enumerate(PARAMETERS)}

#: The range of each parameter a scenario may set (``[plant]``, ``[plant.assumed]``,
#: ``[plant.uav.N]``): measured to fly, not just to be defined. At both ends of each range, with
#: every other parameter at its default (and the inner loops' model exact), the FMU holds its
#: hover within 0.1 m for 5 s and then follows a 1 m/s^2 ``ax_cmd`` step (the realised
#: acceleration within 0.1 m/s^2 of it over 1-3 s after the step, the altitude and y within 0.1 m):
#: tests/plant/test_plant_ranges.py. The FMU itself accepts the wider model ranges above (where
#: the equations are defined). Measured outside (hover drift / step error, issue 21): ``mass``
#: 0.25 kg: step error 0.81 m/s^2, 25 kg: cannot hover (20 N per propeller); ``arm_length``
#: 0.0025 m: 0.51; ``gravity`` 2.94: 0.39, 98.1: falls; ``drag`` 2.5: 0.81 (the tilt saturates
#: on the drag feed-forward); ``k_tau`` 0: drifts 66 m in hover (no yaw authority), 1.6: 0.51;
#: ``tilt_inertia`` 2e-7: the state becomes non-finite, 0.2: 9.9; ``tilt_damping`` 2: non-finite;
#: ``tilt_limit`` and ``tilt_ref_limit`` 0.2 rad: 1 m/s^2 needs atan(2 a / g) = 0.2 rad of tilt;
#: ``alt_ki`` 1500, ``alt_kd`` 5000, ``att_lambda`` 1e4, ``att_k1`` 400, ``att_k2`` 6000,
#: ``att_beta`` 2000, ``yaw_lambda`` 4000, ``yaw_k1`` 200, ``yaw_k2`` 2000, ``yaw_beta`` 1000,
#: ``tilt_lambda`` 5000, ``tilt_k1`` 6000, ``tilt_k2`` 2e4, ``tilt_beta`` 2000: unstable at the
#: 1 ms inner step; ``tilt_ref_bandwidth`` 1 rad/s: 0.69 (too slow to follow a step); ``tilt_ref_damping``
#: 0.007: 13 (the reference filter's explicit Euler is unstable below zeta = h w_f / 2). The
#: end stop's stiffness and damping are bounded by the 1 ms RK4 step instead (the stop is not
#: touched in hover or a 1 m/s^2 step): 200 N.m/rad and 0.5 N.m.s/rad on the default tilt inertia
#: are a natural frequency of 1000 rad/s and a damping rate of 2500 1/s, inside RK4's stability
#: limit (2.8 / h). ``tilt_ref_bandwidth`` above 200 rad/s hovers and follows the step, but not
#: the saturating commands of a formation's start: the paper's scenario started at the planned
#: positions (UAV 2 commanded 12.7 m/s^2 at t = 0) goes below the ground at 5.09 s at 400 rad/s;
#: replaying UAV 2's first 0.6 s of commands into one FMU tilts its body 16.6 deg at 400, 4.3 at
#: 350, 2.4 at 300, 1.1 at 250 and 0.16 deg at 200 rad/s (0.01 at 150).
FLIGHT_RANGES: Mapping[str, tuple[float, float]] = {
    "mass": (0.5, 7.0), "arm_length": (0.05, 2.0), "Ixx": (1e-4, 10.0), "Iyy": (1e-4, 10.0),
    "Izz": (1e-4, 10.0), "gravity": (4.0, 25.0), "drag": (0.0, 1.0), "rot_drag": (0.0, 1.0),
    "k_tau": (1e-3, 0.1), "tilt_inertia": (1e-5, 5e-3), "tilt_damping": (0.0, 0.1),
    "tilt_limit": (0.35, 1.5), "stop_stiffness": (0.0, 200.0), "stop_damping": (0.0, 0.5),
    "alt_kp": (0.0, 100.0), "alt_ki": (0.0, 50.0), "alt_kd": (0.0, 100.0), "alt_i_max": (0.0, 100.0),
    "att_lambda": (0.1, 300.0), "att_k1": (0.1, 40.0), "att_k2": (0.1, 200.0), "att_beta": (0.1, 50.0),
    "yaw_lambda": (0.1, 100.0), "yaw_k1": (0.1, 20.0), "yaw_k2": (0.1, 100.0), "yaw_beta": (0.1, 50.0),
    "tilt_ref_bandwidth": (10.0, 200.0), "tilt_ref_damping": (0.3, 2.0), "tilt_lambda": (1.0, 300.0),
    "tilt_k1": (0.1, 100.0), "tilt_k2": (0.1, 500.0), "tilt_beta": (0.1, 50.0),
    "tilt_ref_limit": (0.3, 1.5),
}


def flight_parameter(name: str) -> Parameter:
    """The parameter ``name`` with its :data:`FLIGHT_RANGES` range (closed) in place of the
    model's: what a scenario may set. KeyError for a parameter without a flight range."""
    lo, hi = FLIGHT_RANGES[name]
    return replace(PARAMETERS[_INDEX[name]], min=lo, max=hi, min_exclusive=False)


def parameter_vector(**overrides: float) -> np.ndarray:
    """The parameter vector p with defaults, some replaced by name (unknown names: KeyError)."""
    p = np.array([par.default for par in PARAMETERS])
    for name, value in overrides.items():
        if name not in _INDEX:
            raise KeyError(f"unknown plant parameter {name!r}")
        p[_INDEX[name]] = value
    return p


def acceleration_limits(parameters: Mapping[str, float], n: int) -> tuple[float, ...]:
    """The commanded acceleration the airframe can realise per formation axis (m/s^2, ENU x, y[, z])
    near hover: each horizontal axis is made by the pair of rotors that tilt towards it (rotors 2
    and 4 for x, 1 and 3 for y, :func:`_rotor_geometry`), each carrying a quarter of the weight
    and tilting at most ``tilt_ref_limit``: ``(g / 2) tan(tilt_ref_limit)``; the vertical axis
    (n = 3) the thrust left above the weight, ``4 f_max / m - g``. ``parameters``: the FMU's
    (``Scenario.plant_parameters()``)."""
    g, tilt = float(parameters["gravity"]), float(parameters["tilt_ref_limit"])
    horizontal = 0.5 * g * math.tan(tilt)
    vertical = 4.0 * float(parameters["f_max"]) / float(parameters["mass"]) - g
    return (horizontal, horizontal, vertical)[:n]


def _rot_x(a: ca.SX) -> ca.SX:
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, ca.cos(a), -ca.sin(a)), ca.horzcat(0, ca.sin(a), ca.cos(a)))


def _rot_y(a: ca.SX) -> ca.SX:
    return ca.vertcat(ca.horzcat(ca.cos(a), 0, ca.sin(a)), ca.horzcat(0, 1, 0), ca.horzcat(-ca.sin(a), 0, ca.cos(a)))


def _rot_z(a: ca.SX) -> ca.SX:
    return ca.vertcat(ca.horzcat(ca.cos(a), -ca.sin(a), 0), ca.horzcat(ca.sin(a), ca.cos(a), 0), ca.horzcat(0, 0, 1))


def _clamp(v: ca.SX, lo: ca.SX, hi: ca.SX) -> ca.SX:
    return ca.fmin(ca.fmax(v, lo), hi)


def _wrap(angle: ca.SX) -> ca.SX:
    """Angle wrapped to (-pi, pi]."""
    return ca.atan2(ca.sin(angle), ca.cos(angle))


def _gstsmc(s: ca.SX, w: ca.SX, k1: ca.SX, k2: ca.SX, beta: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Generalized super-twisting: ``(u, dw/dt)`` with u = -k1 phi1(s) + w, dw/dt = -k2 phi2(s)."""
    root = ca.sqrt(ca.fabs(s)) * ca.sign(s)
    phi1 = root + beta * s
    phi2 = 0.5 * ca.sign(s) + 1.5 * beta * root + beta**2 * s
    return -k1 * phi1 + w, -k2 * phi2


class _Params:
    """Named access to the symbolic parameter vector; with ``assumed``, the inner loops' view:
    each :data:`MODELLED` name reads its ``assumed_`` value."""

    def __init__(self, p: ca.SX, assumed: bool = False) -> None:
        self._p, self._assumed = p, assumed

    def __getattr__(self, name: str) -> ca.SX:
        if self._assumed and name in MODELLED:
            name = f"assumed_{name}"
        return self._p[_INDEX[name]]


def _rotor_geometry(alpha: ca.SX, P: _Params) -> tuple[list[ca.SX], list[ca.SX]]:
    """Rotor axes n_i (body) and moment arms a_i = r_i x n_i + sigma_i k_tau n_i per unit thrust."""
    l = P.arm_length
    positions = [ca.vertcat(l, 0, 0), ca.vertcat(0, l, 0), ca.vertcat(-l, 0, 0), ca.vertcat(0, -l, 0)]
    axes, arms = [], []
    for i in range(4):
        a = alpha[i]
        n = ca.vertcat(0, -ca.sin(a), ca.cos(a)) if i in (0, 2) else ca.vertcat(ca.sin(a), 0, ca.cos(a))
        axes.append(n)
        arms.append(ca.cross(positions[i], n) + SIGMA[i] * P.k_tau * n)
    return axes, arms


def _virtual_wrench_matrix(P: _Params) -> ca.SX:
    """``B_w`` (6 x 8): body force and moment per unit of q = (v_1, h_1, ..., v_4, h_4), the
    horizontal and vertical thrust components of each rotor (``f_i n_i = v_i t_i + h_i e_z``,
    t_i = -e_y for rotors 1, 3 and e_x for rotors 2, 4), including the rotor drag torques."""
    l = P.arm_length
    positions = [ca.vertcat(l, 0, 0), ca.vertcat(0, l, 0), ca.vertcat(-l, 0, 0), ca.vertcat(0, -l, 0)]
    columns = []
    for i in range(4):
        t = ca.vertcat(0, -1, 0) if i in (0, 2) else ca.vertcat(1, 0, 0)
        for direction in (t, ca.vertcat(0, 0, 1)):
            moment = ca.cross(positions[i], direction) + SIGMA[i] * P.k_tau * direction
            columns.append(ca.vertcat(direction, moment))
    return ca.horzcat(*columns)


def _inner_loops(x: ca.SX, u: ca.SX, P: _Params) -> tuple[ca.SX, ca.SX]:
    """The digital inner loops: saturated actuator commands and the controller-state rates."""
    pos, vel, eul, omega = x[0:3], x[3:6], x[6:9], x[9:12]
    alpha, alpha_dot = x[12:16], x[16:20]
    z_int, w_att, w_tilt = x[20], x[21:24], x[24:28]
    alpha_f, alpha_f_dot = x[28:32], x[32:36]
    ax_cmd, ay_cmd, az_cmd, z_ref, yaw_ref = u[0], u[1], u[2], u[3], u[4]
    m, g = P.mass, P.gravity
    R = _rot_z(eul[2]) @ _rot_y(eul[1]) @ _rot_x(eul[0])

    # Altitude PID (weighted by alt_hold) plus the commanded vertical acceleration, and drag
    # compensation of the whole force demand (the outer loop sees the double integrator).
    e_z = z_ref - pos[2]
    a_z = az_cmd + P.alt_hold * (P.alt_kp * e_z + P.alt_ki * z_int - P.alt_kd * vel[2])
    F_world = m * ca.vertcat(ax_cmd, ay_cmd, g + a_z) + P.drag * vel
    F_body = R.T @ F_world

    # Allocation of the force demand to tilt-angle references: per rotor, the thrust's
    # horizontal and vertical components (v_i, h_i) enter the body wrench linearly,
    # [F_b; M_b] = B_w q. The minimum-norm q for [F_b; 0] gives alpha_ref,i = atan2(v_i, h_i):
    # exact, so that the force allocation below (at the measured tilts) realises F_b once the
    # tilts have arrived. (Moments are left to that allocation; putting M_des here would close
    # an algebraic loop through the tilt torques' reaction.)
    B_w = _virtual_wrench_matrix(P)
    q = B_w.T @ ca.solve(B_w @ B_w.T, ca.vertcat(F_body, 0, 0, 0))
    h_min = 0.1 * m * g / 4
    lim = P.tilt_ref_limit
    alpha_ref = ca.vertcat(*[_clamp(ca.atan2(q[2 * i], ca.fmax(q[2 * i + 1], h_min)), -lim, lim)
                             for i in range(4)])

    # Second-order reference filter per rotor: alpha_f'' = wf^2 (alpha_ref - alpha_f)
    # - 2 zeta wf alpha_f'. It turns the reference, which jumps at every communication step,
    # into one with a known rate and acceleration for the sliding surface below.
    wf, zf = P.tilt_ref_bandwidth, P.tilt_ref_damping
    alpha_f_ddot = wf**2 * (alpha_ref - alpha_f) - 2 * zf * wf * alpha_f_dot

    # Tilt-angle GSTSMC on J_t alpha'' = tau - b alpha'': s = (alpha - alpha_f)' + lambda
    # (alpha - alpha_f); the equivalent control cancels the known dynamics including the
    # reference's acceleration, so s' = u_st and alpha follows alpha_f once s = 0.
    tau, dw_tilt = [], []
    for i in range(4):
        de = alpha_dot[i] - alpha_f_dot[i]
        s_i = de + P.tilt_lambda * (alpha[i] - alpha_f[i])
        v, dw = _gstsmc(s_i, w_tilt[i], P.tilt_k1, P.tilt_k2, P.tilt_beta)
        tau_i = P.tilt_inertia * (alpha_f_ddot[i] - P.tilt_lambda * de + v) + P.tilt_damping * alpha_dot[i]
        tau.append(_clamp(tau_i, -P.tau_max, P.tau_max))
        dw_tilt.append(dw)

    # Attitude GSTSMC: roll and pitch held level, yaw to its reference (body rates ~ Euler rates).
    J = ca.diag(ca.vertcat(P.Ixx, P.Iyy, P.Izz))
    e_att = ca.vertcat(eul[0], eul[1], _wrap(eul[2] - yaw_ref))
    lam = ca.vertcat(P.att_lambda, P.att_lambda, P.yaw_lambda)
    k1 = ca.vertcat(P.att_k1, P.att_k1, P.yaw_k1)
    k2 = ca.vertcat(P.att_k2, P.att_k2, P.yaw_k2)
    beta = ca.vertcat(P.att_beta, P.att_beta, P.yaw_beta)
    s_att = omega + lam * e_att
    v_att, dw_att = [], []
    for k in range(3):
        v, dw = _gstsmc(s_att[k], w_att[k], k1[k], k2[k], beta[k])
        v_att.append(-lam[k] * omega[k] + v)
        dw_att.append(dw)
    # Feed-forward of the tilt actuators' reaction on the body (the loops know what they command).
    reaction = ca.vertcat(tau[0] + tau[2], tau[1] + tau[3], 0)
    M_des = J @ ca.vertcat(*v_att) + ca.cross(omega, J @ omega) + P.rot_drag * omega + reaction

    # Rotor forces: vertical force and the three moments, exactly for the current tilt angles.
    axes, arms = _rotor_geometry(alpha, P)
    A = ca.horzcat(*[ca.vertcat(axes[i][2], arms[i]) for i in range(4)])
    f = ca.solve(A, ca.vertcat(F_body[2], M_des))
    f = _clamp(f, P.f_min, P.f_max)

    act = ca.vertcat(f, *tau)
    # Controller-state rates (integrated by explicit Euler at the inner rate); the altitude
    # integral is clamped (anti-windup) in the step function.
    dctrl = ca.vertcat(P.alt_hold * e_z, *dw_att, *dw_tilt, alpha_f_dot, alpha_f_ddot)
    return act, dctrl


def _physics(x: ca.SX, act: ca.SX, P: _Params, wind: ca.SX, dist: ca.SX) -> ca.SX:
    """Time derivative of the physical states x[0:20] for held actuator values, in the ``wind``
    (m/s, ENU; drag acts on the air-relative velocity) and with the external ``dist`` (m/s^2,
    ENU; the force mass * dist)."""
    vel, eul, omega = x[3:6], x[6:9], x[9:12]
    alpha, alpha_dot = x[12:16], x[16:20]
    f, tau = act[0:4], act[4:8]
    phi, theta, psi = eul[0], eul[1], eul[2]
    R = _rot_z(psi) @ _rot_y(theta) @ _rot_x(phi)
    axes, arms = _rotor_geometry(alpha, P)
    F_body = sum((f[i] * axes[i] for i in range(4)), ca.SX.zeros(3))
    M_body = sum((f[i] * arms[i] for i in range(4)), ca.SX.zeros(3))
    # Reaction of the tilt actuators on the body: rotors 1, 3 about x, rotors 2, 4 about y.
    M_body += ca.vertcat(-(tau[0] + tau[2]), -(tau[1] + tau[3]), 0)
    J = ca.diag(ca.vertcat(P.Ixx, P.Iyy, P.Izz))
    acc = R @ F_body / P.mass - ca.vertcat(0, 0, P.gravity) - P.drag / P.mass * (vel - wind) + dist
    omega_dot = ca.solve(J, M_body - ca.cross(omega, J @ omega) - P.rot_drag * omega)
    W = ca.vertcat(
        ca.horzcat(1, ca.sin(phi) * ca.tan(theta), ca.cos(phi) * ca.tan(theta)),
        ca.horzcat(0, ca.cos(phi), -ca.sin(phi)),
        ca.horzcat(0, ca.sin(phi) / ca.cos(theta), ca.cos(phi) / ca.cos(theta)),
    )
    # Tilt joints with a stiff, damped mechanical end stop at +-tilt_limit.
    over = alpha - _clamp(alpha, -P.tilt_limit, P.tilt_limit)
    outside = ca.fabs(over) > 0
    tau_stop = -P.stop_stiffness * over - P.stop_damping * alpha_dot * outside
    alpha_ddot = (tau - P.tilt_damping * alpha_dot + tau_stop) / P.tilt_inertia
    return ca.vertcat(vel, acc, W @ omega, omega_dot, alpha_dot, alpha_ddot)


def tiltrotor_functions() -> dict[str, ca.Function]:
    """CasADi functions of the plant: ``init(p) -> x0``, ``step(x, u, p, dt) -> (x_next, act)``
    and ``actuators(x, u, p) -> act`` (see the module docstring for the vectors)."""
    nx, nu, npar = len(STATE_NAMES), len(INPUT_NAMES), len(PARAMETERS)
    x, u, p, dt = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", npar), ca.SX.sym("dt")
    P = _Params(p)

    x0 = ca.SX.zeros(nx)
    x0[0], x0[1], x0[2], x0[8] = P.x0, P.y0, P.z0, P.yaw0
    init = ca.Function("tiltrotor_init", [p], [x0], ["p"], ["x0"])

    act, dctrl = _inner_loops(x, u, _Params(p, assumed=True))
    actuators = ca.Function("tiltrotor_actuators", [x, u, p], [act], ["x", "u", "p"], ["act"])

    # RK4 of the physics with the actuator commands held over dt.
    xs = x[0:20]

    def rate(state: ca.SX) -> ca.SX:
        return _physics(ca.vertcat(state, x[20:]), act, P, u[5:8], u[8:11])

    k1 = rate(xs)
    k2 = rate(xs + dt / 2 * k1)
    k3 = rate(xs + dt / 2 * k2)
    k4 = rate(xs + dt * k3)
    xs_next = xs + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    ctrl_next = x[20:] + dt * dctrl
    ctrl_next[0] = _clamp(ctrl_next[0], -P.alt_i_max, P.alt_i_max)
    x_next = ca.vertcat(xs_next, ctrl_next)
    step = ca.Function("tiltrotor_step", [x, u, p, dt], [x_next, act], ["x", "u", "p", "dt"], ["x_next", "act"])
    return {"init": init, "step": step, "actuators": actuators}
