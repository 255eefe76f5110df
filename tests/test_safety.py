"""Exact step-1 check, projection and recovery (mpc_gantry.control.safety and .geometry).

Independent references: projections are compared with an accurate interior-point QP (cvxpy +
Clarabel), polygons with cddlib's vertex enumeration, recovery inputs with a HiGHS LP written
here, support functions with hand-computed values.
"""

from __future__ import annotations

import cdd
import cvxpy as cp
import numpy as np
import pytest
from scipy.optimize import linprog

from mpc_gantry.control.geometry import (
    clip_polygon,
    project_onto_halfplanes_2d,
    project_onto_polygon,
)
from mpc_gantry.control.safety import (
    KIND_INPUT,
    KIND_MIXED,
    KIND_PLANT,
    MixedConstraints,
    SafetyFilter,
    Step1Rows,
    build_step1_rows,
    support_function,
)
from mpc_gantry.errors import InputError


def _rows(D_u: np.ndarray, r: np.ndarray, kind: np.ndarray) -> Step1Rows:
    """Rows with no state/known-input dependence: the safe set is {D_u u <= r}."""
    k, m = D_u.shape
    nrm = np.linalg.norm(D_u, axis=1)
    return Step1Rows(
        D_u=D_u / nrm[:, None],
        D_z=np.zeros((k, 1)),
        D_a=np.zeros((k, 1)),
        d0=r / nrm,
        kind=kind.astype(np.int8),
        h_W=np.zeros(int(np.sum(kind == KIND_PLANT))),
    )


def _random_rows(rng: np.random.Generator, m: int, k: int, u_max: float = 10.0, spread=3.0):
    """Random plant rows around a random centre plus the box |u_j| <= u_max."""
    D = rng.normal(size=(k, m))
    c = rng.uniform(-u_max, u_max, size=m)
    r = D @ c + rng.uniform(-0.5, spread, size=k) * np.linalg.norm(D, axis=1)
    DU = np.vstack([np.eye(m), -np.eye(m)])
    rU = np.full(2 * m, u_max)
    kind = np.concatenate([np.full(k, KIND_PLANT), np.full(2 * m, KIND_INPUT)])
    return _rows(np.vstack([D, DU]), np.concatenate([r, rU]), kind)


def _qp_projection(p: np.ndarray, D: np.ndarray, r: np.ndarray) -> np.ndarray | None:
    u = cp.Variable(p.size)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(u - p)), [D @ u <= r])
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    if prob.status not in ("optimal",):
        return None
    return np.asarray(u.value)


Z0 = np.zeros(1)
A0 = np.zeros(1)


# ---------------------------------------------------------------------------------------------
# support function
# ---------------------------------------------------------------------------------------------


def test_support_function_box_hand_value():
    W_A = np.vstack([np.eye(2), -np.eye(2)])
    W_b = np.array([30.0, 50.0, 10.0, 50.0])  # w1 in [-10, 30], w2 in [-50, 50]
    C = np.array([[1.0, 2.0], [-1.0, 0.0], [0.0, -0.5]])
    # hand: row 1: 30 + 100; row 2: -w1 max = 10; row 3: 25
    np.testing.assert_allclose(support_function(W_A, W_b, C), [130.0, 10.0, 25.0], rtol=0, atol=0)


def test_support_function_general_polytope_matches_vertices():
    # A triangle with vertices (0,0), (2,0), (0,1): h(c) = max over the vertices.
    W_A = np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 2.0]])
    W_b = np.array([0.0, 0.0, 2.0])
    V = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.0]])
    rng = np.random.default_rng(1)
    C = rng.normal(size=(20, 2))
    np.testing.assert_allclose(support_function(W_A, W_b, C), (C @ V.T).max(axis=1), atol=1e-9)


def test_support_function_unbounded_raises():
    with pytest.raises(InputError, match="W"):
        support_function(np.array([[1.0]]), np.array([1.0]), np.array([[-1.0]]))


def test_build_step1_rows_tightening_and_normalisation():
    # z+ = z + u + w (1-D), P = {2 z <= 4, -z <= 3}, |w| <= 0.5, |u| <= 1.
    rows = build_step1_rows(
        F=[[1.0]], G=[[1.0]], E_a=[[0.0]], E_w=[[1.0]], W_A=[[1.0], [-1.0]], W_b=[0.5, 0.5],
        A=[[2.0], [-1.0]], b=[4.0, 3.0], U_A=[[1.0], [-1.0]], U_b=[1.0, 1.0],
    )  # fmt: skip
    # Normalised rows: z <= 2 and -z <= 3, tightened by 0.5 each.
    np.testing.assert_allclose(rows.d0[:2], [1.5, 2.5])
    np.testing.assert_allclose(rows.h_W, [0.5, 0.5])
    f = SafetyFilter(rows)
    # z0 = 1.2: safe u in [-1, 0.3] (z1 = 1.2 + u <= 1.5) intersected with |u| <= 1.
    np.testing.assert_allclose(f.safe_set(np.array([1.2]), np.zeros(1)), [-1.0, 0.3], atol=1e-15)


# ---------------------------------------------------------------------------------------------
# one input: interval
# ---------------------------------------------------------------------------------------------


def test_interval_projection_is_exact_clip():
    rng = np.random.default_rng(2)
    n_checked = 0
    for _ in range(300):
        rows = _random_rows(rng, 1, rng.integers(1, 8))
        f = SafetyFilter(rows, check_tol=1e-9, proj_margin=0.0)
        S = f.safe_set(Z0, A0)
        # Independent interval: from the raw rows.
        d, r = rows.D_u[:, 0], rows.d0
        lo = max([ri / di for di, ri in zip(d, r, strict=True) if di < 0], default=-np.inf)
        hi = min([ri / di for di, ri in zip(d, r, strict=True) if di > 0], default=np.inf)
        if lo > hi:
            assert S.size == 0
            continue
        np.testing.assert_allclose(S, [lo, hi], rtol=0, atol=1e-12)
        p = rng.uniform(-15, 15, size=1)
        res = f.filter(p, Z0, A0)
        expected = np.clip(p, lo, hi)
        np.testing.assert_allclose(res.u, expected, atol=1e-12)
        assert res.corrected == (not (lo - 1e-9 <= p[0] <= hi + 1e-9))
        assert not res.recovery and res.margin >= -1e-9
        n_checked += 1
    assert n_checked > 100


def test_safe_candidate_is_returned_unchanged():
    rows = _rows(np.array([[1.0], [1.0], [-1.0]]), np.array([2.0, 10.0, 1.0]), np.array([0, 2, 2]))
    f = SafetyFilter(rows)
    res = f.filter(np.array([1.5]), Z0, A0)
    assert not res.corrected and not res.recovery
    assert res.u[0] == 1.5
    assert res.margin == pytest.approx(0.5)


def test_input_independent_row_violated_means_empty_and_recovery():
    # Row 0 has no input coefficient at all (e.g. a reference-only facet): violated for every u.
    rows = Step1Rows(
        D_u=np.array([[0.0], [1.0], [-1.0]]),
        D_z=np.array([[1.0], [0.0], [0.0]]),
        D_a=np.zeros((3, 1)),
        d0=np.array([1.0, 10.0, 10.0]),
        kind=np.array([KIND_PLANT, KIND_INPUT, KIND_INPUT], dtype=np.int8),
        h_W=np.zeros(1),
    )
    f = SafetyFilter(rows)
    assert f.safe_set(np.array([0.5]), A0).size == 2
    assert f.safe_set(np.array([1.5]), A0).size == 0
    res = f.filter(np.array([3.0]), np.array([1.5]), A0)
    assert res.recovery and res.safe_set_empty
    # Every input is equally bad; the recovery keeps the proposal (nearest minimiser).
    assert res.u[0] == pytest.approx(3.0)
    assert res.margin == pytest.approx(-0.5)


def test_recovery_one_input_minimises_max_violation():
    rng = np.random.default_rng(3)
    seen = 0
    for _ in range(400):
        k = int(rng.integers(2, 8))
        D = rng.normal(size=(k, 1))
        r = rng.normal(size=k) * 3.0 - 2.0
        DU = np.array([[1.0], [-1.0]])
        rows = _rows(
            np.vstack([D, DU]),
            np.concatenate([r, [10.0, 10.0]]),
            np.concatenate([np.full(k, KIND_PLANT), [KIND_INPUT, KIND_INPUT]]),
        )
        f = SafetyFilter(rows)
        if f.safe_set(Z0, A0).size:
            continue
        seen += 1
        p = rng.uniform(-12, 12, size=1)
        res = f.filter(p, Z0, A0)
        # Independent LP: min t s.t. D_i u - t <= r_i (plant rows), |u| <= 10.
        Dn, rn = rows.D_u[:k], rows.d0[:k]
        lp = linprog(
            [0.0, 1.0],
            A_ub=np.hstack([Dn, -np.ones((k, 1))]),
            b_ub=rn,
            bounds=[(-10, 10), (None, None)],
            method="highs",
        )
        t_star = lp.fun
        viol = float(np.max(Dn @ res.u - rn))
        assert viol == pytest.approx(t_star, rel=1e-10, abs=1e-9)
        assert abs(res.u[0]) <= 10.0 + 1e-12
        assert res.safe_set_empty
        assert res.recovery == (viol > 1e-9)
    assert seen > 30


# ---------------------------------------------------------------------------------------------
# two inputs: polygon
# ---------------------------------------------------------------------------------------------


def _cdd_vertices(D: np.ndarray, r: np.ndarray) -> np.ndarray:
    mat = cdd.matrix_from_array(
        np.hstack([r[:, None], -D]).tolist(), rep_type=cdd.RepType.INEQUALITY
    )
    g = np.array(cdd.copy_generators(cdd.polyhedron_from_matrix(mat)).array)
    if g.size == 0:
        return np.zeros((0, 2))
    return g[g[:, 0] == 1.0][:, 1:]


def test_clip_polygon_matches_cdd_vertices():
    rng = np.random.default_rng(4)
    checked = 0
    for _ in range(200):
        rows = _random_rows(rng, 2, int(rng.integers(1, 10)))
        f = SafetyFilter(rows)
        V = f.safe_set(Z0, A0)
        W = _cdd_vertices(rows.D_u, rows.d0)
        if W.shape[0] == 0:
            assert V.shape[0] == 0
            continue
        # Clipping may keep duplicate or collinear points; every cdd vertex must appear, and every
        # clipped point must satisfy the rows.
        assert np.all(rows.D_u @ V.T <= rows.d0[:, None] + 1e-9)
        dist = np.min(np.linalg.norm(W[:, None, :] - V[None, :, :], axis=2), axis=1)
        assert np.max(dist) < 1e-9
        checked += 1
    assert checked > 100


def test_clip_polygon_simple_square():
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    out = clip_polygon(sq, np.array([[1.0, 1.0]]), np.array([1.0]))
    assert sorted(map(tuple, np.round(out, 12))) == [(0.0, 0.0), (0.0, 1.0), (1.0, 0.0)]
    assert clip_polygon(sq, np.array([[1.0, 0.0]]), np.array([-1.0])).shape == (0, 2)


def test_polygon_projection_is_nearest_point():
    rng = np.random.default_rng(5)
    checked = corrected = 0
    for _ in range(250):
        rows = _random_rows(rng, 2, int(rng.integers(2, 10)))
        f = SafetyFilter(rows, check_tol=1e-9, proj_margin=1e-9)
        if f.safe_set(Z0, A0).shape[0] == 0:
            continue
        p = rng.uniform(-14, 14, size=2)
        res = f.filter(p, Z0, A0)
        ref = _qp_projection(p, rows.D_u, rows.d0 - 1e-9)
        assert ref is not None
        assert f.passes(res.u, Z0, A0) and not res.recovery
        np.testing.assert_allclose(res.u, ref, atol=2e-7)
        # Nearest: no point of the set is closer (the QP optimum bounds it from below).
        assert np.linalg.norm(res.u - p) <= np.linalg.norm(ref - p) + 1e-9
        checked += 1
        corrected += res.corrected
    assert checked > 100 and corrected > 30


def test_enumeration_projection_equals_polygon_projection():
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(300):
        rows = _random_rows(rng, 2, int(rng.integers(2, 12)))
        D, r = rows.D_u, rows.d0
        p = rng.uniform(-14, 14, size=2)
        f = SafetyFilter(rows)
        V = f.safe_set(Z0, A0)
        u = project_onto_halfplanes_2d(p, D, r)
        if V.shape[0] == 0:
            assert u is None
            continue
        assert u is not None
        inside = np.all(D @ p <= r)
        ref = p if inside else project_onto_polygon(p, V)
        np.testing.assert_allclose(u, ref, atol=1e-9)
        checked += 1
    assert checked > 100


def test_recovery_two_inputs_minimises_max_violation():
    rng = np.random.default_rng(6)
    seen = 0
    for _ in range(300):
        k = int(rng.integers(3, 8))
        D = rng.normal(size=(k, 2))
        r = rng.normal(size=k) * 2.0 - 3.0
        DU = np.vstack([np.eye(2), -np.eye(2)])
        rows = _rows(
            np.vstack([D, DU]),
            np.concatenate([r, np.full(4, 10.0)]),
            np.concatenate([np.full(k, KIND_PLANT), np.full(4, KIND_INPUT)]),
        )
        f = SafetyFilter(rows)
        if f.safe_set(Z0, A0).shape[0]:
            continue
        seen += 1
        res = f.filter(rng.uniform(-12, 12, size=2), Z0, A0)
        Dn, rn = rows.D_u[:k], rows.d0[:k]
        lp = linprog(
            [0.0, 0.0, 1.0],
            A_ub=np.hstack([Dn, -np.ones((k, 1))]),
            b_ub=rn,
            bounds=[(-10, 10), (-10, 10), (None, None)],
            method="highs",
        )
        viol = float(np.max(Dn @ res.u - rn))
        assert viol == pytest.approx(lp.fun, rel=1e-8, abs=1e-8)
        assert np.all(np.abs(res.u) <= 10 + 1e-9)
        assert res.recovery == (viol > 1e-9)
    assert seen > 20


def test_mixed_rows_enter_the_safe_set():
    # |u| <= 10, plant: z1 = z0 + u <= 1 (z0 = 0), mixed: z0 + 2u + a0 <= 1 with a0 = 0.4.
    Y = MixedConstraints(Y_z=[[1.0]], Y_u=[[2.0]], Y_a=[[1.0]], Y_b=[1.0])
    rows = build_step1_rows(
        F=[[1.0]], G=[[1.0]], E_a=[[0.0]], E_w=[[0.0]], W_A=[[1.0], [-1.0]], W_b=[0.0, 0.0],
        A=[[1.0]], b=[1.0], U_A=[[1.0], [-1.0]], U_b=[10.0, 10.0], Y=Y,
    )  # fmt: skip
    assert list(rows.kind) == [KIND_PLANT, KIND_MIXED, KIND_INPUT, KIND_INPUT]
    f = SafetyFilter(rows)
    np.testing.assert_allclose(f.safe_set(np.zeros(1), np.array([0.4])), [-10.0, 0.3], atol=1e-14)
    res = f.filter(np.array([0.9]), np.zeros(1), np.array([0.4]))
    assert res.corrected and res.u[0] == pytest.approx(0.3 - 1e-9 * np.sqrt(6) / 2, abs=1e-12)


def test_filter_rejects_three_inputs_and_unbounded_input_set():
    rows3 = _rows(np.eye(3), np.ones(3), np.full(3, KIND_INPUT))
    with pytest.raises(InputError, match="inputs"):
        SafetyFilter(rows3)
    rows_unb = _rows(np.array([[1.0]]), np.array([1.0]), np.array([KIND_INPUT]))
    with pytest.raises(InputError, match="U"):
        SafetyFilter(rows_unb)


def test_nan_candidate_is_projected_from_zero():
    rows = _rows(
        np.array([[1.0], [1.0], [-1.0]]), np.array([-1.0, 10.0, 10.0]), np.array([0, 2, 2])
    )
    f = SafetyFilter(rows)
    res = f.filter(np.array([np.nan]), Z0, A0)
    assert res.corrected and f.passes(res.u, Z0, A0)
    assert res.u[0] == pytest.approx(-1.0, abs=1e-8)
