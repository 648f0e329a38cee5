"""The signing key is secret: a fresh random key per network, and nothing but signatures depends on it.

Issue 9, item 1: the key used to be derived from the seed (public, e.g. seed 0 in
uavform/scenarios/paper.toml), so anyone could sign packets. Now every network draws its own key from the
OS CSPRNG unless one is given; records, views and the CSV rows do not depend on it, only the
signature bytes (and so the .tlog) do.
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Callable
from pathlib import Path

import pytest

from uavform.comms.emulation import GilbertElliott, LinkImpairment, Outage
from uavform.comms.network import CommsNetwork
from uavform.controller.graph import CommGraph
from uavform.comms.signing import KEY_LEN, key_fingerprint

H = 0.01
RICH = LinkImpairment(delay=0.02, jitter=0.01, loss=0.1, gilbert_elliott=GilbertElliott(0.05, 0.3),
                      outages=(Outage(0.5, 0.7),), duplicate=0.05, reorder=0.05)


def seed_derived_key(seed: int) -> bytes:
    """The key the network used to derive from the seed (public knowledge: it is in git history)."""
    return hashlib.sha256(b"uavform/comms/mavlink2-signing-key/v1\x00" + str(seed).encode("ascii")).digest()


def fly(net: CommsNetwork, steps: int) -> list[tuple[object, ...]]:
    views: list[tuple[object, ...]] = []
    for k in range(steps):
        t = k * H
        for i in range(1, 7):
            net.publish_uav_state(t, i, (i + k / 8, -0.5 * i, 10.0), (k / 32, i / 2, -0.25))
        for leader in (1, 2):
            net.publish_leader_state(t, leader, (k / 8, float(leader), 0.0), (1.0, 0.25, 0.0))
        net.deliver(t)
        for i in range(1, 7):
            for sender, s in sorted(net.view(i, t).items()):
                views.append((k, i, sender, s.sampling_time, tuple(s.position_enu), s.age))
    return views


@pytest.fixture
def run(paper_graph, paper_leaders) -> Callable[..., tuple[object, ...]]:
    """``run(seed, tlogs, key=None)``: 3 s of the paper's network over rich impairments; the
    run's fingerprint, whose last item is every receiver's .tlog, concatenated in name order."""

    def fingerprint(seed: int, tlogs: Path, key: bytes | None = None) -> tuple[object, ...]:
        with CommsNetwork(paper_graph, paper_leaders, seed=seed, impairment=RICH, key=key, tlog_dir=tlogs,
                          trace=True) as net:
            views = fly(net, 300)
            rec = net.records()
            events = list(net.events)
        data = b"".join(p.read_bytes() for p in sorted(tlogs.glob("*.tlog")))
        return net.key_fingerprint, events, rec.link_rows(), rec.node_rows(), views, data

    return fingerprint


def tlog_packets(data: bytes) -> list[tuple[int, bytes]]:
    """(timestamp us, packet) of every record of a .tlog of MAVLink 2 packets."""
    out, i = [], 0
    while i < len(data):
        (usec,) = struct.unpack_from(">Q", data, i)
        length = 10 + data[i + 9] + 2 + (13 if data[i + 10] & 1 else 0)
        out.append((usec, data[i + 8:i + 8 + length]))
        i += 8 + length
    return out


def test_default_key_is_fresh_per_network_and_not_the_seed_derived_one() -> None:
    prints = set()
    for _ in range(3):
        with CommsNetwork(CommGraph(2, [(2, 1)], [1, 0]), seed=0) as net:
            prints.add(net.key_fingerprint)
    assert len(prints) == 3, "two networks with the same seed got the same signing key"
    assert key_fingerprint(seed_derived_key(0)) not in prints
    assert all(p is not None and len(p) == 64 for p in prints)


def test_same_seed_same_records_and_views_with_random_keys(tmp_path: Path, run) -> None:
    """Signatures do not change dynamics: only the key fingerprint and the signature bytes differ."""
    a = run(42, tmp_path / "a")
    b = run(42, tmp_path / "b")
    assert a[0] != b[0]  # two random keys
    events, link_rows, node_rows = a[1:4]
    assert any(e[0] == "lost_bernoulli" for e in events) and any(r["rejected_replay"] for r in link_rows)
    assert a[1:5] == b[1:5]  # events, comms.csv rows, nodes.csv rows, every view at every step
    assert not any("key" in str(col) or "signature" in str(col).replace("bad_signature", "")
                   for row in link_rows + node_rows for col in row)
    # The .tlog differs, in the 6 signature bytes of each packet only.
    assert a[5] != b[5] and len(a[5]) == len(b[5]) > 10_000
    pa, pb = tlog_packets(a[5]), tlog_packets(b[5])
    assert len(pa) == len(pb) and all(p[1][-13] == q[1][-13] for p, q in zip(pa, pb))
    assert [(u, p[:-6]) for u, p in pa] == [(u, p[:-6]) for u, p in pb]
    assert sum(p[1][-6:] != q[1][-6:] for p, q in zip(pa, pb)) > 0.99 * len(pa)


def test_explicit_key_gives_a_byte_identical_tlog(tmp_path: Path, run) -> None:
    key = bytes(range(KEY_LEN))
    a = run(42, tmp_path / "a", key)
    b = run(42, tmp_path / "b", key)
    assert a[0] == b[0] == key_fingerprint(key)
    assert a[5] == b[5]
    c = run(42, tmp_path / "c")  # random key: same records, other bytes
    assert c[1:5] == a[1:5] and c[5] != a[5]
