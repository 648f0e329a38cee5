"""The lockstep master (orchestrator/cosim/master.py): six real FMUs, the formation law and real
MAVLink links (short flights)."""

from __future__ import annotations

import signal

import numpy as np
import pytest

from uavform.comms.emulation import LinkImpairment
from uavform.comms.messages import NodeId
from uavform.comms.network import CommsNetwork
from uavform.controller.graph import CommGraph
from uavform.controller.law import FormationLaws, FormationPlan, LeaderPlan
from uavform.controller.synthesis_cache import cached_synthesize
from uavform.orchestrator.cosim.columns import LOG_COLUMNS
from uavform.orchestrator.cosim.master import LOG_BLOCK_STEPS, _Received, fly
from uavform.orchestrator.scenario import load_scenario
from uavform.orchestrator.runs.signals import handle_termination


@pytest.fixture(scope="module")
def setup(tiltrotor_fmu):
    scenario = load_scenario()
    graph = scenario.graph
    gains = cached_synthesize(graph, scenario.design_weights())  # synthesize's gains bit for bit, solved once per cache
    plan = scenario.formation
    return scenario, graph, gains, plan, tiltrotor_fmu


def run(setup, duration: float, Kr=None, Kc=None, plant_parameters=None, max_distance=None):
    """Fly the paper's scenario from its asymmetric starts (paper.toml: run.initial_spread = 1 m)."""
    scenario, graph, gains, plan, fmu = setup
    r = scenario.run
    with CommsNetwork(**scenario.network_kwargs()) as net:
        return fly(fmu, graph, gains.Kr if Kr is None else Kr, gains.Kc if Kc is None else Kc, plan, net,
                   scenario.initial_positions(), duration=duration, step=r.step, altitude=r.altitude,
                   max_distance=r.max_distance if max_distance is None else max_distance,
                   plant_parameters=scenario.plant_parameters() if plant_parameters is None else plant_parameters)


@pytest.fixture(scope="module")
def eight_seconds(setup) -> np.ndarray:
    """The log of an 8 s flight of the paper's scenario (completed), flown once: the tests below
    read it (the first test) or compare other flights with its first steps (lockstep: the same
    start, the same steps, whatever the duration)."""
    flight = run(setup, 8.0)
    assert flight.status == "completed"
    return flight.array()


@pytest.mark.slow
def test_short_flight_reduces_the_formation_error(setup, eight_seconds) -> None:
    A = eight_seconds
    assert A.shape[1] == len(LOG_COLUMNS)
    err = np.hypot(A[:, LOG_COLUMNS.index("ex")], A[:, LOG_COLUMNS.index("ey")])
    t = A[:, 0]
    assert err[t == 0].max() > 1.0 and err[t == t.max()].max() < err[t == 0].max()
    f = A[:, [LOG_COLUMNS.index(f"f{i}") for i in range(1, 5)]]
    assert f.min() >= 0.0 and f.max() <= 20.0
    # The starts are the scenario's (spread, so not all the same offset from the plan).
    expected = setup[0].initial_positions()
    for row in A[t == 0]:
        assert tuple(row[2:5]) == pytest.approx(expected[int(row[1])], abs=1e-9)
    e0 = A[t == 0][:, [LOG_COLUMNS.index("ex"), LOG_COLUMNS.index("ey")]]
    assert np.ptp(e0, axis=0).min() > 0.1
    # n = 2: no vertical command; ez, evz are the altitude hold's errors, small.
    assert np.all(A[:, LOG_COLUMNS.index("az_cmd")] == 0.0)
    assert np.abs(A[:, LOG_COLUMNS.index("ez")]).max() < 0.5


def test_lockstep_is_deterministic(setup, eight_seconds) -> None:
    """A second flight, in new FMU instances and on new sockets, repeats the first's steps bit
    for bit (its first 2 s: the same steps whatever the duration)."""
    again = run(setup, 2.0).array()
    assert len(again) == 201 * setup[1].N and np.array_equal(again, eight_seconds[:len(again)])


def test_reversed_gains_diverge_with_a_status(setup) -> None:
    _, _, gains, _, _ = setup
    flight = run(setup, 60.0, Kr=-gains.Kr, Kc=-gains.Kc, max_distance=20.0)
    assert flight.status == "diverged" and "from its planned position (bound 20 m)" in flight.message
    assert flight.array()[:, 0].max() < 60.0


def test_inconsistent_dimension_is_rejected_before_flight(setup) -> None:
    scenario, _, gains, _, _ = setup
    with pytest.raises(ValueError, match="must be 2 x 4"):
        run(setup, 1.0, Kr=np.zeros((3, 6)), Kc=np.zeros((3, 6)))
    plan3 = FormationPlan(tuple((*h, 0.0) for h in scenario.formation.offsets), scenario.formation.groups,
                          tuple(LeaderPlan((*l.position, 2.0), (*l.velocity, 0.0)) for l in scenario.formation.leaders),
                          dimension=3)
    with pytest.raises(ValueError, match="alt_hold = 0"):
        run((*setup[:3], plan3, setup[4]), 1.0, Kr=np.zeros((3, 6)), Kc=np.zeros((3, 6)))


def test_a_plant_that_fails_mid_flight_ends_the_run_as_diverged(setup) -> None:
    """An implausible tilt inertia makes the tilt joint numerically unstable: the FMU refuses
    the step (non-finite state); the flight ends as diverged with the FMU's message, keeping
    what was logged, instead of raising."""
    scenario = setup[0]
    flight = run(setup, 2.0, plant_parameters={**scenario.plant_parameters(), "tilt_inertia": 1e-12})
    assert flight.status == "diverged"
    assert flight.message.startswith("UAV ") and "the plant FMU failed" in flight.message
    assert "non-finite" in flight.message and len(flight.array()) >= 6


def test_the_log_reaches_the_sink_in_whole_steps_up_to_an_interrupt(setup, eight_seconds) -> None:
    """The master hands its rows over in blocks of whole steps (LOG_BLOCK_STEPS, the last one
    shorter); an interrupt mid-block still hands over every step flown, the same rows as an
    uninterrupted flight's first steps (the 8 s flight's, kept without a sink)."""
    scenario, graph, gains, plan, fmu = setup
    r = scenario.run
    steps_flown = LOG_BLOCK_STEPS + 37  # interrupted in the second block

    def fly_with(sink, stop_after=None):
        def on_step(t: float) -> None:
            if stop_after is not None and t >= (stop_after - 0.5) * r.step:
                raise KeyboardInterrupt
        with CommsNetwork(**scenario.network_kwargs()) as net:
            return fly(fmu, graph, gains.Kr, gains.Kc, plan, net, scenario.initial_positions(),
                       duration=(LOG_BLOCK_STEPS + 50) * r.step, step=r.step, altitude=r.altitude,
                       max_distance=r.max_distance, plant_parameters=scenario.plant_parameters(),
                       log_sink=sink, on_step=on_step)

    blocks: list[np.ndarray] = []
    flight = fly_with(blocks.append, stop_after=steps_flown)
    assert flight.status == "interrupted" and flight.steps_logged == steps_flown + 1  # t = 0 .. the interrupt
    assert [len(b) for b in blocks] == [LOG_BLOCK_STEPS * graph.N, (steps_flown + 1 - LOG_BLOCK_STEPS) * graph.N]
    logged = np.concatenate(blocks)
    times = logged[:, 0].reshape(-1, graph.N)
    assert np.all(times == times[:, :1]) and np.allclose(times[:, 0], np.arange(steps_flown + 1) * r.step)
    assert len(eight_seconds) > len(logged) and np.array_equal(logged, eight_seconds[:len(logged)])


@pytest.mark.parametrize("steps", [3 * LOG_BLOCK_STEPS, LOG_BLOCK_STEPS + 10])
def test_an_interrupt_during_a_hand_over_waits_for_the_whole_block(setup, steps: int) -> None:
    """SIGTERM (as `uavform run` handles it) arriving while a block is handed to the sink: the
    block is handed over whole, then the flight ends as interrupted, with every step flown
    logged. With ``LOG_BLOCK_STEPS + 10`` steps the signal lands in the last, partial hand-over
    of a flight that has flown every step."""
    scenario, graph, gains, plan, fmu = setup
    r = scenario.run
    blocks: list[np.ndarray] = []

    def sink(rows: np.ndarray) -> None:
        if len(blocks) == 1:
            signal.raise_signal(signal.SIGTERM)  # held back until this call returns
        blocks.append(rows.copy())

    with handle_termination(), CommsNetwork(**scenario.network_kwargs()) as net:
        flight = fly(fmu, graph, gains.Kr, gains.Kc, plan, net, scenario.initial_positions(),
                     duration=steps * r.step, step=r.step, altitude=r.altitude, max_distance=r.max_distance,
                     plant_parameters=scenario.plant_parameters(), log_sink=sink)
    assert flight.status == "interrupted"
    logged = 2 * LOG_BLOCK_STEPS if steps > 2 * LOG_BLOCK_STEPS else steps + 1
    assert flight.steps_logged == logged and sum(len(b) for b in blocks) == logged * graph.N
    times = np.concatenate(blocks)[:, 0]
    assert np.allclose(times[::graph.N], np.arange(logged) * r.step)


def test_the_laws_terms_are_what_the_real_links_delivered() -> None:
    """What the master gives the laws per term (slots, then leader rows) is each receiver's view
    over real lossy links, every step; a leader-informed UAV whose leader the network leaves out
    has a leader row that is never usable."""
    graph = CommGraph(4, [(2, 1), (3, 1), (4, 2), (1, 2), (3, 4)], [1, 1, 0, 0])
    plan = FormationPlan(((0, 0), (1, 0), (0, 1), (1, 1)), (1, 1, 1, 1), (LeaderPlan((0.0, 0.0), (1.0, 0.0)),), 2)
    laws = FormationLaws(graph, np.ones((2, 4)), np.ones((2, 4)), plan)
    lossy = LinkImpairment(delay=0.02, jitter=0.01, loss=0.3)
    with CommsNetwork(graph, {1: 1}, seed=2, impairment=lossy) as net:  # UAV 2 (theta = 1) gets no leader
        received = _Received(net, laws, [0, 1, 3, 4])
        terms = [*laws.slots, *((i, None) for i in laws.informed)]
        seen = 0
        for k in range(60):
            t = k * 0.01
            for i in range(1, 5):
                net.publish_uav_state(t, i, (i + t, 2.0 * i, 10.0), (1.0, -0.5 * i, 0.0))
            net.publish_leader_state(t, 1, (t, 0.0, 10.0), (1.0, 0.0, 0.0))
            net.deliver(t)
            states, present, ages = received(t)
            for row, (i, j) in enumerate(terms):
                view = net.view(i, t)
                sender = NodeId.uav(j) if j is not None else NodeId.leader(1)
                assert present[row] == (sender in view and not (i == 2 and j is None)), (t, i, j)
                if present[row]:
                    seen += 1
                    state = view[sender]
                    assert ages[row] == state.age
                    assert np.array_equal(states[row], [*state.position_enu[:2], *state.velocity_enu[:2]])
    assert laws.informed == (1, 2) and seen > 100
