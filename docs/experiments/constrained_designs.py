"""The constrained-design table of docs/synthesis.md: Theorem 1 with and without its default pole
region, on five graphs, judged on the plant and in flight.

    python docs/experiments/constrained_designs.py [--workers W] [--out DIR]

Graphs: the paper's; a bidirectional ring of 6 (uavform/scenarios/ring6.toml); the complete
graph of 6 (the paper's theta, groups and offsets); ten UAVs on a directed cycle with two leaders
(uavform/scenarios/formation10.toml); a directed chain of 20 behind one leader. Each is designed
unconstrained (``synthesis.max_frequency = inf``) and with the defaults (|lambda| <= 25 rad/s);
for each design: gamma and the depth weight of the design (docs/synthesis.md, "Deep graphs"),
the largest |lambda|, the gains' norm, the delay margin with the plant measured on the FMU
(``uavform margin --plant measured``), the pre-flight check's verdict (a refused design flies
anyway, with ``run.preflight = "warn"``) and a 60 s flight (verdict, saturation after 5 s,
settling time) through `run_scenario`.
"""

from __future__ import annotations

import argparse
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from uavform.orchestrator.scenario import PAPER_SCENARIO

GRAPHS = ("paper", "ring6", "complete6", "formation10", "chain20")


def _complete6(folder: Path) -> Path:
    text = PAPER_SCENARIO.read_text(encoding="utf-8")
    start, end = text.index("edges = ["), text.index("]\n", text.index("edges = [")) + 2
    edges = ", ".join(f"{{ receiver = {i}, sender = {j} }}" for i in range(1, 7) for j in range(1, 7) if i != j)
    path = folder / "complete6.toml"
    path.write_text(text[:start] + f"edges = [{edges}]\n" + text[end:].replace('name = "paper"', 'name = "complete6"'),
                    encoding="utf-8")
    return path


def _chain20(folder: Path) -> Path:
    n = 20
    edges = ", ".join(f"{{ receiver = {i}, sender = {i - 1} }}" for i in range(2, n + 1))
    offsets = ", ".join(f"[{-1.5 * (i - 1):.1f}, 0.0]" for i in range(1, n + 1))
    path = folder / "chain20.toml"
    path.write_text(f"""name = "chain20"
[graph]
uavs = {n}
theta = [1{", 0" * (n - 1)}]
edges = [{edges}]
[formation]
groups = [{", ".join(["1"] * n)}]
offsets = [{offsets}]
[[leaders]]
position = [0.0, 0.0]
velocity = [1.0, 0.2]
[run]
initial_spread = 1.0
""", encoding="utf-8")
    return path


def case(args: tuple[str, str, str, str]) -> dict:
    """One design of one graph: its figures, its measured-plant margin and its flight."""
    from uavform.controller.closed_loop import closed_loop
    from uavform.controller.constraints import pole_figures
    from uavform.orchestrator.analysis.margin_report import margin_report
    from uavform.orchestrator.cosim.gains import flight_gains
    from uavform.orchestrator.runs.run import run_scenario
    from uavform.orchestrator.scenario import load_scenario, resolve_scenario

    from uavform.orchestrator.analysis.preflight import preflight

    graph, source, variant, out = args
    overrides = {"synthesis.max_frequency": "inf"} if variant == "unconstrained" else {}
    # The pre-flight check is recorded in its own column; a design it refuses flies anyway
    # (run.preflight = "warn"), so that the table shows what the check spares the user.
    overrides["run.preflight"] = '"warn"'
    row = {"graph": graph, "variant": variant}
    try:
        scenario = load_scenario(resolve_scenario(source), overrides)
        Kr, Kc, info = flight_gains(scenario)
    except Exception as exc:  # noqa: BLE001 - a design that cannot be made is a row
        return {**row, "error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:120]}"}
    figures = pole_figures(closed_loop(scenario.graph, scenario.design_weights(), Kr, Kc).A, Kr, Kc)
    check = preflight(scenario, Kr, Kc)
    row["preflight"] = "passes" if check.ok else f"refuses: {check.refusal.removeprefix('pre-flight: ')}"
    row.update(gamma=info["gamma"], constrained=info.get("constrained"), depth_weight=info.get("depth_weight"), **figures,
               kr=[float(Kr[0, 0]), float(Kr[0, 2])], kc=[float(Kc[0, 0]), float(Kc[0, 2])])
    try:
        report = margin_report(scenario, ("measured",))
        row["delay_margin"] = report.margins[0].margin
    except Exception as exc:  # noqa: BLE001
        row["delay_margin"] = f"{type(exc).__name__}: {str(exc)[:80]}"
    outcome = run_scenario(scenario, Path(out) / f"{graph}-{variant}", figures=False)
    s = outcome.summary
    row.update(status=outcome.status, converged=outcome.verdict.converged, reason=outcome.verdict.reason[:90],
               saturation_after_5s=float(s["force_saturation_fraction_after_5s"].max()),
               tilt_saturation_after_5s=float(s["tilt_saturation_fraction_after_5s"].max()),
               settling=float(s["settling_time"].max()))
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="constrained-"))
    out.mkdir(parents=True, exist_ok=True)
    sources = {"paper": "paper", "ring6": "ring6", "complete6": str(_complete6(out)), "formation10": "formation10",
               "chain20": str(_chain20(out))}
    jobs = [(g, sources[g], v, str(out)) for g in GRAPHS for v in ("unconstrained", "default")]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(case, jobs))
    print("| graph | design | gamma (depth weight) | largest abs(lambda) (rad/s) | gain norm | Kr, Kc (p, v) |"
          " delay margin, measured plant | pre-flight check | 60 s flight | force / tilt saturation after 5 s |"
          " settling (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r:
            print(f"| {r['graph']} | {r['variant']} | {r['error']} | | | | | | | | |")
            continue
        margin = r["delay_margin"]
        margin = ("none (delay-independent)" if margin is None else f"{1e3 * margin:.1f} ms"
                  if isinstance(margin, float) else margin)
        flight = "converged" if r["converged"] else f"{r['status']}, not converged ({r['reason']})"
        print(f"| {r['graph']} | {r['variant']}{' (active)' if r['constrained'] else ''} | {r['gamma']:.3f} "
              f"({r['depth_weight']:g}) | "
              f"{r['max_frequency']:.1f} | {r['gain_norm']:.1f} | [{r['kr'][0]:.2f}, {r['kr'][1]:.1f}], "
              f"[{r['kc'][0]:.2f}, {r['kc'][1]:.1f}] | {margin} | {r['preflight']} | {flight} | {100 * r['saturation_after_5s']:.1f} % / "
              f"{100 * r['tilt_saturation_after_5s']:.1f} % | {r['settling']:.1f} |")


if __name__ == "__main__":
    main()
