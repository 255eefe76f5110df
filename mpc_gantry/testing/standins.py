"""Stand-in axis problems with made-up gantry-sized numbers, for tests, benchmarks and examples.

These are not a machine model: the numbers are plausible for a laser cutter (masses, drive
constants, Ts = 1 ms) but belong to no machine, and the models are built here directly from
continuous equations, discretised by exact zero-order hold for the plant and the Euler reference
model (docs/theory.md §1-§2), then scaled to micrometres / microradians and mm/s / mrad/s. The
real machine models are :mod:`mpc_gantry.models`.

Two families, for the two layers that use them:

* for the set library (:mod:`invariant_sets`): :func:`head_axis` and :func:`beam_axis` return a
  :class:`~invariant_sets.LinearSystem` with the state constraint and the reference domain;
* for the MPC (:mod:`mpc_gantry.control`): :func:`head_standin` and :func:`beam_standin` return the
  matrices as a dict, and :class:`Problem` attaches a verified invariant set to one (the maximal
  positively invariant set of an LQR loop with a velocity feedforward, :func:`invariant_P`,
  checked by :func:`invariant_sets.verify_rci`), so that closed-loop checks rest on a set that is
  RCI for the stand-in, not on a guess.

MPC stand-ins, at Ts = 1 ms in scaled units (um, mm/s, A):

* head axis: x'' = -(b/M) x' + (k/M) i + w, M = 35 kg, b = 60 N s/m, k = 60 N/A, |i| <= 10 A,
  |w| <= 2 m/s^2, z = (x_ref - x [um], x' [mm/s], v_ref [mm/s]), a = reference acceleration
  (|a| <= 5 m/s^2);
* beam axes (translation + rotation with a torsional spring, Y(11)-(12) structure): M_t = 185 kg,
  J = 56 kg m^2 (+ M_e x_m^2), k_r = 7e6 N m/rad, b_y = 100 N s/m per drive, L = 0.75 m,
  k_y = 100 N/A, |i| <= 10 A per drive; z = (y_ref - y [um], theta [urad], y' [mm/s],
  theta' [mrad/s], v_ref [mm/s]), a = (reference acceleration [m/s^2], known head torque [N m]),
  W = |Fd1| <= 30 N, |Fd2| <= 50 N m.
"""

from __future__ import annotations

from typing import Any, TypeAlias

import cdd
import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_discrete_are
from scipy.optimize import linprog

from invariant_sets import LinearSystem, Polytope, VerificationResult, lqr_gain, verify_rci
from mpc_gantry.control.mpc import AxisMPC, PredictionModel
from mpc_gantry.control.settings import MPCSettings
from mpc_gantry.models.lti import zoh as lti_zoh

__all__ = [
    "TS",
    "Problem",
    "beam_axis",
    "beam_gains",
    "beam_standin",
    "head_axis",
    "head_gains",
    "head_standin",
    "invariant_P",
    "zoh",
]

FloatArray: TypeAlias = NDArray[np.float64]

TS = 1e-3  # s


def zoh(Ac: FloatArray, Bc: FloatArray, ts: float = TS) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation of ``x' = Ac x + Bc u``.

    Parameters
    ----------
    Ac : ndarray, shape (n, n)
        Continuous state matrix [1/s].
    Bc : ndarray, shape (n, m)
        Continuous input matrix.
    ts : float
        Sample time [s].

    Returns
    -------
    (Ad, Bd) : tuple of ndarray
    """
    return lti_zoh(Ac, Bc, ts)


# ---------------------------------------------------------------------------------------------
# For the set library: (system, S, C)
# ---------------------------------------------------------------------------------------------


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

    Parameters
    ----------
    mass : float
        Head mass M [kg].
    friction : float
        Viscous friction b [N s/m].
    k_force : float
        Force constant k [N/A].
    i_max : float
        Current limit [A].
    a_max : float
        Bound of the reference acceleration [m/s²].
    w_max : float
        Bound of the disturbance acceleration [m/s²].
    eps_um : float
        Position-error bound of S [µm].
    v_max_mm_s : float
        Reference-velocity bound of C [mm/s].
    ts : float
        Sample time [s].
    """
    # plant (x [m], v [m/s]) with inputs (i, w)
    Ac = np.array([[0.0, 1.0], [0.0, -friction / mass]])
    Bc = np.array([[0.0, 0.0], [k_force / mass, 1.0]])
    Phi, Gam = zoh(Ac, Bc, ts)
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

    Parameters
    ----------
    head_pos : float
        Head position along the beam [m].
    m_total : float
        Beam assembly mass [kg].
    j0 : float
        Beam inertia about its centre without the head [kg m²].
    m_head : float
        Head mass [kg].
    half_length : float
        Half the drive spacing L [m].
    k_rot : float
        Torsional stiffness per drive k_r [N m/rad].
    b_y : float
        Viscous friction of the translation [N s/m].
    k_force : float
        Force constant per drive [N/A].
    i_max : float
        Current limit per drive [A].
    a_max : float
        Bound of the reference acceleration [m/s²].
    w_force, w_torque : float
        Bounds of the disturbance force [N] and torque [N m].
    eps_um : float
        Position-error bound of S [µm].
    theta_max_urad : float
        Rotation bound of S [µrad].
    v_max_mm_s : float
        Reference-velocity bound of C [mm/s].
    ts : float
        Sample time [s].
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
    Phi, Gam = zoh(Ac, Bc, ts)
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


def head_gains(sys: LinearSystem) -> tuple[FloatArray, FloatArray]:
    """The head stand-in's witness: an LQR on its scaled coordinates (weights 1, 1e-2, 1e-2 on
    the state, 1e2 on the current; discounted by 0.999 for the reference speed's unit mode) and
    the feedforward ``i = M a / k`` = 35/60 A per m/s² of the default head.

    Parameters
    ----------
    sys : LinearSystem
        A head stand-in (:func:`head_axis`).

    Returns
    -------
    K, K_a : ndarray
        ``u = K z + K_a a`` [A per scaled unit, A s²/m].
    """
    K = lqr_gain(sys.F, sys.G, np.diag([1.0, 1e-2, 1e-2]), np.eye(1) * 1e2, discount=0.999)
    return K, np.array([[35.0 / 60.0]])


def beam_gains(sys: LinearSystem) -> tuple[FloatArray, FloatArray]:
    """The beam stand-in's witness: an LQR (weights 1, 1, 1e-2, 1e-2, 1e-2 on the state, 1e2 on
    each current; discounted by 0.999) and the feedforward 185/200 A per m/s² on each drive.

    Parameters
    ----------
    sys : LinearSystem
        A beam stand-in (:func:`beam_axis`).

    Returns
    -------
    K, K_a : ndarray
        ``u = K z + K_a a`` [A per scaled unit, A s²/m].
    """
    K = lqr_gain(sys.F, sys.G, np.diag([1.0, 1.0, 1e-2, 1e-2, 1e-2]), np.eye(2) * 1e2,
                 discount=0.999)
    return K, np.array([[185.0 / 200.0], [185.0 / 200.0]])


# ---------------------------------------------------------------------------------------------
# For the MPC: matrices as a dict, and a Problem with its verified set
# ---------------------------------------------------------------------------------------------


def head_standin() -> dict[str, Any]:
    """The head-axis MPC stand-in (see the module docstring): matrices, bounds and LQR weights.

    Returns
    -------
    dict
        ``F, G, E_a, E_w, W_A, W_b, H`` (scaled units), ``u_max`` [A], ``a_max`` [m/s^2],
        ``w_max``, ``v_max`` [mm/s], the error coordinates ``Phi`` and reference row ``c``, the
        error bounds ``xi_A, xi_b`` and the weights ``Qx, Ru`` of :func:`invariant_P`.
    """
    M, b, k = 35.0, 60.0, 60.0
    Ad, Bd = zoh(np.array([[0, 1], [0, -b / M]]), np.array([[0, 0], [k / M, 1.0]]))
    F = np.array([[1, -Ad[0, 1], TS], [0, Ad[1, 1], 0], [0, 0, 1]])
    G = np.array([[-Bd[0, 0]], [Bd[1, 0]], [0]])
    Ew = np.array([[-Bd[0, 1]], [Bd[1, 1]], [0]])
    Ea = np.array([[0], [0], [TS]])
    S = np.diag([1e6, 1e3, 1e3])
    Si = np.linalg.inv(S)
    return dict(
        F=S @ F @ Si, G=S @ G, E_a=S @ Ea, E_w=S @ Ew,
        W_A=np.array([[1.0], [-1.0]]), W_b=np.array([2.0, 2.0]),
        H=np.array([[1.0, 0, 0]]), u_max=np.array([10.0]), a_max=np.array([5.0]),
        w_max=np.array([2.0]), v_max=500.0,
        Phi=np.array([[1.0, 0, 0], [0, -1.0, 1.0]]), c=np.array([0, 0, 1.0]),
        xi_A=np.array([[1.0, 0], [-1.0, 0]]), xi_b=np.array([500.0, 500.0]),
        Qx=np.diag([1 / 500**2, 1 / 200**2]), Ru=np.eye(1) / 100,
    )  # fmt: skip


def beam_standin(xm: float = 0.0) -> dict[str, Any]:
    """The beam-axes MPC stand-in at head position ``xm`` [m] (keys as :func:`head_standin`).

    Parameters
    ----------
    xm : float
        Head position [m]; sets the inertia and the cost output ``H = (1, -xm, 0, 0, 0)``.
    """
    Mt, J0, kr, by, L, ky, Me = 185.0, 56.0, 7e6, 100.0, 0.75, 100.0, 35.0
    J = J0 + Me * xm**2
    Mi = np.linalg.inv(np.array([[Mt, Me * xm], [Me * xm, J]]))
    Ac = np.zeros((4, 4))
    Ac[0:2, 2:4] = np.eye(2)
    Ac[2:4, 0:2] = -Mi @ np.diag([0.0, 2 * kr])
    Ac[2:4, 2:4] = -Mi @ np.diag([2 * by, 2 * by * L**2])
    Bc = np.zeros((4, 5))
    Bc[2:4, 0:2] = Mi @ np.array([[ky, ky], [-ky * L, ky * L]])
    Bc[2:4, 2:4] = Mi
    Bc[2:4, 4] = Mi @ np.array([0.0, 1.0])
    Ad, Bd = zoh(Ac, Bc)  # plant state (y, theta, y', theta')
    F = np.zeros((5, 5))
    F[0, 0] = 1
    F[0, 1:4] = -Ad[0, 1:4]
    F[0, 4] = TS
    F[1:4, 1:4] = Ad[1:4, 1:4]
    F[4, 4] = 1
    G = np.zeros((5, 2))
    G[0], G[1:4] = -Bd[0, 0:2], Bd[1:4, 0:2]
    Ew = np.zeros((5, 2))
    Ew[0], Ew[1:4] = -Bd[0, 2:4], Bd[1:4, 2:4]
    Ea = np.zeros((5, 2))
    Ea[4, 0] = TS
    Ea[0, 1], Ea[1:4, 1] = -Bd[0, 4], Bd[1:4, 4]
    S = np.diag([1e6, 1e6, 1e3, 1e3, 1e3])
    Si = np.linalg.inv(S)
    Phi = np.zeros((4, 5))
    Phi[0, 0] = Phi[1, 1] = Phi[3, 3] = 1.0
    Phi[2, 2], Phi[2, 4] = -1.0, 1.0
    return dict(
        F=S @ F @ Si, G=S @ G, E_a=S @ Ea, E_w=S @ Ew,
        W_A=np.vstack([np.eye(2), -np.eye(2)]), W_b=np.array([30.0, 50, 30, 50]),
        H=np.array([[1.0, -xm, 0, 0, 0]]), u_max=np.array([10.0, 10.0]),
        a_max=np.array([5.0, 100.0]), w_max=np.array([30.0, 50.0]), v_max=500.0,
        Phi=Phi, c=np.array([0, 0, 0, 0, 1.0]),
        xi_A=np.vstack([np.eye(2, 4), -np.eye(2, 4)]), xi_b=np.full(4, 500.0),
        Qx=np.diag([1 / 500**2, 1e-4, 1 / 100**2, 1 / 100**2]), Ru=np.eye(2) * 1e-4,
    )  # fmt: skip


def _prune(A: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
    keep = np.ones(A.shape[0], bool)
    for i in range(A.shape[0]):
        keep[i] = False
        res = linprog(
            -A[i],
            A_ub=np.vstack([A[keep], A[i]]),
            b_ub=np.concatenate([b[keep], [b[i] + 1.0]]),
            bounds=[(None, None)] * A.shape[1],
            method="highs",
        )
        keep[i] = res.status != 0 or -res.fun > b[i] + 1e-9
    return keep


def invariant_P(mod: dict[str, Any]) -> tuple[FloatArray, FloatArray]:
    """O_inf of u = K xi + k_v v_ref on the error coordinates xi = Phi z (see module docstring).

    Parameters
    ----------
    mod : dict
        A stand-in from :func:`head_standin` or :func:`beam_standin`.

    Returns
    -------
    (A, b) : tuple of ndarray
        Irredundant rows of the set in the stand-in's state z (scaled units).
    """
    Tm = np.vstack([mod["Phi"], mod["c"]])
    Ah = Tm @ mod["F"] @ np.linalg.inv(Tm)
    nx = mod["Phi"].shape[0]
    Axx, Axv = Ah[:nx, :nx], Ah[:nx, nx]
    Gx = (Tm @ mod["G"])[:nx]
    kv = -np.linalg.lstsq(Gx, Axv, rcond=None)[0]
    X = solve_discrete_are(Axx, Gx, mod["Qx"], mod["Ru"])
    K = -np.linalg.solve(mod["Ru"] + Gx.T @ X @ Gx, Gx.T @ X @ Axx)
    Acl = Axx + Gx @ K
    D = np.hstack([(Axv + Gx @ kv)[:, None], (Tm @ mod["E_a"])[:nx], (Tm @ mod["E_w"])[:nx]])
    dhi = np.concatenate([[mod["v_max"]], mod["a_max"], mod["w_max"]])
    umax = mod["u_max"] - np.abs(kv) * mod["v_max"]
    Hc = np.vstack([mod["xi_A"], K, -K])
    hc = np.concatenate([mod["xi_b"], umax, umax])
    rows, rhs = [Hc], [hc]
    Ak = np.eye(nx)
    acc = np.zeros(Hc.shape[0])
    for _ in range(400):
        acc = acc + np.abs(Hc @ Ak @ D) @ dhi
        Ak = Acl @ Ak
        Rt, bt = Hc @ Ak, hc - acc
        A_all, b_all = np.vstack(rows), np.concatenate(rhs)
        if all(
            -linprog(-ri, A_ub=A_all, b_ub=b_all, bounds=[(None, None)] * nx, method="highs").fun
            <= bi - 1e-9
            for ri, bi in zip(Rt, bt, strict=True)
        ):
            break
        rows.append(Rt)
        rhs.append(bt)
    else:
        raise RuntimeError("stand-in set not finitely determined")
    A_all, b_all = np.vstack(rows), np.concatenate(rhs)
    keep = _prune(A_all, b_all)
    return A_all[keep] @ mod["Phi"], b_all[keep]


def _system(mod: dict[str, Any]) -> LinearSystem:
    m = mod["G"].shape[1]
    return LinearSystem(
        F=mod["F"], G=mod["G"], E_a=mod["E_a"], a_max=mod["a_max"], E_w=mod["E_w"],
        W_A=mod["W_A"], W_b=mod["W_b"], U_A=np.vstack([np.eye(m), -np.eye(m)]),
        U_b=np.concatenate([mod["u_max"], mod["u_max"]]),
    )  # fmt: skip


def _vertices(A: FloatArray, b: FloatArray) -> FloatArray:
    mat = cdd.matrix_from_array(np.hstack([b[:, None], -A]).tolist())
    mat.rep_type = cdd.RepType.INEQUALITY
    g = np.array(cdd.copy_generators(cdd.polyhedron_from_matrix(mat)).array)
    if not np.all(g[:, 0] == 1.0):
        raise RuntimeError("stand-in set is unbounded")
    V: FloatArray = g[:, 1:]
    return V


class Problem:
    """A stand-in axis with its verified set, for the MPC.

    Parameters
    ----------
    mod : dict
        A stand-in from :func:`head_standin` or :func:`beam_standin`.

    Attributes
    ----------
    A, b : ndarray
        The verified set P (scaled units); ``A_n, b_n`` its unit rows and ``h`` their box
        tightening ``|A_n E_w| w_max``, written independently of the controller.
    C, U : tuple of ndarray
        Reference domain ``|v_ref| <= v_max`` and input box ``|u| <= u_max``.
    model : PredictionModel
        The stand-in as the MPC predicts with it.
    verification : VerificationResult
        The independent verifier's verdict on ``C ∩ P``.
    V : ndarray
        Vertices of ``C ∩ P``.
    """

    def __init__(self, mod: dict[str, Any]):
        self.mod = mod
        self.A, self.b = invariant_P(mod)
        n, m = mod["F"].shape[0], mod["G"].shape[1]
        self.n, self.m, self.p = n, m, mod["E_a"].shape[1]
        self.C = (np.vstack([mod["c"], -mod["c"]]), np.full(2, mod["v_max"]))
        self.U = (np.vstack([np.eye(m), -np.eye(m)]), np.concatenate([mod["u_max"]] * 2))
        self.model = PredictionModel(
            F=mod["F"], G=mod["G"], E_a=mod["E_a"], E_w=mod["E_w"],
            W_A=mod["W_A"], W_b=mod["W_b"], H=mod["H"],
        )  # fmt: skip
        self.verification: VerificationResult = verify_rci(
            self.A, self.b, _system(mod), *self.C
        )
        self.V = _vertices(np.vstack([self.A, self.C[0]]), np.concatenate([self.b, self.C[1]]))
        # Independent step-1 data: unit rows and the box tightening |A E_w| w_max.
        nrm = np.linalg.norm(self.A, axis=1)
        self.A_n, self.b_n = self.A / nrm[:, None], self.b / nrm
        self.h = np.abs(self.A_n @ mod["E_w"]) @ mod["w_max"]

    def mpc(self, **kw: Any) -> AxisMPC:
        """An :class:`AxisMPC` on this stand-in (``Q = 1``, ``R = 0.1`` unless given).

        Parameters
        ----------
        **kw
            :class:`MPCSettings` fields.
        """
        kw.setdefault("Q", 1.0)
        kw.setdefault("R", 0.1)
        return AxisMPC(self.model, (self.A, self.b), self.C, self.U, MPCSettings(**kw))

    def step1_slack(self, z0: FloatArray, u: FloatArray, a0: FloatArray) -> float:
        """Independent step-1 check: min over rows of b - h - A z1 (unit rows).

        Parameters
        ----------
        z0 : ndarray, shape (n,)
            State (scaled units).
        u : ndarray, shape (m,)
            Input [A].
        a0 : ndarray, shape (p,)
            Known inputs at this step.
        """
        z1 = self.mod["F"] @ z0 + self.mod["G"] @ u + self.mod["E_a"] @ a0
        s_P = self.b_n - self.h - self.A_n @ z1
        s_U = self.mod["u_max"] - np.abs(u)
        return float(min(s_P.min(), s_U.min()))

    def in_set(self, z: FloatArray, tol: float = 1e-9) -> bool:
        """Whether ``z`` lies in ``C ∩ P`` (P rows within ``tol``).

        Parameters
        ----------
        z : ndarray, shape (n,)
            State (scaled units).
        tol : float
            Tolerance on the unit P rows (scaled state units).
        """
        cn = np.linalg.norm(self.C[0], axis=1)
        return bool(
            np.all(self.A_n @ z <= self.b_n + tol) and np.all(self.C[0] @ z / cn <= self.C[1] / cn)
        )

    def sample(self, rng: np.random.Generator, k: int = 3) -> FloatArray:
        """A random point of C ∩ P: a convex combination of a few vertices (often near the edge).

        Parameters
        ----------
        rng : numpy.random.Generator
            Random source.
        k : int
            Number of vertices combined.
        """
        idx = rng.choice(self.V.shape[0], size=min(k, self.V.shape[0]), replace=False)
        point: FloatArray = rng.dirichlet(np.full(idx.size, 0.4)) @ self.V[idx]
        return point

    def a_preview(self, rng: np.random.Generator, N: int) -> FloatArray:
        """A random known-input preview of N steps inside the known-input box.

        Parameters
        ----------
        rng : numpy.random.Generator
            Random source.
        N : int
            Steps.
        """
        amax = self.mod["a_max"]
        a = rng.uniform(-amax, amax, size=(N, self.p))
        if rng.random() < 0.5:  # half of the draws at a vertex of the known-input box
            a[0] = np.where(rng.random(self.p) < 0.5, amax, -amax)
        return a
