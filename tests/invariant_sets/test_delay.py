"""One sample of input delay as states (invariant_sets/delay.py, docs/theory.md §8.5)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import head_gains

from invariant_sets import LinearSystem, Polytope, rpi_inner, verify_rci_witness
from invariant_sets.delay import delayed_witness, pending_rows, with_input_delay
from mpc_gantry.testing.standins import TS, head_axis


def _closed_loop(sys, K, K_a, z0, a_seq):
    z, out = z0.copy(), [z0.copy()]
    for a in a_seq:
        z = sys.F @ z + sys.G @ (K @ z + K_a @ a) + sys.E_a @ a
        out.append(z)
    return np.array(out)


def test_with_the_known_input_previewed_the_delayed_loop_is_the_undelayed_one_a_sample_late():
    """Hand-checkable: with ``a`` among the delayed known inputs, the input chosen at ``k`` meets
    ``a(k+1)``, so from ``z(1)`` on the delayed closed loop (no ``w``) repeats the undelayed one
    exactly; treated as acting now, ``a`` is not cancelled and the two differ."""
    sys, _, _ = head_axis()
    K, K_a = head_gains(sys)
    rng = np.random.default_rng(3)
    a_seq = rng.uniform(-5.0, 5.0, size=(40, 1))
    z0 = np.array([3.0, -20.0, 40.0])
    u_pend = np.array([0.7])
    # the undelayed loop from z(1), the state the pending input leads to
    z1 = sys.F @ z0 + sys.G @ u_pend + sys.E_a @ a_seq[0]
    ref = _closed_loop(sys, K, K_a, z1, a_seq[1:])
    for delayed_known, same in (((0,), True), ((), False)):
        ds = with_input_delay(sys, delayed_known)
        Kx, Kax = delayed_witness(sys, K, K_a, delayed_known)
        x = np.concatenate([z0, u_pend, a_seq[0] if delayed_known else []])
        traj = [x[:3]]
        for k in range(len(a_seq) - 1):
            known = a_seq[k + 1] if delayed_known else a_seq[k]
            x = ds.F @ x + ds.G @ (Kx @ x + Kax @ known) + ds.E_a @ known
            traj.append(x[:3])
        gap = np.max(np.abs(np.array(traj[1:]) - ref[: len(traj) - 1]))
        assert (gap < 1e-9 * np.max(np.abs(ref))) == same, (delayed_known, gap)


def test_a_delayed_inner_set_with_the_previewed_input_passes_the_witness_check():
    sys, S, C = head_axis()
    K, K_a = head_gains(sys)
    ds = with_input_delay(sys, (0,))
    _assert_inner_set_passes_the_witness_check(ds, sys, S, C, delayed_witness(sys, K, K_a, (0,)))
    # the pending acceleration is a state bounded by its box (with the pending room)
    _, Pb = pending_rows(sys, (0,))
    assert np.isclose(np.max(Pb[-2:]), sys.a_max[0] * (1 + 1e-4) + 1e-4)


def _assert_inner_set_passes_the_witness_check(ds, sys, S, C, witness):
    """The delayed system's inner set of ``witness`` on the head stand-in's constraints (with
    the pending rows) exists and passes the independent witness check."""
    PA, Pb = pending_rows(sys, (0,))
    pad = np.zeros((S.A.shape[0], 2))
    Sd = Polytope(np.vstack([np.hstack([S.A, pad]), PA]), np.concatenate([S.b, Pb]))
    Cd = Polytope(np.hstack([C.A, np.zeros((C.A.shape[0], 2))]), C.b)
    Kx, Kax = witness
    res = rpi_inner(ds, Sd, Cd, K=Kx, K_a=Kax)
    assert res.status == "converged"
    P = res.P.minimal(Cd)
    check = verify_rci_witness(np.array(P.A), np.array(P.b), ds, (Kx, Kax), Cd.A, Cd.b,
                               Sd.A, Sd.b)
    assert check.passed, check.message


def _exact_reference(sys, ts):
    """The stand-in with the reference's position integrated exactly over the step
    (``e+`` gains ``ts^2/2 a``): the sub-sample systems then compose to the whole one."""
    E_a = np.array([[0.5 * ts**2 * 1e6], [0.0], [ts * 1e3]])  # um and mm/s per m/s^2
    return LinearSystem(F=sys.F, G=sys.G, E_a=E_a, a_max=sys.a_max, E_w=sys.E_w, W_A=sys.W_A,
                        W_b=sys.W_b, U_A=sys.U_A, U_b=sys.U_b)


def _sub_sample_systems(f):
    """The stand-in head axis over a whole sample, over its first ``f`` and over the rest."""
    whole, S, C = head_axis()
    first, _, _ = head_axis(ts=f * TS)
    rest, _, _ = head_axis(ts=(1.0 - f) * TS)
    return (_exact_reference(whole, TS), _exact_reference(first, f * TS),
            _exact_reference(rest, (1.0 - f) * TS), S, C)


def test_a_fractional_delay_sampled_at_the_switches_is_the_undelayed_loop():
    """Hand-checkable: with the input acting from ``k + f`` and the reference acceleration
    stepping at the same instants, the delayed system reproduces the sub-sample composition, and
    its witness (the undelayed law at the predicted switch state) makes the loop sampled at the
    switches the undelayed loop exactly."""
    f = 0.3
    whole, first, rest, _, _ = _sub_sample_systems(f)
    # the sub-sample systems compose to the whole sample (exact discretisations)
    assert np.allclose(rest.F @ first.F, whole.F, rtol=1e-12, atol=1e-12)
    assert np.allclose(rest.F @ first.G + rest.G, whole.G, rtol=1e-12, atol=1e-12)
    assert np.allclose(rest.F @ first.E_a + rest.E_a, whole.E_a, rtol=1e-12, atol=1e-12)
    K, K_a = head_gains(whole)
    ds = with_input_delay(whole, (0,), after_switch=(rest.G, rest.E_a))
    Kx, Kax = delayed_witness(whole, K, K_a, (0,), to_switch=(first.F, first.G, first.E_a))
    rng = np.random.default_rng(5)
    a_seq = rng.uniform(-5.0, 5.0, size=(40, 1))
    z0, u_pend, a_pend = np.array([3.0, -20.0, 40.0]), np.array([0.7]), np.array([1.5])
    x = np.concatenate([z0, u_pend, a_pend])
    switch = []
    for k in range(len(a_seq)):
        z_s = first.F @ x[:3] + first.G @ x[3:4] + first.E_a @ x[4:]
        switch.append(z_s)
        u = Kx @ x + Kax @ a_seq[k]
        # the composition by hand: pending input and acceleration until the switch, then the new
        by_hand = rest.F @ z_s + rest.G @ u + rest.E_a @ a_seq[k]
        x = ds.F @ x + ds.G @ u + ds.E_a @ a_seq[k]
        assert np.allclose(x[:3], by_hand, rtol=1e-12, atol=1e-9)
        assert np.allclose(x[3:], np.concatenate([u, a_seq[k]]))
    ref = _closed_loop(whole, K, K_a, switch[0], a_seq)
    gap = np.max(np.abs(np.array(switch) - ref[: len(switch)]))
    assert gap < 1e-9 * np.max(np.abs(ref)), gap


def test_a_fractional_delay_has_an_inner_set_that_passes_the_witness_check():
    whole, first, rest, S, C = _sub_sample_systems(0.3)
    K, K_a = head_gains(whole)
    ds = with_input_delay(whole, (0,), after_switch=(rest.G, rest.E_a))
    witness = delayed_witness(whole, K, K_a, (0,), to_switch=(first.F, first.G, first.E_a))
    _assert_inner_set_passes_the_witness_check(ds, whole, S, C, witness)


def test_a_fractional_delay_refuses_split_matrices_of_the_wrong_shape():
    whole, _, rest, _, _ = _sub_sample_systems(0.3)
    with pytest.raises(ValueError, match=r"after_switch E_new: got shape \(1, 3\)"):
        with_input_delay(whole, (0,), after_switch=(rest.G, rest.E_a.T))
    with pytest.raises(ValueError, match="after_switch G_new"):
        with_input_delay(whole, (0,), after_switch=(rest.G.T, rest.E_a))
