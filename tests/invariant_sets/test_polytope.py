"""Polytope operations against hand-computed values and independent checks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from invariant_sets import LinearSystem, Polytope, max_rci, pre_box, rpi_inner, verify_rci


def test_normalisation_and_box():
    P = Polytope([[2.0, 0.0], [0.0, -3.0]], [4.0, 6.0])
    np.testing.assert_allclose(P.A, [[1, 0], [0, -1]])
    np.testing.assert_allclose(P.b, [2, 2])
    B = Polytope.from_box([-1, -2], [3, 4])
    assert B.as_box() is not None
    lo, hi = B.as_box()
    np.testing.assert_allclose(lo, [-1, -2])
    np.testing.assert_allclose(hi, [3, 4])
    c, r = B.chebyshev()
    assert r == pytest.approx(2.0)
    assert B.support(np.array([[1.0, 1.0]]))[0] == pytest.approx(7.0)
    assert B.contains([3.0, 4.0]) and not B.contains([3.0 + 1e-6, 0.0])
    with pytest.raises(ValueError, match="lower"):
        Polytope.from_box([1], [0])
    with pytest.raises(ValueError, match="b: got length"):
        Polytope([[1.0, 0.0]], [1.0, 2.0])


def test_redundancy_vertices_and_hull_agree():
    rng = np.random.default_rng(3)
    for _ in range(4):
        P = Polytope(rng.standard_normal((30, 3)), np.ones(30))
        M = P.minimal()
        V = P.vertices()
        # independent: qhull hull of the vertices has exactly the irredundant facets
        hull = ConvexHull(V)
        normals = np.unique(np.round(hull.equations[:, :3], 6), axis=0)
        assert M.n_facets == normals.shape[0]
        # each vertex is active on >= 3 facets and satisfies all
        slack = M.b - V @ M.A.T
        assert slack.min() > -1e-7
        assert np.all((slack < 1e-7).sum(axis=1) >= 3)


def test_projection_fm_equals_vertex_method():
    rng = np.random.default_rng(5)
    P = Polytope(rng.standard_normal((25, 4)), np.ones(25))
    a = P.project([0, 2])
    b = P.project([0, 2], method="vertex")
    assert a.contains_polytope(b, tol=1e-8) and b.contains_polytope(a, tol=1e-8)
    # independent: projected vertices' hull
    V = P.vertices()[:, [0, 2]]
    assert a.n_facets == len(ConvexHull(V).vertices)


def test_pontryagin_inverse_map_slice_intersection():
    B = Polytope.from_symmetric_box([2.0, 3.0])
    D = B.pontryagin_diff_box([0.5, 1.0])
    np.testing.assert_allclose(D.as_box()[1], [1.5, 2.0])
    D2 = B.pontryagin_diff(Polytope.from_symmetric_box([0.5, 1.0]))
    assert D.contains_polytope(D2) and D2.contains_polytope(D)
    # {x : 2x ∈ B} = half box
    H = B.inverse_map(2.0 * np.eye(2))
    np.testing.assert_allclose(H.as_box()[1], [1.0, 1.5])
    Sl = Polytope([[1.0, 1.0], [-1.0, 0.0], [0.0, -1.0]], [1.0, 0.0, 0.0]).slice([0], [0.25])
    np.testing.assert_allclose(Sl.support(np.array([[1.0], [-1.0]])), [0.75, 0.0], atol=1e-9)
    I = B.intersect(Polytope([[1.0, 1.0]], [0.0])).minimal()
    assert I.contains([-2.0, 2.0]) and not I.contains([1.0, 0.5])


def test_empty_unbounded_and_errors():
    E = Polytope([[1.0], [-1.0]], [-1.0, 0.0])  # x <= -1 and x >= 0
    assert E.is_empty() and not E.is_feasible()
    M = E.minimal()
    assert M.n_facets == 1 and M.b[0] < 0  # canonical empty, not an empty array
    U = Polytope([[1.0, 0.0]], [1.0])
    assert not U.is_bounded()
    with pytest.raises(ValueError, match="unbounded"):
        U.vertices()
    with pytest.raises(ValueError, match="keep"):
        U.project([0, 0])
    with pytest.raises(ValueError, match="dimension"):
        U.intersect(Polytope.from_box([0], [1]))


def _simple_system(w=0.0, u_max=1.0):
    return LinearSystem(
        F=[[1.0, 1.0], [0.0, 1.0]], G=[[0.0], [1.0]], E_a=np.zeros((2, 0)), a_max=[],
        E_w=np.eye(2), W_A=np.vstack([np.eye(2), -np.eye(2)]), W_b=[w] * 4,
        U_A=[[1.0], [-1.0]], U_b=[u_max, u_max],
    )


def test_linear_system_validation():
    with pytest.raises(ValueError, match="F"):
        LinearSystem(F=np.ones((2, 3)), G=np.ones((2, 1)), E_a=np.zeros((2, 0)), a_max=[],
                     E_w=np.eye(2), W_A=[[1, 0]], W_b=[1], U_A=[[1]], U_b=[1])
    with pytest.raises(ValueError, match="unbounded disturbance"):
        LinearSystem(F=np.eye(2), G=np.ones((2, 1)), E_a=np.zeros((2, 0)), a_max=[],
                     E_w=np.eye(2), W_A=[[1.0, 0.0]], W_b=[1.0], U_A=[[1.0]], U_b=[1.0])
    with pytest.raises(ValueError, match="empty input set"):
        LinearSystem(F=np.eye(1), G=np.ones((1, 1)), E_a=np.zeros((1, 0)), a_max=[],
                     E_w=np.eye(1), W_A=[[1.0], [-1.0]], W_b=[1.0, 1.0],
                     U_A=[[1.0], [-1.0]], U_b=[-1.0, 0.0])
    with pytest.raises(ValueError, match="a_max"):
        LinearSystem(F=np.eye(1), G=np.ones((1, 1)), E_a=np.ones((1, 1)), a_max=[-1.0],
                     E_w=np.eye(1), W_A=[[1.0], [-1.0]], W_b=[1.0, 1.0],
                     U_A=[[1.0], [-1.0]], U_b=[1.0, 1.0])
    with pytest.raises(ValueError, match="Y_z, Y_u, Y_a, Y_b"):
        LinearSystem(F=np.eye(1), G=np.ones((1, 1)), E_a=np.zeros((1, 0)), a_max=[],
                     E_w=np.eye(1), W_A=[[1.0], [-1.0]], W_b=[1.0, 1.0],
                     U_A=[[1.0], [-1.0]], U_b=[1.0, 1.0], Y_z=[[1.0]])


def test_empty_problem_gives_status_not_exception():
    # the disturbance moves x1 by up to 6 per step in a box of half-width 5: nothing survives
    sys = _simple_system(w=6.0)
    S = Polytope.from_symmetric_box([5.0, 5.0])
    r = max_rci(sys, S)
    assert r.status == "empty" and not r.rci and "empty" in r.message
    assert r.P.n_facets >= 1  # never a silent empty array
    b = rpi_inner(sys, S, K=np.array([[-0.4, -1.0]]))
    assert b.status == "empty" and not b.rci
    v = verify_rci(r.P.A, r.P.b, sys, S_A=S.A, S_b=S.b)
    assert not v.passed and not v.nonempty


def test_unbounded_problem_gives_status():
    # x2 is never constrained and not coupled back: the maximal set is a slab in x2
    sys = LinearSystem(F=np.eye(2), G=np.eye(2), E_a=np.zeros((2, 0)), a_max=[], E_w=np.eye(2),
                       W_A=np.vstack([np.eye(2), -np.eye(2)]), W_b=[0.1] * 4,
                       U_A=np.vstack([np.eye(2), -np.eye(2)]), U_b=[1.0] * 4)
    S = Polytope([[1.0, 0.0], [-1.0, 0.0]], [1.0, 1.0])
    r = max_rci(sys, S)
    assert r.status == "unbounded" and not r.rci and "unbounded" in r.message
    b = rpi_inner(sys, S, K=np.array([[-0.5, 0.0], [0.0, 0.0]]))
    assert b.status == "unbounded" and not b.rci
    v = verify_rci(r.P.A, r.P.b, sys, S_A=S.A, S_b=S.b)
    assert not v.passed and not v.bounded


def test_iteration_cap_fails_loudly():
    sys = _simple_system(w=0.1)
    S = Polytope.from_symmetric_box([5.0, 5.0])
    r = max_rci(sys, S, max_iter=1)
    assert r.status == "cap_reached" and not r.rci and "NOT RCI" in r.message


def test_pre_box_by_hand():
    """Scalar x+ = x + u + a + w, |u| <= 1, |a| <= 0.5 (known), |w| <= 0.2, target |x| <= 1:
    for the worst a-vertex, x ± 0.5 must be brought into [-0.8, 0.8] by |u| <= 1, so
    Pre = [-1.3, 1.3]."""
    sys = LinearSystem(F=[[1.0]], G=[[1.0]], E_a=[[1.0]], a_max=[0.5], E_w=[[1.0]],
                       W_A=[[1.0], [-1.0]], W_b=[0.2, 0.2], U_A=[[1.0], [-1.0]], U_b=[1.0, 1.0])
    Q = pre_box(sys, Polytope.from_symmetric_box([1.0]))
    np.testing.assert_allclose(np.sort(Q.support(np.array([[1.0], [-1.0]]))), [1.3, 1.3])
    # with a mixed constraint |x + u| <= 0.3 the reach shrinks to [-(0.3+0.?) ...]: x+u in
    # [-0.3, 0.3] and x + u + a in [-0.8, 0.8] for |a| <= 0.5 is then always true, so
    # Pre = {x : ∃u, |u|<=1, |x+u|<=0.3} = [-1.3, 1.3] as well; tighten |x + u| <= 0.1 and
    # |u| <= 0.5: Pre = [-0.6, 0.6]
    sys2 = LinearSystem(F=[[1.0]], G=[[1.0]], E_a=[[1.0]], a_max=[0.5], E_w=[[1.0]],
                        W_A=[[1.0], [-1.0]], W_b=[0.2, 0.2], U_A=[[1.0], [-1.0]],
                        U_b=[0.5, 0.5], Y_z=[[1.0], [-1.0]], Y_u=[[1.0], [-1.0]],
                        Y_a=[[0.0], [0.0]], Y_b=[0.1, 0.1])
    Q2 = pre_box(sys2, Polytope.from_symmetric_box([1.0]))
    np.testing.assert_allclose(Q2.support(np.array([[1.0], [-1.0]])), [0.6, 0.6])
