"""Tests of the [comms] settings and the seed of scenario files (orchestrator.scenario)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests import REPO
from uavform.comms.emulation import GilbertElliott, LinkImpairment, Outage
from uavform.comms.messages import NodeId
from uavform.comms.network import CommsNetwork
from uavform.comms.signing import derive_key, key_fingerprint
from uavform.orchestrator.scenario import PAPER_SCENARIO, SCHEMA, load_scenario

PAPER = PAPER_SCENARIO.read_text(encoding="utf-8")
KEY = "00112233445566778899aabbccddeeff00112233445566778899AABBCCDDEEFF"

U = NodeId.uav
L = NodeId.leader


def paper_with(tmp_path: Path, comms: str, seed: int | None = None) -> Path:
    """The paper's scenario with ``comms`` tables appended (and another seed)."""
    text = PAPER
    if seed is not None:
        assert "\nseed = 0 " in text
        text = text.replace("\nseed = 0 ", f"\nseed = {seed} ", 1)
    path = tmp_path / "x.toml"
    path.write_text(text + "\n" + comms, encoding="utf-8")
    return path


# --- defaults ------------------------------------------------------------------------------


def test_defaults_are_the_ideal_network() -> None:
    s = load_scenario()
    assert s.seed == 0
    c = s.comms
    assert (c.links, c.senders, c.node_outages) == ((), (), ())
    assert (c.rate, c.heartbeat_rate, c.signing, c.key) == (100.0, 1.0, True, None)
    assert (c.stale_policy, c.stale_timeout) == ("hold", 0.5)
    assert c.default == LinkImpairment() and c.default.ideal
    kw = s.network_kwargs()
    assert set(kw) == {"graph", "leader_of", "seed", "impairment", "link_impairments",
                       "sender_impairments", "node_outages", "rate_hz", "heartbeat_hz", "signing",
                       "key", "stale_policy", "stale_timeout"}
    assert kw["graph"] is s.graph and s.graph.n_uavs == 6
    assert sorted((e.receiver, e.sender) for e in kw["graph"].edges) == [(1, 2), (2, 1), (3, 1), (4, 1), (5, 2), (6, 2)]
    assert kw["leader_of"] == {1: 1, 2: 2}
    assert kw["seed"] == 0 and kw["rate_hz"] == 100.0 and kw["heartbeat_hz"] == 1.0
    assert kw["signing"] is True and kw["key"] is None
    assert kw["impairment"] == LinkImpairment()
    assert kw["link_impairments"] == {} and kw["sender_impairments"] == {}
    assert kw["node_outages"] == {}


def test_defaults_have_one_home() -> None:
    """The [comms] defaults are the network's and the link emulation's, not copies."""
    import inspect

    from uavform.comms.neighbours import NeighbourTable

    default = {spec.path: spec.default for spec in SCHEMA}
    network = {name: p.default for name, p in inspect.signature(CommsNetwork).parameters.items()}
    table = {name: p.default for name, p in inspect.signature(NeighbourTable).parameters.items()}
    assert (default["comms.rate"], default["comms.heartbeat_rate"], default["comms.signing"]) == (
        network["rate_hz"], network["heartbeat_hz"], network["signing"])
    assert (default["comms.stale_policy"], default["comms.stale_timeout"]) == (
        network["stale_policy"], network["stale_timeout"]) == (table["policy"], table["timeout"])
    ideal = LinkImpairment()
    for name in ("delay", "jitter", "loss", "duplicate", "duplicate_delay", "reorder", "reorder_delay"):
        assert default[f"comms.default.{name}"] == getattr(ideal, name), name
    ge = GilbertElliott(0.1, 0.2)
    assert (default["comms.default.gilbert_elliott.loss_good"], default["comms.default.gilbert_elliott.loss_bad"]) == (
        ge.loss_good, ge.loss_bad)


def test_seed_and_top_level_settings(tmp_path: Path) -> None:
    path = paper_with(tmp_path, f"""
[comms]
rate = 50
heartbeat_rate = 2.0
signing = false
key = "{KEY}"
stale_policy = "drop"
stale_timeout = 0.25
""", seed=7)
    s = load_scenario(path)
    assert s.seed == 7
    c = s.comms
    assert (c.rate, c.heartbeat_rate, c.signing) == (50.0, 2.0, False)
    assert c.key == bytes.fromhex(KEY) and len(c.key) == 32
    assert (c.stale_policy, c.stale_timeout) == ("drop", 0.25)
    assert KEY.lower() not in repr(s).lower()  # the key never shows in repr
    kw = s.network_kwargs()
    assert kw["seed"] == 7 and kw["rate_hz"] == 50.0 and kw["key"] == bytes.fromhex(KEY)
    assert kw["stale_policy"] == "drop" and kw["signing"] is False


# --- default, per-sender and per-link impairments ------------------------------------------

FULL = """
[comms.default]
delay = 0.02
jitter = 0.005
loss = 0.05
duplicate = 0.01
reorder = 0.02
outages = [{ start = 1.0, end = 2.0 }]

[[comms.senders]]
sender = 1
delay = 0.1
gilbert_elliott = { p_good_to_bad = 0.1, p_bad_to_good = 0.5 }

[[comms.senders]]
sender_leader = 2
loss = 0.2
outages = []

[[comms.links]]
sender = 1
receiver = 3
loss = 0.3

[[comms.links]]
sender = 2
receiver = 5
jitter = 0.0
reorder_delay = 0.05

[[comms.links]]
sender_leader = 2
receiver = 2
delay = 0.5
"""


def test_full_example_resolves_inheritance(tmp_path: Path) -> None:
    s = load_scenario(paper_with(tmp_path, FULL))
    kw = s.network_kwargs()
    outage = (Outage(1.0, 2.0),)
    default = LinkImpairment(delay=0.02, jitter=0.005, loss=0.05, duplicate=0.01, reorder=0.02,
                             outages=outage)
    assert kw["impairment"] == default
    ge = GilbertElliott(0.1, 0.5, loss_good=0.0, loss_bad=1.0)
    sender1 = LinkImpairment(delay=0.1, jitter=0.005, loss=0.05, duplicate=0.01, reorder=0.02,
                             outages=outage, gilbert_elliott=ge)
    leader2 = LinkImpairment(delay=0.02, jitter=0.005, loss=0.2, duplicate=0.01, reorder=0.02)
    assert kw["sender_impairments"] == {U(1): sender1, L(2): leader2}
    assert kw["link_impairments"] == {
        # from sender 1's override: delay 0.1, GE; own loss; the rest from the default
        (U(1), U(3)): LinkImpairment(delay=0.1, jitter=0.005, loss=0.3, duplicate=0.01,
                                     reorder=0.02, outages=outage, gilbert_elliott=ge),
        # no sender override for UAV 2: from the default
        (U(2), U(5)): LinkImpairment(delay=0.02, jitter=0.0, loss=0.05, duplicate=0.01,
                                     reorder=0.02, reorder_delay=0.05, outages=outage),
        # leader 2's override: loss 0.2, no outages; own delay
        (L(2), U(2)): LinkImpairment(delay=0.5, jitter=0.005, loss=0.2, duplicate=0.01,
                                     reorder=0.02),
    }
    assert not s.comms.default.ideal


def test_docs_impaired_example_loads(tmp_path: Path) -> None:
    docs = (REPO / "docs" / "scenario.md").read_text(encoding="utf-8")
    block = re.search(r"An impaired example.*?```toml\n(.*?)```", docs, re.DOTALL)
    assert block is not None
    s = load_scenario(paper_with(tmp_path, block.group(1), seed=42))
    kw = s.network_kwargs()
    assert s.seed == 42 and kw["stale_policy"] == "drop"
    assert kw["impairment"].loss == 0.05
    assert kw["sender_impairments"][L(1)].delay == 0.1
    assert kw["sender_impairments"][L(1)].loss == 0.05
    link = kw["link_impairments"][(U(1), U(3))]
    assert link.gilbert_elliott == GilbertElliott(0.02, 0.3) and link.delay == 0.02
    assert kw["node_outages"] == {U(4): (Outage(10.0, 12.0),)}


def test_node_outages(tmp_path: Path) -> None:
    s = load_scenario(paper_with(tmp_path, """
[[comms.node_outages]]
node = 3
start = 1.0
end = 2.5

[[comms.node_outages]]
leader = 1
start = 0
end = 1

[[comms.node_outages]]
node = 3
start = 4.0
end = 5.0
"""))
    assert s.network_kwargs()["node_outages"] == {
        U(3): (Outage(1.0, 2.5), Outage(4.0, 5.0)),
        L(1): (Outage(0.0, 1.0),),
    }
    assert s.comms.default.ideal and len(s.comms.node_outages) == 2


def test_gilbert_elliott_defaults_and_override_is_whole(tmp_path: Path) -> None:
    s = load_scenario(paper_with(tmp_path, """
[comms.default]
gilbert_elliott = { p_good_to_bad = 0.1, p_bad_to_good = 0.2, loss_bad = 0.8 }

[[comms.links]]
sender = 2
receiver = 6
gilbert_elliott = { p_good_to_bad = 0.0, p_bad_to_good = 1.0 }
"""))
    kw = s.network_kwargs()
    assert kw["impairment"].gilbert_elliott == GilbertElliott(0.1, 0.2, 0.0, 0.8)
    assert kw["link_impairments"][(U(2), U(6))].gilbert_elliott == GilbertElliott(0.0, 1.0)


# --- errors ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("comms", "fragments"),
    [
        ("[[comms.links]]\nsender = 1\nreceiver = 3\nloss = 1.5\n",
         ["comms.links[0].loss: must be in [0, 1], got 1.5"]),
        ("[comms.default]\ndelay = -0.01\n", ["comms.default.delay: must be >= 0 s, got -0.01"]),
        ("[comms.default]\njitter = -1\n", ["comms.default.jitter: must be >= 0 s"]),
        ("[[comms.senders]]\nsender = 2\nreorder = -0.1\n",
         ["comms.senders[0].reorder: must be in [0, 1], got -0.1"]),
        ("[comms.default]\ngilbert_elliott = { p_good_to_bad = 0.1, p_bad_to_good = 2 }\n",
         ["comms.default.gilbert_elliott.p_bad_to_good: must be in [0, 1], got 2.0"]),
        ("[comms.default]\ngilbert_elliott = { p_good_to_bad = 0.1 }\n",
         ["comms.default.gilbert_elliott.p_bad_to_good: required key is missing"]),
        ("[comms.default]\noutages = [{ start = 2.0, end = 2.0 }]\n",
         ["comms.default.outages[0]: start must be < end"]),
        ("[[comms.node_outages]]\nnode = 1\nstart = 3.0\nend = 1.0\n",
         ["comms.node_outages[0]: start must be < end"]),
        ("[[comms.links]]\nsender = 5\nreceiver = 3\n",
         ["comms.links[0]: no link UAV 5 -> UAV 3", "links to UAV 3: UAV 1 -> UAV 3"]),
        ("[[comms.links]]\nsender_leader = 1\nreceiver = 3\n",
         ["comms.links[0]: no link leader 1 -> UAV 3", "links to UAV 3: UAV 1 -> UAV 3"]),
        ("[[comms.links]]\nsender_leader = 1\nreceiver = 2\n",
         ["no link leader 1 -> UAV 2", "UAV 1 -> UAV 2, leader 2 -> UAV 2"]),
        ("[[comms.links]]\nsender = 1\nreceiver = 9\n",
         ["comms.links[0].receiver: must be a UAV id in 1..6"]),
        ("[[comms.links]]\nreceiver = 3\n",
         ["comms.links[0]: give exactly one of sender (UAV id) and sender_leader", "neither"]),
        ("[[comms.links]]\nsender = 1\nsender_leader = 1\nreceiver = 3\n", ["got both"]),
        ("[[comms.links]]\nsender = 1\nreceiver = 3\n[[comms.links]]\nsender = 1\nreceiver = 3\n",
         ["comms.links[1]: link UAV 1 -> UAV 3 already has an override (comms.links[0])"]),
        ("[[comms.senders]]\nsender_leader = 3\n",
         ["comms.senders[0].sender_leader: leader 3 does not exist"]),
        ("[[comms.senders]]\nsender = 4\n[[comms.senders]]\nsender = 4\n",
         ["comms.senders[1]: uav4 already has an override (comms.senders[0])"]),
        ("[[comms.node_outages]]\nleader = 5\nstart = 0\nend = 1\n",
         ["comms.node_outages[0].leader: leader 5 does not exist"]),
        ('[comms]\nkey = "abcd"\n',
         ["comms.key: expected 64 hex digits (a 32-byte key), got a string of 4 characters"]),
        (f'[comms]\nkey = "{"zz" + KEY[2:]}"\n', ["comms.key: expected 64 hex digits"]),
        ("[comms.default]\nlos = 0.1\n",
         ["comms.default.los: unknown key (allowed in [comms.default]:", "did you mean 'loss'?"]),
        ('[comms]\nstale_policy = "maybe"\n',
         ['comms.stale_policy: must be "hold" or "drop", got "maybe"']),
        ("[comms]\nrate = 0\n", ["comms.rate: must be > 0 Hz, got 0.0"]),
        ("[comms]\nstale_timeout = -1\n", ["comms.stale_timeout: must be > 0 s"]),
        ("[comms]\nsigning = 1\n",
         ["comms.signing: expected a boolean (true or false), got integer 1"]),
        ("[comms.default]\nloss = nan\n", ["comms.default.loss: must be a finite number"]),
    ],
)
def test_errors_name_the_key(tmp_path: Path, comms: str, fragments: list[str], error_of) -> None:
    path = paper_with(tmp_path, comms)
    message = error_of(path)
    assert message.startswith(f"{path}: "), message
    for fragment in fragments:
        assert fragment in message, message


def test_bad_key_is_not_echoed(tmp_path: Path, error_of) -> None:
    secret = "f" * 63 + "g"
    message = error_of(paper_with(tmp_path, f'[comms]\nkey = "{secret}"\n'))
    assert "comms.key" in message and secret not in message


def test_leader_without_informed_follower_is_not_a_node(tmp_path: Path, error_of) -> None:
    # UAV 2 (the only theta = 1 UAV of leader 2) loses theta: leader 2 sends to nobody.
    text = PAPER.replace("theta = [1, 1, 0, 0, 0, 0]", "theta = [1, 0, 0, 0, 0, 0]")
    path = tmp_path / "x.toml"
    path.write_text(text + "\n[[comms.senders]]\nsender_leader = 2\nloss = 0.1\n", encoding="utf-8")
    assert "comms.senders[0].sender_leader: leader 2 sends to no UAV" in error_of(path)


@pytest.mark.parametrize("seed", ["-1", "1.5", "true"])
def test_bad_seed(seed: str, error_of) -> None:
    assert "seed (set by override)" in error_of(None, {"seed": seed})


# --- --set overrides -----------------------------------------------------------------------


def test_overrides() -> None:
    s = load_scenario(PAPER_SCENARIO, {"comms.default.loss": "0.1", "seed": "3",
                                       "comms.signing": "false", "comms.stale_policy": "drop"})
    assert s.comms.default == LinkImpairment(loss=0.1)
    assert s.seed == 3 and s.comms.signing is False and s.comms.stale_policy == "drop"
    assert s.network_kwargs()["impairment"].loss == 0.1
    assert load_scenario().comms.default.loss == 0.0  # the file is untouched


def test_override_of_a_link_entry(tmp_path: Path) -> None:
    path = paper_with(tmp_path, "[[comms.links]]\nsender = 1\nreceiver = 3\nloss = 0.3\n")
    s = load_scenario(path, {"comms.links[0].delay": "0.2"})
    assert s.network_kwargs()["link_impairments"] == {
        (U(1), U(3)): LinkImpairment(delay=0.2, loss=0.3)}
    s = load_scenario(None, {"comms.links": "[{sender = 2, receiver = 6, jitter = 0.01}]"})
    assert s.network_kwargs()["link_impairments"] == {(U(2), U(6)): LinkImpairment(jitter=0.01)}


@pytest.mark.parametrize(
    ("key", "value", "fragment"),
    [
        ("comms.default.loss", "1.5",
         "comms.default.loss (set by override): must be in [0, 1], got 1.5"),
        ("comms.default.lose", "0.1", "unknown key comms.default.lose"),
        ("comms.stale_policy", "maybe", "comms.stale_policy (set by override): must be"),
    ],
)
def test_overrides_are_validated(key: str, value: str, fragment: str, error_of) -> None:
    assert fragment in error_of(None, {key: value})


# --- a real network ------------------------------------------------------------------------


def test_paper_network_from_the_scenario() -> None:
    s = load_scenario()
    with CommsNetwork(**s.network_kwargs()) as net:
        assert net.signing and net.rate_hz == 100.0
        assert net.key_fingerprint is not None
        assert set(net.senders_of(3)) == {U(1)}
        assert set(net.senders_of(2)) == {U(1), L(2)}
        for i in range(1, 7):
            assert net.publish_uav_state(0.0, i, [float(i), 0.0], [1.0, 0.2])
        for k in (1, 2):
            assert net.publish_leader_state(0.0, k, [7.0 * (k - 1), 0.0], [1.0, 0.2])
        net.deliver(0.0)
        view = net.view(3, 0.0)
        assert set(view) == {U(1)}
        assert tuple(view[U(1)].position_enu[:2]) == pytest.approx((1.0, 0.0))
        assert set(net.view(2, 0.0)) == {U(1), L(2)}
    records = net.records()
    assert records.seed == 0


def test_impaired_network_from_the_scenario(tmp_path: Path) -> None:
    path = paper_with(tmp_path, f"""
[comms]
key = "{KEY}"
[comms.default]
delay = 0.05
[[comms.node_outages]]
node = 1
start = 0.0
end = 1.0
""", seed=5)
    s = load_scenario(path)
    with CommsNetwork(**s.network_kwargs()) as net:
        assert net.key_fingerprint == key_fingerprint(bytes.fromhex(KEY))
        for i in range(1, 7):
            net.publish_uav_state(0.0, i, [0.0, 0.0], [0.0, 0.0])
        net.deliver(0.0)
        assert net.view(5, 0.0) == {}  # 50 ms latency: nothing yet
        net.deliver(0.06)
        assert set(net.view(5, 0.06)) == {U(2)}
        assert net.view(3, 0.06) == {}  # UAV 1 was down when it published
    assert derive_key(5) != bytes.fromhex(KEY)
