"""Bounds of the scenario's keys (docs/scenario.md, "Bounds", gives the reasons)."""

from __future__ import annotations

# Every bound is far beyond a real formation flight; they exist so that a typo or a hostile
# file fails here, in one line, instead of overflowing a float32 MAVLink field, the FMU or a
# loop downstream.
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
#: Largest wind speed component (m/s): well beyond any multirotor's wind tolerance (a hurricane is 33).
MAX_WIND: float = 100.0
#: Largest disturbance frequency (rad/s): the plant's 1 kHz inner step resolves it (a tenth of pi/dt).
MAX_DISTURBANCE_FREQUENCY: float = 300.0
#: run.altitude, m.
MAX_ALTITUDE: float = 1e4
#: run.max_distance and run.tolerance, m.
MAX_DISTANCE: float = 1e6
#: run.duration, run.verdict_window and outage instants, s (27.8 h).
MAX_DURATION: float = 1e5
#: ``run.duration = "auto"``: the longest flight it chooses (s), and the factor on the predicted
#: settling time (the slowest mode's prediction ignores the plant's lag and the nonlinear start:
#: measured on the paper's scenario, predicted 35.2 s, settled 31-39 s).
AUTO_DURATION_LIMIT: float = 600.0
AUTO_DURATION_MARGIN: float = 1.25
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

#: The low-altitude Dryden form holds below 1000 ft (m).
MAX_TURBULENCE_ALTITUDE: float = 304.8
#: The largest explicit turbulence length scale, m.
MAX_TURBULENCE_SCALE: float = 1e4
#: The slowest sweep speed of the frozen turbulence field by default, m/s (a hovering formation
#: would otherwise freeze it).
MIN_TURBULENCE_AIRSPEED: float = 1.0
