"""Tests for controller.graph: the paper's graph (``paper_graph()``, Section 4), Laplacian convention,
validation, reachability.

Conventions under test (docs/paper.md, "Information structure"): an edge ``i <- j`` means UAV i receives from
UAV j, ``w_ij > 0``; the Laplacian is ``l_ii = sum_j w_ij``, ``l_ij = -w_ij`` (row i collects
what UAV i receives); ``Theta = diag(theta_i)``.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from uavform.controller.graph import CommGraph, Edge, GraphError, chain_graph, paper_graph, tree_graph

# The paper's graph (Section 4: 1 <- 2, 2 <- 1, 3 <- 1, 4 <- 1, 5 <- 2, 6 <- 2, weight 1), written out
# by hand (row i: +in-degree on the diagonal, -1 per sender): what pins paper_graph() to the paper.
PAPER_L = np.array(
    [
        [1.0, -1.0, 0.0, 0.0, 0.0, 0.0],  # 1 <- 2
        [-1.0, 1.0, 0.0, 0.0, 0.0, 0.0],  # 2 <- 1
        [-1.0, 0.0, 1.0, 0.0, 0.0, 0.0],  # 3 <- 1
        [-1.0, 0.0, 0.0, 1.0, 0.0, 0.0],  # 4 <- 1
        [0.0, -1.0, 0.0, 0.0, 1.0, 0.0],  # 5 <- 2
        [0.0, -1.0, 0.0, 0.0, 0.0, 1.0],  # 6 <- 2
    ]
)
PAPER_W = np.array(
    [
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    ]
)


def _named_unreachable(message: str) -> set[int]:
    """The UAV ids the unreachable-UAV message names (the part before "cannot be reached")."""
    assert "cannot be reached" in message, message
    head = message.split("cannot be reached")[0]
    return {int(s) for s in re.findall(r"\d+", head)}


def in_neighbours(g: CommGraph, uav: int) -> list[int]:
    """The UAVs that ``uav`` receives from, ascending, read from the adjacency matrix W."""
    return [int(j) + 1 for j in np.flatnonzero(g.W[uav - 1])]


def _raises(n_uavs, edges, theta) -> str:
    with pytest.raises(GraphError) as info:
        CommGraph(n_uavs, edges, theta)
    return str(info.value)


# ---------------------------------------------------------------------------- paper's graph


def test_paper_graph_laplacian_by_hand():
    g = paper_graph()
    assert g.N == 6
    assert [(e.receiver, e.sender, e.weight) for e in g.edges] == [
        (1, 2, 1.0), (2, 1, 1.0), (3, 1, 1.0), (4, 1, 1.0), (5, 2, 1.0), (6, 2, 1.0)]
    np.testing.assert_array_equal(g.W, PAPER_W)
    np.testing.assert_array_equal(g.L, PAPER_L)
    assert g.L.shape == (6, 6)


def test_paper_graph_theta_and_leaders():
    g = paper_graph()
    np.testing.assert_array_equal(g.Theta, np.diag([1.0, 1.0, 0.0, 0.0, 0.0, 0.0]))
    assert g.leader_informed == [1, 2]
    assert g.unreachable() == []


def test_paper_graph_laplacian_row_sums_zero():
    np.testing.assert_allclose(paper_graph().L.sum(axis=1), np.zeros(6), atol=0.0)


def test_paper_graph_neighbours():
    g = paper_graph()
    assert in_neighbours(g, 1) == [2]
    assert in_neighbours(g, 2) == [1]
    assert in_neighbours(g, 3) == [1]
    assert in_neighbours(g, 6) == [2]
    assert g.receivers_of(1) == [2, 3, 4]
    assert g.receivers_of(2) == [1, 5, 6]
    assert g.receivers_of(5) == []


# ---------------------------------------------------------------------------- weights, tuples


def test_weighted_edges_enter_W_and_L_with_their_weight():
    # 2 <- 1 (0.5), 3 <- 1 (2.0), 3 <- 2 (3.0), 1 <- 3 (1.5)
    g = CommGraph(3, [Edge(2, 1, 0.5), Edge(3, 1, 2.0), Edge(3, 2, 3.0), Edge(1, 3, 1.5)],
                  [1, 0, 0])
    W = np.array([[0.0, 0.0, 1.5], [0.5, 0.0, 0.0], [2.0, 3.0, 0.0]])
    L = np.array([[1.5, 0.0, -1.5], [-0.5, 0.5, 0.0], [-2.0, -3.0, 5.0]])
    np.testing.assert_array_equal(g.W, W)
    np.testing.assert_array_equal(g.L, L)
    np.testing.assert_allclose(g.L.sum(axis=1), 0.0, atol=1e-15)


def test_tuples_accepted_as_edges():
    paper = paper_graph()
    g = CommGraph(6, [(e.receiver, e.sender) for e in paper.edges], paper.theta.tolist())
    np.testing.assert_array_equal(g.L, PAPER_L)
    assert g == paper
    g3 = CommGraph(3, [(2, 1, 0.25), (3, 2, 4.0)], [1, 0, 0])
    np.testing.assert_array_equal(
        g3.L, np.array([[0.0, 0.0, 0.0], [-0.25, 0.25, 0.0], [0.0, -4.0, 4.0]])
    )
    assert all(isinstance(e, Edge) for e in g3.edges)
    assert g3.edges[0] == Edge(2, 1, 0.25)


def test_bool_theta_accepted():
    g = CommGraph(2, [Edge(2, 1)], [True, False])
    np.testing.assert_array_equal(g.Theta, np.diag([1.0, 0.0]))


# ---------------------------------------------------------------------------- errors


@pytest.mark.parametrize("bad_id,role", [(7, "sender"), (0, "receiver"), (-1, "receiver")])
def test_unknown_uav_id_names_id_and_range(bad_id, role):
    paper = paper_graph()
    edges = list(paper.edges)
    edges.append(Edge(3, bad_id) if role == "sender" else Edge(bad_id, 3))
    msg = _raises(6, edges, paper.theta.tolist())
    assert str(bad_id) in msg
    assert "1..6" in msg
    assert role in msg


def test_self_loop_rejected():
    msg = _raises(3, [Edge(2, 1), Edge(3, 2), Edge(2, 2)], [1, 0, 0])
    assert "self-loop" in msg
    assert "2 <- 2" in msg


@pytest.mark.parametrize("weight", [0.0, -1.0, -1e-12])
def test_non_positive_weight_rejected(weight):
    msg = _raises(2, [Edge(2, 1, weight)], [1, 0])
    assert "weight" in msg
    assert "> 0" in msg
    assert "2 <- 1" in msg


@pytest.mark.parametrize("weight", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_weight_rejected(weight):
    msg = _raises(2, [Edge(2, 1, weight)], [1, 0])
    assert "weight" in msg
    assert "finite" in msg


def test_duplicate_edge_rejected():
    msg = _raises(3, [Edge(2, 1), Edge(3, 2), Edge(2, 1, 2.0)], [1, 0, 0])
    assert "duplicate" in msg
    assert "2 <- 1" in msg
    # the reverse direction is a different edge, not a duplicate
    CommGraph(2, [Edge(2, 1), Edge(1, 2)], [1, 0])


@pytest.mark.parametrize("theta", [[1, 0, 0], [1, 0, 0, 0, 0], []])
def test_theta_wrong_length_rejected(theta):
    msg = _raises(4, [Edge(2, 1), Edge(3, 2), Edge(4, 3)], theta)
    assert f"{len(theta)} entries" in msg
    assert "4" in msg


@pytest.mark.parametrize("value", [2, -1, 0.5])
def test_theta_value_not_binary_rejected(value):
    msg = _raises(3, [Edge(2, 1), Edge(3, 2)], [1, value, 0])
    assert "0 or 1" in msg
    assert "UAV 2" in msg
    assert str(value) in msg


def test_theta_all_zero_rejected():
    msg = _raises(3, [Edge(2, 1), Edge(3, 2)], [0, 0, 0])
    assert "all zero" in msg


@pytest.mark.parametrize("n_uavs", [0, -3, 2.0, True])
def test_bad_number_of_uavs_rejected(n_uavs):
    with pytest.raises(GraphError):
        CommGraph(n_uavs, [], [1])


# ---------------------------------------------------------------------------- reachability


def test_uav_receiving_from_nobody_is_unreachable():
    msg = _raises(4, [Edge(2, 1), Edge(3, 2)], [1, 0, 0, 0])
    assert _named_unreachable(msg) == {4}
    assert "(1)" in msg  # names the leader-informed UAV it searched from


def test_island_of_two_uavs_is_unreachable_and_both_named():
    msg = _raises(4, [Edge(2, 1), Edge(3, 4), Edge(4, 3)], [1, 0, 0, 0])
    assert _named_unreachable(msg) == {3, 4}


def test_direction_matters_sending_to_a_reached_uav_does_not_help():
    """Edge 1 <- 4 means UAV 1 receives from 4; it carries nothing from 1 to 4."""
    msg = _raises(4, [Edge(2, 1), Edge(3, 2), Edge(1, 4)], [1, 0, 0, 0])
    assert _named_unreachable(msg) == {4}
    # The reversed edge 4 <- 1 does reach it.
    g = CommGraph(4, [Edge(2, 1), Edge(3, 2), Edge(4, 1)], [1, 0, 0, 0])
    assert g.unreachable() == []


def test_reversed_chain_is_unreachable():
    """Edges 1 <- 2 <- 3: information flows 3 -> 2 -> 1, so from leader 1 nobody is reached."""
    msg = _raises(3, [Edge(1, 2), Edge(2, 3)], [1, 0, 0])
    assert _named_unreachable(msg) == {2, 3}


def test_multi_hop_reachability():
    # 1 -> 2 -> 3 -> 4 -> 5, edges listed out of order on purpose
    g = CommGraph(5, [Edge(5, 4), Edge(4, 3), Edge(3, 2), Edge(2, 1)], [1, 0, 0, 0, 0])
    assert g.unreachable() == []
    # leader at the far end: 3 -> 2 -> 1
    g = CommGraph(3, [Edge(1, 2), Edge(2, 3)], [0, 0, 1])
    assert g.unreachable() == []
    assert g.leader_informed == [3]


def test_reachable_from_second_leader_only():
    # UAV 4 is reached only from leader-informed UAV 3
    g = CommGraph(4, [Edge(2, 1), Edge(4, 3)], [1, 0, 1, 0])
    assert g.unreachable() == []
    msg = _raises(4, [Edge(2, 1), Edge(4, 3)], [1, 0, 0, 0])
    assert _named_unreachable(msg) == {3, 4}


# ---------------------------------------------------------------------------- generators


def test_chain_graph():
    g = chain_graph(5)
    assert g.N == 5
    assert g.leader_informed == [1]
    assert g.unreachable() == []
    assert in_neighbours(g, 1) == []
    for k in range(2, 6):
        assert in_neighbours(g, k) == [k - 1]
    L = np.array(
        [
            [0, 0, 0, 0, 0],
            [-1, 1, 0, 0, 0],
            [0, -1, 1, 0, 0],
            [0, 0, -1, 1, 0],
            [0, 0, 0, -1, 1],
        ],
        dtype=float,
    )
    np.testing.assert_array_equal(g.L, L)
    assert chain_graph(1).edges == ()


@pytest.mark.parametrize(
    "n_uavs,branching,parents",
    [
        (7, 2, {2: 1, 3: 1, 4: 2, 5: 2, 6: 3, 7: 3}),
        (7, 3, {2: 1, 3: 1, 4: 1, 5: 2, 6: 2, 7: 2}),
        (4, 1, {2: 1, 3: 2, 4: 3}),
    ],
)
def test_tree_graph_parents(n_uavs, branching, parents):
    g = tree_graph(n_uavs, branching)
    assert g.N == n_uavs
    assert g.leader_informed == [1]
    assert g.unreachable() == []
    assert in_neighbours(g, 1) == []
    for k, parent in parents.items():
        assert in_neighbours(g, k) == [parent]
    assert len(g.edges) == n_uavs - 1


def test_tree_graph_default_branching_is_two():
    assert [e.sender for e in tree_graph(7).edges] == [1, 1, 2, 2, 3, 3]


# ---------------------------------------------------------------------------- algebra


@pytest.mark.parametrize(
    "graph",
    [
        paper_graph(),
        chain_graph(6),
        tree_graph(9, 2),
        CommGraph(3, [Edge(2, 1, 0.5), Edge(3, 1, 2.0), Edge(3, 2, 3.0), Edge(1, 3, 1.5)],
                  [1, 0, 0]),
        CommGraph(4, [Edge(1, 2), Edge(2, 3), Edge(3, 4), Edge(4, 1)], [0, 1, 0, 0]),
    ],
    ids=["paper", "chain6", "tree9", "weighted3", "ring4"],
)
def test_laplacian_plus_theta_nonsingular_for_valid_graphs(graph):
    """Every UAV reached from a leader => L + Theta is a nonsingular M-matrix (Re(eig) > 0)."""
    eig = np.linalg.eigvals(graph.L + graph.Theta)
    assert np.all(eig.real > 1e-9), eig


def test_paper_graph_laplacian_plus_theta_spectrum():
    # L + Theta is block lower triangular: [[2, -1], [-1, 2]] (eig 1, 3) and I_4.
    eig = np.sort(np.linalg.eigvals(paper_graph().L + paper_graph().Theta).real)
    np.testing.assert_allclose(eig, [1.0, 1.0, 1.0, 1.0, 1.0, 3.0], atol=1e-12)


def test_laplacian_plus_theta_singular_when_a_uav_is_unreachable():
    """Why CommGraph rejects unreachable UAVs (matrices built with numpy, not CommGraph).

    Let S be the set of UAVs that no leader-informed UAV reaches. A UAV in S receives nothing
    from outside S (else it would be reached) and has theta = 0. So, ordering S last, L + Theta
    is block lower triangular: the rows of S are zero outside the columns of S, and the block
    (S, S) is a Laplacian of its own (zero row sums), hence singular. Therefore
    det(L + Theta) = det(block of the others) * det(block of S) = 0: the error dynamics of S
    have a zero mode no gain can move. Case 1: 4 UAVs, theta = [1,0,0,0], edges 2<-1, 3<-2,
    UAV 4 receives from nobody (row 4 of L + Theta is zero). Case 2: island 3<-4, 4<-3.
    Case 3: edge 1<-4 (4 sends to 1) leaves 4 unreached: its row is still zero.
    """
    theta = np.diag([1.0, 0.0, 0.0, 0.0])

    def laplacian(edges):
        W = np.zeros((4, 4))
        for i, j in edges:
            W[i - 1, j - 1] = 1.0
        return np.diag(W.sum(axis=1)) - W

    for edges, cut_off in (([(2, 1), (3, 2)], [4]), ([(2, 1), (3, 4), (4, 3)], [3, 4]),
                           ([(2, 1), (3, 2), (1, 4)], [4])):
        M = laplacian(edges) + theta
        assert np.linalg.matrix_rank(M) < 4, edges
        assert abs(np.linalg.det(M)) < 1e-12, edges
        S = [k - 1 for k in cut_off]
        others = [k for k in range(4) if k not in S]
        np.testing.assert_array_equal(M[np.ix_(S, others)], 0.0)  # S receives nothing outside S
        np.testing.assert_allclose(M[np.ix_(S, S)].sum(axis=1), 0.0, atol=1e-15)
        indicator = np.zeros(4)
        indicator[S] = 1.0
        np.testing.assert_allclose((M @ indicator)[S], 0.0, atol=1e-15)
        assert np.min(np.abs(np.linalg.eigvals(M))) < 1e-12
        # and CommGraph refuses exactly these graphs, naming the cut-off UAVs
        msg = _raises(4, edges, [1, 0, 0, 0])
        assert _named_unreachable(msg) == set(cut_off)


def test_errors_are_keyed_by_the_input():
    """A GraphError names the input at fault; a caller writes it in its own keys (KeyedError)."""
    with pytest.raises(GraphError) as info:
        CommGraph(3, [Edge(2, 1), Edge(3, 1), Edge(2, 1)], [1, 0, 0])
    assert info.value.key == "edges[2]"
    assert str(info.value) == "CommGraph.edges[2]: duplicate edge 2 <- 1 (also edges[0])"
    assert info.value.under(lambda path: f"g.{path}") == ("g.edges[2]", "duplicate edge 2 <- 1 (also g.edges[0])")
    with pytest.raises(GraphError) as info:
        CommGraph(2, [Edge(2, 5)], [1, 0])
    assert info.value.under(str.upper) == ("EDGES[0].SENDER", "must be a UAV id in 1..2 (N_UAVS = 2), got 5")
