"""The command line imports heavy packages only in the subcommands that need them (issue 12).

Each check runs in a fresh interpreter, so that nothing another test imported counts."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("numpy", "scipy", "pandas", "matplotlib", "casadi", "clarabel", "control", "dask", "distributed",
         "fmpy", "pymavlink", "pymap3d", "tqdm", "threadpoolctl")


def _heavy_modules_after(code: str) -> list[str]:
    """The top-level packages of HEAVY that ``code`` leaves imported, in a fresh interpreter."""
    probe = (f"import sys\ntry:\n    {code}\nexcept SystemExit:\n    pass\n"
             f"import json; print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("code", [
    "import uavform.orchestrator.cli",
    "from uavform.orchestrator.cli import main; main(['--help'])",
    "from uavform.orchestrator.cli import main; main(['run', '--help'])",
    "from uavform.orchestrator.cli import main; main(['sweep', '--help'])",
])
def test_the_command_line_starts_without_heavy_packages(code: str) -> None:
    assert _heavy_modules_after(code) == []


def test_a_run_without_figures_does_not_import_matplotlib_dask_or_control() -> None:
    """What ``uavform run`` imports before it flies: no plotting, no cluster, no control toolbox."""
    pulled = _heavy_modules_after("import uavform.orchestrator.runs.run")
    assert not {"matplotlib", "dask", "distributed", "control", "tqdm"} & set(pulled), pulled
    assert "fmpy" in pulled  # the probe sees what run.py does import
