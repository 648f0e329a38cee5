"""Tests for controller.lmi (Theorem 1's LMI) and the matrices of controller.model.

The reference formula is the one of docs/paper.md ("Theorem 1"), in the paper's block order
(rows: N*2n state, N*n disturbance, N*2n output)::

    [ He(I(x)AJ + Th(x)B Yr + L(x)B Yc)   I(x)Bd     (I(x)CJ + Th(x)D Yr + L(x)D Yc)^T ]
    [ *                                   -mu I_Nn   (I(x)Dd)^T                         ]
    [ *                                   *          -I_N2n                             ]

``Theorem1LMI`` returns it with rows/columns grouped per UAV: ``M_grouped = M_paper[p][:, p]``
with ``p = lmi.permutation``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from uavform.controller.graph import CommGraph, Edge
from uavform.controller.lmi import Theorem1LMI, Theorem1Point
from uavform.controller.model import DesignWeights, error_model

@pytest.fixture(scope="module")
def paper_lmi(paper_graph: CommGraph) -> Theorem1LMI:
    return Theorem1LMI(paper_graph, DesignWeights.default(2))


@pytest.fixture(scope="module")
def paper_lmi_n3(paper_graph: CommGraph) -> Theorem1LMI:
    return Theorem1LMI(paper_graph, DesignWeights.default(3))


def _random_weights(rng: np.random.Generator, n: int) -> DesignWeights:
    return DesignWeights(
        C=rng.standard_normal((2 * n, 2 * n)),
        D=rng.standard_normal((2 * n, n)),
        Dd=rng.standard_normal((2 * n, n)),
    )


def _random_point(rng: np.random.Generator, n: int):
    mu = float(rng.uniform(0.5, 3.0))
    R = rng.standard_normal((2 * n, 2 * n))
    J = R @ R.T + 2 * n * np.eye(2 * n)
    Yr = rng.standard_normal((n, 2 * n))
    Yc = rng.standard_normal((n, 2 * n))
    return mu, J, Yr, Yc


def _kron_reference(graph: CommGraph, weights: DesignWeights, mu, J, Yr, Yc) -> np.ndarray:
    """docs/paper.md's formula in the paper's block order, with plain numpy."""
    n, N = weights.n, graph.N
    In, Z = np.eye(n), np.zeros((n, n))
    A = np.block([[Z, In], [Z, Z]])
    B = np.vstack([Z, In])
    Bd = np.vstack([Z, In])
    C, D, Dd = weights.C, weights.D, weights.Dd
    IN, Th, L = np.eye(N), np.diag(graph.theta), graph.L
    X = np.kron(IN, A @ J) + np.kron(Th, B @ Yr) + np.kron(L, B @ Yc)
    Zout = np.kron(IN, C @ J) + np.kron(Th, D @ Yr) + np.kron(L, D @ Yc)
    IBd, IDd = np.kron(IN, Bd), np.kron(IN, Dd)
    return np.block(
        [
            [X + X.T, IBd, Zout.T],
            [IBd.T, -mu * np.eye(N * n), IDd.T],
            [Zout, IDd, -np.eye(N * 2 * n)],
        ]
    )


def _to_paper_order(lmi: Theorem1LMI, M_grouped: np.ndarray) -> np.ndarray:
    p = lmi.permutation
    M_paper = np.empty_like(M_grouped)
    M_paper[np.ix_(p, p)] = M_grouped  # M_grouped = M_paper[p][:, p]
    return M_paper


# ---------------------------------------------------------------------------- model


def test_error_model_matrices():
    A, B, Bd = error_model(2)
    np.testing.assert_array_equal(
        A, [[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 0]]
    )
    np.testing.assert_array_equal(B, [[0, 0], [0, 0], [1, 0], [0, 1]])
    np.testing.assert_array_equal(Bd, B)
    A1, B1, Bd1 = error_model(1)
    np.testing.assert_array_equal(A1, [[0, 1], [0, 0]])
    np.testing.assert_array_equal(B1, [[0], [1]])
    np.testing.assert_array_equal(Bd1, [[0], [1]])


def test_design_weights_default_and_validation():
    w = DesignWeights.default(2)
    assert w.n == 2
    np.testing.assert_array_equal(w.C, np.diag([1.0, 1.0, 1.75, 1.75]))
    np.testing.assert_array_equal(w.D, [[1, 0], [0, 1], [1.5, 0], [0, 1.5]])
    np.testing.assert_array_equal(w.Dd, np.zeros((4, 2)))
    assert DesignWeights.default(3).n == 3
    with pytest.raises(ValueError, match="C must be"):
        DesignWeights(C=np.eye(3), D=np.zeros((3, 1)), Dd=np.zeros((3, 1)))
    with pytest.raises(ValueError, match="D must be a 4 x 2"):
        DesignWeights(C=np.eye(4), D=np.zeros((4, 1)), Dd=np.zeros((4, 2)))
    with pytest.raises(ValueError, match="Dd must be a 4 x 2"):
        DesignWeights(C=np.eye(4), D=np.zeros((4, 2)), Dd=np.zeros((2, 4)))
    with pytest.raises(ValueError, match="non-finite"):
        DesignWeights(C=np.eye(2) * np.nan, D=np.zeros((2, 1)), Dd=np.zeros((2, 1)))


# ---------------------------------------------------------------------------- sizes


def test_shape_and_n_vars_n2(paper_lmi):
    assert paper_lmi.n == 2 and paper_lmi.N == 6
    assert paper_lmi.size == 5 * 2 * 6 == 60
    assert paper_lmi.n_vars == 1 + 2 * 5 + 4 * 4 == 27
    assert paper_lmi.symbolic.shape == (60, 60)
    x = np.random.default_rng(0).standard_normal(27)
    assert paper_lmi.evaluate(x).shape == (60, 60)
    assert sorted(paper_lmi.permutation.tolist()) == list(range(60))


def test_shape_and_n_vars_n3(paper_lmi_n3):
    lmi = paper_lmi_n3
    assert lmi.n == 3 and lmi.N == 6
    assert lmi.size == 5 * 3 * 6 == 90
    assert lmi.n_vars == 1 + 3 * 7 + 4 * 9 == 58
    x = np.random.default_rng(1).standard_normal(58)
    assert lmi.evaluate(x).shape == (90, 90)
    assert sorted(lmi.permutation.tolist()) == list(range(90))


def test_n_vars_n1():
    lmi = Theorem1LMI(CommGraph(1, [], [1]), DesignWeights.default(1))
    assert (lmi.size, lmi.n_vars) == (5, 8)


# ---------------------------------------------------------------------------- decision vector


@pytest.mark.parametrize("fixture", ["paper_lmi", "paper_lmi_n3"])
def test_split_join_round_trip(fixture, request):
    lmi = request.getfixturevalue(fixture)
    rng = np.random.default_rng(2)
    x = rng.standard_normal(lmi.n_vars)
    mu, J, Yr, Yc = lmi.split(x)
    n = lmi.n
    assert isinstance(mu, float) and mu == x[0]
    assert J.shape == (2 * n, 2 * n) and Yr.shape == (n, 2 * n) and Yc.shape == (n, 2 * n)
    np.testing.assert_array_equal(J, J.T)
    np.testing.assert_array_equal(lmi.join(mu, J, Yr, Yc), x)
    mu2, J2, Yr2, Yc2 = _random_point(rng, n)
    back = lmi.split(lmi.join(mu2, J2, Yr2, Yc2))
    assert back[0] == mu2
    for a, b in zip(back[1:], (J2, Yr2, Yc2)):
        np.testing.assert_array_equal(a, b)


def test_decision_vector_layout_n2(paper_lmi):
    """x = [mu; lower triangle of J column by column; vec(Yr); vec(Yc)] (column-major)."""
    x = np.arange(27, dtype=float)
    mu, J, Yr, Yc = paper_lmi.split(x)
    assert mu == 0.0
    J_expected = np.array(
        [
            [1, 2, 3, 4],
            [2, 5, 6, 7],
            [3, 6, 8, 9],
            [4, 7, 9, 10],
        ],
        dtype=float,
    )
    np.testing.assert_array_equal(J, J_expected)
    np.testing.assert_array_equal(Yr, [[11, 13, 15, 17], [12, 14, 16, 18]])
    np.testing.assert_array_equal(Yc, [[19, 21, 23, 25], [20, 22, 24, 26]])


@pytest.mark.parametrize("fixture", ["paper_lmi", "paper_lmi_n3"])
def test_symbolic_and_numeric_split_agree(fixture, request):
    lmi = request.getfixturevalue(fixture)
    mu_s, J_s, Yr_s, Yc_s = lmi.split(lmi.x)
    f = ca.Function("split", [lmi.x], [mu_s, J_s, Yr_s, Yc_s])
    x = np.random.default_rng(3).standard_normal(lmi.n_vars)
    sym = [np.asarray(v.full()) for v in f(x)]
    num = lmi.split(x)
    assert sym[0].item() == num[0]
    for a, b in zip(sym[1:], num[1:]):
        np.testing.assert_array_equal(a, b)


# ---------------------------------------------------------------------------- the matrix


@pytest.mark.parametrize("fixture", ["paper_lmi", "paper_lmi_n3"])
def test_evaluate_symmetric(fixture, request):
    lmi = request.getfixturevalue(fixture)
    rng = np.random.default_rng(4)
    for _ in range(3):
        x = rng.standard_normal(lmi.n_vars)
        M = lmi.evaluate(x)
        assert np.all(np.isfinite(M))
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-12)
        assert np.abs(M).max() > 0.1  # not trivially zero


@pytest.mark.parametrize("fixture", ["paper_lmi", "paper_lmi_n3"])
def test_affine_basis_reproduces_evaluate(fixture, request):
    lmi = request.getfixturevalue(fixture)
    G, m0 = lmi.affine_basis
    assert G.shape == (lmi.size**2, lmi.n_vars)
    assert m0.shape == (lmi.size**2,)
    np.testing.assert_allclose(m0, lmi.evaluate(np.zeros(lmi.n_vars)).ravel(order="F"), atol=0)
    rng = np.random.default_rng(5)
    for _ in range(3):
        x = rng.standard_normal(lmi.n_vars)
        vec = m0 + G @ x
        np.testing.assert_allclose(vec, lmi.evaluate(x).ravel(order="F"), rtol=1e-12, atol=1e-12)
        # column-major: reshape back with order F gives the matrix itself
        np.testing.assert_allclose(
            vec.reshape(lmi.size, lmi.size, order="F"), lmi.evaluate(x), atol=1e-12
        )


def test_affine_basis_constant_part_is_structural(paper_lmi):
    """m0 = M(0): the Bd coupling and -I output block; the mu block is zero at mu = 0."""
    lmi = paper_lmi
    n, N = lmi.n, lmi.N
    M0 = _to_paper_order(lmi, lmi.affine_basis[1].reshape(lmi.size, lmi.size, order="F"))
    np.testing.assert_array_equal(M0[3 * n * N :, 3 * n * N :], -np.eye(2 * n * N))
    np.testing.assert_array_equal(M0[: 2 * n * N, 2 * n * N : 3 * n * N],
                                  np.kron(np.eye(N), error_model(n)[2]))
    np.testing.assert_array_equal(M0[2 * n * N : 3 * n * N, 2 * n * N : 3 * n * N], 0.0)
    np.testing.assert_array_equal(M0[: 2 * n * N, : 2 * n * N], 0.0)


def test_single_uav_by_hand():
    """N = 1, n = 1, theta = [1], L = 0: the 5x5 matrix written out from docs/paper.md."""
    graph = CommGraph(1, [], [1])
    np.testing.assert_array_equal(graph.L, [[0.0]])
    C = np.array([[1.0, 0.5], [-0.3, 2.0]])
    D = np.array([[0.7], [1.5]])
    Dd = np.array([[0.2], [-0.4]])
    lmi = Theorem1LMI(graph, DesignWeights(C=C, D=D, Dd=Dd))
    np.testing.assert_array_equal(lmi.permutation, np.arange(5))  # N = 1: identity

    mu = 2.5
    J = np.array([[3.0, 0.4], [0.4, 1.2]])
    Yr = np.array([[-1.1, -2.3]])
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    Bd = np.array([[0.0], [1.0]])
    top_left = A @ J + J @ A.T + B @ Yr + Yr.T @ B.T
    out = C @ J + D @ Yr  # 2 x 2: output row block
    M_hand = np.zeros((5, 5))
    M_hand[0:2, 0:2] = top_left
    M_hand[0:2, 2:3] = Bd
    M_hand[0:2, 3:5] = out.T
    M_hand[2:3, 0:2] = Bd.T
    M_hand[2, 2] = -mu
    M_hand[2:3, 3:5] = Dd.T
    M_hand[3:5, 0:2] = out
    M_hand[3:5, 2:3] = Dd
    M_hand[3:5, 3:5] = -np.eye(2)

    # the same numbers, entry by entry: He(AJ + B Yr) = [[2 J12, J22 + Yr1], [., 2 Yr2]]
    np.testing.assert_allclose(top_left, [[0.8, 1.2 - 1.1], [1.2 - 1.1, -4.6]], atol=1e-15)

    Yc = np.array([[9.0, -7.0]])  # irrelevant: L = 0
    x = lmi.join(mu, J, Yr, Yc)
    np.testing.assert_array_equal(x, [2.5, 3.0, 0.4, 1.2, -1.1, -2.3, 9.0, -7.0])
    np.testing.assert_allclose(lmi.evaluate(x), M_hand, rtol=0, atol=1e-14)
    # Yc does not enter when there are no edges
    np.testing.assert_allclose(lmi.evaluate(lmi.join(mu, J, Yr, 0 * Yc)), M_hand, atol=1e-14)


def test_two_uavs_permutation_literal():
    lmi = Theorem1LMI(CommGraph(2, [Edge(2, 1)], [1, 0]), DesignWeights.default(1))
    # paper order: state 0-1 (UAV1) 2-3 (UAV2), disturbance 4 (UAV1) 5 (UAV2), output 6-7, 8-9
    np.testing.assert_array_equal(lmi.permutation, [0, 1, 4, 6, 7, 2, 3, 5, 8, 9])


def test_two_uavs_paper_order_against_kron_formula():
    """N = 2, n = 1, edge 2 <- 1 (L = [[0, 0], [-1, 1]]), theta = [1, 0]."""
    graph = CommGraph(2, [Edge(2, 1)], [1, 0])
    np.testing.assert_array_equal(graph.L, [[0.0, 0.0], [-1.0, 1.0]])
    rng = np.random.default_rng(6)
    weights = _random_weights(rng, 1)
    lmi = Theorem1LMI(graph, weights)
    assert lmi.size == 10
    for _ in range(3):
        mu, J, Yr, Yc = _random_point(rng, 1)
        M_grouped = lmi.evaluate(lmi.join(mu, J, Yr, Yc))
        M_paper = _to_paper_order(lmi, M_grouped)
        ref = _kron_reference(graph, weights, mu, J, Yr, Yc)
        np.testing.assert_allclose(M_paper, ref, rtol=0, atol=1e-12)
        p = lmi.permutation
        np.testing.assert_allclose(M_grouped, ref[p][:, p], rtol=0, atol=1e-12)

    # A few entries of the state block written out: UAV 1 tracks the leader (B Yr), UAV 2
    # only couples to UAV 1 (L(x)B Yc). State rows: [p1, v1, p2, v2].
    mu, J, Yr, Yc = 1.0, np.array([[2.0, 0.5], [0.5, 1.0]]), np.array([[-1.0, -3.0]]), \
        np.array([[-0.5, -2.0]])
    M_paper = _to_paper_order(lmi, lmi.evaluate(lmi.join(mu, J, Yr, Yc)))
    S = M_paper[:4, :4]
    # X = [[AJ + B Yr, 0], [-B Yc, AJ + B Yc]]; AJ = [[0.5, 1], [0, 0]]
    X = np.array(
        [
            [0.5, 1.0, 0.0, 0.0],
            [-1.0, -3.0, 0.0, 0.0],
            [0.0, 0.0, 0.5, 1.0],
            [0.5, 2.0, -0.5, -2.0],
        ]
    )
    np.testing.assert_allclose(S, X + X.T, atol=1e-14)
    assert M_paper[4, 4] == -1.0 and M_paper[5, 5] == -1.0  # -mu I
    np.testing.assert_array_equal(M_paper[6:, 6:], -np.eye(4))


@pytest.mark.parametrize("n", [2, 3])
def test_paper_graph_paper_order_against_kron_formula(n, paper_graph):
    rng = np.random.default_rng(10 + n)
    # The paper's edges 1<-2, 2<-1, 3<-1, 4<-1, 5<-2, 6<-2 with weights other than 1.
    edge_weights = (0.7, 1.3, 1.0, 2.0, 1.0, 0.4)
    graph = CommGraph(6, [Edge(e.receiver, e.sender, w) for e, w in zip(paper_graph.edges, edge_weights, strict=True)],
                      paper_graph.theta.tolist())
    weights = _random_weights(rng, n)
    lmi = Theorem1LMI(graph, weights)
    mu, J, Yr, Yc = _random_point(rng, n)
    M_paper = _to_paper_order(lmi, lmi.evaluate(lmi.join(mu, J, Yr, Yc)))
    np.testing.assert_allclose(M_paper, _kron_reference(graph, weights, mu, J, Yr, Yc),
                               rtol=0, atol=1e-11)


def test_grouped_order_has_block_sparsity_of_undirected_graph(paper_lmi):
    lmi = paper_lmi
    b = 5 * lmi.n
    g = lmi.graph
    neighbours = {(e.receiver - 1, e.sender - 1) for e in g.edges}
    neighbours |= {(j, i) for i, j in neighbours}
    rng = np.random.default_rng(7)
    Ms = [lmi.evaluate(rng.standard_normal(lmi.n_vars)) for _ in range(4)]
    zero_pairs = 0
    for i in range(lmi.N):
        for j in range(lmi.N):
            blocks = [M[b * i : b * (i + 1), b * j : b * (j + 1)] for M in Ms]
            if i != j and (i, j) not in neighbours:
                zero_pairs += 1
                for blk in blocks:
                    np.testing.assert_array_equal(blk, 0.0, err_msg=f"block ({i + 1}, {j + 1})")
            else:
                assert any(np.abs(blk).max() > 1e-6 for blk in blocks), (i + 1, j + 1)
    # 6 UAVs, 5 undirected edges: 30 off-diagonal blocks, 10 of them couplings
    assert zero_pairs == 20

    # the affine basis has the same structure: no row of G for a zero block depends on x
    G, m0 = lmi.affine_basis
    pattern = (np.abs(G).sum(axis=1).A1 + np.abs(m0)).reshape(lmi.size, lmi.size, order="F")
    for i in range(lmi.N):
        for j in range(lmi.N):
            if i != j and (i, j) not in neighbours:
                assert not pattern[b * i : b * (i + 1), b * j : b * (j + 1)].any()


def test_grouped_diagonal_block_is_single_uav_lmi(paper_graph):
    """UAV i's diagonal block: He(AJ + th_i B Yr + l_ii B Yc), Bd, (CJ + th_i D Yr + l_ii D Yc)."""
    graph = paper_graph
    rng = np.random.default_rng(8)
    weights = _random_weights(rng, 2)
    lmi = Theorem1LMI(graph, weights)
    mu, J, Yr, Yc = _random_point(rng, 2)
    M = lmi.evaluate(lmi.join(mu, J, Yr, Yc))
    A, B, Bd = error_model(2)
    C, D, Dd = weights.C, weights.D, weights.Dd
    for i in range(6):
        th, lii = graph.theta[i], graph.L[i, i]
        X = A @ J + th * B @ Yr + lii * B @ Yc
        Z = C @ J + th * D @ Yr + lii * D @ Yc
        ref = np.block([[X + X.T, Bd, Z.T], [Bd.T, -mu * np.eye(2), Dd.T], [Z, Dd, -np.eye(4)]])
        np.testing.assert_allclose(M[10 * i : 10 * (i + 1), 10 * i : 10 * (i + 1)], ref,
                                   atol=1e-12)


def test_definiteness_preserved_by_permutation(paper_lmi):
    rng = np.random.default_rng(9)
    x = rng.standard_normal(paper_lmi.n_vars)
    M = paper_lmi.evaluate(x)
    np.testing.assert_allclose(np.linalg.eigvalsh(M),
                               np.linalg.eigvalsh(_to_paper_order(paper_lmi, M)), atol=1e-10)


# ---------------------------------------------------------------------------- gains


def test_point_gains_and_gamma_by_hand():
    lmi = Theorem1LMI(CommGraph(1, [], [1]), DesignWeights.default(1))
    J = np.array([[2.0, 0.0], [0.0, 4.0]])
    Yr = np.array([[2.0, 8.0]])
    Yc = np.array([[-1.0, 2.0]])
    pt = lmi.point(lmi.join(2.25, J, Yr, Yc))
    assert isinstance(pt, Theorem1Point)
    assert pt.mu == 2.25
    assert pt.gamma == pytest.approx(1.5, abs=1e-15)
    np.testing.assert_allclose(pt.Kr, [[1.0, 2.0]], atol=1e-15)
    np.testing.assert_allclose(pt.Kc, [[-0.5, 0.5]], atol=1e-15)


def test_point_gains_random_n2(paper_lmi):
    rng = np.random.default_rng(11)
    mu, J, Yr, Yc = _random_point(rng, 2)
    pt = paper_lmi.point(paper_lmi.join(mu, J, Yr, Yc))
    np.testing.assert_allclose(pt.J, J, atol=0)
    np.testing.assert_allclose(pt.Kr, Yr @ np.linalg.inv(J), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(pt.Kc, Yc @ np.linalg.inv(J), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(pt.Kr @ J, Yr, atol=1e-12)
    assert pt.Kr.shape == (2, 4) and pt.Kc.shape == (2, 4)
    assert pt.gamma == pytest.approx(np.sqrt(mu), rel=1e-15)
    assert not np.allclose(pt.Kr, Yr)  # J is not the identity: the inverse really matters
