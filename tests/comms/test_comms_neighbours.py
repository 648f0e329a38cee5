"""comms.neighbours: latest state per sender by sampling time, age, stale policy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavform.comms.messages import NodeId, StateSample
from uavform.comms.neighbours import NeighbourTable, ReceivedStates

A, B = NodeId.uav(2), NodeId.leader(1)


def s(t: float, x: float = 0.0) -> StateSample:
    return StateSample(t, (x, 0.0, 0.0), (1.0, 0.0, 0.0))


def test_latest_by_sampling_time() -> None:
    table = NeighbourTable()
    assert table.view(0.0) == {} and table.age(A, 0.0) == math.inf
    assert table.update(A, s(0.10, 1.0))
    assert table.update(A, s(0.30, 3.0))
    assert not table.update(A, s(0.20, 2.0))  # older: reordered on the link
    assert not table.update(A, s(0.30, 9.0))  # same sampling time: duplicate
    assert (table.ignored_old, table.ignored_duplicate, table.updates) == (1, 1, 2)
    v = table.view(0.35)
    assert list(v) == [A]
    assert v[A].sampling_time == 0.30 and v[A].position_enu[0] == 3.0
    assert v[A].age == pytest.approx(0.05)
    np.testing.assert_array_equal(v[A].velocity_enu, [1.0, 0.0, 0.0])


def test_view_returns_copies() -> None:
    table = NeighbourTable()
    table.update(A, s(0.1, 1.0))
    table.view(0.1)[A].position_enu[0] = 99.0
    assert table.view(0.1)[A].position_enu[0] == 1.0


def test_hold_keeps_stale_neighbours_with_their_age() -> None:
    table = NeighbourTable("hold", timeout=0.5)
    table.update(A, s(0.0))
    assert table.view(100.0)[A].age == 100.0


def test_drop_removes_neighbours_older_than_timeout() -> None:
    table = NeighbourTable("drop", timeout=0.5)
    table.update(A, s(0.0))
    table.update(B, s(0.4))
    assert set(table.view(0.5)) == {A, B}  # age == timeout is still usable
    assert set(table.view(0.51)) == {B}
    assert set(table.view(1.0)) == set()
    table.update(A, s(0.9))  # a fresh message brings it back
    assert set(table.view(1.0)) == {A}


def test_rejects_bad_policy() -> None:
    with pytest.raises(ValueError):
        NeighbourTable("forget")
    with pytest.raises(ValueError):
        NeighbourTable("drop", timeout=0.0)


@pytest.mark.parametrize("policy", ["hold", "drop"])
def test_received_states_follow_the_table_and_its_policy(policy: str) -> None:
    """Rows attached to a table hold its accepted entries (not the refused ones) and are usable
    exactly when the table's view has the entry, with the view's age."""
    rng = np.random.default_rng(2)
    table = NeighbourTable(policy, 0.05)
    store = ReceivedStates([(NodeId.uav(1), A), (NodeId.uav(1), B)], policy, 0.05)
    table.update(B, s(0.01, 7.0))
    table.attach(A, store, 0)
    table.attach(B, store, 1)  # an entry before attaching is copied at once
    assert store.sampling_time.tolist() == [-math.inf, 0.01] and store.states[1, 0] == 7.0
    t = 0.0
    for _ in range(300):
        t += 0.01
        sender = A if rng.random() < 0.5 else B
        if rng.random() < 0.4:  # a state sampled up to 0.12 s ago, sometimes older than the entry
            table.update(sender, s(max(0.0, t - rng.uniform(0.0, 0.12)), float(rng.normal())))
        present, ages = store.usable(t)
        view = table.view(t)
        for k, node in enumerate((A, B)):
            assert present[k] == (node in view)
            if node in view:
                assert ages[k] == view[node].age
                assert np.array_equal(store.states[k], [*view[node].position_enu, *view[node].velocity_enu])
