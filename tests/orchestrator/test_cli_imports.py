"""The command line imports heavy packages only in the subcommands that need them (issue 12).

Each check runs in a fresh interpreter (the start-up checks one after the other in one), so that
nothing another test imported counts."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("numpy", "scipy", "pandas", "matplotlib", "casadi", "clarabel", "control", "dask", "distributed",
         "fmpy", "pymavlink", "pymap3d", "tqdm", "threadpoolctl")


def _heavy_modules_after(*codes: str) -> list[list[str]]:
    """The top-level packages of HEAVY imported after each of ``codes``, run one after the other
    in one fresh interpreter (each list holds what the codes up to that one left imported)."""
    probe = "import json, sys\n"
    for code in codes:
        probe += (f"try:\n    {code}\nexcept SystemExit:\n    pass\n"
                  f"print('heavy:', json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))))\n")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    found = [json.loads(line.removeprefix("heavy: ")) for line in done.stdout.splitlines() if line.startswith("heavy: ")]
    assert len(found) == len(codes), done.stdout  # --help writes to stdout too: only the marked lines
    return found


#: In one interpreter, in this order: while each leaves no heavy package imported, the next one
#: starts as a fresh interpreter would (its imports of uavform's own modules aside, which the
#: earlier checks found light), so each list names what that code alone pulled in.
STARTS = (
    "import uavform.orchestrator.cli",
    "from uavform.orchestrator.cli import main; main(['--help'])",
    "from uavform.orchestrator.cli import main; main(['run', '--help'])",
    "from uavform.orchestrator.cli import main; main(['sweep', '--help'])",
)


def test_the_command_line_starts_without_heavy_packages() -> None:
    for code, pulled in zip(STARTS, _heavy_modules_after(*STARTS), strict=True):
        assert pulled == [], code


def test_a_run_without_figures_does_not_import_matplotlib_dask_or_control() -> None:
    """What ``uavform run`` imports before it flies: no plotting, no cluster, no control toolbox."""
    [pulled] = _heavy_modules_after("import uavform.orchestrator.runs.run")
    assert not {"matplotlib", "dask", "distributed", "control", "tqdm"} & set(pulled), pulled
    assert "fmpy" in pulled  # the probe sees what run.py does import
