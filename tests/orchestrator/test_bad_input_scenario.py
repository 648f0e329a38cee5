"""Bad scenario input (issue 9): huge values, step counts, names, special files, asymmetric
saturation. Every case must end in one ScenarioError line naming the key and what is allowed,
never in a traceback, a hang or a file outside ``--out``."""

from __future__ import annotations

import contextlib
import os
import re
import threading
from pathlib import Path

import pytest

from uavform.orchestrator.scenario import PAPER_SCENARIO, SCHEMA, ScenarioError, load_scenario

SIX = 6  # UAVs of the paper's scenario


def paper_text() -> str:
    return PAPER_SCENARIO.read_text(encoding="utf-8")


# --- A. finite but huge values ----------------------------------------------------------------

HUGE = [
    # (key, value, fragments of the message)
    ("leaders[0].velocity", "[1e39, 0.2]", ["leaders[0].velocity[0]", "[-100, 100]", "m/s"]),
    ("leaders[1].position", "[1e308, 0.0]", ["leaders[1].position[0]", "[-1e5, 1e5]", "m"]),
    ("formation.offsets[2]", "[0.0, -1e308]", ["formation.offsets[2][1]", "[-1e5, 1e5]"]),
    ("run.initial_positions", str([[1e308, 0.0]] + [[0.0, 0.0]] * (SIX - 1)),
     ["run.initial_positions[0][0]", "[-1e5, 1e5]"]),
    ("run.altitude", "1e300", ["run.altitude", "<= 1e4", "m"]),
    ("run.max_distance", "1e300", ["run.max_distance", "<= 1e6"]),
    ("run.initial_spread", "1e300", ["run.initial_spread", "<= 1000"]),
    ("run.verdict_window", "1e300", ["run.verdict_window", "<= 1e5"]),
    ("run.tolerance", "1e300", ["run.tolerance", "<= 1e6"]),
    ("run.oscillation_tolerance", "1e300", ["run.oscillation_tolerance", "<= 1e4"]),
    ("run.duration", "1e300", ["run.duration", "<= 1e5"]),
    ("comms.rate", "1e6", ["comms.rate", "<= 1000", "Hz"]),
    ("comms.heartbeat_rate", "1e6", ["comms.heartbeat_rate", "<= 1000"]),
    ("comms.stale_timeout", "1e300", ["comms.stale_timeout", "<= 60"]),
    ("comms.default.delay", "1e300", ["comms.default.delay", "<= 60", "s"]),
    ("comms.default.jitter", "1e300", ["comms.default.jitter", "<= 60"]),
    ("comms.default.duplicate_delay", "61", ["comms.default.duplicate_delay", "<= 60"]),
    ("comms.default.reorder_delay", "1e300", ["comms.default.reorder_delay", "<= 60"]),
    ("comms.default.outages", "[{start = 0.0, end = 1e300}]",
     ["comms.default.outages[0].end", "<= 1e5"]),
    ("comms.default.outages", "[{start = -1e300, end = 1.0}]",
     ["comms.default.outages[0].start", ">= 0"]),
    ("comms.node_outages", "[{node = 1, start = 1.0, end = 1e300}]",
     ["comms.node_outages[0].end", "<= 1e5"]),
    ("saturation.propeller_force", "[0.0, 1e300]", ["saturation.propeller_force", "<= 1e4", "N"]),
    ("saturation.tilt_torque", "[-1e300, 1e300]", ["saturation.tilt_torque", "<= 1000"]),
    ("graph.edges[0].weight", "1e300", ["graph.edges[0].weight", "<= 1000"]),
    ("synthesis.gain_scale", "1e300", ["synthesis.gain_scale", "[-100, 100]"]),
    ("seed", str(2**64), ["seed", "<= 2^63 - 1"]),
]


@pytest.mark.parametrize(("key", "value", "fragments"), HUGE, ids=[f"{k}={v[:12]}" for k, v, _ in HUGE])
def test_huge_values_are_rejected(key: str, value: str, fragments: list[str], error_of) -> None:
    message = error_of(None, {key: value})
    assert message.startswith(f"{PAPER_SCENARIO}: "), message
    for fragment in fragments:
        assert fragment in message, message


def test_values_at_the_bounds_are_accepted() -> None:
    s = load_scenario(None, {
        "leaders[0].velocity": "[100.0, -100.0]", "leaders[1].position": "[1e5, -1e5]",
        "formation.offsets[2]": "[-1e5, 1e5]", "run.altitude": "1e4", "run.max_distance": "1e6",
        "comms.rate": "1000", "comms.default.delay": "60", "saturation.tilt_torque": "[-1000, 1000]",
        "saturation.propeller_force": "[0, 1e4]", "seed": str(2**63 - 1),
    })
    assert s.formation.leaders[0].velocity == (100.0, -100.0) and s.seed == 2**63 - 1
    # 1e7 steps, the most a flight may take; the paper's leaders (1 m/s) stay within 1e6 m
    s = load_scenario(None, {"run.duration": "1e5", "run.step": "0.01"})
    assert s.run.duration == 1e5


def test_a_plan_that_leaves_the_mavlink_range_is_rejected(error_of) -> None:
    message = error_of(None, {"leaders[0].velocity": "[100.0, 0.0]", "run.duration": "1e5"})
    assert "run.duration (set by override): UAV 1's planned position" in message, message
    assert "1e+07 m from the origin at t = 100000 s" in message and "1e6 m" in message, message


def test_every_bounded_number_documents_its_bound() -> None:
    """The physical keys name an upper bound in SCHEMA's allowed text (and so in the docs)."""
    bounded = ("leaders[].position", "leaders[].velocity", "formation.offsets", "run.altitude",
               "run.duration", "run.step", "run.max_distance", "run.initial_positions",
               "run.initial_spread", "comms.rate", "comms.heartbeat_rate", "comms.stale_timeout",
               "comms.default.delay", "comms.links[].jitter", "saturation.propeller_force",
               "saturation.tilt_torque")
    by_path = {spec.path: spec for spec in SCHEMA}
    for path in bounded:
        assert re.search(r"<= |\[-?[0-9.e]+, [0-9.e]+\]", by_path[path].allowed), path


def test_a_five_thousand_digit_integer_is_one_line(error_of) -> None:
    message = error_of(None, {"seed": "9" * 5000})
    assert "seed" in message and len(message) < 400


def test_a_five_thousand_digit_integer_in_the_file_is_one_line(tmp_path: Path, error_of) -> None:
    path = tmp_path / "long.toml"
    path.write_text(paper_text().replace("seed = 0", "seed = " + "9" * 5000), encoding="utf-8")
    message = error_of(path)
    assert message.startswith(f"{path}: invalid TOML") and len(message) < 400


# --- A. duration and step ---------------------------------------------------------------------


def test_too_many_steps_is_rejected_before_any_arithmetic_overflows(error_of) -> None:
    message = error_of(None, {"run.duration": "1e5", "run.step": "1e-4"})  # 1e9 steps
    assert "run.step (set by override)" in message and "at most 1e7 steps" in message, message
    message = error_of(None, {"run.duration": "1e300", "run.step": "1e-10"})  # was OverflowError
    assert "run.duration (set by override)" in message, message


@pytest.mark.parametrize(("step", "fragment"), [("2.0", "<= 1 s"), ("1e-5", ">= 0.0001 s")])
def test_step_bounds(step: str, fragment: str, error_of) -> None:
    message = error_of(None, {"run.step": step})
    assert "run.step (set by override)" in message and fragment in message, message


def test_a_duration_that_is_not_a_whole_number_of_steps_is_rejected(error_of) -> None:
    message = error_of(None, {"run.duration": "1", "run.step": "0.7"})  # flew 0.7 s
    assert "run.duration (set by override): must be a whole number of run.step" in message, message
    assert "0.7" in message and "1.4" in message, message  # the nearest whole multiples


@pytest.mark.parametrize(("duration", "step"), [("0.3", "0.1"), ("0.05", "0.01"), ("60", "0.01"),
                                                 ("2.5", "0.005"), ("1e-4", "1e-4")])
def test_float_rounding_of_whole_step_counts_is_tolerated(duration: str, step: str) -> None:
    s = load_scenario(None, {"run.duration": duration, "run.step": step})
    assert s.run.duration == float(duration)


# --- A. names -----------------------------------------------------------------------------------

BAD_NAMES = ["../escaped", "/tmp/absolute", "a" * 65, "n" * 300, "a\u0000b", ".", "..", ".hidden", "a/b",
             "a b", "naïve", "x\ny"]


@pytest.mark.parametrize("name", BAD_NAMES, ids=[repr(n)[:20] for n in BAD_NAMES])
def test_bad_names_are_rejected(tmp_path: Path, name: str, error_of) -> None:
    escaped = name.replace("\\", "\\\\").replace('"', '\\"').replace("\u0000", "\\u0000") \
        .replace("\n", "\\n")
    path = tmp_path / "named.toml"
    path.write_text(paper_text().replace('name = "paper"', f'name = "{escaped}"'), encoding="utf-8")
    message = error_of(path)
    assert message.startswith(f"{path}: name: "), message
    assert "letters, digits" in message and "64" in message, message


@pytest.mark.parametrize("name", ["paper", "chain-3_v1.2", "a" * 64, "A0"])
def test_good_names(name: str) -> None:
    assert load_scenario(None, {"name": f'"{name}"'}).name == name


def test_name_from_a_bad_file_name(tmp_path: Path, error_of) -> None:
    path = tmp_path / "a b.toml"
    path.write_text(paper_text().replace('name = "paper"', ""), encoding="utf-8")
    message = error_of(path)
    assert message.startswith(f"{path}: name: "), message
    assert "'a b'" in message and "file name" in message and "name = " in message, message
    good = tmp_path / "a-b.toml"
    good.write_text(paper_text().replace('name = "paper"', ""), encoding="utf-8")
    assert load_scenario(good).name == "a-b"


def test_name_override_with_path_traversal(error_of) -> None:
    message = error_of(None, {"name": "../escaped"})
    assert "name (set by override): " in message, message


# --- A. what is read ----------------------------------------------------------------------------


def _load_with_deadline(path: Path, seconds: float = 5.0) -> str:
    """The ScenarioError message of loading ``path``; fails (and unblocks the reader) if
    loading has not returned within ``seconds``."""
    outcome: dict[str, BaseException | None] = {}

    def target() -> None:
        try:
            load_scenario(path)
            outcome["error"] = None
        except BaseException as exc:  # noqa: BLE001 - reported below
            outcome["error"] = exc

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        if path.is_fifo():  # give the blocked open() a writer so that the thread ends
            with contextlib.suppress(OSError):
                os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
        pytest.fail(f"load_scenario({path}) did not return within {seconds} s")
    error = outcome["error"]
    assert isinstance(error, ScenarioError), repr(error)
    message = str(error)
    assert "\n" not in message
    return message


def test_a_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    message = _load_with_deadline(fifo)
    assert message.startswith(f"{fifo}: ") and "not a regular file" in message, message


def test_an_endless_device_is_refused() -> None:
    message = _load_with_deadline(Path("/dev/zero"))
    assert message.startswith("/dev/zero: ") and "not a regular file" in message, message


def test_a_directory_is_refused(tmp_path: Path) -> None:
    message = _load_with_deadline(tmp_path)
    assert message.startswith(f"{tmp_path}: ") and "directory" in message, message


def test_a_file_over_the_size_limit_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "big.toml"
    path.write_text(paper_text() + "#" * (1 << 20) + "\n", encoding="utf-8")  # valid TOML
    message = _load_with_deadline(path)
    assert "larger than 1 MiB" in message, message


# --- A. saturation ----------------------------------------------------------------------------


def test_asymmetric_tilt_torque_is_rejected(error_of) -> None:
    message = error_of(None, {"saturation.tilt_torque": "[-2.0, 5.0]"})
    assert "saturation.tilt_torque (set by override): must be symmetric" in message, message
    assert "tau_max" in message and "[-2.0, 5.0]" in message, message
    s = load_scenario(None, {"saturation.tilt_torque": "[-2.0, 2.0]"})
    assert s.plant_parameters()["tau_max"] == 2.0


# --- the command line: exit 2, one line, nothing written --------------------------------------


@pytest.mark.parametrize(("settings", "fragment"), [
    (["leaders[0].velocity=[1e39, 0.2]"], "leaders[0].velocity[0]"),
    (["run.altitude=1e300"], "run.altitude"),
    (["name=../escaped"], "name (set by override)"),
    (["run.duration=1e300", "run.step=1e-10"], "run.duration"),
])
def test_cli_rejects_bad_values_and_writes_nothing(tmp_path: Path, cli, settings: list[str],
                                                   fragment: str) -> None:
    out = tmp_path / "out"
    sets = [arg for s in ["run.step=0.1", 'synthesis.gains="paper"', *settings] for arg in ("--set", s)]
    code, stdout, stderr = cli("run", "--quiet", "--out", str(out), *sets)
    assert code == 2, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavform: error: ") and fragment in lines[0], stderr
    assert stdout == ""
    assert not out.exists() and not (tmp_path / "escaped-seed0").exists()
    assert list(tmp_path.iterdir()) == []
