"""comms.network: routing from the graph, lockstep delivery over real UDP, emulation, records.

Every test uses real sockets on 127.0.0.1 and real MAVLink 2 packets.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from uavform.comms.emulation import GilbertElliott, LinkImpairment, Outage
from uavform.comms.messages import NodeId, sampling_time_s, time_boot_ms
from uavform.comms.network import CommsNetwork
from uavform.comms.signing import key_fingerprint
from uavform.controller.graph import CommGraph, paper_graph

H = 0.01  # s, communication step of the master
PAPER_GRAPH = paper_graph()  # Section 4 of the paper (controller.graph)
PAPER_EDGES = [(e.receiver, e.sender) for e in PAPER_GRAPH.edges]  # (receiver, sender)
PAPER_LEADERS = {1: 1, 2: 2}  # uav -> leader (theta = diag(1, 1, 0, 0, 0, 0))
PAIR = CommGraph(2, [(2, 1)], [1, 0])  # 1 -> 2, no leader nodes


def uav_state(i: int, k: int) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """ENU position (m) and velocity (m/s) of UAV i at step k, exactly representable in float32."""
    return (i + k / 8, -0.5 * i + k / 16, 10.0 + i / 4), (k / 32, i / 2, -0.25)


def leader_state(k_leader: int, k: int) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    return (k / 8 + 7 * (k_leader - 1), k / 64 - (k_leader - 1), 0.0), (1.0, 0.25, 0.0)


def expected_senders(edges: list[tuple[int, int]], leader_of: dict[int, int], uav: int) -> set[NodeId]:
    out = {NodeId.uav(j) for i, j in edges if i == uav}
    if uav in leader_of:
        out.add(NodeId.leader(leader_of[uav]))
    return out


def run(
    net: CommsNetwork,
    steps: int,
    on_step: Callable[[int, float], None] | None = None,
) -> None:
    """The master's loop: publish every UAV and leader, deliver, then let the test look."""
    for k in range(steps):
        t = k * H
        for u in net.uavs:
            net.publish_uav_state(t, u.number, *uav_state(u.number, k))
        for leader in net.leaders:
            net.publish_leader_state(t, leader.number, *leader_state(leader.number, k))
        net.deliver(t)
        if on_step is not None:
            on_step(k, t)


def expected_value(sender: NodeId, k: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    return uav_state(sender.number, k) if sender.kind == "uav" else leader_state(sender.number, k)


# ------------------------------------------------------------------------------- (1) ideal links
def test_ideal_links_deliver_every_state_once_in_the_same_step() -> None:
    steps = 150
    with CommsNetwork(PAPER_GRAPH, PAPER_LEADERS, seed=3) as net:

        def look(k: int, t: float) -> None:
            for i in range(1, 7):
                view = net.view(i, t)
                assert set(view) == expected_senders(PAPER_EDGES, PAPER_LEADERS, i)
                for sender, state in view.items():
                    # sampled in this very step, delivered in this very deliver() call
                    assert state.sampling_time == sampling_time_s(time_boot_ms(t))
                    assert state.age == pytest.approx(0.0, abs=1e-12)
                    p, v = expected_value(sender, k)
                    assert tuple(state.position_enu) == p  # bit-identical after ENU->NED->ENU
                    assert tuple(state.velocity_enu) == v

        run(net, steps, look)
        records = net.records()
    assert len(records.links) == 8
    for link in records.links:
        state_type = "LOCAL_POSITION_NED" if link.sender.startswith("uav") else "POSITION_TARGET_LOCAL_NED"
        assert link.sent_by_type[state_type] == steps
        assert link.sent_by_type["HEARTBEAT"] == 2  # t = 0 s and t = 1 s
        assert link.sent == link.delivered == link.accepted == steps + 2
        assert link.accepted_by_type == link.sent_by_type
        assert link.dropped == 0 and link.seq_gaps == 0 and sum(link.rejected.values()) == 0
        assert link.latency.count == steps + 2 and link.latency.max == 0.0
    for node in records.nodes:
        assert node.bad_packets == node.rejected_packets == node.foreign_datagrams == 0
        assert node.states_ignored_duplicate == node.states_ignored_old == 0  # exactly once
        assert node.lost_by_os == node.late_from_os == 0 and node.socket_drops == 0
    assert all(link.lost_by_os == 0 for link in records.links) and records.os_losses()["lost_by_os"] == 0
    # Leaders and UAVs 3..6 receive nothing / only from their in-neighbour.
    assert records.node("leader1").packets_received == 0
    assert records.node("uav3").packets_received == steps + 2


# ----------------------------------------------------------------------------- (2) delay, loss
@pytest.mark.parametrize("delay", [0.05, 0.035])
def test_delay_makes_a_sample_usable_at_t_plus_d(delay: float) -> None:
    first_seen: dict[float, float] = {}
    impaired = {(1, 3): LinkImpairment(delay=delay)}  # (sender, receiver): link 1 -> 3 only
    with CommsNetwork(PAPER_GRAPH, PAPER_LEADERS, seed=3, link_impairments=impaired) as net:

        def look(k: int, t: float) -> None:
            view = net.view(3, t)
            if t < delay - 1e-9:
                assert NodeId.uav(1) not in view
            else:
                first_seen.setdefault(view[NodeId.uav(1)].sampling_time, t)
            assert net.view(4, t)[NodeId.uav(1)].age == pytest.approx(0.0, abs=1e-12)  # 1 -> 4 ideal

        run(net, 100, look)
        link = net.records().link("uav1", "uav3")
    assert len(first_seen) >= 90  # a new sample every step
    for t_sample, t_seen in first_seen.items():
        assert -1e-9 <= t_seen - (t_sample + delay) < H - 1e-9  # within one communication step
    assert link.latency.mean == pytest.approx(delay) and link.latency.max == pytest.approx(delay)
    assert link.latency.p95 == pytest.approx(delay)


def test_received_states_are_the_views_over_real_links() -> None:
    """network.received_states: rows for chosen links equal what view() gives, every step of a
    lossy, delayed flight of datagrams; a pair that is not a link is refused."""
    lossy = LinkImpairment(delay=0.02, jitter=0.01, loss=0.3)
    with CommsNetwork(PAPER_GRAPH, PAPER_LEADERS, seed=4, impairment=lossy, stale_policy="drop",
                      stale_timeout=0.03) as net:
        pairs = [(3, NodeId.uav(1)), (1, NodeId.uav(2)), (1, NodeId.leader(1))]
        store = net.received_states(pairs)
        seen = [0, 0]

        def look(k: int, t: float) -> None:
            present, ages = store.usable(t)
            for row, (receiver, sender) in enumerate(pairs):
                view = net.view(receiver, t)
                assert present[row] == (sender in view)
                seen[bool(present[row])] += 1
                if sender in view:
                    assert ages[row] == view[sender].age
                    assert np.array_equal(store.states[row], [*view[sender].position_enu, *view[sender].velocity_enu])

        run(net, 100, look)
        with pytest.raises(ValueError, match="no link uav4 -> uav3"):
            net.received_states([(3, 4)])
    assert min(seen) > 20  # both usable and dropped rows were checked


@pytest.mark.slow
def test_loss_on_one_link_matches_p_and_spares_the_others() -> None:
    p, n = 0.2, 10_000
    edges = [(2, 1), (3, 1), (1, 2)]  # 2 <- 1, 3 <- 1, 1 <- 2
    lossy = {(1, 2): LinkImpairment(loss=p)}
    with CommsNetwork(CommGraph(3, edges, [1, 0, 0]), seed=11, link_impairments=lossy) as net:
        for k in range(n):
            t = k * H
            net.publish_uav_state(t, 1, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0))
            net.publish_uav_state(t, 2, (4.0, 5.0, 6.0), (0.0, 0.0, 0.0))
            net.deliver(t)
        rec = net.records()
    link = rec.link("uav1", "uav2")
    assert link.sent >= n
    sigma = math.sqrt(p * (1 - p) / link.sent)
    assert abs(link.dropped_bernoulli / link.sent - p) < 3 * sigma
    assert link.delivered == link.accepted == link.sent - link.dropped_bernoulli
    # the receiver's view of the loss, from MAVLink sequence numbers (trailing losses unseen)
    assert link.dropped_bernoulli - 10 <= link.seq_gaps <= link.dropped_bernoulli
    for other in (rec.link("uav1", "uav3"), rec.link("uav2", "uav1")):
        assert other.dropped == 0 and other.seq_gaps == 0
        assert other.delivered == other.accepted == other.sent == link.sent


def test_override_precedence_link_over_sender_over_default() -> None:
    drop_all = LinkImpairment(loss=1.0)
    with CommsNetwork(
        PAPER_GRAPH, PAPER_LEADERS, seed=1,
        impairment=LinkImpairment(delay=0.02),
        sender_impairments={2: drop_all},
        link_impairments={(2, 1): LinkImpairment()},
    ) as net:
        run(net, 50)
        rec = net.records()
    assert rec.link("uav2", "uav5").delivered == rec.link("uav2", "uav6").delivered == 0
    assert rec.link("uav2", "uav1").latency.max == 0.0 and rec.link("uav2", "uav1").dropped == 0
    assert rec.link("uav1", "uav3").latency.max == pytest.approx(0.02)
    assert rec.link("leader1", "uav1").latency.max == pytest.approx(0.02)


def test_publication_rate_and_heartbeats_follow_simulation_time() -> None:
    with CommsNetwork(PAIR, seed=0, rate_hz=25.0) as net:
        published = [net.publish_uav_state(k * H, 1, (0, 0, 0), (0, 0, 0)) for k in range(300)]
        net.deliver(3.0)
        link = net.records().link("uav1", "uav2")
    assert published[:8] == [True, False, False, False, True, False, False, False]
    assert sum(published) == 75  # 3 s at 25 Hz
    assert link.sent_by_type["LOCAL_POSITION_NED"] == 75 and link.sent_by_type["HEARTBEAT"] == 3


# ------------------------------------------------------------------------------ (3) determinism
RICH = LinkImpairment(
    delay=0.02, jitter=0.01, loss=0.1, gilbert_elliott=GilbertElliott(0.05, 0.3),
    outages=(Outage(0.5, 0.7),), duplicate=0.05, reorder=0.05,
)


KEY = bytes(range(32))  # explicit: byte-identical .tlog files (random keys: tests/comms/test_security_key.py)


def fingerprint_of_run(seed: int, tlogs: Path) -> tuple[object, ...]:
    views: list[tuple[object, ...]] = []
    with CommsNetwork(PAPER_GRAPH, PAPER_LEADERS, seed=seed, impairment=RICH,
                      tlog_dir=tlogs, trace=True, key=KEY) as net:

        def look(k: int, t: float) -> None:
            for i in range(1, 7):
                for sender, s in sorted(net.view(i, t).items()):
                    views.append((k, i, sender, s.sampling_time, tuple(s.position_enu)))

        run(net, 300, look)
        rec = net.records()
        events = list(net.events)
    logs = sorted(tlogs.glob("*.tlog"))
    assert [p.name for p in logs] == [f"uav{i}.tlog" for i in range(1, 7)]  # every UAV receives
    return events, rec.link_rows(), rec.node_rows(), views, b"".join(p.read_bytes() for p in logs)


def test_same_seed_same_network_different_seed_different(tmp_path: Path) -> None:
    a = fingerprint_of_run(42, tmp_path / "a")
    b = fingerprint_of_run(42, tmp_path / "b")
    c = fingerprint_of_run(43, tmp_path / "c")
    events, link_rows, node_rows, views, tlog = a
    assert any(e[0] == "lost_bernoulli" for e in events) and any(e[0] == "lost_outage" for e in events)
    assert any(r["duplicated"] for r in link_rows) and any(r["rejected_replay"] for r in link_rows)
    assert a[0] == b[0]  # same sequence of deliveries and drops
    assert a[1] == b[1] and a[2] == b[2] and a[3] == b[3]
    assert a[4] == b[4] and len(tlog) > 10_000  # byte-identical tlogs
    assert c[0] != a[0] and c[4] != a[4]


def test_signing_key_random_or_given_and_only_its_fingerprint_in_records() -> None:
    with CommsNetwork(PAIR, seed=5) as net:
        run(net, 3)
        rec = net.records()
        key = net._key  # the random key, read here only to show that records never hold it
    assert rec.signing and rec.key_fingerprint == key_fingerprint(key) and len(key) == 32
    dump = repr(rec) + repr(rec.link_rows()) + repr(rec.node_rows()) + repr(rec.os_losses())
    assert key.hex() not in dump and repr(key)[2:-1] not in dump
    explicit = bytes(range(32))
    with CommsNetwork(PAIR, seed=5, key=explicit) as net:
        assert net.key_fingerprint == key_fingerprint(explicit)
    with CommsNetwork(PAIR, seed=5, signing=False) as net:
        run(net, 3)
        assert net.records().key_fingerprint is None and net.records().link("uav1", "uav2").accepted == 4


# -------------------------------------------------------------------- (6) information structure
@pytest.mark.parametrize("graph", ["paper", "random"])
def test_views_hold_only_in_neighbours_and_own_leader(graph: str) -> None:
    if graph == "paper":
        n, edges, leader_of = 6, PAPER_EDGES, PAPER_LEADERS
    else:
        rng = np.random.default_rng(4)
        n = 12
        edges = sorted({(int(i), int(j)) for i in range(1, n + 1)
                        for j in rng.choice(n, size=3, replace=False) + 1 if i != j})
        leader_of = {1: 1, 5: 2, 9: 3}
    allowed = {i: expected_senders(edges, leader_of, i) for i in range(1, n + 1)}
    impairment = LinkImpairment(delay=0.01, jitter=0.01, loss=0.3)
    graph = CommGraph(n, edges, [1 if i in leader_of else 0 for i in range(1, n + 1)])
    with CommsNetwork(graph, leader_of, seed=2, impairment=impairment) as net:
        for i in range(1, n + 1):
            assert set(net.senders_of(i)) == allowed[i]

        def look(k: int, t: float) -> None:
            for i in range(1, n + 1):
                view = set(net.view(i, t))
                assert view <= allowed[i]
                if leader_of.get(i) is None:
                    assert not any(s.kind == "leader" for s in view)

        run(net, 120, look)
        for i in range(1, n + 1):
            assert set(net.view(i, 1.2)) == allowed[i]  # everyone got through eventually
        rec = net.records()
    for leader in net.leaders:
        assert rec.node(leader.label).packets_received == 0
    for node in rec.nodes:
        assert node.bad["not_neighbour"] == node.bad["unknown_system"] == 0


# ------------------------------------------------------------------- stale policy, node outages
@pytest.mark.parametrize("policy", ["hold", "drop"])
def test_stale_policy_during_a_link_outage(policy: str) -> None:
    cut = {(1, 3): LinkImpairment(outages=(Outage(0.5, 1.0),))}
    present: dict[int, bool] = {}
    ages: dict[int, float] = {}
    with CommsNetwork(PAPER_GRAPH, PAPER_LEADERS, seed=1, link_impairments=cut,
                      stale_policy=policy, stale_timeout=0.2) as net:

        def look(k: int, t: float) -> None:
            state = net.view(3, t).get(NodeId.uav(1))
            present[k] = state is not None
            if state is not None:
                ages[k] = state.age

        run(net, 150, look)
        assert net.records().link("uav1", "uav3").dropped_outage == 50
    assert all(present[k] for k in range(0, 70))  # up to 0.2 s after the last sample at 0.49 s
    assert ages[69] == pytest.approx(0.20)
    if policy == "hold":
        assert all(present.values()) and ages[99] == pytest.approx(0.50)
    else:
        assert not any(present[k] for k in range(70, 100))
    assert all(present[k] for k in range(100, 150)) and ages[100] == pytest.approx(0.0, abs=1e-12)


def test_a_down_node_neither_publishes_nor_receives() -> None:
    with CommsNetwork(PAPER_GRAPH, PAPER_LEADERS, seed=1,
                      node_outages={1: [Outage(0.2, 0.4)]}) as net:
        run(net, 60)
        rec = net.records()
        assert net.view(3, 0.59)[NodeId.uav(1)].sampling_time == pytest.approx(0.59)
    assert rec.link("uav1", "uav3").sent == 60 - 20 + 1
    assert rec.link("uav2", "uav1").dropped_receiver_down == 20
    assert rec.link("leader1", "uav1").dropped_receiver_down == 20


# ------------------------------------------------------------------------------- validation
def test_bad_configurations_are_refused() -> None:
    """What no domain type guarantees (the graph's ids, edges and theta are CommGraph's)."""
    with pytest.raises(TypeError, match="graph must be a uavform.controller.graph.CommGraph, got range"):
        CommsNetwork(range(1, 3), [(2, 1)], seed=0)  # the former (uav_ids, edges) call
    with pytest.raises(ValueError, match="no link"):
        CommsNetwork(PAIR, seed=0, link_impairments={(2, 1): LinkImpairment()})  # 1 -> 2 only
    with pytest.raises(ValueError, match="leader_of: UAV 2 is not leader-informed"):
        CommsNetwork(PAIR, {2: 1}, seed=0)
    with pytest.raises(ValueError, match="unknown node uav3"):
        CommsNetwork(PAIR, seed=0, node_outages={3: [Outage(0.0, 1.0)]})
    with pytest.raises(ValueError, match=r"^CommsNetwork\.rate_hz: must be > 0 Hz, got 0\.0$"):
        CommsNetwork(PAIR, seed=0, rate_hz=0.0)
    with pytest.raises(ValueError, match=r"^NeighbourTable\.timeout: must be finite, got inf$"):
        CommsNetwork(PAIR, seed=0, stale_timeout=float("inf"))
    with pytest.raises(ValueError):
        CommsNetwork(PAIR, seed=-1)
    with pytest.raises(ValueError):
        CommsNetwork(PAIR, seed=0, key=b"too short")


def test_lockstep_misuse_is_refused_and_close_is_final() -> None:
    net = CommsNetwork(PAIR, seed=0)
    with net:
        net.publish_uav_state(1.0, 1, (0, 0, 0), (0, 0, 0))
        with pytest.raises(ValueError, match="backwards"):
            net.publish_uav_state(0.5, 1, (0, 0, 0), (0, 0, 0))
        net.deliver(1.0)
        with pytest.raises(ValueError, match="backwards"):
            net.deliver(0.5)
        with pytest.raises(KeyError):
            net.publish_uav_state(1.0, 7, (0, 0, 0), (0, 0, 0))
        with pytest.raises(KeyError):
            net.view(7, 1.0)
    with pytest.raises(RuntimeError, match="closed"):
        net.deliver(2.0)
    assert net.records().link("uav1", "uav2").delivered == 2  # records outlive the sockets


def test_datagrams_are_delivered_in_time_order_across_ideal_and_delayed_links() -> None:
    """Ideal links (a FIFO) and impaired ones (a heap) share one delivery order, by delivery
    time, also when senders publish at times that go down across senders."""
    delayed = LinkImpairment(delay=0.005, jitter=0.004)
    with CommsNetwork(PAPER_GRAPH, PAPER_LEADERS, seed=3, trace=True,
                      link_impairments={(1, 3): delayed, (2, 6): delayed}) as net:
        for k in range(40):
            t = k * H
            # UAV 2 publishes first, UAV 1 a little earlier in time (each sender's time still rises).
            net.publish_uav_state(t, 2, *uav_state(2, k))
            net.publish_uav_state(max(0.0, t - 0.003), 1, *uav_state(1, k))
            for leader in net.leaders:
                net.publish_leader_state(t, leader.number, *leader_state(leader.number, k))
            net.deliver(t + 0.002 if k % 3 else t)
        calls: list[list[float]] = [[]]  # delivery times, per deliver call
        for event, t, *_ in net.events:
            if event == "delivered":
                calls[-1].append(t)
            elif event == "sent" and calls[-1]:
                calls.append([])
        assert sum(map(len, calls)) > 300
        assert any(len(set(c)) > 2 for c in calls)  # calls that mix delivery times
        assert all(c == sorted(c) for c in calls)
