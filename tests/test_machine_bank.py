"""A set bank per machine (issue 12 step 2, docs/theory.md §7.3, docs/design-decisions.md §11).

One run of four 70 mm segments (8..11 of 20) of the laser cutter's bank
``scenarios/banks/yuan2019_laser.toml`` is built once per module into a temporary cache; the
full-travel bank belongs to ``benchmarks/bench_machine_bank.py``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from invariant_sets import read_bank
from mpc_gantry.cli.main import main
from mpc_gantry.errors import InputError
from mpc_gantry.sets import get_pair
from mpc_gantry.sets.machine_bank import segments_for
from mpc_gantry.sets.machine_cache import bank_machine, build_run, machine_pair, run_dir
from mpc_gantry.workflows.bank import build_machine_bank
from mpc_gantry.workflows.certification import certify
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import load_bank_design, load_scenario

SMALL = Path(__file__).parent / "data" / "yuan2019_bank_small.toml"
SMALL_DECLARED = Path(__file__).parent / "data" / "yuan2019_bank_small_declared.toml"
RANGE = (-0.10, 0.10)  # segments 8..11 of the bank's 20
RUN = (8, 12)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    res = build_machine_bank("yuan2019_laser", *RANGE, cache_dir=cache)
    return cache, res


def _arrays(directory: Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    bank = read_bank(directory)
    return {c.metadata["caller"]["machine_segment"]: (c.arrays["A"], c.arrays["b"])
            for c in bank.certificates if c.metadata["caller"]["axis"] == "y"}


def test_a_head_range_maps_to_the_segments_of_the_fixed_machine_grid_that_cover_it():
    d = load_bank_design("yuan2019_laser")
    assert d.count == 20
    assert segments_for(d, *RANGE) == RUN
    assert segments_for(d, -0.02, 0.02) == (9, 11)
    assert segments_for(d, -0.07, 0.07) == (9, 11)  # on the edges: no extra segment
    with pytest.raises(InputError, match="inside bank yuan2019_laser's travel"):
        segments_for(d, -0.71, 0.0)


def test_a_run_of_the_machine_bank_passes_the_independent_verifier_from_its_files(built, capsys):
    cache, res = built
    assert res["verified"] and res["run"] == list(RUN) and res["segments"] == 4
    assert res["ordered_pairs"] == 6
    d = Path(res["directory"])
    # every file and every listed hand-over re-checked from the files alone (theory §7.2)
    assert main(["sets", "verify", str(d)]) == 0
    out = capsys.readouterr().out
    assert out.count("hand-over") == 6 and "FAIL" not in out
    # each segment file is named by its machine-grid index and carries its own key
    names = sorted(p.name for p in d.glob("beam_seg*"))
    assert [n.split(".")[0] for n in names] == [f"beam_seg{s:03d}" for s in range(*RUN)]
    keys = {c.metadata["caller"]["segment_key"] for c in read_bank(d).certificates
            if c.metadata["caller"]["axis"] == "y"}
    assert len(keys) == 4


def test_a_scenario_inside_the_bank_uses_its_segments_and_certifies_a_bound_for_those(built):
    cache, res = built
    sc = load_scenario(SMALL)
    m = load_scenario_machine(sc)
    pair, origin = get_pair(sc, m, cache)
    assert origin == f"machine bank yuan2019_laser run {RUN}"
    assert pair.beam.segments is not None and len(pair.beam.segments) == 2
    # the used segments, not the scenario's own range: whole 70 mm segments of the machine grid
    assert (pair.grid.lo, pair.grid.hi) == pytest.approx((-0.07, 0.07), abs=1e-12)
    assert pair.beam.verification["machine_segments_used"] == [9, 11]
    assert pair.consistency.ok
    # the bound is the used segments' own, not the run's: never looser than the run's
    assert pair.bounds.euclidean <= res["bounds"]["euclidean_m"] + 1e-15
    assert pair.bounds.euclidean <= sc.tolerance.eps_c
    # the same arrays as stored for segments 9 and 10
    stored = _arrays(Path(res["directory"]))
    for k, s in enumerate((9, 10)):
        assert np.array_equal(pair.beam.segments[k][0], stored[s][0])
        assert np.array_equal(pair.beam.segments[k][1], stored[s][1])


def test_a_scenario_inside_the_bank_passes_certification_in_closed_loop_on_the_bank_sets(built):
    cache, _ = built
    c = certify(load_scenario(SMALL), cache_dir=cache, compare=False)
    assert c.verdict == "PASS", c.reasons
    assert c.origin == f"machine bank yuan2019_laser run {RUN}"
    assert c.bound <= c.scenario.tolerance.eps_c
    assert len(c.pair.beam.segments) == 2


def test_the_bank_declared_as_a_real_machine_certifies_a_circle_on_a_delayed_drawn_noisy_plant(
        tmp_path):
    """The shipped circle's declaration (one sample of delay, 0.05 x the goal box, 10 nm noise
    bound) on the machine bank: its run verifies, and a circle on it passes on a plant drawn
    inside the box with the delay and noise at the bound (the bound holds, W is kept)."""
    cache = tmp_path / "cache"
    res = build_machine_bank("yuan2019_laser_declared", -0.02, 0.02, cache_dir=cache)
    assert res["verified"] and res["run"] == [9, 11]
    c = certify(load_scenario(SMALL_DECLARED), cache_dir=cache, compare=False)
    assert c.verdict == "PASS", c.reasons
    assert c.origin == "machine bank yuan2019_laser_declared run (9, 11)"
    assert c.pair.beam.problem.delay == 1 and c.pair.beam.problem.n == 9
    s = c.summary()
    assert s["achieved"]["max_contour_error_m"] <= s["bounds"]["certified_contour_bound_m"]
    assert s["bounds"]["certified_contour_bound_m"] <= 0.5e-3
    assert 0.0 < s["disturbance"]["max_utilisation"] <= 1.0
    assert s["uncertainty"]["delay_samples"] == 1


def test_a_bank_declaring_a_fractional_delay_certifies_a_circle_on_a_plant_with_that_delay(
        tmp_path):
    """The declared bank with the computation ending at 0.3 Ts instead of a whole sample: its
    run is built and verified with the fractional problems (the split sample, the contract at
    four instants), sliced per segment, and a circle on it passes on a plant with that delay."""
    frac = ('delay = { samples = 0, fraction = 0.3, '
            'source = "test: the computation ends at 0.3 Ts" }')
    design = (Path(__file__).parent.parent / "scenarios" / "banks"
              / "yuan2019_laser_declared.toml").read_text("utf-8")
    design = re.sub(r"^delay = .*$", frac, design, flags=re.M).replace(
        'name = "yuan2019_laser_declared"', 'name = "yuan2019_laser_fraction"')
    bank = tmp_path / "yuan2019_laser_fraction.toml"
    bank.write_text(design, "utf-8")
    sc_text = re.sub(r"^delay = .*$", frac, SMALL_DECLARED.read_text("utf-8"), flags=re.M)
    sc_text = sc_text.replace('bank = "yuan2019_laser_declared"', f'bank = "{bank}"').replace(
        "input_delay_steps = 1", "input_delay_steps = 0\ninput_delay_fraction = 0.3").replace(
        'name = "yuan2019_bank_small_declared"', 'name = "yuan2019_bank_small_fraction"')
    scenario = tmp_path / "small_fraction.toml"
    scenario.write_text(sc_text, "utf-8")
    cache = tmp_path / "cache"
    res = build_machine_bank(bank, -0.02, 0.02, cache_dir=cache)
    assert res["verified"] and res["run"] == [9, 11]
    c = certify(load_scenario(scenario), cache_dir=cache, compare=False)
    assert c.verdict == "PASS", c.reasons
    assert c.origin == "machine bank yuan2019_laser_fraction run (9, 11)"
    beam = c.pair.beam.problem
    assert beam.delay_fraction == 0.3 and beam.modelled_delay == 0.3
    assert len(beam.switch_systems) == len(beam.models) == 2  # sliced to the run's segments
    s = c.summary()
    assert s["achieved"]["max_contour_error_m"] <= s["bounds"]["certified_contour_bound_m"]
    assert s["bounds"]["certified_contour_bound_m"] <= c.scenario.tolerance.eps_c
    assert 0.0 < s["disturbance"]["max_utilisation"] <= 1.0


@pytest.mark.parametrize(("change", "field"), [
    (lambda sc: dataclasses.replace(sc, sets=dataclasses.replace(sc.sets, theta_level=4e-5)),
     "sets.theta_level"),
    (lambda sc: dataclasses.replace(sc, feed=dataclasses.replace(sc.feed, v_max=(0.6, 0.5))),
     "feed.v_max[x]"),
    (lambda sc: dataclasses.replace(sc, tolerance=dataclasses.replace(sc.tolerance,
                                                                      eps_y=0.4e-3)),
     "tolerance.eps_y"),
    (lambda sc: dataclasses.replace(sc, Ts=2e-3), "scenario.Ts"),
    (lambda sc: dataclasses.replace(sc, sets=dataclasses.replace(sc.sets, seg_hi=0.75)),
     "sets.segments"),
])
def test_a_scenario_whose_design_differs_from_the_bank_is_refused_naming_the_field(
        built, change, field):
    cache, _ = built
    sc = change(load_scenario(SMALL))
    with pytest.raises(InputError) as exc:
        get_pair(sc, load_scenario_machine(sc), cache)
    assert exc.value.field == field


def test_a_scenario_declaring_another_uncertainty_is_refused_naming_the_entry(built):
    cache, _ = built
    sc = load_scenario(SMALL)
    unc = dict(sc.uncertainty)
    unc["delay"] = {"samples": 1, "source": "test: one sample of delay"}
    sc = dataclasses.replace(sc, uncertainty=unc)
    with pytest.raises(InputError) as exc:
        get_pair(sc, load_scenario_machine(sc), cache)
    assert exc.value.field == "uncertainty.delay_samples"
    # another provenance text alone is no difference
    unc["delay"] = {"samples": 0, "source": "test: measured, none"}
    sc = dataclasses.replace(sc, uncertainty=unc)
    assert get_pair(sc, load_scenario_machine(sc), cache)[0].consistency.ok


def test_a_stale_segment_of_a_machine_bank_is_rebuilt_alone_and_the_others_kept_bit_for_bit(
        built, tmp_path):
    cache, res = built
    design = load_bank_design("yuan2019_laser")
    bm = bank_machine(design)
    src = Path(res["directory"])
    # a copy of the run in a cache of its own, so that the other tests keep the original
    d = run_dir(design, bm, RUN, tmp_path)
    d.parent.mkdir(parents=True)
    shutil.copytree(src, d)
    before = _arrays(d)
    # segment 10's file now carries another key (as after a change of the run's construction),
    # hashed again so that only the key tells it apart
    f = d / "beam_seg010.npz"
    with np.load(f, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    meta = json.loads(str(data["metadata"]))
    meta["caller"]["segment_key"] = "0" * 64
    data["metadata"] = np.array(json.dumps(meta, sort_keys=True))
    with open(f, "wb") as fh:
        np.savez(fh, **data)
    manifest = json.loads((d / "manifest.json").read_text())
    for e in manifest["sets"]:
        if e["file"] == f.name:
            e["sha256"] = hashlib.sha256(f.read_bytes()).hexdigest()
    (d / "manifest.json").write_text(json.dumps(manifest))
    sc = load_scenario(SMALL)
    pair, origin = machine_pair(sc, load_scenario_machine(sc), design, tmp_path)
    assert "segments [10] rebuilt alone" in origin
    # the kept segment the scenario uses is the stored array, bit for bit
    assert pair.beam.verification["rebuilt_segments"] == [2]  # 10, third of the run 8..11
    assert np.array_equal(pair.beam.segments[0][0], before[9][0])
    assert np.array_equal(pair.beam.segments[0][1], before[9][1])
    # the run is written back whole; writing normalises the unit rows again (at most 1 ulp)
    after = _arrays(d)
    for s in (8, 9, 11):
        assert np.allclose(before[s][0], after[s][0], rtol=0.0, atol=1e-15)
        assert np.allclose(before[s][1], after[s][1], rtol=1e-15, atol=0.0)
    # the rebuilt run verifies again from its files
    assert main(["sets", "verify", str(d)]) == 0


def test_a_run_does_not_depend_on_the_number_of_workers():
    design = load_bank_design("yuan2019_laser")
    bm = bank_machine(design)
    one = build_run(design, bm, (9, 11), n_jobs=1)
    two = build_run(design, bm, (9, 11), n_jobs=2)
    assert one.beam.segments is not None and two.beam.segments is not None
    for (A1, b1), (A2, b2) in zip(one.beam.segments, two.beam.segments, strict=True):
        assert np.array_equal(A1, A2) and np.array_equal(b1, b2)
    assert one.bounds == two.bounds


def test_a_bank_design_whose_pitch_does_not_divide_the_travel_is_refused(tmp_path):
    src = Path(load_bank_design("yuan2019_laser").source).read_text("utf-8")
    bad = tmp_path / "bad.toml"
    bad.write_text(src.replace("pitch = 0.07 ", "pitch = 0.3 "), "utf-8")
    with pytest.raises(InputError) as exc:
        load_bank_design(bad)
    assert exc.value.field == "bank.pitch"


def test_sets_build_machine_builds_the_run_of_the_range_and_a_scenario_inside_it_reuses_it(
        tmp_path, capsys):
    assert main(["--quiet", "sets", "build", "--machine", "yuan2019_laser", "--range", "-0.02",
                 "0.02", "--cache", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "segments 9..10 (2 segments, 2 ordered hand-overs), verified=True" in out
    sc = load_scenario(SMALL)
    _, origin = get_pair(sc, load_scenario_machine(sc), tmp_path)
    assert origin == "machine bank yuan2019_laser run (9, 11)"  # reused, not built again


def test_a_campaign_refuses_a_scenario_on_a_machine_bank_rather_than_reading_another_bank(
        tmp_path):
    from mpc_gantry.workflows.campaign import run_campaign

    with pytest.raises(InputError) as exc:
        run_campaign(load_scenario(SMALL), tmp_path / "campaign", cache_dir=tmp_path)
    assert exc.value.field == "sets.bank"
    assert not (tmp_path / "campaign").exists()


def test_a_stored_run_is_refused_for_a_bank_whose_design_changed(built):
    from mpc_gantry.errors import CacheError
    from mpc_gantry.sets.machine_cache import load_run

    _, res = built
    design = dataclasses.replace(load_bank_design("yuan2019_laser"), w_contract=3.5)
    with pytest.raises(CacheError, match="stale machine bank"):
        load_run(design, bank_machine(design), RUN, res["directory"])


def test_a_corrupted_segment_file_of_a_machine_bank_is_refused_and_rebuilt_alone(built, tmp_path):
    cache, res = built
    design = load_bank_design("yuan2019_laser")
    bm = bank_machine(design)
    d = run_dir(design, bm, RUN, tmp_path)
    d.parent.mkdir(parents=True)
    shutil.copytree(Path(res["directory"]), d)
    before = _arrays(d)
    f = d / "beam_seg009.npz"
    raw = bytearray(f.read_bytes())
    raw[len(raw) // 2] ^= 0xFF  # one flipped byte: the file's hash no longer matches
    f.write_bytes(bytes(raw))
    sc = load_scenario(SMALL)
    pair, origin = machine_pair(sc, load_scenario_machine(sc), design, tmp_path)
    assert "segments [9] rebuilt alone" in origin
    assert pair.beam.verification["passed"]
    # segment 10, kept, is the stored array bit for bit; the run verifies again from its files
    assert np.array_equal(pair.beam.segments[1][0], before[10][0])
    assert main(["sets", "verify", str(d)]) == 0
