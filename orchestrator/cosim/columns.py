"""The columns of the flight log, which is ``trajectories.csv``, and of ``leaders.csv``
(docs/results.md): shared by the loop that logs (:mod:`uavform.orchestrator.cosim.master`) and the
modules that write and read the result files."""

from __future__ import annotations

__all__ = ["COMMANDS", "LEADER_COLUMNS", "LOG_COLUMNS", "PLANT_OUTPUTS"]

#: Plant outputs logged per UAV per step (SI, ENU world frame).
PLANT_OUTPUTS = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "f1", "f2", "f3", "f4",
                 "tau1", "tau2", "tau3", "tau4", "alpha1", "alpha2", "alpha3", "alpha4")
#: Commanded accelerations (m/s^2, ENU), one per axis; n = 2 sets the first two.
COMMANDS = ("ax_cmd", "ay_cmd", "az_cmd")
#: Columns of one log row: time, UAV, plant outputs, commands, ground-truth errors (3-D).
LOG_COLUMNS = ("time", "uav", *PLANT_OUTPUTS, *COMMANDS, "ex", "ey", "ez", "evx", "evy", "evz")
#: Columns of ``leaders.csv`` (s, leader number, m and m/s in the ENU world frame).
LEADER_COLUMNS = ("time", "leader", "x", "y", "z", "vx", "vy", "vz")
