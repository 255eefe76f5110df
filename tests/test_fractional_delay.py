"""A computation that ends inside the sample (``delay = { samples = 0, fraction = f }``),
modelled end to end: split ZOH matrices, the contract at four instants, the late reference, the
controller's split known effect, and the judge (docs/theory.md §8.6)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mpc_gantry.errors import NotCertifiableError
from mpc_gantry.models.lti import SegmentGrid, SwitchedBank, rediscretised
from mpc_gantry.sets import compute_pair
from mpc_gantry.sets.delayed import fractional_contract_rows
from mpc_gantry.workflows.certification import certify
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import load_scenario

F = 0.3


def _fractional(src: Path, tmp: Path, name: str, declared: str, plant: float) -> Path:
    """The 7-segment declared circle with another declared delay and plant fraction."""
    text = src.read_text()
    text = re.sub(r'name = "[^"]+"', f'name = "{name}"', text, count=1)
    text = re.sub(r"(?m)^input_delay_steps = .*$",
                  f"input_delay_steps = 0\ninput_delay_fraction = {plant}", text)
    text = re.sub(r"(?m)^delay = \{.*\}$", f'delay = {{ {declared}, source = "test" }}', text)
    out = tmp / f"{name}.toml"
    out.write_text(text)
    return out


@pytest.fixture(scope="module")
def beam_model(laser):
    bank = SwitchedBank.build(laser.control_params(), 1e-3, SegmentGrid(-0.055, 0.055, 7))
    return laser.control_params(), bank.beams[2]


def test_the_two_pieces_of_a_split_sample_compose_to_the_whole_sample_exactly(beam_model):
    _, m = beam_model
    early = rediscretised(m, F * m.Ts)
    late = rediscretised(m, (1 - F) * m.Ts)
    same = rediscretised(m, m.Ts)
    for name in ("F", "G", "E_a", "Ad", "Bd", "Bd_known"):
        assert np.allclose(getattr(same, name), getattr(m, name), rtol=1e-12, atol=1e-12), name
    assert np.allclose(late.Ad @ early.Ad, m.Ad, rtol=1e-10, atol=1e-12)
    # the pending input acts for f Ts and then drifts, the new one acts for the rest
    assert np.allclose(late.Ad @ early.Bd + late.Bd, m.Bd, rtol=1e-10, atol=1e-12)
    with pytest.raises(Exception, match="Ts"):
        rediscretised(m, 0.0)


def _theta_ddot(m, xi0, u_old, f_old, u_new, f_new, f):
    """d theta_ddot of the continuous model (SI) at 0, f Ts (both sides) and Ts, integrated."""
    def rhs(u, fx):
        return lambda t, x: m.Ac @ x + m.Bc @ u + m.Bc_known[:, 0] * fx
    Ts = m.Ts
    a = solve_ivp(rhs(u_old, f_old), (0, f * Ts), xi0, rtol=1e-12, atol=1e-15).y[:, -1]
    b = solve_ivp(rhs(u_new, f_new), (f * Ts, Ts), a, rtol=1e-12, atol=1e-15).y[:, -1]

    def acc(x, u, fx):
        return float(rhs(u, fx)(0, x)[3])
    return np.array([acc(xi0, u_old, f_old), acc(a, u_old, f_old), acc(a, u_new, f_new),
                     acc(b, u_new, f_new)])


def test_the_contract_rows_are_d_theta_ddot_at_the_start_both_sides_of_the_switch_and_the_end(
    beam_model
):
    """Hand-checked against the continuous model integrated with the pending input until
    ``f Ts`` and the new one after it: theta_ddot jumps at the switch, so a contract at the
    sample instants alone would miss the two values there."""
    cp, m = beam_model
    rng = np.random.default_rng(7)
    s = m.plant_scale
    for _ in range(3):
        z = rng.normal(size=5) * np.array([10.0, 20.0, 50.0, 5.0, 300.0])
        u_p, u_n = rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2)
        f_p, f_n = rng.uniform(-50, 50, 2)
        # plant (y, ydot, th, thdot) from z (e, th, ydot, thdot, v) in scaled units
        xi = np.array([0.0, z[2], z[1], z[3]]) * s
        want = cp.d * _theta_ddot(m, xi, u_p, f_p, u_n, f_n, F)
        Yz, Yu, Ya = fractional_contract_rows(m, cp.d, F)
        x = np.concatenate([z, u_p, [0.37, f_p]])  # the pending a_y enters no plant row
        got = Yz @ x + Yu @ u_n + Ya @ np.array([-1.2, f_n])
        assert np.allclose(got, want, rtol=1e-7, atol=1e-9 * np.max(np.abs(want))), (got, want)
        assert abs(want[1] - want[2]) > 1e-3 * np.max(np.abs(want))  # it does jump


def test_the_fractional_system_moves_the_state_as_the_split_sample_does(laser, circle_7seg):
    """The z-part of the delayed system's successor is the error of the continuous beam model
    integrated over the split sample against the reference run f Ts late (nominal, no force):
    the pending input and a_(k-1) until the switch, the new input and a_k after it."""
    sc = load_scenario(circle_7seg)
    machine = load_scenario_machine(sc)
    from mpc_gantry.sets.delayed import beam_problem_for, delayed_problem
    from mpc_gantry.sets.envelope import scenario_allocation
    from mpc_gantry.sets.problems import head_problem, scenario_models
    sm = scenario_models(sc, machine)
    e_meas, budget, alloc = scenario_allocation(sc, machine, sm)
    bp = beam_problem_for(sc, sm, alloc, 100.0, budget, e_meas, 0, fraction=F)
    assert bp.delay == 1 and bp.delay_fraction == F and bp.modelled_delay == F and bp.n == 9
    m = bp.models[3]
    sys = bp.systems[3]
    rng = np.random.default_rng(1)
    z = rng.normal(size=5) * np.array([10.0, 20.0, 50.0, 5.0, 300.0])
    u_p, u_n = rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2)
    a_p, a_n = 2.0, -3.0  # reference accelerations a_(k-1), a_k [m/s^2]
    f_p, f_n = 40.0, -25.0
    x = np.concatenate([z, u_p, [a_p, f_p]])
    got = sys.F @ x + sys.G @ u_n + sys.E_a @ np.array([a_n, f_n])
    # by hand: the plant from (y = 0, ydot, th, thdot), the reference from (p = e + y, v)
    s = m.plant_scale
    Ts = m.Ts
    xi0 = np.array([0.0, z[2], z[1], z[3]]) * s
    early, late = rediscretised(m, F * Ts), rediscretised(m, (1 - F) * Ts)

    def plant_step(md, xi, u, fx):
        return md.Ad @ (xi / s) * s + (md.Bd @ u + md.Bd_known[:, 0] * fx) * s
    xi1 = plant_step(late, plant_step(early, xi0, u_p, f_p), u_n, f_n)
    v0 = z[4] * 1e-3
    p1 = z[0] * 1e-6 + Ts * v0  # Euler reference: the position moves with the speed at k
    v1 = v0 + Ts * (F * a_p + (1 - F) * a_n)
    want = np.array([(p1 - xi1[0]) / 1e-6, xi1[2] / 1e-6, xi1[1] / 1e-3, xi1[3] / 1e-3,
                     v1 / 1e-3])
    assert np.allclose(got[:5], want, rtol=1e-9, atol=1e-9)
    assert np.allclose(got[5:], [*u_n, a_n, f_n])
    # a whole sample is not this: the same state moves elsewhere
    whole = delayed_problem(head_problem(sm.cp, sm.bank.head, alloc, 0.5, 5.0, 1.0, e_meas))
    assert whole.delay_fraction == 0.0 and whole.modelled_delay == 1.0


@pytest.mark.slow
def test_a_fractional_delay_certifies_on_the_plant_with_that_delay(data_dir, tmp_path):
    """The declared circle with its computation ending at 0.3 Ts: the sets model it, the
    plant has it, and the bound, W and the sets hold on the drawn, noisy plant."""
    path = _fractional(data_dir / "yuan2019_circle_7seg_declared.toml", tmp_path, "frac",
                       f"samples = 0, fraction = {F}", F)
    cert = certify(str(path), cache_dir=tmp_path / "sets", compare=False)
    assert cert.verdict == "PASS", cert.reasons
    assert cert.pair.head.problem.modelled_delay == F
    assert cert.pair.beam.problem.modelled_delay == F and cert.pair.beam.problem.n == 9
    assert any("model the declared computation delay of 0.3" in r for r in cert.reasons)
    s = cert.summary()
    assert s["achieved"]["max_contour_error_m"] <= s["bounds"]["certified_contour_bound_m"]
    assert s["disturbance"]["max_utilisation"] <= 1.0
    # the residual the controller measures with the split known effect uses a fair part of W
    assert s["disturbance"]["max_utilisation"] > 0.05
    # nothing is predicted with a fraction: the head force is held from the speed measured now
    terms = {t["term"]: t for t in s["w_budget"] if t["axis"] == "y.F_d2"}
    assert terms["head force predicted one sample ahead (delay) d bx |r_v|"]["value"] == 0.0
    assert "(1 + f) Ts" in terms["held head force over the sample d bx x_ddot Ts"]["source"]
    # the chord term is in the bounds: at least a_max Ts^2 / 8 per axis
    assert cert.pair.bounds.intra_y >= 5.0 * 1e-6 / 8


@pytest.mark.slow
def test_a_plant_whose_computation_ends_later_than_declared_fails_with_the_reason(
    data_dir, tmp_path
):
    path = _fractional(data_dir / "yuan2019_circle_7seg_declared.toml", tmp_path, "late",
                       f"samples = 0, fraction = {F}", 0.6)
    cert = certify(str(path), cache_dir=tmp_path / "sets", compare=False)
    assert cert.verdict == "FAIL"
    assert any("(0.6 samples) is not the declared delay (0.3 samples)" in r
               for r in cert.reasons), cert.reasons


def test_two_samples_plus_a_fraction_are_refused_naming_the_field(data_dir, tmp_path):
    path = _fractional(data_dir / "yuan2019_circle_7seg_declared.toml", tmp_path, "long",
                       "samples = 2, fraction = 0.5", 0.5)
    sc = load_scenario(path)
    with pytest.raises(NotCertifiableError, match=r"uncertainty.delay.samples = 2"):
        compute_pair(sc, load_scenario_machine(sc))


def test_a_whole_sample_plus_a_fraction_queues_the_last_input_as_a_second_layer(laser,
                                                                                circle_7seg):
    """1 + f samples: the input chosen at k is the fractional system's input at k + 1. The
    successor moves z as the split sample does with the oldest input until the switch and the
    queued one after it, and the layers shift by one (the new input joins the queue)."""
    from mpc_gantry.sets.delayed import beam_problem_for, one_sample_more
    from mpc_gantry.sets.envelope import scenario_allocation
    from mpc_gantry.sets.problems import scenario_models
    sc = load_scenario(circle_7seg)
    machine = load_scenario_machine(sc)
    sm = scenario_models(sc, machine)
    e_meas, budget, alloc = scenario_allocation(sc, machine, sm)
    pf = beam_problem_for(sc, sm, alloc, 100.0, budget, e_meas, 0, fraction=F)
    p2 = beam_problem_for(sc, sm, alloc, 100.0, budget, e_meas, 1, fraction=F)
    assert p2.delay == 2 and p2.inner is not None and p2.modelled_delay == pytest.approx(1 + F)
    assert p2.n == 13 and p2.state_names[9:] == ("i_1 queued", "i_2 queued", "a_y queued",
                                                 "f_x queued")
    with pytest.raises(ValueError, match="allowed: one"):
        one_sample_more(p2)
    rng = np.random.default_rng(4)
    x_f = rng.normal(size=9) * np.array([10, 20, 50, 5, 300, 3, 3, 2, 40])
    q = np.concatenate([rng.uniform(-5, 5, 2), [-1.0, 30.0]])  # queued input, a, f_x
    u_new, a_new = rng.uniform(-5, 5, 2), np.array([2.5, -10.0])
    for i in (0, 3, 6):
        s1, s2 = pf.systems[i], p2.systems[i]
        got = s2.F @ np.concatenate([x_f, q]) + s2.G @ u_new + s2.E_a @ a_new
        want = s1.F @ x_f + s1.G @ q[:2] + s1.E_a @ q[2:]
        assert np.allclose(got[:9], want, rtol=1e-12, atol=1e-9)
        assert np.allclose(got[9:], [*u_new, *a_new])
        # the contract rows moved onto the state: the queued input is the one after the switch
        Y1 = s1.Y_z @ x_f + s1.Y_u @ q[:2] + s1.Y_a @ q[2:]
        Y2 = s2.Y_z @ np.concatenate([x_f, q]) + s2.Y_u @ u_new + s2.Y_a @ a_new
        assert np.allclose(Y1, Y2, rtol=1e-12, atol=1e-12)


@pytest.mark.slow
def test_a_whole_sample_plus_a_fraction_certifies_on_the_plant_with_that_delay(data_dir,
                                                                               tmp_path):
    path = _fractional(data_dir / "yuan2019_circle_7seg_declared.toml", tmp_path, "late13",
                       f"samples = 1, fraction = {F}", F)
    text = path.read_text().replace("input_delay_steps = 0", "input_delay_steps = 1")
    path.write_text(text)
    cert = certify(str(path), cache_dir=tmp_path / "sets", compare=False)
    assert cert.verdict == "PASS", cert.reasons
    assert cert.pair.head.problem.n == 7 and cert.pair.beam.problem.n == 13
    assert any("model the declared computation delay of 1.3" in r for r in cert.reasons)
    s = cert.summary()
    assert s["achieved"]["max_contour_error_m"] <= s["bounds"]["certified_contour_bound_m"]
    assert 0.05 < s["disturbance"]["max_utilisation"] <= 1.0
    # a whole sample more: the head force is predicted one sample ahead again
    terms = {t["term"]: t for t in s["w_budget"] if t["axis"] == "y.F_d2"}
    assert terms["head force predicted one sample ahead (delay) d bx |r_v|"]["value"] > 0.0


@pytest.mark.slow
def test_a_declared_campaign_gives_its_runs_the_declared_fraction_and_they_certify(data_dir,
                                                                                   tmp_path):
    from mpc_gantry.workflows.campaign import CampaignSettings, run_campaign
    path = _fractional(data_dir / "yuan2019_circle_7seg_declared.toml", tmp_path, "fcamp",
                       f"samples = 0, fraction = {F}", F)
    res = run_campaign(str(path), tmp_path / "camp", CampaignSettings(runs=2, seed=3),
                       cache_dir=tmp_path / "sets")
    assert len(res.records) == 2
    for r in res.records:
        assert r["status"] == "ok", r.get("error")
        assert (r["spec"]["input_delay_steps"], r["spec"]["input_delay_fraction"]) == (0, F)
        assert r["outcome"] == "certified", (r["index"], r["causes"], r["reasons"])
        assert r["max_utilisation"] <= 1.0 and r["max_contour_error_m"] <= r["bound_m"]


def test_a_sliced_bank_problem_of_one_sample_plus_a_fraction_keeps_each_models_witness(
    laser, circle_7seg
):
    """A machine bank computes a run of segments from the machine-wide problem sliced to it:
    model i of the slice must get the witness of model i0 + i of the whole, through both
    layers (the second layer's witness is its inner problem's)."""
    from mpc_gantry.sets.delayed import beam_problem_for
    from mpc_gantry.sets.envelope import scenario_allocation
    from mpc_gantry.sets.machine_cache import _slice_problem
    from mpc_gantry.sets.problems import scenario_models
    sc = load_scenario(circle_7seg)
    machine = load_scenario_machine(sc)
    sm = scenario_models(sc, machine)
    e_meas, budget, alloc = scenario_allocation(sc, machine, sm)
    whole = beam_problem_for(sc, sm, alloc, 100.0, budget, e_meas, 1, fraction=F)
    part = _slice_problem(whole, (2, 5))
    rng = np.random.default_rng(9)
    K, K_a = rng.normal(size=(2, 5)), rng.normal(size=(2, 2))
    for i in range(3):
        got = part.witness_of(i, K, K_a)
        want = whole.witness_of(2 + i, K, K_a)
        assert all(np.allclose(g, w, rtol=1e-12, atol=1e-12) for g, w in zip(got, want,
                                                                            strict=True))
    assert not np.allclose(whole.witness_of(0, K, K_a)[0], whole.witness_of(2, K, K_a)[0])
