"""The per-axis set problems of a scenario, assembled from the models and the error budget.

What each problem holds: the axis models as :class:`invariant_sets.LinearSystem` (input limits,
the exact residual set ``W``, the known-input box and, for the beam, the mixed rows of the
contract), the state constraints ``S`` from the tolerance allocation, the reference domain ``C``
(not made robust, docs/theory.md §3) and the LQR witness for the inner set. Coordinates are the
scaled ones of :mod:`mpc_gantry.models.lti` (µm, µrad, mm/s).

The contract between the axes (docs/theory.md §5)
-------------------------------------------------
The head axis is disturbed mostly by the beam's rotation (``F_dx ~ -d theta_ddot``), the beam by
the head's reaction (which is *known* here, see :mod:`mpc_gantry.models.lti`). The coupling is
made an explicit contract: the beam set and the beam MPC enforce ``|d theta_ddot| <= w_contract``
as a mixed state-input constraint (at both ends of the sample, with a margin for what the unknown
beam disturbance adds), and the head set is computed for ``|F_dx| <= w_contract + head_margin +
Coulomb``. The beam's known-input box for the head force ``f_x`` is bounded by the head input
limit and the largest head speed of the *computed* head set; the nonlinear terms charged to the
margins are bounded from the computed sets afterwards
(:func:`mpc_gantry.sets.consistency.check_consistency`).

The scenario is described by protocols (:class:`SetScenario`): the set layer sits below the
workflows that load scenario files, and needs only these fields of one.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import Field, asdict, dataclass, field
from typing import Any, ClassVar, Protocol

import numpy as np

from invariant_sets import LinearSystem, lqr_gain
from invariant_sets.delay import delayed_witness
from mpc_gantry import __version__
from mpc_gantry.errors import InputError, NotCertifiableError
from mpc_gantry.machine.parameters import ControlParams, Machine
from mpc_gantry.models.budget import Allocation
from mpc_gantry.models.disturbance import (
    ResidualSet,
    force_support,
    kernel,
    measured_residual_set,
)
from mpc_gantry.models.lti import MM_S, UM, AxisModel, SegmentGrid, SwitchedBank, rediscretised
from mpc_gantry.models.measured_state import error_maps

__all__ = [
    "SCHEMA_VERSION",
    "AxisProblem",
    "FeedLimits",
    "GainDesign",
    "ScenarioModels",
    "SetScenario",
    "SetSettings",
    "Tolerances",
    "beam_problem",
    "design_inputs",
    "design_key",
    "SPEED_CAP_MARGIN",
    "THETA_DOT_CAP",
    "head_force_bound",
    "head_problem",
    "scenario_models",
    "theta_ddot_parts",
    "theta_ddot_rows",
    "tracking_gain",
]

#: Version of what goes into the design key (bump when the set problem changes meaning).
#: 2: W from the force budget and the exact measurement-error propagation (no hand margins).
#: 3: encoders only: W of the measured state with velocities rebuilt from the readings.
#: 4: the segment mismatch bounded over the head's travel within the sample too (W changes).
#: 5: with delay the reference acceleration acting now is a state, the next one the known input.
#: 6: the tolerance rows sit ROUNDING_ROOM inside the allocation (mpc_gantry/models/budget.py).
SCHEMA_VERSION = 6
#: The sets bound each axis' speed by the reference limit plus this [m/s].
SPEED_CAP_MARGIN = 0.5
#: The beam set bounds the angular rate by this [mrad/s].
THETA_DOT_CAP = 200.0


# ---- what the set layer needs of a scenario ------------------------------------------------


class _Dataclass(Protocol):
    __dataclass_fields__: ClassVar[dict[str, Field[Any]]]


class FeedLimits(_Dataclass, Protocol):
    """Reference limits per axis ``(x, y)``: speed [m/s] and acceleration [m/s^2]."""

    @property
    def v_max(self) -> tuple[float, float]: ...

    @property
    def a_max(self) -> tuple[float, float]: ...


class Tolerances(_Dataclass, Protocol):
    """Tracking tolerances of the head and beam axes [m]."""

    @property
    def eps_x(self) -> float: ...

    @property
    def eps_y(self) -> float: ...


class SetSettings(_Dataclass, Protocol):
    """The ``[sets]`` table of a scenario (see ``docs/certification.md``)."""

    @property
    def seg_lo(self) -> float: ...

    @property
    def seg_hi(self) -> float: ...

    @property
    def seg_count(self) -> int: ...

    @property
    def theta_level(self) -> float: ...

    @property
    def w_contract(self) -> float: ...

    @property
    def safety_factor(self) -> float: ...

    @property
    def algorithm(self) -> str: ...

    @property
    def grow_iterations(self) -> int: ...

    @property
    def budget_rounds(self) -> int: ...

    @property
    def merge_loss(self) -> float | None: ...


class SetScenario(Protocol):
    """The fields of a scenario the set computation depends on."""

    @property
    def name(self) -> str: ...

    @property
    def Ts(self) -> float: ...

    @property
    def feed(self) -> FeedLimits: ...

    @property
    def tolerance(self) -> Tolerances: ...

    @property
    def sets(self) -> SetSettings: ...


def design_inputs(scenario: SetScenario, machine: Machine) -> dict[str, Any]:
    """Everything the set computation depends on, as plain data (for the cache key).

    Parameters
    ----------
    scenario : SetScenario
        The scenario (its sampling period, feed limits, tolerances and set settings count).
    machine : Machine
        The machine (its lumped control parameters count).
    """
    cp = machine.control_params()
    return {
        "schema": SCHEMA_VERSION,
        "toolbox": __version__,
        "machine": asdict(cp),
        "Ts": scenario.Ts,
        "feed": asdict(scenario.feed),
        "tolerance": asdict(scenario.tolerance),
        "sets": asdict(scenario.sets),
        "uncertainty": machine.uncertainty.to_dict(),
    }


def design_key(scenario: SetScenario, machine: Machine) -> str:
    """SHA-256 of :func:`design_inputs` (hex).

    Parameters
    ----------
    scenario : SetScenario
        The scenario.
    machine : Machine
        The machine.
    """
    blob = json.dumps(design_inputs(scenario, machine), sort_keys=True, default=float).encode()
    return hashlib.sha256(blob).hexdigest()


# ---- the problems ---------------------------------------------------------------------------


@dataclass(frozen=True)
class GainDesign:
    """How the inner-set witness is designed (see :func:`tracking_gain`).

    Attributes
    ----------
    model_index : int
        The model the common gain is designed on.
    vel_idx, ref_idx : int
        Plant velocity and reference velocity coordinates.
    Q, R : ndarray
        LQR weights (scaled units; ``R`` is scaled up and down when the nominal gain fails).
    """

    model_index: int
    vel_idx: int
    ref_idx: int
    Q: np.ndarray
    R: np.ndarray


@dataclass(frozen=True)
class AxisProblem:
    """Everything that defines one axis' set computation (scaled units).

    Attributes
    ----------
    axis : str
        ``"x"`` or ``"y"``.
    models : tuple of AxisModel
        One per segment (head: one).
    systems : tuple of invariant_sets.LinearSystem
        The same, as generic systems with ``U``, ``W``, the known-input box and mixed rows.
    residuals : tuple of ResidualSet
        The residual set of each model.
    S_A, S_b : ndarray
        State constraints the set must certify.
    C_A, C_b : ndarray
        Reference domain (not made robust).
    K, K_a : ndarray
        Linear feedback and known-input feedforward for the inner (RPI) set.
    info : dict
        Assumptions, for the report.
    gain_design : GainDesign or None
        How to redesign the witness when ``K`` does not give an inner set (None: use ``K``).
    delay : int
        Layers of pending inputs the systems include (0, 1, or 2 for a whole sample plus a
        fraction): the state is then ``(z, pending inputs, pending delayed known inputs, ...)``
        (:func:`~mpc_gantry.sets.delayed.delayed_problem`).
    delayed_known : tuple of int
        Known-input columns of the undelayed models fixed one sample before they act (with
        delay: all of them, the reference acceleration and the beam's head force).
    base_systems : tuple of LinearSystem
        The undelayed systems (a gain designed on them is turned into a witness of ``systems``);
        empty when ``delay`` is 0 (then they are ``systems``).
    extra_names, extra_units : tuple of str
        Names and units of the delay states.
    delay_fraction : float
        With ``delay`` 1: 0 when the input chosen at ``k`` acts from ``k + 1``; ``f`` in
        ``(0, 1)`` when it acts from ``k + f``, within the same sample (docs/theory.md §8.6).
    switch_systems : tuple of (F_s, G_s, E_s)
        With a fraction: each model's undelayed system from the sample instant to the switch at
        ``f Ts`` (the witness acts on the state predicted there); empty otherwise.
    segment_S : tuple of (S_A, S_b)
        The beam's state constraints with the tolerance rows of each segment's own interval (the
        per-segment sets of docs/theory.md §7.2); empty for the head.
    merge_loss : float or None
        The cap on merging the models' rows of a common inner set (``sets.merge_loss``).
    inner : AxisProblem or None
        With two layers (a whole sample plus a fraction): the fractional problem that the
        second layer delays by one more sample (its witness is the inner one's, applied to the
        one-step prediction); None otherwise.
    """

    axis: str
    models: tuple[AxisModel, ...]
    systems: tuple[LinearSystem, ...]
    residuals: tuple[ResidualSet, ...]
    S_A: np.ndarray
    S_b: np.ndarray
    C_A: np.ndarray
    C_b: np.ndarray
    K: np.ndarray
    K_a: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)
    gain_design: GainDesign | None = None
    delay: int = 0
    delayed_known: tuple[int, ...] = ()
    base_systems: tuple[LinearSystem, ...] = ()
    extra_names: tuple[str, ...] = ()
    extra_units: tuple[str, ...] = ()
    delay_fraction: float = 0.0
    switch_systems: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...] = ()
    segment_S: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    merge_loss: float | None = None
    inner: AxisProblem | None = None

    @property
    def state_names(self) -> tuple[str, ...]:
        """Coordinates of the set's state (the model's, then the delay states)."""
        return tuple(self.models[0].state_names) + self.extra_names

    @property
    def state_units(self) -> tuple[str, ...]:
        """Units of :attr:`state_names`."""
        return tuple(self.models[0].state_units) + self.extra_units

    @property
    def n(self) -> int:
        """Dimension of the set's state."""
        return len(self.state_names)

    @property
    def modelled_delay(self) -> float:
        """The computation delay the systems model [samples]: ``delay`` whole samples, or the
        fraction, or one sample plus the fraction."""
        if self.inner is not None:
            return self.inner.modelled_delay + 1.0
        return self.delay_fraction if self.delay_fraction > 0 else float(self.delay)

    def witness_of(self, i: int, K: np.ndarray, K_a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The witness on model ``i``'s system of a gain ``(K, K_a)`` designed on the undelayed
        model (unchanged without delay; applied to the one-step prediction with a whole sample,
        to the prediction at the switch with a fraction)."""
        if self.delay == 0:
            return K, K_a
        if self.inner is not None:
            K1, K_a1 = self.inner.witness_of(i, K, K_a)
            return delayed_witness(self.base_systems[i], K1, K_a1, self.delayed_known)
        sw = self.switch_systems[i] if self.switch_systems else None
        return delayed_witness(self.base_systems[i], K, K_a, self.delayed_known, to_switch=sw)


def _box_rows(idx: list[int], half: list[float], n: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``|z_i| <= half_i`` for the coordinates ``idx`` of ``R^n``."""
    A, b = [], []
    for i, h in zip(idx, half, strict=True):
        e = np.zeros(n)
        e[i] = 1.0
        A += [e, -e]
        b += [h, h]
    return np.array(A), np.array(b)


def tracking_gain(
    model: AxisModel, vel_idx: int, ref_idx: int, Q: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """LQR feedback on the tracking error plus exact-as-possible feedforward.

    The reference velocity ``v^d`` is an uncontrollable unit mode of the reduced model, so the LQR
    is designed in coordinates where the plant velocity ``vel_idx`` is replaced by its difference to
    ``v^d`` (index ``ref_idx``); the gains on ``v^d`` and on the known inputs are the least-squares
    cancellations of their one-step effect on the controllable coordinates.

    Parameters
    ----------
    model : AxisModel
        The axis model (scaled units).
    vel_idx, ref_idx : int
        Plant velocity and reference velocity coordinates of ``z``.
    Q, R : ndarray
        LQR weights on the controllable coordinates and on the inputs.

    Returns
    -------
    K : ndarray, shape (m, n)
        ``u = K z + K_a a``.
    K_a : ndarray, shape (m, p)
    """
    n = model.n
    T = np.eye(n)
    T[vel_idx, ref_idx] = -1.0  # zeta = T z
    Ti = np.linalg.inv(T)
    Fz = T @ model.F @ Ti
    Gz = T @ model.G
    Ez = T @ model.E_a
    keep = [i for i in range(n) if i != ref_idx]
    A_c = Fz[np.ix_(keep, keep)]
    B_c = Gz[keep]
    K_c = lqr_gain(A_c, B_c, Q, R)
    # effect of v^d on the controllable coordinates, cancelled in least squares
    col_v = Fz[keep, ref_idx]
    k_v = -np.linalg.lstsq(B_c, col_v, rcond=None)[0]
    K_a = -np.linalg.lstsq(B_c, Ez[keep], rcond=None)[0]
    Kz = np.zeros((model.m, n))
    Kz[:, keep] = K_c
    Kz[:, ref_idx] = k_v
    K = Kz @ T
    return K, K_a


def head_problem(
    cp: ControlParams, model: AxisModel, alloc: Allocation, v_max: float, a_max: float,
    w_head: float, e_meas: float,
) -> AxisProblem:
    """The head-axis set problem.

    Parameters
    ----------
    cp : ControlParams
        Machine parameters.
    model : AxisModel
        Head model.
    alloc : Allocation
        Set constraints from the budget.
    v_max, a_max : float
        Reference limits of the head axis [m/s], [m/s^2].
    w_head : float
        Bound on the continuous head disturbance ``|F_dx|`` [m/s^2].
    e_meas : float
        Bound on the error of one encoder reading, ``q/2 + n_bar`` [m].
    """
    # encoders only: the set holds the measured position and the rebuilt velocity
    res = measured_residual_set(model, np.array([w_head]), np.array([e_meas / UM]))
    U_A = np.array([[1.0], [-1.0]])
    U_b = np.array([cp.ix_max, cp.ix_max])
    sys = LinearSystem(
        F=model.F,
        G=model.G,
        E_a=model.E_a,
        a_max=np.array([a_max]),
        E_w=model.E_w @ res.lift_matrix,
        W_A=res.W_A,
        W_b=res.W_b,
        U_A=U_A,
        U_b=U_b,
    )
    v_cap = (v_max + SPEED_CAP_MARGIN) / MM_S
    S_A, S_b = _box_rows([0, 1], [alloc.eps_x_set / UM, v_cap], 3)
    C_A, C_b = _box_rows([2], [v_max / MM_S], 3)
    # Weights relative to the input limit (Bryson's rule), so that amperes and newtons machines
    # get the same closed-loop speed: 1 um of error weighs like 1/10 of the input range.
    r = (10.0 / cp.ix_max) ** 2
    Q, R = np.diag([1.0, 1e-2]), np.array([[r]])
    K, K_a = tracking_gain(model, 1, 2, Q, R)
    return AxisProblem(
        axis="x",
        models=(model,),
        systems=(sys,),
        residuals=(res,),
        S_A=S_A,
        S_b=S_b,
        C_A=C_A,
        C_b=C_b,
        K=K,
        K_a=K_a,
        info={"w_head_m_s2": w_head, "a_max": a_max, "v_max": v_max},
        gain_design=GainDesign(0, 1, 2, Q, R),
    )


def theta_ddot_parts(model: AxisModel) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """What ``theta_ddot`` is made of in a beam model: its row on the scaled plant state, its
    input and head-force coefficients, and the map from the reduced state to the plant's.

    Parameters
    ----------
    model : AxisModel
        A beam model.

    Returns
    -------
    row : ndarray, shape (4,)
        ``theta_ddot`` per scaled plant coordinate ``(y_N, y_dot_N, theta, theta_dot)``.
    bu : ndarray, shape (2,)
        Per ampere of ``(i_1, i_2)`` [rad/s^2/A].
    bf : float
        Per newton of head force [rad/s^2/N].
    Pz : ndarray, shape (4, 5)
        Plant state from the reduced one ``(e, theta, y_dot_N, theta_dot, v)`` (``y_N`` does
        not matter: a zero row).
    """
    row = model.Ac[3] * model.plant_scale
    Pz = np.zeros((4, 5))
    Pz[1, 2] = 1.0
    Pz[2, 1] = 1.0
    Pz[3, 3] = 1.0
    return row, model.Bc[3], float(model.Bc_known[3, 0]), Pz


def theta_ddot_rows(model: AxisModel, d: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``d * theta_ddot`` at the start and at the end of the sample (nominal, no disturbance), as
    affine functions of ``(z, u, a)`` in scaled units; result in [m/s^2].

    Parameters
    ----------
    model : AxisModel
        A beam model.
    d : float
        Head offset from the beam centre line [m].

    Returns
    -------
    Yz, Yu, Ya : ndarray, shape (2, 5), (2, 2), (2, 2)
    """
    row, bu, bf, Pz = theta_ddot_parts(model)
    Yz0 = row @ Pz
    Yu0 = bu
    Ya0 = np.array([0.0, bf])
    # end of sample: xi(T) = Ad xi + Bd u + Bk f (scaled)
    YzT = row @ model.Ad @ Pz
    YuT = row @ model.Bd + bu
    YaT = np.array([0.0, row @ model.Bd_known[:, 0] + bf])
    return d * np.vstack([Yz0, YzT]), d * np.vstack([Yu0, YuT]), d * np.vstack([Ya0, YaT])


def _theta_ddot_w_margin(
    model: AxisModel, previous: Sequence[AxisModel], w_box: np.ndarray, e_pos: np.ndarray, d: float,
    fraction: float = 0.0,
) -> float:
    """Largest gap between the true ``d |theta_ddot|`` and the one the rows bound.

    The rows are written on the measured state ``xi_hat = xi + eps``. At the start of the sample
    the true value differs by ``row eps(k)``; at its end by ``row (r(k) - Ad eps(k))`` (the true
    end state is ``Ad xi_hat + g - Ad eps(k) + r(k)``); at any instant the unknown force adds
    ``|Bc_w[3]| w`` directly (the head-force error from the rebuilt head speed is one of its
    terms). ``eps(k)`` may come from any model of ``previous`` (a segment switch); every part is
    bounded exactly by its support (docs/theory.md §5.3, §5.5). With a fractional delay the
    switch instant ``f Ts`` is a third one: ``row (r_f(k) - A_f eps(k))``, with ``r_f`` the
    residual of the first ``f Ts`` and ``A_f`` the model over that piece (theory §8.6).
    """
    row = theta_ddot_parts(model)[0]
    direct = float(np.abs(model.Bc_w[3]) @ w_box)
    kern_now = kernel(model)
    end_now = float(force_support(kern_now, row[None, :], w_box)[0])
    mats, nows = [row, row @ model.Ad], [0.0, end_now]
    if fraction > 0:
        early = rediscretised(model, fraction * model.Ts)
        mats.append(row @ early.Ad)
        nows.append(float(force_support(kernel(early), row[None, :], w_box)[0]))
    rows = np.vstack(mats)
    worst = 0.0
    for pm in previous:
        mp = error_maps(model, pm)
        kern_prev = kernel(pm)
        noise = np.abs(rows @ mp.E_n_cur) @ e_pos + np.abs(rows @ mp.E_n_prev) @ e_pos
        forces = force_support(kern_prev, rows @ mp.E_r, w_box)
        worst = max(worst, *(float(v) + now for v, now in zip(noise + forces, nows, strict=True)))
    return d * (direct + worst)


def _beam_systems(
    cp: ControlParams, bank: SwitchedBank, a_max: float, f_bar: float,
    residuals: Sequence[ResidualSet], lim: float,
) -> list[LinearSystem]:
    """One system per segment model, with the contract ``|d theta_ddot| <= lim`` as mixed rows."""
    U_A = np.vstack([np.eye(2), -np.eye(2)])
    U_b = np.full(4, cp.iy_max)
    systems = []
    for mdl, res in zip(bank.beams, residuals, strict=True):
        Yz, Yu, Ya = theta_ddot_rows(mdl, cp.d)
        systems.append(
            LinearSystem(
                F=mdl.F,
                G=mdl.G,
                E_a=mdl.E_a,
                a_max=np.array([a_max, f_bar]),
                E_w=mdl.E_w @ res.lift_matrix,
                W_A=res.W_A,
                W_b=res.W_b,
                U_A=U_A,
                U_b=U_b,
                Y_z=np.vstack([Yz, -Yz]),
                Y_u=np.vstack([Yu, -Yu]),
                Y_a=np.vstack([Ya, -Ya]),
                Y_b=np.full(4, lim),
            )
        )
    return systems


def _beam_state_constraints(
    lo: float, hi: float, alloc: Allocation, v_max: float
) -> tuple[np.ndarray, np.ndarray]:
    """``|z0 - x theta| <= ey`` at both ends of the head interval ``[lo, hi]`` [m] (linear in
    ``x``, so the ends bound the whole interval), and the theta, speed and angular-rate boxes
    (scaled units; x [m] * theta [urad] = um)."""
    ey = alloc.eps_y_set / UM
    rows, rhs = [], []
    for x in (lo, hi):
        r = np.zeros(5)
        r[0] = 1.0
        r[1] = -x
        rows += [r, -r]
        rhs += [ey, ey]
    Sb_A, Sb_b = _box_rows([1, 2, 3], [alloc.theta_level / UM, (v_max + SPEED_CAP_MARGIN) / MM_S,
                                      THETA_DOT_CAP], 5)
    return np.vstack([np.array(rows), Sb_A]), np.concatenate([rhs, Sb_b])


def beam_problem(
    cp: ControlParams,
    bank: SwitchedBank,
    alloc: Allocation,
    v_max: float,
    a_max: float,
    f_bar: float,
    w_contract: float,
    w_box: tuple[float, float],
    e_meas: float,
    previous: str = "all",
    fraction: float = 0.0,
) -> AxisProblem:
    """The beam-axes set problem, one model per segment sharing one set.

    Parameters
    ----------
    cp : ControlParams
        Machine parameters.
    bank : SwitchedBank
        Head model and one beam model per segment.
    alloc : Allocation
        Set constraints from the budget.
    v_max, a_max : float
        Reference limits of the beam axis [m/s], [m/s^2].
    f_bar : float
        Bound on the known head force ``|f_x|`` [N].
    w_contract : float
        The promise ``|d theta_ddot| <= w_contract`` [m/s^2].
    w_box : (float, float)
        Bound on the unknown generalised forces ``(|F_d1| [N], |F_d2| [N m])``: the force
        budget's totals (:mod:`mpc_gantry.models.force_budget`).
    e_meas : float
        Bound on the error of one encoder reading, ``q/2 + n_bar`` [m].
    previous : str
        Which models each segment's W takes as the model of the step before: ``"all"`` (every
        segment's: sound for any head motion) or ``"neighbours"`` (the segment's own and its two
        neighbours': sound when one step moves the head by less than a segment, which a bank
        with per-segment sets checks, :func:`~mpc_gantry.sets.switching.check_crossing`; a
        machine-wide bank of many segments needs it, docs/theory.md §7.3).
    fraction : float
        A fractional computation delay the problem will be delayed by [samples] (0: none or a
        whole sample): the contract's disturbance margin then covers the switch instant too.

    Raises
    ------
    InputError
        For ``previous`` not one of the two.
    NotCertifiableError
        When the unknown beam disturbance alone breaks the contract.
    """
    if previous not in ("all", "neighbours"):
        raise InputError("previous", previous, "'all' or 'neighbours'")
    w = np.array(w_box, dtype=float)
    # y_N = (y1 + y2)/2 is known to e_meas; theta = asin((y2 - y1)/2L) to e_meas / L [urad].
    # Velocities are rebuilt from two readings by the model of the last step, which after a
    # segment switch is another segment's: every W covers every model as the previous one.
    e_pos = np.array([e_meas / UM, e_meas / cp.L / UM])
    residuals = []
    w_marg = 0.0
    for s, mdl in enumerate(bank.beams):
        prev = (tuple(bank.beams) if previous == "all"
                else tuple(bank.beams[max(s - 1, 0):s + 2]))
        res = measured_residual_set(mdl, w, e_pos, previous=prev)
        w_marg = max(w_marg, _theta_ddot_w_margin(mdl, prev, w, e_pos, cp.d, fraction))
        residuals.append(res)
    lim = w_contract - w_marg
    if lim <= 0:
        raise NotCertifiableError(
            f"the beam disturbance alone moves d*theta_ddot by {w_marg:.3g} m/s^2, more than "
            f"the contract w_contract = {w_contract:.3g} m/s^2"
        )
    systems = _beam_systems(cp, bank, a_max, f_bar, residuals, lim)
    g = bank.grid
    S_A, S_b = _beam_state_constraints(g.lo, g.hi, alloc, v_max)
    # each segment's own interval, for per-segment sets (docs/theory.md §7.2)
    seg_S = tuple(_beam_state_constraints(float(g.edges[i]), float(g.edges[i + 1]), alloc, v_max)
                  for i in range(g.count))
    C_A, C_b = _box_rows([4], [v_max / MM_S], 5)
    centre = len(bank.beams) // 2
    r = (10.0 / cp.iy_max) ** 2
    Q, R = np.diag([1.0, 1.0, 1e-2, 1e-2]), np.eye(2) * r
    K, K_a = tracking_gain(bank.beams[centre], 2, 4, Q, R)
    return AxisProblem(
        axis="y",
        models=tuple(bank.beams),
        systems=tuple(systems),
        residuals=tuple(residuals),
        S_A=S_A,
        S_b=S_b,
        C_A=C_A,
        C_b=C_b,
        K=K,
        K_a=K_a,
        gain_design=GainDesign(centre, 2, 4, Q, R),
        segment_S=seg_S,
        info={
            "w_box_N_Nm": w.tolist(),
            "f_bar_N": f_bar,
            "a_max": a_max,
            "v_max": v_max,
            "theta_ddot_limit_m_s2": lim,
            "theta_ddot_w_margin_m_s2": w_marg,
            "previous_models": previous,
        },
    )


# ---- the problems of a scenario --------------------------------------------------------------


@dataclass(frozen=True)
class ScenarioModels:
    """The machine parameters, segment grid and switched model bank of a scenario.

    Attributes
    ----------
    cp : ControlParams
        Lumped machine parameters.
    grid : SegmentGrid
        Head-position segments.
    bank : SwitchedBank
        Head model and one beam model per segment.
    """

    cp: ControlParams
    grid: SegmentGrid
    bank: SwitchedBank

    @property
    def x_abs(self) -> float:
        """Largest ``|x_m|`` of the head range [m]."""
        return max(abs(self.grid.lo), abs(self.grid.hi))


def scenario_models(scenario: SetScenario, machine: Machine) -> ScenarioModels:
    """Build the models both the computation and the bank loader start from.

    Parameters
    ----------
    scenario : SetScenario
        The scenario (sampling period and segment settings).
    machine : Machine
        The machine.
    """
    cp = machine.control_params()
    st = scenario.sets
    grid = SegmentGrid(st.seg_lo, st.seg_hi, st.seg_count)
    return ScenarioModels(cp=cp, grid=grid, bank=SwitchedBank.build(cp, scenario.Ts, grid))


def head_force_bound(cp: ControlParams, v_head_max: float) -> float:
    """Bound on the known head force ``|f_x|`` [N] for head speeds up to ``v_head_max`` [m/s]."""
    return cp.kx * cp.ix_max + cp.bx * v_head_max
