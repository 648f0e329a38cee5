"""``uavform analyze`` on a run with a huge ``trajectories.csv`` (issue 21, item 7): the figures
read it in chunks and keep at most about MAX_PLOTTED_ROWS rows, however many UAVs and steps it
holds, so the memory is bounded (checked under an address-space limit, RLIMIT_AS, in a
subprocess, with the limits lowered so that the file can stay small)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from uavform.orchestrator.cosim.columns import LOG_COLUMNS

# Many UAVs, few steps: every step is under MAX_PLOTTED_STEPS, so only a row bound keeps the
# reader from holding the whole file. 600 steps x 400 UAVs = 240 000 rows, about 60 MB of CSV.
STEPS, UAVS = 600, 400


def _write_big(path) -> None:
    values = ",".join(["1.2345678901"] * (len(LOG_COLUMNS) - 2))
    with open(path, "w") as f:
        f.write(",".join(LOG_COLUMNS) + "\n")
        for k in range(STEPS):
            t = f"{k * 0.01:.10g}"
            f.write("".join(f"{t},{u},{values}\n" for u in range(1, UAVS + 1)))


SCRIPT = textwrap.dedent("""
    import resource, sys
    from pathlib import Path
    from uavform.orchestrator.runs import figures
    figures.MAX_PLOTTED_ROWS, figures.READ_CHUNK_ROWS = 20_000, 10_000
    import pandas, numpy  # loaded before the limit is measured
    with open("/proc/self/statm") as f:
        base = int(f.read().split()[0]) * resource.getpagesize()
    limit = base + 120 * 2**20  # the whole file as floats (240 000 x 48 x 8 = 92 MB) twice would not fit
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    frame = figures.read_decimated(Path(sys.argv[1]), figures.TRAJ_COLUMNS)
    print(len(frame), frame["time"].nunique())
""")


def test_the_figures_read_a_huge_trajectory_in_bounded_memory(tmp_path) -> None:
    path = tmp_path / "trajectories.csv"
    _write_big(path)
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(path)], check=False, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows, steps = map(int, proc.stdout.split())
    assert rows <= 20_000 and rows == steps * UAVS and steps == 600 // 12  # every 12th step of all UAVs
