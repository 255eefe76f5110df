"""The fixed-point check between the sets and the force budget their W came from, and the
budget rounds that shrink W to the sets' own extents (docs/theory.md §5.4).

The budget is bounded over an envelope of speeds, angle and rate; the sets computed for its W
must stay inside an envelope whose budget the used one covers. :func:`check_consistency` checks
it from the sets' arrays (when a pair is computed and again when a stored one is loaded);
:func:`budget_over_sets` gives the budget over the sets' extents that a budget round uses.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Protocol

from mpc_gantry.machine.parameters import Machine
from mpc_gantry.models.force_budget import CHANNELS, Envelope, ForceBudget, force_budget
from mpc_gantry.models.lti import MM_S, UM

from .envelope import encoder_error, speed_errors
from .problems import ScenarioModels

__all__ = [
    "BUDGET_ROUND_GAIN",
    "BUDGET_ROUND_ROOM",
    "Consistency",
    "EXTENT_FIELDS",
    "budget_over_sets",
    "check_consistency",
    "extent_fields",
    "sets_envelope",
    "set_envelope",
]


class _Extents(Protocol):
    """What the check reads of a computed set (:class:`~mpc_gantry.sets.compute.AxisSet`)."""

    @property
    def extents(self) -> dict[str, float]: ...


#: A budget round (``sets.budget_rounds``) is tried only when it shrinks some channel of the
#: budget by at least this fraction: below it the sets would barely change for a whole
#: computation's cost.
BUDGET_ROUND_GAIN = 0.02

#: Relative room a budget round leaves above the previous sets' extents: the sets recomputed for
#: the smaller W come out a little larger at times (measured on the 7-segment declared circle:
#: the head speed extent 566.04 against 565.93 mm/s), and a budget bounded over the extents
#: exactly would then fail its own fixed-point check.
BUDGET_ROUND_ROOM = 0.01


@dataclass(frozen=True)
class Consistency:
    """Whether each assumption one axis' set makes about the other holds, with the numbers.

    Attributes
    ----------
    checks : dict
        ``name -> {"assumed": x, "implied": y, "ok": bool, "unit": str}``.
    """

    checks: dict[str, dict[str, Any]]

    @property
    def ok(self) -> bool:
        """All assumptions hold."""
        return all(c["ok"] for c in self.checks.values())


#: The envelope's fields the sets' extents give (the rest is geometry, contract and timing).
EXTENT_FIELDS = ("x_dot", "y_dot", "theta", "theta_dot")


def extent_fields(used: Envelope, guess: Envelope, room: float = 0.0) -> dict[str, Any]:
    """The extent fields of ``guess`` with relative ``room``, never beyond ``used``'s
    (:data:`EXTENT_FIELDS`; for :func:`dataclasses.replace` of an envelope).

    Parameters
    ----------
    used : Envelope
        The envelope a budget was bounded over (the constraints': sound a priori).
    guess : Envelope
        Smaller speeds, angle and rate (a nearby pair's extents).
    room : float
        Relative room above ``guess`` (dimensionless, >= 0).
    """
    return {k: min(getattr(used, k), (1.0 + room) * getattr(guess, k)) for k in EXTENT_FIELDS}


def sets_envelope(machine: Machine, sm: ScenarioModels, budget: ForceBudget, head: _Extents,
                  beam: _Extents, room: float = 0.0) -> Envelope:
    """The envelope the extents of computed sets imply, with relative ``room`` above them
    (never beyond the envelope ``budget`` used when ``room`` is set; see
    :func:`budget_over_sets` for the parameters)."""
    cp = machine.control_params()
    e_meas = encoder_error(machine)
    used = budget.envelope
    env = set_envelope(used, head, beam, e_meas / cp.L, speed_errors(sm, budget, e_meas))
    if room:
        env = dataclasses.replace(env, **extent_fields(used, env, room))
    return env


def budget_over_sets(machine: Machine, sm: ScenarioModels, budget: ForceBudget, head: _Extents,
                     beam: _Extents, room: float = 0.0) -> ForceBudget:
    """The force budget bounded over the extents of computed sets (what the fixed-point check
    of :func:`check_consistency` compares with the budget the sets were computed for).

    Parameters
    ----------
    machine : Machine
        The machine with its declared uncertainty.
    sm : ScenarioModels
        Models.
    budget : ForceBudget
        The budget the sets were computed for (its envelope's geometry, contract and hold are
        kept; its W gives the rebuilt speeds' errors).
    head, beam : AxisSet or any object with its extents
        The computed sets.
    room : float
        Relative room above the extents (speeds, angle, rate), never beyond the envelope the
        budget used (:data:`BUDGET_ROUND_ROOM` for a budget round; 0 for the check).
    """
    env = sets_envelope(machine, sm, budget, head, beam, room)
    return force_budget(machine.control_params(), machine.uncertainty, env,
                        budget.safety_factor)


def set_envelope(used: Envelope, head: _Extents, beam: _Extents, e_theta: float,
                 speed_err: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Envelope:
    """The operating envelope the computed sets imply (their extents; contract and geometry as
    in the envelope the budget used).

    Parameters
    ----------
    used : Envelope
        The envelope the budget was bounded over.
    head, beam : AxisSet or any object with its extents
        The computed sets.
    e_theta : float
        Error bound of the measured angle the sets hold [rad].
    speed_err : (float, float, float)
        Error bounds of the rebuilt head speed [m/s], beam speed [m/s] and beam rate [rad/s]
        (the sets hold the rebuilt speeds; the budget is over the true ones).
    """
    ex, ey, eth = speed_err
    return Envelope(
        x_abs=used.x_abs,
        half_segment=used.half_segment,
        x_dot=head.extents["x_dot_m"] * MM_S + ex,
        y_dot=beam.extents["y_dot_N"] * MM_S + ey,
        theta=beam.extents["theta"] * UM + e_theta,
        theta_dot=beam.extents["theta_dot"] * MM_S + eth,
        d_theta_ddot=used.d_theta_ddot,
        Ts=used.Ts,
        x_dot_error=ex,
        f_x_prediction_error=used.f_x_prediction_error,
        hold_samples=used.hold_samples,
        source="the computed sets' extents",
    )


def check_consistency(
    machine: Machine, budget: ForceBudget, head: _Extents, beam: _Extents,
    speed_err: tuple[float, float, float],
) -> Consistency:
    """The fixed-point check: the budget the sets were computed for covers the budget their
    own extents imply (docs/theory.md §5).

    The head set's W depends on the beam's angle and rate, the beam's on the head's speed, and
    both on the speeds the sets allow. The budget was bounded over an envelope; re-bounded over
    the extents of the computed sets, no channel may come out larger.

    Parameters
    ----------
    machine : Machine
        The machine with its declared uncertainty.
    budget : ForceBudget
        The budget the sets' W was computed from.
    head, beam : AxisSet or any object with its extents
        The computed sets.
    speed_err : (float, float, float)
        Error bounds of the rebuilt speeds that the budget's W implies
        (:func:`~mpc_gantry.sets.envelope.speed_errors`) [m/s, m/s, rad/s].
    """
    cp = machine.control_params()
    env = set_envelope(budget.envelope, head, beam, encoder_error(machine) / cp.L, speed_err)
    implied = force_budget(cp, machine.uncertainty, env,
                           budget.safety_factor)
    checks: dict[str, dict[str, Any]] = {}
    used_env = budget.envelope
    # the head-force term used the assumed head-speed error; the speeds include all three
    checks["rebuilt head-speed error within the budget's"] = {
        "assumed": used_env.x_dot_error, "implied": speed_err[0], "unit": "m/s",
        "ok": speed_err[0] <= used_env.x_dot_error * (1 + 1e-12),
    }
    for axis, unit in CHANNELS.items():
        used, need = budget.total(axis), implied.total(axis)
        checks[f"budget {axis} covers the sets' own envelope"] = {
            "assumed": used, "implied": need, "unit": unit, "ok": need <= used * (1 + 1e-12),
        }
    return Consistency(checks=checks)
