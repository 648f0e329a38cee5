"""One co-simulation run of a scenario, from gains to a complete run directory.

``run_scenario`` designs (or takes) the gains, builds the plant FMU (cached), flies the
formation with :func:`uavform.orchestrator.cosim.master.fly` over the MAVLink network, and writes the run
directory (:mod:`uavform.orchestrator.runs.files`): ``trajectories.csv``, ``leaders.csv``,
``comms.csv``, ``latencies.csv``, ``nodes.csv``, ``summary.csv``, ``run.json``, the figures, and
two kinds of MAVLink telemetry logs: ``tlogs/<node>.tlog``, what each receiving node of the formation's
network received (:class:`uavform.comms.network.CommsNetwork`), and ``gcs.tlog``, the
ground-station stream of every UAV (:mod:`uavform.comms.ground_station`; the same packets go
live to ``--mavlink-out``).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavform.comms.ground_station import GeoOrigin, GroundStationStream, PacketSink
from uavform.comms.network import CommsNetwork
from uavform.comms.tlog import TlogWriter
from uavform.controller.law import FormationPlan
from uavform.orchestrator.cosim.columns import LEADER_COLUMNS
from uavform.orchestrator.cosim.gains import DesignedGains, flight_gains
from uavform.orchestrator.cosim.live import MavlinkMirror, WallClockPacer
from uavform.orchestrator.cosim.master import fly
from uavform.orchestrator.cosim.phases import PhaseTimer
from uavform.orchestrator.runs.csv_files import CsvStreamWriter, TrajectoryWriter, latency_table
from uavform.orchestrator.runs.directory import RunDirectory
from uavform.orchestrator.runs.metadata import plain_data
from uavform.orchestrator.runs.provenance import source_revision, versions
from uavform.orchestrator.runs.signals import deferred
from uavform.orchestrator.runs.statistics import Limits, StreamingSummary
from uavform.orchestrator.runs.verdict import Criterion, Verdict, verdict
from uavform.orchestrator.scenario import Scenario
from uavform.plant.fmu_build import build_fmu, cached_fmu, fmu_sha256
from uavform.plant.fmu_runner import ExtractedFMU
from uavform.plant.tiltrotor_fmu import tiltrotor_spec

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


#: The files of a run directory that :func:`run_scenario` can leave out (``keep``); ``run.json``
#: and ``summary.csv`` are always written. ``TiltRotorUAV.fmu`` is the copy of the plant flown.
RUN_FILES: tuple[str, ...] = ("trajectories.csv", "leaders.csv", "comms.csv", "latencies.csv", "nodes.csv", "tlogs", "gcs.tlog",
                              "TiltRotorUAV.fmu")


#: The phase of ``timings_seconds`` that is spent inside the flight: the log rows folded into the
#: summary and streamed to ``trajectories.csv`` as the flight goes (part of ``flight_wall_seconds``;
#: results work, not co-simulation: ``benchmarks/command.py`` counts it as overhead).
STREAMED_PHASE = "results_streamed"


def run_scenario(scenario: Scenario, out_root: Path, *, progress: bool = False, realtime: bool = False,
                 mavlink_out: tuple[str, int] | None = None, keep_partial: bool = False,
                 designed: DesignedGains | None = None, figures: bool = True,
                 keep: Iterable[str] = RUN_FILES, name: str | None = None, fmu: Path | None = None) -> RunOutcome:
    """Fly ``scenario`` and write a new run directory under ``out_root``.

    ``realtime``: pace the flight to the wall clock; ``mavlink_out``: (host, port) receiving the
    ground-station stream live (the packets of ``gcs.tlog``); ``keep_partial``: keep (only
    report) stale partial run directories of processes that are gone, instead of removing them.
    For sweeps: ``designed``: the gains as designed (:func:`design_gains`, computed once for
    many runs; ``gain_scale`` is applied here); ``figures``: draw the PNGs; ``keep``: which of
    :data:`RUN_FILES` to write; ``name``: the run directory's name (default
    ``<scenario>-seed<seed>``); ``fmu``: the plant FMU to fly (default: from the build cache,
    copied into the run directory if ``keep`` has it). The summary and the verdict are computed
    from every step of the flight, whatever ``run.log_rate`` and ``keep``.

    Nothing a flight produced is ever deleted. The flight streams its log into
    ``<out_root>/.<name>.partial``; once it has ended (completed, diverged or interrupted) the
    trajectory and ``run.json`` are made safe and the directory is renamed into place, and only
    then are the other files written, each atomically. An interrupt (Ctrl-C, SIGTERM) during
    that writing stops it; ``run.json``'s ``files_missing`` names what was not written, and the
    outcome's ``files_missing`` too. Before the flight starts (FMU build, network set-up) an
    error or an interrupt removes the partial directory: nothing was flown.
    """
    keep = frozenset(keep)
    if unknown := sorted(keep - set(RUN_FILES)):
        raise ValueError(f"keep: unknown run files {unknown} (allowed: {', '.join(RUN_FILES)})")
    if figures and not {"trajectories.csv", "leaders.csv"} <= keep:
        raise ValueError("figures need trajectories.csv and leaders.csv in keep")
    graph = scenario.graph
    timings = PhaseTimer()
    run_dir = RunDirectory(out_root, name or f"{scenario.name}-seed{scenario.seed}", keep_partial=keep_partial)
    try:
        with timings("synthesis"):
            Kr, Kc, gains_info = flight_gains(scenario, graph, designed)
        with timings("fmu"):
            if fmu is not None:
                fmu_path = Path(fmu)
            elif "TiltRotorUAV.fmu" in keep:
                fmu_path = build_fmu(tiltrotor_spec(), run_dir.path / "TiltRotorUAV.fmu")
            else:
                fmu_path = cached_fmu(tiltrotor_spec())
        with timings("network"):
            network = CommsNetwork(**scenario.network_kwargs(),
                                   tlog_dir=run_dir.path / "tlogs" if "tlogs" in keep else None)
    except BaseException:
        run_dir.abandon()
        raise
    plan = scenario.formation
    n = scenario.formation.dimension
    sat = scenario.saturation
    plant_parameters = scenario.plant_parameters()
    criterion = Criterion.of(scenario.run)
    statistics = StreamingSummary(dimension=n, criterion=criterion,
                                  limits=Limits(force=sat.propeller_force, tilt=plant_parameters["tilt_ref_limit"]))
    writer = TrajectoryWriter(run_dir.path / "trajectories.csv") if "trajectories.csv" in keep else None
    every = scenario.run.log_every
    steps_seen = [0]
    n_uavs = graph.N

    def log_sink(rows: np.ndarray) -> None:  # whole steps' rows (steps * UAVs, LOG_COLUMNS)
        with timings(STREAMED_PHASE):
            statistics(rows)
            steps = len(rows) // n_uavs
            if writer is not None:
                logged = (steps_seen[0] + np.arange(steps)) % every == 0  # every ``every``-th step from t = 0
                writer(rows if every == 1 else rows.reshape(steps, n_uavs, -1)[logged].reshape(-1, rows.shape[1]))
            steps_seen[0] += steps

    bar = None
    ground = None
    flight, records, flight_wall = None, None, float("nan")
    try:
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=int(round(scenario.run.duration / scenario.run.step)), unit="step",
                       desc=f"{scenario.name}", leave=False)
        pacer = WallClockPacer() if realtime else None
        with timings("network"):
            if "gcs.tlog" in keep or mavlink_out:
                ground = open_ground_station(run_dir.path / "gcs.tlog" if "gcs.tlog" in keep else None,
                                             range(1, graph.N + 1), mavlink_out, origin=scenario.origin)

        def after_step(t: float) -> None:
            if bar is not None:
                bar.update(1)
            if pacer is not None:
                pacer(t + scenario.run.step)

        entered = time.perf_counter()
        with ExtractedFMU(fmu_path) as plant_fmu, network as net:
            started = time.perf_counter()
            timings.add("network", started - entered)  # FMU extraction, sockets bound
            flight = fly(plant_fmu, graph, Kr, Kc, plan, net, scenario.initial_positions(),
                         duration=scenario.run.duration, step=scenario.run.step,
                         altitude=scenario.run.altitude, plant_parameters=plant_parameters,
                         max_distance=scenario.run.max_distance, on_step=after_step,
                         mirror=ground.publish if ground is not None else None, log_sink=log_sink,
                         compensation=scenario.controller.compensation)
            flight_wall = time.perf_counter() - started
            with timings("records"):
                records = net.records()
            left = time.perf_counter()
        timings.add("network", time.perf_counter() - left)  # FMU instances freed, sockets closed
    except BaseException:
        if flight is None:  # failed or interrupted before the flight loop ran: nothing to keep
            if writer is not None:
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

    timings.start("metadata")
    meta: dict[str, Any] = {
        "scenario": plain_data(scenario),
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
        "timings_seconds": timings.seconds,
    }
    omitted = [f for f in RUN_FILES if f not in keep] + ([] if figures else ["figures"])
    if omitted:
        meta["files_omitted"] = omitted
    pending = [f for f in ("leaders.csv", "comms.csv", "latencies.csv", "nodes.csv", "summary.csv", "figures")
               if f in keep or f == "summary.csv" or (f == "figures" and figures)]
    timings.stop()
    with deferred():  # the flight's data is safe before anything else is attempted
        with timings("trajectories.csv"):
            if writer is not None:
                writer.close()
        with timings("run.json"):
            run_dir.write_json("run.json", {**meta, "files_missing": pending})
            path = run_dir.finish()
    summary, judged = None, None
    try:
        if records is None:
            raise KeyboardInterrupt("the network's records were lost to an interrupt")
        timings.start("records")
        link_rows = records.link_rows()
        if "leaders.csv" in pending:
            timings.start("leaders.csv")
            _write_leaders(path / "leaders.csv", plan, n, scenario.run.altitude, scenario.run.step,
                           flight.steps_logged, every)
            pending.remove("leaders.csv")
        if "comms.csv" in pending:
            timings.start("comms.csv")
            run_dir.write_csv("comms.csv", pd.DataFrame(link_rows))
            pending.remove("comms.csv")
        if "latencies.csv" in pending:
            timings.start("latencies.csv")
            run_dir.write_csv("latencies.csv", latency_table(records.latency_rows()))
            pending.remove("latencies.csv")
        if "nodes.csv" in pending:
            timings.start("nodes.csv")
            run_dir.write_csv("nodes.csv", pd.DataFrame(records.node_rows()))
            pending.remove("nodes.csv")
        timings.start("summary.csv")
        summary = statistics.table(link_rows, completed=flight.status == "completed")
        judged = verdict(summary, flight.status, flight.message, criterion)
        run_dir.write_csv("summary.csv", summary)
        pending.remove("summary.csv")
        meta["verdict"] = judged.as_dict()
        if "figures" in pending:
            timings.start("matplotlib")
            from uavform.orchestrator.runs.figures import plot_run  # matplotlib only when drawing

            timings.start("figures")
            plot_run(path, dimension=n, force_limits=sat.propeller_force, torque_limits=sat.tilt_torque)
            pending.remove("figures")
        timings.stop()
    except KeyboardInterrupt:
        log.warning("%s: interrupted while writing the results; not written: %s", path, ", ".join(pending))
    finally:
        with deferred():
            timings.stop()
            with timings("run.json"):
                run_dir.write_json("run.json", {**meta, "timings_seconds": timings.seconds, "files_missing": pending})
    log.info("%s: %s", scenario.name, judged.reason or "converged" if judged else "results incomplete")
    return RunOutcome(path, flight.status, flight.message, summary, judged, tuple(pending))


def open_ground_station(path: Path | None, uav_ids: Iterable[int], mavlink_out: tuple[str, int] | None,
                        origin: GeoOrigin) -> GroundStationStream:
    """The ground-station stream of a run around ``origin``: to the new ``.tlog`` ``path`` (None:
    no file) and, with ``mavlink_out`` = (host, port), live to that UDP address, the same
    packets in the same order (:mod:`uavform.comms.ground_station`). ValueError for a bad
    destination."""
    sinks: list[PacketSink] = [MavlinkMirror(*mavlink_out)] if mavlink_out else []
    try:
        if path is not None:
            sinks.insert(0, TlogWriter(path))
        return GroundStationStream(uav_ids, sinks, origin=origin)
    except BaseException:
        for sink in sinks:
            sink.close()
        raise


def _write_leaders(path: Path, plan: FormationPlan, n: int, altitude: float, step: float, steps: int,
                   every: int = 1) -> None:
    """``leaders.csv``: every virtual leader's reference at the logged times ``k step`` (k of
    the ``steps`` flown, every ``every``-th; for n = 2 at the altitude reference, with no
    vertical speed), streamed."""
    writer = CsvStreamWriter(path, LEADER_COLUMNS, ("leader",))
    try:
        for number, leader in enumerate(plan.leaders, start=1):
            velocity = [*leader.velocity, 0.0][:3]  # n = 2: no vertical speed
            for first in range(0, steps, 10_000 * every):
                times = np.arange(first, min(first + 10_000 * every, steps), every) * step
                rows = np.empty((len(times), len(LEADER_COLUMNS)))
                rows[:, 0], rows[:, 1] = times, number
                rows[:, 2:2 + n] = leader.positions(times)
                rows[:, 2 + n:5] = altitude  # n = 2: at the altitude reference
                rows[:, 5:8] = velocity
                writer(rows)
    except BaseException:
        writer.discard()
        raise
    writer.close()

