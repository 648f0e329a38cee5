"""The files of a run directory: one table, :data:`RESULT_FILES`, read by ``run_scenario``
(what to write, in which order, and what is missing after an interrupt), by ``uavform sweep
--keep-runs`` (what a sweep's run keeps) and by the test that docs/results.md lists them all.

Each file is written at one of three moments: ``before`` the flight (the FMU copy), during the
``flight`` (streamed by the component that produces it: the trajectory writer, the network's
tlogs, the ground-station stream), or ``after`` it, by the writer in the table, from the
flight's :class:`FlightOutput`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import pandas as pd

from uavform.comms.records import CommsRecords
from uavform.orchestrator.cosim.columns import LEADER_COLUMNS
from uavform.orchestrator.cosim.phases import PhaseTimer
from uavform.orchestrator.runs.csv_files import CsvStreamWriter, latency_table
from uavform.orchestrator.runs.datapackage import PACKAGE_FILE, run_package, write_package
from uavform.orchestrator.runs.directory import RunDirectory
from uavform.orchestrator.runs.figure_formats import DEFAULT_FIGURE_FORMAT
from uavform.orchestrator.runs.statistics import StreamingSummary
from uavform.orchestrator.runs.verdict import Criterion, Verdict, verdict
from uavform.orchestrator.scenario import Scenario

if TYPE_CHECKING:
    from uavform.orchestrator.analysis.steady_offset import SteadyPrediction

log = logging.getLogger(__name__)

__all__ = ["FIGURES", "RESULT_FILES", "RUN_FILES", "FlightOutput", "ResultFile", "result_file", "written_after"]


@dataclass
class FlightOutput:
    """What the writers of the files written after the flight read: the run directory, the
    scenario flown, the network's records (and their per-link rows), the steps logged, the
    folded-in statistics, how the flight ended, the figures' format and the steady offsets the
    model predicts (``prediction``, None: not predicted). The summary's writer fills ``summary``
    and ``verdict``."""

    run_dir: RunDirectory
    scenario: Scenario
    records: CommsRecords
    steps_logged: int
    statistics: StreamingSummary
    status: str
    message: str
    timings: PhaseTimer
    link_rows: list[dict[str, object]] = field(init=False)
    summary: pd.DataFrame | None = None
    verdict: Verdict | None = None
    prediction: SteadyPrediction | None = None
    figure_format: str = DEFAULT_FIGURE_FORMAT
    """The format of the figures (:mod:`~uavform.orchestrator.runs.figure_formats`)."""

    def __post_init__(self) -> None:
        self.link_rows = self.records.link_rows()

    @property
    def path(self) -> Path:
        """The run directory's path (final once the flight's data is safe)."""
        return self.run_dir.path


@dataclass(frozen=True)
class ResultFile:
    """One file (or folder) of a run directory.

    ``name``: as in the directory; ``what``: one line, as in docs/results.md's Files table;
    ``when``: written ``before``, during (``flight``) or ``after`` the flight; ``switch``: what
    decides whether it is written: ``keep`` (``run_scenario(keep=...)``, :data:`RUN_FILES`),
    ``figures`` (``run_scenario(figures=...)``) or ``always``; ``in_sweep_runs``: kept in a
    sweep's run directories by ``--keep-runs``; ``write``: the writer of an ``after`` file."""

    name: str
    what: str
    when: Literal["before", "flight", "after"]
    switch: Literal["keep", "figures", "always"] = "keep"
    in_sweep_runs: bool = True
    write: Callable[[FlightOutput], None] | None = None


def _write_leaders(out: FlightOutput) -> None:
    """``leaders.csv``: every virtual leader's reference at the logged times ``k step`` (s; every
    ``run.log_every``-th of the steps flown; for n = 2 at ``run.altitude``, ENU up, with no
    vertical speed), streamed."""
    run, plan = out.scenario.run, out.scenario.formation
    n, altitude, step, steps, every = plan.dimension, run.altitude, run.step, out.steps_logged, run.log_every
    writer = CsvStreamWriter(out.path / "leaders.csv", LEADER_COLUMNS, ("leader",))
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


def _write_comms(out: FlightOutput) -> None:
    out.run_dir.write_csv("comms.csv", pd.DataFrame(out.link_rows))


def _write_latencies(out: FlightOutput) -> None:
    out.run_dir.write_csv("latencies.csv", latency_table(out.records.latency_rows()))


def _write_nodes(out: FlightOutput) -> None:
    out.run_dir.write_csv("nodes.csv", pd.DataFrame(out.records.node_rows()))


def _write_summary(out: FlightOutput) -> None:
    """``summary.csv``, and the verdict judged from it (``out.summary``, ``out.verdict``)."""
    summary = out.statistics.table(out.link_rows, completed=out.status == "completed")
    judged = verdict(summary, out.status, out.message, Criterion.of(out.scenario.run), out.prediction)
    try:
        out.run_dir.write_csv("summary.csv", summary)
    except OSError:  # a full disk: the summary and the verdict are known all the same
        out.summary, out.verdict = summary, judged
        raise
    out.summary, out.verdict = summary, judged


def _write_package(out: FlightOutput) -> None:
    """``datapackage.json``: the Table Schema (types, units, definitions) of every CSV file of
    the run directory written so far (docs/results.md, "`datapackage.json`")."""
    scenario = out.scenario
    about = scenario.description.strip()
    about = f"{about}{'' if about.endswith(('.', '!', '?')) else '.'} " if about else ""
    write_package(out.path, run_package(
        out.path, f"uavform run {out.path.name}: scenario {scenario.name}, seed {scenario.seed}",
        f"{about}Result tables of one uavform co-simulation run: SI units, positions and velocities in the ENU "
        "world frame, times in s of simulation time (docs/results.md)."))


def _draw_figures(out: FlightOutput) -> None:
    """The paper's Figs. 4-7 (and the altitudes for n = 3) from the files just written; none
    when no step was logged (a flight interrupted before its first): there is nothing to draw."""
    if out.summary is not None and out.summary.empty:
        log.info("%s: no step was logged: no figures", out.path)
        return
    out.timings.start("matplotlib")
    from uavform.orchestrator.runs.figures import plot_run  # matplotlib only when drawing

    out.timings.start("figures")
    sat = out.scenario.saturation
    plot_run(out.path, dimension=out.scenario.formation.dimension, force_limits=sat.propeller_force,
             torque_limits=sat.tilt_torque, figure_format=out.figure_format)


#: The figures' entry in :data:`RESULT_FILES` (drawn unless ``run_scenario(figures=False)``).
FIGURES = "figures"

#: Every file of a run directory, in the order the files written after the flight are written.
RESULT_FILES: tuple[ResultFile, ...] = (
    ResultFile("trajectories.csv", "Plant outputs, commands and ground-truth errors of every UAV at every logged step.",
               "flight"),
    ResultFile("leaders.csv", "Virtual-leader reference trajectories at the same times.", "after",
               write=_write_leaders),
    ResultFile("comms.csv", "MAVLink traffic per directed link `sender -> receiver`.", "after", write=_write_comms),
    ResultFile("latencies.csv", "The full latency distribution of every link: one row per link and latency.",
               "after", write=_write_latencies),
    ResultFile("nodes.csv", "Receive-side traffic per network node.", "after", write=_write_nodes),
    ResultFile("summary.csv", "One row of performance metrics per UAV.", "after", switch="always",
               write=_write_summary),
    ResultFile(PACKAGE_FILE, "Frictionless Data Package: the Table Schema (type, unit, definition of every column) "
               "of each CSV file above.", "after", switch="always", write=_write_package),
    ResultFile("run.json", "Scenario, seed, gains, FMU hash, key fingerprint, status, verdict, package versions.",
               "after", switch="always"),
    ResultFile("tlogs", "`tlogs/<node>.tlog`: what each receiving node received (`tlogs/uav1.tlog` ... "
               "`uav6.tlog`), standard telemetry-log format.", "flight"),
    ResultFile("gcs.tlog", "The ground-station stream: every UAV's HEARTBEAT, origin, home, positions (local and "
               "WGS-84) and attitude, as sent live to `--mavlink-out`.", "flight"),
    ResultFile(FIGURES, "The paper's Figs. 4-7 as PNG files (and `altitude.png` for n = 3), listed below; PDF or SVG "
               "files with `--figure-format`.", "after",
               switch="figures", in_sweep_runs=False, write=_draw_figures),
    ResultFile("TiltRotorUAV.fmu", "The exact FMU (FMI co-simulation) the run flew; its sha256 is `fmu_sha256` in "
               "`run.json`.", "before", in_sweep_runs=False),
)

#: The files a run can leave out (``run_scenario(keep=...)``), in table order; ``run.json`` and
#: ``summary.csv`` are always written, the figures unless ``figures=False``.
RUN_FILES: tuple[str, ...] = tuple(f.name for f in RESULT_FILES if f.switch == "keep")


def result_file(name: str) -> ResultFile:
    """The entry of :data:`RESULT_FILES` named ``name`` (KeyError if none)."""
    for entry in RESULT_FILES:
        if entry.name == name:
            return entry
    raise KeyError(name)


def written_after(keep: frozenset[str], figures: bool) -> list[str]:
    """The files written after the flight by their writers, in table order: those of ``keep``,
    the ones always written, and the figures if ``figures``."""
    on = {"keep": lambda name: name in keep, "figures": lambda name: figures, "always": lambda name: True}
    return [f.name for f in RESULT_FILES if f.write is not None and on[f.switch](f.name)]
