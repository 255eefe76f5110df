"""The holding test: a proof that no RCI set exists (invariant_sets/viability.py, theory §10.2)."""

from __future__ import annotations

import numpy as np
import pytest

from invariant_sets import (
    LinearSystem,
    Polytope,
    holding_test,
    rpi_inner,
    switching_test,
    verify_not_held,
)
from invariant_sets.viability import holding_lp, switching_lp


def _integrator(w_max: float) -> tuple[LinearSystem, Polytope]:
    """``z+ = z + u + w``, ``|u| <= 1``, ``|w| <= w_max``, ``|z| <= 1``."""
    sys = LinearSystem(F=[[1.0]], G=[[1.0]], E_a=np.zeros((1, 1)), a_max=[0.0], E_w=[[1.0]],
                       W_A=[[1.0], [-1.0]], W_b=[w_max, w_max], U_A=[[1.0], [-1.0]],
                       U_b=[1.0, 1.0])
    return sys, Polytope([[1.0], [-1.0]], [1.0, 1.0])


def test_a_disturbance_larger_than_the_input_is_proven_unholdable_with_the_hand_computed_slack():
    """Hand-computed: with every row relaxed by ``t``, ``N`` samples of ``w = 1.5`` against
    ``u >= -(1 + t)`` move ``z`` by ``N (0.5 - t)``, which ``|z| <= 1 + t`` allows only for
    ``t >= (0.5 N - 2) / (N + 2)`` = 0.25 at ``N = 10``. The proof's margin is that slack."""
    sys, S = _integrator(1.5)
    r = holding_test(sys, S, None, np.array([1.5]), horizon=10)
    assert not r.held and r.proven
    assert r.slack == pytest.approx(0.25, abs=1e-9)
    assert r.margin == pytest.approx(0.25, abs=1e-7)
    assert r.weight["U"] > 0.5  # the proof leans on the input limit


def test_a_disturbance_the_input_can_cancel_is_held_and_nothing_is_proven():
    sys, S = _integrator(1.5)
    for w in (0.5, 1.0, -1.0):
        r = holding_test(sys, S, None, np.array([w]), horizon=10)
        assert r.held and not r.proven
    # and consistently, an RCI set exists for |w| <= 0.5 (the deadbeat witness u = -z holds it)
    sys1, S1 = _integrator(0.5)
    res = rpi_inner(sys1, S1, K=np.array([[-1.0]]))
    assert res.status == "converged"


def test_the_certificate_reverifies_from_the_arrays_and_a_tampered_one_does_not():
    sys, S = _integrator(1.5)
    w, a = np.array([1.5]), np.zeros(1)
    r = holding_test(sys, S, None, w, a, horizon=10)
    lp = holding_lp(sys, S, None, w, a, 10)
    assert verify_not_held(lp.A_ub, lp.b_ub, lp.A_eq, lp.b_eq, lp.X, r.y, r.mu) > 0.2
    # a negative multiplier is no certificate; multipliers that do not cancel the variables
    # leave a residual the box bound charges, which here voids the proof
    assert verify_not_held(lp.A_ub, lp.b_ub, lp.A_eq, lp.b_eq, lp.X, -r.y, r.mu) == -np.inf
    assert verify_not_held(lp.A_ub, lp.b_ub, lp.A_eq, lp.b_eq, lp.X, r.y, 0.0 * r.mu) < 0.0
    # the same certificate does not prove a holdable disturbance unholdable
    held = holding_lp(sys, S, None, np.array([1.0]), a, 10)
    assert verify_not_held(held.A_ub, held.b_ub, held.A_eq, held.b_eq, held.X, r.y, r.mu) < 0.0


def test_a_pair_outside_the_declared_sets_or_one_that_drives_the_reference_out_is_refused():
    sys, S = _integrator(1.5)
    with pytest.raises(ValueError, match="not a point of W"):
        holding_test(sys, S, None, np.array([1.6]))
    # a reference coordinate r+ = r + a (not controllable) in C = {|r| <= 1}: a = 0.5 held for
    # 10 samples leaves C whatever the controller does, so it proves nothing about the set
    ref = LinearSystem(F=np.eye(2), G=[[1.0], [0.0]], E_a=[[0.0], [1.0]], a_max=[0.5],
                       E_w=[[1.0], [0.0]], W_A=[[1.0], [-1.0]], W_b=[0.1, 0.1],
                       U_A=[[1.0], [-1.0]], U_b=[1.0, 1.0])
    S2 = Polytope([[1.0, 0.0], [-1.0, 0.0]], [1.0, 1.0])
    C2 = Polytope([[0.0, 1.0], [0.0, -1.0]], [1.0, 1.0])
    with pytest.raises(ValueError, match="out of C"):
        holding_test(ref, S2, C2, np.array([0.1]), np.array([0.5]), horizon=10)
    with pytest.raises(ValueError, match="allowed: the known-input box"):
        holding_test(ref, S2, C2, np.array([0.1]), np.array([0.6]), horizon=2)
    assert holding_test(ref, S2, C2, np.array([0.1]), np.array([0.5]), horizon=3).held
    # the same for a tree: 2 samples x 5 switches drive the reference out, naming the depth
    with pytest.raises(ValueError, match="depth: got 5 \\(10 samples\\).*out of C"):
        switching_test(ref, S2, C2, np.array([[0.1], [-0.1]]), np.array([0.5]), dwell=2,
                       depth=5)


def _memoryless() -> tuple[LinearSystem, Polytope]:
    """``z+ = u + w``, ``|u| <= 1``, ``w`` in ``[-1, 1]``, ``|z| <= 0.5``: the input is chosen
    before the disturbance it meets."""
    sys = LinearSystem(F=[[0.0]], G=[[1.0]], E_a=np.zeros((1, 1)), a_max=[0.0], E_w=[[1.0]],
                       W_A=[[1.0], [-1.0]], W_b=[1.0, 1.0], U_A=[[1.0], [-1.0]], U_b=[1.0, 1.0])
    return sys, Polytope([[1.0], [-1.0]], [0.5, 0.5])


def test_a_switching_disturbance_is_proven_unholdable_where_each_constant_one_is_held():
    """Hand-computed: either constant ``w = ±1`` is held by ``u = ∓1`` (``z = 0``). If ``w``
    may be either after ``u_0`` is chosen, ``z_1 = u_0 ± 1`` must satisfy ``|z_1| <= 0.5 + t``
    on both branches, so ``t >= 1 - 0.5`` = 0.5 whatever ``u_0``: the slack and the proof's
    margin are 0.5 (the two tolerance rows, one per branch)."""
    sys, S = _memoryless()
    for w in (1.0, -1.0):
        assert holding_test(sys, S, None, np.array([w]), horizon=5).held
    r = switching_test(sys, S, None, np.array([[1.0], [-1.0]]), dwell=1, depth=1)
    assert not r.held and r.proven
    assert r.slack == pytest.approx(0.5, abs=1e-9)
    assert r.margin == pytest.approx(0.5, abs=1e-7)
    assert r.weight["S"] == pytest.approx(1.0)
    # the certificate re-verifies from the LP rebuilt from the result, and not on a tree that
    # does not switch (the same branch twice is the constant test, which is held)
    lp = r.lp(sys, S, None)
    assert verify_not_held(lp.A_ub, lp.b_ub, lp.A_eq, lp.b_eq, lp.X, r.y, r.mu) > 0.4
    same = switching_lp(sys, S, None, np.array([[1.0], [1.0]]), np.zeros(1), 1, 1)
    assert verify_not_held(same.A_ub, same.b_ub, same.A_eq, same.b_eq, same.X, r.y, r.mu) < 0
    assert switching_test(sys, S, None, np.array([[1.0], [1.0]]), dwell=1, depth=3).held


def test_the_tree_of_one_branch_is_the_constant_test_and_a_wider_tolerance_holds_the_switching():
    sys, S = _integrator(1.5)
    one = switching_test(sys, S, None, np.array([[1.5]]), dwell=5, depth=2)
    const = holding_test(sys, S, None, np.array([1.5]), horizon=10)
    assert one.proven and one.horizon == 10
    assert one.slack == pytest.approx(const.slack, abs=1e-9)
    # with |z| <= 1 the memoryless system holds the switching disturbance (u = 0 keeps z = w)
    mem, _ = _memoryless()
    wide = Polytope([[1.0], [-1.0]], [1.0, 1.0])
    r = switching_test(mem, wide, None, np.array([[1.0], [-1.0]]), dwell=1, depth=6, tail=2)
    assert r.held and not r.proven and r.horizon == 8


def test_a_switching_tree_outside_w_or_too_large_is_refused_naming_the_field():
    sys, S = _memoryless()
    with pytest.raises(ValueError, match="branches: got \\[1.5\\]"):
        switching_test(sys, S, None, np.array([[1.0], [1.5]]))
    with pytest.raises(ValueError, match="dwell: got 0; allowed: an integer >= 1"):
        switching_test(sys, S, None, np.array([[1.0], [-1.0]]), dwell=0)
    with pytest.raises(ValueError, match="tail: got -1"):
        switching_test(sys, S, None, np.array([[1.0], [-1.0]]), tail=-1)
    with pytest.raises(ValueError, match="depth: got 30 .*allowed: a tree of at most"):
        switching_test(sys, S, None, np.array([[1.0], [-1.0]]), depth=30)
