"""Tests of the industrial baselines (independent-axis control, García-Herreros decoupling).

What is checked, and against what:

* the modal basis against the plant's own linearisation (``GantryPlant.linearise``, derived with
  sympy by another module) and against G(28) frequencies quoted in ``docs/models.md``;
* the anticipation sign and the whole feedforward chain against the nonlinear plant's
  accelerations (model inversion must give back the reference accelerations);
* García's experiments on the ETEL plant (Coulomb friction and quantisation on): the direction
  of improvement of the synchronisation and position errors, and the peak drive force against a
  hand-computed inverse-dynamics demand;
* the Yuan circle on the laser cutter: bounded errors, decaying after the stop, no saturation.

The figures are printed (``pytest -s``) and recorded in ``docs/baselines.md``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mpc_gantry.control import baselines as B
from mpc_gantry.control.interface import Feedback
from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import load_machine
from mpc_gantry.machine.plant import GantryPlant, PlantOptions
from mpc_gantry.motion.reference import time_parameterise
from mpc_gantry.workflows.runs import (
    build_limits,
    build_path,
    build_plant,
    build_trajectory,
)
from mpc_gantry.workflows.scenario import load_scenario
from mpc_gantry.workflows.simulation import simulate

SETTLE_SAMPLES = 500  # rest samples after the move (0.5 s), so that settling is simulated too


def _padded(sc):
    return time_parameterise(build_path(sc), build_limits(sc), sc.Ts, pad=(5, SETTLE_SAMPLES))


_RUNS: dict = {}


def _run(scenario: str, name: str, padded: bool = True):
    key = (scenario, name, padded)
    if key not in _RUNS:
        sc = load_scenario(scenario)
        # the baselines' own tuning is checked on the nominal, undelayed, noise-free plant (the
        # shipped circle declares a delay and a drawn plant, which the certification uses)
        sc = dataclasses.replace(sc, plant=dataclasses.replace(
            sc.plant, input_delay_steps=0, noise_bound_m=0.0, mismatch="none"))
        m = load_machine(sc.machine)
        traj = _padded(sc) if padded else build_trajectory(sc)
        ctrl = B.make(name, sc, m)
        _RUNS[key] = (simulate(build_plant(sc, m), ctrl, traj, m), traj, m)
    return _RUNS[key]


# ------------------------------------------------------------------------------- factory


def test_make_rejects_unknown_name(etel):
    sc = load_scenario("garcia_point_to_point")
    with pytest.raises(InputError) as exc:
        B.make("pid", sc, etel)
    assert exc.value.field == "controller"
    assert "independent" in exc.value.allowed and "decoupling" in exc.value.allowed


def test_make_builds_both(etel):
    sc = load_scenario("garcia_point_to_point")
    assert isinstance(B.make("independent", sc, etel), B.IndependentAxisControl)
    assert isinstance(B.make("decoupling", sc, etel), B.DecouplingControl)
    assert B.make("decoupling", sc, etel).name == "decoupling"


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), True, "10"])
def test_tunings_reject_bad_values(bad):
    with pytest.raises(InputError) as exc:
        B.IndependentTuning(bad, 10.0, 2.0, 2.0, 4.0, 4.0)
    assert exc.value.field == "tuning.f_velocity_x"
    with pytest.raises(InputError) as exc:
        B.DecouplingTuning(25.0, 6.0, bad)
    assert exc.value.field == "tuning.f_position"
    with pytest.raises(InputError):
        B.IndependentAxisControl(tuning="stiff")


# ------------------------------------------------------------------------------ reference


def test_reference_sampler_centres_euler_differences():
    """On p = a t^2 / 2 the centred velocity is exactly a t_k and the acceleration exactly a."""

    class T:
        Ts = 1e-3
        p = np.zeros((50, 2))
        v = np.zeros((50, 2))

    a, Ts = 7.0, 1e-3
    t = np.arange(50) * Ts
    T.p = np.c_[0.5 * a * t**2, -0.5 * a * t**2]
    T.v = np.vstack([np.diff(T.p, axis=0) / Ts, np.zeros((1, 2))])
    ref = B.ReferenceSampler(T, d=0.1)
    for k in (1, 10, 47):
        p, v, acc = ref.ref(k)
        assert p == pytest.approx([T.p[k, 0], T.p[k, 1] + 0.1], abs=1e-15)
        assert v == pytest.approx([a * t[k], -a * t[k]], rel=1e-9)
        assert acc == pytest.approx([a, -a], rel=1e-9)
    # Euler's v(k) itself is half a sample late: a Ts / 2 = 3.5 mm/s off
    assert T.v[10, 0] - a * t[10] == pytest.approx(a * Ts / 2, rel=1e-9)


# ---------------------------------------------------------------------------- modal basis


@pytest.mark.parametrize("machine_name", ["etel_hgantry", "yuan2019_laser"])
@pytest.mark.parametrize("x_m", [-0.2, 0.0, 0.13])
def test_modal_basis_diagonalises_the_plants_linearisation(machine_name, x_m):
    m = load_machine(machine_name)
    cp = m.control_params()
    M, C, K, _ = GantryPlant(m, 1e-3).linearise(x_m)
    Ms, Cs, Ks = M[1:, 1:], C[1:, 1:], K[1:, 1:]  # beam subsystem (y_N, theta)
    mt = B.modal_transform(cp, x_m)
    Phi = np.array([[1.0, mt["phi12"]], [0.0, 1.0]])
    Mm, Cm, Km = Phi.T @ Ms @ Phi, Phi.T @ Cs @ Phi, Phi.T @ Ks @ Phi
    scale = np.abs(Ms).max()
    assert abs(Mm[0, 1]) < 1e-12 * scale  # the eigenvector makes the inertia diagonal
    assert Mm[0, 0] == pytest.approx(mt["m1"], rel=1e-12)
    assert Mm[1, 1] == pytest.approx(mt["m2"], rel=1e-12)
    assert Km == pytest.approx(np.diag([0.0, mt["k2"]]), rel=1e-12)
    assert Cm[0, 0] == pytest.approx(mt["c1"], rel=1e-12)
    assert Cm[1, 1] == pytest.approx(mt["c2"], rel=1e-12)
    assert Cm[0, 1] == pytest.approx(mt["c12"], rel=1e-12, abs=1e-12)
    # and w2 is the nonzero natural frequency of the undamped beam subsystem
    w_plant = np.sqrt(np.max(np.linalg.eigvals(np.linalg.solve(Ms, Ks)).real))
    assert mt["w2"] == pytest.approx(w_plant, rel=1e-10)


def test_modal_basis_hand_values_etel(etel):
    """G(29)/(33) with Table I at Y = 0.2 m, and G(28) as quoted in docs/models.md."""
    cp = etel.control_params()
    mt = B.modal_transform(cp, 0.2)
    # m12 = Me x - Md L = 10.1*0.2 + 0.5*0.3625 = 2.20125; phi12 = -m12 / 53.8
    assert mt["phi12"] == pytest.approx(-2.20125 / 53.8, rel=1e-12)
    # J(0.2) = 1 + 0.05 + 20.9*0.3625^2 + 10.1*0.01 + 10.1*0.04
    J = 1.0 + 0.05 + 20.9 * 0.3625**2 + 0.101 + 0.404
    assert mt["m2"] == pytest.approx(J - 2.20125**2 / 53.8, rel=1e-12)
    # G(28): 5.08 Hz at Y = 0 and 4.87 Hz at Y = -0.2 m
    assert B.modal_transform(cp, 0.0)["w2"] / (2 * math.pi) == pytest.approx(5.08, abs=0.005)
    assert B.modal_transform(cp, -0.2)["w2"] / (2 * math.pi) == pytest.approx(4.87, abs=0.005)


# ---------------------------------------------------------------------------- feedforward


def test_anticipation_cancels_the_head_reaction_on_the_plant(etel):
    """G(24) in Yuan's coordinates: with the head accelerating from rest, the drives' force
    pair F_1 = -Me d a / (2L), F_2 = +Me d a / (2L) leaves theta_ddot = 0 on the nonlinear
    plant; the printed sign of G(24) doubles the rotation instead."""
    cp = etel.control_params()
    plant = GantryPlant(etel, 1e-3)
    a = 20.0
    Fx = cp.Me * a
    pair = cp.Me * cp.d * a / (2 * cp.L)
    q, qd = (0.2, 0.0, 0.0), (0.0, 0.0, 0.0)
    free = plant.accelerations(q, qd, (Fx, 0.0, 0.0))
    ours = plant.accelerations(q, qd, (Fx, -pair, pair))
    printed = plant.accelerations(q, qd, (Fx, pair, -pair))
    assert abs(free[2]) > 1.0  # the reaction is real: ~4.7 rad/s^2
    assert abs(ours[2]) < 1e-9 * abs(free[2])
    assert ours[0] == pytest.approx(a, rel=1e-12)
    assert abs(ours[1]) < 1e-9
    assert printed[2] == pytest.approx(2 * free[2], rel=1e-9)


@pytest.mark.parametrize("machine_name", ["etel_hgantry", "yuan2019_laser"])
def test_decoupling_feedforward_inverts_the_plant(machine_name):
    """On the reference (theta = 0, no errors, integrators empty) the controller's forces give
    the nonlinear plant exactly the reference accelerations (a_x, a_y, theta_ddot = 0)."""
    m = load_machine(machine_name)
    cp = m.control_params()
    sc = load_scenario("garcia_diagonal")
    traj = time_parameterise(build_path(sc), build_limits(sc), sc.Ts)
    if machine_name == "yuan2019_laser":  # the laser's 10 A limits allow ~5 m/s^2: scale
        traj = time_parameterise(build_path(sc), build_limits(sc).scaled(0.25), sc.Ts)
    plant = GantryPlant(m, traj.Ts)
    ref = B.ReferenceSampler(traj, cp.d)
    ks = [k for k in range(1, traj.K) if np.all(np.abs(ref.v_c[k]) > 0.05)][::25]
    assert len(ks) >= 3
    for k in ks:
        p, v, a = ref.ref(k)
        ctrl = B.DecouplingControl()
        ctrl.reset(traj, m)
        L = cp.L
        # the controller sees readings only: the previous ones make its encoder speeds v
        Ts = traj.Ts
        ctrl.speeds.update(np.array([p[0] - v[0] * Ts, p[1] - v[1] * Ts, p[1] - v[1] * Ts]))
        fb = Feedback(k=k, x_m=p[0], y_N=p[1], theta=0.0, y_1=p[1], y_2=p[1])
        u, info = ctrl.control(fb)
        acc = plant.accelerations((p[0], p[1], 0.0), (v[0], v[1], 0.0), u)
        assert acc[0] == pytest.approx(a[0], rel=1e-9, abs=1e-9)
        assert acc[1] == pytest.approx(a[1], rel=1e-9, abs=1e-9)
        assert abs(acc[2]) < 1e-9 * max(1.0, abs(a[1]) / L)
        assert info["force_1_N"] == pytest.approx(u[1] * cp.ky, rel=1e-12)


# ---------------------------------------------------------------- García's experiments


def _sync_um(res, m):
    return res.summary()["sync_error_max_m"] * m.control_params().L * 1e6


def _peak_beam_force(res):
    return float(np.max(np.abs(np.c_[res.log["force_1_N"], res.log["force_2_N"]])))


@pytest.mark.parametrize("scenario", ["garcia_point_to_point", "garcia_diagonal"])
def test_garcia_decoupling_improves_synchronisation_and_position(scenario):
    ind, traj, m = _run(scenario, "independent")
    dec, _, _ = _run(scenario, "decoupling")
    s_i, s_d = _sync_um(ind, m), _sync_um(dec, m)
    moving = np.any(np.abs(traj.v) > 0, axis=1)
    ey_i = np.max(np.abs(ind.e_y[moving])) * 1e6
    ey_d = np.max(np.abs(dec.e_y[moving])) * 1e6
    ex_i = np.max(np.abs(ind.e_x[moving])) * 1e6
    ex_d = np.max(np.abs(dec.e_x[moving])) * 1e6
    print(f"\n{scenario}: max |y2-y1| independent {s_i:.2f} um, decoupling {s_d:.3f} um; "
          f"max |e_y| {ey_i:.1f} / {ey_d:.2f} um; max |e_x| {ex_i:.1f} / {ex_d:.2f} um; "
          f"contour {ind.contour.max() * 1e6:.1f} / {dec.contour.max() * 1e6:.2f} um")
    assert ind.events == [] and dec.events == []
    # G sec. 4.1: better synchronisation, > 50 % less position error during the shifts
    assert s_d < 0.5 * s_i
    assert ey_d < 0.5 * ey_i
    # both settle: 0.5 s after the stop the errors are back at the um level
    for res in (ind, dec):
        assert abs(res.e_y[-1]) < 2e-6 and abs(res.e_x[-1]) < 2e-6
    # G sec. 4.1 (Fig. 5): shorter settling into G's +-1 um precision band
    t_i, t_d = _settle_time(ind, traj), _settle_time(dec, traj)
    print(f"{scenario}: settling into +-1 um after the stop: independent {t_i * 1e3:.0f} ms, "
          f"decoupling {t_d * 1e3:.0f} ms")
    assert t_d < t_i


def _settle_time(res, traj, band: float = 1e-6) -> float:
    """Time from the reference's stop until |e_x|, |e_y| stay within +-band [s]."""
    k_stop = int(np.max(np.nonzero(np.any(traj.v != 0, axis=1))[0])) + 1
    outside = np.nonzero(np.maximum(np.abs(res.e_x), np.abs(res.e_y)) > band)[0]
    assert outside.size == 0 or outside[-1] < traj.K, "never settled inside the padding"
    return max(0, (int(outside[-1]) + 1 if outside.size else 0) - k_stop) * traj.Ts


def _hand_peak_demand_point_to_point() -> float:
    """Drive 2's force at the end of the constant-acceleration phase of the point-to-point move.

    Jerk-limited ramp: a = 20 m/s^2 is held until the speed is 2 - 20 * 0.0265 / 2 = 1.735 m/s.
    With theta = 0 held: f_yN = Mt a + (c_g1 + c_g2) v, f_theta = m12 a + (c_g2 - c_g1) L v,
    F_2 = f_yN / 2 + f_theta / (2 L) + c_c2 (Table I numbers, head at 0.2 m).
    """
    a, v, L = 20.0, 2.0 - 20.0 * 0.0265 / 2.0, 0.3625
    Mt, m12 = 22.8 + 10.1 + 10.2 + 10.7, 10.1 * 0.2 - (10.2 - 10.7) * L
    f_yN = Mt * a + (14.5 + 20.3) * v
    f_th = m12 * a + (20.3 - 14.5) * L * v
    return f_yN / 2 + f_th / (2 * L) + 18.35


def test_garcia_peak_force_is_the_inverse_dynamics_demand():
    """G sec. 4.1 reports ~12 % lower peak X1/X2 force with decoupling. On this plant (rigid
    cross-arm model, no base resonance, no detent forces) both controllers deliver the force the
    motion physically needs; the peak of either is within 1 % of the hand-computed demand, so the
    12 % reduction is NOT reproduced here (see docs/baselines.md)."""
    hand = _hand_peak_demand_point_to_point()
    ind, _, _ = _run("garcia_point_to_point", "independent")
    dec, _, _ = _run("garcia_point_to_point", "decoupling")
    pk_i, pk_d = _peak_beam_force(ind), _peak_beam_force(dec)
    print(f"\npoint-to-point peak beam-drive force: hand demand {hand:.1f} N, independent "
          f"{pk_i:.1f} N, decoupling {pk_d:.1f} N")
    assert hand == pytest.approx(652.3, abs=0.1)
    assert pk_d == pytest.approx(hand, rel=0.01)
    assert pk_i == pytest.approx(hand, rel=0.01)
    for scenario in ("garcia_point_to_point", "garcia_diagonal"):
        ind, _, m = _run(scenario, "independent")
        dec, _, _ = _run(scenario, "decoupling")
        pk_i, pk_d = _peak_beam_force(ind), _peak_beam_force(dec)
        print(f"{scenario}: peak |F_1|, |F_2| independent {pk_i:.1f} N, decoupling {pk_d:.1f} N "
              f"({(pk_d / pk_i - 1) * 100:+.2f} %)")
        assert abs(pk_d / pk_i - 1) < 0.01
        # nothing saturated: the commanded forces are the applied ones
        assert np.max(np.abs(ind.u_cmd[:, 1:])) < m.control_params().iy_max
        assert np.max(np.abs(dec.u_cmd[:, 1:])) < m.control_params().iy_max


def test_garcia_ballbar_radius_error():
    """G sec. 4.2: decoupling reduces the maximum radius error by 33 % (direction asserted)."""
    ind, traj, m = _run("garcia_ballbar", "independent")
    dec, _, _ = _run("garcia_ballbar", "decoupling")
    radius = np.hypot(ind.tool[:, 0], ind.tool[:, 1]) - 0.1
    radius_d = np.hypot(dec.tool[:, 0], dec.tool[:, 1]) - 0.1
    r_i, r_d = np.max(np.abs(radius)) * 1e6, np.max(np.abs(radius_d)) * 1e6
    print(f"\nballbar max radius error independent {r_i:.1f} um, decoupling {r_d:.2f} um; "
          f"sync {_sync_um(ind, m):.1f} / {_sync_um(dec, m):.2f} um")
    assert r_d < (1 - 0.33) * r_i
    # the radius error is the contour error of a circle
    assert np.max(np.abs(radius_d)) == pytest.approx(dec.contour.max(), rel=1e-9)


# ---------------------------------------------------------------------- Yuan circle, laser


@pytest.mark.parametrize("name,bound_um", [("independent", 300.0), ("decoupling", 20.0)])
def test_laser_circle_bounded(name, bound_um):
    res, traj, m = _run("yuan2019_circle", name)
    cp = m.control_params()
    ex, ey = np.max(np.abs(res.e_x)) * 1e6, np.max(np.abs(res.e_y)) * 1e6
    print(f"\nlaser circle {name}: max |e_x| {ex:.1f} um, max |e_y| {ey:.1f} um, max contour "
          f"error {res.contour.max() * 1e6:.1f} um, max |theta| "
          f"{res.summary()['max_abs_theta_rad'] * 1e6:.2f} urad, peak |i| "
          f"{np.max(np.abs(res.u_cmd)):.2f} A")
    assert res.events == []
    assert ex < bound_um and ey < bound_um
    # the loop is stable: 0.5 s after the stop the errors have decayed to a few um
    assert abs(res.e_x[-1]) < 5e-6 and abs(res.e_y[-1]) < 5e-6
    # the controller saturates nothing and the plant had nothing to clip
    assert np.max(np.abs(res.u_cmd[:, 0])) < cp.ix_max
    assert np.max(np.abs(res.u_cmd[:, 1:])) < cp.iy_max
    assert np.array_equal(res.u_cmd, res.u_applied)


def test_reported_forces_match_the_commanded_inputs():
    res, _, m = _run("yuan2019_circle", "independent")
    cp = m.control_params()
    np.testing.assert_allclose(res.log["force_x_N"], res.u_cmd[:, 0] * cp.kx, rtol=1e-12)
    np.testing.assert_allclose(res.log["force_1_N"], res.u_cmd[:, 1] * cp.ky, rtol=1e-12)
    np.testing.assert_allclose(res.log["force_2_N"], res.u_cmd[:, 2] * cp.ky, rtol=1e-12)


def test_plant_options_are_the_scenarios(etel):
    """The García runs are on the plant with Coulomb friction and quantisation on."""
    sc = load_scenario("garcia_diagonal")
    plant = build_plant(sc, etel)
    assert plant.options.quantise and plant.options.coulomb and plant.options.saturate
    assert isinstance(plant.options, PlantOptions)


# ------------------------------------------------------------- linear closed-loop margins


def _loop_matrices(ctrl, m, x_bar: float, Ts: float = 1e-3):
    """Exact linear closed loop of the *code* (controller called as a black box at rest) with
    the plant's own linearisation at x_bar, ZOH-discretised by the matrix exponential."""
    from types import SimpleNamespace

    from scipy.linalg import expm

    cp = m.control_params()
    traj = SimpleNamespace(Ts=Ts, p=np.tile([x_bar, -cp.d], (11, 1)), v=np.zeros((11, 2)),
                           a=np.zeros((11, 2)))
    ctrl.reset(traj, m)
    n_i = ctrl.integ.size
    L = cp.L
    # encoders (x_m, y_1, y_2) of the plant coordinates (x_m - x_bar, y_N, theta), linearised
    C_enc = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -L], [0.0, 1.0, L]])
    off = np.array([x_bar, 0.0, 0.0])
    # loop state: plant (q, qd), the controller's last encoder readings and commanded
    # accelerations (its speed estimate), its integrators
    n_z = 12 + n_i

    def ev(z):
        ctrl.integ = z[12:].copy()
        q = z[:3]
        ctrl.speeds.reset()
        ctrl.speeds.update(off + z[6:9])
        ctrl.a_sent = z[9:12].copy()
        enc = C_enc @ q
        fb = Feedback(k=1, x_m=x_bar + enc[0], y_N=q[1], theta=q[2], y_1=enc[1], y_2=enc[2])
        u, _ = ctrl.control(fb)
        return np.asarray(u, float), np.concatenate([ctrl.a_sent, ctrl.integ])

    u0, i0 = ev(np.zeros(n_z))
    assert np.allclose(u0, 0.0) and np.allclose(i0, 0.0)  # at rest on the reference: no action
    h = 1e-7
    Ku = np.zeros((3, n_z))
    KI = np.zeros((3 + n_i, n_z))
    for j in range(n_z):
        z = np.zeros(n_z)
        z[j] = h
        u, i_next = ev(z)
        Ku[:, j], KI[:, j] = u / h, i_next / h
    M, C, K, Bm = GantryPlant(m, Ts).linearise(x_bar)
    Mi = np.linalg.inv(M)
    Ac = np.block([[np.zeros((3, 3)), np.eye(3)], [-Mi @ K, -Mi @ C]])
    Bc = np.vstack([np.zeros((3, 3)), Mi @ Bm])
    E = expm(np.block([[Ac, Bc], [np.zeros((3, 9))]]) * Ts)
    Ad, Bd = E[:6, :6], E[:6, 6:]

    def spectral_radius(g: float) -> float:
        top = np.hstack([Ad, np.zeros((6, 6 + n_i))]) + g * Bd @ Ku
        enc = np.hstack([C_enc, np.zeros((3, 9 + n_i))])  # next step's "last readings"
        return float(np.max(np.abs(np.linalg.eigvals(np.vstack([top, enc, KI])))))

    return spectral_radius


@pytest.mark.parametrize("machine_name", ["yuan2019_laser", "etel_hgantry"])
@pytest.mark.parametrize("cls", [B.IndependentAxisControl, B.DecouplingControl])
def test_tuning_is_stable_with_gain_margin(machine_name, cls):
    """Stable on the linearised plant over the head travel, also with the plant gain (force
    constant, masses) off by a factor 3 either way: the shipped tuning keeps >= 9.5 dB."""
    m = load_machine(machine_name)
    (x_lo, x_hi), _ = m.travel()
    for x_bar in (0.95 * x_lo, 0.0, 0.95 * x_hi):
        rho = _loop_matrices(cls(), m, x_bar)
        r1 = rho(1.0)
        print(f"\n{machine_name} {cls.name} x_m={x_bar:+.3f} m: spectral radius {r1:.5f}, "
              f"x3 gain {rho(3.0):.5f}, x1/3 gain {rho(1 / 3):.5f}")
        assert r1 < 1.0 and rho(3.0) < 1.0 and rho(1.0 / 3.0) < 1.0


def test_decoupling_pid_is_the_cascade_per_unit_mass():
    """On a pure mass the modal PID has the cascade's gains (P/PI from the position error:
    K_d = K_v, K_p = K_v K_p' + K_i, K_i = K_i' K_p'), hand-computed for the ETEL numbers."""
    m = load_machine("etel_hgantry")
    ti, td = B.IndependentTuning.for_machine(m), B.DecouplingTuning.for_machine(m)
    mass = 26.9
    wv, wi, wp = (2 * math.pi * f for f in (ti.f_velocity_y, ti.f_integral_y, ti.f_position_y))
    kv, ki = mass * wv, mass * wv * wi
    assert td.pid_gains(mass) == pytest.approx((kv * wp + ki, ki * wp, kv), rel=1e-12)
    # with a spring: K_p drops by k; a spring stiffer than the loop clips K_p at 0
    assert td.pid_gains(mass, 1000.0)[0] == pytest.approx(kv * wp + ki - 1000.0, rel=1e-12)
    kp, ki_stiff, kd = td.pid_gains(mass, 1e9)
    assert kp == 0.0 and kd == pytest.approx(kv) and kd * 1e9 > mass * ki_stiff


def test_an_overtuned_velocity_loop_is_caught():
    """The margin check can fail: a 150 Hz velocity loop on the laser cutter (past its 41-50 Hz
    anti-resonances and near the Nyquist rate) is unstable with 3x plant gain."""
    m = load_machine("yuan2019_laser")
    tuning = B.IndependentTuning(150.0, 150.0, 37.5, 37.5, 40.0, 40.0)
    rho = _loop_matrices(B.IndependentAxisControl(tuning), m, 0.0)
    assert rho(3.0) > 1.0


def test_anticipation_is_what_synchronises_the_diagonal():
    """G sec. 3.2: the payload's reaction is compensated by anticipation. Without G(24) the
    diagonal's sync error returns to the independent level; with the head held (point-to-point)
    the anticipation term is zero and the runs are identical."""
    import dataclasses

    for scenario in ("garcia_diagonal", "garcia_point_to_point"):
        sc = load_scenario(scenario)
        m = load_machine(sc.machine)
        off = dataclasses.replace(B.DecouplingTuning.for_machine(m), anticipation=False)
        traj = _padded(sc)
        without = simulate(build_plant(sc, m), B.DecouplingControl(off), traj, m)
        with_, _, _ = _run(scenario, "decoupling")
        ind, _, _ = _run(scenario, "independent")
        s_off, s_on, s_ind = (_sync_um(r, m) for r in (without, with_, ind))
        print(f"\n{scenario}: sync without anticipation {s_off:.2f} um, with {s_on:.3f} um, "
              f"independent {s_ind:.2f} um")
        if scenario == "garcia_diagonal":
            assert s_off > 10 * s_on and s_off > 0.5 * s_ind
        else:
            np.testing.assert_array_equal(without.q, with_.q)
