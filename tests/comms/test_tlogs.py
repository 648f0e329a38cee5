"""Per-receiver .tlog files as pymavlink's own ``mavloss.py`` reads them (issue 10, section 3).

``mavloss.py`` is the console script pymavlink installs next to this interpreter; it runs as a
subprocess of this interpreter (its shebang may name another one).
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import sysconfig
from pathlib import Path

import pandas as pd
import pytest

from uavform.comms.emulation import LinkImpairment
from uavform.comms.network import CommsNetwork
from uavform.orchestrator.runs.run import run_scenario
from uavform.orchestrator.scenario import load_scenario

MAVLOSS = Path(sysconfig.get_path("scripts")) / "mavloss.py"
_ROW = re.compile(r"^\s+(\d+)\s+(\d+)\s+(\d+)\s+(\d+)\s+[\d.]+%$")
_TOTAL = re.compile(r"^Total: (\d+) packets, (\d+) lost ([\d.]+)%$")


def mavloss(*logs: Path) -> tuple[dict[str, dict[int, tuple[int, int]]], dict[str, tuple[int, int]], str]:
    """Run mavloss.py on ``logs``: per log name, {sysid: (packets, lost)} and (packets, lost) in
    total, and the raw output."""
    out = subprocess.run([sys.executable, str(MAVLOSS), *map(str, logs)], capture_output=True, text=True,
                         timeout=300, check=True).stdout
    per_sender: dict[str, dict[int, tuple[int, int]]] = {}
    totals: dict[str, tuple[int, int]] = {}
    name = ""
    for line in out.splitlines():
        if line.startswith("Processing log "):
            name = Path(line.removeprefix("Processing log ")).name
            per_sender[name] = {}
        elif (row := _ROW.match(line)) is not None:
            sysid, _, packets, lost = map(int, row.groups())
            per_sender[name][sysid] = (packets, lost)
        elif (total := _TOTAL.match(line)) is not None:
            totals[name] = (int(total[1]), int(total[2]))
    assert set(totals) == set(per_sender) == {p.name for p in logs}, out
    return per_sender, totals, out


def links_into(comms: pd.DataFrame, receiver: str) -> pd.DataFrame:
    return comms[comms["receiver"] == receiver].set_index("sender_system_id")


@pytest.mark.slow
def test_mavloss_reports_no_loss_on_ideal_links(short_run) -> None:
    """The paper's scenario (ideal links): every receiver's log, 0 lost, every packet there."""
    logs = sorted((short_run.path / "tlogs").glob("*.tlog"))
    assert [p.name for p in logs] == [f"uav{i}.tlog" for i in range(1, 7)]
    per_sender, totals, out = mavloss(*logs, short_run.path / "gcs.tlog")
    # The ground-station log: every UAV, one seq counter each (tests/comms/test_ground_station.py).
    assert per_sender["gcs.tlog"] == {i: (3 * 21 + 3 * 201, 0) for i in range(1, 7)}
    comms = pd.read_csv(short_run.path / "comms.csv")
    for log in logs:
        assert totals[log.name][1] == 0 and f"Total: {totals[log.name][0]} packets, 0 lost 0.0%" in out
        links = links_into(comms, log.stem)
        assert {s: p for s, (p, _) in per_sender[log.name].items()} == links["delivered"].to_dict()
    assert set(per_sender["uav1.tlog"]) == {2, 254} and set(per_sender["uav6.tlog"]) == {2}


@pytest.mark.slow
def test_mavloss_reports_the_emulated_loss(tmp_path: Path) -> None:
    """20 % Bernoulli loss on every link, 3 s of flight: mavloss counts exactly the gaps the
    receivers counted, and each log's loss is within 3 sigma of 20 %."""
    scenario = load_scenario(None, {"run.duration": "3", "comms.default.loss": "0.2"})
    outcome = run_scenario(scenario, tmp_path, figures=False)
    comms = pd.read_csv(outcome.path / "comms.csv")
    logs = sorted((outcome.path / "tlogs").glob("*.tlog"))
    per_sender, totals, _ = mavloss(*logs)
    for log in logs:
        links = links_into(comms, log.stem)
        for sysid, (packets, lost) in per_sender[log.name].items():
            assert packets == links.at[sysid, "delivered"]
            assert lost == links.at[sysid, "seq_gaps"]  # the same count the receiving node made
            assert 0 <= links.at[sysid, "dropped_bernoulli"] - lost <= 3  # losses after the last packet are unseen
        packets, lost = totals[log.name]
        n = packets + lost
        assert abs(lost / n - 0.2) <= 3.0 * math.sqrt(0.2 * 0.8 / n), (log.name, packets, lost)


def test_a_duplicated_delivery_reads_as_255_lost(tmp_path: Path, paper_graph, paper_leaders) -> None:
    """A log holds every datagram the node received, duplicates included; mavloss expects seq + 1
    and reads a repeated seq as 255 packets lost (mod 256). Documented in docs/comms.md."""
    impairment = LinkImpairment(duplicate=0.1, duplicate_delay=0.001)  # the copy 1 ms later: no reordering
    with CommsNetwork(paper_graph, paper_leaders, seed=5, impairment=impairment, tlog_dir=tmp_path) as net:
        for k in range(200):
            t = 0.01 * k
            for i in range(1, 7):
                net.publish_uav_state(t, i, (float(i), 0.0, 1.0), (0.0, 0.0, 0.0))
            for leader in (1, 2):
                net.publish_leader_state(t, leader, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
            net.deliver(t)
        rec = net.records()
    per_sender, _, _ = mavloss(tmp_path / "uav3.tlog")
    (link,) = [lk for lk in rec.links if lk.receiver == "uav3"]
    assert link.duplicated > 5
    assert per_sender["uav3.tlog"] == {1: (link.sent + link.duplicated, 255 * link.duplicated)}
