"""One sample of input delay as states (invariant_sets/delay.py, docs/theory.md §8.5)."""

from __future__ import annotations

import numpy as np
from conftest import head_gains

from invariant_sets import Polytope, rpi_inner, verify_rci_witness
from invariant_sets.delay import delayed_witness, pending_rows, with_input_delay
from mpc_gantry.testing.standins import head_axis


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
    PA, Pb = pending_rows(sys, (0,))
    pad = np.zeros((S.A.shape[0], 2))
    Sd = Polytope(np.vstack([np.hstack([S.A, pad]), PA]), np.concatenate([S.b, Pb]))
    Cd = Polytope(np.hstack([C.A, np.zeros((C.A.shape[0], 2))]), C.b)
    Kx, Kax = delayed_witness(sys, K, K_a, (0,))
    res = rpi_inner(ds, Sd, Cd, K=Kx, K_a=Kax)
    assert res.status == "converged"
    P = res.P.minimal(Cd)
    check = verify_rci_witness(np.array(P.A), np.array(P.b), ds, (Kx, Kax), Cd.A, Cd.b,
                               Sd.A, Sd.b)
    assert check.passed, check.message
    # the pending acceleration is a state bounded by its box (with the pending room)
    assert np.isclose(np.max(Pb[-2:]), sys.a_max[0] * (1 + 1e-4) + 1e-4)
