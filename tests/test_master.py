"""The lockstep master: six real FMUs, the formation law and real MAVLink links (short flights)."""

from __future__ import annotations

import numpy as np
import pytest

from comms.network import CommsNetwork
from controller.law import FormationPlan
from controller.synthesis import synthesize
from orchestrator.master import LOG_COLUMNS, fly
from orchestrator.scenario import load_scenario
from plant.fmu_build import build_fmu
from plant.fmu_runner import ExtractedFMU
from plant.tiltrotor_fmu import tiltrotor_spec


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    scenario = load_scenario()
    graph = scenario.comm_graph()
    gains = synthesize(graph, scenario.design_weights())
    plan = scenario.formation_plan()
    path = build_fmu(tiltrotor_spec(), tmp_path_factory.mktemp("fmu") / "TiltRotorUAV.fmu")
    with ExtractedFMU(path) as fmu:
        yield scenario, graph, gains, plan, fmu


def start(plan: FormationPlan) -> dict[int, tuple[float, float]]:
    out = {}
    for i in range(1, 7):
        p, _ = plan.leaders[plan.groups[i - 1] - 1].state(0.0)
        out[i] = tuple(p + plan.offset(i) + np.array([-1.0, 0.5]))
    return out


def run(setup, duration: float, Kr=None, Kc=None):
    scenario, graph, gains, plan, fmu = setup
    with CommsNetwork(**scenario.network_kwargs()) as net:
        return fly(fmu, graph, gains.Kr if Kr is None else Kr, gains.Kc if Kc is None else Kc, plan, net,
                   start(plan), duration=duration)


def test_short_flight_reduces_the_formation_error(setup) -> None:
    flight = run(setup, 8.0)
    assert flight.status == "completed"
    A = flight.array()
    assert A.shape[1] == len(LOG_COLUMNS)
    err = np.hypot(A[:, LOG_COLUMNS.index("ex")], A[:, LOG_COLUMNS.index("ey")])
    t = A[:, 0]
    assert err[t == 0].max() > 1.0 and err[t == t.max()].max() < err[t == 0].max()
    f = A[:, [LOG_COLUMNS.index(f"f{i}") for i in range(1, 5)]]
    assert f.min() >= 0.0 and f.max() <= 20.0


def test_lockstep_is_deterministic(setup) -> None:
    a, b = run(setup, 2.0), run(setup, 2.0)
    assert np.array_equal(a.array(), b.array())


def test_reversed_gains_diverge_with_a_status(setup) -> None:
    _, _, gains, _, _ = setup
    flight = run(setup, 60.0, Kr=-gains.Kr, Kc=-gains.Kc)
    assert flight.status == "diverged" and "UAV" in flight.message
