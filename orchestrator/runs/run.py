"""One co-simulation run of a scenario, from gains to a complete run directory.

``run_scenario`` designs (or takes) the gains, builds the plant FMU (cached), flies the
formation with :func:`uavform.orchestrator.cosim.master.fly` over the MAVLink network, and writes the run
directory (:mod:`uavform.orchestrator.runs.files`): ``trajectories.csv``, ``leaders.csv``,
``comms.csv``, ``latencies.csv``, ``nodes.csv``, ``summary.csv``, ``datapackage.json`` (their
Table Schemas), ``run.json``, the figures, and two kinds of MAVLink telemetry logs:
``tlogs/<node>.tlog``, what each receiving node of the formation's network received
(:class:`uavform.comms.network.CommsNetwork`), and ``gcs.tlog``, the ground-station stream of
every UAV (:mod:`uavform.comms.ground_station`; the same packets go live to ``--mavlink-out``).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from uavform.comms.ground_station import GeoOrigin, GroundStationStream, PacketSink
from uavform.comms.network import CommsNetwork
from uavform.comms.records import CommsRecords
from uavform.comms.tlog import TlogWriter
from uavform.orchestrator.cosim.gains import DesignedGains, flight_gains
from uavform.orchestrator.cosim.live import MavlinkMirror, WallClockPacer
from uavform.orchestrator.cosim.master import FlightLog, fly
from uavform.orchestrator.cosim.phases import PhaseTimer
from uavform.orchestrator.runs.csv_files import TrajectoryWriter
from uavform.orchestrator.runs.directory import RunDirectory, RunWriteError, check_root, write_error_text
from uavform.orchestrator.runs.figure_formats import DEFAULT_FIGURE_FORMAT, checked_figure_format
from uavform.orchestrator.runs.files import FIGURES, RESULT_FILES, RUN_FILES, FlightOutput, result_file, written_after
from uavform.orchestrator.runs.metadata import plain_data
from uavform.orchestrator.runs.provenance import source_revision, versions
from uavform.orchestrator.runs.signals import deferred
from uavform.orchestrator.runs.statistics import Limits, StreamingSummary
from uavform.orchestrator.runs.verdict import Criterion, Verdict
from uavform.orchestrator.scenario import Scenario
from uavform.plant.fmu_build import build_fmu, cached_fmu, fmu_sha256
from uavform.plant.fmu_runner import ExtractedFMU
from uavform.plant.tiltrotor import acceleration_limits
from uavform.plant.tiltrotor_fmu import tiltrotor_spec

if TYPE_CHECKING:
    from uavform.orchestrator.analysis.preflight import PreflightReport
    from uavform.orchestrator.analysis.steady_offset import SteadyPrediction

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class RunOutcome:
    """Where the run went, how the flight ended (``completed``, ``diverged``, ``interrupted``),
    its summary and its verdict (converged or not, and why), and the warnings of its pre-flight
    check (:mod:`uavform.orchestrator.analysis.preflight`)."""

    path: Path
    status: str
    message: str
    summary: pd.DataFrame | None
    verdict: Verdict | None
    files_missing: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    write_error: str = ""

    @property
    def line(self) -> str:
        """One line: ``completed, converged: <path>``, ``completed, <category> (<reason>): <path>``,
        ``diverged (<reason>): <path>`` (:meth:`Verdict.line`) or, when writing the results was interrupted or failed (``write_error``: the first
        file that could not be written and why, e.g. ``trajectories.csv: No space left on
        device``), what is missing; the pre-flight warnings in brackets before the path."""
        warned = "".join(f" [{w}]" for w in self.warnings)
        why = f"write error: {self.write_error}" if self.write_error else "interrupted while writing"
        if self.verdict is None:
            return f"{self.status}, results incomplete ({why}; missing: {', '.join(self.files_missing)}){warned}: {self.path}"
        missing = f" ({why}; missing: {', '.join(self.files_missing)})" if self.files_missing else ""
        return f"{self.verdict.line(self.status)}{missing}{warned}: {self.path}"


#: The phase of ``timings_seconds`` that is spent inside the flight: the log rows folded into the
#: summary and streamed to ``trajectories.csv`` as the flight goes (part of ``flight_wall_seconds``;
#: results work, not co-simulation: ``benchmarks/command.py`` counts it as overhead).
STREAMED_PHASE = "results_streamed"


def run_scenario(scenario: Scenario, out_root: Path, *, progress: bool = False, realtime: bool = False,
                 mavlink_out: tuple[str, int] | None = None, keep_partial: bool = False,
                 designed: DesignedGains | None = None, figures: bool = True,
                 keep: Iterable[str] = RUN_FILES, name: str | None = None, fmu: Path | None = None,
                 preflight: PreflightReport | None = None,
                 figure_format: str = DEFAULT_FIGURE_FORMAT, unzip_in: Path | None = None) -> RunOutcome:
    """Fly ``scenario`` and write a new run directory under ``out_root``.

    ``realtime``: pace the flight to the wall clock; ``mavlink_out``: (host, port) receiving the
    ground-station stream live (the packets of ``gcs.tlog``); ``keep_partial``: keep (only
    report) stale partial run directories of processes that are gone, instead of removing them;
    ``figure_format``: the figures' format (png, pdf or svg; ValueError before anything is
    flown for another).
    For sweeps: ``designed``: the gains as designed (:func:`design_gains`, computed once for
    many runs; ``gain_scale`` is applied here); ``figures``: draw the figures; ``keep``: which of
    :data:`RUN_FILES` to write; ``name``: the run directory's name (default
    ``<scenario>-seed<seed>``); ``fmu``: the plant FMU to fly (default: from the build cache,
    copied into the run directory if ``keep`` has it); ``preflight``: the pre-flight check
    already made for this scenario and these gains (a sweep's; None: made here); ``unzip_in``:
    where the FMU is unzipped for the flight (default: the system's temporary directory; a Dask
    worker's task gives its own directory, which it cleans whatever happens). The summary
    and the verdict are computed from every step of the flight, whatever ``run.log_rate`` and
    ``keep``.

    The gains are designed and the pre-flight check made (``run.preflight``,
    :func:`uavform.orchestrator.analysis.preflight.checked_preflight`) before anything is
    written or bound: a refused run raises ``PreflightRefused`` and leaves no file.

    Nothing a flight produced is ever deleted. The flight streams its log into
    ``<out_root>/.<name>.partial``; once it has ended (completed, diverged or interrupted) the
    trajectory and ``run.json`` are made safe and the directory is renamed into place, and only
    then are the other files written, each atomically. An interrupt (Ctrl-C, SIGTERM) during
    that writing stops it; ``run.json``'s ``files_missing`` names what was not written, and the
    outcome's ``files_missing`` too. Before the flight starts (FMU build, network set-up) an
    error or an interrupt removes the partial directory: nothing was flown (a file that cannot
    be written then, the FMU copy on a full disk, raises :class:`RunWriteError`).

    A file that cannot be written (a full disk, an I/O error) never ends the run: a streamed
    file keeps what was written as ``<name>.partial`` (``trajectories.csv.partial``,
    ``tlogs/<node>.tlog.partial``) and the flight goes on (its summary is folded in from
    every step); a file written after it is left out and the next one tried. Each is named in
    ``files_missing`` and ``run.json``'s ``write_errors``; the outcome's ``write_error`` is the
    first one.
    """
    from uavform.orchestrator.analysis.preflight import auto_duration, checked_preflight

    keep = _checked_keep(keep, figures)
    figure_format = checked_figure_format(figure_format)
    check_root(out_root)  # a bad --out before the synthesis; RunDirectory below creates it
    timings = PhaseTimer()
    with timings("synthesis"):
        gains = flight_gains(scenario, designed=designed)
    with timings("preflight"):
        checked = checked_preflight(scenario, gains[0], gains[1], preflight)
        requested, scenario = scenario, auto_duration(scenario, gains[0], gains[1], checked)
    run_dir = RunDirectory(out_root, name or f"{scenario.name}-seed{scenario.seed}", keep_partial=keep_partial)
    setup = _prepare(scenario, run_dir, keep, gains, fmu, timings)
    flown = _fly(scenario, setup, run_dir, keep, timings, progress=progress, realtime=realtime,
                 mavlink_out=mavlink_out, unzip_in=unzip_in)
    meta = _metadata(scenario, setup, flown, realtime=realtime, timings=timings, keep=keep, figures=figures,
                     preflight=checked, requested=requested)
    pending = written_after(keep, figures)
    errors = _WriteErrors()
    path = _secure_flight(run_dir, flown.sink, meta, pending, timings, errors)
    out = _write_after_flight(scenario, run_dir, flown, meta, pending, timings, errors, figure_format,
                              _predicted(scenario, setup))
    judged = out.verdict if out is not None else None
    log.info("%s: %s", scenario.name, judged.reason or "converged" if judged else "results incomplete")
    return RunOutcome(path, flown.flight.status, flown.flight.message, out.summary if out is not None else None,
                      judged, tuple(errors.missing(pending)), checked.warnings if checked is not None else (),
                      errors.first)


def _predicted(scenario: Scenario, setup: _Setup) -> SteadyPrediction | None:
    """The steady offsets the model predicts for the flight (the verdict's), None when the loop
    has no unique steady state."""
    from uavform.orchestrator.analysis.steady_offset import steady_prediction

    try:
        return steady_prediction(scenario, setup.Kr, setup.Kc)
    except ValueError as exc:
        log.info("%s: no steady-offset prediction (%s)", scenario.name, exc)
        return None


def _checked_keep(keep: Iterable[str], figures: bool) -> frozenset[str]:
    """``keep`` as a set, each a name of :data:`RUN_FILES` (ValueError otherwise)."""
    keep = frozenset(keep)
    if unknown := sorted(keep - set(RUN_FILES)):
        raise ValueError(f"keep: unknown run files {unknown} (allowed: {', '.join(RUN_FILES)})")
    if figures and not {"trajectories.csv", "leaders.csv"} <= keep:
        raise ValueError("figures need trajectories.csv and leaders.csv in keep")
    return keep


@dataclass(frozen=True)
class _Setup:
    """What the flight needs, ready before it starts: the flight gains, the FMU and the network."""

    Kr: np.ndarray
    Kc: np.ndarray
    gains_info: dict[str, Any]
    fmu_path: Path
    network: CommsNetwork


def _prepare(scenario: Scenario, run_dir: RunDirectory, keep: frozenset[str], gains: DesignedGains,
             fmu: Path | None, timings: PhaseTimer) -> _Setup:
    """The flight ``gains`` with the FMU (the given one, a copy into the run directory, or the
    cached one) and the network (its tlogs into the run directory if kept). On any error or
    interrupt the partial run directory is removed: nothing was flown."""
    Kr, Kc, gains_info = gains
    try:
        with timings("fmu"):
            if fmu is not None:
                fmu_path = Path(fmu)
            elif "TiltRotorUAV.fmu" in keep:
                try:
                    fmu_path = build_fmu(tiltrotor_spec(), run_dir.path / "TiltRotorUAV.fmu")
                except OSError as exc:  # a full disk: nothing flown yet, nothing kept
                    raise RunWriteError(f"{run_dir.final}: cannot write TiltRotorUAV.fmu: {write_error_text(exc)}; "
                                        "nothing was flown") from None
            else:
                fmu_path = cached_fmu(tiltrotor_spec())
        with timings("network"):
            network = CommsNetwork(**scenario.network_kwargs(),
                                   tlog_dir=run_dir.path / "tlogs" if "tlogs" in keep else None)
    except BaseException:
        run_dir.abandon()
        raise
    return _Setup(Kr, Kc, gains_info, fmu_path, network)


class _WriteErrors:
    """The files of a run that could not be written (a full disk, an I/O error), in the order
    they failed: each a name of :data:`RUN_FILES` (or ``run.json``) and why."""

    def __init__(self) -> None:
        self.failed: dict[str, str] = {}

    def add(self, name: str, exc: OSError | str) -> None:
        why = exc if isinstance(exc, str) else write_error_text(exc)
        if name not in self.failed:
            log.info("%s: not written: %s", name, why)  # the CLI reports it, in one line
            self.failed[name] = why

    @property
    def first(self) -> str:
        """``<name>: <why>`` of the first file that failed ("" if none did)."""
        return next((f"{name}: {why}" for name, why in self.failed.items()), "")

    def texts(self) -> list[str]:
        """``run.json``'s ``write_errors``: ``<name>: <why>`` of each."""
        return [f"{name}: {why}" for name, why in self.failed.items()]

    def missing(self, pending: Iterable[str]) -> list[str]:
        """What a run lacks: the files that failed and the ``pending`` ones, in table order."""
        names = {*self.failed, *pending}
        order = [f.name for f in RESULT_FILES]
        return sorted(names, key=lambda n: order.index(n) if n in order else len(order))

    def into(self, meta: dict[str, Any], pending: Iterable[str]) -> dict[str, Any]:
        """``meta`` with ``files_missing`` (and ``write_errors`` when a file failed)."""
        missing = self.missing(pending)
        if "run.json" in missing:  # it is being written: what it lacks is the rest
            missing.remove("run.json")
        return {**meta, "files_missing": missing, **({"write_errors": self.texts()} if self.failed else {})}


def _streamed_failures(run_dir: RunDirectory, errors: _WriteErrors) -> None:
    """Name in ``errors`` the tlogs the flight could not write (kept as ``.tlog.partial`` by
    :class:`~uavform.comms.tlog.TlogWriter`)."""
    for name, pattern in (("tlogs", "tlogs/*.tlog.partial"), ("gcs.tlog", "gcs.tlog.partial")):
        partial = sorted(run_dir.path.glob(pattern))
        if partial:
            errors.add(name, f"kept incomplete as {', '.join(str(p.relative_to(run_dir.path)) for p in partial)}")


class _LogSink:
    """The master's ``log_sink``: every step's rows folded into the summary statistics, every
    ``run.log_every``-th step (from t = 0) streamed to ``trajectories.csv`` (``writer``; None:
    not kept). A write error (a full disk) stops the file, keeping what was written as
    ``trajectories.csv.partial`` (``failed``: why), and the flight goes on."""

    def __init__(self, scenario: Scenario, writer: TrajectoryWriter | None, timings: PhaseTimer) -> None:
        sat, plant_parameters = scenario.saturation, scenario.plant_parameters()
        self.statistics = StreamingSummary(
            dimension=scenario.formation.dimension, criterion=Criterion.of(scenario.run),
            limits=Limits(force=sat.propeller_force, tilt=plant_parameters["tilt_ref_limit"]))
        self.writer, self._timings = writer, timings
        self.failed: OSError | None = None
        self._every, self._uavs, self._steps_seen = scenario.run.log_every, scenario.graph.N, 0

    def __call__(self, rows: np.ndarray) -> None:
        """Take whole steps' rows (steps * UAVs, LOG_COLUMNS)."""
        with self._timings(STREAMED_PHASE):
            self.statistics(rows)
            steps = len(rows) // self._uavs
            if self.writer is not None and self.failed is None:
                every = self._every
                logged = (self._steps_seen + np.arange(steps)) % every == 0  # every ``every``-th step from t = 0
                try:
                    self.writer(rows if every == 1
                                else rows.reshape(steps, self._uavs, -1)[logged].reshape(-1, rows.shape[1]))
                except OSError as exc:
                    self.fail(exc)
            self._steps_seen += steps

    def fail(self, exc: OSError) -> None:
        """Stop ``trajectories.csv`` after the write error ``exc``, keeping what was written."""
        assert self.writer is not None
        self.failed = exc
        kept = self.writer.keep_partial()
        log.info("%s: %s; %s, the flight goes on", self.writer.path, write_error_text(exc),
                 f"kept what was written as {kept.name}" if kept else "nothing kept")


@dataclass(frozen=True)
class _Flown:
    """The flight as it ended: its result, the network's records (None if an interrupt took
    them), its wall time (s) and the sink of its log."""

    flight: FlightLog
    records: CommsRecords | None
    wall_seconds: float
    sink: _LogSink


def _fly(scenario: Scenario, setup: _Setup, run_dir: RunDirectory, keep: frozenset[str], timings: PhaseTimer, *,
         progress: bool, realtime: bool, mavlink_out: tuple[str, int] | None, unzip_in: Path | None) -> _Flown:
    """The flight (:func:`uavform.orchestrator.cosim.master.fly`), with its progress bar, its
    wall-clock pacer and its ground-station stream. An error or interrupt before the flight loop
    ran discards the partial run; one after it (taking the records, closing sockets and files)
    keeps what was flown."""
    sink = _LogSink(scenario, TrajectoryWriter(run_dir.path / "trajectories.csv") if "trajectories.csv" in keep
                    else None, timings)
    run = scenario.run
    bar, ground = None, None
    flight, records, flight_wall = None, None, float("nan")
    try:
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=int(round(run.duration / run.step)), unit="step", desc=f"{scenario.name}", leave=False)
        pacer = WallClockPacer() if realtime else None
        with timings("network"):
            if "gcs.tlog" in keep or mavlink_out:
                ground = open_ground_station(run_dir.path / "gcs.tlog" if "gcs.tlog" in keep else None,
                                             range(1, scenario.graph.N + 1), mavlink_out, origin=scenario.origin)

        def after_step(t: float) -> None:
            if bar is not None:
                bar.update(1)
            if pacer is not None:
                pacer(t + run.step)

        entered = time.perf_counter()
        with ExtractedFMU(setup.fmu_path, unzip_in) as plant_fmu, setup.network as net:
            started = time.perf_counter()
            timings.add("network", started - entered)  # FMU extraction, sockets bound
            flight = fly(plant_fmu, scenario.graph, setup.Kr, setup.Kc, scenario.formation, net,
                         scenario.initial_positions(), duration=run.duration, step=run.step,
                         altitude=run.altitude, plant_parameters=scenario.plant_parameters(),
                         uav_parameters=scenario.plant_uav,
                         max_distance=run.max_distance, on_step=after_step,
                         mirror=ground.publish if ground is not None else None, log_sink=sink,
                         compensation=scenario.controller.compensation, wind=scenario.wind.steady,
                         disturbances=scenario.disturbances, gusts=scenario.wind.gusts,
                         turbulence=scenario.wind.turbulence, seed=scenario.seed,
                         command_limit=acceleration_limits(scenario.plant_parameters(), scenario.formation.dimension),
                         weights=scenario.design_weights())
            flight_wall = time.perf_counter() - started
            with timings("records"):
                records = net.records()
            left = time.perf_counter()
        timings.add("network", time.perf_counter() - left)  # FMU instances freed, sockets closed
    except BaseException:
        if flight is None:  # failed or interrupted before the flight loop ran: nothing to keep
            if sink.writer is not None:
                sink.writer.discard()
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
    return _Flown(flight, records, flight_wall, sink)


def _metadata(scenario: Scenario, setup: _Setup, flown: _Flown, *, realtime: bool, timings: PhaseTimer,
              keep: frozenset[str], figures: bool, preflight: PreflightReport | None,
              requested: Scenario) -> dict[str, Any]:
    """``run.json`` as the flight left it (docs/results.md), before the verdict: ``scenario`` is
    the one flown, ``requested`` as given (they differ in ``run.duration = "auto"`` alone)."""
    with timings("metadata"):
        records = flown.records
        meta: dict[str, Any] = {
            "scenario": plain_data(requested),
            "seed": scenario.seed,
            "duration": {"seconds": scenario.run.duration, "auto": scenario.run.duration_auto},
            "gains": {"Kr": np.asarray(setup.Kr).tolist(), "Kc": np.asarray(setup.Kc).tolist(), **setup.gains_info},
            "fmu_sha256": fmu_sha256(setup.fmu_path),
            "plant_parameters": scenario.plant_parameters(),
            "initial_positions": {str(i): list(p) for i, p in scenario.initial_positions().items()},
            "preflight": preflight.as_dict() if preflight is not None else None,  # None: run.preflight = "off"
            "signing_key_sha256": setup.network.key_fingerprint,
            "os_losses": records.os_losses() if records is not None else None,  # None: not known
            "status": flown.flight.status,
            "mode": "realtime" if realtime else "lockstep",
            "flight_wall_seconds": flown.wall_seconds,
            "message": flown.flight.message,
            "versions": versions(),
            "git": source_revision(),
        }
        omitted = [f for f in RUN_FILES if f not in keep] + ([] if figures else [FIGURES])
        if omitted:
            meta["files_omitted"] = omitted
    meta["timings_seconds"] = timings.seconds
    return meta


def _secure_flight(run_dir: RunDirectory, sink: _LogSink, meta: dict[str, Any], pending: list[str],
                   timings: PhaseTimer, errors: _WriteErrors) -> Path:
    """Make the flight's data safe, with SIGINT and SIGTERM held back: close the trajectory,
    write ``run.json`` (naming ``pending`` and the files that could not be written as missing)
    and rename the run into place; returns its final path. A write error is named in
    ``errors`` and the rest goes on; a run that cannot be renamed into place raises
    :class:`RunWriteError` naming where its files are."""
    with deferred():
        with timings("trajectories.csv"):
            if sink.writer is not None and sink.failed is None:
                try:
                    sink.writer.close()
                except OSError as exc:
                    sink.fail(exc)
            if sink.failed is not None:
                errors.add("trajectories.csv", sink.failed)
        _streamed_failures(run_dir, errors)
        with timings("run.json"):
            try:
                run_dir.write_json("run.json", errors.into(meta, pending))
            except OSError as exc:
                errors.add("run.json", exc)
            try:
                return run_dir.finish()
            except OSError as exc:
                raise RunWriteError(f"{run_dir.path}: the run could not be renamed into place "
                                    f"({write_error_text(exc)}); what was written is kept there") from None


def _write_after_flight(scenario: Scenario, run_dir: RunDirectory, flown: _Flown, meta: dict[str, Any],
                        pending: list[str], timings: PhaseTimer, errors: _WriteErrors,
                        figure_format: str, prediction: SteadyPrediction | None = None) -> FlightOutput | None:
    """Write the ``pending`` files by their writers (:data:`RESULT_FILES`), each removed from
    ``pending`` once written; an interrupt stops the writing, a write error (named in
    ``errors``) only that file's (the figures are not drawn without ``trajectories.csv``).
    ``run.json`` is rewritten last, with the verdict, the timings and what is still missing.
    None if the network's records were lost to an interrupt (nothing could be written)."""
    out = None
    try:
        if flown.records is None:
            raise KeyboardInterrupt("the network's records were lost to an interrupt")
        timings.start("records")
        out = FlightOutput(run_dir, scenario, flown.records, flown.flight.steps_logged, flown.sink.statistics,
                           flown.flight.status, flown.flight.message, timings, figure_format=figure_format,
                           prediction=prediction)
        for name in list(pending):
            if name == FIGURES and "trajectories.csv" in errors.failed:
                continue  # nothing to draw them from
            timings.start(name)
            writer = result_file(name).write
            assert writer is not None  # pending holds only files written after the flight
            try:
                writer(out)
                pending.remove(name)
            except OSError as exc:  # a full disk: this file is missing, the next may fit
                errors.add(name, exc)
            if out.verdict is not None:
                meta["verdict"] = out.verdict.as_dict()
        timings.stop()
    except KeyboardInterrupt:
        log.warning("%s: interrupted while writing the results; not written: %s", run_dir.path, ", ".join(pending))
    finally:
        with deferred():
            timings.stop()
            with timings("run.json"):
                errors.failed.pop("run.json", None)  # written now, or named again
                try:
                    run_dir.write_json("run.json", errors.into({**meta, "timings_seconds": timings.seconds}, pending))
                except OSError as exc:  # the one written after the flight stays (it names more as missing)
                    errors.add("run.json", exc)
    return out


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
