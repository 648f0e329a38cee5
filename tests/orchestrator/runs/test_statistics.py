"""summary.csv's metrics (orchestrator/runs/statistics.py), the verdict (runs/verdict.py) and
latencies.csv (runs/csv_files.py) on synthetic trajectories, so that the arithmetic is checked
without a flight (real flights: test_verdict.py)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from uavform.orchestrator.cosim.columns import LOG_COLUMNS
from uavform.orchestrator.runs.verdict import PERIODIC_SHARE, Criterion, verdict
from uavform.orchestrator.runs.statistics import Limits, StreamingSummary, command_spectrum_peak, summary_table
from uavform.orchestrator.runs.csv_files import trajectories_frame

DT = 0.1
T = np.round(np.arange(0, 201) * DT, 10)  # 0 .. 20 s
LIMITS = Limits(force=(0.0, 20.0), tilt=0.5)
CRITERION = Criterion(window=5.0, tolerance=0.05, oscillation_tolerance=0.1)
LINKS = [{"sender": "uav1", "receiver": "uav2", "sent": 10, "delivered": 8, "dropped_bernoulli": 1,
          "dropped_burst": 0, "dropped_outage": 1, "dropped_receiver_down": 0, "rejected_replay": 2}]


def frame(**per_uav: dict[str, np.ndarray]) -> pd.DataFrame:
    """Log rows for UAVs ``uav1``, ``uav2``...: every column 0 (forces 5 N) unless given."""
    rows = []
    for name, columns in per_uav.items():
        uav = int(name[3:])
        block = np.zeros((len(T), len(LOG_COLUMNS)))
        block[:, 0], block[:, 1] = T, uav
        for k in range(1, 5):
            block[:, LOG_COLUMNS.index(f"f{k}")] = 5.0
        for col, values in columns.items():
            block[:, LOG_COLUMNS.index(col)] = values
        rows.append(block)
    return trajectories_frame(np.vstack(rows))


def summary(traj: pd.DataFrame, dimension: int = 2, completed: bool = True,
            criterion: Criterion = CRITERION) -> pd.DataFrame:
    return summary_table(traj, LINKS, dimension=dimension, criterion=criterion, limits=LIMITS,
                         completed=completed).set_index("uav")


def test_errors_settling_and_separation() -> None:
    decay = 2.0 * np.exp(-T / 2.0)  # 2 m at t = 0, below 0.05 m after 2 ln 40 = 7.38 s
    traj = frame(uav1={"ex": 0.6 * decay, "ey": 0.8 * decay, "evx": -0.3 * decay, "evy": -0.4 * decay,
                       "x": np.zeros_like(T), "y": np.zeros_like(T)},
                 uav2={"x": 3.0 + 0.0 * T, "y": 4.0 - 0.1 * T, "ez": 0.5 + 0 * T})
    s = summary(traj)
    assert s.loc[1, "final_position_error"] == pytest.approx(decay[-1])
    assert s.loc[1, "final_velocity_error"] == pytest.approx(0.5 * decay[-1])
    assert s.loc[1, "max_position_error_window"] == pytest.approx(decay[T >= 15.0][0])
    assert s.loc[1, "max_velocity_error_window"] == pytest.approx(0.5 * decay[T >= 15.0][0])
    assert s.loc[1, "rms_position_error"] == pytest.approx(np.sqrt(np.mean(decay**2)))
    assert s.loc[1, "rms_position_error_window"] == pytest.approx(np.sqrt(np.mean(decay[T >= 15.0] ** 2)))
    assert s.loc[1, "settling_time"] == pytest.approx(T[decay < 0.05][0])  # 7.4 s
    # n = 2: the altitude error ez of UAV 2 is not a formation error; for n = 3 it is.
    assert s.loc[2, "final_position_error"] == 0.0 and s.loc[2, "settling_time"] == 0.0
    s3 = summary(traj, dimension=3)
    assert s3.loc[2, "final_position_error"] == pytest.approx(0.5)
    assert s3.loc[2, "settling_time"] == np.inf  # outside the band at the end: never settled (NEVER_SETTLED)
    # UAV 2 closes in on UAV 1 from (3, 4) along -y: nearest at the end, hypot(3, 2) m.
    assert s.loc[1, "min_separation"] == s.loc[2, "min_separation"] == pytest.approx(np.hypot(3.0, 2.0))
    assert s.loc[1, "messages_sent"] == 10 and s.loc[1, "messages_dropped"] == 2
    assert s.loc[1, "messages_rejected"] == 2 and s.loc[2, "messages_sent"] == 0


def test_command_std_is_the_rms_deviation_from_the_window_mean() -> None:
    # UAV 1: 2 m/s^2 sine on x with a 0.7 offset (the mean does not count), 1 Hz: over the 5 s
    # window a whole number of periods, std 2 / sqrt(2). UAV 2: a square wave +-0.3 on x and y,
    # std sqrt(0.3^2 + 0.3^2). UAV 3: the same on z only.
    sine = 0.7 + 2.0 * np.sin(2 * np.pi * T)
    square = np.where(np.round(T / DT).astype(int) % 2 == 0, 0.3, -0.3)
    traj = frame(uav1={"ax_cmd": sine}, uav2={"ax_cmd": square, "ay_cmd": -square},
                 uav3={"az_cmd": square})
    s = summary(traj)
    window = T >= 15.0
    assert s.loc[1, "command_std_window"] == pytest.approx(np.std(sine[window]))
    assert s.loc[1, "command_std_window"] == pytest.approx(np.sqrt(2.0), rel=0.01)
    assert s.loc[2, "command_std_window"] == pytest.approx(np.hypot(np.std(square[window]), np.std(square[window])))
    assert s.loc[3, "command_std_window"] == 0.0  # n = 2: az_cmd is not a formation command
    assert summary(traj, dimension=3).loc[3, "command_std_window"] == pytest.approx(np.std(square[window]))
    assert not s.loc[1, "converged"] and not s.loc[2, "converged"] and s.loc[3, "converged"]


def test_command_spectrum_peak_tells_a_limit_cycle_from_noise() -> None:
    """One sinusoid: share near 1 at its frequency; white noise and a loss-like random sawtooth
    (a command that ramps while packets are missing and jumps when one arrives): broadband."""
    h, t = 0.01, np.arange(1000) * 0.01
    rng = np.random.default_rng(3)
    cycle = np.column_stack([2.0 * np.sin(2 * np.pi * 2.5 * t), 0.5 * np.cos(2 * np.pi * 2.5 * t)])
    share, hz = command_spectrum_peak(cycle + 0.05 * rng.standard_normal(cycle.shape), h)
    assert share > 0.9 and hz == pytest.approx(2.5, abs=0.1)
    assert command_spectrum_peak(rng.standard_normal((1000, 2)), h)[0] < 0.1
    age = np.zeros(1000)
    for k in range(1, 1000):
        age[k] = 0.0 if rng.random() < 0.1 else age[k - 1] + h  # 90 % loss
    assert command_spectrum_peak(np.column_stack([age, 0.2 * age]), h)[0] < PERIODIC_SHARE
    assert np.isnan(command_spectrum_peak(np.ones((100, 2)), h)[0])  # no variance: no line


def test_saturation_fractions() -> None:
    n = len(T)
    early, late = T < 2.0, T >= 5.0
    f_hi = np.where(early, 20.0 - 5e-4, 5.0)            # within 1e-3 N of f_max for t < 2 s
    f_lo = np.where(T >= 15.0, 0.0009, 5.0)             # within 1e-3 N of f_min for t >= 15 s
    f_near = np.where(T >= 10.0, 20.0 - 2e-3, 5.0)      # 2e-3 N below f_max: not at the limit
    tilt = np.where((T >= 4.0) & (T < 6.0), -0.99 * 0.5, 0.98 * 0.5)  # at 0.99 tilt_ref_limit
    traj = frame(uav1={"f1": f_hi, "f3": f_lo, "alpha2": tilt}, uav2={"f4": f_near, "alpha1": 0.98 * 0.5 + 0 * T})
    s = summary(traj)
    at_force = early | (T >= 15.0)
    assert s.loc[1, "force_saturation_fraction"] == pytest.approx(at_force.sum() / n)
    assert s.loc[1, "force_saturation_fraction_after_5s"] == pytest.approx((T >= 15.0).sum() / late.sum())
    at_tilt = (T >= 4.0) & (T < 6.0)
    assert s.loc[1, "tilt_saturation_fraction"] == pytest.approx(at_tilt.sum() / n)
    assert s.loc[1, "tilt_saturation_fraction_after_5s"] == pytest.approx((at_tilt & late).sum() / late.sum())
    assert s.loc[2, "force_saturation_fraction"] == 0.0 and s.loc[2, "tilt_saturation_fraction"] == 0.0
    assert s.loc[1, "max_force"] == pytest.approx(20.0 - 5e-4) and s.loc[1, "min_force"] == pytest.approx(0.0009)
    assert s.loc[1, "max_abs_tilt"] == pytest.approx(0.99 * 0.5)


def test_verdict_converged_and_reasons() -> None:
    settled = {"ex": 0.01 * np.exp(-T)}
    traj = frame(uav1=settled, uav2=settled)
    v = verdict(summary(traj).reset_index(), "completed", "", CRITERION)
    assert v.converged and v.reason == "" and v.worst_position_error == pytest.approx(0.01 * np.exp(-15.0))
    d = v.as_dict()
    assert set(d) == {"converged", "window", "tolerance", "oscillation_tolerance", "worst_position_error",
                      "worst_position_error_uav", "worst_command_std", "worst_command_std_uav", "limit_cycle_hz",
                      "reason", "category", "steady_offset", "steady_offset_uav", "predicted_offset",
                      "offset_residual", "prediction"}
    assert d["category"] == "converged" and d["steady_offset"] is None
    assert (d["window"], d["tolerance"], d["oscillation_tolerance"]) == (5.0, 0.05, 0.1)

    wobble = 1.0 * np.sin(2 * np.pi * T)
    traj = frame(uav1={"ex": 0.2 + 0 * T}, uav2={"ex": 0.01 + 0 * T, "ay_cmd": wobble})
    v = verdict(summary(traj).reset_index(), "completed", "", CRITERION)
    assert not v.converged and (v.worst_position_error_uav, v.worst_command_std_uav) == (1, 2)
    # The worst violation by its ratio to the bound: UAV 2's std 0.7 / 0.1 beats 0.2 / 0.05.
    std = np.std(wobble[T >= 15.0])
    assert std == pytest.approx(0.7, abs=0.01)
    assert v.reason.startswith(f"UAV 2: command std {std:.3g} m/s^2 over the last 5 s >= 0.1 m/s^2 (sustained "
                               "oscillation: a limit cycle at 0.98 Hz, ")  # 1 Hz to the 0.2 Hz bins
    assert v.reason.endswith("in one spectral line); 2 of 2 UAVs not converged")
    assert v.limit_cycle_hz == pytest.approx(1.0, abs=0.2)
    v = verdict(summary(traj).reset_index(), "completed", "",
                Criterion(window=5.0, tolerance=0.05, oscillation_tolerance=1.0))
    assert v.category == "steady offset"  # a constant 0.2 m: held, not a transient
    assert v.reason == "UAV 1: a steady offset of 0.2 m over the last 5 s"
    moving = frame(uav1={"ex": 0.2 + 0.1 * (T - 15.0)}, uav2={"ex": 0.01 + 0 * T})  # 0.5 m over the window
    v = verdict(summary(moving).reset_index(), "completed", "", Criterion(window=5.0, tolerance=0.05,
                                                                           oscillation_tolerance=1.0))
    assert v.category == "not settled" and v.reason.startswith("UAV 1: position error up to 0.7 m over the last 5 s")

    message = "UAV 2: below the ground (z = -0.01 m) at t = 3.10 s"
    v = verdict(summary(frame(uav1=settled), completed=False).reset_index(), "diverged", message, CRITERION)
    assert not v.converged and v.reason == message
    s = summary(frame(uav1=settled), completed=False)
    assert not s["converged"].any()  # an unfinished flight converges for no UAV


@pytest.mark.slow
def test_the_result_format_does_not_import_the_loop() -> None:
    """The result files take the log's columns from cosim.columns, not from the master."""
    import subprocess
    import sys

    code = ("import sys, uavform.orchestrator.runs.statistics, uavform.orchestrator.runs.csv_files, "
            "uavform.orchestrator.runs.verdict; "
            "print('uavform.orchestrator.cosim.master' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"


def test_latency_table_merges_latencies_that_print_alike() -> None:
    """Arrival minus sampling time carries float noise: 0.05 s twice, computed two ways, is one
    row of latencies.csv, and a link's counts still sum to its number of samples."""
    from uavform.orchestrator.runs.csv_files import LATENCY_COLUMNS, latency_table

    noisy = 0.35 - 0.3  # 0.04999999999999999
    assert noisy != 0.05
    rows = [{"sender": "uav1", "receiver": "uav2", "latency_s": v, "count": c}
            for v, c in ((noisy, 2), (0.05, 3), (0.07, 1))]
    rows.append({"sender": "leader1", "receiver": "uav1", "latency_s": 0.0, "count": 4})
    table = latency_table(rows)
    assert list(table.columns) == list(LATENCY_COLUMNS)
    assert table.values.tolist() == [["uav1", "uav2", 0.05, 5], ["uav1", "uav2", 0.07, 1], ["leader1", "uav1", 0.0, 4]]
    assert list(latency_table([]).columns) == list(LATENCY_COLUMNS)


def test_the_streaming_summary_does_not_depend_on_the_blocks_it_is_fed() -> None:
    """The master hands its log over in blocks of whole steps: fed step by step, in blocks that
    straddle the summary's chunks, or all at once, the summary is the same to the bit."""
    rng = np.random.default_rng(7)
    steps, uavs = 1234, 3
    rows = np.zeros((steps, uavs, len(LOG_COLUMNS)))
    rows[:, :, 0] = np.round(np.arange(steps) * 0.01, 10)[:, None]
    rows[:, :, 1] = np.arange(1, uavs + 1)
    rows[:, :, 2:] = rng.normal(size=(steps, uavs, len(LOG_COLUMNS) - 2))
    flat = rows.reshape(-1, len(LOG_COLUMNS))
    tables = []
    for sizes in ([1] * steps, [250] * 4 + [234], [steps], [7, 500, 3, 724]):
        streaming = StreamingSummary(dimension=2, criterion=CRITERION, limits=LIMITS, steps_per_chunk=300)
        first = 0
        for size in sizes:
            streaming(flat[first * uavs:(first + size) * uavs])
            first += size
        assert first == steps
        tables.append(streaming.table(LINKS, completed=True))
    for table in tables[1:]:
        pd.testing.assert_frame_equal(table, tables[0], check_exact=True)
