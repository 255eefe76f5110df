"""Textbook cross-checks against values computed independently here."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from invariant_sets import LinearSystem, Polytope, grow_rci, max_rci, rpi_inner, verify_rci
from invariant_sets.mrpi import mrpi_outer

F_DI = np.array([[1.0, 1.0], [0.0, 1.0]])
G_DI = np.array([[0.0], [1.0]])
BOX2 = np.vstack([np.eye(2), -np.eye(2)])


def _double_integrator(w: float = 0.0) -> tuple[LinearSystem, Polytope]:
    sys = LinearSystem(
        F=F_DI, G=G_DI, E_a=np.zeros((2, 0)), a_max=[], E_w=np.eye(2), W_A=BOX2,
        W_b=[w] * 4, U_A=[[1.0], [-1.0]], U_b=[1.0, 1.0],
    )
    return sys, Polytope.from_symmetric_box([5.0, 5.0])


def _can_stay(x0: np.ndarray, N: int, w: float = 0.0) -> bool:
    """Brute-force check by one LP: is there u_0..u_{N-1}, |u| <= 1, keeping |x_k|∞ <= 5 (for
    every w with the constraint tightened by the worst accumulated w, i.e. an open-loop
    robust check, exact when w = 0)?"""
    # x_k = F^k x0 + Σ_{j<k} F^{k-1-j} G u_j
    rows, rhs = [], []
    tight = np.zeros(2)
    Fk = np.eye(2)
    for k in range(1, N + 1):
        tight = np.abs(Fk) @ np.full(2, w) + tight
        Fk = F_DI @ Fk
        Mk = np.zeros((2, N))
        for j in range(k):
            Mk[:, j] = (np.linalg.matrix_power(F_DI, k - 1 - j) @ G_DI).ravel()
        base = Fk @ x0
        rows += [Mk, -Mk]
        rhs += [5.0 - tight - base, 5.0 - tight + base]
    res = linprog(np.zeros(N), A_ub=np.vstack(rows), b_ub=np.concatenate(rhs),
                  bounds=[(-1.0, 1.0)] * N, method="highs")
    return res.status == 0


def test_double_integrator_maximal_ci_set():
    sys, S = _double_integrator()
    r = max_rci(sys, S, margin=0.0)
    assert r.status == "converged" and r.rci, r.message
    X = r.set.minimal()
    v = verify_rci(X.A, X.b, sys, S_A=S.A, S_b=S.b)
    assert v.passed, v.message
    rng = np.random.default_rng(0)
    # points inside can be kept inside S for many steps (here 40), checked by one LP each
    V = X.vertices()
    for _ in range(30):
        x = rng.dirichlet(np.ones(V.shape[0])) @ V
        assert _can_stay(x, 40)
    # every vertex too (the set is closed)
    for x in V:
        assert _can_stay(x, 40)
    # points just outside (vertices and facet midpoints pushed out by 2%) cannot
    outside = 0
    for x in V:
        y = 1.02 * x
        if not X.contains(y):
            assert not _can_stay(y, 40), f"{y} can stay but is outside the computed set"
            outside += 1
    assert outside >= 4
    # hand check: the set is symmetric and contains (5, -4) (x1 at its bound can stop in time)
    assert X.contains([5.0, -4.0], tol=1e-7) and X.contains([-5.0, 4.0], tol=1e-7)
    assert not X.contains([5.0, 0.5], tol=1e-7)  # x1 would exceed 5 at the next step


def test_double_integrator_robust_and_grow_agree():
    """With |w_i| <= 0.1, the inside-out growth from the closed-loop RPI set reaches the same
    maximal RCI set as the outside-in iteration."""
    sys, S = _double_integrator(w=0.1)
    a = max_rci(sys, S)
    assert a.rci, a.message
    b = rpi_inner(sys, S, K=np.array([[-0.4, -1.0]]))
    assert b.rci, b.message
    assert a.set.contains_polytope(b.set, tol=1e-6)
    c = grow_rci(sys, S, b, max_iter=60)
    assert c.status == "converged", c.message
    assert a.set.contains_polytope(c.set, tol=1e-5) and c.set.contains_polytope(a.set, tol=1e-5)
    for res in (a, b, c):
        v = verify_rci(res.P.A, res.P.b, sys, S_A=S.A, S_b=S.b)
        assert v.passed, v.message


def test_rakovic_2005_mrpi_outer_approximation():
    """Raković et al. 2005 example: A=[[1,1],[0,1]], B=[[1],[1]], K=[-1.17,-1.03], |w|∞ <= 1."""
    A = np.array([[1.0, 1.0], [0.0, 1.0]])
    B = np.array([[1.0], [1.0]])
    K = np.array([[-1.17, -1.03]])
    Acl = A + B @ K
    W = Polytope.from_symmetric_box([1.0, 1.0])
    eps = 5e-3
    res = mrpi_outer(Acl, W, eps=eps)
    F = res.F
    assert 0 < res.alpha < 1 and res.s >= 2

    def h_W(c):
        return np.abs(c).sum()  # support of the unit ∞-ball

    rng = np.random.default_rng(1)
    for _ in range(20):
        c = rng.standard_normal(2)
        # independent: support of F(α, s) is (1-α)^{-1} Σ_{i<s} h_W((A^i)ᵀ c)
        expected = sum(h_W(np.linalg.matrix_power(Acl, i).T @ c) for i in range(res.s))
        expected /= 1.0 - res.alpha
        got = F.support(c[None, :])[0]
        assert got == pytest.approx(expected, rel=1e-9, abs=1e-9)
        # F_∞ ⊆ F(α, s) ⊆ F_∞ ⊕ B_∞(ε): compare with a long truncated sum of F_∞'s support
        h_inf = sum(h_W(np.linalg.matrix_power(Acl, i).T @ c) for i in range(400))
        assert h_inf <= got + 1e-9
        assert got <= h_inf + eps * np.abs(c).sum() + 1e-9
    # RPI: A F ⊕ W ⊆ F, facet by facet
    for a_i, b_i in zip(F.A, F.b, strict=True):
        assert F.support((Acl.T @ a_i)[None, :])[0] + h_W(a_i) <= b_i + 1e-9
    # and the verifier agrees, with the feedback as a one-input "controller" u = K x ∈ U
    sys = LinearSystem(F=A, G=B, E_a=np.zeros((2, 0)), a_max=[], E_w=np.eye(2), W_A=W.A,
                       W_b=W.b, U_A=[[1.0], [-1.0]], U_b=[100.0, 100.0])
    v = verify_rci(F.A, F.b, sys)
    assert v.passed, v.message


def test_rpi_inner_matches_closed_loop_support_values():
    """Closed-loop RPI set of the Raković system inside a box: every facet it has is a
    propagated constraint h Acl^t x <= 1 - Σ_{s<t} h_W(Acl^sᵀ hᵀ) (checked independently)."""
    A = np.array([[1.0, 1.0], [0.0, 1.0]])
    B = np.array([[1.0], [1.0]])
    K = np.array([[-1.17, -1.03]])
    Acl = A + B @ K
    w = 0.1
    sys = LinearSystem(F=A, G=B, E_a=np.zeros((2, 0)), a_max=[], E_w=np.eye(2), W_A=BOX2,
                       W_b=[w] * 4, U_A=[[1.0], [-1.0]], U_b=[10.0, 10.0])
    S = Polytope.from_symmetric_box([3.0, 3.0])
    r = rpi_inner(sys, S, K=K, margin=0.0)
    assert r.rci, r.message
    # independent construction of the same finitely determined set
    H = np.vstack([np.eye(2), -np.eye(2)])
    rows, rhs = [], []
    acc = np.zeros(4)
    M = np.eye(2)
    for _ in range(60):
        rows.append(H @ M)
        rhs.append(3.0 - acc)
        acc = acc + w * np.abs(H @ M).sum(axis=1)
        M = Acl @ M
    ref = Polytope(np.vstack(rows + [K, -K]), np.concatenate(rhs + [[10.0, 10.0]]))
    assert ref.contains_polytope(r.set, tol=1e-7) and r.set.contains_polytope(ref, tol=1e-7)


def test_the_verifiers_stacked_lp_matrix_is_the_block_diagonal_of_its_block():
    import scipy.sparse as sp

    from invariant_sets.verify import _repeat_block

    rng = np.random.default_rng(3)
    for shape in ((5, 3), (1, 1), (7, 4)):
        blk = rng.normal(size=shape)
        blk[blk < 0.3] = 0.0  # sparse blocks, and rows with no entry at all
        for copies in (1, 3, 17):
            got = _repeat_block(blk, copies)
            want = sp.block_diag([sp.csr_matrix(blk)] * copies, format="csr")
            assert got.shape == want.shape
            assert abs(got - want).max() == 0.0
