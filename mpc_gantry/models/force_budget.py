"""The force budget: every effect the control-oriented models leave out, as a bounded generalised
force over the operating envelope (docs/theory.md §5 and §10).

Write the machine as ``M(p) q_ddot + C(p) q_dot + K(p) q = B(p) u + f_ext + c(q, q_dot)`` and the
models with the nominal ``p0``. Moved to the nominal left-hand side, the difference is a
generalised force

    f = (B - B0) u - (M - M0) q_ddot - (C - C0) q_dot - (K - K0) q + f_ext + (c - c_lin),

which the models see as their continuous disturbance: the head's ``F_dx`` [m/s^2] (Y(10) is
written per unit mass) and the beam's ``(F_d1 [N], F_d2 [N m])`` (Y(11)-(12) with the head force as
a known input, docs/theory.md §1). Each term is bounded by interval arithmetic over

* the declared parameter box (:class:`~mpc_gantry.machine.uncertainty.Uncertainty`),
* the input limits,
* an :class:`Envelope` of speeds, angles and accelerations: either the a-priori box of the
  state constraints the sets are computed in (always sound: a set lies inside its constraints), or
  the extents of computed sets (tighter; then the caller must check the fixed point: the sets
  computed with this budget must imply no larger budget).

:func:`force_budget` returns the terms with their value, unit and source; their sums are the
half-widths of the continuous disturbance box that :func:`mpc_gantry.models.disturbance.
residual_set` turns into the exact intra-sample residual set W. One explicit, named
``safety_factor`` may scale the whole budget; nothing else is a margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mpc_gantry.machine.parameters import ControlParams
from mpc_gantry.machine.uncertainty import Uncertainty
from mpc_gantry.validation import check_number

__all__ = ["BudgetTerm", "Envelope", "ForceBudget", "force_budget"]

#: The three disturbance channels: head [m/s^2], beam translation [N], beam rotation [N m].
CHANNELS = {"x": "m/s^2", "y.F_d1": "N", "y.F_d2": "N m"}


@dataclass(frozen=True)
class BudgetTerm:
    """One bounded effect on one disturbance channel.

    Attributes
    ----------
    axis : str
        ``"x"`` (head, per unit mass), ``"y.F_d1"`` (beam translation) or ``"y.F_d2"`` (beam
        rotation).
    term : str
        What the effect is.
    value : float
        Its bound over the envelope, in ``unit``.
    unit : str
        ``"m/s^2"``, ``"N"`` or ``"N m"``.
    source : str
        The declared numbers it comes from.
    """

    axis: str
    term: str
    value: float
    unit: str
    source: str


@dataclass(frozen=True)
class Envelope:
    """Where the machine operates while the certificate holds (SI units, magnitudes).

    Attributes
    ----------
    x_abs : float
        Largest head position ``|x_m|`` [m].
    half_segment : float
        Largest distance ``|x_m - x_bar_m|`` of the head from its segment's operating point [m].
    x_dot : float
        Largest head speed [m/s].
    y_dot : float
        Largest beam speed [m/s].
    theta : float
        Largest beam angle [rad].
    theta_dot : float
        Largest beam angular rate [rad/s].
    d_theta_ddot : float
        Largest ``d |theta_ddot|`` [m/s^2] (the contract the beam set enforces).
    Ts : float
        Sampling period [s].
    x_dot_error : float
        Largest error of the head speed the controller rebuilds from its encoders [m/s]; the
        known head force ``kx i_x - bx x_dot_m`` carries ``bx`` times it (the speeds above already
        include it: they bound the true speeds).
    f_x_prediction_error : float
        With one sample of delay the beam's known head force is predicted one sample ahead from
        the head's measured state; the bound on the prediction's error [N] (0 without delay).
    hold_samples : float
        How long after the head speed it uses was measured the known head force acts, at most
        [samples]: 1, or ``1 + f`` with a fractional delay ``f`` (the force fixed at ``k`` acts
        until ``k + 1 + f``; docs/theory.md §8.6).
    source : str
        Where the envelope comes from ("constraint box", "computed sets").
    """

    x_abs: float
    half_segment: float
    x_dot: float
    y_dot: float
    theta: float
    theta_dot: float
    d_theta_ddot: float
    Ts: float
    x_dot_error: float = 0.0
    f_x_prediction_error: float = 0.0
    hold_samples: float = 1.0
    source: str = "constraint box"

    def __post_init__(self) -> None:
        for name in ("x_abs", "half_segment", "x_dot", "y_dot", "theta", "theta_dot",
                     "d_theta_ddot", "x_dot_error", "f_x_prediction_error"):
            check_number(f"envelope.{name}", getattr(self, name), low=0.0)
        check_number("envelope.hold_samples", self.hold_samples, low=1.0, high=2.0,
                     unit="samples")
        check_number("envelope.Ts", self.Ts, low=0.0, low_open=True, unit="s")


@dataclass(frozen=True)
class ForceBudget:
    """The terms of the budget and the disturbance box they add up to.

    Attributes
    ----------
    terms : tuple of BudgetTerm
        Every bounded effect (before the safety factor).
    safety_factor : float
        The one named factor that scales the whole budget (1 = none).
    envelope : Envelope
        The envelope the terms were bounded over.
    """

    terms: tuple[BudgetTerm, ...]
    safety_factor: float
    envelope: Envelope

    def total(self, axis: str) -> float:
        """Sum of one channel's terms times the safety factor, in the channel's unit.

        Parameters
        ----------
        axis : str
            A key of :data:`CHANNELS`.
        """
        return self.safety_factor * math.fsum(t.value for t in self.terms if t.axis == axis)

    @property
    def head_box(self) -> float:
        """Half-width of the head's continuous disturbance ``|F_dx|`` [m/s^2]."""
        return self.total("x")

    @property
    def beam_box(self) -> tuple[float, float]:
        """Half-widths ``(|F_d1| [N], |F_d2| [N m])`` of the beam's continuous disturbance."""
        return self.total("y.F_d1"), self.total("y.F_d2")

    def dominant(self) -> dict[str, BudgetTerm]:
        """The largest term of each channel."""
        out: dict[str, BudgetTerm] = {}
        for t in self.terms:
            if t.axis not in out or t.value > out[t.axis].value:
                out[t.axis] = t
        return out

    def covers(self, other: ForceBudget) -> bool:
        """True when every channel of this budget is at least that of ``other``.

        Parameters
        ----------
        other : ForceBudget
            The budget implied by the sets computed with this one (the fixed-point check).
        """
        return all(self.total(a) >= other.total(a) for a in CHANNELS)

    def to_list(self) -> list[dict[str, Any]]:
        """``summary.json``'s ``w_budget``: one dict per term, then one total per channel."""
        rows: list[dict[str, Any]] = [
            {"axis": t.axis, "term": t.term, "value": t.value, "unit": t.unit,
             "source": t.source} for t in self.terms
        ]
        for a, unit in CHANNELS.items():
            rows.append({"axis": a, "term": f"total x safety factor {self.safety_factor:g}",
                         "value": self.total(a), "unit": unit,
                         "source": f"sum of the terms above; envelope: {self.envelope.source}"})
        return rows


def _ratio_dev(num: tuple[float, float], den: tuple[float, float], nominal: float) -> float:
    """Largest ``|n/d - nominal|`` over the box ``n in num, d in den`` (d > 0)."""
    cands = [n / d for n in num for d in den]
    return max(abs(c - nominal) for c in cands)


def _dev(box: dict[str, tuple[float, float]], cp: ControlParams, name: str) -> float:
    """Largest ``|p - p0|`` over the declared range of ``name`` (0 when not declared)."""
    if name not in box:
        return 0.0
    lo, hi = box[name]
    nom = float(getattr(cp, name))
    return max(abs(lo - nom), abs(hi - nom))


def _hi(box: dict[str, tuple[float, float]], cp: ControlParams, name: str) -> float:
    return box[name][1] if name in box else float(getattr(cp, name))


def _lo(box: dict[str, tuple[float, float]], cp: ControlParams, name: str) -> float:
    return box[name][0] if name in box else float(getattr(cp, name))


def _drive_forces(unc: Uncertainty, drive: str) -> tuple[float, float, list[str]]:
    """(detent amplitude, other named forces, their sources) on one drive [N]."""
    det = sum(d.amplitude for d in unc.detents if d.drive == drive)
    ext = [f for f in unc.forces if f.drive == drive]
    srcs = [f"uncertainty.detent_{drive}"] if det else []
    srcs += [f"uncertainty.forces.{f.name}" for f in ext]
    return det, sum(f.amplitude for f in ext), srcs


def _head_terms(cp: ControlParams, unc: Uncertainty, box: dict[str, tuple[float, float]],
                env: Envelope, y_ddot: float) -> list[BudgetTerm]:
    me = (_lo(box, cp, "Me"), _hi(box, cp, "Me"))
    kx = (_lo(box, cp, "kx"), _hi(box, cp, "kx"))
    bx = (_lo(box, cp, "bx"), _hi(box, cp, "bx"))
    det, ext, srcs = _drive_forces(unc, "x")
    t = [
        BudgetTerm("x", "acceleration per ampere kx/Me", _ratio_dev(kx, me, cp.kx / cp.Me)
                   * cp.ix_max, "m/s^2", "uncertainty.kx, uncertainty.Me; |i_x| <= i_x_max"),
        BudgetTerm("x", "viscous friction per mass bx/Me", _ratio_dev(bx, me, cp.bx / cp.Me)
                   * env.x_dot, "m/s^2", "uncertainty.bx, uncertainty.Me; head speed envelope"),
        BudgetTerm("x", "Coulomb friction", _hi(box, cp, "coulomb_x") / me[0], "m/s^2",
                   "machine coulomb_x (+ uncertainty.coulomb_x), over the lightest Me"),
        BudgetTerm("x", "detent and named forces", (det + ext) / me[0], "m/s^2",
                   ", ".join(srcs) or "none declared"),
        BudgetTerm("x", "beam rotation d theta_ddot (contract)", env.d_theta_ddot, "m/s^2",
                   "the beam set's promise |d theta_ddot| <= w_contract"),
        BudgetTerm("x", "centripetal x_m theta_dot^2", env.x_abs * env.theta_dot**2, "m/s^2",
                   "head range and beam rate envelope"),
        BudgetTerm("x", "beam acceleration y_ddot_N sin(theta)", y_ddot * math.sin(env.theta),
                   "m/s^2", "beam drive authority and angle envelope"),
    ]
    return t


def _beam_terms(cp: ControlParams, unc: Uncertainty, box: dict[str, tuple[float, float]],
                env: Envelope, y_ddot: float, x_ddot: float) -> list[BudgetTerm]:
    L, d = cp.L, cp.d
    thdd = env.d_theta_ddot / d
    me_hi = _hi(box, cp, "Me")
    dky = _dev(box, cp, "ky")
    dby = _dev(box, cp, "by1") + _dev(box, cp, "by2")
    c_y = _hi(box, cp, "coulomb_y1") + _hi(box, cp, "coulomb_y2")
    det1, ext1, s1 = _drive_forces(unc, "y1")
    det2, ext2, s2 = _drive_forces(unc, "y2")
    det_x, ext_x, sx = _drive_forces(unc, "x")
    drive_f = det1 + det2 + ext1 + ext2
    drive_src = ", ".join(s1 + s2) or "none declared"
    lever = env.y_dot + L * env.theta_dot  # largest drive speed [m/s]
    head_force_err = (_dev(box, cp, "kx") * cp.ix_max + _dev(box, cp, "bx") * env.x_dot
                      + _hi(box, cp, "coulomb_x") + det_x + ext_x)
    f1 = [
        ("force constant ky (both drives)", 2 * dky * cp.iy_max,
         "uncertainty.ky; |i_1|, |i_2| <= i_y_max"),
        ("translating mass Mt", _dev(box, cp, "Mt") * y_ddot,
         "uncertainty.Mt; beam drive authority"),
        ("head-mass coupling Me x_bar_m", _dev(box, cp, "Me") * env.x_abs * thdd,
         "uncertainty.Me; head range; contract on theta_ddot"),
        ("viscous friction by", dby * lever, "uncertainty.by1, by2; drive speed envelope"),
        ("Coulomb friction", c_y, "machine coulomb_y1, coulomb_y2 (+ uncertainty)"),
        ("detent and named forces", drive_f, drive_src),
        ("segment mismatch Me |x_m - x_bar_m| theta_ddot", me_hi * env.half_segment * thdd,
         "segment width; contract on theta_ddot"),
        ("Coriolis 2 Me x_dot_m theta_dot", 2 * me_hi * env.x_dot * env.theta_dot,
         "head speed and beam rate envelope"),
        ("centripetal Me d theta_dot^2", me_hi * d * env.theta_dot**2, "beam rate envelope"),
        ("Me sin(theta) x_ddot_m", me_hi * math.sin(env.theta) * x_ddot,
         "angle envelope; head drive authority"),
    ]
    f2 = [
        ("force constant ky (torque)", 2 * L * dky * cp.iy_max,
         "uncertainty.ky; |i_1|, |i_2| <= i_y_max"),
        ("inertia J0", _dev(box, cp, "J0") * thdd, "uncertainty.J0; contract on theta_ddot"),
        ("head mass in J: Me (x_bar_m^2 - d^2)",
         _dev(box, cp, "Me") * max(env.x_abs**2, d**2) * thdd,
         "uncertainty.Me; head range; contract on theta_ddot"),
        ("head-mass coupling Me x_bar_m (on y_ddot)", _dev(box, cp, "Me") * env.x_abs * y_ddot,
         "uncertainty.Me; beam drive authority"),
        ("torsional stiffness kr", 2 * _dev(box, cp, "kr") * env.theta,
         "uncertainty.kr; angle envelope"),
        ("viscous friction (torque)", L * dby * lever + _dev(box, cp, "c_theta") * env.theta_dot,
         "uncertainty.by1, by2, c_theta; drive speed envelope"),
        ("Coulomb friction (torque)", L * c_y, "machine coulomb_y1, coulomb_y2 (+ uncertainty)"),
        ("detent and named forces (torque)", L * drive_f, drive_src),
        ("head force error d (f_x - f_x nominal)", d * head_force_err,
         "uncertainty.kx, bx, coulomb_x" + (", " + ", ".join(sx) if sx else "")),
        ("segment mismatch Me |x_m - x_bar_m| y_ddot", me_hi * env.half_segment * y_ddot,
         "segment width; beam drive authority"),
        ("Coriolis 2 Me x_m x_dot_m theta_dot", 2 * me_hi * env.x_abs * env.x_dot
         * env.theta_dot, "head range, head speed and beam rate envelope"),
        ("segment mismatch 2 Me x_m |x_m - x_bar_m| theta_ddot",
         2 * me_hi * env.x_abs * env.half_segment * thdd, "head range; segment width"),
        ("held head force over the sample d bx x_ddot Ts", d * _hi(box, cp, "bx") * x_ddot
         * env.Ts * env.hold_samples, "head viscous friction; head drive authority"
         + ("" if env.hold_samples == 1.0 else "; held (1 + f) Ts: fractional delay")),
        ("head force from the rebuilt head speed d bx |v_hat - v|", d * cp.bx * env.x_dot_error,
         "encoder error bound; head W (velocity rebuilt from two readings)"),
        ("head force predicted one sample ahead (delay) d bx |r_v|",
         d * env.f_x_prediction_error, "declared delay; head W (its velocity residual)"),
    ]
    return ([BudgetTerm("y.F_d1", n, v, "N", s) for n, v, s in f1]
            + [BudgetTerm("y.F_d2", n, v, "N m", s) for n, v, s in f2])


def force_budget(cp: ControlParams, unc: Uncertainty, env: Envelope,
                 safety_factor: float = 1.0) -> ForceBudget:
    """Bound every effect the models leave out over the declared box and the envelope.

    Parameters
    ----------
    cp : ControlParams
        Nominal lumped parameters (what the models are built from).
    unc : Uncertainty
        The declared uncertainty (an empty one gives the nominal machine's own unmodelled terms:
        Coulomb friction and the nonlinear couplings).
    env : Envelope
        Speeds, angles and accelerations over which the terms are bounded.
    safety_factor : float
        Scales the whole budget (``>= 1`` to be conservative; 1 = none).

    Returns
    -------
    ForceBudget
    """
    sf = check_number("sets.safety_factor", safety_factor, low=1.0)
    box = unc.box({k: float(getattr(cp, k)) for k in unc.parameters})
    mt_lo, me_lo = _lo(box, cp, "Mt"), _lo(box, cp, "Me")
    det1, ext1, _ = _drive_forces(unc, "y1")
    det2, ext2, _ = _drive_forces(unc, "y2")
    # Accelerations the drives can produce at most (authority bounds; sound whatever the
    # controller does): the beam from both drives' forces against its lightest mass, the head
    # from its force against its lightest mass plus the rotation it rides on.
    lever = env.y_dot + cp.L * env.theta_dot
    y_ddot = (2 * _hi(box, cp, "ky") * cp.iy_max
              + (_hi(box, cp, "by1") + _hi(box, cp, "by2")) * lever
              + _hi(box, cp, "coulomb_y1") + _hi(box, cp, "coulomb_y2")
              + det1 + det2 + ext1 + ext2) / mt_lo
    det_x, ext_x, _ = _drive_forces(unc, "x")
    x_ddot = ((_hi(box, cp, "kx") * cp.ix_max + _hi(box, cp, "bx") * env.x_dot
               + _hi(box, cp, "coulomb_x") + det_x + ext_x) / me_lo + env.d_theta_ddot)
    terms = _head_terms(cp, unc, box, env, y_ddot) + _beam_terms(cp, unc, box, env, y_ddot,
                                                                    x_ddot)
    return ForceBudget(tuple(terms), sf, env)
