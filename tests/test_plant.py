"""Tests of the derived gantry equations and of the sampled high-fidelity plant."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest
import scipy.signal as sig
import sympy as sp

from mpc_gantry.errors import InputError
from mpc_gantry.machine import derivation as pd
from mpc_gantry.machine import generated as plant_generated
from mpc_gantry.machine.parameters import MACHINE_DIR, load_machine, machine_from_dict
from mpc_gantry.machine.plant import (
    GantryPlant,
    PlantOptions,
    garcia_from_yuan,
    garcia_inputs_from_yuan,
    plant_parameters,
    yuan_from_garcia,
    yuan_inputs_from_garcia,
)

# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def eom_rigid() -> pd.EquationsOfMotion:
    return pd.equations_of_motion(pd.yuan_coordinates_model("rigid"))


@pytest.fixture(scope="module")
def eom_guided() -> pd.EquationsOfMotion:
    return pd.equations_of_motion(pd.yuan_coordinates_model("guided"))


@pytest.fixture(scope="module")
def eom_garcia() -> pd.EquationsOfMotion:
    return pd.equations_of_motion(pd.garcia_native_model())


def _zero(expr) -> bool:
    return sp.simplify(sp.expand(sp.expand_trig(expr))) == 0


def _modified(name: str, zero: list[str]):
    with open(MACHINE_DIR / f"{name}.toml", "rb") as fh:
        data = tomllib.load(fh)
    for key in zero:
        data["params"][key]["value"] = 0.0
    return machine_from_dict(data, source=f"{name} (modified in test)")


# ----------------------------------------------------------------------------- Yuan Y(1)-(9)


def _yuan_printed(m: pd.LagrangianModel):
    """Y(1)-(9) as printed (transcribed from the paper, with Y(2) for I_N)."""
    x, y, th = m.q
    xd, yd, thd = m.qd
    xdd, ydd, thdd = sp.symbols("xdd ydd thdd")
    p = m.params
    Me, M1, M2, Mn, L, d = (p[k] for k in ("Me", "M1", "M2", "Mn", "L", "d"))
    w_N = sp.Symbol("w_N", positive=True)
    Mt, Md = M1 + M2 + Me + Mn, M1 - M2
    s, c = sp.sin(th), sp.cos(th)
    b_y, kx, ky, bx, kr, ks = (p[k] for k in ("b_y1", "k_x", "k_y", "b_x", "k_r", "k_s"))
    i_x, i_1, i_2 = m.u
    y1d = yd - L * c * thd  # exact drive velocities (from P1, P2)
    y2d = yd + L * c * thd
    lhs7 = Me * (-x * thd**2 + xdd + d * thdd + ydd * s)
    lhs8 = (Me * s * xdd + Mt * ydd + (Me * d * s - Md * L * c + Me * x * c) * thdd
            + Me * (-x * s * thd**2 + 2 * xd * c * thd + d * thd**2 * c) + Md * L * thd**2 * s)
    lhs9 = (Me * d * xdd + (Me * d * s - Md * L * c + Me * x * c) * ydd
            + (L**2 * (M1 + M2) + Mn * (L**2 + w_N**2) / 3 + Me * (d**2 + x**2)) * thdd
            + 2 * kr * th + 2 * L**2 * ks * s * (1 - c) + 2 * Me * thd * xd * x)
    Q = [kx * i_x - bx * xd, ky * (i_1 + i_2) - b_y * (y1d + y2d),
         (ky * (i_2 - i_1) - b_y * (y2d - y1d)) * L * c]
    V1 = sp.Matrix([L * s * thd, yd - L * c * thd])
    V2 = sp.Matrix([-L * s * thd, yd + L * c * thd])
    Gam = xd + d * thd
    Ve = sp.Matrix([Gam * c - x * s * thd, yd + Gam * s + x * c * thd])
    I_N = Mn * ((2 * L) ** 2 + (2 * w_N) ** 2) / 12
    T3 = (M1 * (V1.T * V1)[0] + M2 * (V2.T * V2)[0] + Mn * yd**2 + Me * (Ve.T * Ve)[0]
          + I_N * thd**2) / 2
    subs = {p["I_N"]: I_N, p["J_h"]: 0, p["b_y2"]: b_y, p["c_theta"]: 0, p["f_cx"]: 0,
            p["f_c1"]: 0, p["f_c2"]: 0}
    return (xdd, ydd, thdd), [lhs7, lhs8, lhs9], Q, T3, subs


def test_yuan_kinetic_energy_matches_Y3_with_Y1_velocities(eom_rigid):
    m = eom_rigid.model
    _, _, _, T3, subs = _yuan_printed(m)
    assert _zero(m.T.subs(subs) - T3)


def test_yuan_equations_match_Y7_to_Y9_term_by_term(eom_rigid):
    m = eom_rigid.model
    qdd, lhs, Q, _, subs = _yuan_printed(m)
    M = eom_rigid.M.subs(subs)
    for j in range(3):
        # mass-matrix row j: the coefficients of the accelerations
        for k in range(3):
            assert _zero(M[j, k] - sp.diff(lhs[j], qdd[k])), (j, k)
        rest = lhs[j].subs(dict.fromkeys(qdd, 0))
        # velocity-dependent (Coriolis/centripetal) part: printed terms that vanish at rest
        printed_cor = rest - rest.subs(dict.fromkeys(m.qd, 0))
        assert _zero(eom_rigid.h_cor[j].subs(subs) - printed_cor), j
        assert _zero(eom_rigid.h_pot[j].subs(subs) - rest.subs(dict.fromkeys(m.qd, 0))), j
        # Y(4)-(6) with y1_dot, y2_dot the exact drive velocities
        assert _zero(eom_rigid.Q[j].subs(subs) - Q[j]), j


def test_yuan_Y6_with_naive_drive_velocities_would_differ(eom_rigid):
    """Y(6) is exact only with y_i_dot from P1, P2; the small-angle (y2-y1)/2L reading differs."""
    m = eom_rigid.model
    _, _, _, _, subs = _yuan_printed(m)
    L, b_y, th, thd = m.params["L"], m.params["b_y1"], m.q[2], m.qd[2]
    naive = -b_y * (2 * L * thd) * L * sp.cos(th)  # y2_dot - y1_dot = 2 L theta_dot
    assert not _zero(eom_rigid.Q[2].subs(subs).subs(dict.fromkeys(m.u, 0)) - naive)


def test_coriolis_terms_are_quadratic_in_rates(eom_rigid, eom_guided):
    lam = sp.Symbol("lam")
    for eom in (eom_rigid, eom_guided):
        qd = eom.model.qd
        for j in range(3):
            scaled = eom.h_cor[j].subs({v: lam * v for v in qd}, simultaneous=True)
            assert _zero(scaled - lam**2 * eom.h_cor[j])


# ----------------------------------------------------------------------------- Garcia G(3)-(15)


def _garcia_printed(m: pd.LagrangianModel, corrected: bool):
    X, Th, Y = m.q
    Xd, Thd, Yd = m.qd
    p = m.params
    mb, mh, m1, m2, Jb, Jh, Lb, d = (p[k] for k in ("m_b", "m_h", "m_1", "m_2", "J_b", "J_h",
                                                   "L_b", "d"))
    c, s = sp.cos(Th), sp.sin(Th)
    # G(3) prints cos(Theta) Y_dot Theta_dot, which is not even an energy (m^3/s^3 times kg);
    # the derivation gives cos(Theta) Y Theta_dot.
    YY = Y if corrected else Yd
    T = (sp.Rational(1, 2) * ((m1 + m2 + mb + mh) * Xd**2
                              + (Jb + Jh + mh * (d**2 + Y**2) + (m1 + m2) * c**2 * Lb**2 / 4)
                              * Thd**2)
         + sp.Rational(1, 2) * mh * (Yd**2 - 2 * d * Yd * Thd
                                     - 2 * Xd * (c * YY * Thd + s * (Yd - d * Thd)))
         + (m1 - m2) * Xd * Thd * c * Lb / 2)
    V = (p["k_b1"] + p["k_b2"]) * Th**2 / 2
    D = sp.Rational(1, 2) * ((p["c_g1"] + p["c_g2"]) * Xd**2
                             + 2 * (p["c_g1"] - p["c_g2"]) * Xd * Thd * c * Lb / 2
                             + ((p["c_b1"] + p["c_b2"]) + (p["c_g1"] + p["c_g2"]) * c**2
                                * Lb**2 / 4) * Thd**2 + p["c_y"] * Yd**2)
    F1, F2, FY = m.u
    X1d, X2d = Xd + c * Thd * Lb / 2, Xd - c * Thd * Lb / 2
    sg = pd.sgn
    F = [(F1 + F2) - (p["c_c1"] * sg(X1d) + p["c_c2"] * sg(X2d)),
         ((F1 - F2) - (p["c_c1"] * sg(X1d) - p["c_c2"] * sg(X2d))) * c * Lb / 2,
         FY - p["c_cy"] * sg(Yd)]
    return T, V, D, F


def test_garcia_energies_match_G3_to_G5_and_forces_G6(eom_garcia):
    m = eom_garcia.model
    T, V, D, F = _garcia_printed(m, corrected=True)
    assert _zero(m.T - T)
    assert _zero(m.V - V)
    assert _zero(m.D - D)
    for j in range(3):
        assert sp.simplify(sp.expand(m.Q_ext[j] - F[j])) == 0, j
    T_as_printed, *_ = _garcia_printed(m, corrected=False)
    assert not _zero(m.T - T_as_printed)  # the documented PDF typo in G(3)


def test_garcia_simplified_limit_matches_G12_to_G15(eom_garcia):
    m = eom_garcia.model
    X, Th, Y = m.q
    p = m.params
    mb, mh, m1, m2, Jb, Jh, Lb, d = (p[k] for k in ("m_b", "m_h", "m_1", "m_2", "J_b", "J_h",
                                                   "L_b", "d"))
    cg1, cg2, cb1, cb2 = (p[k] for k in ("c_g1", "c_g2", "c_b1", "c_b2"))
    at0 = {Th: 0}
    M = eom_garcia.M.subs(at0)
    Ms = sp.Matrix([[m1 + m2 + mb + mh, (m1 - m2) * Lb / 2 - mh * Y],
                    [(m1 - m2) * Lb / 2 - mh * Y, Jb + Jh + (m1 + m2) * Lb**2 / 4 + mh * d**2
                     + mh * Y**2]])
    assert (M[:2, :2] - Ms).applyfunc(sp.simplify) == sp.zeros(2, 2)  # G(12)
    assert sp.simplify(M[0, 2]) == 0  # M13 = -m_h sin(Theta): neglected in G sec. 2.3
    assert sp.simplify(M[1, 2] + mh * d) == 0  # M23, moved into f_S as +m_h d Y_dd (G(15))
    Cs = sp.Matrix([[cg1 + cg2, (cg1 - cg2) * Lb / 2],
                    [(cg1 - cg2) * Lb / 2, cb1 + cb2 + (cg1 + cg2) * Lb**2 / 4]])
    C = sp.Matrix(sp.hessian(m.D, m.qd)).subs(at0)
    assert (C[:2, :2] - Cs).applyfunc(sp.simplify) == sp.zeros(2, 2)  # G(13)
    K = sp.Matrix(sp.hessian(m.V, m.q))
    assert (K[:2, :2] - sp.Matrix([[0, 0], [0, p["k_b1"] + p["k_b2"]]])) == sp.zeros(2, 2)
    F1, F2, _ = m.u
    sg = pd.sgn
    X1d, X2d = m.qd[0] + m.qd[1] * Lb / 2, m.qd[0] - m.qd[1] * Lb / 2
    f_X = (F1 + F2) - (p["c_c1"] * sg(X1d) + p["c_c2"] * sg(X2d))
    f_T = ((F1 - F2) - (p["c_c1"] * sg(X1d) - p["c_c2"] * sg(X2d))) * Lb / 2
    assert sp.simplify(m.Q_ext[0].subs(at0) - f_X) == 0  # G(15)
    assert sp.simplify(m.Q_ext[1].subs(at0) - f_T) == 0


def test_garcia_in_yuan_coordinates_is_the_same_model(eom_guided, eom_garcia):
    """The plant's Garcia model (Yuan coordinates) equals A^T (native equations) under
    X = y_N, Theta = -theta, Y = x_m and the parameter/input mapping of docs/models.md section 2."""
    my, mg = eom_guided.model, eom_garcia.model
    py, pg = my.params, mg.params
    coords = {mg.q[0]: my.q[1], mg.q[1]: -my.q[2], mg.q[2]: my.q[0],
              mg.qd[0]: my.qd[1], mg.qd[1]: -my.qd[2], mg.qd[2]: my.qd[0],
              mg.u[0]: my.u[1], mg.u[1]: my.u[2], mg.u[2]: my.u[0]}
    params = {py["Me"]: pg["m_h"], py["M1"]: pg["m_1"], py["M2"]: pg["m_2"], py["Mn"]: pg["m_b"],
              py["I_N"]: pg["J_b"], py["J_h"]: pg["J_h"], py["L"]: pg["L_b"] / 2,
              py["d"]: pg["d"], py["b_x"]: pg["c_y"], py["b_y1"]: pg["c_g1"],
              py["b_y2"]: pg["c_g2"], py["c_theta"]: pg["c_b1"] + pg["c_b2"],
              py["k_r"]: (pg["k_b1"] + pg["k_b2"]) / 2, py["k_s"]: 0, py["k_x"]: 1,
              py["k_y"]: 1, py["f_cx"]: pg["c_cy"], py["f_c1"]: pg["c_c1"],
              py["f_c2"]: pg["c_c2"]}
    A = sp.Matrix([[0, 1, 0], [0, 0, -1], [1, 0, 0]])  # q_garcia = A q_yuan
    qdd = sp.Matrix(sp.symbols("a0 a1 a2"))
    res_y = (eom_guided.M * qdd + eom_guided.h - eom_guided.Q).subs(params)
    res_g = (eom_garcia.M * (A * qdd) + eom_garcia.h - eom_garcia.Q).subs(coords,
                                                                           simultaneous=True)
    diff = (res_y - A.T * res_g).applyfunc(lambda e: sp.simplify(sp.expand(e)))
    assert diff == sp.zeros(3, 1)


# ----------------------------------------------------------------------------- generated code


@pytest.mark.parametrize("drives", ["rigid", "guided"])
def test_generated_module_matches_fresh_sympy(drives, eom_rigid, eom_guided):
    eom = eom_rigid if drives == "rigid" else eom_guided
    m = eom.model
    v_s = sp.Symbol("v_s")
    rhs = [e.replace(pd.sgn, lambda a: sp.tanh(a / v_s)) for e in eom.rhs()]
    syms = [*m.q, *m.qd, *m.u, *(m.params[n] for n in pd.PARAM_NAMES), v_s]
    f_M = sp.lambdify(syms, eom.M.tolist(), "math")
    f_r = sp.lambdify(syms, rhs, "math")
    rng = np.random.default_rng(1)
    assert plant_generated.PARAM_NAMES == pd.PARAM_NAMES
    for _ in range(5):
        state = rng.normal(size=6) * [0.3, 0.5, 0.05, 0.5, 0.5, 1.0]
        u = rng.normal(size=3) * 5
        par = rng.uniform(0.5, 3.0, size=len(pd.PARAM_NAMES))
        vs = 0.01
        fns = getattr(plant_generated, f"make_{drives}")(*par, vs)
        args = [*state, *u, *par, vs]
        Mn = np.array(f_M(*args), dtype=float)
        expected = np.linalg.solve(Mn, np.array(f_r(*args), dtype=float))
        got = np.array(fns["accelerations"](*state, *u))
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)
        m00, m01, m02, m11, m12, m22 = fns["mass_matrix"](*state[:3])
        np.testing.assert_allclose(
            [[m00, m01, m02], [m01, m11, m12], [m02, m12, m22]], Mn, rtol=1e-12)


# ----------------------------------------------------------------------------- anti-resonance


def _y15_zero_hz(cp, x_bar: float) -> float:
    """|zero| of Y(15)'s numerator (J + L^2 Mt) s^2 + 4 L^2 b_y s + 2 k_r, in Hz."""
    return math.sqrt(2 * cp.kr / (cp.J(x_bar) + cp.L**2 * cp.Mt)) / (2 * math.pi)


def _lightly_damped_zero_hz(M, C, K, B, out_row, in_col) -> float:
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ C]])
    Bm = np.vstack([np.zeros((3, 3)), Minv @ B])[:, [in_col]]
    num, _ = sig.ss2tf(A, Bm, np.atleast_2d(out_row), np.zeros((1, 1)))
    z = np.roots(np.trim_zeros(num[0], "f"))
    z = z[np.abs(z.imag) > 1.0]
    assert len(z) == 2, z
    return float(np.abs(z[0]) / (2 * np.pi))


def test_Y15_anti_resonance_of_shipped_laser_set(laser):
    cp = laser.control_params()
    assert abs(_y15_zero_hz(cp, 0.0) - 47.0) < 0.5
    assert abs(_y15_zero_hz(cp, -0.66) - 45.0) < 0.5


def test_linearised_plant_with_Y_sec_III_simplifications_reproduces_Y15(laser):
    """Y sec. III drops M_e x_bar_m theta_dd, M_e x_bar_m y_N_dd and treats the head as
    decoupled; with those entries removed, the plant's i_1 -> y_1_dot zero is Y(15)'s."""
    plant = GantryPlant(laser, 1e-3)
    cp = laser.control_params()
    out = [0, 0, 0, 0, 1.0, -cp.L]  # y_1_dot = y_N_dot - L theta_dot at theta = 0
    for x_bar, target in ((0.0, 47.0), (-0.66, 45.0)):
        M, C, K, B = plant.linearise(x_bar)
        M = M.copy()
        M[1, 2] = M[2, 1] = 0.0  # M_e x_bar_m coupling (Y sec. III: "neglected")
        M[0, 2] = M[2, 0] = 0.0  # head reaction M_e d (lumped into F_dx, F_d2)
        f = _lightly_damped_zero_hz(M, C, K, B, out, 1)
        assert abs(f - _y15_zero_hz(cp, x_bar)) < 1e-6 * f
        assert abs(f - target) < 0.5


def test_full_linearised_zero_is_the_pinned_drive_frequency(laser):
    """The i_1 -> y_1_dot zero of the full linearised 3-DOF model is the frequency with drive 1
    held still: omega^2 = 2 k_r / (J - M_e d^2 + M_t L^2 + 2 L (M_e x_bar - M_d L)) (hand
    derivation in docs/models.md). At x_bar = 0 it is 47.2 Hz (within 0.5 Hz of Y's 47 Hz); at
    x_bar = -0.66 m it *rises* to 50.1 Hz because the head then sits near the pivot drive 1:
    Y(15)'s 45 Hz relies on dropping the M_e x_bar coupling."""
    plant = GantryPlant(laser, 1e-3)
    cp = laser.control_params()
    out = [0, 0, 0, 0, 1.0, -cp.L]
    for x_bar in (0.0, -0.66, -0.3, 0.4):
        M, C, K, B = plant.linearise(x_bar)
        f = _lightly_damped_zero_hz(M, C, K, B, out, 1)
        J_pin = cp.J(x_bar) - cp.Me * cp.d**2 + cp.Mt * cp.L**2 + 2 * cp.L * (
            cp.Me * x_bar - cp.Md * cp.L)
        f_pin = math.sqrt(2 * cp.kr / J_pin) / (2 * math.pi)
        assert abs(f - f_pin) < 0.02, (x_bar, f, f_pin)
    M, C, K, B = plant.linearise(0.0)
    assert abs(_lightly_damped_zero_hz(M, C, K, B, out, 1) - 47.0) < 0.5


def test_frequency_response_of_the_linearised_plant(laser):
    plant = GantryPlant(laser, 1e-3)
    cp = laser.control_params()
    for x_bar, drive in ((0.0, 1), (-0.66, 1), (-0.66, 2)):
        fr = plant.frequency_response(x_bar, drive=drive)
        out = [0, 0, 0, 0, 1.0, (-1 if drive == 1 else 1) * cp.L]
        f_tf = _lightly_damped_zero_hz(*plant.linearise(x_bar), out, drive)
        assert fr.anti_resonance_hz == pytest.approx(f_tf, rel=1e-6)
        # the magnitude dips at the anti-resonance (400-point log grid: 1.3 % spacing)
        f_min = fr.freqs_hz[np.argmin(np.abs(fr.response))]
        assert f_min == pytest.approx(fr.anti_resonance_hz, rel=0.015)
        # low-frequency gain: steady velocity per current of the rigid body, k_y / (2 b_y)
        dc = plant.frequency_response(x_bar, [1e-5], drive).response[0]
        assert abs(dc) == pytest.approx(cp.ky / (cp.by1 + cp.by2), rel=1e-6)
    assert plant.frequency_response(0.0).resonance_hz == pytest.approx(80.45, abs=0.01)
    import matplotlib

    matplotlib.use("Agg")
    ax = plant.frequency_response(0.0).plot()
    assert len(ax.lines) == 2
    with pytest.raises(InputError):
        plant.frequency_response(0.0, drive=3)


def test_etel_rotation_frequency_matches_G28(etel):
    plant = GantryPlant(etel, 1e-3)
    g = etel.params
    for Y in (-0.2, -0.1, 0.0, 0.1, 0.2):
        M, _C, K, _B = plant.linearise(Y)
        # G(28) is the X-Theta block (payload axis held by its servo); Yuan order (y_N, theta)
        w2 = np.linalg.eigvals(np.linalg.solve(M[1:, 1:], K[1:, 1:])).real.max()
        Mt = g.m_1 + g.m_2 + g.m_b + g.m_h
        M12 = (g.m_1 - g.m_2) * g.L_b / 2 - g.m_h * Y
        M22 = g.J_b + g.J_h + (g.m_1 + g.m_2) * g.L_b**2 / 4 + g.m_h * g.d**2 + g.m_h * Y**2
        w2_g28 = (g.k_b1 + g.k_b2) / (M22 - M12**2 / Mt)
        assert w2 == pytest.approx(w2_g28, rel=1e-10)
        assert 4.5 < math.sqrt(w2) / (2 * math.pi) < 5.5  # ~5.1 Hz: G's joints are soft


# ----------------------------------------------------------------------------- linearisation


@pytest.mark.parametrize("name", ["yuan2019_laser", "etel_hgantry"])
@pytest.mark.parametrize("x_bar", [0.0, -0.15, 0.2])
def test_linearisation_equals_numerical_jacobian(name, x_bar):
    plant = GantryPlant(load_machine(name), 1e-3, PlantOptions(coulomb=False))
    M, C, K, B = plant.linearise(x_bar)
    Minv = np.linalg.inv(M)
    q0, qd0, u0 = np.array([x_bar, 0.3, 0.0]), np.zeros(3), np.zeros(3)
    J = np.zeros((3, 9))
    hs = [1e-7, 1e-7, 1e-8, 1e-6, 1e-6, 1e-7, 1e-3, 1e-3, 1e-3]
    for k in range(9):
        z = np.concatenate([q0, qd0, u0])
        zp, zm = z.copy(), z.copy()
        zp[k] += hs[k]
        zm[k] -= hs[k]
        ap = plant.accelerations(zp[:3], zp[3:6], zp[6:])
        am = plant.accelerations(zm[:3], zm[3:6], zm[6:])
        J[:, k] = (ap - am) / (2 * hs[k])
    lin = np.hstack([-Minv @ K, -Minv @ C, Minv @ B])
    scale = np.abs(lin).max(axis=0) + 1e-12
    assert np.all(np.abs(J - lin) <= 1e-5 * scale + 1e-9)
    # and the structure Y(11)-(12) predicts
    cp = plant.cp
    assert M[2, 2] == pytest.approx(cp.J(x_bar), rel=1e-12)
    assert M[1, 2] == pytest.approx(cp.Me * x_bar - cp.Md * cp.L, abs=1e-12)
    assert K[2, 2] == pytest.approx(2 * cp.kr, rel=1e-12)
    assert C[2, 2] == pytest.approx((cp.by1 + cp.by2) * cp.L**2 + cp.c_theta, rel=1e-12)
    np.testing.assert_allclose(B, [[cp.kx, 0, 0], [0, cp.ky, cp.ky],
                                   [0, -cp.ky * cp.L, cp.ky * cp.L]], rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------- energy


def test_energy_conserved_without_friction_at_rk4_rate():
    """Frictionless, unforced: energy drift comes from RK4 only. For an oscillation of
    frequency w, RK4 loses |R(i w h)|^2 - 1 ~ -(w h)^6 / 72 per step, i.e. O(h^5) over a
    fixed time, so halving the substep must cut the drift by about 32."""
    m = _modified("yuan2019_laser", ["b_x", "b_y"])
    q0, qd0 = (0.3, 0.1, 0.01), (0.5, -0.3, 1.0)
    drift = {}
    for n in (2, 4):
        p = GantryPlant(m, 1e-3, PlantOptions(substeps=n, quantise=False))
        p.reset(q0, qd0)
        E0 = p.energy(q0, qd0)
        for _ in range(500):
            p.step((0.0, 0.0, 0.0))
        drift[n] = (p.energy(p.q, p.qd) - E0) / E0
    # (w h)^6 / 72 * steps with w = 505 rad/s (stiffest mode): 2.3e-3 at 2 substeps
    assert abs(drift[2]) < 3e-3
    assert 20 < drift[2] / drift[4] < 45
    me = _modified("etel_hgantry", ["c_g1", "c_g2", "c_y", "c_b1", "c_b2", "c_c1", "c_c2",
                                    "c_cy"])
    p = GantryPlant(me, 1e-3, PlantOptions(substeps=2, quantise=False))
    q0, qd0 = (0.1, 0.1, 0.05), (0.5, -0.3, 1.0)
    p.reset(q0, qd0)
    E0 = p.energy(q0, qd0)
    for _ in range(500):
        p.step((0.0, 0.0, 0.0))
    assert abs(p.energy(p.q, p.qd) - E0) < 1e-8 * E0  # w = 32 rad/s: (w h)^6 is tiny


@pytest.mark.parametrize("name", ["yuan2019_laser", "etel_hgantry"])
def test_energy_balance_with_inputs_and_friction(name):
    """Work of the inputs = Delta E + dissipation, with both powers computed independently of
    the plant from the exact drive velocities (trapezoidal rule over 1e-4 s samples)."""
    m = load_machine(name)
    cp = m.control_params()
    Ts = 1e-4
    p = GantryPlant(m, Ts, PlantOptions(substeps=1, quantise=False, saturate=False))
    p.reset((0.1, 0.0, 0.0))
    vs = p.options.coulomb_v_scale_mps

    def powers(s, u):
        _x, _y, th, xd, yd, thd = s
        v1 = yd - cp.L * math.cos(th) * thd
        v2 = yd + cp.L * math.cos(th) * thd
        p_in = cp.kx * u[0] * xd + cp.ky * (u[1] * v1 + u[2] * v2)
        p_d = (cp.bx * xd**2 + cp.by1 * v1**2 + cp.by2 * v2**2 + cp.c_theta * thd**2
               + cp.coulomb_x * xd * math.tanh(xd / vs) + cp.coulomb_y1 * v1 * math.tanh(v1 / vs)
               + cp.coulomb_y2 * v2 * math.tanh(v2 / vs))
        return p_in, p_d

    E0 = p.energy(p.q, p.qd)
    W = Dis = 0.0
    for k in range(2000):
        t = k * Ts
        u = (0.5 * cp.ix_max * math.sin(2 * math.pi * 7 * t),
             0.5 * cp.iy_max * math.sin(2 * math.pi * 11 * t),
             0.3 * cp.iy_max * math.cos(2 * math.pi * 5 * t))
        a = powers(p.state, u)
        p.step(u)
        b = powers(p.state, u)
        W += 0.5 * Ts * (a[0] + b[0])
        Dis += 0.5 * Ts * (a[1] + b[1])
    dE = p.energy(p.q, p.qd) - E0
    assert Dis > 0.1 * W and dE > 0.1 * W  # a balance that is not trivially one-sided
    assert abs(W - Dis - dE) < 2e-5 * W


@pytest.mark.parametrize("name", ["yuan2019_laser", "etel_hgantry"])
def test_power_identity_at_random_states(name):
    """dE/dt along the flow equals q_dot^T Q (Q from generalised_forces) at arbitrary states,
    including large angles: checks the Coriolis terms against the energy, away from the
    linearisation point. M(q) must be symmetric positive definite."""
    plant = GantryPlant(load_machine(name), 1e-3)
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = rng.normal(size=3) * [0.3, 0.5, 0.2]
        qd = rng.normal(size=3) * [1.0, 1.0, 2.0]
        u = rng.normal(size=3) * 5
        M = plant.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=0)
        assert np.linalg.eigvalsh(M).min() > 0
        qdd = plant.accelerations(q, qd, u)
        eps = 1e-6
        dE = (plant.energy(q + eps * qd, qd + eps * qdd)
              - plant.energy(q - eps * qd, qd - eps * qdd)) / (2 * eps)
        power = float(qd @ plant.generalised_forces(q, qd, u))
        pot = plant._fns["potential"]
        dP = (pot(*(q + eps * qd)) - pot(*(q - eps * qd))) / (2 * eps)
        # the kinetic and potential powers cancel in large part (k_r is 7e6 N m/rad): scale by
        # their magnitudes, so the bound stays relative to what is being differenced
        scale = float(np.abs(qd) @ np.abs(M) @ np.abs(qdd)) + abs(dP) + abs(power)
        assert abs(dE - power) < 1e-7 * scale + 1e-6, (dE, power, scale)


def test_etel_steady_state_under_equal_drive_forces(etel):
    """Equal forces F on both actuators: at steady state the force balance gives
    2F = c_c1 + c_c2 + (c_g1 + c_g2) V and the torque balance (virtual work about theta) gives
    2 k_r theta = L [(c_c1 - c_c2) + (c_g1 - c_g2) V] (hand derivation): drive 2, with more
    friction, lags, so y_2 < y_1 and theta < 0 in Yuan's convention."""
    g = etel.params
    F = 30.0
    V = (2 * F - g.c_c1 - g.c_c2) / (g.c_g1 + g.c_g2)
    L = g.L_b / 2
    theta = L * ((g.c_c1 - g.c_c2) + (g.c_g1 - g.c_g2) * V) / (g.k_b1 + g.k_b2)
    p = GantryPlant(etel, 1e-3, PlantOptions(quantise=False))
    p.reset((0.1, 0.0, 0.0))
    for _ in range(12000):  # 7.7 time constants M_t / (c_g1 + c_g2) = 1.55 s
        p.step((0.0, F, F))
    assert p.qd[1] == pytest.approx(V, rel=1e-3)
    # tanh(V / v_s) = 1 to machine precision here; theta follows V
    assert p.q[2] == pytest.approx(theta, rel=2e-3)
    assert abs(p.qd[2]) < 1e-6 and abs(p.qd[0]) < 1e-6


# ----------------------------------------------------------------------------- kinematics


def test_end_effector_and_encoders_follow_exact_kinematics(laser):
    p = GantryPlant(laser, 1e-3, PlantOptions(quantise=False))
    q = (0.3, -0.2, 0.02)
    p.reset(q)
    xe, ye = p.end_effector()
    c, s = math.cos(q[2]), math.sin(q[2])
    R = np.array([[c, -s], [s, c]])
    expected = np.array([0.0, q[1]]) + R @ np.array([q[0], -laser.params.d])
    np.testing.assert_allclose((xe, ye), expected, atol=1e-15)
    meas = p.measure()
    # drive carriages at -/+L along the beam: y = y_N + R (-/+L, 0)
    assert meas.y_1 == pytest.approx(q[1] - laser.params.L * s, abs=1e-15)
    assert meas.y_2 == pytest.approx(q[1] + laser.params.L * s, abs=1e-15)
    assert meas.x_m == q[0]


def test_coordinate_and_input_conversions_roundtrip(etel):
    q, qd = np.array([0.1, -0.05, 0.003]), np.array([0.2, 0.4, -0.01])
    qg, qgd = garcia_from_yuan(q, qd)
    X1 = qg[0] + math.sin(qg[1]) * etel.params.L_b / 2
    X2 = qg[0] - math.sin(qg[1]) * etel.params.L_b / 2
    L = etel.params.L_b / 2
    assert X1 == pytest.approx(q[1] - L * math.sin(q[2]))  # Garcia's X1 is Yuan's y_1
    assert X2 == pytest.approx(q[1] + L * math.sin(q[2]))
    q2, qd2 = yuan_from_garcia(qg, qgd)
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(qd2, qd)
    u = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(yuan_inputs_from_garcia(garcia_inputs_from_yuan(u)), u)


def test_garcia_plant_reproduces_native_equations(etel, eom_garcia):
    """The plant (Yuan coordinates) against Garcia's native equations solved numerically."""
    m = eom_garcia.model
    g = etel.params
    vals = {m.params[k]: getattr(g, k) for k in m.params}
    v_s = 1e-3
    rhs = (eom_garcia.Q - eom_garcia.h).subs(vals).replace(pd.sgn,
                                                            lambda a: sp.tanh(a / v_s))
    f_M = sp.lambdify([*m.q], eom_garcia.M.subs(vals), "numpy")
    f_r = sp.lambdify([*m.q, *m.qd, *m.u], rhs, "numpy")
    plant = GantryPlant(etel, 1e-3, PlantOptions(coulomb_v_scale_mps=v_s))
    assert plant.options.coulomb_v_scale_mps == v_s
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.normal(size=3) * [0.1, 0.1, 0.01]
        qd = rng.normal(size=3) * [0.5, 0.5, 0.05]
        u = rng.normal(size=3) * 50
        qg, qgd = garcia_from_yuan(q, qd)
        ug = garcia_inputs_from_yuan(u)
        a_g = np.linalg.solve(np.array(f_M(*qg), dtype=float),
                              np.array(f_r(*qg, *qgd, *ug), dtype=float).ravel())
        a_y = plant.accelerations(q, qd, u)
        np.testing.assert_allclose(yuan_from_garcia(a_g), a_y, rtol=1e-9, atol=1e-9)


# ----------------------------------------------------------------------------- options


def test_saturation_clips_inputs(laser):
    p = GantryPlant(laser, 1e-3)
    p.step((25.0, -30.0, 4.0))
    np.testing.assert_array_equal(p.applied_input(), [10.0, -10.0, 4.0])
    p2 = GantryPlant(laser, 1e-3, PlantOptions(saturate=False))
    p2.step((25.0, -30.0, 4.0))
    np.testing.assert_array_equal(p2.applied_input(), [25.0, -30.0, 4.0])
    assert not np.allclose(p.state, p2.state)


def test_quantisation_rounds_to_encoder_step(laser):
    enc = laser.params.encoder
    p = GantryPlant(laser, 1e-3)
    p.reset((0.123456789, 0.0, 1.234e-6))
    for _ in range(20):
        meas = p.step((3.0, 2.0, -1.0))
        for v, t in ((meas.x_m, meas.x_m_true), (meas.y_1, meas.y_1_true),
                     (meas.y_2, meas.y_2_true)):
            assert abs(v - t) <= enc / 2 * (1 + 1e-9)
            assert abs(v / enc - round(v / enc)) < 1e-6
    assert meas.x_m != meas.x_m_true


def test_delay_shifts_response_by_exactly_k_samples(etel):
    k = 3
    rng = np.random.default_rng(0)
    us = rng.uniform(-100, 100, size=(40, 3))
    p0 = GantryPlant(etel, 1e-3)
    pk = GantryPlant(etel, 1e-3, PlantOptions(input_delay_steps=k))
    hist0, histk = [], []
    for n in range(40 + k):
        u = us[n] if n < 40 else np.zeros(3)
        if n < 40:
            p0.step(u)
            hist0.append(p0.state)
        pk.step(u)
        histk.append(pk.state)
        if n < k:
            np.testing.assert_array_equal(pk.applied_input(), np.zeros(3))
    for n in range(40):
        np.testing.assert_array_equal(histk[n + k], hist0[n])


def test_a_fractional_delay_holds_the_previous_input_for_that_part_of_the_sample(laser):
    """Delay 0.3: the first 0.3 Ts of each sample still run on the previous input. Checked
    against two undelayed plants whose samples are the two pieces (0.3 Ts on the old input,
    then 0.7 Ts on the new), composed through the public API only."""
    f, Ts = 0.3, 1e-3
    rng = np.random.default_rng(1)
    us = rng.uniform(-5.0, 5.0, size=(12, 3))
    opts = PlantOptions(saturate=False, substeps=10)
    pf = GantryPlant(laser, Ts, dataclasses.replace(opts, input_delay_fraction=f))
    first = GantryPlant(laser, f * Ts, dataclasses.replace(opts, substeps=3))
    rest = GantryPlant(laser, (1 - f) * Ts, dataclasses.replace(opts, substeps=7))
    state, prev = np.zeros(6), np.zeros(3)
    for u in us:
        pf.step(u)
        first.reset(state[:3], state[3:])
        first.step(prev)
        rest.reset(first.state[:3], first.state[3:])
        rest.step(u)
        state, prev = rest.state, u
        np.testing.assert_allclose(pf.state, state, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(pf.applied_input(), u)
    # and it is a delay: the response lies between no delay and a whole sample of it
    p0 = GantryPlant(laser, Ts, opts)
    p1 = GantryPlant(laser, Ts, dataclasses.replace(opts, input_delay_steps=1))
    pf.reset((0.0, 0.0, 0.0))
    for p in (p0, p1, pf):
        p.step((5.0, 5.0, 5.0))
    assert p1.state[4] == 0.0 < pf.state[4] < p0.state[4]
    assert pf.state[4] == pytest.approx((1 - f) * p0.state[4], rel=0.01)


def test_noise_has_stated_std(laser):
    sd = 2e-6
    p = GantryPlant(laser, 1e-3, PlantOptions(quantise=False, noise_std_m=sd, seed=7))
    p.reset((0.1, 0.2, 0.0))
    r = np.array([[m.x_m - m.x_m_true, m.y_1 - m.y_1_true, m.y_2 - m.y_2_true]
                  for m in (p.measure() for _ in range(20000))])
    # std of a sample std ~ sd / sqrt(2N) = 0.5 %: 3 % is six of those
    np.testing.assert_allclose(r.std(axis=0), sd, rtol=0.03)
    assert np.all(np.abs(r.mean(axis=0)) < 5 * sd / math.sqrt(20000))
    assert abs(np.corrcoef(r.T)[0, 1]) < 0.05


def test_bad_options_and_inputs_raise_input_error(laser, etel):
    with pytest.raises(InputError) as e:
        PlantOptions(substeps=0)
    assert e.value.field == "options.substeps"
    with pytest.raises(InputError) as e:
        PlantOptions(noise_std_m=-1.0)
    assert e.value.field == "options.noise_std_m"
    with pytest.raises(InputError) as e:
        PlantOptions(input_delay_steps=1.5)
    assert e.value.field == "options.input_delay_steps"
    for bad in (1.0, -0.1, float("nan")):
        with pytest.raises(InputError) as e:
            PlantOptions(input_delay_fraction=bad)
        assert e.value.field == "options.input_delay_fraction"
    with pytest.raises(InputError) as e:
        GantryPlant(laser, 0.0)
    assert e.value.field == "Ts"
    p = GantryPlant(laser, 1e-3)
    with pytest.raises(InputError) as e:
        p.step((1.0, float("nan"), 0.0))
    assert e.value.field == "u"
    with pytest.raises(InputError) as e:
        p.reset((1.0, 2.0))
    assert e.value.field == "q0"
    # a Coulomb regularisation too steep for the step: RK4 would blow up, so it is refused
    with pytest.raises(InputError) as e:
        GantryPlant(etel, 1e-3, PlantOptions(substeps=1, coulomb_v_scale_mps=1e-5))
    assert e.value.field == "options.substeps"


def test_automatic_substeps_follow_the_stiffest_mode(laser, etel):
    from mpc_gantry.machine.plant import AUTO_SUBSTEP_RATE

    for m in (laser, etel):
        p = GantryPlant(m, 1e-3)
        n = p.substeps
        assert n >= 2 and 1e-3 / n * p.max_rate <= AUTO_SUBSTEP_RATE
        assert n == 2 or 1e-3 / (n - 1) * p.max_rate > AUTO_SUBSTEP_RATE
    # the laser cutter's stiffest mode is the ~80 Hz rotation with the head free
    assert GantryPlant(laser, 1e-3).max_rate == pytest.approx(2 * math.pi * 80.45, rel=1e-3)
    # Coulomb slope f_c / v_s dominates the ETEL gantry and scales with 1 / v_s
    p1 = GantryPlant(etel, 1e-3, PlantOptions(coulomb_v_scale_mps=1e-3))
    p3 = GantryPlant(etel, 1e-3, PlantOptions(coulomb_v_scale_mps=3e-3))
    assert 2.5 < p1.max_rate / p3.max_rate < 3.0
    assert p1.substeps > p3.substeps


def test_plant_parameters_map_to_control_params(laser, etel):
    for m in (laser, etel):
        pp, cp = plant_parameters(m), m.control_params()
        assert pp["M1"] + pp["M2"] + pp["Me"] + pp["Mn"] == pytest.approx(cp.Mt)
        J0 = (pp["M1"] + pp["M2"]) * pp["L"] ** 2 + pp["I_N"] + pp["J_h"] + pp["Me"] * pp["d"] ** 2
        assert J0 == pytest.approx(cp.J0, rel=1e-14)
        assert pp["k_r"] == cp.kr and pp["L"] == cp.L
