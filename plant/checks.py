"""The FMU unit checks behind ``uavform check-fmu`` (and the tests, which run the same ones).

Each check takes an extracted FMU (:class:`uavform.plant.fmu_runner.ExtractedFMU`) and returns a
:class:`CheckResult`. They exercise the FMU only through FMI 2.0 calls (FMPy), so they apply
to this project's FMU and to any rebuilt one. Positions are ENU (m), angles rad.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from fmpy.validation import validate_fmu

from uavform.plant.fmu_runner import ExtractedFMU, PlantError, PlantInstance
from uavform.plant.frequency_response import FREQUENCIES, TARGETS, describing_function
from uavform.plant.reference import reference_run
from uavform.plant.tiltrotor import INPUTS, OUTPUTS, parameter_vector

__all__ = ["CHECKS", "CheckResult", "run_checks", "simulate"]

log = logging.getLogger(__name__)

H = 0.01  # communication step of the checks, s (100 Hz)
OUT = [o.name for o in OUTPUTS]
IN = [i.name for i in INPUTS]


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one check: ``detail`` states what was measured."""

    name: str
    passed: bool
    detail: str


def simulate(fmu: ExtractedFMU, inputs: Callable[[float], dict[str, float]], duration: float,
             h: float = H, parameters: dict[str, float] | None = None) -> np.ndarray:
    """Outputs at every communication point (rows), inputs held over each step."""
    uav = PlantInstance(fmu, "check", parameters, inputs(0.0))
    try:
        steps = int(round(duration / h))
        rows = np.empty((steps + 1, len(OUT)))
        sample = np.empty(len(OUT))
        read = uav.output_reader(OUT, sample)  # bound once: no lookup by name per step
        read()
        rows[0] = sample
        for k in range(steps):
            uav.set(inputs(k * h))
            uav.step(h)
            read()
            rows[k + 1] = sample
        return rows
    finally:
        uav.close()


def _col(name: str) -> int:
    return OUT.index(name)


def check_model_description(fmu: ExtractedFMU) -> CheckResult:
    problems = validate_fmu(str(fmu.path))
    return CheckResult("modelDescription valid (FMPy validation)", not problems,
                       "no problems" if not problems else "; ".join(problems[:3]))


def check_lifecycle(fmu: ExtractedFMU) -> CheckResult:
    uav = PlantInstance(fmu, "lifecycle")
    try:
        for _ in range(5):
            uav.step(H)
        first = uav.get(OUT)
        uav.reset()
        for _ in range(5):
            uav.step(H)
        again = uav.get(OUT)
    finally:
        uav.close()
    same = np.array_equal(first, again)
    return CheckResult("instantiate / setup / step / reset / terminate", same,
                       "reset run repeats the first bit for bit" if same else "reset run differs")


def check_hover(fmu: ExtractedFMU) -> CheckResult:
    Y = simulate(fmu, lambda t: {}, 30.0)
    start = np.array([fmu.start[n] for n in ("x0", "y0", "z0")])
    drift = float(np.max(np.linalg.norm(Y[:, [_col("x"), _col("y"), _col("z")]] - start, axis=1)))
    hover = fmu.start["mass"] * fmu.start["gravity"] / 4
    forces = Y[-1, [_col(f"f{i}") for i in range(1, 5)]]
    dev = float(np.max(np.abs(forces - hover) / hover))
    ok = drift < 0.01 and dev < 0.01
    return CheckResult("hover holds position (30 s)", ok,
                       f"max drift {drift * 100:.2g} cm (< 1 cm), f_i within {dev * 100:.2g} % of m g / 4")


def check_lateral_step(fmu: ExtractedFMU) -> CheckResult:
    def cmd(t: float) -> dict[str, float]:
        return {"ax_cmd": 1.0 if 1.0 <= t < 4.0 else 0.0, "ay_cmd": 1.0 if t >= 4.0 else 0.0}

    Y = simulate(fmu, cmd, 7.0)
    t = np.arange(len(Y)) * H

    def accel(axis: str, t0: float) -> float:  # mean acceleration over [t0 - 0.05, t0 + 0.05]
        i0, i1 = int(round((t0 - 0.05) / H)), int(round((t0 + 0.05) / H))
        return float((Y[i1, _col(axis)] - Y[i0, _col(axis)]) / (t[i1] - t[i0]))

    ax, ay = accel("vx", 2.0), accel("vy", 5.0)
    tilt = float(np.degrees(np.max(np.abs(Y[:, [_col("roll"), _col("pitch")]]))))
    ok = abs(ax - 1) < 0.1 and abs(ay - 1) < 0.1 and tilt < 5.0
    return CheckResult("lateral acceleration steps tracked, body level", ok,
                       f"ax = {ax:.3f}, ay = {ay:.3f} m/s^2 1 s after the steps (1 +- 0.1); "
                       f"max |roll|, |pitch| {tilt:.2f} deg (< 5)")


def check_saturation(fmu: ExtractedFMU) -> CheckResult:
    worst_f, worst_tau, finite = [np.inf, -np.inf], [np.inf, -np.inf], True
    cases = [(50, 0, 1), (0, -50, 1), (-50, 50, 1), (50, 50, 30), (0, 0, -20)]
    for ax, ay, z in cases:
        Y = simulate(fmu, lambda t, ax=ax, ay=ay, z=z: {"ax_cmd": ax, "ay_cmd": ay, "z_ref": z}, 3.0)
        f = Y[:, [_col(f"f{i}") for i in range(1, 5)]]
        tau = Y[:, [_col(f"tau{i}") for i in range(1, 5)]]
        finite &= bool(np.all(np.isfinite(Y)))
        worst_f = [min(worst_f[0], f.min()), max(worst_f[1], f.max())]
        worst_tau = [min(worst_tau[0], tau.min()), max(worst_tau[1], tau.max())]
    lo_f, hi_f, tmax = fmu.start["f_min"], fmu.start["f_max"], fmu.start["tau_max"]
    ok = finite and lo_f <= worst_f[0] and worst_f[1] <= hi_f and -tmax <= worst_tau[0] and worst_tau[1] <= tmax
    return CheckResult("saturations hold under extreme commands", ok,
                       f"f in [{worst_f[0]:.3f}, {worst_f[1]:.3f}] N, tau in [{worst_tau[0]:.3f}, "
                       f"{worst_tau[1]:.3f}] N.m over {len(cases)} commands up to 50 m/s^2; "
                       f"{'no NaN' if finite else 'NON-FINITE values'}")


def check_independent_instances(fmu: ExtractedFMU) -> CheckResult:
    def solo(params: dict[str, float], ax: float) -> np.ndarray:
        return simulate(fmu, lambda t: {"ax_cmd": ax}, 1.0, parameters=params)

    pa, pb = {"mass": 2.5, "x0": 0.0}, {"mass": 3.0, "x0": 5.0}
    a_alone, b_alone = solo(pa, 1.0), solo(pb, -1.0)
    a = PlantInstance(fmu, "a", pa, {"ax_cmd": 1.0})
    b = PlantInstance(fmu, "b", pb, {"ax_cmd": -1.0})
    try:
        ya, yb = [a.get(OUT)], [b.get(OUT)]
        for _ in range(100):
            a.step(H)
            b.step(H)
            ya.append(a.get(OUT))
            yb.append(b.get(OUT))
    finally:
        a.close()
        b.close()
    ok = np.array_equal(np.array(ya), a_alone) and np.array_equal(np.array(yb), b_alone)
    return CheckResult("two instances independent", ok,
                       "interleaved instances equal their solo runs bit for bit" if ok else "instances interfere")


def check_deterministic(fmu: ExtractedFMU) -> CheckResult:
    def cmd(t: float) -> dict[str, float]:
        return {"ax_cmd": math.sin(t), "ay_cmd": math.cos(2 * t), "yaw_ref": 0.2 * t}

    same = np.array_equal(simulate(fmu, cmd, 2.0), simulate(fmu, cmd, 2.0))
    return CheckResult("deterministic", same, "same inputs, identical outputs" if same else "outputs differ")


def check_matches_model(fmu: ExtractedFMU) -> CheckResult:
    """The FMU against the Python-side CasADi model (the same functions, interpreted)."""
    worst = 0.0
    for h in (H, 0.0105):  # 0.0105 s is not a multiple of the 1 ms inner step
        n = int(round(1.5 / h))
        t = np.arange(n) * h
        U = np.column_stack([np.where(t > 0.3, 1.0, 0.0), np.where(t > 0.8, -0.5, 0.0),
                             np.where(t > 1.0, 0.3, 0.0), 1.0 + 0.2 * (t > 0.5), 0.1 * t,
                             np.where(t > 0.4, 3.0, 0.0), np.where(t > 0.6, -2.0, 0.0), 0.5 * (t > 0.9),
                             np.where(t > 0.2, 0.4, 0.0), np.where(t > 0.7, -0.3, 0.0), 0.2 * (t > 1.1)])
        ref = reference_run(parameter_vector(), U, h)
        Y = simulate(fmu, lambda tk, U=U, h=h: dict(zip(IN, U[min(int(round(tk / h)), n - 1)])), n * h, h=h)
        worst = max(worst, float(np.max(np.abs(Y - ref))))
    return CheckResult("trajectory equals the CasADi model", worst <= 1e-9,
                       f"max |FMU - model| = {worst:.2g} (<= 1e-9), steps of 10 ms and 10.5 ms")


def check_wind_and_disturbance(fmu: ExtractedFMU) -> CheckResult:
    """A steady wind and an external disturbance against their linear prediction.

    The inner loop compensates the drag of the ground velocity, ``c_d v``; the airframe feels
    ``c_d (v - w)``. So a wind w adds ``(c_d / m) w`` to the realised horizontal acceleration, and
    a disturbance d adds d: from rest, the acceleration is ``a_cmd + (c_d / m) w + d`` at once, and
    a command ``-(c_d / m) w - d`` cancels both (after the inner loop's short lag the velocity
    stays constant). Vertically the altitude PID's integral takes them out: the altitude returns
    to z_ref."""
    m, c_d = fmu.start["mass"], fmu.start["drag"]
    wind, dist = (3.0, -2.0, 0.0), (0.4, 0.3, 0.5)
    pushed = {"wind_x": wind[0], "wind_y": wind[1], "wind_z": wind[2],
              "dist_ax": dist[0], "dist_ay": dist[1], "dist_az": dist[2]}
    predicted = [c_d / m * w + d for w, d in zip(wind[:2], dist[:2], strict=True)]
    Y = simulate(fmu, lambda t: pushed, 0.3)
    i0, i1 = int(round(0.1 / H)), int(round(0.3 / H))  # the mean acceleration over [0.1, 0.3] s
    measured = [float((Y[i1, _col(v)] - Y[i0, _col(v)]) / (0.2)) for v in ("vx", "vy")]
    Y = simulate(fmu, lambda t: {**pushed, "ax_cmd": -predicted[0], "ay_cmd": -predicted[1]}, 20.0)
    k5 = int(round(5.0 / H))  # the residual acceleration over [5, 20] s, after the transient
    residual = float(np.max(np.abs(Y[-1, [_col("vx"), _col("vy")]] - Y[k5, [_col("vx"), _col("vy")]]) / 15.0))
    z_error = float(abs(Y[-1, _col("z")] - fmu.start["z0"]))
    error = max(abs(a - b) for a, b in zip(measured, predicted, strict=True))
    ok = error < 0.05 * max(map(abs, predicted)) and residual < 1e-3 and z_error < 0.01
    return CheckResult(
        "wind and disturbance act as predicted", ok,
        f"wind {wind[0]:g}, {wind[1]:g} m/s and disturbance {dist[0]:g}, {dist[1]:g} m/s^2: acceleration "
        f"{measured[0]:.3f}, {measured[1]:.3f} m/s^2 against (c_d/m) w + d = {predicted[0]:.3f}, "
        f"{predicted[1]:.3f} (within 5 %); cancelled by the command: residual acceleration {residual:.1g} "
        f"m/s^2 over 5-20 s (< 0.001); with wind_z 0 and dist_az {dist[2]:g} m/s^2 the altitude is back within "
        f"{z_error * 100:.2g} cm (< 1 cm) of z_ref")


def check_acceleration_tracking(fmu: ExtractedFMU, parameters: dict[str, float] | None = None,
                                frequencies: tuple[float, ...] = FREQUENCIES) -> CheckResult:
    """Describing function of ax_cmd -> a_x and ay_cmd -> a_y (plant.frequency_response),
    against :data:`uavform.plant.frequency_response.TARGETS`, with the FMU's defaults or ``parameters``."""
    points = describing_function(fmu, parameters=parameters, frequencies=frequencies)
    at_crossover = [p for p in points if p.omega == TARGETS.lag_omega]
    worst_lag = max(p.lag_deg for p in at_crossover)
    gain_lo, gain_hi = min(p.gain for p in points), max(p.gain for p in points)
    residual = max(p.residual for p in points)
    ok = (worst_lag <= TARGETS.max_lag_deg and TARGETS.gain_min <= gain_lo and gain_hi <= TARGETS.gain_max
          and residual <= TARGETS.max_residual)
    amplitudes = sorted({p.amplitude for p in points})
    omegas = sorted({p.omega for p in points})
    return CheckResult(
        "acceleration tracking fast enough (describing function)", ok,
        f"lag at {TARGETS.lag_omega:g} rad/s <= {worst_lag:.1f} deg (<= {TARGETS.max_lag_deg:g}); gain in "
        f"[{gain_lo:.3f}, {gain_hi:.3f}] (within [{TARGETS.gain_min:g}, {TARGETS.gain_max:g}]) over "
        f"{omegas[0]:g}-{omegas[-1]:g} rad/s; no limit cycle (acceleration std after the command "
        f"{residual:.1g} m/s^2 <= {TARGETS.max_residual:g}); x and y, amplitudes "
        f"{', '.join(f'{a:g}' for a in amplitudes)} m/s^2")


def check_rejects_bad_parameter(fmu: ExtractedFMU) -> CheckResult:
    try:
        PlantInstance(fmu, "bad", {"mass": -1.0}).close()
    except PlantError as exc:
        message = str(exc)
        ok = "mass" in message
        # The FMU keeps working for a correct instance afterwards.
        PlantInstance(fmu, "good", {"mass": 2.5}).close()
        return CheckResult("out-of-range parameter rejected", ok, f"fmi2Error: {message}")
    return CheckResult("out-of-range parameter rejected", False, "mass = -1 was accepted")


CHECKS: tuple[Callable[[ExtractedFMU], CheckResult], ...] = (
    check_model_description,
    check_lifecycle,
    check_hover,
    check_lateral_step,
    check_saturation,
    check_independent_instances,
    check_deterministic,
    check_matches_model,
    check_wind_and_disturbance,
    check_acceleration_tracking,
    check_rejects_bad_parameter,
)


def run_checks(fmu: ExtractedFMU) -> list[CheckResult]:
    """Run every check; a check that raises counts as failed with the error as its detail."""
    results = []
    for check in CHECKS:
        try:
            results.append(check(fmu))
        except Exception as exc:  # noqa: BLE001 - reported as a failed check
            name = (check.__doc__ or check.__name__).strip().splitlines()[0]
            results.append(CheckResult(check.__name__.removeprefix("check_").replace("_", " "), False,
                                       f"{type(exc).__name__}: {exc}"))
            log.debug("check %s raised", name, exc_info=True)
    return results
