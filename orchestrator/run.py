"""One co-simulation run of a scenario, from gains to a complete run directory.

``run_scenario`` designs (or takes) the gains, builds the plant FMU (cached), flies the
formation with :func:`uavform.orchestrator.master.fly` over the MAVLink network, and writes the run
directory (:mod:`uavform.orchestrator.results`): ``trajectories.csv``, ``leaders.csv``,
``comms.csv``, ``latencies.csv``, ``nodes.csv``, ``summary.csv``, ``run.json``, the figures, and
two kinds of MAVLink telemetry logs: ``tlogs/<node>.tlog``, what each receiving node of the formation's
network received (:class:`uavform.comms.network.CommsNetwork`), and ``gcs.tlog``, the
ground-station stream of every UAV (:mod:`uavform.comms.ground_station`; the same packets go
live to ``--mavlink-out``).
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import logging
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavform.comms.ground_station import GeoOrigin, GroundStationStream, PacketSink
from uavform.comms.network import CommsNetwork
from uavform.comms.tlog import TlogWriter
from uavform.controller.paper_gains import PAPER_KC, PAPER_KR
from uavform.controller.graph import CommGraph
from uavform.controller.law import FormationPlan
from uavform.controller.synthesis import synthesize
from uavform.orchestrator.columns import LEADER_COLUMNS
from uavform.orchestrator.live import MavlinkMirror, WallClockPacer
from uavform.orchestrator.master import fly
from uavform.orchestrator.plots import plot_run
from uavform.orchestrator.provenance import source_revision, versions
from uavform.orchestrator.results import (
    Criterion,
    Limits,
    RunDirectory,
    CsvStreamWriter,
    TrajectoryWriter,
    Verdict,
    latency_table,
    read_trajectories,
    summary_table,
    verdict,
)
from uavform.orchestrator.signals import deferred
from uavform.orchestrator.scenario import Scenario
from uavform.plant.fmu_build import build_fmu, fmu_sha256
from uavform.plant.fmu_runner import ExtractedFMU
from uavform.plant.tiltrotor_fmu import tiltrotor_spec

__all__ = ["RunOutcome", "flight_gains", "open_ground_station", "run_scenario"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunOutcome:
    """Where the run went, how the flight ended (``completed``, ``diverged``, ``interrupted``),
    its summary and its verdict (converged or not, and why)."""

    path: Path
    status: str
    message: str
    summary: pd.DataFrame | None
    verdict: Verdict | None
    files_missing: tuple[str, ...] = ()

    @property
    def line(self) -> str:
        """One line: ``completed, converged: <path>``, ``<status>, NOT converged (<reason>): <path>``
        or, when writing the results was interrupted, what is missing."""
        if self.verdict is None:
            return (f"{self.status}, results incomplete (interrupted while writing; missing: "
                    f"{', '.join(self.files_missing)}): {self.path}")
        judged = "converged" if self.verdict.converged else f"NOT converged ({self.verdict.reason})"
        missing = f" (interrupted while writing; missing: {', '.join(self.files_missing)})" if self.files_missing else ""
        return f"{self.status}, {judged}{missing}: {self.path}"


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
    if isinstance(value, CommGraph):  # as in the scenario file's [graph]
        return {"uavs": value.n_uavs, "theta": [int(t) for t in value.theta], "edges": _plain(value.edges)}
    return value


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
                 mavlink_out: tuple[str, int] | None = None, keep_partial: bool = False) -> RunOutcome:
    """Fly ``scenario`` and write a new run directory under ``out_root``.

    ``realtime``: pace the flight to the wall clock; ``mavlink_out``: (host, port) receiving the
    ground-station stream live (the packets of ``gcs.tlog``); ``keep_partial``: keep (only
    report) stale partial run directories of processes that are gone, instead of removing them.

    Nothing a flight produced is ever deleted. The flight streams its log into
    ``<out_root>/.<name>.partial``; once it has ended (completed, diverged or interrupted) the
    trajectory and ``run.json`` are made safe and the directory is renamed into place, and only
    then are the other files written, each atomically. An interrupt (Ctrl-C, SIGTERM) during
    that writing stops it; ``run.json``'s ``files_missing`` names what was not written, and the
    outcome's ``files_missing`` too. Before the flight starts (FMU build, network set-up) an
    error or an interrupt removes the partial directory: nothing was flown.
    """
    graph = scenario.graph
    run_dir = RunDirectory(out_root, f"{scenario.name}-seed{scenario.seed}", keep_partial=keep_partial)
    try:
        Kr, Kc, gains_info = flight_gains(scenario, graph)
        fmu_path = build_fmu(tiltrotor_spec(), run_dir.path / "TiltRotorUAV.fmu")
        network = CommsNetwork(**scenario.network_kwargs(), tlog_dir=run_dir.path / "tlogs")
    except BaseException:
        run_dir.abandon()
        raise
    plan = scenario.formation
    n = scenario.formation.dimension
    sat = scenario.saturation
    plant_parameters = scenario.plant_parameters()
    writer = TrajectoryWriter(run_dir.path / "trajectories.csv")
    bar = None
    ground = None
    flight, records, flight_wall = None, None, float("nan")
    try:
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=int(round(scenario.run.duration / scenario.run.step)), unit="step",
                       desc=f"{scenario.name}", leave=False)
        pacer = WallClockPacer() if realtime else None
        ground = open_ground_station(run_dir.path / "gcs.tlog", range(1, graph.N + 1), mavlink_out,
                                     origin=scenario.origin)

        def after_step(t: float) -> None:
            if bar is not None:
                bar.update(1)
            if pacer is not None:
                pacer(t + scenario.run.step)

        with ExtractedFMU(fmu_path) as fmu, network as net:
            started = time.perf_counter()
            flight = fly(fmu, graph, Kr, Kc, plan, net, scenario.initial_positions(),
                         duration=scenario.run.duration, step=scenario.run.step,
                         altitude=scenario.run.altitude, plant_parameters=plant_parameters,
                         max_distance=scenario.run.max_distance, on_step=after_step,
                         mirror=ground.publish, log_sink=writer,
                         compensation=scenario.controller.compensation)
            flight_wall = time.perf_counter() - started
            records = net.records()
    except BaseException:
        if flight is None:  # failed or interrupted before the flight loop ran: nothing to keep
            writer.discard()
            run_dir.abandon()
            raise
        # Interrupted just after the flight (taking the records, closing sockets and files):
        # what was flown is kept; what could not be taken is named missing below.
        log.warning("%s: interrupted after the flight; keeping it", scenario.name)
    finally:
        if bar is not None:
            bar.close()
        if ground is not None:
            ground.close()

    meta: dict[str, Any] = {
        "scenario": _plain(scenario),
        "seed": scenario.seed,
        "gains": {"Kr": np.asarray(Kr).tolist(), "Kc": np.asarray(Kc).tolist(), **gains_info},
        "fmu_sha256": fmu_sha256(fmu_path),
        "plant_parameters": plant_parameters,
        "initial_positions": {str(i): list(p) for i, p in scenario.initial_positions().items()},
        "signing_key_sha256": network.key_fingerprint,
        "os_losses": records.os_losses() if records is not None else None,  # None: not known
        "status": flight.status,
        "mode": "realtime" if realtime else "lockstep",
        "flight_wall_seconds": flight_wall,
        "message": flight.message,
        "versions": versions(),
        "git": source_revision(),
    }
    pending = ["leaders.csv", "comms.csv", "latencies.csv", "nodes.csv", "summary.csv", "figures"]
    with deferred():  # the flight's data is safe before anything else is attempted
        writer.close()
        run_dir.write_json("run.json", {**meta, "files_missing": pending})
        path = run_dir.finish()
    summary, judged = None, None
    try:
        if records is None:
            raise KeyboardInterrupt("the network's records were lost to an interrupt")
        link_rows = records.link_rows()
        _write_leaders(path / "leaders.csv", plan, n, scenario.run.altitude, scenario.run.step, flight.steps_logged)
        pending.remove("leaders.csv")
        run_dir.write_csv("comms.csv", pd.DataFrame(link_rows))
        pending.remove("comms.csv")
        run_dir.write_csv("latencies.csv", latency_table(records.latency_rows()))
        pending.remove("latencies.csv")
        run_dir.write_csv("nodes.csv", pd.DataFrame(records.node_rows()))
        pending.remove("nodes.csv")
        criterion = Criterion.of(scenario.run)
        t_end, chunks = read_trajectories(path / "trajectories.csv")
        summary = summary_table(chunks, link_rows, dimension=n, criterion=criterion, t_end=t_end,
                                limits=Limits(force=sat.propeller_force, tilt=plant_parameters["tilt_ref_limit"]),
                                completed=flight.status == "completed")
        judged = verdict(summary, flight.status, flight.message, criterion)
        run_dir.write_csv("summary.csv", summary)
        pending.remove("summary.csv")
        meta["verdict"] = judged.as_dict()
        plot_run(path, dimension=n, force_limits=sat.propeller_force, torque_limits=sat.tilt_torque)
        pending.remove("figures")
    except KeyboardInterrupt:
        log.warning("%s: interrupted while writing the results; not written: %s", path, ", ".join(pending))
    finally:
        with deferred():
            run_dir.write_json("run.json", {**meta, "files_missing": pending})
    log.info("%s: %s", scenario.name, judged.reason or "converged" if judged else "results incomplete")
    return RunOutcome(path, flight.status, flight.message, summary, judged, tuple(pending))


def open_ground_station(path: Path, uav_ids: Iterable[int], mavlink_out: tuple[str, int] | None,
                        origin: GeoOrigin) -> GroundStationStream:
    """The ground-station stream of a run around ``origin``: to the new ``.tlog`` ``path`` and,
    with ``mavlink_out`` = (host, port), live to that UDP address, the same packets in the
    same order (:mod:`uavform.comms.ground_station`). ValueError for a bad destination."""
    sinks: list[PacketSink] = [MavlinkMirror(*mavlink_out)] if mavlink_out else []
    try:
        sinks.insert(0, TlogWriter(path))
        return GroundStationStream(uav_ids, sinks, origin=origin)
    except BaseException:
        for sink in sinks:
            sink.close()
        raise


def _write_leaders(path: Path, plan: FormationPlan, n: int, altitude: float, step: float, steps: int) -> None:
    """``leaders.csv``: every virtual leader's reference at the logged times ``k step`` (for
    n = 2 at the altitude reference, with no vertical speed), streamed."""
    writer = CsvStreamWriter(path, LEADER_COLUMNS, ("leader",))
    try:
        for number, leader in enumerate(plan.leaders, start=1):
            for first in range(0, steps, 10_000):
                rows = []
                for k in range(first, min(first + 10_000, steps)):
                    t = k * step
                    p, v = leader.state(t)
                    if n == 2:
                        p, v = (*p, altitude), (*v, 0.0)
                    rows.append((t, number, *p, *v))
                writer(rows)
    except BaseException:
        writer.discard()
        raise
    writer.close()
