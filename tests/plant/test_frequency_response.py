"""Describing functions of the FMU's acceleration tracking (plant/frequency_response.py)."""

from __future__ import annotations

import cmath
import math

import pytest

from uavform.plant.checks import check_acceleration_tracking
from uavform.plant.frequency_response import TARGETS, linear_response, measure_point


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("omega", [3.0, 10.0, 20.0])
def test_small_signal_point_matches_the_linear_prediction(tiltrotor_fmu, axis, omega) -> None:
    """The small-signal prediction (linear_response: the tilt-reference filter, the hold's half
    step and the inner loop's own sample-and-hold; the tilt loop tracks its filtered reference)."""
    point = measure_point(tiltrotor_fmu, axis, 0.05, omega)
    G = complex(linear_response(omega, h=0.01))
    assert abs(point.gain - abs(G)) < 0.02
    assert abs(point.phase_deg - math.degrees(cmath.phase(G))) < 2.0
    assert point.residual < TARGETS.max_residual and point.distortion < 0.01


def test_large_amplitude_stays_linear(tiltrotor_fmu) -> None:
    """2 m/s^2 (tilts near 23 deg): the allocation is exact, so the gain does not sag."""
    small, large = measure_point(tiltrotor_fmu, "x", 0.05, 15.0), measure_point(tiltrotor_fmu, "y", 2.0, 15.0)
    assert abs(large.gain - small.gain) < 0.02 and abs(large.phase_deg - small.phase_deg) < 1.0
    assert large.peak_tilt > math.radians(15)


def test_a_slow_inner_loop_fails_the_check(tiltrotor_fmu) -> None:
    """The check can fail: with a 15 rad/s tilt-reference filter the lag at 20 rad/s is far
    beyond 30 deg (the timescale separation the formation law assumes is gone)."""
    slow = {"tilt_ref_bandwidth": 15.0}
    assert measure_point(tiltrotor_fmu, "x", 0.2, 20.0, parameters=slow).lag_deg > 90
    result = check_acceleration_tracking(tiltrotor_fmu, slow, frequencies=(10.0, 20.0))
    assert not result.passed and "lag at 20 rad/s" in result.detail
    assert check_acceleration_tracking(tiltrotor_fmu, frequencies=(10.0, 20.0)).passed


def test_bad_arguments_are_rejected(tiltrotor_fmu) -> None:
    with pytest.raises(ValueError, match="axis"):
        measure_point(tiltrotor_fmu, "z", 1.0, 1.0)
    with pytest.raises(ValueError, match="must be > 0"):
        measure_point(tiltrotor_fmu, "x", -1.0, 1.0)
