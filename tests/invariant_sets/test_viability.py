"""The holding test: a proof that no RCI set exists (invariant_sets/viability.py, theory §10.2)."""

from __future__ import annotations

import numpy as np
import pytest

from invariant_sets import LinearSystem, Polytope, holding_test, rpi_inner, verify_not_held
from invariant_sets.viability import holding_lp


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
