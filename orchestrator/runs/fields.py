"""What every column of a run directory's CSV files holds: its Table Schema type, its unit and
its definition, one table per file (:data:`RUN_TABLES`), the one home of both the column tables
of docs/results.md (generated: ``python -m uavform.orchestrator.runs``) and the Table Schemas of
``datapackage.json`` (:mod:`uavform.orchestrator.runs.datapackage`).

The names are those the writers write (:data:`~uavform.orchestrator.cosim.columns.LOG_COLUMNS`,
:data:`~uavform.orchestrator.cosim.columns.LEADER_COLUMNS`, the records of
:mod:`uavform.comms.records`, :func:`~uavform.orchestrator.runs.statistics.summary_table`); a
column that depends on the scenario (``seq_gaps_<sender>`` of ``nodes.csv``) is matched by a
pattern. A header column that no entry describes is an error (:class:`UndescribedColumn`): a
column added to a writer must be described here.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from uavform.comms.messages import BadPacket
from uavform.comms.records import MESSAGE_TYPES
from uavform.comms.signing import Rejection
from uavform.orchestrator.runs.statistics import SATURATION_AFTER

__all__ = ["MISSING_VALUES", "NO_UNIT", "RESULTS_DOCS", "RUN_TABLES", "SUMMARY", "ColumnSpec", "CsvTable", "FieldType",
           "UndescribedColumn", "column", "replace_generated", "run_table", "update_results_docs"]

#: The Table Schema types the CSV files hold.
FieldType = Literal["number", "integer", "boolean", "string"]

#: How every CSV writes a missing value (NaN, None): an empty cell (pandas' and
#: :class:`~uavform.orchestrator.runs.csv_files.CsvStreamWriter`'s ``""``). Infinite values are
#: written ``inf`` / ``-inf``, which Table Schema's ``number`` reads as such.
MISSING_VALUES = ("",)

#: "No unit" in :attr:`ColumnSpec.unit`: an id, a label, a flag or a boolean.
NO_UNIT = "-"


class UndescribedColumn(LookupError):
    """A CSV column that no :class:`ColumnSpec` of its table describes (one line naming it)."""


@dataclass(frozen=True)
class ColumnSpec:
    """Columns of one meaning.

    ``names``: the columns (or, with ``pattern``, a regular expression their whole names match,
    for columns that depend on the scenario); ``type``: the Table Schema type as written;
    ``unit``: SI (``m``, ``m/s``, ``m/s^2``, ``rad``, ``N``, ``N.m``, ``s``, ``Hz``), ``count``,
    ``bytes``, ``1`` for a dimensionless fraction, ``mixed`` when the components differ (said in
    the description), :data:`NO_UNIT` for none; ``description``: one paragraph, CommonMark;
    ``label``: the docs' cell when the names are a family (```rejected_<reason>```);
    ``enum``: the only values allowed, if any."""

    names: tuple[str, ...]
    type: FieldType
    unit: str
    description: str
    label: str = ""
    pattern: str = ""
    enum: tuple[Any, ...] = ()

    def matches(self, name: str) -> bool:
        """Whether ``name`` is one of these columns."""
        return name in self.names or bool(self.pattern and re.fullmatch(self.pattern, name))

    def descriptor(self, name: str) -> dict[str, Any]:
        """The Table Schema field of column ``name``: ``name``, ``type``, ``description``, the
        custom property ``unit`` (left out for :data:`NO_UNIT`) and an ``enum`` constraint."""
        out: dict[str, Any] = {"name": name, "type": self.type}
        if self.unit != NO_UNIT:
            out["unit"] = self.unit
        if self.enum:
            out["constraints"] = {"enum": list(self.enum)}
        out["description"] = self.description
        return out

    @property
    def docs_row(self) -> str:
        """The row of this entry in docs/results.md's column table of its file."""
        column = self.label or ", ".join(f"`{n}`" for n in self.names)
        kind = f"{self.type}: {' or '.join(str(v) for v in self.enum)}" if self.enum else self.type
        return f"| {column} | {kind} | {self.unit} | {self.description} |"


def column(names: str | Sequence[str], type: FieldType, unit: str, description: str, **more: Any) -> ColumnSpec:
    """A :class:`ColumnSpec`; ``names`` a space-separated string or a sequence."""
    return ColumnSpec(tuple(names.split() if isinstance(names, str) else names), type, unit, description, **more)


@dataclass(frozen=True)
class CsvTable:
    """One CSV file: its ``file`` name, one line on what a row is (``what``), its columns
    described, the columns that identify a row (``primary_key``) and where the table is defined
    (``home``, for messages)."""

    file: str
    what: str
    columns: tuple[ColumnSpec, ...]
    primary_key: tuple[str, ...] = ()
    home: str = "uavform.orchestrator.runs.fields"

    def spec(self, name: str) -> ColumnSpec:
        """The entry that describes column ``name``; :class:`UndescribedColumn` if none does."""
        for entry in self.columns:
            if entry.matches(name):
                return entry
        raise UndescribedColumn(f"{self.file}: column {name!r} is described nowhere (add it to {self.home})")

    def schema(self, header: Sequence[str]) -> dict[str, Any]:
        """The Table Schema of a file whose header is ``header``: one field per column, in order;
        :class:`UndescribedColumn` for a column no entry describes."""
        schema: dict[str, Any] = {"fields": [self.spec(name).descriptor(name) for name in header],
                                  "missingValues": list(MISSING_VALUES)}
        if self.primary_key and set(self.primary_key) <= set(header):
            schema["primaryKey"] = list(self.primary_key)
        return schema

    @property
    def docs_table(self) -> str:
        """The column table of docs/results.md for this file, between its markers."""
        rows = [c.docs_row for c in self.columns]
        return "\n".join([docs_marker(self.file), "| Column | Type | Unit | Meaning |", "| --- | --- | --- | --- |",
                          *rows, docs_end(self.file)])


def docs_marker(file: str) -> str:
    """The line before the generated column table of ``file`` in docs/results.md."""
    return (f"<!-- columns of {file}: generated from uavform.orchestrator.runs.fields by "
            "`python -m uavform.orchestrator.runs`; do not edit -->")


def docs_end(file: str) -> str:
    """The line after it."""
    return f"<!-- end of the generated columns of {file} -->"


_SENDER = r"(?:uav|leader)[1-9][0-9]*"  # a node label (uavform.comms.network)
_AFTER = f"{SATURATION_AFTER:g}"

TRAJECTORIES = CsvTable("trajectories.csv", "Plant outputs, commands and ground-truth errors of every UAV: one row per UAV per "
                        "logged step (every step, or every k-th: `run.log_rate`), from t = 0.", (
    column("time", "number", "s", "Simulation time of the step."),
    column("uav", "integer", NO_UNIT, "UAV id (1, 2, ...)."),
    column("x y z", "number", "m", "Position, ENU world frame."),
    column("vx vy vz", "number", "m/s", "Velocity, ENU world frame."),
    column("roll pitch yaw", "number", "rad", "ZYX Euler angles of the body (`R = Rz(yaw) Ry(pitch) Rx(roll)`)."),
    column("f1 f2 f3 f4", "number", "N", "Thrust of propellers 1-4."),
    column("tau1 tau2 tau3 tau4", "number", "N.m", "Tilt-actuator torques of rotors 1-4."),
    column("alpha1 alpha2 alpha3 alpha4", "number", "rad", "Tilt angles of rotors 1-4."),
    column("ax_cmd ay_cmd", "number", "m/s^2",
           "Commanded horizontal acceleration `u_i` (Eq. 4), ENU world frame, as set on the FMU inputs; a `command` "
           "disturbance (`[[disturbances]]`) is added on the way and not included."),
    column("az_cmd", "number", "m/s^2",
           "Commanded vertical acceleration (ENU up): `u_i`'s third component for n = 3; 0 for n = 2 (the plant's "
           "altitude loop holds `run.altitude`)."),
    column("ex ey ez", "number", "m",
           "Ground-truth position formation error `x_i - x_leader - h_x`, `y_i - y_leader - h_y`, "
           "`z_i - z_leader - h_z` (ENU; n = 2: `z_i - run.altitude`)."),
    column("evx evy evz", "number", "m/s",
           "Ground-truth velocity formation error `vx_i - vx_leader`, `vy_i - vy_leader`, `vz_i - vz_leader` "
           "(ENU; n = 2: `vz_i`)."),
    column("wind_x wind_y wind_z", "number", "m/s",
           "The wind this UAV flies in over the step from this time (ENU world frame): `wind.steady` plus its gusts "
           "and turbulence, as set on its FMU's wind inputs."),
    column("omega_x omega_y omega_z", "number", "m/s^2",
           "The external disturbance Omega_i over the step from this time (ENU): the `command` and the `force` "
           "entries of `[[disturbances]]` together (docs/robustness.md)."),
    column("disturbed", "integer", NO_UNIT,
           "1 while a disturbance acts on this UAV: inside the window `[start, stop)` of a `[[disturbances]]` entry "
           "(also where a sine passes 0), of a gust, or of the turbulence; the steady wind alone is 0.",
           enum=(0, 1)),
    column("z1 z2 z3 z4 z5 z6", "number", "mixed",
           "The performance output of the H-infinity design, `z_i = C xi~_i + D u_i + Dd Omega_i` (Eq. 2), with the "
           "weights the gains were designed with (`synthesis.C`, `D`, `Dd` or the defaults), `xi~_i` the formation "
           "error on the n axes (`ex`, `ey`[, `ez`], `evx`, `evy`[, `evz`]) and `u_i` the law's command: 2n "
           "components (n = 2: `z1` ... `z4`; `z5`, `z6` are 0). With the default weights, per axis: `p~ + u` "
           "(m + m/s^2) and `1.75 v~ + 1.5 u`. The gain from Omega to z is what `uavform attenuation` measures "
           "against gamma."),
    column("ax_int ay_int az_int", "number", "m/s^2",
           "With integral action (`controller.integral`): the integral part of the commanded acceleration, the "
           "law's integrator of UAV i (the gain-weighted integrals of the errors it forms from its own and received "
           "states, docs/synthesis.md); it is held per axis while that axis's command is at the plant's limit "
           "(anti-windup). 0 without integral action and beyond the n axes. With integral action `z1` ... `z6` "
           "hold `C [q~; p~; v~] + D u` (3n components, q~ the integral of the ground-truth position error); for "
           "n = 3 they do not fit and are empty (NaN)."),
))  # no primaryKey: a validator would hold every (time, uav) of a long run in memory

LEADERS = CsvTable("leaders.csv", "Virtual-leader reference trajectories: one row per virtual leader per logged time.", (
    column("time", "number", "s", "Simulation time."),
    column("leader", "integer", NO_UNIT, "Virtual leader number (1, 2, ...; one per formation group)."),
    column("x y z", "number", "m",
           "Leader position, ENU world frame (n = 2: `z` = `run.altitude`, as published to the UAVs)."),
    column("vx vy vz", "number", "m/s", "Leader velocity, ENU world frame (n = 2: `vz` = 0)."),
))  # no primaryKey, as trajectories.csv

SUMMARY = CsvTable("summary.csv", "Performance metrics of the run: one row per UAV.", (
    column("uav", "integer", NO_UNIT, "UAV id."),
    column("converged", "boolean", NO_UNIT,
           "`True` when the flight completed and this UAV meets both criteria of the verdict over the window (see "
           "\"Status and verdict\"); `False` for every UAV of a diverged or interrupted run."),
    column("final_position_error", "number", "m", "Position error at the last logged step."),
    column("final_velocity_error", "number", "m/s", "Velocity error at the last logged step."),
    column("max_position_error_window", "number", "m",
           "Max position error over the window (the verdict's first criterion, < `run.tolerance`)."),
    column("max_velocity_error_window", "number", "m/s", "Max velocity error over the window."),
    column("rms_position_error", "number", "m", "RMS of the position error over the whole run."),
    column("rms_position_error_window", "number", "m", "RMS of the position error over the window."),
    column("command_std_window", "number", "m/s^2",
           "Oscillation amplitude: std. dev. of the commanded acceleration over the window, "
           "`sqrt(sum of var(u_axis))` over the n axes (`ax_cmd`, `ay_cmd`[, `az_cmd`]); the verdict's second "
           "criterion, < `run.oscillation_tolerance`."),
    column("command_peak_share_window", "number", "1",
           "Share of the command's variance over the window in its strongest spectral line (see \"Status and "
           "verdict\"): near 1 for a limit cycle, small for broadband fluctuation; NaN when the command is "
           "constant."),
    column("command_peak_frequency_window", "number", "Hz",
           "Frequency of the command's strongest spectral line over the window (resolution 1 / window)."),
    column("settling_time", "number", "s",
           "First time after which the position error stays below `run.tolerance` until the end (0 if it is below "
           "from the start; `inf` if it is at or above it at the end: never settled, docs/analysis.md)."),
    column("min_separation", "number", "m",
           "Minimum distance to any other UAV over the run, on the n formation axes (n = 2: horizontal)."),
    column("max_force", "number", "N", "Max of `f1..f4` over the run."),
    column("min_force", "number", "N", "Min of `f1..f4` over the run."),
    column("max_abs_torque", "number", "N.m", "Max of `abs(tau1..tau4)` over the run."),
    column("max_abs_tilt", "number", "rad", "Max of `abs(alpha1..alpha4)` over the run."),
    column("force_saturation_fraction", "number", "1",
           "Fraction of the logged steps with a propeller force at its limit: any `f_i` within 1e-3 N of the lower "
           "or upper bound of `saturation.propeller_force`."),
    column(f"force_saturation_fraction_after_{_AFTER}s", "number", "1",
           f"`force_saturation_fraction` over the steps at t >= {_AFTER} s (past the initial transient)."),
    column("tilt_saturation_fraction", "number", "1",
           "Fraction of the logged steps with a tilt angle at its limit: any `abs(alpha_i)` >= 0.99 times the "
           "plant's commanded-tilt limit `tilt_ref_limit` (`[plant]` or the model's default)."),
    column(f"tilt_saturation_fraction_after_{_AFTER}s", "number", "1",
           f"`tilt_saturation_fraction` over the steps at t >= {_AFTER} s."),
    column("messages_sent", "integer", "count",
           "Packets sent by this UAV (as sender), all its outgoing links (`sent` in `comms.csv`)."),
    column("messages_delivered", "integer", "count",
           "Of the packets this UAV sent, the datagrams delivered (`delivered` in `comms.csv`)."),
    column("messages_dropped", "integer", "count",
           "Of the packets this UAV sent, those dropped: `dropped_bernoulli + dropped_burst + dropped_outage + "
           "dropped_receiver_down` in `comms.csv`."),
    column("messages_rejected", "integer", "count",
           "Packets claiming this UAV as sender rejected by receivers (sum of `rejected_<reason>`)."),
    column("messages_lost_by_os", "integer", "count",
           "As **receiver**: genuine datagrams sent to this UAV (by its in-neighbours and its leader) that the OS "
           "dropped, e.g. because a local flood filled its receive queue (sum of `lost_by_os` of the links into it "
           "in `comms.csv`). Should be 0; any other value means the UAV's controller did not get what the "
           "scenario's links delivered, the run's verdict is not converged and its reason says so."),
    column("steady_offset_window", "number", "m",
           "The constant error left over the verdict window: the norm of the mean position error vector (formation "
           "axes) over the last `run.verdict_window` s. A steady disturbance (a steady wind, a constant Omega) leaves the "
           "offset the linear closed loop predicts, `-A^-1 B Omega` (docs/robustness.md)."),
    column("max_position_error_disturbed", "number", "m",
           "Largest position error from the first step a disturbance acts on this UAV (`disturbed` = 1 in "
           "trajectories.csv) to the end of the flight; empty (NaN) if none ever does."),
    column("rms_position_error_disturbed", "number", "m",
           "RMS of the position error over the steps a disturbance acts; empty if none does."),
    column("rms_omega_disturbed", "number", "m/s^2",
           "RMS of Omega's norm (`omega_x`, `omega_y`, `omega_z`) over the same steps: a gust or turbulence alone "
           "gives 0 (it is a wind, not an Omega); empty if none does."),
    column("position_error_drift_window", "number", "m",
           "How far the position error still moves over the window: the distance between its mean over the "
           "window's last quarter and over its first quarter (formation axes; the noise of the samples averages "
           "out). At most a tenth of `steady_offset_window`, the error is steady (a steady offset when outside the "
           "tolerance); above, the UAV had not settled (see \"Status and verdict\")."),
    column("mean_ex_window mean_ey_window mean_ez_window", "number", "m",
           "The mean position error per formation axis (ENU; `mean_ez_window` for n = 3) over the window: what a "
           "predicted steady offset is compared with.", label="`mean_ex_window`, `mean_ey_window`[, `mean_ez_window`]"),
), primary_key=("uav",))

_REJECTED = tuple(f"rejected_{r.value}" for r in Rejection)

COMMS = CsvTable("comms.csv", "MAVLink traffic: one row per directed link `sender -> receiver`, counts over the run.", (
    column("sender receiver", "string", NO_UNIT, "Node labels, e.g. `uav2`, `leader1`."),
    column("sender_system_id receiver_system_id", "integer", NO_UNIT, "MAVLink system ids."),
    column("link_id", "integer", NO_UNIT, "MAVLink signing link id of the link."),
    column("sent", "integer", "count", "Packets handed to the link emulator."),
    column("dropped_bernoulli", "integer", "count", "Dropped by independent (Bernoulli) loss."),
    column("dropped_burst", "integer", "count", "Dropped by Gilbert-Elliott burst loss."),
    column("dropped_outage", "integer", "count", "Dropped during a scheduled link outage."),
    column("dropped_receiver_down", "integer", "count", "Dropped as due while the receiving node was down."),
    column("duplicated", "integer", "count", "Packets the emulator duplicated."),
    column("reordered", "integer", "count", "Packets the emulator reordered (delayed)."),
    column("delivered", "integer", "count",
           "Datagrams sent to the receiver's socket (a duplicated packet counts twice)."),
    column("lost_by_os", "integer", "count",
           "Of the datagrams delivered, those that did not arrive in the `deliver` call that sent them: dropped by "
           "the OS (not by "
           "the emulated link), e.g. a receive queue filled by a local flood. Should be 0; see `messages_lost_by_os` "
           "and `run.json`'s `os_losses`."),
    column("accepted", "integer", "count", "Packets claiming this sender that the receiver accepted."),
    column("seq_gaps", "integer", "count", "Losses as the receiver sees them from the MAVLink `seq` field."),
    column(_REJECTED, "integer", "count",
           "Packets claiming this sender refused by the receiver, one column per reason (docs/comms.md, \"Signing and "
           "what is rejected\"): by signature checking `rejected_unsigned`, `rejected_bad_signature`, "
           "`rejected_wrong_link`, `rejected_replay`, `rejected_out_of_order`, `rejected_stale_timestamp`, "
           "`rejected_future_timestamp` (signing timestamp more than one publication period ahead of the receiver's "
           "simulation time); by content, with or without signing, `rejected_non_finite` (a NaN or infinite "
           "position or velocity), `rejected_implausible` (position farther than 1e6 m from the origin or speed "
           "above 1e3 m/s), `rejected_future_sample` (`time_boot_ms` more than one publication period ahead).",
           label="`rejected_<reason>`"),
    column([f"sent_by_type_{m}" for m in MESSAGE_TYPES], "integer", "count",
           f"`sent` per message type; `<MESSAGE>` in {', '.join(f'`{m}`' for m in MESSAGE_TYPES)}.",
           label="`sent_by_type_<MESSAGE>`"),
    column([f"delivered_by_type_{m}" for m in MESSAGE_TYPES], "integer", "count", "`delivered` per message type.",
           label="`delivered_by_type_<MESSAGE>`"),
    column([f"accepted_by_type_{m}" for m in MESSAGE_TYPES], "integer", "count", "`accepted` per message type.",
           label="`accepted_by_type_<MESSAGE>`"),
    column("latency_count", "integer", "count", "Delivered packets with a latency sample."),
    column("latency_mean latency_max latency_p95", "number", "s",
           "Mean, max, 95th percentile (linear interpolation) latency from sampling to emulated delivery of each "
           "delivered packet's first copy, simulation time (empty/NaN if none)."),
), primary_key=("sender", "receiver"))

LATENCIES = CsvTable("latencies.csv", "The latency distribution of every link: one row per directed link and distinct "
                     "latency.", (
    column("sender receiver", "string", NO_UNIT, "Node labels of the link, as in `comms.csv`."),
    column("latency_s", "number", "s",
           "Latency from sampling to emulated delivery of a packet's first copy, simulation time."),
    column("count", "integer", "count", "Delivered packets (first copies) with that latency."),
), primary_key=("sender", "receiver", "latency_s"))

NODES = CsvTable("nodes.csv", "Receive-side traffic: one row per network node (UAVs and virtual leaders).", (
    column("node", "string", NO_UNIT, "Node label (`uav1`, `leader1`, ...)."),
    column("system_id component_id", "integer", NO_UNIT, "MAVLink ids of the node."),
    column("packets_received", "integer", "count", "Datagrams read from its socket, hostile ones included."),
    column("foreign_datagrams", "integer", "count",
           "Datagrams from addresses outside the network (e.g. a rogue sender)."),
    column("accepted", "integer", "count", "Packets accepted."),
    column("bad_packets", "integer", "count", "Packets that failed parsing/validation (sum of `bad_<reason>`)."),
    column("rejected_packets", "integer", "count",
           "Packets rejected by signature checking (sum of `rejected_<reason>`)."),
    column([f"bad_{r.value}" for r in BadPacket], "integer", "count",
           "Per reason: `bad_oversized`, `bad_truncated`, `bad_malformed`, `bad_bad_crc`, `bad_unknown_message`, "
           "`bad_unknown_system` (source is no node of the network), `bad_not_neighbour` (a node without a link to "
           "this receiver), `bad_unexpected_message` (authentic but not used from that sender).",
           label="`bad_<reason>`"),
    column(_REJECTED, "integer", "count", "As in `comms.csv`, summed over senders.", label="`rejected_<reason>`"),
    column((), "integer", "count",
           "Per sender label: packets missing from the `seq` field (`(seq - last - 1) mod 256` summed); empty for "
           "a sender that is not this node's.",
           label="`seq_gaps_<sender>`", pattern=f"seq_gaps_{_SENDER}"),
    column((), "integer", "count",
           "Per sender label: packets repeating the last `seq` (duplicates); empty for a sender that is not this "
           "node's.",
           label="`seq_repeats_<sender>`", pattern=f"seq_repeats_{_SENDER}"),
    column("states_ignored_old", "integer", "count",
           "State messages older than the neighbour-table entry (reordered)."),
    column("states_ignored_duplicate", "integer", "count",
           "State messages with the entry's sampling time (duplicates)."),
    column("lost_by_os", "integer", "count",
           "Genuine datagrams sent to this node that did not arrive in their `deliver` call (sum of `lost_by_os` of "
           "its links in `comms.csv`)."),
    column("late_from_os", "integer", "count",
           "Datagrams from the network's own sockets that arrived after the `deliver` call that sent them (they go "
           "through every check as usual)."),
    column("socket_drops", "integer", "count",
           "The kernel's drop counter of the node's socket (`SO_RXQ_OVFL` / `SO_MEMINFO`, Linux): datagrams refused "
           "because its receive queue was full, foreign ones included; empty where the OS does not tell."),
    column("receive_buffer", "integer", "bytes",
           "Receive queue the OS granted the socket (`SO_RCVBUF` read back; Linux reports twice the request, its "
           "bookkeeping included)."),
), primary_key=("node",))

#: The CSV files of a run directory, in the order of docs/results.md's sections.
RUN_TABLES: tuple[CsvTable, ...] = (TRAJECTORIES, LEADERS, SUMMARY, COMMS, LATENCIES, NODES)


def run_table(file: str) -> CsvTable:
    """The table of the run directory's CSV ``file`` (KeyError if none)."""
    for table in RUN_TABLES:
        if table.file == file:
            return table
    raise KeyError(file)


#: docs/results.md, whose column tables :func:`update_results_docs` writes.
RESULTS_DOCS: Path = Path(__file__).resolve().parents[2] / "docs" / "results.md"


def replace_generated(text: str, tables: Sequence[CsvTable]) -> str:
    """``text`` with the generated column table of each of ``tables`` (between its markers)
    rewritten; ValueError when a table's markers are missing."""
    for table in tables:
        begin, end = docs_marker(table.file), docs_end(table.file)
        if begin not in text or end not in text:
            raise ValueError(f"no generated column table of {table.file} (the line {begin!r})")
        start, stop = text.index(begin), text.index(end) + len(end)
        text = text[:start] + table.docs_table + text[stop:]
    return text


def update_results_docs(path: Path = RESULTS_DOCS) -> bool:
    """Rewrite the generated column tables of docs/results.md; True if the file changed."""
    text = path.read_text(encoding="utf-8")
    new = replace_generated(text, RUN_TABLES)
    if new != text:
        path.write_text(new, encoding="utf-8")
    return new != text
