"""Commissioning: identification round trips on the high-fidelity plant, and bad-data refusals.

The round trips simulate every identification run on the plant of a shipped machine (encoder
quantisation 0.1 um and 0.2 um measurement noise), identify from a *perturbed* base file (masses,
stiffness and friction off by 15-25 %, as a builder's nominal file would be), and check the
targets of issue 7: masses, J0 and kr within 2 %, friction within 10 %, the identified model's
anti-resonance within 0.5 Hz of the true plant's at both head positions and on both drives.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from mpc_gantry import cli
from mpc_gantry.cli.commissioning import register
from mpc_gantry.commissioning import experiments as ex
from mpc_gantry.commissioning.estimates import Estimate
from mpc_gantry.commissioning.frequency import discrete_position_frf, linear_model
from mpc_gantry.commissioning.identification import identify, write_machine_toml
from mpc_gantry.commissioning.logs import load_log, log_from_dict, save_log
from mpc_gantry.commissioning.machine_file import machine_toml_text, native_estimates
from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import load_machine, machine_from_dict
from mpc_gantry.machine.plant import GantryPlant, PlantOptions

LUMPED = ("Me", "Mt", "Md", "J0", "bx", "by1", "by2", "c_theta", "kr", "coulomb_x", "coulomb_y1",
          "coulomb_y2")


def _perturbed(name: str, factors: dict[str, float]):
    m = load_machine(name)
    with open(m.source_file, "rb") as fh:
        doc = tomllib.load(fh)
    for k, f in factors.items():
        doc["params"][k]["value"] *= f
    doc["name"] = f"{name}_nominal"
    return machine_from_dict(doc, source="<perturbed>")


def _opts(seed: int) -> PlantOptions:
    return PlantOptions(noise_std_m=2e-7, seed=seed)


def _log(exp, true, nominal, seed, name):
    return log_from_dict(ex.simulate(exp, true, _opts(seed), nominal=nominal), name)


@pytest.fixture(scope="module")
def laser():
    true = load_machine("yuan2019_laser")
    nominal = _perturbed("yuan2019_laser", dict(Me=1.2, Mn=0.7, M1=1.15, k_r=0.8, b_y=1.25,
                                                b_x=0.8))
    logs = [_log(ex.head_motion(nominal), true, nominal, 1, "head.csv"),
            _log(ex.beam_motion(nominal), true, nominal, 2, "beam.csv")]
    seed = 10
    for x in (0.0, -0.66):
        for drive in (1, 2):
            seed += 1
            logs.append(_log(ex.chirp(nominal, x_bar_m=x, drive=drive), true, nominal, seed,
                             f"chirp_{x}_{drive}.csv"))
    held_out = _log(ex.beam_motion(nominal, speeds=(0.15, 0.4), x_bar_m=0.3), true, nominal, 99,
                    "beam_holdout.csv")
    res = identify(logs, nominal, validation_logs=[held_out])
    return true, nominal, logs, res


@pytest.fixture(scope="module")
def etel():
    true = load_machine("etel_hgantry")
    nominal = _perturbed("etel_hgantry", dict(m_b=0.75, m_h=1.2, k_b1=1.25, k_b2=1.25, c_g1=0.8,
                                              c_c1=1.2, c_cy=0.8, J_b=1.2))
    logs = [_log(ex.head_motion(nominal), true, nominal, 1, "head.csv"),
            _log(ex.beam_motion(nominal), true, nominal, 2, "beam.csv"),
            _log(ex.rotation_hold(nominal), true, nominal, 3, "hold.csv"),
            _log(ex.rotation_motion(nominal), true, nominal, 4, "rot.csv")]
    held_out = _log(ex.beam_motion(nominal, speeds=(0.15, 0.4), x_bar_m=-0.1), true, nominal, 98,
                    "beam_holdout.csv")
    res = identify(logs, nominal, validation_logs=[held_out])
    return true, nominal, logs, res


def _rel(est: float, true: float) -> float:
    return abs(est - true) / abs(true)


@pytest.mark.parametrize("fixture", ["laser", "etel"])
def test_round_trip_parameters(fixture, request):
    true, nominal, _logs, res = request.getfixturevalue(fixture)
    cp = true.control_params()
    cp_nom = nominal.control_params()
    e = res.estimates
    for k in ("Me", "Mt", "J0", "kr"):
        assert _rel(e[k].value, getattr(cp, k)) < 0.02, (k, e[k].value, getattr(cp, k))
        # the base file was off by more than the tolerance: the fit did the work
        assert _rel(getattr(cp_nom, k), getattr(cp, k)) > 0.02
    for k in ("bx", "by1", "by2"):
        assert _rel(e[k].value, getattr(cp, k)) < 0.10, (k, e[k].value)
    if fixture == "etel":
        for k in ("coulomb_x", "coulomb_y1", "coulomb_y2"):
            assert _rel(e[k].value, getattr(cp, k)) < 0.10, (k, e[k].value)
        assert _rel(e["c_theta"].value, cp.c_theta) < 0.10
    else:  # no Coulomb friction on the laser machine: the estimates are zero within 0.1 N
        for k in ("coulomb_x", "coulomb_y1", "coulomb_y2"):
            assert abs(e[k].value) < 0.1
    for est in e.values():
        assert math.isfinite(est.se) and est.se > 0


@pytest.mark.parametrize("fixture,positions", [("laser", (0.0, -0.66)), ("etel", (0.0, -0.2))])
def test_round_trip_anti_resonance(fixture, positions, request):
    true, _nominal, _logs, res = request.getfixturevalue(fixture)
    ident = res.machine()
    for x in positions:
        for drive in (1, 2):
            a_true = GantryPlant(true, 1e-3).frequency_response(x, drive=drive).anti_resonance_hz
            a_id = GantryPlant(ident, 1e-3).frequency_response(x, drive=drive).anti_resonance_hz
            assert abs(a_id - a_true) < 0.5, (x, drive, a_id, a_true)


def test_laser_chirp_anti_resonance_in_summary_matches_plant(laser):
    true, _n, _l, res = laser
    rows = res.summary()["anti_resonance_hz"]
    assert len(rows) == 4
    for r in rows:
        a_true = GantryPlant(true, 1e-3).frequency_response(r["x_bar_m"],
                                                            drive=r["drive"]).anti_resonance_hz
        assert abs(r["fitted"] - a_true) < 0.5
    # the two drives differ at -0.66 m (docs/models.md: 50.4 / 41.2 Hz), and the fit sees it
    far = {r["drive"]: r["fitted"] for r in rows if r["x_bar_m"] == -0.66}
    assert far[1] - far[2] > 8.0


@pytest.mark.parametrize("fixture", ["laser", "etel"])
def test_validation_on_held_out_log(fixture, request):
    _t, _n, _l, res = request.getfixturevalue(fixture)
    (v,) = res.validation
    assert v["nrmse"]["F_1"] < 0.05 and v["nrmse"]["F_2"] < 0.05
    assert v["nrmse"]["F_x"] is None  # the head is only held in a beam run


def test_machine_file_loads_and_states_errors_and_experiments(laser, tmp_path):
    _t, nominal, _l, res = laser
    path = write_machine_toml(res, tmp_path / "m.toml")
    m = load_machine(str(path))
    assert m.kind == "yuan"
    assert "+-" in m.sources["k_r"] and "chirp" in m.sources["k_r"]
    assert "head_motion" in m.sources["Me"] and "head.csv" in m.sources["Me"]
    assert m.sources["L"].startswith("not identified")
    assert m.params.L == nominal.params.L
    assert math.isclose(m.control_params().kr, res.estimates["kr"].value)


def test_mass_split_inverts_the_lumping():
    # native -> lumped (ControlParams) -> native gives the same numbers back when the native set
    # satisfies the split's assumption (Y(2) for Yuan; G(21) bar inertias for Garcia; Table I's
    # J_b = 1.0, J_h = 0.05 do not, so they are replaced by m L^2 / 12 here)
    etel = load_machine("etel_hgantry")
    with open(etel.source_file, "rb") as fh:
        doc = tomllib.load(fh)
    q = doc["params"]
    q["J_b"]["value"] = q["m_b"]["value"] * q["L_b"]["value"] ** 2 / 12
    q["J_h"]["value"] = q["m_h"]["value"] * q["L_h"]["value"] ** 2 / 12
    for m, keys in ((load_machine("yuan2019_laser"), ("M1", "M2", "Mn", "Me")),
                    (machine_from_dict(doc), ("m_1", "m_2", "m_b", "m_h", "J_b", "J_h"))):
        cp = m.control_params()
        est = {k: Estimate(k, getattr(cp, k), 0.01, "-", "x") for k in ("Me", "Mt", "Md", "J0")}
        nat = native_estimates(m, est)
        for k in keys:
            assert math.isclose(nat[k].value, getattr(m.params, k), rel_tol=1e-9), k


@pytest.mark.parametrize("fixture", ["laser", "etel"])
def test_written_machine_reproduces_the_lumped_estimates(fixture, request):
    # whatever the split assumes, the file's lumped numbers are the identified ones
    _t, _n, _l, res = request.getfixturevalue(fixture)
    cp = res.machine().control_params()
    for k in ("Me", "Mt", "Md", "J0", "kr"):
        assert math.isclose(getattr(cp, k), res.estimates[k].value, rel_tol=1e-9), k


@pytest.mark.parametrize("name", ["yuan2019_laser", "etel_hgantry"])
def test_linear_model_matches_plant_linearisation(name):
    m = load_machine(name)
    cp = m.control_params()
    p = {k: getattr(cp, k) for k in (*LUMPED, "L", "d", "kx", "ky")}
    plant = GantryPlant(m, 1e-3)
    for x in (0.0, -0.2, 0.15):
        for a, b in zip(linear_model(p, x), plant.linearise(x), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)


def test_discrete_frf_matches_scipy_zoh():
    from scipy.signal import cont2discrete

    m = load_machine("yuan2019_laser")
    cp = m.control_params()
    p = {k: getattr(cp, k) for k in (*LUMPED, "L", "d", "kx", "ky")}
    M, C, K, B = linear_model(p, -0.3)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ C]])
    Bs = np.concatenate([np.zeros(3), Minv @ B[:, 2]])[:, None]
    Cs = np.concatenate([[0.0, 1.0, cp.L], np.zeros(3)])[None, :]
    Ts = 1e-3
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, Bs, Cs, np.zeros((1, 1))), Ts, method="zoh")
    f = np.array([3.0, 20.0, 44.0, 80.0, 200.0])
    z = np.exp(2j * np.pi * f * Ts)
    H = [(Cd @ np.linalg.solve(zk * np.eye(6) - Ad, Bd))[0, 0] for zk in z]
    np.testing.assert_allclose(discrete_position_frf(p, -0.3, 2, f, Ts), H, rtol=1e-7)


def test_log_round_trip_csv_and_npz(laser, tmp_path):
    lg = laser[2][0]
    for suffix in (".csv", ".npz"):
        path = save_log(lg, tmp_path / f"log{suffix}")
        back = load_log(path)
        assert back.experiment == lg.experiment
        np.testing.assert_allclose(back.y, lg.y, rtol=1e-11, atol=1e-15)
        np.testing.assert_allclose(back.u, lg.u, rtol=1e-11, atol=1e-12)
        assert back.x_bar_m == pytest.approx(lg.x_bar_m)


def test_round_trip_with_the_head_servo_held_during_the_chirps(laser, tmp_path):
    # Yuan holds the X motor during the sweep: a 10 Hz PD on the head, modelled in the fit from
    # the gains in the log header (which must survive the CSV round trip)
    true, nominal, logs, _res = laser
    cp = true.control_params()
    chirps = []
    for i, x in enumerate((0.0, -0.66)):
        lg = _log(ex.chirp(nominal, x_bar_m=x, drive=2, head_hold_hz=10.0), true, nominal,
                  40 + i, f"held_{x}.csv")
        chirps.append(load_log(save_log(lg, tmp_path / f"held_{i}.csv")))
    assert chirps[0].settings["head_kp"] > 0 and chirps[0].settings["head_kd"] > 0
    res = identify(logs[:2] + chirps, nominal)
    for k in ("J0", "kr"):
        assert _rel(res.estimates[k].value, getattr(cp, k)) < 0.02
    ident = res.machine()
    for x in (0.0, -0.66):
        for drive in (1, 2):
            a_true = GantryPlant(true, 1e-3).frequency_response(x, drive=drive).anti_resonance_hz
            a_id = GantryPlant(ident, 1e-3).frequency_response(x, drive=drive).anti_resonance_hz
            assert abs(a_id - a_true) < 0.5


def test_laser_stiffness_from_holds_agrees_with_the_chirp(laser):
    # G's fixed-angle holds on the stiff laser joint (theta up to 54 urad, 80 um between drives)
    true, nominal, logs, res = laser
    hold = _log(ex.rotation_hold(nominal, n_angles=5), true, nominal, 50, "hold.csv")
    res_h = identify([*logs[:2], hold], nominal)
    kr = res_h.estimates["kr"]
    assert kr.experiment.startswith("rotation_hold")
    assert _rel(kr.value, true.control_params().kr) < 0.02
    assert _rel(kr.value, res.estimates["kr"].value) < 0.02


def test_chirps_alone_warn_about_what_they_cannot_see(laser):
    _t, nominal, logs, _res = laser
    res = identify([lg for lg in logs if lg.experiment == "chirp"], nominal)
    text = " ".join(res.warnings)
    assert "record beam_motion" in text and "no head_motion run" in text


# ---- bad data ------------------------------------------------------------------------------------


def _quick_chirp(machine, **kw):
    e = ex.chirp(machine, duration_s=kw.pop("duration_s", 6.0), **kw)
    return log_from_dict(ex.simulate(e, machine, PlantOptions(seed=0)), "c.csv")


def test_refuses_missing_channel(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("# experiment = beam_motion\nt,x_m,y_1,y_2,u_x,u_1\n" +
                 "".join(f"{k * 1e-3},0,0,0,0,0\n" for k in range(300)))
    with pytest.raises(InputError, match="u_2.*record"):
        load_log(p)


def test_refuses_unknown_experiment_and_short_and_gappy_logs():
    base = {c: np.zeros(500) for c in ("x_m", "y_1", "y_2", "u_x", "u_1", "u_2")}
    with pytest.raises(InputError, match="experiment"):
        log_from_dict(dict(base, t=np.arange(500) * 1e-3, experiment="wobble"))
    short = {k: v[:100] for k, v in base.items()}
    with pytest.raises(InputError, match="at least 200 samples"):
        log_from_dict(dict(short, t=np.arange(100) * 1e-3, experiment="chirp"))
    t = np.arange(500) * 1e-3
    t[250:] += 0.01
    with pytest.raises(InputError, match="uniformly sampled"):
        log_from_dict(dict(base, t=t, experiment="chirp"))


def test_refuses_saturated_chirp():
    m = load_machine("yuan2019_laser")
    lg = _quick_chirp(m, amplitude=m.control_params().iy_max)
    with pytest.raises(InputError, match="unsaturated run"):
        identify([lg], m)


def test_refuses_chirp_that_misses_the_anti_resonance():
    m = load_machine("yuan2019_laser")
    lg = _quick_chirp(m, f0_hz=2.0, f1_hz=30.0)
    with pytest.raises(InputError, match="anti-resonance|resonance"):
        identify([lg], m)


def test_refuses_too_short_chirp():
    m = load_machine("yuan2019_laser")
    lg = _quick_chirp(m, duration_s=2.0)
    with pytest.raises(InputError, match="at least 4 s"):
        identify([lg], m)


def test_refuses_single_speed_motion_and_too_few_holds():
    m = load_machine("etel_hgantry")
    e = ex.beam_motion(m, speeds=(0.2, 0.2))
    lg = log_from_dict(ex.simulate(e, m, PlantOptions(seed=0)), "one_speed.csv")
    with pytest.raises(InputError, match="different constant speeds"):
        identify([lg], m)
    h = ex.rotation_hold(m, n_angles=3, theta_max_rad=1e-9)
    lg = log_from_dict(ex.simulate(h, m, PlantOptions(seed=0)), "tiny_holds.csv")
    with pytest.raises(InputError, match="rotation_hold"):
        identify([lg], m)


def test_refuses_a_mass_the_run_does_not_determine():
    # gentle ramps (0.5 m/s^2) and a noisy current channel (1.5 A rms): Me to only ~8 %
    m = load_machine("yuan2019_laser")
    d = ex.simulate(ex.head_motion(m, speeds=(0.1, 0.2), accel=0.5, span_m=0.3), m,
                    PlantOptions(seed=1))
    rng = np.random.default_rng(0)
    d["u_x"] = d["u_x"] + rng.normal(0.0, 1.5, d["u_x"].size)
    with pytest.raises(InputError, match="Me.*determine to 5 %.*head_motion"):
        identify([log_from_dict(d, "noisy.csv")], m)
    d["u_x"] = d["u_x"] * 0.0 + rng.normal(0.0, 1.5, d["u_x"].size)  # pure noise: no fit either
    with pytest.raises(InputError):
        identify([log_from_dict(d, "noise_only.csv")], m)


def test_generator_input_checks():
    m = load_machine("yuan2019_laser")
    with pytest.raises(InputError, match="x_bar_m"):
        ex.chirp(m, x_bar_m=2.0)
    with pytest.raises(InputError, match="f1_hz"):
        ex.chirp(m, f0_hz=50.0, f1_hz=10.0)
    with pytest.raises(InputError, match="speeds"):
        ex.beam_motion(m, speeds=(0.1,))
    # the laser's stiff joint allows 54 urad: 0.1 rad/s has no plateau in a 107 urad stroke
    with pytest.raises(InputError, match="no constant-speed plateau"):
        ex.rotation_motion(m)
    # ETEL: 600 N open loop at 0.5 Hz would swing the 53.8 kg beam by 1.1 m on a 0.45 m travel
    with pytest.raises(InputError, match="swing"):
        ex.chirp(load_machine("etel_hgantry"), f0_hz=0.5)


# ---- CLI -----------------------------------------------------------------------------------------


def test_cli_identify_writes_report(etel, tmp_path):
    _t, nominal, logs, _res = etel
    paths = [str(save_log(lg, tmp_path / f"run{i}.csv")) for i, lg in enumerate(logs)]
    base = tmp_path / "nominal.toml"
    base.write_text(machine_toml_text({"name": nominal.name, "kind": nominal.kind,
                                       "description": "", "params": {
                                           k: {"value": float(getattr(nominal.params, k)),
                                               "unit": u, "source": "test"}
                                           for k, u in _units(nominal).items()}}))
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="cmd"))
    args = parser.parse_args(["identify", *paths, "--base", str(base), "--out",
                              str(tmp_path / "out")])
    assert args.func(args) == 0
    out = tmp_path / "out"
    html = (out / "fit_report.html").read_text()
    assert html.count("data:image/png;base64,") >= 8  # friction + residual plots of 5 fits
    import json

    summary = json.loads((out / "fit.json").read_text())
    assert summary["lumped"]["kr"]["experiment"].startswith("rotation_hold")
    m = load_machine(str(out / "machine.toml"))
    assert abs(m.control_params().Mt - 53.8) / 53.8 < 0.02
    # wired into the real CLI: bad input exits 2
    bad = tmp_path / "bad.csv"
    bad.write_text("# experiment = chirp\nt,x_m\n0,0\n")
    assert cli.main(["identify", str(bad), "--base", str(base), "--out",
                     str(tmp_path / "o2")]) == 2


def _units(machine):
    from mpc_gantry.machine.parameters import parameter_units

    return parameter_units(machine.kind)


def test_cli_experiments_writes_programs(tmp_path):
    assert cli.main(["experiments", "etel_hgantry", "--out", str(tmp_path), "--kinds",
                     "rotation_hold"]) == 0
    text = (tmp_path / "rotation_hold_0_program.csv").read_text()
    assert text.startswith("# experiment = rotation_hold")
    data = np.loadtxt(tmp_path / "rotation_hold_0_program.csv", delimiter=",", comments="#")
    # y_1 = -L sin(theta), y_2 = +L sin(theta): opposite drive references
    np.testing.assert_allclose(data[:, 2], -data[:, 3])


@pytest.mark.parametrize("fixture", ["laser", "etel"])
def test_the_identified_file_declares_ranges_that_contain_the_true_machine(fixture, request,
                                                                          tmp_path):
    true, _, _, res = request.getfixturevalue(fixture)
    unc = res.document["uncertainty"]
    assert {"Me", "Mt", "J0", "kr"} <= set(unc)
    identified = res.machine()
    assert identified.uncertainty.parameters  # loaded and validated with the file
    box = identified.uncertainty.box(dataclasses.asdict(identified.control_params()))
    cp_true = true.control_params()
    for k, (lo, hi) in box.items():
        v = float(getattr(cp_true, k))
        assert lo <= v <= hi, (k, lo, v, hi, unc[k]["source"])
    for k in ("Me", "Mt", "J0", "kr"):
        e = res.estimates[k]
        half = (box[k][1] - box[k][0]) / 2
        assert half >= (1 - 1e-9) * max(3 * e.se, 0.02 * abs(e.value))
    text = Path(write_machine_toml(res, tmp_path / "m.toml")).read_text()
    assert "[uncertainty]" in text
