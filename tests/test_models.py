"""Control-oriented models: linearisation, ZOH discretisation, reduced coordinates, bank."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete

from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import load_machine
from mpc_gantry.machine.plant import GantryPlant, PlantOptions
from mpc_gantry.models.disturbance import residual_set
from mpc_gantry.models.lti import (
    MM_S,
    UM,
    SegmentGrid,
    SwitchedBank,
    beam_continuous,
    beam_state,
    build_beam_model,
    build_head_model,
    head_state,
    linearised_matrices,
)

MACHINES = ["yuan2019_laser", "etel_hgantry"]


@pytest.fixture(params=MACHINES)
def machine(request):
    return load_machine(request.param)


def test_linearisation_equals_plant_linearisation(machine):
    cp = machine.control_params()
    plant = GantryPlant(machine, 1e-3)
    for x in (-0.05, 0.0, 0.033):
        got = linearised_matrices(cp, x)
        ref = plant.linearise(x)
        for a, b in zip(got, ref, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_linearisation_matches_numerical_jacobian_of_plant(machine):
    """M, C, K, B of the per-axis models reproduce the plant's accelerations near rest."""
    cp = machine.control_params()
    plant = GantryPlant(machine, 1e-3, PlantOptions(coulomb=False))
    x0 = 0.02
    M, C, K, B = linearised_matrices(cp, x0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        dq = rng.normal(size=3) * np.array([0, 1e-4, 1e-6])  # x_m fixed at x0, small theta
        dqd = rng.normal(size=3) * 1e-4
        u = rng.normal(size=3)
        q = np.array([x0, 0.0, 0.0]) + dq
        acc = np.asarray(plant.accelerations(q, dqd, u))
        acc_lin = np.linalg.solve(M, B @ u - C @ dqd - K @ dq)
        # Coulomb friction is not in the linear model; the plant's is switched off here
        np.testing.assert_allclose(acc, acc_lin, rtol=1e-3, atol=1e-6)


def test_head_zoh_matches_cont2discrete_and_fine_simulation(machine):
    cp = machine.control_params()
    Ts = 1e-3
    m = build_head_model(cp, Ts)
    Ad, Bd, *_ = cont2discrete((m.Ac, m.Bc, np.eye(2), np.zeros((2, 1))), Ts, method="zoh")
    s = m.plant_scale
    np.testing.assert_allclose(np.diag(1 / s) @ Ad @ np.diag(s), m.Ad, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.diag(1 / s) @ Bd, m.Bd, rtol=1e-12)
    # fine-step simulation of the continuous model
    x0 = np.array([0.01, 0.2])
    u = 3.0
    sol = solve_ivp(lambda t, x: m.Ac @ x + m.Bc[:, 0] * u, (0, Ts), x0, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(sol.y[:, -1] / s, m.Ad @ (x0 / s) + m.Bd[:, 0] * u, rtol=1e-9)


def test_beam_zoh_matches_cont2discrete_and_fine_simulation(machine):
    cp = machine.control_params()
    Ts = 1e-3
    x_bar = 0.03
    m = build_beam_model(cp, x_bar, Ts)
    B_all = np.hstack([m.Bc, m.Bc_known])
    Ad, Bd, *_ = cont2discrete((m.Ac, B_all, np.eye(4), np.zeros((4, 3))), Ts, method="zoh")
    s = m.plant_scale
    np.testing.assert_allclose(np.diag(1 / s) @ Ad @ np.diag(s), m.Ad, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.diag(1 / s) @ Bd[:, :2], m.Bd, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(np.diag(1 / s) @ Bd[:, 2:], m.Bd_known, rtol=1e-10, atol=1e-14)
    xi0 = np.array([0.1, 0.3, 2e-5, 1e-3])
    u = np.array([2.0, -1.0]) * (1 if machine.kind == "yuan" else 50)
    f = 40.0
    rhs = lambda t, x: m.Ac @ x + m.Bc @ u + m.Bc_known[:, 0] * f  # noqa: E731
    sol = solve_ivp(rhs, (0, Ts), xi0, method="DOP853", rtol=1e-12, atol=1e-16)
    pred = m.Ad @ (xi0 / s) + m.Bd @ u + m.Bd_known[:, 0] * f
    np.testing.assert_allclose(sol.y[:, -1] / s, pred, rtol=1e-8, atol=1e-9)


def test_block_elimination_reproduces_full_linear_model(machine):
    """Head model (disturbance -d*theta_ddot) + beam model (known head force) = 3-DOF linear model.

    Simulate the coupled linearised 3-DOF system; feed the per-axis models the coupling signals it
    produces; they must reproduce its trajectories exactly (up to integration accuracy).
    """
    cp = machine.control_params()
    x_bar = 0.04
    M, C, K, B = linearised_matrices(cp, x_bar)
    Minv = np.linalg.inv(M)
    u = np.array([2.0, 1.0, -0.5]) * (1 if machine.kind == "yuan" else 40)

    def full(t, s):
        q, qd = s[:3], s[3:]
        return np.concatenate([qd, Minv @ (B @ u - C @ qd - K @ q)])

    s0 = np.array([0.0, 0.0, 1e-5, 0.1, 0.2, 1e-3])
    T = 2e-3
    sol = solve_ivp(full, (0, T), s0, method="DOP853", rtol=1e-12, atol=1e-15, dense_output=True)
    Ac, Bc, Bk, _ = beam_continuous(cp, x_bar)

    def beam(t, x):
        st = sol.sol(t)
        f_x = cp.kx * u[0] - cp.bx * st[3]  # the head force, as known input
        return Ac @ x + Bc @ u[1:] + Bk[:, 0] * f_x

    xi0 = np.array([s0[1], s0[4], s0[2], s0[5]])
    sb = solve_ivp(beam, (0, T), xi0, method="DOP853", rtol=1e-12, atol=1e-15)
    end = sol.y[:, -1]
    np.testing.assert_allclose(sb.y[:, -1], [end[1], end[4], end[2], end[5]], rtol=1e-7, atol=1e-12)
    # head: x_ddot = -(bx/Me) xdot + (kx/Me) ix - d theta_ddot
    acc = full(0.0, s0)[3:]
    head_acc = -(cp.bx / cp.Me) * s0[3] + (cp.kx / cp.Me) * u[0] - cp.d * acc[2]
    assert head_acc == pytest.approx(acc[0], rel=1e-10)


def test_reduced_coordinates_are_consistent_with_plant_part(machine):
    """z+ from (F, G, E_a, E_w) equals the reduced state built from the stepped plant part."""
    cp = machine.control_params()
    Ts = 1e-3
    rng = np.random.default_rng(1)
    hm = build_head_model(cp, Ts)
    for _ in range(10):
        xd, vd, a = rng.normal() * 0.01, rng.normal() * 0.3, rng.normal() * 3
        xm, xdm, ix = xd - 1e-5, vd + 0.01, rng.normal()
        r = rng.normal(size=2)  # residual, scaled
        z = head_state(xd, vd, xm, xdm)
        xi1 = hm.Ad @ (np.array([xm, xdm]) / hm.plant_scale) + hm.Bd[:, 0] * ix + r
        xi1_si = xi1 * hm.plant_scale
        z1 = head_state(xd + Ts * vd, vd + Ts * a, xi1_si[0], xi1_si[1])
        np.testing.assert_allclose(hm.F @ z + hm.G[:, 0] * ix + hm.E_a[:, 0] * a + hm.E_w @ r, z1,
                                   rtol=1e-9, atol=1e-7)
    bm = build_beam_model(cp, -0.02, Ts)
    for _ in range(10):
        yd, vd, a, f = rng.normal() * 0.1, rng.normal() * 0.3, rng.normal() * 3, rng.normal() * 50
        xi = np.array([yd + cp.d - 2e-5, vd - 0.01, 3e-5, 2e-3])
        u = rng.normal(size=2)
        r = rng.normal(size=4)
        z = beam_state(yd, vd, xi[0], xi[1], xi[2], xi[3], cp.d)
        xi1 = bm.Ad @ (xi / bm.plant_scale) + bm.Bd @ u + bm.Bd_known[:, 0] * f + r
        x1 = xi1 * bm.plant_scale
        z1 = beam_state(yd + Ts * vd, vd + Ts * a, x1[0], x1[1], x1[2], x1[3], cp.d)
        pred = bm.F @ z + bm.G @ u + bm.E_a @ np.array([a, f]) + bm.E_w @ r
        np.testing.assert_allclose(pred, z1, rtol=1e-9, atol=1e-7)


def test_units_of_head_model_by_hand():
    m = load_machine("yuan2019_laser").control_params()
    hm = build_head_model(m, 1e-3)
    # one amp for one sample: velocity gain kx/Me * T [m/s] in mm/s, position ~ T^2/2 kx/Me in um
    assert hm.Bd[1, 0] == pytest.approx(m.kx / m.Me * 1e-3 / MM_S, rel=2e-3)
    assert hm.Bd[0, 0] == pytest.approx(m.kx / m.Me * 0.5e-6 / UM, rel=2e-3)
    assert hm.E_a[2, 0] == pytest.approx(1.0)  # 1 m/s^2 for 1 ms = 1 mm/s


def test_residual_set_contains_sampled_intra_sample_disturbances(machine):
    """Residuals of random piecewise disturbances within the box lie in the polytope, and the
    polytope is not vacuous: a constant worst-case disturbance uses most of it."""
    cp = machine.control_params()
    bm = build_beam_model(cp, 0.01, 1e-3)
    wb = np.array([20.0, 10.0])
    res = residual_set(bm, wb)
    rng = np.random.default_rng(2)
    Ts = bm.Ts
    for _ in range(30):
        knots = rng.uniform(-1, 1, size=(5, 2)) * wb

        def rhs(t, x, knots=knots):
            w = knots[min(int(t / Ts * 5), 4)]
            return bm.Ac @ x + bm.Bc_w @ w

        sol = solve_ivp(rhs, (0, Ts), np.zeros(4), max_step=Ts / 50, rtol=1e-10, atol=1e-16)
        r = sol.y[:, -1] / bm.plant_scale
        assert res.utilisation(r) <= 1.0 + 1e-9
    r_const = bm.Ed @ wb
    assert 0.9 < res.utilisation(r_const) <= 1.0 + 1e-9


def test_segment_grid():
    g = SegmentGrid(-0.055, 0.055, 23)
    assert g.centres.size == 23
    assert g.segment_of(-1.0) == 0 and g.segment_of(1.0) == 22
    assert g.segment_of(0.0) == 11
    for k, c in enumerate(g.centres):
        assert g.segment_of(c) == k
    with pytest.raises(InputError, match="segments.count"):
        SegmentGrid(0, 1, 0)
    with pytest.raises(InputError, match="segments.range"):
        SegmentGrid(1, 0, 3)


def test_bank_models_vary_with_head_position():
    cp = load_machine("yuan2019_laser").control_params()
    bank = SwitchedBank.build(cp, 1e-3)
    assert len(bank.beams) == 23
    # the coupling Me*x_bar_m moves the translation-rotation cross term monotonically
    cross = [b.Ac[1, 3] for b in bank.beams]
    assert np.all(np.diff(cross) != 0)
    s, m = bank.beam_for(0.05)
    assert m.x_bar_m == pytest.approx(bank.grid.centres[s])


def test_the_allocation_keeps_a_rounding_sized_room_so_the_summed_back_bound_stays_in_tolerance():
    # the budget's terms summed back in another order must not land a rounding above eps (the
    # ETEL case that did is tests/test_declared_uncertainty.py's), and the room must stay a
    # rounding's size
    from mpc_gantry.errors import NotCertifiableError
    from mpc_gantry.models.budget import ROUNDING_ROOM, allocate, certified_bounds

    rng = np.random.default_rng(1)
    for _ in range(2000):
        eps_x, eps_y = rng.uniform(2e-5, 2e-3, size=2)
        th = rng.uniform(1e-6, 1e-4)
        d, L, q, x_abs = rng.uniform(0.0, 0.3), rng.uniform(0.2, 1.0), 1e-7, rng.uniform(0, 0.7)
        intra = (rng.uniform(0, 1e-6), rng.uniform(0, 1e-6))
        try:
            a = allocate(eps_x, eps_y, th, d, L, q, x_abs, intra)
        except NotCertifiableError:
            continue  # a budget with no room for the sets
        b = certified_bounds(a.eps_x_set, th, a.eps_y_set, d, L, q, x_abs, intra)
        assert b.ex <= eps_x and b.ey <= eps_y
        # and the room is a rounding's size, not a margin
        assert eps_y - b.ey <= 2 * ROUNDING_ROOM * eps_y
