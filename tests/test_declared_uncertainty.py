"""W derived from the declared uncertainty: no hand-set margin, measurement error propagated
exactly, runs judged against the declared noise bound, the robustness margin lambda*."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from mpc_gantry import cli
from mpc_gantry.errors import NotCertifiableError
from mpc_gantry.machine.plant import GantryPlant, PlantOptions
from mpc_gantry.models.disturbance import measurement_extra
from mpc_gantry.models.lti import UM, SegmentGrid, SwitchedBank
from mpc_gantry.sets import compute_pair
from mpc_gantry.workflows.certification import certify
from mpc_gantry.workflows.margin import contract_search, robustness_margin
from mpc_gantry.workflows.runs import (
    build_plant,
    build_trajectory,
    load_scenario_machine,
    make_controller,
)
from mpc_gantry.workflows.scenario import load_scenario
from mpc_gantry.workflows.simulation import simulate


def _variant(src: Path, tmp: Path, name: str, *, plant: dict | None = None,
             extra: str = "", sets: dict | None = None) -> Path:
    """A copy of a scenario file with other plant/sets values and extra tables."""
    text = src.read_text()
    text = re.sub(r'name = "[^"]+"', f'name = "{name}"', text, count=1)
    for table, values in (("plant", plant or {}), ("sets", sets or {})):
        for key, val in values.items():
            pat = rf"(?m)^{key} = .*$"
            line = f"{key} = {val}"
            if re.search(pat, text):
                text = re.sub(pat, line, text)
            else:
                text = text.replace(f"[{table}]\n", f"[{table}]\n{line}\n", 1)
    out = tmp / f"{name}.toml"
    out.write_text(text + extra)
    return out


@pytest.fixture(scope="module")
def nominal_pair(circle_7seg):
    sc = load_scenario(circle_7seg)
    return sc, compute_pair(sc, load_scenario_machine(sc))


def test_a_hand_set_margin_is_refused_with_one_line_naming_the_field(circle_7seg, tmp_path,
                                                                      capsys):
    bad = _variant(circle_7seg, tmp_path, "margins", sets={"head_margin": "0.3"})
    assert cli.main(["--quiet", "certify", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sets.head_margin" in err[0] and "force budget" in err[0]


def test_w_is_the_force_budget_of_the_declared_machine_and_checks_its_own_fixed_point(
        nominal_pair, laser):
    sc, pair = nominal_pair
    b = pair.budget
    assert b is not None and b.safety_factor == 1.0
    # the head set's W is the head channel's total, the beam's the beam channels' totals
    assert pair.head.problem.info["w_head_m_s2"] == pytest.approx(b.head_box)
    assert pair.beam.problem.info["w_box_N_Nm"] == pytest.approx(list(b.beam_box))
    # the exact laser cutter: the contract and the nonlinear couplings, no uncertainty terms
    assert b.head_box >= sc.sets.w_contract
    assert all(t.value == 0.0 for t in b.terms if t.term.startswith("force constant"))
    checks = pair.consistency.checks
    # three channels and the error of the rebuilt head speed (it enters the head-force term)
    assert len(checks) == 4 and all(c["ok"] and c["implied"] <= c["assumed"]
                                    for c in checks.values())
    assert b.envelope.x_dot_error > 0
    # the sets' own extents imply less than the a-priori envelope the budget used
    assert any(c["implied"] < c["assumed"] for c in checks.values())


def test_a_declared_box_adds_its_terms_to_w(circle_7seg, tmp_path, nominal_pair):
    _, nominal = nominal_pair
    small = _variant(circle_7seg, tmp_path, "small_box",
                     extra='\n[uncertainty]\nky = { rel = 0.01, source = "test" }\n')
    sc = load_scenario(small)
    pair = compute_pair(sc, load_scenario_machine(sc))
    def ky_term(budget):
        return next(t.value for t in budget.terms if t.term == "force constant ky (both drives)")

    assert ky_term(pair.budget) == pytest.approx(2 * 0.01 * 100.0 * 10.0)  # 1 % of 100 N/A, 10 A
    assert ky_term(nominal.budget) == 0.0
    # the total grows by the term and a little more: a larger W makes the rebuilt speeds less
    # exact, which the speed-dependent terms pay (the fixed point of sets.envelope.scenario_budget)
    f1_added = pair.budget.beam_box[0] - nominal.budget.beam_box[0]
    assert 20.0 <= f1_added <= 20.0 * 1.01


def test_measurement_error_reaches_the_angular_rate_through_the_stiffness(laser):
    cp = laser.control_params()
    bank = SwitchedBank.build(cp, 1e-3, SegmentGrid(-0.055, 0.055, 3))
    e = 0.5 * cp.encoder_m
    beam = bank.beams[1]
    e_plant = np.array([e / UM, 0.0, e / cp.L / UM, 0.0])
    extra = measurement_extra(beam, e_plant)
    Ad = beam.Ad
    # theta_dot row: no own error, but |Ad[3, 0]| e_y + |Ad[3, 2]| e_theta through the spring
    assert extra[3] == pytest.approx(abs(Ad[3, 0]) * e_plant[0] + abs(Ad[3, 2]) * e_plant[2])
    assert extra[3] > 0
    # positions: own error at k+1 plus the propagated one (Ad[0, 0] = 1)
    assert extra[0] >= 2 * e_plant[0]
    head = bank.head
    hx = measurement_extra(head, np.array([e / UM, 0.0]))
    assert hx[1] == pytest.approx(abs(head.Ad[1, 0]) * e / UM)  # 0: no spring on the head


@pytest.mark.slow
def test_noise_beyond_the_declared_bound_fails_with_the_reason(circle_7seg, tmp_path):
    noisy = _variant(circle_7seg, tmp_path, "noisy", plant={"noise_std_m": "1e-8", "seed": "3"})
    cert = certify(str(noisy), cache_dir=tmp_path / "sets", compare=False)
    assert cert.verdict == "FAIL"
    assert any("outside the declared bound" in r for r in cert.reasons)


@pytest.mark.slow
def test_noise_inside_its_declared_bound_certifies_and_enters_the_budget(circle_7seg, tmp_path,
                                                                          nominal_pair):
    noisy = _variant(
        circle_7seg, tmp_path, "noisy_declared", plant={"noise_std_m": "1e-8", "seed": "3"},
        extra='\n[uncertainty]\nnoise_bound = { value = 1e-7, unit = "m", source = "test" }\n')
    cert = certify(str(noisy), cache_dir=tmp_path / "sets", compare=False)
    assert cert.verdict == "PASS", cert.reasons
    assert any("within the declared bound" in r for r in cert.reasons)
    s = cert.summary()
    assert s["uncertainty"]["noise_bound_m"] == pytest.approx(1e-7)
    # the declared bound enters the error budget (q/2 + n_bar per reading) and W's per-sample
    # terms; the certified bound need not grow (a larger W can shrink an RPI set's extents)
    nominal = nominal_pair[1]
    q = 1e-7
    assert cert.pair.allocation.terms["x"]["encoder x_m (q/2)"] == pytest.approx(q / 2 + 1e-7)
    assert nominal.allocation.terms["x"]["encoder x_m (q/2)"] == pytest.approx(q / 2)
    extra = cert.pair.head.problem.residuals[0].extra
    extra0 = nominal.head.problem.residuals[0].extra
    assert extra[0] == pytest.approx(extra0[0] * (q / 2 + 1e-7) / (q / 2))


@pytest.mark.slow
def test_one_sample_of_delay_is_modelled_and_the_delayed_plant_certifies(circle_7seg, tmp_path):
    """The pending inputs (and the head force the beam sees next) are states of the sets and
    the MPCs: on the plant with one sample of input delay the bound holds and W is kept (the
    undelayed design diverged to a 152 mm contour error there)."""
    delayed = _variant(circle_7seg, tmp_path, "delayed", plant={"input_delay_steps": "1"},
                       extra='\n[uncertainty]\ndelay = { samples = 1, source = "test" }\n')
    cert = certify(str(delayed), cache_dir=tmp_path / "sets", compare=False)
    assert cert.verdict == "PASS", cert.reasons
    # beam: 5 model states, 2 pending currents, the reference acceleration acting now (the
    # known input is the next one, previewed) and the head force acting now
    assert cert.pair.head.problem.delay == 1 and cert.pair.beam.problem.n == 9
    assert {"i_x pending", "a_x pending"} <= set(cert.pair.head.extents)
    assert {"a_y pending", "f_x pending"} <= set(cert.pair.beam.extents)
    s = cert.summary()
    bound = s["bounds"]["certified_contour_bound_m"]
    assert bound <= 0.5e-3
    assert s["achieved"]["max_contour_error_m"] <= bound
    assert s["disturbance"]["max_utilisation"] <= 1.0
    assert any("model the declared computation delay of 1" in r for r in cert.reasons)
    # the delay term of the beam budget (the head force predicted one sample ahead) is there
    assert any(t["term"].startswith("head force predicted") and t["value"] > 0
               for t in s["w_budget"])


def test_the_etel_point_to_point_with_a_sample_of_delay_certifies_with_a_held_heads_feed(
    data_dir, tmp_path
):
    """With the head axis' feed limits those of the held head (the path never moves it), the
    ETEL's delayed sets exist and fill the tolerance rows; the bound summed back from them is
    within eps_x and eps_y (it exceeded eps_y by one rounding before the allocation kept
    ROUNDING_ROOM), and the delayed plant keeps it."""
    cert = certify(str(data_dir / "garcia_point_to_point_delayed.toml"),
                   cache_dir=tmp_path / "sets", compare=False)
    assert cert.verdict == "PASS", cert.reasons
    assert cert.pair.head.problem.delay == 1 and cert.pair.beam.problem.n == 9
    b = cert.pair.bounds
    tol = cert.scenario.tolerance
    assert b.ex <= tol.eps_x and b.ey <= tol.eps_y
    assert b.ey > 0.999 * tol.eps_y  # the sets do fill the rows: the case the rounding hit
    s = cert.summary()
    assert s["achieved"]["max_contour_error_m"] <= s["bounds"]["certified_contour_bound_m"]
    assert s["disturbance"]["max_utilisation"] <= 1.0


@pytest.mark.slow
def test_a_plant_delay_the_sets_do_not_model_fails_with_the_reason(circle_7seg, tmp_path):
    lagging = _variant(circle_7seg, tmp_path, "lagging", plant={"input_delay_steps": "1"})
    cert = certify(str(lagging), cache_dir=tmp_path / "sets", compare=False)
    assert cert.verdict == "FAIL"
    assert any("is not the declared delay" in r for r in cert.reasons)


def test_a_delay_of_two_samples_is_refused_naming_the_field(circle_7seg, tmp_path):
    long = _variant(circle_7seg, tmp_path, "long",
                    extra='\n[uncertainty]\ndelay = { samples = 2, source = "test" }\n')
    sc = load_scenario(long)
    with pytest.raises(NotCertifiableError, match="uncertainty.delay.samples = 2"):
        compute_pair(sc, load_scenario_machine(sc))


@pytest.mark.parametrize(
    ("table", "field"),
    [
        ('Me = { rel = -0.05, source = "t" }', "uncertainty.Me.rel"),
        ('kr = { rel = [0.1, -0.1], source = "t" }', "uncertainty.kr.rel[0]"),
        ('Mt = { abs = 500.0, source = "t" }', "uncertainty.Mt"),
        ('delay = { samples = -1, source = "t" }', "uncertainty.delay.samples"),
        ('delay = { samples = 0, fraction = nan, source = "t" }', "uncertainty.delay.fraction"),
    ],
)
def test_bad_declared_uncertainty_is_exit_2_with_one_line_naming_the_field(
        circle_7seg, tmp_path, capsys, table, field):
    bad = _variant(circle_7seg, tmp_path, "bad_unc", extra=f"\n[uncertainty]\n{table}\n")
    assert cli.main(["--quiet", "certify", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0], err


@pytest.mark.slow
def test_the_margin_search_returns_a_verified_scale_and_what_dominates(circle_7seg, tmp_path):
    # A box the head set limits: every trial decides on the head set or the common beam set,
    # which keeps the search at seconds per trial (the goal box's trials end in the per-segment
    # construction, 70-90 s each; its lambda* is measured in docs/design-decisions.md §10).
    head_box = ('\n[uncertainty]\nkx = { rel = 0.3, source = "test" }\n'
                'Me = { rel = 0.3, source = "test" }\n')
    boxed = _variant(circle_7seg, tmp_path, "head_box", extra=head_box)
    res = robustness_margin(str(boxed), rel_tol=0.3, lambda_max=4.0)
    lam = res["lambda_star"]
    assert 0.0 < lam < 1.0  # 30 % on the head's acceleration per ampere is not certifiable
    assert res["certified"] is not None and res["certified"]["euclidean_m"] <= 1.5e-3
    lo, hi = res["bracket"]
    assert lo == lam and hi > lam and (hi - lam) / hi <= 0.3 + 1e-9
    # the bracket is honest: the scaled box at hi has no pair, at lam it has a verified one
    sc = load_scenario(boxed)
    m = load_scenario_machine(sc)
    from dataclasses import replace

    from mpc_gantry.errors import NotCertifiableError

    with pytest.raises(NotCertifiableError):
        compute_pair(sc, replace(m, uncertainty=m.uncertainty.scaled(hi)), verify_sets=False)
    dom = res["dominant_terms_at_declared_box"]
    assert set(dom) == {"x", "y.F_d1", "y.F_d2"}
    assert all(d["value"] > 0 for d in dom.values())
    # by hand: the largest |kx'/Me' - kx/Me| over the box is at kx +30 %, Me -30 %:
    # (1.3/0.7 - 1) kx/Me = 0.857 * 60/35 m/s^2 per A, times i_x_max = 10 A
    assert dom["x"]["term"] == "acceleration per ampere kx/Me"
    assert dom["x"]["value"] == pytest.approx((1.3 / 0.7 - 1.0) * 60.0 / 35.0 * 10.0, rel=1e-12)
    # the ceiling lies above the certified scale, and its proof is about a named axis
    ceil = res["ceiling"]
    if ceil["lambda"] is not None:
        c_lo, c_hi = ceil["bracket"]
        assert lam <= c_lo < c_hi == ceil["lambda"] and (c_hi - c_lo) / c_hi <= 0.3 + 1e-9
        assert ceil["proof"]["proven"] and ceil["proof"]["axis"] in ("x", "y")
    else:
        assert ceil["bracket"][0] == 4.0  # nothing proven up to lambda_max


def test_the_contract_search_finds_a_head_limited_box_best_at_the_smallest_contract(
        circle_7seg, tmp_path):
    """On the box the head set limits (30 % on kx and Me), the head's W carries the contract
    between the axes, so a larger contract lowers lambda*: the search ranks the contracts and
    each entry is that contract's own verified margin search."""
    head_box = ('\n[uncertainty]\nkx = { rel = 0.3, source = "test" }\n'
                'Me = { rel = 0.3, source = "test" }\n')
    boxed = _variant(circle_7seg, tmp_path, "head_box_contracts", extra=head_box)
    res = contract_search(str(boxed), [4.0, 2.0, 6.0], rel_tol=0.3, lambda_max=4.0)
    assert [r["w_contract"] for r in res["contracts"]] == [4.0, 2.0, 6.0]
    lam = {r["w_contract"]: r["lambda_star"] for r in res["contracts"]}
    assert lam[2.0] >= lam[4.0] >= lam[6.0] and lam[2.0] > lam[6.0] > 0.0
    assert res["best"] == {"w_contract": 2.0, "lambda_star": lam[2.0]}
    assert all(r["certified"] is not None and r["certified"]["euclidean_m"] <= 1.5e-3
               for r in res["contracts"])
    own = robustness_margin(str(boxed), rel_tol=0.3, lambda_max=4.0, ceiling=False)
    assert lam[4.0] == own["lambda_star"]


def test_a_contract_outside_the_allowed_range_is_refused_before_any_search(circle_7seg, capsys):
    assert cli.main(["--quiet", "margin", str(circle_7seg), "--contracts", "2", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "contracts[1]" in err[0] and "allowed" in err[0]


def test_the_margin_of_an_exact_machine_is_refused_as_unbounded(circle_7seg, capsys):
    assert cli.main(["--quiet", "margin", str(circle_7seg)]) == 2
    assert "declares none" in capsys.readouterr().err


def _rehash(bank: Path, fname: str, edit) -> None:
    """Edit one certificate's arrays and re-hash it in the file and in the manifest: what a
    careless (or dishonest) edit looks like to every hash check."""
    import hashlib
    import json

    from invariant_sets.certificate import arrays_hash

    path = bank / fname
    with np.load(path) as z:
        contents = {k: z[k] for k in z.files}
    meta = json.loads(str(contents.pop("metadata")))
    edit(contents)
    meta["arrays_sha256"] = arrays_hash({k: v for k, v in contents.items()})
    contents["metadata"] = np.array(json.dumps(meta, sort_keys=True))
    with open(path, "wb") as fh:
        np.savez(fh, **contents)
    manifest = json.loads((bank / "manifest.json").read_text())
    for s in manifest["sets"]:
        if s["file"] == fname:
            s["sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
            s["arrays_sha256"] = meta["arrays_sha256"]
    (bank / "manifest.json").write_text(json.dumps(manifest))


def test_a_re_hashed_bank_with_edited_facets_is_refused_on_load(circle_7seg, tmp_path):
    from mpc_gantry.errors import CacheError
    from mpc_gantry.sets import load_pair, save_pair

    sc = load_scenario(circle_7seg)
    m = load_scenario_machine(sc)
    pair = compute_pair(sc, m)
    bank = tmp_path / "bank"
    save_pair(pair, bank, sc, m)
    assert load_pair(bank, sc, m).head.verification["recomputed_on_load"] is True
    head_file = "head.npz"
    assert (bank / head_file).is_file()

    def widen(arrays):  # a set three times as large: no input keeps it invariant
        arrays["b"] = arrays["b"] * 3.0

    _rehash(bank, head_file, widen)
    with pytest.raises(CacheError, match="re-checked from its arrays"):
        load_pair(bank, sc, m)


def _fine_tool_accelerations(machine, Ts, q0, qd0, inputs, fine=10):
    """Replay ``inputs`` (one row per sample, held) on the plant at ``Ts / fine`` and return the
    tool point's largest |x_e''| and |y_e''| [m/s^2] by second differences, and the states."""
    plant = GantryPlant(machine, Ts / fine, PlantOptions(quantise=False))
    plant.reset(q0, qd0)
    pts, qs = [plant.end_effector()], [plant.q.copy()]
    for u in inputs:
        for _ in range(fine):
            plant.step(u)
            pts.append(plant.end_effector())
        qs.append(plant.q.copy())
    p = np.asarray(pts)
    acc = np.abs(p[2:] - 2 * p[1:-1] + p[:-2]) / (Ts / fine) ** 2
    return acc.max(axis=0), np.asarray(qs)


def test_the_bounds_hold_between_samples_with_the_intra_sample_term(circle_7seg, nominal_pair):
    """The certified bounds include Ts^2/8 times a bound A on the error's acceleration (theory
    §4.4). That A must bound the tool point's acceleration on the plant, between samples: on the
    certified closed loop replayed at ten sub-samples, and at full drive current from rest,
    where the drive's authority reaches more than 40 % of the bound (not vacuous)."""
    sc, pair = nominal_pair
    machine = load_scenario_machine(sc)
    b = pair.bounds
    Ts = sc.Ts
    a_ref = sc.feed.a_max
    acc_bound = np.array([8 * b.intra_x / Ts**2 - a_ref[0], 8 * b.intra_y / Ts**2 - a_ref[1]])
    assert np.all(acc_bound > 0)
    # the closed loop, replayed with the inputs that acted
    traj = build_trajectory(sc)
    res = simulate(build_plant(sc, machine), make_controller("mpc", sc, machine, pair), traj,
                   machine)
    acc, qs = _fine_tool_accelerations(machine, Ts, res.q[0], res.qd[0], res.u_applied)
    np.testing.assert_allclose(qs[:, :2], res.q[: qs.shape[0], :2], atol=1e-9)  # same run
    assert np.all(acc <= acc_bound), (acc, acc_bound)
    # full current on every drive for 30 ms from rest: the drives' authority, near the bound
    lim = machine.control_params()
    u_full = np.tile([lim.ix_max, lim.iy_max, lim.iy_max], (30, 1))
    acc_full, _ = _fine_tool_accelerations(machine, Ts, (0.0, 0.0, 0.0), None, u_full)
    assert np.all(acc_full <= acc_bound), (acc_full, acc_bound)
    assert acc_full[0] >= 0.4 * acc_bound[0] and acc_full[1] >= 0.4 * acc_bound[1]
