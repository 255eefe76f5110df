"""The facet-by-facet check of a set that carries its linear witness (docs/theory.md §6.7)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import beam_gains, head_gains

from invariant_sets import (
    Polytope,
    check_certificate,
    load_certificate,
    save_certificate,
    verify_rci,
    verify_rci_witness,
)


def _rows(res, C):
    P = res.P.minimal(C)
    return np.array(P.A), np.array(P.b)


@pytest.mark.parametrize("axis", ["head", "beam"])
def test_an_inner_set_passes_the_witness_check_and_the_vertex_check_agrees(axis, head, beam,
                                                                           head_rpi, beam_rpi):
    sys, S, C = head if axis == "head" else beam
    res = head_rpi if axis == "head" else beam_rpi
    K, K_a = (head_gains if axis == "head" else beam_gains)(sys)
    A, b = _rows(res, C)
    w = verify_rci_witness(A, b, sys, (K, K_a), C.A, C.b, S.A, S.b)
    v = verify_rci(A, b, sys, C.A, C.b, S.A, S.b)
    assert w.passed and v.passed, (w.message, v.message)
    assert w.n_vertices == 0 and w.details["method"] == "witness"
    # the witness's worst margin is a lower bound on the best input's (the vertex check's)
    assert w.worst_margin <= v.worst_margin + 1e-9


def test_a_shrunk_set_fails_the_witness_check_with_the_reason(head, head_rpi):
    sys, S, C = head
    K, K_a = head_gains(sys)
    A, b = _rows(head_rpi, C)
    w = verify_rci_witness(A, 0.8 * b, sys, (K, K_a), C.A, C.b, S.A, S.b)
    assert not w.passed and "leaves P" in w.message


def test_a_wrong_witness_fails_though_the_set_is_rci(head, head_rpi):
    """The check is about the stated feedback: a gain that does not hold the set fails it, while
    the vertex check (any input) still passes."""
    sys, S, C = head
    K, K_a = head_gains(sys)
    A, b = _rows(head_rpi, C)
    w = verify_rci_witness(A, b, sys, (0.2 * K, K_a), C.A, C.b, S.A, S.b)
    assert not w.passed
    assert verify_rci(A, b, sys, C.A, C.b, S.A, S.b).passed


def test_the_witness_input_must_respect_the_input_limits(head, head_rpi):
    sys, S, C = head
    K, K_a = head_gains(sys)
    A, b = _rows(head_rpi, C)
    tight = dataclasses.replace(sys, U_b=np.asarray(sys.U_b) * 1e-3)
    w = verify_rci_witness(A, b, tight, (K, K_a), C.A, C.b, S.A, S.b)
    assert not w.passed and "violates U" in w.message


def test_one_gain_per_model_is_checked_per_model(head, head_rpi):
    sys, S, C = head
    K, K_a = head_gains(sys)
    A, b = _rows(head_rpi, C)
    ok = verify_rci_witness(A, b, [sys, sys], [(K, K_a), (K, K_a)], C.A, C.b, S.A, S.b)
    bad = verify_rci_witness(A, b, [sys, sys], [(K, K_a), (0.2 * K, K_a)], C.A, C.b, S.A, S.b)
    assert ok.passed and not bad.passed and bad.worst_model == 1
    # a tuple of pairs is per model too (not mistaken for one pair)
    both = verify_rci_witness(A, b, [sys, sys], ((K, K_a), (0.2 * K, K_a)), C.A, C.b, S.A, S.b)
    assert not both.passed and both.worst_model == 1
    with pytest.raises(ValueError, match="witness"):
        verify_rci_witness(A, b, [sys, sys], [(K, K_a)] * 3, C.A, C.b, S.A, S.b)


def test_a_certificate_stores_its_witness_and_rechecks_with_it(tmp_path, beam, beam_rpi):
    sys, S, C = beam
    K, K_a = beam_gains(sys)
    A, b = _rows(beam_rpi, C)
    path = tmp_path / "beam.npz"
    save_certificate(path, Polytope(A, b), sys, S, C, witness=(K, K_a))
    cert = load_certificate(path)
    assert cert.witness is not None and np.array_equal(cert.witness[0], K)
    res = check_certificate(path)
    assert res.passed and res.details.get("method") == "witness"
    # the witness is hashed with the set: an edited gain is refused
    with np.load(path, allow_pickle=False) as data:
        contents = {k: np.array(data[k]) for k in data.files}
    contents["K_z"] = contents["K_z"] * 1.01
    np.savez(tmp_path / "edited.npz", **contents)
    with pytest.raises(ValueError, match="hash mismatch"):
        load_certificate(tmp_path / "edited.npz")
