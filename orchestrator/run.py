"""One co-simulation run of a scenario, from gains to a complete run directory.

``run_scenario`` designs (or takes) the gains, builds the plant FMU (cached), flies the
formation with :func:`orchestrator.master.fly` over the MAVLink network, and writes the run
directory (:mod:`orchestrator.results`): ``trajectories.csv``, ``leaders.csv``,
``comms.csv``, ``nodes.csv``, ``summary.csv``, ``run.json``, ``comms.tlog`` and the figures.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import logging
import platform
import time
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comms.network import CommsNetwork
from controller.certificate import PAPER_KC, PAPER_KR
from controller.graph import CommGraph
from controller.synthesis import synthesize
from orchestrator.live import MavlinkMirror, WallClockPacer
from orchestrator.master import fly
from orchestrator.plots import plot_run
from orchestrator.results import Criterion, Limits, RunDirectory, Verdict, summary_table, trajectories_frame, verdict
from orchestrator.scenario import Scenario
from plant.fmu_build import build_fmu, fmu_sha256
from plant.fmu_runner import ExtractedFMU
from plant.tiltrotor_fmu import tiltrotor_spec

__all__ = ["RunOutcome", "flight_gains", "run_scenario"]

log = logging.getLogger(__name__)

PACKAGES = ("numpy", "scipy", "pandas", "casadi", "fmpy", "pymavlink", "clarabel", "matplotlib")


@dataclass(frozen=True)
class RunOutcome:
    """Where the run went, how the flight ended (``completed``, ``diverged``, ``interrupted``),
    its summary and its verdict (converged or not, and why)."""

    path: Path
    status: str
    message: str
    summary: pd.DataFrame
    verdict: Verdict

    @property
    def line(self) -> str:
        """One line: ``completed, converged: <path>`` or ``<status>, NOT converged (<reason>): <path>``."""
        judged = "converged" if self.verdict.converged else f"NOT converged ({self.verdict.reason})"
        return f"{self.status}, {judged}: {self.path}"


def _plain(value: Any) -> Any:
    """JSON-ready form of scenario values; the signing key is never written in clear."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, bytes):
        return {"sha256": hashlib.sha256(value).hexdigest()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, Path):
        return str(value)
    return value


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in ("uavform", *PACKAGES):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def flight_gains(scenario: Scenario, graph: CommGraph) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """``(Kr, Kc, info)`` the UAVs fly with: synthesized (or the paper's), times ``gain_scale``."""
    if scenario.synthesis.gains == "paper":
        Kr, Kc, info = PAPER_KR, PAPER_KC, {"source": "paper, Eqs. 25-26"}
    else:
        result = synthesize(graph, scenario.design_weights(), solver=scenario.synthesis.solver,
                            max_gamma=scenario.synthesis.max_gamma)
        Kr, Kc = result.Kr, result.Kc
        info = {"source": "synthesized", "mu": result.mu, "gamma": result.gamma,
                "backend": result.solver, "fallback_reason": result.fallback_reason,
                "certificate": result.certificate.as_dict()}
    scale = scenario.synthesis.gain_scale
    return scale * np.asarray(Kr), scale * np.asarray(Kc), {**info, "gain_scale": scale}


def run_scenario(scenario: Scenario, out_root: Path, *, progress: bool = False, realtime: bool = False,
                 mavlink_out: tuple[str, int] | None = None) -> RunOutcome:
    """Fly ``scenario`` and write a new run directory under ``out_root``.

    ``realtime``: pace the flight to the wall clock; ``mavlink_out``: (host, port) receiving a
    live MAVLink mirror of the UAVs' states.
    """
    graph = scenario.comm_graph()
    Kr, Kc, gains_info = flight_gains(scenario, graph)
    plan = scenario.formation_plan()
    n = scenario.formation.dimension
    sat = scenario.saturation
    plant_parameters = scenario.plant_parameters()
    run_dir = RunDirectory(out_root, f"{scenario.name}-seed{scenario.seed}")
    try:
        fmu_path = build_fmu(tiltrotor_spec(), run_dir.path / "TiltRotorUAV.fmu")
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=int(round(scenario.run.duration / scenario.run.step)), unit="step",
                       desc=f"{scenario.name}", leave=False)
        pacer = WallClockPacer() if realtime else None
        mirror = MavlinkMirror(*mavlink_out, range(1, graph.N + 1)) if mavlink_out else None

        def after_step(t: float) -> None:
            if bar is not None:
                bar.update(1)
            if pacer is not None:
                pacer(t + scenario.run.step)

        with ExtractedFMU(fmu_path) as fmu, CommsNetwork(**scenario.network_kwargs(),
                                                          tlog_path=run_dir.path / "comms.tlog") as net:
            started = time.perf_counter()
            flight = fly(fmu, graph, Kr, Kc, plan, net, scenario.initial_positions(),
                         duration=scenario.run.duration, step=scenario.run.step,
                         altitude=scenario.run.altitude, plant_parameters=plant_parameters,
                         max_distance=scenario.run.max_distance, on_step=after_step,
                         mirror=mirror.publish if mirror is not None else None)
            flight_wall = time.perf_counter() - started
            records = net.records()
        if bar is not None:
            bar.close()
        if mirror is not None:
            mirror.close()
        traj = trajectories_frame(flight.array())
        run_dir.write_csv("trajectories.csv", traj)
        times = np.unique(traj["time"].to_numpy())
        leaders = []
        for number, leader in enumerate(plan.leaders, start=1):
            for t in times:
                p, v = leader.state(float(t))
                if n == 2:  # as published: at the altitude reference
                    p, v = (*p, scenario.run.altitude), (*v, 0.0)
                leaders.append({"time": t, "leader": number, "x": p[0], "y": p[1], "z": p[2],
                                "vx": v[0], "vy": v[1], "vz": v[2]})
        run_dir.write_csv("leaders.csv", pd.DataFrame(leaders))
        link_rows = records.link_rows()
        run_dir.write_csv("comms.csv", pd.DataFrame(link_rows))
        run_dir.write_csv("nodes.csv", pd.DataFrame(records.node_rows()))
        criterion = Criterion.of(scenario.run)
        summary = summary_table(traj, link_rows, dimension=n, criterion=criterion,
                                limits=Limits(force=sat.propeller_force,
                                              tilt=plant_parameters["tilt_ref_limit"]),
                                completed=flight.status == "completed")
        judged = verdict(summary, flight.status, flight.message, criterion)
        run_dir.write_csv("summary.csv", summary)
        plot_run(run_dir.path, dimension=n, force_limits=sat.propeller_force, torque_limits=sat.tilt_torque)
        run_dir.write_json("run.json", {
            "scenario": _plain(scenario),
            "seed": scenario.seed,
            "gains": {"Kr": np.asarray(Kr).tolist(), "Kc": np.asarray(Kc).tolist(), **gains_info},
            "fmu_sha256": fmu_sha256(fmu_path),
            "plant_parameters": plant_parameters,
            "initial_positions": {str(i): list(p) for i, p in scenario.initial_positions().items()},
            "signing_key_sha256": net.key_fingerprint,
            "status": flight.status,
            "verdict": judged.as_dict(),
            "mode": "realtime" if realtime else "lockstep",
            "flight_wall_seconds": flight_wall,
            "message": flight.message,
            "versions": _versions(),
        })
    except BaseException:
        run_dir.abandon()
        raise
    path = run_dir.finish()
    log.info("%s: %s", scenario.name, judged.reason or "converged")
    return RunOutcome(path, flight.status, flight.message, summary, judged)
