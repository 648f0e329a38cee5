"""Describing functions of the FMU's acceleration tracking (plant/frequency_response.py)."""

from __future__ import annotations

import cmath
import math

import pytest

from uavform.plant.checks import check_acceleration_tracking
from uavform.plant.fmu_build import build_fmu
from uavform.plant.fmu_runner import ExtractedFMU
from uavform.plant.frequency_response import TARGETS, measure_point
from uavform.plant.tiltrotor import INNER_STEP, PARAMETERS
from uavform.plant.tiltrotor_fmu import tiltrotor_spec

DEFAULT = {p.name: p.default for p in PARAMETERS}


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    path = build_fmu(tiltrotor_spec(), tmp_path_factory.mktemp("fmu") / "TiltRotorUAV.fmu")
    with ExtractedFMU(path) as extracted:
        yield extracted


def predicted(omega: float, h: float, wf: float, zeta: float) -> complex:
    """Small-signal prediction: the tilt-reference filter, the hold's half step and the inner
    loop's own sample-and-hold (half an inner step); the tilt loop tracks its filtered reference."""
    s = 1j * omega
    filt = wf**2 / (s**2 + 2 * zeta * wf * s + wf**2)
    hold = cmath.exp(-s * h / 2) * math.sin(omega * h / 2) / (omega * h / 2)
    return filt * hold * cmath.exp(-s * INNER_STEP / 2)


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("omega", [3.0, 10.0, 20.0])
def test_small_signal_point_matches_the_linear_prediction(fmu, axis, omega) -> None:
    point = measure_point(fmu, axis, 0.05, omega)
    G = predicted(omega, 0.01, DEFAULT["tilt_ref_bandwidth"], DEFAULT["tilt_ref_damping"])
    assert abs(point.gain - abs(G)) < 0.02
    assert abs(point.phase_deg - math.degrees(cmath.phase(G))) < 2.0
    assert point.residual < TARGETS.max_residual and point.distortion < 0.01


def test_large_amplitude_stays_linear(fmu) -> None:
    """2 m/s^2 (tilts near 23 deg): the allocation is exact, so the gain does not sag."""
    small, large = measure_point(fmu, "x", 0.05, 15.0), measure_point(fmu, "y", 2.0, 15.0)
    assert abs(large.gain - small.gain) < 0.02 and abs(large.phase_deg - small.phase_deg) < 1.0
    assert large.peak_tilt > math.radians(15)


def test_a_slow_inner_loop_fails_the_check(fmu) -> None:
    """The check can fail: with a 15 rad/s tilt-reference filter the lag at 20 rad/s is far
    beyond 30 deg (the timescale separation the formation law assumes is gone)."""
    slow = {"tilt_ref_bandwidth": 15.0}
    assert measure_point(fmu, "x", 0.2, 20.0, parameters=slow).lag_deg > 90
    result = check_acceleration_tracking(fmu, slow, frequencies=(10.0, 20.0))
    assert not result.passed and "lag at 20 rad/s" in result.detail
    assert check_acceleration_tracking(fmu, frequencies=(10.0, 20.0)).passed


def test_bad_arguments_are_rejected(fmu) -> None:
    with pytest.raises(ValueError, match="axis"):
        measure_point(fmu, "z", 1.0, 1.0)
    with pytest.raises(ValueError, match="must be > 0"):
        measure_point(fmu, "x", -1.0, 1.0)
