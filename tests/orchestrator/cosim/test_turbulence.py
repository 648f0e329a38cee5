"""The Dryden turbulence generator: its MIL-F-8785C low-altitude numbers, the statistics of what it
draws (variance, the spectrum and its corner, the correlation over one exact step, stationarity from
t = 0), the mapping to ENU, reproducibility and the refusal of bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.signal
from uavform.orchestrator.cosim.turbulence import INTENSITIES, DrydenParameters, DrydenTurbulence

MODERATE_10M = DrydenParameters.low_altitude("moderate", 10.0)


def _record(parameters: DrydenParameters, airspeed: float, step: float, count: int, steps: int, seed: int,
            direction: tuple[float, float] = (1.0, 0.0)) -> np.ndarray:
    """``steps`` successive samples, shape (steps, count, 3), ENU m/s."""
    field = DrydenTurbulence(parameters, airspeed, step, count, np.random.default_rng(seed), direction)
    return np.array([field.next() for _ in range(steps)])


@pytest.fixture(scope="module")
def slow_record() -> np.ndarray:
    """16 fields, 200,000 samples at 10 ms, V = 5 m/s: 2000 s, 150 time constants L_u / V."""
    return _record(MODERATE_10M, 5.0, 0.01, 16, 200_000, seed=11)


@pytest.fixture(scope="module")
def fast_record() -> np.ndarray:
    """16 fields, 2^17 samples at 50 ms, V = 20 m/s: corners at 0.30 rad/s (u, v) and 2 rad/s (w)."""
    return _record(MODERATE_10M, 20.0, 0.05, 16, 2**17, seed=12)


def test_variance_and_mean(slow_record: np.ndarray) -> None:
    sigma = np.array(MODERATE_10M.sigma)
    # The one-sided PSD integrates to sigma^2 over [0, inf).
    for axis in range(3):
        def density(omega: float, axis: int = axis) -> float:
            return float(MODERATE_10M.psd(np.array([omega]), 5.0)[0, axis])
        integral, _ = scipy.integrate.quad(density, 0, np.inf, limit=200)
        assert integral == pytest.approx(sigma[axis] ** 2, rel=1e-6)
    # direction (1, 0): ENU (east, north, up) = (u, v, w); pooled over the 16 fields.
    ratio = slow_record.var(axis=(0, 1)) / sigma**2
    assert np.all(np.abs(ratio - 1) < 0.10), ratio  # measured 1.028, 0.968, 1.010
    assert np.all(np.abs(slow_record.mean(axis=(0, 1))) < 0.1 * sigma)


def test_stationary_from_the_start_and_exact_over_a_long_step() -> None:
    """20,000 fields, steps of 3 s (longer than L_w / V = 2 s: Euler would be useless): the variance
    is sigma^2 from the first sample on, and the correlation over one step is Dryden's exactly,
    e^{-x} for u and e^{-x} (1 - x/2) for v and w, x = V step / L; across a chunk boundary too."""
    airspeed, step = 5.0, 3.0
    record = _record(MODERATE_10M, airspeed, step, 20_000, 40, seed=3)  # chunks of 16 steps
    sigma = np.array(MODERATE_10M.sigma)
    for k in (0, 1, 16, 39):
        assert np.all(np.abs(record[k].var(axis=0) / sigma**2 - 1) < 0.05), k
    x = airspeed * step / np.array(MODERATE_10M.length_scale)
    expected = np.array([math.exp(-x[0]), math.exp(-x[1]) * (1 - x[1] / 2), math.exp(-x[2]) * (1 - x[2] / 2)])
    for k in (0, 15):
        measured = [np.corrcoef(record[k, :, axis], record[k + 1, :, axis])[0, 1] for axis in range(3)]
        assert measured == pytest.approx(expected, abs=0.03), (k, measured, expected)


def _welch(record: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Angular frequencies (rad/s) and the one-sided PSD per rad/s of each ENU axis, averaged over the fields."""
    frequency, density = scipy.signal.welch(record, fs=1 / step, nperseg=2**14, axis=0)
    return 2 * np.pi * frequency, density.mean(axis=1) / (2 * np.pi)


def _sampled_psd(parameters: DrydenParameters, omega: np.ndarray, airspeed: float, step: float) -> np.ndarray:
    """The PSD of the process sampled every ``step``: Dryden's, folded about the Nyquist frequency."""
    sampling = 2 * np.pi / step
    return sum(parameters.psd(np.abs(omega + k * sampling), airspeed) for k in range(-50, 51))


def test_spectrum_and_corner_frequency(fast_record: np.ndarray) -> None:
    airspeed, step = 20.0, 0.05
    omega, measured = _welch(fast_record, step)
    analytic = _sampled_psd(MODERATE_10M, omega, airspeed, step)
    corner = MODERATE_10M.corner_frequency(airspeed)
    assert corner == pytest.approx(tuple(airspeed / L for L in MODERATE_10M.length_scale))
    # Measured / analytic, averaged over bands below and above each corner: measured 0.987 to 1.025.
    for axis in range(3):
        for low, high in ((0.1, 0.5), (0.5, 2.0), (2.0, 10.0)):
            band = (omega >= low * corner[axis]) & (omega < high * corner[axis])
            ratio = (measured[band, axis] / analytic[band, axis]).mean()
            assert abs(ratio - 1) < 0.10, (axis, low, high, ratio)

    def plateau(axis: int) -> float:  # bins 3.. below a quarter of the corner (the first leak through the window)
        return measured[(omega >= 3 * omega[1]) & (omega < corner[axis] / 4), axis].mean()

    def around(axis: int, centre: float) -> float:  # the measured PSD averaged within +-10 % of centre
        return measured[(omega >= centre / 1.1) & (omega < centre * 1.1), axis].mean()

    # u's -3 dB point, where its measured PSD falls to half its measured plateau, is V / L_u: measured 1.055.
    half = plateau(0) / 2
    centres = np.geomspace(corner[0] / 4, corner[0] * 4, 97)
    smoothed = np.array([around(0, c) for c in centres])
    k = int(np.argmax(smoothed < half))
    minus_3db = math.exp(np.interp(math.log(half), np.log(smoothed[[k, k - 1]]), np.log(centres[[k, k - 1]])))
    assert minus_3db / corner[0] == pytest.approx(1.0, abs=0.15)
    # v and w have the other form, (1 + 3 x^2) / (1 + x^2)^2: back at the plateau at the corner
    # (not half), a peak 9/8 the plateau at x = 1/sqrt(3), and 3/x^2 (not 2/x^2) far above.
    for axis in (1, 2):
        assert around(axis, corner[axis]) / plateau(axis) == pytest.approx(1.0, abs=0.15)
        assert around(axis, corner[axis] / math.sqrt(3)) / plateau(axis) == pytest.approx(9 / 8, abs=0.12)


def test_low_altitude_numbers() -> None:
    # 15, 30, 45 knots at 1852/3600 m/s per knot
    assert INTENSITIES == pytest.approx({"light": 7.716666666666667, "moderate": 15.433333333333334,
                                         "severe": 23.15})
    # h = 50 ft = 15.24 m, moderate: 0.177 + 0.000823 * 50 = 0.21815; 0.21815^1.2 = 0.160882, ^0.4 = 0.543879.
    # L_w = 50 ft = 15.24 m; L_u = L_v = 50 / 0.160882 = 310.788 ft = 94.728 m;
    # sigma_w = 0.1 * 15.4333 = 1.54333 m/s; sigma_u = sigma_v = 1.54333 / 0.543879 = 2.83764 m/s.
    parameters = DrydenParameters.low_altitude("moderate", 15.24)
    assert parameters.sigma == pytest.approx((2.83764, 2.83764, 1.54333), rel=1e-5)
    assert parameters.length_scale == pytest.approx((94.728, 94.728, 15.24), rel=1e-5)
    # sigma scales with W20, the lengths do not
    severe = DrydenParameters.low_altitude("severe", 15.24)
    assert severe.sigma == pytest.approx(tuple(1.5 * s for s in parameters.sigma))
    assert severe.length_scale == parameters.length_scale
    # below 10 ft (3.048 m) taken as 10 ft; 1000 ft (304.8 m) still allowed: L_u = 1000 ft there
    assert DrydenParameters.low_altitude("light", 0.0) == DrydenParameters.low_altitude("light", 3.048)
    assert DrydenParameters.low_altitude("light", 1.0) == DrydenParameters.low_altitude("light", 3.048)
    assert DrydenParameters.low_altitude("light", 304.8).length_scale == pytest.approx((304.8, 304.8, 304.8))


def test_enu_mapping() -> None:
    """u along the (normalised) direction, v along its left perpendicular (-north, east), w up,
    checked against the (1, 0) heading, where ENU is (u, v, w) itself. (The sign of v alone cannot
    be observed: the field is symmetric; what is checked is that v turns with the heading as u's
    left-hand perpendicular, and a mirrored frame fails.)"""
    only = {axis: DrydenParameters(tuple(float(i == axis) for i in range(3)), MODERATE_10M.length_scale)
            for axis in range(3)}
    along = _record(only[0], 5.0, 0.1, 2, 100, seed=5, direction=(3.0, 4.0))  # normalised to (0.6, 0.8)
    left = _record(only[1], 5.0, 0.1, 2, 100, seed=5, direction=(3.0, 4.0))
    up = _record(only[2], 5.0, 0.1, 2, 100, seed=5, direction=(3.0, 4.0))
    reference = {axis: _record(only[axis], 5.0, 0.1, 2, 100, seed=5) for axis in range(3)}  # (1, 0): ENU = u, v, w
    u, v, w = reference[0][..., 0], reference[1][..., 1], reference[2][..., 2]
    assert np.ptp(u) > 0.5 and np.ptp(v) > 0.5 and np.ptp(w) > 0.5
    np.testing.assert_allclose(along[..., :2], np.stack([0.6 * u, 0.8 * u], axis=-1), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(left[..., :2], np.stack([-0.8 * v, 0.6 * v], axis=-1), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(up[..., 2], w, rtol=1e-12, atol=1e-15)
    # a component with sigma 0 is exactly 0
    assert np.all(along[..., 2] == 0) and np.all(left[..., 2] == 0) and np.all(up[..., :2] == 0)
    assert np.all(reference[0][..., 1:] == 0)
    # all three: the (1, 0) field turned by the heading, up unchanged
    full = _record(MODERATE_10M, 5.0, 0.1, 2, 100, seed=5, direction=(0.0, -2.0))  # u south, v east
    plain = _record(MODERATE_10M, 5.0, 0.1, 2, 100, seed=5)
    np.testing.assert_allclose(full, np.stack([plain[..., 1], -plain[..., 0], plain[..., 2]], axis=-1),
                               rtol=1e-12, atol=1e-15)


def test_seeds_and_independent_fields(fast_record: np.ndarray) -> None:
    first = _record(MODERATE_10M, 5.0, 0.01, 6, 3000, seed=42)  # three chunks
    assert first.shape == (3000, 6, 3) and first.dtype == np.float64
    assert first.tobytes() == _record(MODERATE_10M, 5.0, 0.01, 6, 3000, seed=42).tobytes()
    other = _record(MODERATE_10M, 5.0, 0.01, 6, 3000, seed=43)
    assert not np.any(first == other)
    # the 16 fields, and the axes of one field, are uncorrelated (the same noise would give 1)
    for axis in range(3):
        correlation = np.corrcoef(fast_record[:, :, axis].T)
        off_diagonal = correlation[~np.eye(16, dtype=bool)]
        assert np.max(np.abs(off_diagonal)) < (0.05 if axis == 2 else 0.12), axis  # measured max 0.053, 0.050, 0.020
    for field in range(16):
        axes = np.corrcoef(fast_record[:, field, :].T)
        assert np.max(np.abs(axes[~np.eye(3, dtype=bool)])) < 0.12
    shared = DrydenTurbulence(MODERATE_10M, 5.0, 0.01, 1, np.random.default_rng(0))
    assert shared.next().shape == (1, 3)


GOOD = {"parameters": MODERATE_10M, "airspeed": 5.0, "step": 0.01, "count": 6, "rng": np.random.default_rng(0),
        "direction": (1.0, 0.0)}


@pytest.mark.parametrize(("bad", "message"), [
    ({"parameters": (1.0, 2.0)}, r"parameters must be DrydenParameters, got \(1.0, 2.0\)"),
    ({"airspeed": 0.0}, r"airspeed must be a finite number > 0 \(m/s\), got 0.0"),
    ({"airspeed": math.inf}, r"airspeed .* got inf"),
    ({"airspeed": "fast"}, r"airspeed .* got 'fast'"),
    ({"step": -0.01}, r"step must be a finite number > 0 \(s\), got -0.01"),
    ({"step": math.nan}, r"step .* got nan"),
    ({"count": 0}, r"count must be an integer >= 1, got 0"),
    ({"count": 2.5}, r"count must be an integer >= 1, got 2.5"),
    ({"count": True}, r"count must be an integer >= 1, got True"),
    ({"rng": 7}, r"rng must be a numpy.random.Generator, got 7"),
    ({"direction": (0.0, 0.0)}, r"direction must be a nonzero finite \(east, north\) pair, got \(0.0, 0.0\)"),
    ({"direction": (1.0, math.nan)}, r"direction .* got \(1.0, nan\)"),
    ({"direction": (1.0, 0.0, 0.0)}, r"direction .* got \(1.0, 0.0, 0.0\)"),
    ({"direction": "north"}, r"direction .* got 'north'"),
])
def test_bad_generator_inputs(bad: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        DrydenTurbulence(**(GOOD | bad))


@pytest.mark.parametrize(("call", "message"), [
    (lambda: DrydenParameters.low_altitude("extreme", 10.0),
     r"intensity must be one of light, moderate, severe, got 'extreme'"),
    (lambda: DrydenParameters.low_altitude("moderate", 305.0),
     r"altitude must be in \[0, 304.8\] m \(the low-altitude form, h <= 1000 ft\), got 305.0"),
    (lambda: DrydenParameters.low_altitude("moderate", -1.0), r"altitude must be in .* got -1.0"),
    (lambda: DrydenParameters.low_altitude("moderate", math.nan), r"altitude must be in .* got nan"),
    (lambda: DrydenParameters.low_altitude("moderate", None), r"altitude must be a number .* got None"),
    (lambda: DrydenParameters((1.0, -1.0, 1.0), (1.0, 1.0, 1.0)),
     r"sigma must be three finite numbers >= 0, got \(1.0, -1.0, 1.0\)"),
    (lambda: DrydenParameters((1.0, 1.0), (1.0, 1.0, 1.0)),
     r"sigma must be three finite numbers >= 0, got \(1.0, 1.0\)"),
    (lambda: DrydenParameters((1.0, 1.0, 1.0), (1.0, 0.0, 1.0)),
     r"length_scale must be three finite numbers > 0, got \(1.0, 0.0, 1.0\)"),
    (lambda: DrydenParameters((1.0, 1.0, 1.0), (1.0, math.inf, 1.0)), r"length_scale .* got \(1.0, inf, 1.0\)"),
    (lambda: DrydenParameters((1.0, 1.0, 1.0), "long"), r"length_scale .* got 'long'"),
    (lambda: MODERATE_10M.psd(np.array([1.0, -1.0]), 5.0), r"omega must be .* >= 0 \(rad/s\), got array"),
    (lambda: MODERATE_10M.psd(np.array([1.0]), -5.0), r"airspeed must be a finite number > 0 \(m/s\), got -5.0"),
    (lambda: MODERATE_10M.corner_frequency(0.0), r"airspeed must be a finite number > 0 \(m/s\), got 0.0"),
])
def test_bad_parameter_inputs(call, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call()
