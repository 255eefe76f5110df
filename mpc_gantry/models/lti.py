"""Control-oriented models of the gantry: per-axis LTI models, exact ZOH discretisation, the
switched bank over head-position segments, and the reduced error coordinates of the sets.

Where this module departs from the paper
---------------------------------------
Yuan et al. (Y(10)-(12)) write the beam axes with the total inertia
``J(x_bar_m) = J0 + Me x_bar_m^2`` and lump ``-Me d x_ddot_m`` (the head's reaction torque) into
the disturbance ``F_d2``. That term is the largest part of ``F_d2`` and it is *predictable*: once
the head axis has chosen its current ``i_x`` for the step, the head force
``f_x = kx i_x - bx x_dot_m`` is known. Eliminating ``x_ddot_m`` with the head equation
``Me (x_ddot_m + d theta_ddot) = f_x`` (the first row of the linearised mass matrix) gives the
exact block elimination

    Mt y_ddot_N + (Me x_bar_m - Md L) theta_ddot + ... = ky (i1 + i2)
    (Me x_bar_m - Md L) y_ddot_N + (J(x_bar_m) - Me d^2) theta_ddot + ... = ky L (i2 - i1) - d f_x

so the beam model sees the Schur-complement inertia ``J - Me d^2`` and a *known input* ``f_x`` with
the column ``[0, -d]``. Only what is truly unknown stays in the beam disturbance. The head model is
Y(10) unchanged: ``x_ddot_m = -(bx/Me) x_dot_m + (kx/Me) i_x + F_dx`` with
``F_dx = x_m theta_dot^2 - d theta_ddot - y_ddot_N sin(theta)``. See ``docs/models.md``.

The linearisation keeps what the machine file knows (``Md = M1 - M2``, unequal drive frictions,
joint damping); Coulomb friction is not linear and is charged to the disturbance sets.

Reduced coordinates and units
-----------------------------
The rigid-body translations are invariant, so the sets live in error coordinates
(docs/theory.md §1):

- head:  ``z_x = (x^d - x_m [um], x_dot_m [mm/s], v^d_x [mm/s])``, input ``i_x [A]``,
  known input ``a_x [m/s^2]``;
- beam:  ``z_y = (y^d + d - y_N [um], theta [urad], y_dot_N [mm/s], theta_dot [mrad/s],
  v^d_y [mm/s])``, inputs ``(i_1, i_2) [A]``, known inputs ``(a_y [m/s^2], f_x [N])``.

The disturbance enters as the one-step residual of the discrete plant part, in the plant's own
scaled coordinates (head ``(x_m [um], x_dot_m [mm/s])``, beam ``(y_N [um], y_dot_N [mm/s],
theta [urad], theta_dot [mrad/s])``), so that the residual measured in simulation can be compared
with the set ``W`` it was certified for. The reference follows the Euler model Y(16) exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import expm

from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import ControlParams
from mpc_gantry.validation import check_int, check_number, is_number

__all__ = [
    "UM",
    "MM_S",
    "AxisModel",
    "zoh",
    "linearised_matrices",
    "build_head_model",
    "beam_continuous",
    "build_beam_model",
    "rediscretised",
    "SegmentGrid",
    "SwitchedBank",
    "head_state",
    "beam_state",
]

#: SI value of one scaled unit, per coordinate kind.
UM = 1e-6  # micrometre (or microradian) [m] / [rad]
MM_S = 1e-3  # mm/s (or mrad/s) [m/s] / [rad/s]


@dataclass(frozen=True)
class AxisModel:
    """A discrete per-axis model in reduced error coordinates (scaled units).

    ``z+ = F z + G u + E_a a + E_w r`` where ``r`` is the one-step residual of the plant part.

    Attributes
    ----------
    axis : str
        ``"x"`` (head) or ``"y"`` (beam).
    Ts : float
        Sampling period [s].
    x_bar_m : float or None
        Operating point of the head on the beam [m] (beam models only).
    F, G, E_a, E_w : ndarray
        Reduced-coordinate matrices (scaled units).
    Ad, Bd, Bd_known, Ed : ndarray
        The discrete plant part in plant coordinates (scaled units): ``xi+ = Ad xi + Bd u +
        Bd_known a_plant + r``; ``Bd_known`` acts on the known inputs that enter the plant (none
        for the head, ``f_x`` for the beam), ``Ed`` is the ZOH image of a constant continuous
        disturbance (for reference; the certified ``W`` uses the intra-sample-exact set).
    Ac, Bc, Bc_known, Bc_w : ndarray
        The continuous plant part in plant coordinates (SI units): ``xi_dot = Ac xi + Bc u +
        Bc_known f + Bc_w w_c`` with ``w_c`` the continuous disturbance (head: [m/s^2]; beam:
        generalised forces ``(F_d1 [N], F_d2 [N m])``).
    plant_scale : ndarray
        SI value of one scaled unit of each plant coordinate.
    state_names, state_units, input_names, input_units, known_names, known_units,
    residual_names, residual_units : tuple of str
        Names and (scaled) units of each coordinate.
    extra : dict
        Free-form annotations a caller may attach; unused by this package (empty by default).
    """

    axis: str
    Ts: float
    x_bar_m: float | None
    F: np.ndarray
    G: np.ndarray
    E_a: np.ndarray
    E_w: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    Bd_known: np.ndarray
    Ed: np.ndarray
    Ac: np.ndarray
    Bc: np.ndarray
    Bc_known: np.ndarray
    Bc_w: np.ndarray
    plant_scale: np.ndarray
    state_names: tuple[str, ...]
    state_units: tuple[str, ...]
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    known_names: tuple[str, ...]
    known_units: tuple[str, ...]
    residual_names: tuple[str, ...]
    residual_units: tuple[str, ...]
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of reduced states."""
        return int(self.F.shape[0])

    @property
    def m(self) -> int:
        """Number of inputs."""
        return int(self.G.shape[1])


def zoh(Ac: np.ndarray, Bc: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation.

    Parameters
    ----------
    Ac : ndarray, shape (n, n)
        Continuous state matrix [1/s].
    Bc : ndarray, shape (n, m)
        Continuous input matrix.
    Ts : float
        Sampling period [s].

    Returns
    -------
    Ad, Bd : ndarray
        ``xi(k+1) = Ad xi(k) + Bd u(k)`` for piecewise-constant ``u``.
    """
    n, m = Bc.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n] = Ac * Ts
    blk[:n, n:] = Bc * Ts
    e = expm(blk)
    return e[:n, :n], e[:n, n:]


def linearised_matrices(cp: ControlParams, x_bar_m: float) -> tuple[np.ndarray, ...]:
    """Linearisation of the 3-DOF plant at rest at ``q = (x_bar_m, 0, 0)``.

    Parameters
    ----------
    cp : ControlParams
        Lumped parameters in Yuan's coordinates (see :mod:`mpc_gantry.machine.parameters`).
    x_bar_m : float
        Head position on the beam [m].

    Returns
    -------
    M, C, K, B : ndarray, shape (3, 3)
        ``M q_ddot + C q_dot + K q = B u`` with ``q = (x_m [m], y_N [m], theta [rad])`` and
        ``u = (i_x, i_1, i_2)`` [A] (or [N] for force-input machines); viscous friction only.
    """
    m23 = cp.Me * x_bar_m - cp.Md * cp.L
    M = np.array(
        [
            [cp.Me, 0.0, cp.Me * cp.d],
            [0.0, cp.Mt, m23],
            [cp.Me * cp.d, m23, cp.J0 + cp.Me * x_bar_m**2],
        ]
    )
    by_sum = cp.by1 + cp.by2
    by_dif = cp.by2 - cp.by1
    C = np.array(
        [
            [cp.bx, 0.0, 0.0],
            [0.0, by_sum, cp.L * by_dif],
            [0.0, cp.L * by_dif, cp.L**2 * by_sum + cp.c_theta],
        ]
    )
    K = np.diag([0.0, 0.0, 2.0 * cp.kr])
    B = np.array(
        [
            [cp.kx, 0.0, 0.0],
            [0.0, cp.ky, cp.ky],
            [0.0, -cp.ky * cp.L, cp.ky * cp.L],
        ]
    )
    return M, C, K, B


def build_head_model(cp: ControlParams, Ts: float) -> AxisModel:
    """The head-axis model Y(10), discretised by exact ZOH, in reduced coordinates.

    Parameters
    ----------
    cp : ControlParams
        Lumped machine parameters.
    Ts : float
        Sampling period [s].

    Returns
    -------
    AxisModel
        With ``z_x = (x^d - x_m [um], x_dot_m [mm/s], v^d_x [mm/s])``, input ``i_x [A]``, known
        input ``a_x [m/s^2]`` and residual ``(x_m [um], x_dot_m [mm/s])``.
    """
    Ts = check_number("Ts", Ts, unit="s", low=0.0, low_open=True)
    Ac = np.array([[0.0, 1.0], [0.0, -cp.bx / cp.Me]])
    Bc = np.array([[0.0], [cp.kx / cp.Me]])
    Bc_w = np.array([[0.0], [1.0]])
    return _head_discrete(Ac, Bc, Bc_w, Ts)


def _head_discrete(Ac: np.ndarray, Bc: np.ndarray, Bc_w: np.ndarray, Ts: float) -> AxisModel:
    Ad_si, Bd_si = zoh(Ac, Bc, Ts)
    _, Ed_si = zoh(Ac, Bc_w, Ts)
    s = np.array([UM, MM_S])
    S_inv = np.diag(1.0 / s)
    Ad = S_inv @ Ad_si @ np.diag(s)
    Bd = S_inv @ Bd_si
    Ed = S_inv @ Ed_si
    # z = (e [um], xdot [mm/s], vref [mm/s]); e+ = e + T vref (um per mm/s: 1e3) - (x+ - x)
    T_um = Ts * MM_S / UM
    F = np.array(
        [
            [1.0, -Ad[0, 1], T_um],
            [0.0, Ad[1, 1], 0.0],
            [0.0, 0.0, 1.0],
        ]
    )
    G = np.array([[-Bd[0, 0]], [Bd[1, 0]], [0.0]])
    # v_ref+ = v_ref + T a, a in m/s^2 -> mm/s: T * 1e3
    E_a = np.array([[0.0], [0.0], [Ts / MM_S]])
    E_w = np.array([[-1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    return AxisModel(
        axis="x",
        Ts=Ts,
        x_bar_m=None,
        F=F,
        G=G,
        E_a=E_a,
        E_w=E_w,
        Ad=Ad,
        Bd=Bd,
        Bd_known=np.zeros((2, 0)),
        Ed=Ed,
        Ac=Ac,
        Bc=Bc,
        Bc_known=np.zeros((2, 0)),
        Bc_w=Bc_w,
        plant_scale=s,
        state_names=("e_x", "x_dot_m", "v_d_x"),
        state_units=("um", "mm/s", "mm/s"),
        input_names=("i_x",),
        input_units=("A",),
        known_names=("a_x",),
        known_units=("m/s^2",),
        residual_names=("r_x_m", "r_x_dot_m"),
        residual_units=("um", "mm/s"),
    )


def beam_continuous(cp: ControlParams, x_bar_m: float) -> tuple[np.ndarray, ...]:
    """Continuous beam-axis model with the head force as known input (see module docstring).

    Parameters
    ----------
    cp : ControlParams
        Lumped machine parameters.
    x_bar_m : float
        Head position on the beam [m].

    Returns
    -------
    Ac, Bc, Bc_known, Bc_w : ndarray
        ``xi_dot = Ac xi + Bc u + Bc_known f_x + Bc_w w`` with ``xi = (y_N, y_dot_N, theta,
        theta_dot)`` [SI], ``u = (i_1, i_2)`` [A], ``f_x`` [N], ``w = (F_d1 [N], F_d2 [N m])``.
    """
    M, C, K, B = linearised_matrices(cp, x_bar_m)
    # Eliminate x_ddot_m with the head row: Me x_ddot_m = f_x - Me d theta_ddot.
    Mb = M[1:, 1:].copy()
    Mb[1, 1] -= cp.Me * cp.d**2
    Cb = C[1:, 1:]
    Kb = K[1:, 1:]
    Bb = B[1:, 1:]
    Bf = np.array([[0.0], [-cp.d]])
    Minv = np.linalg.inv(Mb)
    # state order (y, ydot, th, thdot); q = (y, th)
    P = np.zeros((4, 4))
    P[0, 1] = 1.0
    P[2, 3] = 1.0
    acc_q = -Minv @ Kb  # on (y, th)
    acc_qd = -Minv @ Cb  # on (ydot, thdot)
    Ac = np.zeros((4, 4))
    Ac[0, 1] = 1.0
    Ac[2, 3] = 1.0
    for r, row in ((1, 0), (3, 1)):
        Ac[r, 0] = acc_q[row, 0]
        Ac[r, 2] = acc_q[row, 1]
        Ac[r, 1] = acc_qd[row, 0]
        Ac[r, 3] = acc_qd[row, 1]
    Bc = np.zeros((4, 2))
    Bc[[1, 3], :] = Minv @ Bb
    Bc_known = np.zeros((4, 1))
    Bc_known[[1, 3], :] = Minv @ Bf
    Bc_w = np.zeros((4, 2))
    Bc_w[[1, 3], :] = Minv
    return Ac, Bc, Bc_known, Bc_w


def build_beam_model(cp: ControlParams, x_bar_m: float, Ts: float) -> AxisModel:
    """The beam-axes model (Y(11)-(12) with the known head force), exact ZOH, reduced coordinates.

    Parameters
    ----------
    cp : ControlParams
        Lumped machine parameters.
    x_bar_m : float
        Head position on the beam at which the model is linearised [m].
    Ts : float
        Sampling period [s].

    Returns
    -------
    AxisModel
        With ``z_y = (y^d + d - y_N [um], theta [urad], y_dot_N [mm/s], theta_dot [mrad/s],
        v^d_y [mm/s])``, inputs ``(i_1, i_2) [A]``, known inputs ``(a_y [m/s^2], f_x [N])`` and
        residual ``(y_N [um], y_dot_N [mm/s], theta [urad], theta_dot [mrad/s])``.
    """
    Ts = check_number("Ts", Ts, unit="s", low=0.0, low_open=True)
    x_bar_m = check_number("x_bar_m", x_bar_m, unit="m")
    Ac, Bc, Bc_known, Bc_w = beam_continuous(cp, x_bar_m)
    return _beam_discrete(Ac, Bc, Bc_known, Bc_w, float(x_bar_m), Ts)


def _beam_discrete(Ac: np.ndarray, Bc: np.ndarray, Bc_known: np.ndarray, Bc_w: np.ndarray,
                   x_bar_m: float, Ts: float) -> AxisModel:
    Ad_si, BB = zoh(Ac, np.hstack([Bc, Bc_known]), Ts)
    Bd_si, Bk_si = BB[:, :2], BB[:, 2:]
    _, Ed_si = zoh(Ac, Bc_w, Ts)
    s = np.array([UM, MM_S, UM, MM_S])
    S_inv = np.diag(1.0 / s)
    Ad = S_inv @ Ad_si @ np.diag(s)
    Bd = S_inv @ Bd_si
    Bk = S_inv @ Bk_si
    Ed = S_inv @ Ed_si
    T_um = Ts * MM_S / UM
    # plant xi = (y, ydot, th, thdot); reduced z = (e, th, ydot, thdot, vref)
    # e+ = e + T vref - (y+ - y),  y+ - y = Ad[0,1:] . (ydot, th, thdot) + Bd[0] u + Bk[0] f + r0
    F = np.zeros((5, 5))
    F[0, 0] = 1.0
    F[0, 4] = T_um
    F[0, 1] = -Ad[0, 2]
    F[0, 2] = -Ad[0, 1]
    F[0, 3] = -Ad[0, 3]
    # rows for (th, ydot, thdot) from plant rows (2, 1, 3); columns z(1,2,3) = plant (2, 1, 3)
    pr = (2, 1, 3)
    for zi, pi in zip((1, 2, 3), pr, strict=True):
        for zj, pj in zip((1, 2, 3), pr, strict=True):
            F[zi, zj] = Ad[pi, pj]
    F[4, 4] = 1.0
    G = np.zeros((5, 2))
    G[0] = -Bd[0]
    for zi, pi in zip((1, 2, 3), pr, strict=True):
        G[zi] = Bd[pi]
    E_a = np.zeros((5, 2))
    E_a[4, 0] = Ts / MM_S
    E_a[0, 1] = -Bk[0, 0]
    for zi, pi in zip((1, 2, 3), pr, strict=True):
        E_a[zi, 1] = Bk[pi, 0]
    E_w = np.zeros((5, 4))
    E_w[0, 0] = -1.0
    for zi, pi in zip((1, 2, 3), pr, strict=True):
        E_w[zi, pi] = 1.0
    return AxisModel(
        axis="y",
        Ts=Ts,
        x_bar_m=float(x_bar_m),
        F=F,
        G=G,
        E_a=E_a,
        E_w=E_w,
        Ad=Ad,
        Bd=Bd,
        Bd_known=Bk,
        Ed=Ed,
        Ac=Ac,
        Bc=Bc,
        Bc_known=Bc_known,
        Bc_w=Bc_w,
        plant_scale=s,
        state_names=("e_y", "theta", "y_dot_N", "theta_dot", "v_d_y"),
        state_units=("um", "urad", "mm/s", "mrad/s", "mm/s"),
        input_names=("i_1", "i_2"),
        input_units=("A", "A"),
        known_names=("a_y", "f_x"),
        known_units=("m/s^2", "N"),
        residual_names=("r_y_N", "r_y_dot_N", "r_theta", "r_theta_dot"),
        residual_units=("um", "mm/s", "urad", "mrad/s"),
    )


def rediscretised(model: AxisModel, Ts: float) -> AxisModel:
    """The same continuous model discretised at another period (the pieces of a sample that a
    fractional computation delay splits; docs/theory.md §8.6).

    Parameters
    ----------
    model : AxisModel
        A head or beam model.
    Ts : float
        The new period [s].

    Returns
    -------
    AxisModel
        Built from ``model``'s continuous matrices exactly as the builders build it.
    """
    Ts = check_number("Ts", Ts, unit="s", low=0.0, low_open=True)
    if model.axis == "x":
        return _head_discrete(model.Ac, model.Bc, model.Bc_w, Ts)
    assert model.x_bar_m is not None
    return _beam_discrete(model.Ac, model.Bc, model.Bc_known, model.Bc_w, model.x_bar_m, Ts)


@dataclass(frozen=True)
class SegmentGrid:
    """Head-position segments over which one beam model each is used.

    Attributes
    ----------
    lo, hi : float
        Operating range of the head [m].
    count : int
        Number of segments (Yuan: 23 over [-0.055, 0.055] m).
    """

    lo: float = -0.055
    hi: float = 0.055
    count: int = 23

    def __post_init__(self) -> None:
        lo, hi = self.lo, self.hi
        finite = is_number(lo) and is_number(hi) and bool(np.isfinite(lo) and np.isfinite(hi))
        if not (finite and hi > lo):
            raise InputError("segments.range", (lo, hi), "lo < hi, finite, in m")
        object.__setattr__(self, "count", check_int("segments.count", self.count, low=1, high=1000))

    @property
    def edges(self) -> np.ndarray:
        """Segment boundaries [m], shape (count + 1,)."""
        return np.linspace(self.lo, self.hi, self.count + 1)

    @property
    def centres(self) -> np.ndarray:
        """Operating points x_bar_m of the segments [m], shape (count,)."""
        e = self.edges
        mid: np.ndarray = 0.5 * (e[:-1] + e[1:])
        return mid

    def segment_of(self, x_m: float) -> int:
        """Index of the segment containing ``x_m``; positions outside clamp to the end segments."""
        k = int(np.searchsorted(self.edges, x_m, side="right")) - 1
        return min(max(k, 0), self.count - 1)

    def contains(self, x_m: float) -> bool:
        """Whether ``x_m`` [m] lies in the operating range."""
        return self.lo <= x_m <= self.hi


@dataclass(frozen=True)
class SwitchedBank:
    """The head model and one beam model per segment.

    Attributes
    ----------
    head : AxisModel
    beams : tuple of AxisModel
    grid : SegmentGrid
    """

    head: AxisModel
    beams: tuple[AxisModel, ...]
    grid: SegmentGrid

    @classmethod
    def build(cls, cp: ControlParams, Ts: float, grid: SegmentGrid | None = None) -> SwitchedBank:
        """Build the bank for machine parameters ``cp`` at sampling period ``Ts`` [s].

        Parameters
        ----------
        cp : ControlParams
            Lumped machine parameters.
        Ts : float
            Sampling period [s].
        grid : SegmentGrid, optional
            Head-position segments; Yuan's 23 over [-0.055, 0.055] m by default.
        """
        grid = grid or SegmentGrid()
        head = build_head_model(cp, Ts)
        beams = tuple(build_beam_model(cp, float(x), Ts) for x in grid.centres)
        return cls(head=head, beams=beams, grid=grid)

    def beam_for(self, x_m: float) -> tuple[int, AxisModel]:
        """The active segment index and beam model for head position ``x_m`` [m].

        Parameters
        ----------
        x_m : float
            Head position on the beam [m].
        """
        s = self.grid.segment_of(x_m)
        return s, self.beams[s]


# ---- maps between the plant, the reference and the reduced coordinates ---------------------


def head_state(x_d: float, v_d: float, x_m: float, x_dot_m: float) -> np.ndarray:
    """Reduced head state ``z_x`` (scaled) from reference and head state (SI)."""
    return np.array([(x_d - x_m) / UM, x_dot_m / MM_S, v_d / MM_S])


def beam_state(
    y_d: float, v_d: float, y_N: float, y_dot_N: float, theta: float, theta_dot: float, d: float
) -> np.ndarray:
    """Reduced beam state ``z_y`` (scaled) from reference and beam state (SI)."""
    return np.array(
        [(y_d + d - y_N) / UM, theta / UM, y_dot_N / MM_S, theta_dot / MM_S, v_d / MM_S]
    )
