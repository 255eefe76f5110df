"""The operating envelope of a scenario and the force budget over it (docs/theory.md §5.4).

The budget is bounded over the envelope the sets' state constraints impose, with the true speeds
(the sets hold the speeds rebuilt from the encoders, whose error depends on W, and W on the budget:
:func:`scenario_budget` iterates the two to a fixed point). With one sample of delay the beam's head
force is predicted one sample ahead, and the prediction's error, which the head's W bounds, is a
term too.
"""

from __future__ import annotations

import numpy as np

from mpc_gantry.errors import NotCertifiableError
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.models.budget import Allocation, allocate
from mpc_gantry.models.disturbance import measured_residual_set, velocity_error_bound
from mpc_gantry.models.force_budget import Envelope, ForceBudget, force_budget
from mpc_gantry.models.lti import MM_S, UM, AxisModel

from .delayed import (
    delay_fraction,
    delay_samples,
)
from .problems import (
    SPEED_CAP_MARGIN,
    THETA_DOT_CAP,
    ScenarioModels,
    SetScenario,
    head_force_bound,
)

__all__ = [
    "SPEED_ERROR_ROUNDING",
    "apriori_envelope",
    "encoder_error",
    "head_force_prediction_error",
    "intra_sample_excursion",
    "scenario_allocation",
    "scenario_budget",
    "speed_errors",
]


def encoder_error(machine: Machine) -> float:
    """Bound on the error of one encoder reading [m]: half the step plus the declared noise."""
    return 0.5 * machine.control_params().encoder_m + machine.uncertainty.noise_bound_m


def apriori_envelope(
    scenario: SetScenario, sm: ScenarioModels, e_meas: float,
    speed_errors: tuple[float, float, float] = (0.0, 0.0, 0.0), f_x_prediction_error: float = 0.0,
    hold_samples: float = 1.0,
) -> Envelope:
    """The operating envelope the state constraints of the sets impose (sound a priori: a set
    lies inside its constraints, so its extents never exceed these).

    Parameters
    ----------
    scenario : SetScenario
        Feed limits, contract and angle level.
    sm : ScenarioModels
        Models and segment grid.
    e_meas : float
        Encoder error bound [m] (the angle the sets hold is measured).
    speed_errors : (float, float, float)
        Bounds on the errors of the rebuilt head speed [m/s], beam speed [m/s] and beam rate
        [rad/s]: the sets hold the rebuilt speeds, the budget needs the true ones.
    f_x_prediction_error : float
        Bound on the error of the head force predicted one sample ahead [N] (delay only).
    hold_samples : float
        How long the known head force is held after its speed was measured [samples].
    """
    st = scenario.sets
    v_x, v_y = scenario.feed.v_max
    g = sm.grid
    ex, ey, eth = speed_errors
    x_dot = v_x + SPEED_CAP_MARGIN + ex
    # Within a step the beam model of the segment the head was measured in acts while the head
    # moves on by up to x_dot * Ts (past the segment's edge in a crossing step, past the range's
    # end in the last one), and the measured position is off by up to e_meas: the mismatch
    # terms are bounded over that distance, not over half a segment (docs/theory.md §7.2).
    travel = x_dot * scenario.Ts + e_meas
    return Envelope(
        x_abs=sm.x_abs + travel,
        half_segment=0.5 * (g.hi - g.lo) / g.count + travel,
        x_dot=x_dot,
        y_dot=v_y + SPEED_CAP_MARGIN + ey,
        theta=st.theta_level + e_meas / sm.cp.L,
        theta_dot=THETA_DOT_CAP * MM_S + eth,
        d_theta_ddot=st.w_contract,
        Ts=scenario.Ts,
        x_dot_error=ex,
        f_x_prediction_error=f_x_prediction_error,
        hold_samples=hold_samples,
        source="the sets' state constraints",
    )


def speed_errors(sm: ScenarioModels, budget: ForceBudget, e_meas: float
                 ) -> tuple[float, float, float]:
    """Bounds on the errors of the speeds rebuilt from the encoders, for the W of ``budget``.

    Parameters
    ----------
    sm : ScenarioModels
        Models (every beam model may have rebuilt the speed).
    budget : ForceBudget
        The budget whose totals are the continuous disturbance box.
    e_meas : float
        Encoder error bound [m].

    Returns
    -------
    (float, float, float)
        Head speed [m/s], beam speed [m/s], beam rate [rad/s].
    """
    e = e_meas / UM
    ex = velocity_error_bound(sm.bank.head, np.array([budget.head_box]), np.array([e]))[0]
    e_pos = np.array([e, e / sm.cp.L])
    ey = np.max([velocity_error_bound(b, np.array(budget.beam_box), e_pos) for b in sm.bank.beams],
                axis=0)
    return float(ex) * MM_S, float(ey[0]) * MM_S, float(ey[1]) * MM_S


def head_force_prediction_error(sm: ScenarioModels, budget: ForceBudget, e_meas: float) -> float:
    """Bound on ``bx |v_x(k+1) - v_hat_x(k+1|k)|`` [N]: with one sample of delay the beam's head
    force is predicted from the head's measured state, and the prediction misses the head's
    velocity residual, which the head W bounds (its velocity part is ``lift`` times the position
    residual).

    Parameters
    ----------
    sm : ScenarioModels
        Models.
    budget : ForceBudget
        The budget whose head total is the head's disturbance box.
    e_meas : float
        Encoder error bound [m].
    """
    res = measured_residual_set(sm.bank.head, np.array([budget.head_box]), np.array([e_meas / UM]))
    delta = float(np.max(res.W_b[res.W_A[:, 0] != 0] / np.abs(res.W_A[res.W_A[:, 0] != 0, 0])))
    return sm.cp.bx * abs(float(res.lift_matrix[1, 0])) * delta * MM_S


#: Relative step by which the speed-error iterate is rounded up, so that the fixed point below
#: is reached in a few iterations (the budget grows with the speed errors, and they with it).
SPEED_ERROR_ROUNDING = 1e-3


def scenario_budget(scenario: SetScenario, machine: Machine, sm: ScenarioModels) -> ForceBudget:
    """The force budget of a scenario over its a-priori envelope (docs/theory.md §5).

    The true speeds the budget is bounded over are the sets' speed caps plus the error of the
    rebuilt speeds, which depends on W and so on the budget: iterated until the errors the
    budget implies are within those it assumed (``check_consistency`` checks it again).

    Parameters
    ----------
    scenario : SetScenario
        The scenario (envelope, safety factor).
    machine : Machine
        The machine with its declared uncertainty.
    sm : ScenarioModels
        Models and segment grid.

    Raises
    ------
    NotCertifiableError
        When the iteration does not settle (the speed errors grow without bound).
    """
    e_meas = encoder_error(machine)
    errs = (0.0, 0.0, 0.0)
    f_err = 0.0
    delay = delay_samples(machine)
    # a fraction f: the head force the beam sees is fixed from the speed measured at k (or, with
    # a whole sample more, predicted for k + 1) and acts for (1 + f) Ts after it (theory §8.6)
    fraction = delay_fraction(machine)
    hold = 1.0 + fraction
    for _ in range(50):
        env = apriori_envelope(scenario, sm, e_meas, errs, f_err, hold)
        budget = force_budget(sm.cp, machine.uncertainty, env, scenario.sets.safety_factor)
        need = speed_errors(sm, budget, e_meas)
        f_need = head_force_prediction_error(sm, budget, e_meas) if delay else 0.0
        if all(n <= a for n, a in zip(need, errs, strict=True)) and f_need <= f_err:
            return budget
        f_err = max(f_err, f_need * (1.0 + SPEED_ERROR_ROUNDING))
        up = [max(a, n * (1.0 + SPEED_ERROR_ROUNDING)) for n, a in zip(need, errs, strict=True)]
        errs = (up[0], up[1], up[2])
    raise NotCertifiableError("the errors of the speeds rebuilt from the encoders and the force "
                              "budget do not settle to a fixed point")


def _row_bound(model: AxisModel, row: int, xi_env: np.ndarray, u_max: np.ndarray,
               f_max: float, w_box: np.ndarray) -> float:
    """``max |xi_dot[row]|`` of the continuous model over the envelope (SI units)."""
    # positions enter no acceleration row of these models (free masses, the stiffness acts on
    # the angle): refuse rather than guess a bound on an absolute position
    pos = np.isinf(xi_env)
    if np.any(np.abs(model.Ac[row, pos]) > 0):
        raise NotCertifiableError(f"{model.axis} model row {row} depends on an absolute position")
    env = np.where(pos, 0.0, xi_env)
    acc = (np.abs(model.Ac[row]) @ env + np.abs(model.Bc[row]) @ u_max
           + np.abs(model.Bc_w[row]) @ w_box)
    if model.Bc_known.size:
        acc += float(np.abs(model.Bc_known[row]).sum()) * f_max
    return float(acc)


def intra_sample_excursion(
    sm: ScenarioModels, budget: ForceBudget, a_ref: tuple[float, float], fraction: float = 0.0,
) -> tuple[float, float]:
    """How far the tool-point errors can move past their sampled bounds between two samples [m].

    Between samples k and k + 1 an error e(t) with ``|e''| <= A`` stays within its linear
    interpolant plus ``A Ts^2 / 8``, and the interpolant within ``max(|e_k|, |e_k+1|)``; so the
    certified bound at the samples plus ``A Ts^2 / 8`` holds at every instant (docs/theory.md
    §4.4). ``A`` bounds the tool point's acceleration plus the reference's: the continuous
    models' acceleration rows over the envelope, the input limits and the budget's disturbance
    box (which bounds every difference between the plant and the model there), and the rotation
    terms of the exact kinematics ``x_e = x_m cos(theta) + d sin(theta)``, ``y_e = y_N +
    x_m sin(theta) - d cos(theta)`` differentiated twice.

    Parameters
    ----------
    sm : ScenarioModels
        Models (every beam model) and the head range.
    budget : ForceBudget
        The budget the sets' W comes from, with its envelope.
    a_ref : (float, float)
        Bounds on the reference accelerations of the head and beam axes [m/s^2].
    fraction : float
        A fractional computation delay [samples]: the models then track the reference run
        ``f Ts`` late, sampled on the path's chords (theory §8.6), which lie within
        ``a_ref Ts^2 / 8`` of the path per axis; that chord term is added.

    Returns
    -------
    (float, float)
        Excursions of the head-axis and beam-axis tool-point errors [m].
    """
    env, cp = budget.envelope, sm.cp
    inf = np.inf
    head = sm.bank.head
    x_dd = _row_bound(head, 1, np.array([inf, env.x_dot]), np.array([cp.ix_max]), 0.0,
                      np.array([budget.head_box]))
    f_bar = head_force_bound(cp, env.x_dot)
    xi_y = np.array([inf, env.y_dot, env.theta, env.theta_dot])
    u_y = np.array([cp.iy_max, cp.iy_max])
    w_y = np.array(budget.beam_box)
    y_dd = max(_row_bound(m, 1, xi_y, u_y, f_bar, w_y) for m in sm.bank.beams)
    th_dd = max(_row_bound(m, 3, xi_y, u_y, f_bar, w_y) for m in sm.bank.beams)
    s_th, th_d, x_abs, d = np.sin(env.theta), env.theta_dot, env.x_abs, abs(cp.d)
    acc_x = (a_ref[0] + x_dd + 2 * env.x_dot * th_d * s_th + x_abs * (th_dd * s_th + th_d**2)
             + d * (th_dd + th_d**2 * s_th))
    acc_y = (a_ref[1] + y_dd + x_dd * s_th + 2 * env.x_dot * th_d + x_abs * (th_dd + th_d**2 * s_th)
             + d * (th_dd * s_th + th_d**2))
    k = env.Ts**2 / 8.0
    if fraction > 0:
        acc_x += a_ref[0]
        acc_y += a_ref[1]
    return float(k * acc_x), float(k * acc_y)


def scenario_allocation(
    scenario: SetScenario, machine: Machine, sm: ScenarioModels,
    eps_x: float | None = None, eps_y: float | None = None, budget: ForceBudget | None = None,
) -> tuple[float, ForceBudget, Allocation]:
    """The reading error, the force budget and the sets' constraints of a scenario: what every
    set computation of it starts from.

    Parameters
    ----------
    scenario : SetScenario
        The scenario (tolerances, ``theta_level``, feed limits for the intra-sample room).
    machine : Machine
        The machine with its declared uncertainty.
    sm : ScenarioModels
        Models and segment grid.
    eps_x, eps_y : float, optional
        Tracking tolerances [m] overriding the scenario's (the tolerance search).
    budget : ForceBudget, optional
        The budget to allocate for instead of the one over the a-priori envelope (the holding
        test's budget over the smallest envelope, :mod:`mpc_gantry.sets.ceiling`).

    Returns
    -------
    e_meas : float
        Bound on one encoder reading's error, ``q/2 + n_bar`` [m].
    budget : ForceBudget
        The force budget over the a-priori envelope.
    alloc : Allocation
        The sets' constraints, the room the errors need between samples kept out of them.
    """
    e_meas = encoder_error(machine)
    budget = scenario_budget(scenario, machine, sm) if budget is None else budget
    a_ref = scenario.feed.a_max
    intra = intra_sample_excursion(sm, budget, (float(a_ref[0]), float(a_ref[1])),
                                   delay_fraction(machine))
    tol = scenario.tolerance
    cp = sm.cp
    # the budget's quantisation argument q/2 becomes the whole reading error q/2 + n_bar
    alloc = allocate(tol.eps_x if eps_x is None else eps_x, tol.eps_y if eps_y is None else eps_y,
                     scenario.sets.theta_level, cp.d, cp.L, 2.0 * e_meas, sm.x_abs, intra)
    return e_meas, budget, alloc
