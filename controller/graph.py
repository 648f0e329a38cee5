"""Communication graphs of the formation (Section 2.1 of the paper).

An edge ``i <- j`` with weight ``w_ij > 0`` means that UAV ``i`` receives information from
UAV ``j``. UAV ids are 1-based, as in the paper; matrices are indexed from 0, so UAV ``i`` is
row ``i - 1``. The Laplacian follows the paper's convention ``l_ii = sum_j w_ij`` and
``l_ij = -w_ij``, so row ``i`` of ``L`` collects what UAV ``i`` receives.

``theta_i = 1`` when UAV ``i`` receives its virtual leader's state (Eq. 4). The formation can
only converge when every UAV is reached, along received edges, from a leader-informed UAV;
:class:`CommGraph` rejects any other graph, naming the UAVs that are cut off.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from uavform.errors import KeyedError

__all__ = ["MIN_TOPOLOGY_UAVS", "TOPOLOGIES", "CommGraph", "Edge", "GraphError", "chain_graph", "formation_graph",
           "paper_graph", "topology_edges", "topology_theta", "tree_graph"]


class GraphError(KeyedError):
    """A communication graph that the formation law cannot use (one line, keyed by the input:
    ``n_uavs``, ``theta``, ``theta[k]``, ``edges[k]``, ``edges[k].sender``, ...)."""

    INPUTS = ("n_uavs", "edges", "theta")

    def __init__(self, key: str, problem: str, owner: str = "CommGraph") -> None:
        super().__init__(owner, key, problem)


@dataclass(frozen=True)
class Edge:
    """``receiver <- sender``: UAV ``receiver`` receives from UAV ``sender`` with weight > 0."""

    receiver: int
    sender: int
    weight: float = 1.0


class CommGraph:
    """A weighted directed communication graph with leader-informed UAVs.

    Parameters
    ----------
    n_uavs:
        Number of UAVs N (ids 1..N).
    edges:
        Directed edges ``receiver <- sender`` (``Edge`` or ``(receiver, sender[, weight])``).
    theta:
        Length-N sequence of 0/1: ``theta[i-1] = 1`` when UAV i receives its virtual leader.

    Raises
    ------
    GraphError
        A number of UAVs that is not an integer >= 1; theta of the wrong length, with values
        other than 0/1 or no 1; unknown UAV ids, self-loops, duplicate edges, non-positive or
        non-finite weights; or UAVs that no leader-informed UAV reaches. In this order: the
        first problem found is the one reported.
    """

    def __init__(
        self,
        n_uavs: int,
        edges: Sequence[Edge | tuple[int, int] | tuple[int, int, float]],
        theta: Sequence[int | bool],
    ) -> None:
        if isinstance(n_uavs, bool) or not isinstance(n_uavs, (int, np.integer)):
            raise GraphError("n_uavs", f"must be an integer, got {n_uavs!r}")
        if n_uavs < 1:
            raise GraphError("n_uavs", f"must be >= 1, got {n_uavs!r}")
        self.n_uavs = int(n_uavs)
        self.theta: np.ndarray = self._checked_theta(theta)
        self.edges: tuple[Edge, ...] = tuple(self._checked_edges(edges))
        unreachable = self.unreachable()
        if unreachable:
            ids = ", ".join(str(i) for i in unreachable)
            informed = ", ".join(str(i) for i in self.leader_informed)
            raise GraphError(
                "", f"UAV(s) {ids} cannot be reached from a leader-informed UAV ({informed}) along "
                "the graph's edges: the formation cannot converge"
            )

    def _checked_theta(self, theta: Sequence[int | bool]) -> np.ndarray:
        values = list(theta)
        n = self.n_uavs
        if len(values) != n:
            raise GraphError("theta", f"expected {n} entries (one per UAV, {{n_uavs}} = {n}), "
                                      f"got {len(values)} entries")
        for k, value in enumerate(values):
            if value not in (0, 1):
                raise GraphError(f"theta[{k}]", f"must be 0 or 1 (UAV {k + 1}), got {value!r}")
        arr = np.array([float(v) for v in values])
        if not arr.any():
            raise GraphError(
                "", "theta is all zero: no UAV receives a virtual leader, so the formation has no "
                "reference to track; set theta = 1 for at least one UAV"
            )
        return arr

    def _checked_edges(self, edges: Sequence) -> list[Edge]:
        checked: list[Edge] = []
        seen: dict[tuple[int, int], int] = {}
        n = self.n_uavs
        for k, raw in enumerate(edges):
            edge = raw if isinstance(raw, Edge) else Edge(*raw)
            for role, uav in (("receiver", edge.receiver), ("sender", edge.sender)):
                if isinstance(uav, bool) or not isinstance(uav, (int, np.integer)):
                    raise GraphError(f"edges[{k}].{role}", f"must be a UAV id (an integer), got {uav!r}")
                if not 1 <= uav <= n:
                    raise GraphError(f"edges[{k}].{role}",
                                     f"must be a UAV id in 1..{n} ({{n_uavs}} = {n}), got {uav}")
            pair = f"{edge.receiver} <- {edge.sender}"
            if edge.receiver == edge.sender:
                raise GraphError(f"edges[{k}]", f"self-loop {pair} is not allowed (receiver and "
                                                "sender must differ)")
            weight = edge.weight
            if isinstance(weight, bool) or not isinstance(weight, (int, float, np.number)):
                raise GraphError(f"edges[{k}].weight", f"must be a number, got {weight!r} (edge {pair})")
            if not np.isfinite(weight):
                raise GraphError(f"edges[{k}].weight", f"must be a finite number, got {weight!r} "
                                                       f"(edge {pair})")
            if not weight > 0:
                raise GraphError(f"edges[{k}].weight", f"must be > 0, got {weight!r} (edge {pair})")
            key = (int(edge.receiver), int(edge.sender))
            if key in seen:
                raise GraphError(f"edges[{k}]", f"duplicate edge {pair} (also {{edges}}[{seen[key]}])")
            seen[key] = k
            checked.append(Edge(key[0], key[1], float(weight)))
        return checked

    @property
    def N(self) -> int:  # noqa: N802 - the paper's symbol
        """Number of UAVs."""
        return self.n_uavs

    @property
    def leader_informed(self) -> list[int]:
        """Ids of the UAVs with theta_i = 1."""
        return [i + 1 for i in np.flatnonzero(self.theta)]

    @cached_property
    def W(self) -> np.ndarray:  # noqa: N802
        """Weighted adjacency matrix (N x N): ``W[i-1, j-1] = w_ij`` for edge ``i <- j``."""
        W = np.zeros((self.n_uavs, self.n_uavs))
        for e in self.edges:
            W[e.receiver - 1, e.sender - 1] = e.weight
        return W

    @cached_property
    def L(self) -> np.ndarray:  # noqa: N802
        """Laplacian (N x N), paper's convention: ``l_ii = sum_j w_ij``, ``l_ij = -w_ij``."""
        return np.diag(self.W.sum(axis=1)) - self.W

    @cached_property
    def Theta(self) -> np.ndarray:  # noqa: N802
        """``Theta_N = diag(theta_1, ..., theta_N)`` (N x N), Eq. 5."""
        return np.diag(self.theta)

    def receivers_of(self, uav: int) -> list[int]:
        """Ids of the UAVs that receive from ``uav``, ascending."""
        return sorted(e.receiver for e in self.edges if e.sender == uav)

    @cached_property
    def _hops(self) -> dict[int, int]:
        """Hops from the nearest leader-informed UAV of every UAV reached along sender ->
        receiver paths (breadth first)."""
        depth = {i: 0 for i in self.leader_informed}
        queue = deque(depth)
        while queue:
            j = queue.popleft()
            for i in self.receivers_of(j):
                if i not in depth:
                    depth[i] = depth[j] + 1
                    queue.append(i)
        return depth

    @cached_property
    def depths(self) -> np.ndarray:
        """Hops from the nearest leader-informed UAV along sender -> receiver paths (N ints:
        0 for theta_i = 1); every UAV is reachable, so every depth is finite."""
        return np.array([self._hops[i] for i in range(1, self.n_uavs + 1)], dtype=int)

    def unreachable(self) -> list[int]:
        """UAVs not reached from any leader-informed UAV along sender -> receiver paths."""
        return [i for i in range(1, self.n_uavs + 1) if i not in self._hops]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CommGraph):
            return NotImplemented
        return (self.n_uavs, self.edges) == (other.n_uavs, other.edges) and np.array_equal(self.theta, other.theta)

    def __hash__(self) -> int:
        return hash((self.n_uavs, self.edges, tuple(self.theta.tolist())))

    def __repr__(self) -> str:
        edges = ", ".join(f"{e.receiver}<-{e.sender}" for e in self.edges)
        return f"CommGraph(N={self.n_uavs}, theta={self.theta.astype(int).tolist()}, edges=[{edges}])"


def paper_graph() -> CommGraph:
    """The communication graph of Section 4 of the paper "Robust UAV formation control": six
    UAVs, UAVs 1 and 2 leader-informed (Theta_N = diag(1, 1, 0, 0, 0, 0)), UAVs 1 and 2 exchange
    states and each feeds two followers: edges 1<-2, 2<-1, 3<-1, 4<-1, 5<-2, 6<-2, weight 1.

    The bundled scenario (``uavform/scenarios/paper.toml``) holds the same graph; the tests and
    the benchmarks take it from here.
    """
    edges = [Edge(1, 2), Edge(2, 1), Edge(3, 1), Edge(4, 1), Edge(5, 2), Edge(6, 2)]
    return CommGraph(6, edges, [1, 1, 0, 0, 0, 0])


def chain_graph(n_uavs: int) -> CommGraph:
    """UAV 1 receives the leader; UAV k receives from UAV k-1 (a directed chain).

    Deep graphs like this one make Theorem 1's bound grow quickly with the depth (disturbances
    are amplified along the chain), see docs/synthesis.md.
    """
    edges = [Edge(k, k - 1) for k in range(2, n_uavs + 1)]
    return CommGraph(n_uavs, edges, [1] + [0] * (n_uavs - 1))


#: The named topologies of a scenario's ``graph.topology`` (:func:`topology_edges`).
TOPOLOGIES = ("ring", "bidirectional-ring", "chain", "complete", "star", "paper")
#: The fewest UAVs of each topology: below, a ring is a chain or a pair, and the paper's graph
#: has exactly 6 UAVs.
MIN_TOPOLOGY_UAVS = {"ring": 3, "bidirectional-ring": 3, "chain": 2, "complete": 2, "star": 2, "paper": 6}


def _topology_pairs(topology: str, n: int) -> set[tuple[int, int]]:
    """The ``(receiver, sender)`` pairs of ``topology`` on UAVs 1..n (checked by the caller)."""
    after = {i: i % n + 1 for i in range(1, n + 1)}  # the next UAV on the ring (UAV 1 after N)
    if topology == "ring":
        return {(after[i], i) for i in after}
    if topology == "bidirectional-ring":
        return {(after[i], i) for i in after} | {(i, after[i]) for i in after}
    if topology == "chain":
        return {(i, i - 1) for i in range(2, n + 1)}
    if topology == "complete":
        return {(i, j) for i in range(1, n + 1) for j in range(1, n + 1) if i != j}
    if topology == "star":
        return {(i, 1) for i in range(2, n + 1)}
    return {(e.receiver, e.sender) for e in paper_graph().edges}


def _check_topology(topology: str, n_uavs: int, owner: str) -> None:
    """GraphError unless ``topology`` is one of :data:`TOPOLOGIES` with enough UAVs."""
    if topology not in TOPOLOGIES:
        allowed = ", ".join(f'"{t}"' for t in TOPOLOGIES)
        raise GraphError("topology", f"must be one of {allowed}, got {topology!r}", owner)
    if isinstance(n_uavs, bool) or not isinstance(n_uavs, (int, np.integer)):
        raise GraphError("n_uavs", f"must be an integer, got {n_uavs!r}", owner)
    fewest = MIN_TOPOLOGY_UAVS[topology]
    if topology == "paper" and n_uavs != fewest:
        raise GraphError("topology", f'"paper" is Section 4\'s graph of {fewest} UAVs: it needs {{n_uavs}} = '
                                     f"{fewest}, got {n_uavs}", owner)
    if n_uavs < fewest:
        raise GraphError("topology", f'"{topology}" needs {{n_uavs}} >= {fewest}, got {n_uavs}', owner)


def topology_edges(topology: str, n_uavs: int, weight: float | None = None) -> tuple[Edge, ...]:
    """The edges ``receiver <- sender`` of a named topology on UAVs 1..N, each of ``weight``
    (None: :class:`Edge`'s default, 1), sorted by receiver, then sender (docs/scenario.md,
    "Formation shorthand"):

    * ``ring``: a directed cycle, UAV i receives from UAV i - 1 and UAV 1 from UAV N (N edges);
    * ``bidirectional-ring``: the cycle both ways, UAV i receives from UAVs i - 1 and i + 1
      (modulo N; 2N edges);
    * ``chain``: UAV i receives from UAV i - 1, i = 2..N (N - 1 edges, :func:`chain_graph`);
    * ``complete``: every UAV receives from every other (N (N - 1) edges);
    * ``star``: UAV 1 is the hub, every other UAV receives from it (N - 1 edges);
    * ``paper``: Section 4's graph (:func:`paper_graph`; N = 6).

    Raises :class:`GraphError` for another topology, or fewer UAVs than :data:`MIN_TOPOLOGY_UAVS`
    (``paper``: other than 6). The weight is checked by :class:`CommGraph`.
    """
    _check_topology(topology, n_uavs, "topology_edges")
    pairs = sorted(_topology_pairs(topology, int(n_uavs)))
    return tuple(Edge(i, j) if weight is None else Edge(i, j, weight) for i, j in pairs)


def topology_theta(topology: str, n_uavs: int) -> tuple[int, ...]:
    """The leader-informed UAVs of a named topology when none are given (N entries of 0 or 1):
    UAV 1 (the chain's head, the star's hub, a ring's or the complete graph's first UAV), and
    for ``paper`` UAVs 1 and 2, as in Section 4. Every UAV is reached from UAV 1 in each."""
    _check_topology(topology, n_uavs, "topology_theta")
    if topology == "paper":
        return tuple(int(t) for t in paper_graph().theta)
    return (1,) + (0,) * (int(n_uavs) - 1)


def tree_graph(n_uavs: int, branching: int = 2) -> CommGraph:
    """UAV 1 receives the leader; UAV k receives from UAV (k - 2) // branching + 1 (a tree)."""
    edges = [Edge(k, (k - 2) // branching + 1) for k in range(2, n_uavs + 1)]
    return CommGraph(n_uavs, edges, [1] + [0] * (n_uavs - 1))


def formation_graph(n_uavs: int, group_size: int = 3) -> CommGraph:
    """The paper's structure replicated: groups of ``group_size`` UAVs.

    The first UAV of each group (its head: UAVs 1, 1 + g, 1 + 2g, ...) receives its virtual
    leader (theta = 1) and exchanges states with the neighbouring heads in both directions;
    the other UAVs of the group receive from their head. For 6 UAVs and groups of 3 this is
    the paper's graph with UAVs renumbered (heads 1 and 4 instead of 1 and 2).
    """
    if group_size < 1:
        raise GraphError("group_size", f"must be >= 1, got {group_size}", owner="formation_graph")
    heads = list(range(1, n_uavs + 1, group_size))
    edges = []
    for a, b in zip(heads, heads[1:]):
        edges += [Edge(a, b), Edge(b, a)]
    for uav in range(1, n_uavs + 1):
        head = heads[(uav - 1) // group_size]
        if uav != head:
            edges.append(Edge(uav, head))
    theta = [1 if uav in heads else 0 for uav in range(1, n_uavs + 1)]
    return CommGraph(n_uavs, edges, theta)
