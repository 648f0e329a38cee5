"""The columns of the flight log, which is ``trajectories.csv``, and of ``leaders.csv``
(docs/results.md): shared by the loop that logs (:mod:`uavform.orchestrator.cosim.master`) and the
modules that write and read the result files."""

from __future__ import annotations

__all__ = ["COMMANDS", "DISTURBANCE_COLUMNS", "INTEGRAL_COLUMNS", "LEADER_COLUMNS", "LOG_COLUMNS",
           "PERFORMANCE_COLUMNS", "PLANT_OUTPUTS"]

#: Plant outputs logged per UAV per step (SI, ENU world frame).
PLANT_OUTPUTS = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "f1", "f2", "f3", "f4",
                 "tau1", "tau2", "tau3", "tau4", "alpha1", "alpha2", "alpha3", "alpha4")
#: Commanded accelerations (m/s^2, ENU), one per axis; n = 2 sets the first two.
COMMANDS = ("ax_cmd", "ay_cmd", "az_cmd")
#: What disturbs a UAV at a step: the wind it flies in (m/s, ENU: steady, gusts and turbulence),
#: the external disturbance Omega (m/s^2, ENU: the command and force entries together) and
#: whether a disturbance acts on it (1: inside the window of a [[disturbances]] entry, a gust or
#: the turbulence; the steady wind alone is 0).
DISTURBANCE_COLUMNS = ("wind_x", "wind_y", "wind_z", "omega_x", "omega_y", "omega_z", "disturbed")
#: The performance output z_i = C xi~_i + D u_i + Dd Omega_i (Eq. 2) with the design weights the
#: gains were made with: 2n components (n = 2: z1..z4, then z5 = z6 = 0).
PERFORMANCE_COLUMNS = ("z1", "z2", "z3", "z4", "z5", "z6")
#: The integral part of each commanded acceleration (m/s^2, ENU; controller.integral): the law's
#: integrators; 0 without integral action and beyond the n axes.
INTEGRAL_COLUMNS = ("ax_int", "ay_int", "az_int")
#: Columns of one log row: time, UAV, plant outputs, commands, ground-truth errors (3-D), the
#: disturbances, the performance output and the integral action.
LOG_COLUMNS = ("time", "uav", *PLANT_OUTPUTS, *COMMANDS, "ex", "ey", "ez", "evx", "evy", "evz",
               *DISTURBANCE_COLUMNS, *PERFORMANCE_COLUMNS, *INTEGRAL_COLUMNS)
#: Columns of ``leaders.csv`` (s, leader number, m and m/s in the ENU world frame).
LEADER_COLUMNS = ("time", "leader", "x", "y", "z", "vx", "vy", "vz")
