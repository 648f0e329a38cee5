"""The ``uavform synthesize`` command line: two cases as a real subprocess, as a user runs it,
the rest in this process (the same ``main``, without a second of interpreter start-up each)."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from uavform.orchestrator.cli import main
from uavform.orchestrator.scenario import PAPER_SCENARIO

REQUIRED_KEYS = {"Kr", "Kc", "mu", "gamma", "solver", "fallback_reason", "certificate", "seconds", "constrained", "depth_weight"}
CERT_KEYS = {"lmi_max_eig", "J_min_eig", "spectral_abscissa", "hinf_norm",
             "max_frequency", "min_damping", "gain_norm", "constraints"}  # the default max_frequency: checked


def uavform(*args: str, real_process: bool = False) -> subprocess.CompletedProcess:
    """``uavform ARGS``: exit code, stdout and stderr, in a real subprocess or in this one."""
    if real_process:
        return subprocess.run([sys.executable, "-m", "uavform", *args], capture_output=True,
                              text=True, timeout=300)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse's usage errors end the process with their code
            code = int(exc.code)
    return subprocess.CompletedProcess(["uavform", *args], code, out.getvalue(), err.getvalue())


def scenario_with(tmp_path: Path, old: str, new: str) -> Path:
    """The paper's scenario with one text substitution (which must apply)."""
    text = PAPER_SCENARIO.read_text()
    assert old in text, old
    path = tmp_path / "variant.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def assert_clean_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("uavform: error: ")
    assert "Traceback" not in proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.mark.parametrize("solver", [pytest.param("casadi", marks=pytest.mark.slow), "clarabel"])  # casadi: a real process
def test_json_output(solver) -> None:
    proc = uavform("synthesize", "--solver", solver, "--json", real_process=solver == "casadi")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)  # exactly one JSON object, nothing else on stdout
    assert set(result) == REQUIRED_KEYS
    assert set(result["certificate"]) == CERT_KEYS
    assert result["solver"] == solver and result["fallback_reason"] is None
    assert len(result["Kr"]) == 2 and len(result["Kr"][0]) == 4
    assert result["gamma"] == pytest.approx(result["mu"] ** 0.5)
    cert = result["certificate"]
    assert cert["lmi_max_eig"] < 0 < cert["J_min_eig"] and cert["spectral_abscissa"] < 0
    assert cert["hinf_norm"] <= result["gamma"]


def test_table_output_default_scenario() -> None:
    proc = uavform("synthesize")
    assert proc.returncode == 0, proc.stderr
    for word in ("Kr", "Kc", "gamma", "backend", "casadi", "PASSED", "H-inf"):
        assert word in proc.stdout


def test_paper_gains() -> None:
    proc = uavform("synthesize", "--gains", "paper", "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["solver"] == "paper"
    assert result["Kr"][0] == [-1.4428, 0.0, -13.0127, 0.0]
    assert result["certificate"]["spectral_abscissa"] == pytest.approx(-0.1114, abs=5e-4)
    assert result["certificate"]["hinf_norm"] > 0 and result["stable"] is True
    # the bound Theorem 1's LMI certifies for the given gains, at least the true norm
    assert result["gamma"] == pytest.approx(result["mu"] ** 0.5)
    assert result["gamma"] >= result["certificate"]["hinf_norm"]
    assert result["certificate"]["lmi_max_eig"] < 0 < result["certificate"]["J_min_eig"]


def test_paper_gains_table() -> None:
    proc = uavform("synthesize", "--gains", "paper")
    assert proc.returncode == 0, proc.stderr
    assert "stable" in proc.stdout and "spectral abscissa" in proc.stdout and "-0.0000" not in proc.stdout
    assert "gamma (LMI bound)      3.19" in proc.stdout


def test_unreachable_uav(tmp_path) -> None:
    path = scenario_with(tmp_path, "{ receiver = 6, sender = 2, weight = 1.0 },", "")
    assert_clean_error(uavform("synthesize", str(path), real_process=True), "UAV(s) 6 cannot be reached")


def test_theta_all_zero(tmp_path) -> None:
    path = scenario_with(tmp_path, "theta = [1, 1, 0, 0, 0, 0]", "theta = [0, 0, 0, 0, 0, 0]")
    assert_clean_error(uavform("synthesize", str(path)), "theta is all zero")


def test_weight_matrix_of_wrong_shape(tmp_path) -> None:
    path = scenario_with(tmp_path, 'gains = "synthesize"',
                         'gains = "synthesize"\nD = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]')
    assert_clean_error(uavform("synthesize", str(path)), "synthesis.D", "expected a 4 x 2 matrix")


#: Two UAVs (1 <- leader, 2 <- 1): the smallest graph with a follower. An infeasible synthesis
#: solves the LMI for every depth weight; with the paper's six UAVs that took 9 s of IPOPT (and
#: logged "still running" on a busy host), with two about 1 s less CPU and a third of the time.
TWO_UAVS = """name = "two"
[graph]
uavs = 2
theta = [1, 0]
edges = [{ receiver = 2, sender = 1, weight = 1.0 }]
[formation]
groups = [1, 1]
offsets = [[0.0, 0.0], [1.0, -1.0]]
[[leaders]]
position = [0.0, 0.0]
velocity = [1.0, 0.2]
[synthesis]
gains = "synthesize"
"""


def test_infeasible_problem(tmp_path) -> None:
    """No gains reach gamma 1.4: at DC the command cancels Omega, so z holds 1.5 Omega (D's
    1.5 I), whatever the Lyapunov matrix's depth weight and whatever the graph (two UAVs here:
    every depth weight is still solved, each a smaller LMI)."""
    path = tmp_path / "two.toml"
    path.write_text(TWO_UAVS.replace('gains = "synthesize"', 'gains = "synthesize"\nmax_gamma = 1.4'))
    assert_clean_error(uavform("synthesize", str(path)), "infeasible", "every depth weight")


def test_infeasible_problem_with_clarabel_names_best_gamma(tmp_path) -> None:
    path = scenario_with(tmp_path, 'gains = "synthesize"', 'gains = "synthesize"\nmax_gamma = 2.0\ndepth_weight = 1.0')
    assert_clean_error(uavform("synthesize", str(path), "--solver", "clarabel"),
                       "infeasible with gamma <= 2", "smallest achievable gamma is 3.1")


def test_missing_scenario_file(tmp_path) -> None:
    assert_clean_error(uavform("synthesize", str(tmp_path / "nope.toml")), "nope.toml")


def test_bad_solver_option() -> None:
    proc = uavform("synthesize", "--solver", "mosek")
    assert proc.returncode == 2 and "invalid choice: 'mosek'" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_no_command_is_usage_error() -> None:
    proc = uavform()
    assert proc.returncode == 2


@pytest.mark.parametrize("argv", [["-v", "scenarios"], ["scenarios", "-v"], ["scenarios", "show", "paper", "-v"],
                                  ["run", "--quiet", "-v"]])
def test_verbose_before_or_after_the_subcommand(argv) -> None:
    from uavform.orchestrator.cli.parser import build_parser

    assert build_parser().parse_args(argv).verbose is True
    assert build_parser().parse_args([a for a in argv if a != "-v"]).verbose is False


@pytest.mark.slow
def test_progress_bar_only_on_a_terminal(tmp_path, cli) -> None:
    """Not on a pipe or a file (logs stay clean); on a real terminal (a pty) it draws."""
    import fcntl
    import os
    import pty
    import struct
    import termios

    code, _, err = cli("run", "--set", "run.duration=0.3", "--no-figures", "--out", str(tmp_path / "pipe"))
    assert code == 6 and "step/s" not in err and "\r" not in err
    primary, secondary = pty.openpty()
    fcntl.ioctl(secondary, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))  # a real terminal's size
    proc = subprocess.Popen([sys.executable, "-m", "uavform", "run", "--set", "run.duration=0.3", "--no-figures", "--out",
                             str(tmp_path / "tty")], stdout=subprocess.DEVNULL, stderr=secondary)
    os.close(secondary)
    drawn = b""
    while True:
        try:
            chunk = os.read(primary, 4096)
        except OSError:  # EIO: the child closed the terminal
            break
        if not chunk:
            break
        drawn += chunk
    os.close(primary)
    assert proc.wait(timeout=120) == 6  # 0.3 s: not settled
    assert b"step" in drawn and b"\r" in drawn
