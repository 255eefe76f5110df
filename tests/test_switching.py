"""Per-segment beam sets with verified hand-overs on the whole diagonal (issue 12, theory §7.2).

The shipped diagonal move of García-Herreros (head over ±0.21 m, 21 segments, 0.1 mm) is computed
once per module; its one common beam set is empty, so the pair is per-segment.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from invariant_sets import read_bank
from mpc_gantry import cli
from mpc_gantry.errors import CacheError
from mpc_gantry.motion.paths import Line, ToolPath
from mpc_gantry.sets import compute_pair, get_pair, load_pair, save_pair
from mpc_gantry.sets.problems import design_key
from mpc_gantry.workflows.runs import (
    build_limits,
    build_plant,
    build_trajectory,
    load_scenario_machine,
    make_controller,
)
from mpc_gantry.workflows.scenario import load_scenario
from mpc_gantry.workflows.simulation import simulate


@pytest.fixture(scope="module")
def diagonal():
    sc = load_scenario("garcia_diagonal")
    m = load_scenario_machine(sc)
    return sc, m, compute_pair(sc, m)


def test_the_diagonal_has_no_common_beam_set_but_per_segment_sets_certify_its_tolerance(diagonal):
    sc, _, pair = diagonal
    beam = pair.beam
    assert beam.segments is not None and len(beam.segments) == 21
    ver = beam.verification
    assert "empty" in ver["common_set"]
    assert ver["passed"] and ver["method"] == "segments+handover"
    # every ordered adjacent pair has its own passing hand-over check
    assert sorted(tuple(r["pair"]) for r in ver["pairs"]) == sorted(
        [(s, s + 1) for s in range(20)] + [(s + 1, s) for s in range(20)])
    assert all(r["passed"] and r["worst_margin"] >= 0.0 for r in ver["pairs"])
    assert all(r["passed"] for r in ver["segments"])
    assert pair.consistency.ok
    assert pair.bounds.lemma1 <= sc.tolerance.eps_c


def test_a_bank_of_per_segment_sets_lists_every_hand_over_and_a_broken_one_is_refused(
        diagonal, tmp_path, capsys):
    from test_declared_uncertainty import _rehash

    sc, m, pair = diagonal
    bank = tmp_path / "bank"
    save_pair(pair, bank, sc, m)
    sw = json.loads((bank / "manifest.json").read_text())["bank_metadata"]["switching"]
    assert len(sw["adjacency_pairs_checked"]) == 40 and sw["verified"] is True

    # segment 10's set moved by 1 um along e_y: still invariant on its own, but its neighbours'
    # successors no longer land in it
    def shift(arrays):
        arrays["b"] = arrays["b"] + arrays["A"] @ np.array([1.0, 0, 0, 0, 0])

    _rehash(bank, "beam_seg10.npz", shift)
    with pytest.raises(CacheError, match="per-segment") as info:
        load_pair(bank, sc, m)
    # refused for a hand-over into the moved set (the pair checks are listed first)
    assert "FAIL (hand-over)" in str(info.value)
    # and `sets verify` finds it from the files alone, whatever the manifest says
    assert cli.main(["--quiet", "sets", "verify", str(bank)]) == 1
    out = capsys.readouterr().out
    assert out.count("hand-over") == 40 and "hand-over 0 -> 1: PASS" in out
    assert "hand-over 9 -> 10: FAIL" in out or "hand-over 11 -> 10: FAIL" in out


def test_a_full_speed_path_across_every_segment_both_ways_stays_in_the_sets_it_hands_over_to(
        diagonal):
    sc, m, pair = diagonal
    path = ToolPath([Line((-0.2, -0.2), (0.2, 0.2)), Line((0.2, 0.2), (-0.2, -0.2))])
    traj = build_trajectory(sc, path, build_limits(sc))
    assert np.max(np.abs(traj.v[:, 0])) >= 0.99 * sc.feed.v_max[0]  # full speed on both legs
    res = simulate(build_plant(sc, m), make_controller("mpc", sc, m, pair), traj, m)
    log = res.log
    seg = np.asarray(log["segment"])
    crossings = np.diff(seg)
    assert set(seg) == set(range(21))
    assert np.sum(crossings > 0) >= 20 and np.sum(crossings < 0) >= 20
    # every beam state in the set of the segment the head is in (the one it was handed into)
    assert np.all(log["in_set_y"]) and np.all(log["in_set_x"])
    assert not np.any(log["recovery_y"])
    assert np.max(log["util_y"]) <= 1.0 and np.max(log["util_x"]) <= 1.0
    assert np.all(np.abs(res.e_y) <= pair.bounds.ey)
    assert np.all(res.contour <= pair.bounds.euclidean)


def test_two_workers_build_the_same_per_segment_sets_bit_for_bit(diagonal):
    from mpc_gantry.sets.switching import segmented_sets

    _, _, pair = diagonal
    # the sequential sets were verified in the fixture; equal arrays are the same proof
    par = segmented_sets(pair.beam.problem, verify_set=False, n_jobs=2)
    for (A1, b1), (A2, b2) in zip(pair.beam.segments, par.sets, strict=True):
        assert np.array_equal(A1, A2) and np.array_equal(b1, b2)
    assert par.witness[3][0].tobytes() == pair.beam.witness[3][0].tobytes()


def test_a_missing_segment_is_rebuilt_alone_and_the_rest_of_the_bank_is_kept(diagonal, tmp_path):
    sc, m, pair = diagonal
    d = tmp_path / f"{sc.name}-{design_key(sc, m)[:16]}"
    save_pair(pair, d, sc, m)
    stored = {}
    for i in range(21):
        with np.load(d / f"beam_seg{i:02d}.npz") as z:
            stored[i] = (z["A"].copy(), z["b"].copy())
    (d / "beam_seg07.npz").unlink()
    got, origin = get_pair(sc, m, cache_dir=tmp_path)
    assert "segments [7] rebuilt alone" in origin, origin
    for i in set(range(21)) - {7}:  # kept bit for bit
        assert np.array_equal(got.beam.segments[i][0], stored[i][0])
        assert np.array_equal(got.beam.segments[i][1], stored[i][1])
    # the rebuilt segment and every hand-over, its neighbours' into it included, verified
    ver = got.beam.verification
    assert ver["passed"] and ver["rebuilt_segments"] == [7] and len(ver["pairs"]) == 40
    assert {tuple(r["pair"]) for r in ver["pairs"]} >= {(6, 7), (8, 7), (7, 6), (7, 8)}
    assert got.consistency.ok and got.bounds.lemma1 <= sc.tolerance.eps_c
    # the repaired bank was written back whole (every file listed and hashed)
    bank = read_bank(d)
    assert len(bank.certificates) == 22
    assert len(bank.manifest["bank_metadata"]["switching"]["pair_checks"]) == 40
