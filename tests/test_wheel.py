"""Install and run anywhere: the built wheel, installed into a fresh virtual environment, flies
the bundled paper scenario from an empty directory; the wheel and the sdist hold what they must.

The wheel is built from a copy of the source tree (no stale ``build/`` of the checkout can leak
into it) with ``pip wheel --no-deps --no-build-isolation`` (no network; setuptools >= 77 comes
with the test extra). The fresh environment has no pip of its own: this environment's pip
installs the wheel into it (``pip --python``), with ``--no-deps``. The dependencies (numpy,
casadi, FMPy, ...) are made visible by one ``.pth`` file listing this environment's
site-packages folders, which Python appends to the import path *after* the new environment's own
site-packages and without running the ``.pth`` files found there (so an editable install of
uavform in this environment stays inactive): the ``uavform`` that is imported is the wheel's, and
the test checks that it is.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest

from tests import REPO
from uavform.caches import cache_root

#: Not copied into the build tree: outputs, caches, virtual environments, version control.
IGNORED = ("build", "dist", "results", ".git", "*.egg-info", ".ci-venv", ".venv", "venv", "__pycache__",
           ".pytest_cache", ".ruff_cache", "*.fmu", "*.so", "*.o")


def _setuptools_version() -> tuple[int, ...]:
    from importlib import metadata

    try:
        return tuple(int(p) for p in metadata.version("setuptools").split(".")[:2] if p.isdigit())
    except metadata.PackageNotFoundError:
        return ()


def _run(cmd: list[str], extra_env: dict[str, str] | None = None, **kwargs) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    env.update(extra_env or {})
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env, **kwargs)


@pytest.fixture(scope="module")
def source_copy(tmp_path_factory) -> Path:
    assert _setuptools_version() >= (77,), (
        "building uavform needs setuptools >= 77 in this environment: pip install -e '.[test]'")
    src = tmp_path_factory.mktemp("src") / "uavform"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(*IGNORED))
    return src


@pytest.fixture(scope="module")
def wheel(source_copy, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    proc = _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                 "-q", "-w", str(out), str(source_copy)])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (path,) = out.glob("uavform-*.whl")
    return path


@pytest.mark.slow
def test_wheel_contents(wheel) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    for required in ("uavform/__init__.py", "uavform/__main__.py", "uavform/scenarios/paper.toml",
                     "uavform/scenarios/paper3d.toml", "uavform/scenarios/ring6.toml",
                     "uavform/scenarios/formation10.toml", "uavform/plant/fmu_build.py",
                     "uavform/plant/c/fmi2_cosimulation.c", "uavform/plant/c/model_interface.h",
                     "uavform/controller/backends/clarabel_sdp.py", "uavform/comms/network.py",
                     "uavform/orchestrator/cli/__init__.py", "uavform/orchestrator/scenario/schema.py",
                     "uavform/orchestrator/cosim/master.py", "uavform/orchestrator/runs/run.py",
                     "uavform/orchestrator/sweeps/engine.py", "uavform/orchestrator/analysis/plots.py",
                     "uavform/orchestrator/scenario/__main__.py"):
        assert required in names, required
    # One import name: no generic top-level package of the repository's folder names.
    assert {n.split("/")[0] for n in names if not n.startswith("uavform-")} == {"uavform"}
    dist_info = next(n.split("/")[0] for n in names if n.endswith(".dist-info/METADATA"))
    assert f"{dist_info}/licenses/LICENSE" in names
    metadata = zipfile.ZipFile(wheel).read(f"{dist_info}/METADATA").decode()
    assert "License-Expression: MIT" in metadata
    assert "Classifier: Operating System :: POSIX :: Linux" in metadata
    entry_points = zipfile.ZipFile(wheel).read(f"{dist_info}/entry_points.txt").decode()
    assert "uavform = uavform.orchestrator.cli:main" in entry_points


def test_sdist_contents(source_copy, tmp_path) -> None:
    code = ("import sys; from setuptools import build_meta; "
            "print(build_meta.build_sdist(sys.argv[1]))")
    proc = _run([sys.executable, "-c", code, str(tmp_path)], cwd=source_copy)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (sdist,) = tmp_path.glob("uavform-*.tar.gz")
    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    for required in ("LICENSE", "README.md", "pyproject.toml", "MANIFEST.in", "uavform/scenarios/paper.toml",
                     "uavform/scenarios/paper3d.toml", "docs/scenario.md", "docs/cosim.md",
                     "plant/c/fmi2_cosimulation.c", "plant/c/model_interface.h", "tests/test_wheel.py"):
        assert required in names, required


@pytest.mark.slow
def test_wheel_installs_and_runs_anywhere(wheel, tmp_path) -> None:
    venv = tmp_path / "venv"
    proc = _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    assert proc.returncode == 0, proc.stderr
    python, uavform = venv / "bin" / "python", venv / "bin" / "uavform"
    proc = _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index",
                 "-q", str(wheel)])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    purelib = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"])
                   .stdout.strip())
    here = {sysconfig.get_path("purelib"), sysconfig.get_path("platlib")}
    (purelib / "_uavform_test_dependencies.pth").write_text("".join(f"{p}\n" for p in sorted(here)))

    work = tmp_path / "elsewhere"
    work.mkdir()
    probe = _run([str(python), "-c", "import uavform, uavform.plant, uavform.orchestrator.scenario as s; "
                  "print(uavform.__file__); print(uavform.plant.__file__); print(s.PAPER_SCENARIO); "
                  "print(uavform.__version__)"], cwd=work)
    assert probe.returncode == 0, probe.stderr
    lines = probe.stdout.split()
    for line in lines[:3]:
        assert Path(line).resolve().is_relative_to(venv.resolve()), probe.stdout
    assert lines[3] == "0.1.0"

    version = _run([str(uavform), "--version"], cwd=work)
    assert (version.returncode, version.stdout.strip()) == (0, "uavform 0.1.0"), version.stderr
    listing = _run([str(python), "-m", "uavform", "scenarios"], cwd=work)
    assert listing.returncode == 0, listing.stderr
    assert [line.split()[0] for line in listing.stdout.splitlines()] == ["formation10", "paper", "paper3d", "ring6"]

    # An empty FMU cache: the FMU is compiled from the wheel's C files (package data). The
    # syntheses this environment has cached are copied in (a hit is re-certified by the wheel's
    # own code, without a solver): the paper's gains need not be solved again (1.4 s of CPU);
    # with none cached the wheel's run solves them, as on a new machine.
    synthesis_cache = cache_root() / "synthesis"
    if synthesis_cache.is_dir():
        shutil.copytree(synthesis_cache, tmp_path / "cache" / "uavform" / "synthesis")
    run = _run([str(uavform), "run", "--set", "run.duration=2", "--quiet", "--no-figures"], cwd=work,
               extra_env={"XDG_CACHE_HOME": str(tmp_path / "cache")})
    assert run.returncode == 6, run.stdout + run.stderr  # 2 s from spread starts: not settled
    out = work / "results" / "paper-seed0"
    assert (out / "trajectories.csv").is_file(), run.stdout + run.stderr
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "completed" and meta["git"] is None  # no checkout above an installed wheel
    assert str(out.name) in run.stdout
    assert list((tmp_path / "cache" / "uavform" / "fmu").glob("*/TiltRotorUAV.fmu")), "no FMU was compiled"
