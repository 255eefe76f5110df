"""Gantry-sized stand-in problems: every algorithm's set passes the verifier, perturbed sets are
rejected, and simulated closed loops with an LP controller stay inside."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import beam_gains, head_gains
from scipy.optimize import linprog

from invariant_sets import (
    LinearSystem,
    Polytope,
    grow_rci,
    max_rci,
    rpi_inner,
    verify_rci,
    verify_rci_witness,
)
from mpc_gantry.testing.standins import beam_axis, head_axis


def _verify(res, sys, S):
    C = res.C
    return verify_rci(res.P.A, res.P.b, sys, C_A=C.A, C_b=C.b, S_A=S.A, S_b=S.b)


def _box_vertices(lo, hi):
    grids = np.meshgrid(*[[a, b] for a, b in zip(lo, hi, strict=True)], indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def _controller(sys, A, b, z, a, W_vertices):
    """Independent one-step LP controller: maximise the worst slack of the successor in P."""
    hW = np.max((A @ sys.E_w) @ W_vertices.T, axis=1)
    m = sys.m
    rhs = b - hW - A @ (sys.F @ z + sys.E_a @ a)
    A_ub = np.vstack([np.hstack([A @ sys.G, np.ones((A.shape[0], 1))]),
                      np.hstack([sys.U_A, np.zeros((sys.U_A.shape[0], 1))])])
    b_ub = np.concatenate([rhs, sys.U_b])
    c = np.zeros(m + 1)
    c[-1] = -1.0
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * m + [(None, 1e3)],
                  method="highs")
    assert res.status == 0
    return res.x[:m]


def _simulate(sys, res, n_points=6, n_steps=80, seed=0):
    """Random points of C ∩ P under random a (kept in C, as the generator does) and random w."""
    rng = np.random.default_rng(seed)
    X = res.set.minimal()
    V = X.vertices()
    A, b = res.P.A, res.P.b
    C = res.C
    W_lo, W_hi = -sys.W_b[sys.W.A.shape[0] // 2:], sys.W_b[: sys.W.A.shape[0] // 2]
    Wv = _box_vertices(W_lo, W_hi)
    worst = np.inf
    for _ in range(n_points):
        z = rng.dirichlet(np.ones(V.shape[0])) @ V
        for _ in range(n_steps):
            a = rng.uniform(-sys.a_max, sys.a_max)
            if not C.contains(sys.F @ z * 0 + z + sys.E_a @ a - (sys.F @ z - sys.F @ z)):
                a = -a
            u = _controller(sys, A, b, z, a, Wv)
            w = Wv[rng.integers(Wv.shape[0])] if rng.random() < 0.5 else rng.uniform(W_lo, W_hi)
            z_ref_next = z + sys.E_a @ a
            if not C.contains(z_ref_next):  # the reference generator never leaves C
                a = -a
                u = _controller(sys, A, b, z, a, Wv)
            z = sys.step(z, u, a, w)
            worst = min(worst, float(np.min(b - A @ z)), float(np.min(C.b - C.A @ z)))
            assert np.all(sys.U_A @ u <= sys.U_b + 1e-9)
    return worst


def _push_facets_out_of_S(P, C, S):
    """b with the facets of P most aligned with one row of S pushed outward until C ∩ P leaves
    S: one facet when that suffices, else the 2, 4, ... most aligned ones (near-twin facets)."""
    for s_row in S.A:
        order = np.argsort(-(P.A @ s_row))
        for j in (1, 2, 4, 8):
            b = P.b.copy()
            b[order[:j]] += 1e4
            X = Polytope(P.A, b).intersect(C)
            if X.is_bounded() and not S.contains_polytope(X, tol=1e-6):
                return b, j
    pytest.fail("no facet shift leaves S")


# ---------------------------------------------------------------------- head axis (3 states)
def test_head_rpi_verified_and_simulated(head, head_rpi):
    sys, S, C = head
    assert head_rpi.status == "converged" and head_rpi.rci
    v = _verify(head_rpi, sys, S)
    assert v.passed, v.message
    assert v.worst_margin >= 0.0
    assert _simulate(sys, head_rpi) >= -1e-7


def test_head_max_verified_and_contains_rpi(head, head_max, head_rpi):
    sys, S, C = head
    assert head_max.status == "converged" and head_max.rci
    v = _verify(head_max, sys, S)
    assert v.passed, v.message
    # the maximal set contains every RCI set, in particular the closed-loop one (on C)
    assert head_max.set.contains_polytope(head_rpi.set, tol=1e-6)
    assert _simulate(sys, head_max, seed=1) >= -1e-7


def test_head_max_is_maximal_facet_shift_rejected(head, head_max):
    """Shifting any facet of the maximal set outward (beyond the built-in margin) breaks RCI."""
    sys, S, C = head
    P = head_max.P
    X = head_max.set
    rejected = 0
    for i in range(0, P.n_facets, 3):
        b = P.b.copy()
        b[i] += 2.0  # µm-scale shift, far above the 1e-6 margin
        shifted = Polytope(P.A, b)
        if shifted.intersect(C).minimal().n_facets == 0 or X.contains_polytope(
            shifted.intersect(C)
        ):
            continue  # the facet is inactive on C; moving it changes nothing
        v = verify_rci(P.A, b, sys, C_A=C.A, C_b=C.b, S_A=S.A, S_b=S.b)
        assert not v.passed, f"facet {i} shifted outward still passed: {v.message}"
        rejected += 1
    assert rejected >= P.n_facets // 6


def test_head_rpi_perturbations_rejected(head, head_rpi, head_max):
    """Perturbations of the closed-loop set: (1) its |e| facets pushed beyond S; (2) the set
    enlarged about the origin (every facet moved out) until it is no longer inside the maximal
    RCI set, so it cannot be RCI. The verifier must reject both."""
    sys, S, C = head
    P = head_rpi.P
    b, _ = _push_facets_out_of_S(P, C, S)
    v = verify_rci(P.A, b, sys, C_A=C.A, C_b=C.b, S_A=S.A, S_b=S.b)
    assert not v.passed and "not inside S" in v.message
    Xmax = head_max.set
    # the rpi set (on C) is 0-symmetric here; grow the non-C part only
    for kappa in (1.1, 1.3, 1.6, 2.0, 3.0):
        big = Polytope(P.A, P.b * kappa)
        if not Xmax.contains_polytope(big.intersect(C), tol=1e-6):
            break
    else:
        pytest.fail("could not leave the maximal set by scaling")
    v = verify_rci(big.A, big.b, sys, C_A=C.A, C_b=C.b)
    assert not v.passed and "leaves P" in v.message


def test_head_grow_every_iterate_verified(head, head_rpi):
    sys, S, C = head
    g = grow_rci(sys, S, head_rpi, max_iter=4)
    assert g.rci and g.status in ("stopped", "converged"), g.message
    v = _verify(g, sys, S)
    assert v.passed, v.message
    # it grew: contains the seed on C and is strictly larger in some direction
    assert g.set.contains_polytope(head_rpi.set, tol=1e-6)
    assert not head_rpi.set.contains_polytope(g.set, tol=1e-6)


def test_head_multi_model(head):
    """One set for two head masses: RCI for each model separately."""
    models = [head_axis(mass=m)[0] for m in (30.0, 40.0)]
    _, S, C = head
    K, K_a = head_gains(models[0])
    r = rpi_inner(models, S, C, K=K, K_a=K_a)
    assert r.rci, r.message
    for sys in models:
        v = _verify(r, sys, S)
        assert v.passed, v.message
    m = max_rci(models, S, C, max_iter=100)
    assert m.rci, m.message
    for sys in models:
        v = _verify(m, sys, S)
        assert v.passed, v.message
    # a set made for one model only is not valid for the lighter-and-heavier pair in general:
    # the multi-model maximal set is contained in each single-model maximal set
    single = max_rci(models[0], S, C, max_iter=100)
    assert single.set.contains_polytope(m.set, tol=1e-6)


# ---------------------------------------------------------------------- beam axes (5 states)
def test_beam_rpi_verified_and_simulated(beam, beam_rpi):
    sys, S, C = beam
    assert beam_rpi.status == "converged" and beam_rpi.rci, beam_rpi.message
    v = _verify(beam_rpi, sys, S)
    assert v.passed, v.message
    assert _simulate(sys, beam_rpi, n_points=4, n_steps=60) >= -1e-7


def test_beam_rpi_shifted_facet_breaks_S(beam, beam_rpi):
    sys, S, C = beam
    P = beam_rpi.P
    b, _ = _push_facets_out_of_S(P, C, S)
    v = verify_rci(P.A, b, sys, C_A=C.A, C_b=C.b, S_A=S.A, S_b=S.b)
    assert not v.passed
    assert "not inside S" in v.message


def test_beam_multi_model(beam):
    _, S, C = beam
    models = [beam_axis(head_pos=x)[0] for x in (-0.055, 0.0, 0.055)]
    K, K_a = beam_gains(models[1])
    r = rpi_inner(models, S, C, K=K, K_a=K_a)
    assert r.rci, r.message
    for sys in models:
        v = _verify(r, sys, S)
        assert v.passed, v.message


def test_a_merge_capped_by_what_a_row_pays_keeps_a_set_the_width_relative_merge_empties():
    """Three head positions over the whole beam at 4.5 m/s²: merging the models' rows by the
    set's width alone (the reference speed makes it 1000 mm/s wide) tightens the input rows by
    more than a step of disturbance and empties the set; capping the tightening at half of what
    the row pays for a and W keeps it, and it is sound (inside the unmerged set, verified for
    every model). The capped merge keeps near-twin rows, whose vertices floating-point
    enumeration cannot find: such a set is checked with its witness (LPs only)."""
    models = [beam_axis(head_pos=x, a_max=4.5)[0] for x in (-0.75, 0.0, 0.75)]
    _, S, C = beam_axis(a_max=4.5)
    K, K_a = beam_gains(models[1])
    width_only = rpi_inner(models, S, C, K=K, K_a=K_a)
    assert width_only.status == "empty", width_only.message
    capped = rpi_inner(models, S, C, K=K, K_a=K_a, merge_loss=0.5)
    assert capped.status == "converged" and capped.rci, capped.message
    unmerged = rpi_inner(models, S, C, K=K, K_a=K_a, merge_models=False)
    assert unmerged.rci, unmerged.message
    assert unmerged.set.contains_polytope(capped.set, tol=1e-6)
    v = verify_rci_witness(capped.P.A, capped.P.b, models, (K, K_a), C.A, C.b, S.A, S.b)
    assert v.passed, v.message
    with pytest.raises(ValueError, match="merge_loss"):
        rpi_inner(models, S, C, K=K, K_a=K_a, merge_loss=0.0)


@pytest.mark.slow
def test_beam_grow_verified(beam, beam_rpi):
    """One inside-out step on the 5-state problem (the next projection is stopped by the time
    budget): the returned iterate is verified and strictly larger than the seed."""
    sys, S, C = beam
    g = grow_rci(sys, S, beam_rpi, max_iter=2, time_budget_s=5)
    assert g.rci and g.status in ("stopped", "converged"), g.message
    assert g.info["certified"][:1] == [True]
    v = _verify(g, sys, S)
    assert v.passed, v.message
    assert g.set.contains_polytope(beam_rpi.set, tol=1e-6)
    assert not beam_rpi.set.contains_polytope(g.set, tol=1e-6)


def test_head_strict_game_set_passes_box_game_verifier(head, head_max):
    """A set built for the stricter ∃u∀a game (a treated as an unknown disturbance) is accepted
    by the verifier of the ∀a∃u game, and lies inside the ∀a∃u maximal set."""
    sys, S, C = head
    q = sys.q
    W_A = np.block([[sys.W_A, np.zeros((sys.W_A.shape[0], 1))],
                    [np.zeros((2, q)), np.array([[1.0], [-1.0]])]])
    W_b = np.concatenate([sys.W_b, sys.a_max, sys.a_max])
    strict = LinearSystem(F=sys.F, G=sys.G, E_a=np.zeros((3, 0)), a_max=[],
                          E_w=np.hstack([sys.E_w, sys.E_a]), W_A=W_A, W_b=W_b,
                          U_A=sys.U_A, U_b=sys.U_b)
    r = max_rci(strict, S, C, max_iter=100)
    assert r.rci, r.message
    v = verify_rci(r.P.A, r.P.b, sys, C_A=C.A, C_b=C.b, S_A=S.A, S_b=S.b)
    assert v.passed, v.message
    assert head_max.set.contains_polytope(r.set, tol=1e-6)


def test_head_mixed_constraint_acceleration_bound(head):
    """A mixed constraint bounding the plant acceleration (affine in state and input):
    |-(b/M) ẋ + (k/M) i| <= 12 m/s², i.e. in scaled units (ẋ in mm/s)."""
    sys, S, C = head
    b_over_m, k_over_m, acc_max = 60.0 / 35.0, 60.0 / 35.0, 12.0
    Y_z = np.array([[0.0, -b_over_m * 1e-3, 0.0], [0.0, b_over_m * 1e-3, 0.0]])
    Y_u = np.array([[k_over_m], [-k_over_m]])
    sysY = LinearSystem(F=sys.F, G=sys.G, E_a=sys.E_a, a_max=sys.a_max, E_w=sys.E_w,
                        W_A=sys.W_A, W_b=sys.W_b, U_A=sys.U_A, U_b=sys.U_b, Y_z=Y_z, Y_u=Y_u,
                        Y_a=np.zeros((2, 1)), Y_b=[acc_max, acc_max])
    K, K_a = head_gains(sys)
    for res in (rpi_inner(sysY, S, C, K=K, K_a=K_a), max_rci(sysY, S, C, max_iter=100)):
        assert res.rci, res.message
        v = _verify(res, sysY, S)
        assert v.passed, v.message
        assert v.input_violation <= 1e-9
    # the bound costs something: the maximal set without it is strictly larger
    free = max_rci(sys, S, C, max_iter=100)
    assert free.set.contains_polytope(res.set, tol=1e-6)
    assert not res.set.contains_polytope(free.set, tol=1e-6)


def test_head_grow_template_keeps_facets(head, head_rpi):
    """Template growth: same normals as the seed, every iterate verified, larger than the seed,
    inside the maximal set."""
    sys, S, C = head
    g = grow_rci(sys, S, head_rpi, max_iter=30, template=True)
    assert g.rci and g.status in ("converged", "stopped"), g.message
    assert g.P.n_facets <= head_rpi.P.n_facets
    v = _verify(g, sys, S)
    assert v.passed, v.message
    assert g.set.contains_polytope(head_rpi.set, tol=1e-6)
    assert not head_rpi.set.contains_polytope(g.set, tol=1e-6)
