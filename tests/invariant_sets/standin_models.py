"""Gantry-sized stand-in problems for the invariant-set tests and benchmark.

Built here from continuous models with made-up but plausible numbers (laser-cutter-like masses,
Ts = 1 ms), discretised by exact zero-order hold for the plant and the Euler reference model of
DESIGN section 4, then scaled to micrometres / microradians and mm/s / mrad/s. These are stand-ins:
the real machine models live in ``mpc_gantry``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from invariant_sets import LinearSystem, Polytope

TS = 1e-3  # s


def _zoh(Ac: np.ndarray, Bc: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = Bc.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = Ac
    M[:n, n:] = Bc
    E = scipy.linalg.expm(M * ts)
    return E[:n, :n], E[:n, n:]


def head_axis(
    mass: float = 35.0,
    friction: float = 60.0,
    k_force: float = 60.0,
    i_max: float = 10.0,
    a_max: float = 5.0,
    w_max: float = 1.0,
    eps_um: float = 500.0,
    v_max_mm_s: float = 500.0,
    ts: float = TS,
) -> tuple[LinearSystem, Polytope, Polytope]:
    """Head axis ``ẍ = -(b/M) ẋ + (k/M) i + w``; ``z = (x_ref - x [µm], ẋ [mm/s], v_ref [mm/s])``.

    Input ``i`` [A] with ``|i| <= i_max``; known input ``a`` = reference acceleration [m/s²];
    disturbance ``w`` [m/s²] with ``|w| <= w_max``. Returns ``(system, S, C)`` with
    ``S = {|e| <= eps_um}`` and ``C = {|v_ref| <= v_max_mm_s}``.
    """
    # plant (x [m], v [m/s]) with inputs (i, w)
    Ac = np.array([[0.0, 1.0], [0.0, -friction / mass]])
    Bc = np.array([[0.0, 0.0], [k_force / mass, 1.0]])
    Phi, Gam = _zoh(Ac, Bc, ts)
    # SI error state (e, v, v_ref): e+ = e + ts v_ref - (x+ - x)
    F = np.array([
        [1.0, -Phi[0, 1], ts],
        [0.0, Phi[1, 1], 0.0],
        [0.0, 0.0, 1.0],
    ])
    G = np.array([[-Gam[0, 0]], [Gam[1, 0]], [0.0]])
    E_w = np.array([[-Gam[0, 1]], [Gam[1, 1]], [0.0]])
    E_a = np.array([[0.0], [0.0], [ts]])
    D = np.diag([1e6, 1e3, 1e3])  # m -> µm, m/s -> mm/s
    Di = np.linalg.inv(D)
    sys = LinearSystem(
        F=D @ F @ Di, G=D @ G, E_a=D @ E_a, a_max=[a_max], E_w=D @ E_w,
        W_A=[[1.0], [-1.0]], W_b=[w_max, w_max], U_A=[[1.0], [-1.0]], U_b=[i_max, i_max],
    )
    S = Polytope([[1.0, 0, 0], [-1.0, 0, 0]], [eps_um, eps_um])
    C = Polytope([[0, 0, 1.0], [0, 0, -1.0]], [v_max_mm_s, v_max_mm_s])
    return sys, S, C


def beam_axis(
    head_pos: float = 0.0,
    m_total: float = 185.0,
    j0: float = 56.0,
    m_head: float = 35.0,
    half_length: float = 0.75,
    k_rot: float = 6.98e6,
    b_y: float = 100.0,
    k_force: float = 100.0,
    i_max: float = 10.0,
    a_max: float = 3.0,
    w_force: float = 30.0,
    w_torque: float = 130.0,
    eps_um: float = 500.0,
    theta_max_urad: float = 2500.0,
    v_max_mm_s: float = 500.0,
    ts: float = TS,
) -> tuple[LinearSystem, Polytope, Polytope]:
    """Beam axes: translation ``y`` (mass ``m_total``) and rotation ``θ`` with a torsional spring.

    ``m ÿ = F1 + F2 - b ẏ + f_w``, ``J θ̈ = L (F2 - F1) - 2 k_r θ + τ_w`` with ``F_i = k i_i``,
    ``J = j0 + m_head·head_pos²``. State ``z = (y_ref - y [µm], θ [µrad], ẏ [mm/s], θ̇ [mrad/s],
    v_ref [mm/s])``, inputs ``(i1, i2)`` [A] in a box, known input ``a`` [m/s²], disturbance
    ``(f_w [N], τ_w [N·m])`` in a box. Returns ``(system, S, C)``.
    """
    J = j0 + m_head * head_pos**2
    # plant state (y, th, v, om), inputs (i1, i2, f_w, tau_w)
    Ac = np.array([
        [0, 0, 1, 0],
        [0, 0, 0, 1],
        [0, 0, -b_y / m_total, 0],
        [0, -2 * k_rot / J, 0, 0],
    ], dtype=float)
    Bc = np.array([
        [0, 0, 0, 0],
        [0, 0, 0, 0],
        [k_force / m_total, k_force / m_total, 1 / m_total, 0],
        [-half_length * k_force / J, half_length * k_force / J, 0, 1 / J],
    ])
    Phi, Gam = _zoh(Ac, Bc, ts)
    F = np.zeros((5, 5))
    # e+ = e + ts v_ref - (y+ - y)
    F[0, 0] = 1.0
    F[0, 1:4] = -Phi[0, 1:4]
    F[0, 4] = ts
    F[1:4, 1:4] = Phi[1:4, 1:4]
    F[4, 4] = 1.0
    G = np.zeros((5, 2))
    G[0] = -Gam[0, :2]
    G[1:4] = Gam[1:4, :2]
    E_w = np.zeros((5, 2))
    E_w[0] = -Gam[0, 2:]
    E_w[1:4] = Gam[1:4, 2:]
    E_a = np.zeros((5, 1))
    E_a[4, 0] = ts
    D = np.diag([1e6, 1e6, 1e3, 1e3, 1e3])  # m->µm, rad->µrad, m/s->mm/s, rad/s->mrad/s
    Di = np.linalg.inv(D)
    box2 = np.vstack([np.eye(2), -np.eye(2)])
    sys = LinearSystem(
        F=D @ F @ Di, G=D @ G, E_a=D @ E_a, a_max=[a_max], E_w=D @ E_w,
        W_A=box2, W_b=[w_force, w_torque, w_force, w_torque], U_A=box2, U_b=[i_max] * 4,
    )
    S = Polytope.from_box([-eps_um, -theta_max_urad, -np.inf, -np.inf, -np.inf],
                          [eps_um, theta_max_urad, np.inf, np.inf, np.inf])
    C = Polytope([[0, 0, 0, 0, 1.0], [0, 0, 0, 0, -1.0]], [v_max_mm_s, v_max_mm_s])
    return sys, S, C
