"""One set per mode of a switched system with hand-overs checked by the independent facet LPs
(docs/theory.md §7.2)."""

from __future__ import annotations

import numpy as np
import pytest

from invariant_sets import (
    LinearSystem,
    Polytope,
    chain_successors,
    lqr_gain,
    rpi_switched,
    verify_handover_witness,
    verify_rci_witness,
)

# Three modes of a sampled double integrator whose input gain changes from mode to mode, and whose
# output constraint |z0 - c z1| <= 1 tilts with the mode (the beam's |e - x theta| rows, in small).
_B = (0.5, 1.0, 2.0)
_TILT = (-1.5, 0.0, 1.5)


def _mode(s: int) -> tuple[LinearSystem, Polytope, np.ndarray]:
    F = np.array([[1.0, 0.1], [0.0, 1.0]])
    G = np.array([[0.005 * _B[s]], [0.1 * _B[s]]])
    sys = LinearSystem(F=F, G=G, E_a=np.zeros((2, 0)), a_max=np.zeros(0), E_w=np.eye(2),
                       W_A=np.vstack([np.eye(2), -np.eye(2)]), W_b=np.full(4, 0.01),
                       U_A=np.array([[1.0], [-1.0]]), U_b=np.array([4.0, 4.0]))
    row = np.array([1.0, -_TILT[s]])
    S = Polytope(np.vstack([row, -row, [0.0, 1.0], [0.0, -1.0]]), np.array([1.0, 1.0, 0.6, 0.6]))
    K = lqr_gain(F, G, np.diag([10.0, 1.0]), np.array([[1.0]]))
    return sys, S, K


@pytest.fixture(scope="module")
def switched():
    modes = [_mode(s) for s in range(3)]
    systems = [m[0] for m in modes]
    res = rpi_switched(systems, [m[1] for m in modes], None, [m[2] for m in modes],
                       [np.zeros((1, 0))] * 3, chain_successors(3))
    return modes, res


def test_a_chain_hands_over_only_to_its_neighbours():
    assert chain_successors(4) == ((0, 1), (1, 0, 2), (2, 1, 3), (3, 2))


def test_every_mode_set_and_every_hand_over_passes_the_independent_facet_check(switched):
    modes, res = switched
    assert res.converged, res.message
    for s, (sys, S, K) in enumerate(modes):
        P = res.P[s]
        own = verify_rci_witness(P.A, P.b, sys, (K, np.zeros((1, 0))), S_A=S.A, S_b=S.b)
        assert own.passed, own.message
        for t in res.successors[s][1:]:
            h = verify_handover_witness(P.A, P.b, res.P[t].A, res.P[t].b, sys,
                                        (K, np.zeros((1, 0))))
            assert h.passed and h.worst_margin >= 0.0, (s, t, h.message)


def test_the_witness_puts_sampled_successors_in_every_neighbours_set(switched):
    modes, res = switched
    rng = np.random.default_rng(3)
    for s, (sys, _, K) in enumerate(modes):
        lo, hi = res.P[s].bounding_box()
        z = rng.uniform(lo, hi, size=(4000, 2))
        z = z[np.all(z @ res.P[s].A.T <= res.P[s].b, axis=1)]
        assert len(z) > 100
        w = rng.choice([-0.01, 0.01], size=z.shape)  # the vertices of W
        nxt = z @ (sys.F + sys.G @ K).T + w
        assert np.all(np.abs(z @ K.T) <= 4.0 + 1e-9)  # the witness's input is admissible
        for t in res.successors[s]:
            assert np.all(nxt @ res.P[t].A.T <= res.P[t].b[None, :] + 1e-9), (s, t)


def test_an_end_mode_set_holds_states_that_the_other_end_mode_forbids(switched):
    # why per-mode sets: one set for every mode would have to exclude these states
    modes, res = switched
    S2 = modes[2][1]
    assert np.max(res.P[0].support(S2.A) - S2.b) > 0.05


def test_a_hand_over_into_a_shrunk_neighbour_fails_the_check(switched):
    modes, res = switched
    sys, _, K = modes[0]
    P0, P1 = res.P[0], res.P[1]
    h = verify_handover_witness(P0.A, P0.b, P1.A, 0.5 * P1.b, sys, (K, np.zeros((1, 0))))
    assert not h.passed and h.worst_margin < 0.0
    assert "leaves the target set" in h.message


def test_a_facet_cap_below_the_converged_row_count_stops_the_construction_without_a_claim(
        switched):
    modes, res = switched
    most = max(max(f) for f in res.facets)
    capped = rpi_switched([m[0] for m in modes], [m[1] for m in modes], None,
                          [m[2] for m in modes], [np.zeros((1, 0))] * 3, chain_successors(3),
                          facet_cap=most - 1)
    assert capped.status == "cap_reached" and not capped.converged
    assert "facet cap" in capped.message
    # a cap the construction stays under changes nothing, array for array
    same = rpi_switched([m[0] for m in modes], [m[1] for m in modes], None,
                        [m[2] for m in modes], [np.zeros((1, 0))] * 3, chain_successors(3),
                        facet_cap=most)
    assert same.converged
    assert all(np.array_equal(p.A, q.A) and np.array_equal(p.b, q.b)
               for p, q in zip(same.P, res.P, strict=True))


def test_a_round_cap_below_the_converged_round_count_stops_the_construction_without_a_claim(
        switched):
    modes, res = switched
    capped = rpi_switched([m[0] for m in modes], [m[1] for m in modes], None,
                          [m[2] for m in modes], [np.zeros((1, 0))] * 3, chain_successors(3),
                          max_iter=res.iterations - 1)
    assert capped.status == "cap_reached" and not capped.converged
