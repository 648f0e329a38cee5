"""The figures of docs/analysis.md, "Pre-flight check".

    python docs/experiments/preflight.py

Prints the pre-flight check (uavform.orchestrator.analysis.preflight) of the paper's scenario
(both gain sets, the bundled 3-D one, slowed inner loops with a delay: the default design, the
free one without the pole region and the published gains), its predicted settling
time against the settling times measured in flight at run.duration = 30, 45 and 60 s (seed 0,
synthesized gains: three real flights), and its wall time for the paper's six UAVs and for a
directed chain of 20 (the check alone, median of 20 calls after one warm-up call).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import pandas as pd

from uavform.orchestrator.analysis.preflight import preflight
from uavform.orchestrator.cosim.gains import flight_gains
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import load_scenario, resolve_scenario

REPEAT = 20


def chain_toml(n: int) -> str:
    """A directed chain of ``n`` UAVs behind one leader (UAV k receives UAV k - 1), 1.5 m apart."""
    edges = ",\n".join(f"  {{ receiver = {k}, sender = {k - 1}, weight = 1.0 }}" for k in range(2, n + 1))
    offsets = ",\n".join(f"  [{-1.5 * (k - 1)}, 0.0]" for k in range(1, n + 1))
    return (f'name = "chain{n}"\ndescription = "a directed chain of {n} UAVs"\n[graph]\nuavs = {n}\n'
            f'theta = [1{", 0" * (n - 1)}]\nedges = [\n{edges}\n]\n[formation]\ndimension = 2\n'
            f'groups = [{", ".join(["1"] * n)}]\noffsets = [\n{offsets}\n]\n[[leaders]]\nposition = [0.0, 0.0]\n'
            f'velocity = [1.0, 0.2]\n[run]\ninitial_spread = 1.0\n')


def ms(value: float | None) -> str:
    return "none" if value is None else f"{1e3 * value:.2f} ms"


def timed(scenario) -> tuple[object, float]:
    """The report and the median wall time (s) of the check, gains designed before."""
    Kr, Kc, _ = flight_gains(scenario)
    preflight(scenario, Kr, Kc)  # warm-up: imports, first calls
    times = []
    for _ in range(REPEAT):
        started = time.perf_counter()
        report = preflight(scenario, Kr, Kc)
        times.append(time.perf_counter() - started)
    return report, statistics.median(times)


def checks_table(chain: Path) -> None:
    print("| scenario | stable | delay margin (model) | largest delay | slowest mode | start error | "
          "predicted settling | verdict | warnings | wall time |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    cases = [("paper, synthesized", None, {}), ("paper, published", None, {"synthesis.gains": '"paper"'}),
             ("paper3d", resolve_scenario("paper3d"), {}),
             ("paper, tilt_ref_bandwidth 20, delay 20 ms", None,
              {"plant.tilt_ref_bandwidth": "20", "comms.default.delay": "0.02"}),
             ("paper, tilt_ref_bandwidth 20, free design, delay 10 ms", None,
              {"plant.tilt_ref_bandwidth": "20", "synthesis.max_frequency": "inf", "comms.default.delay": "0.01"}),
             ("paper, tilt_ref_bandwidth 20, free design, delay 20 ms", None,
              {"plant.tilt_ref_bandwidth": "20", "synthesis.max_frequency": "inf", "comms.default.delay": "0.02"}),
             ("paper, tilt_ref_bandwidth 20, published, delay 5 ms", None,
              {"plant.tilt_ref_bandwidth": "20", "synthesis.gains": '"paper"', "comms.default.delay": "0.005"}),
             ("paper, tilt_ref_bandwidth 20, published, delay 10 ms", None,
              {"plant.tilt_ref_bandwidth": "20", "synthesis.gains": '"paper"', "comms.default.delay": "0.01"}),
             ("paper, gain_scale -1", None, {"synthesis.gain_scale": "-1"}),
             ("paper, gain_scale 6", None, {"synthesis.gain_scale": "6"}),
             ("paper, run.duration 30", None, {"run.duration": "30"}),
             ("chain of 20, published gains", chain, {"synthesis.gains": '"paper"'}),
             # Theorem 1 alone: within the default pole region no design is found on this chain
             ("chain of 20, free design", chain, {"synthesis.max_frequency": "inf"})]
    for label, source, overrides in cases:
        report, seconds = timed(load_scenario(source, overrides))
        settle = report.predicted_settling_time
        print(f"| {label} | {report.stable} ({report.unstable_roots} roots) | {ms(report.delay_margin)} | "
              f"{ms(report.largest_delay)} | {report.spectral_abscissa:.4f} 1/s | {report.initial_error:.2f} m | "
              f"{'-' if settle is None else f'{settle:.1f} s'} | {'ok' if report.ok else 'refused'} | "
              f"{len(report.warnings)} | {1e3 * seconds:.1f} ms |")


def flights_table() -> None:
    print("\n| run.duration | duration warning | predicted settling | measured settling (per UAV) | verdict |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="uavform-preflight-") as tmp:
        for duration in (30, 45, 60):
            scenario = load_scenario(None, {"run.duration": str(duration)})
            outcome = run_scenario(scenario, Path(tmp), figures=False)
            summary = pd.read_csv(outcome.path / "summary.csv")
            settle = summary["settling_time"]
            measured = (f"{settle.min():.1f} to {settle.max():.1f} s" if settle.notna().all()
                        else f"{settle.notna().sum()} of {len(settle)} settled")
            Kr, Kc, _ = flight_gains(scenario)
            report = preflight(scenario, Kr, Kc)
            print(f"| {duration} s | {'yes' if report.warnings else 'no'} | {report.predicted_settling_time:.1f} s | "
                  f"{measured} | {'converged' if outcome.verdict.converged else 'NOT converged'} |")


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="uavform-chain-") as tmp:
        chain = Path(tmp) / "chain20.toml"
        chain.write_text(chain_toml(20))
        checks_table(chain)
    flights_table()


if __name__ == "__main__":
    main()
