"""Feed limits of the reference: the per-axis box of Yuan's Y(17)-(18), optional jerk and feed
(path) limits, and the limits the papers' experiments use.

:class:`FeedLimits` is what :func:`mpc_gantry.motion.reference.time_parameterise` shapes the
reference with and what the sampled :class:`~mpc_gantry.motion.reference.Trajectory` is checked
against; the reference model and its preview game are in docs/theory.md §2.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, cast

from mpc_gantry.errors import InputError
from mpc_gantry.validation import check_number, is_number

__all__ = [
    "FeedLimits",
    "AxisLimits",
    "yuan_limits",
    "garcia_limits",
    "garcia_ballbar_limits",
]


def _positive(name: str, value: Any, unit: str) -> float:
    """A finite number > 0 in ``unit``, refused with an :class:`InputError` naming ``name``."""
    return check_number(name, value, unit=unit, low=0.0, low_open=True)


def _positive_pair(
    value: Any, name: str, unit: str, allow_inf: bool = False
) -> tuple[float, float]:
    """Two numbers > 0 (``inf`` too if ``allow_inf``: no limit on that axis); entry ``i`` is
    refused as ``name[i]``."""
    allowed = f"a pair of positive numbers in {unit}" + (" (inf = no limit)" if allow_inf else "")
    try:
        vals = tuple(value)
    except TypeError:
        raise InputError(name, value, allowed) from None
    if len(vals) != 2:
        raise InputError(name, value, allowed)
    out = []
    for i, v in enumerate(vals):
        if allow_inf and is_number(v) and float(v) == math.inf:
            out.append(math.inf)
        else:
            out.append(_positive(f"{name}[{i}]", v, unit))
    return out[0], out[1]


def _workspace(value: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    allowed = "((x_lo, x_hi), (y_lo, y_hi)) finite, lo < hi, in m"
    try:
        ws = tuple((r[0], r[1]) for r in value)
    except (TypeError, IndexError, KeyError):
        raise InputError("limits.workspace", value, allowed) from None
    ok = len(ws) == 2 and all(
        is_number(lo) and is_number(hi) and math.isfinite(lo) and math.isfinite(hi) and lo < hi
        for lo, hi in ws
    )
    if not ok:
        raise InputError("limits.workspace", value, allowed)
    (x_lo, x_hi), (y_lo, y_hi) = ws
    return (float(x_lo), float(x_hi)), (float(y_lo), float(y_hi))


@dataclass(frozen=True)
class FeedLimits:
    """Per-axis box limits of the reference, Y(17)-(18), plus optional feed (path) limits.

    Parameters
    ----------
    v_max : (float, float)
        Velocity limits (v_bar_x, v_bar_y) [m/s] of the head axis x and the beam axis y.
    a_max : (float, float)
        Acceleration limits (a_bar_x, a_bar_y) [m/s^2].
    j_max : (float, float) or None
        Jerk limits (j_bar_x, j_bar_y) [m/s^3]; ``inf`` for an axis without a jerk limit; None for
        an acceleration-limited (not jerk-limited) profile.
    v_path : float or None
        Feed-rate limit on the speed along the path [m/s] (a cutting speed), or None.
    a_path : float or None
        Limit on the tangential acceleration |s''| [m/s^2] (shapes the profile; not a certified
        quantity), or None.
    workspace : ((float, float), (float, float)) or None
        Allowed ranges of x and y [m] (the position bounds of Y(17)-(18)); the path must lie inside.
    """

    v_max: tuple[float, float]
    a_max: tuple[float, float]
    j_max: tuple[float, float] | None = None
    v_path: float | None = None
    a_path: float | None = None
    workspace: tuple[tuple[float, float], tuple[float, float]] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "v_max", _positive_pair(self.v_max, "limits.v_max", "m/s"))
        object.__setattr__(self, "a_max", _positive_pair(self.a_max, "limits.a_max", "m/s^2"))
        if self.j_max is not None:
            j: tuple[float, float] | None = _positive_pair(
                self.j_max, "limits.j_max", "m/s^3", allow_inf=True
            )
            if j is not None and all(math.isinf(x) for x in j):
                j = None  # no axis is jerk-limited: an acceleration-limited profile
            object.__setattr__(self, "j_max", j)
        if self.v_path is not None:
            object.__setattr__(self, "v_path", _positive("limits.v_path", self.v_path, "m/s"))
        if self.a_path is not None:
            object.__setattr__(self, "a_path", _positive("limits.a_path", self.a_path, "m/s^2"))
        if self.workspace is not None:
            object.__setattr__(self, "workspace", _workspace(self.workspace))

    @classmethod
    def with_jerk_time(
        cls,
        v_max: tuple[float, float],
        a_max: tuple[float, float],
        t_jerk: float | Sequence[float | None] | None,
        **kwargs: Any,
    ) -> FeedLimits:
        """Limits with the jerk given as a jerk time t_j [s] per axis: j_bar = a_bar / t_j (G 2.4).

        Parameters
        ----------
        v_max, a_max : (float, float)
            As in the class [m/s], [m/s^2].
        t_jerk : float or (float or None, float or None)
            Time for the acceleration to go from 0 to a_bar [s] (26.5 ms in G); None or 0 for an
            axis without a jerk limit.
        **kwargs
            Further fields (``v_path``, ``a_path``, ``workspace``).
        """
        a = _positive_pair(a_max, "limits.a_max", "m/s^2")
        allowed_pair = "a jerk time in s or a pair of them"
        tj: tuple[Any, ...]
        if t_jerk is None or is_number(t_jerk):
            tj = (t_jerk, t_jerk)
        else:
            try:
                tj = tuple(cast(Sequence[Any], t_jerk))  # a number or None was handled above
            except TypeError:
                raise InputError("limits.t_jerk", t_jerk, allowed_pair) from None
        if len(tj) != 2:
            raise InputError("limits.t_jerk", t_jerk, allowed_pair)
        j = []
        for i, t in enumerate(tj):
            if t is None or (is_number(t) and t == 0):
                j.append(math.inf)
                continue
            j.append(a[i] / _positive(f"limits.t_jerk[{i}]", t, "s"))
        return cls(v_max=v_max, a_max=a, j_max=(j[0], j[1]), **kwargs)

    def scaled(self, factor: float) -> FeedLimits:
        """Copy with every rate limit (velocity, acceleration, jerk, feed) multiplied by factor.

        Parameters
        ----------
        factor : float
            Scale factor [-] (the retries of the time parameterisation use slightly below 1).
        """
        f = float(factor)

        def sc(x: float | None) -> float | None:
            return None if x is None else x * f

        return replace(
            self,
            v_max=(self.v_max[0] * f, self.v_max[1] * f),
            a_max=(self.a_max[0] * f, self.a_max[1] * f),
            j_max=None if self.j_max is None else (self.j_max[0] * f, self.j_max[1] * f),
            v_path=sc(self.v_path),
            a_path=sc(self.a_path),
        )


#: Former name of :class:`FeedLimits` (the limits are per axis); kept for existing scripts.
AxisLimits = FeedLimits


def yuan_limits(v: float = 0.5, a: float = 5.0, constant_feed: bool = True) -> FeedLimits:
    """Y section V: 0.5 m/s and 5 m/s^2 on both axes.

    Parameters
    ----------
    v : float
        Per-axis velocity limit [m/s].
    a : float
        Per-axis acceleration limit [m/s^2].
    constant_feed : bool
        Also cap the speed along the path at ``v`` (the cut runs at a constant 0.5 m/s, the
        natural reading of "maximum speed 0.5 m/s"). With False only the per-axis box applies and
        the speed along the circle varies (up to about 0.54 m/s away from the axes).
    """
    return FeedLimits(v_max=(v, v), a_max=(a, a), v_path=v if constant_feed else None)


def garcia_limits(t_jerk: float | None = 0.0265, jerk_on_head: bool = False) -> FeedLimits:
    """G section 4.1: 2 m/s and 20 m/s^2 on every axis, jerk time 26.5 ms (1/37.7 Hz).

    Parameters
    ----------
    t_jerk : float or None
        Jerk time [s]; None for no jerk limit (the diagonal test uses zero jerk time).
    jerk_on_head : bool
        G adds the jerk time only to the X1/X2 references (Yuan's beam axis y); True limits the
        head axis x too.
    """
    if t_jerk is None or t_jerk == 0:
        return FeedLimits(v_max=(2.0, 2.0), a_max=(20.0, 20.0))
    return FeedLimits.with_jerk_time(
        (2.0, 2.0), (20.0, 20.0), (t_jerk if jerk_on_head else None, t_jerk)
    )


def garcia_ballbar_limits(radius: float = 0.1, a: float = 16.0) -> FeedLimits:
    """G section 4.2: peak 16 m/s^2 per axis; accelerate over one lap, one lap at constant speed,
    decelerate over one lap.

    The constant speed is the largest the circle allows at the per-axis peak, sqrt(a * rho)
    (1.265 m/s for rho = 0.1 m, G's "1.3 m/s" rounded), and the tangential acceleration is chosen so
    that this speed is reached after one lap: a_t = v^2 / (2 * 2 pi rho) (1.27 m/s^2).

    Parameters
    ----------
    radius : float
        Ballbar radius [m].
    a : float
        Per-axis acceleration limit [m/s^2].
    """
    rho = _positive("radius", radius, "m")
    a = _positive("a", a, "m/s^2")
    v_c = math.sqrt(a * rho)
    return FeedLimits(
        v_max=(2.0, 2.0),
        a_max=(a, a),
        v_path=v_c,
        a_path=v_c**2 / (4.0 * math.pi * rho),
    )
