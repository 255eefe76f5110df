"""The default campaign draws its plants inside the declared uncertainty and is judged against it:
a plant outside the box is never a PASS, bounded noise stays within its bound, and a campaign
at a larger scale of the box is flagged."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mpc_gantry.machine.plant import DriveForce, GantryPlant, PlantOptions
from mpc_gantry.machine.uncertainty import UNCERTAIN_PARAMETERS
from mpc_gantry.workflows.campaign import (
    DEFAULT_VARIATION,
    CampaignSettings,
    Variation,
    run_campaign,
)
from mpc_gantry.workflows.campaign_run import perturbed_machine
from mpc_gantry.workflows.certification import certify, judge
from mpc_gantry.workflows.declared_draws import declared_factors, declared_forces
from mpc_gantry.workflows.runs import (
    build_plant,
    build_trajectory,
    make_controller,
)
from mpc_gantry.workflows.simulation import simulate

SCEN = str(Path(__file__).parent / "data" / "yuan2019_circle_7seg_declared.toml")


@pytest.fixture(scope="module")
def declared(tmp_path_factory):
    """The 7-segment circle with a declared box, one sample of delay, bounded noise and a plant
    drawn inside the box, certified once (with the controller comparison) for the module."""
    cache = tmp_path_factory.mktemp("sets")
    cert = certify(SCEN, cache_dir=cache, compare=True)
    return {"cache": cache, "sc": cert.scenario, "machine": cert.machine, "pair": cert.pair,
            "cert": cert}


def test_the_declared_circle_certifies_on_a_drawn_delayed_noisy_plant_and_beats_decoupling(
    declared,
):
    cert = declared["cert"]
    sc = cert.scenario
    assert sc.plant.mismatch == "drawn" and sc.plant.input_delay_steps == 1
    assert cert.pair.head.problem.delay == 1
    assert cert.verdict == "PASS", cert.reasons
    assert any("the plant's parameters lie in the declared box" in r for r in cert.reasons)
    assert any("drive forces are covered" in r for r in cert.reasons)
    assert cert.bound <= 0.5e-3
    # the plant really is off nominal (drawn), and every controller ran on that same plant
    plant = build_plant(sc, cert.machine)
    assert plant.machine.params != cert.machine.params and plant.options.drive_forces
    mpc = cert.comparison["mpc"]["max_contour_error_m"]
    assert mpc <= cert.comparison["decoupling"]["max_contour_error_m"]
    assert mpc <= cert.bound


def _lumped(machine):
    return dataclasses.asdict(machine.control_params())


def test_drawn_plants_lie_in_the_declared_box_and_reach_its_edges(declared):
    m = declared["machine"]
    unc = m.uncertainty
    nominal = _lumped(m)
    box = unc.box(nominal)
    rng = np.random.default_rng(4)
    reach = dict.fromkeys(box, 0.0)
    for _ in range(60):
        plant = _lumped(perturbed_machine(m, declared_factors(m, unc, rng)))
        for k, v in plant.items():
            if k in box:
                lo, hi = box[k]
                assert lo - 1e-9 * abs(lo) <= v <= hi + 1e-9 * abs(hi), (k, v, box[k])
                reach[k] = max(reach[k], abs(v - nominal[k]) / (0.5 * (hi - lo)))
            elif k in UNCERTAIN_PARAMETERS:
                assert v == pytest.approx(nominal[k], rel=1e-12), k  # undeclared: exact
    # not vacuous: every declared parameter the natives can move gets near its range's edge
    assert all(r >= 0.5 for r in reach.values()), reach
    for f in declared_forces(unc, rng):
        assert not unc.force_violations([f])


def test_a_plant_outside_the_box_or_forces_above_the_declared_fail_with_the_reason(declared):
    sc, m, pair = declared["sc"], declared["machine"], declared["pair"]
    traj = build_trajectory(sc)
    outside = perturbed_machine(m, {"k_y": 1.02})  # ky +2 % against a declared +-0.25 %
    opts = sc.plant.to_options(drive_forces=(DriveForce("y1", 3.0, 0.024),))
    plant = GantryPlant(outside, sc.Ts, opts)
    res = simulate(plant, make_controller("mpc", sc, m, pair), traj, m)
    verdict, reasons = judge(pair, res, sc, pair.bounds.euclidean, m, plant_machine=outside,
                             plant_options=opts)
    assert verdict == "FAIL"
    assert any("outside the declared box" in r and "ky" in r for r in reasons), reasons
    assert any("detent of pitch 0.024 m of 3 N on drive y1 above the declared 0.5 N" in r
               for r in reasons), reasons


def test_bounded_noise_stays_within_its_bound_and_uses_it(laser):
    b = 2e-7
    plant = GantryPlant(laser, 1e-3, PlantOptions(quantise=False, noise_bound_m=b, seed=3))
    plant.reset((0.01, 0.02, 0.0))
    err = []
    for _ in range(300):
        r = plant.measure()
        err += [r.x_m - r.x_m_true, r.y_1 - r.y_1_true, r.y_2 - r.y_2_true]
    err = np.abs(err)
    assert err.max() <= b and err.max() >= 0.95 * b


def test_the_default_campaign_inside_the_declared_box_keeps_w_and_the_bound(declared, tmp_path):
    assert DEFAULT_VARIATION.mode == "declared"
    st = CampaignSettings(runs=3, seed=2, variation=dataclasses.replace(
        DEFAULT_VARIATION, paths=("scenario", "circle", "rounded_rect")))
    res = run_campaign(SCEN, tmp_path, st, cache_dir=declared["cache"])
    for r in res.records:
        assert r["status"] == "ok", r.get("error")
        spec = r["spec"]
        assert spec["noise_bound_m"] == pytest.approx(1e-8) and len(spec["drive_forces"]) == 3
        assert spec["input_delay_steps"] == 1
        assert r["outcome"] == "certified", (r["index"], r["causes"], r["reasons"])
        assert r["max_utilisation"] <= 1.0 and r["max_contour_error_m"] <= r["bound_m"]


def test_a_campaign_at_three_times_the_box_is_flagged(declared, tmp_path):
    var = Variation(mode="declared", scale=3.0, paths=("scenario",))
    res = run_campaign(SCEN, tmp_path, CampaignSettings(runs=2, seed=8, variation=var),
                       cache_dir=declared["cache"])
    for r in res.records:  # nine parameters drawn from three times their ranges: all outside
        assert any("outside the declared box" in x for x in r["reasons"]), r["reasons"]
        assert r["outcome"] != "certified"


def test_with_the_paper_weights_only_the_sets_keep_the_error_within_the_bound(declared):
    # Y sec. V's lazy weights (Q = 1e5 1/m^2 on the whole current, R = 0.02 1/A^2) on the drawn,
    # delayed plant: without the set constraints the error leaves the certified bound (it
    # diverges), with them the bound holds
    cert = declared["cert"]
    sc = dataclasses.replace(
        cert.scenario,
        mpc=dataclasses.replace(cert.scenario.mpc, Q_x=1e5, Q_y=1e5, input_reference="zero"),
    )
    traj = build_trajectory(sc)
    err = {}
    for name in ("mpc", "mpc-nosets"):
        ctrl = make_controller(name, sc, cert.machine, cert.pair)
        res = simulate(build_plant(sc, cert.machine), ctrl, traj, cert.machine)
        err[name] = res.summary()["max_contour_error_m"]
    assert err["mpc"] <= cert.bound
    assert not err["mpc-nosets"] <= cert.bound  # NaN (diverged) counts as outside


def test_the_shipped_weights_track_far_inside_the_bound_even_without_the_sets(declared):
    # with the feedforward target and Q = 1e9 1/m^2 the MPC tracks to a few um on the drawn,
    # delayed plant: the sets are the guarantee, not what does the tracking (docs/mpc.md)
    cert = declared["cert"]
    assert cert.scenario.mpc.input_reference == "feedforward"
    assert cert.comparison["mpc-nosets"]["max_contour_error_m"] < 0.1 * cert.bound
    assert cert.comparison["mpc"]["max_contour_error_m"] < 0.1 * cert.bound
