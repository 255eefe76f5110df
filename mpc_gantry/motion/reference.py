"""Feed limits, time parameterisation of a path, and the sampled reference trajectory.

The certificate of the toolbox assumes that the reference obeys its model Y(16) exactly,
``r(k+1) = A_r r(k) + B_r a(k)`` per axis with ``r = (position, velocity)``. This module therefore
builds the reference *from the model* (DESIGN section 4):

1. a continuous speed profile ``s(t)`` along the path is computed under the per-axis box limits
   Y(17)-(18) (phase-plane forward/backward pass on a fine arc-length grid, or a jerk-limited
   S-curve);
2. positions are samples of the exact path, ``p(k) = path.point(s(k Ts))`` (so every ``p(k)`` lies
   on the path);
3. velocities and accelerations are obtained from the positions through the reference model
   (Euler, the default and Yuan's: forward differences), so the model equation holds to rounding.
   For the exact-ZOH double integrator the samples of a continuous profile cannot be used (see
   :func:`_zoh_run`); on paths of lines the profile is designed directly in discrete time (one LP
   per run between corners), and paths with arcs are refused for ``kind="zoh"``;
4. the limits are checked on the *sampled* result; if the differences exceed them, the profile is
   recomputed with slightly reduced limits (a bounded number of tries) and an ``InputError`` is
   raised if that fails.

Why the Euler construction cannot overshoot (step 4 almost never triggers): the forward difference
``(p(k+1) - p(k)) / Ts`` is the mean of the continuous velocity over ``[t_k, t_k+1]``, the second
difference divided by ``Ts^2`` is an average of the continuous acceleration with a hat kernel, and
the third difference a B-spline average of the jerk (the profile keeps velocity, and for the
jerk-limited profile acceleration, continuous). So a continuous profile within the limits gives
sampled values within them; only the discretisation of the phase-plane pass itself can exceed,
by O(ds^2).

Also here: :class:`ReferenceModel` (Euler or exact-ZOH double integrator) with its maximal
control-invariant set under the box constraints and the admissible inputs Theta^a(r); the derivation
is in the class docstring and in ``docs/references.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_gantry.errors import InputError
from mpc_gantry.motion.paths import Arc, ToolPath

__all__ = [
    "FeedLimits",
    "AxisLimits",
    "Trajectory",
    "ReferenceModel",
    "ReferenceCISet",
    "time_parameterise",
    "yuan_limits",
    "garcia_limits",
    "garcia_ballbar_limits",
    "ON_PATH_TOL",
    "RETRY_FACTORS",
]

FloatArray = NDArray[np.float64]
Kind = Literal["euler", "zoh"]

#: Largest allowed distance of a reference sample from the path [m].
ON_PATH_TOL = 1e-12
#: Relative tolerance of the model equation r(k+1) = A_r r(k) + B_r a(k) (rounding only).
MODEL_RTOL = 1e-12
#: Scale factors applied to all limits on successive tries of :func:`time_parameterise`.
RETRY_FACTORS = (1.0, 1 - 1e-9, 1 - 1e-6, 1 - 1e-5, 1 - 1e-4, 1 - 1e-3, 1 - 1e-2, 0.97, 0.9)
_BIG_X = 1e12  # finite stand-in for "no velocity bound" in the phase plane [m^2/s^2]


# --------------------------------------------------------------------------------------- limits


def _pos_pair(value: Any, name: str, unit: str, allow_inf: bool = False) -> tuple[float, float]:
    allowed = f"a pair of positive numbers in {unit}" + (" (inf = no limit)" if allow_inf else "")
    try:
        vals = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(name, value, allowed) from None
    if len(vals) != 2:
        raise InputError(name, value, allowed)
    for i, v in enumerate(vals):
        ok = v > 0 and (math.isfinite(v) or (allow_inf and v == math.inf))
        if not ok:
            raise InputError(f"{name}[{i}]", v, allowed)
    return vals  # type: ignore[return-value]


def _pos_scalar(value: Any, name: str, unit: str) -> float:
    allowed = f"a positive finite number in {unit}, or None"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(name, value, allowed) from None
    if not (v > 0 and math.isfinite(v)):
        raise InputError(name, value, allowed)
    return v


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
        object.__setattr__(self, "v_max", _pos_pair(self.v_max, "limits.v_max", "m/s"))
        object.__setattr__(self, "a_max", _pos_pair(self.a_max, "limits.a_max", "m/s^2"))
        if self.j_max is not None:
            j = _pos_pair(self.j_max, "limits.j_max", "m/s^3", allow_inf=True)
            if all(math.isinf(x) for x in j):
                j = None  # type: ignore[assignment]
            object.__setattr__(self, "j_max", j)
        if self.v_path is not None:
            object.__setattr__(self, "v_path", _pos_scalar(self.v_path, "limits.v_path", "m/s"))
        if self.a_path is not None:
            object.__setattr__(
                self, "a_path", _pos_scalar(self.a_path, "limits.a_path", "m/s^2")
            )
        if self.workspace is not None:
            allowed = "((x_lo, x_hi), (y_lo, y_hi)) finite, lo < hi, in m"
            try:
                ws = tuple((float(r[0]), float(r[1])) for r in self.workspace)
            except (TypeError, ValueError, IndexError):
                raise InputError("limits.workspace", self.workspace, allowed) from None
            if len(ws) != 2 or not all(
                math.isfinite(lo) and math.isfinite(hi) and lo < hi for lo, hi in ws
            ):
                raise InputError("limits.workspace", self.workspace, allowed)
            object.__setattr__(self, "workspace", ws)

    @classmethod
    def with_jerk_time(
        cls,
        v_max: tuple[float, float],
        a_max: tuple[float, float],
        t_jerk: float | Sequence[float | None],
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
        a = _pos_pair(a_max, "limits.a_max", "m/s^2")
        tj = (t_jerk, t_jerk) if np.isscalar(t_jerk) or t_jerk is None else tuple(t_jerk)
        if len(tj) != 2:
            raise InputError("limits.t_jerk", t_jerk, "a jerk time in s or a pair of them")
        j = []
        for i, t in enumerate(tj):
            if t is None or t == 0:
                j.append(math.inf)
                continue
            tf = float(t)
            if not (tf > 0 and math.isfinite(tf)):
                raise InputError(f"limits.t_jerk[{i}]", t, "a positive finite time in s, or None")
            j.append(a[i] / tf)
        return cls(v_max=v_max, a_max=a, j_max=(j[0], j[1]), **kwargs)

    def scaled(self, factor: float) -> FeedLimits:
        """Copy with every rate limit (velocity, acceleration, jerk, feed) multiplied by factor."""
        f = float(factor)

        def sc(x: Any) -> Any:
            return None if x is None else x * f

        return replace(
            self,
            v_max=(self.v_max[0] * f, self.v_max[1] * f),
            a_max=(self.a_max[0] * f, self.a_max[1] * f),
            j_max=None if self.j_max is None else (self.j_max[0] * f, self.j_max[1] * f),
            v_path=sc(self.v_path),
            a_path=sc(self.a_path),
        )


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
    rho = _pos_scalar(radius, "radius", "m")
    a = _pos_scalar(a, "a", "m/s^2")
    v_c = math.sqrt(a * rho)
    return FeedLimits(
        v_max=(2.0, 2.0),
        a_max=(a, a),
        v_path=v_c,
        a_path=v_c**2 / (4.0 * math.pi * rho),
    )


# ------------------------------------------------------------------------- continuous profiles


@dataclass(frozen=True)
class _Profile:
    """Piecewise-cubic s(t): piece i starts at t0[i] with s0, v0 (=s'), a0 (=s'') and jerk jk."""

    t0: FloatArray
    s0: FloatArray
    v0: FloatArray
    a0: FloatArray
    jk: FloatArray
    t_end: float
    s_end: float

    def s(self, t: FloatArray) -> FloatArray:
        i = np.clip(np.searchsorted(self.t0, t, side="right") - 1, 0, self.t0.size - 1)
        tau = np.clip(t - self.t0[i], 0.0, None)
        val = self.s0[i] + tau * (self.v0[i] + tau * (self.a0[i] / 2 + tau * self.jk[i] / 6))
        # The next piece's start bounds this one (rounding must not run past a stop point).
        upper = np.append(self.s0[1:], self.s_end)[i]
        val = np.minimum(np.maximum(val, self.s0[i]), upper)
        return np.where(t >= self.t_end, self.s_end, val)


def _axis_rows(
    t: FloatArray, c: FloatArray, two_ds: FloatArray, at_end: bool, a_max: tuple[float, float]
) -> list[tuple[FloatArray, FloatArray, FloatArray]]:
    """Acceleration rows gx*x + gu*u <= h of one interval end, both signs, both axes.

    Per-axis acceleration is t_i u + c_i x with x = s'^2, u = s'', c = kappa * (left normal); at the
    far end of the interval x is x_j + 2 ds u.
    """
    rows = []
    for i in range(2):
        gu = t[:, i] + (two_ds * c[:, i] if at_end else 0.0)
        gx = c[:, i]
        h = np.full(t.shape[0], a_max[i])
        rows.append((gx, gu, h))
        rows.append((-gx, -gu, h))
    return rows


def _topp(path: ToolPath, lim: FeedLimits, ds: float) -> _Profile:
    """Time-optimal profile under per-axis box limits by the phase-plane reachability pass.

    The path is cut into intervals of at most ``ds`` (segment boundaries are grid nodes); on each
    interval s'' = u is constant, so x = s'^2 is linear in s. The constraints are imposed at both
    ends of each interval with that interval's segment geometry, giving a small 2-D LP in
    (x_j, u_j).
    A backward pass computes the largest controllable x at each node (zero at corners and at the
    end), and a forward pass from rest takes the largest admissible u that keeps the next node
    controllable.
    """
    # On arcs the constraints between two nodes differ from those at the nodes by O((ds/rho)^2);
    # at most 1/50 rad per interval keeps that below 5e-5 relative.
    n_int = [
        max(1, math.ceil(g.length / (min(ds, 0.02 * g.radius) if isinstance(g, Arc) else ds)))
        for g in path.segments
    ]
    s_nodes = [np.array([0.0])]
    for k, seg in enumerate(path.segments):
        s_nodes.append(path.breaks[k] + np.linspace(0.0, seg.length, n_int[k] + 1)[1:])
        s_nodes[-1][-1] = path.breaks[k + 1]
    s = np.concatenate(s_nodes)
    J = s.size - 1
    seg_of = np.concatenate([np.full(n, k) for k, n in enumerate(n_int)])
    dsj = np.diff(s)
    two_ds = 2.0 * dsj
    t_a = np.empty((J, 2))
    t_b = np.empty((J, 2))
    c_a = np.empty((J, 2))
    c_b = np.empty((J, 2))
    for k, seg in enumerate(path.segments):
        m = seg_of == k
        sa = s[:-1][m] - path.breaks[k]
        sb = s[1:][m] - path.breaks[k]
        for t_arr, c_arr, sl in ((t_a, c_a, sa), (t_b, c_b, sb)):
            tt = seg.tangent(sl)
            kap = seg.curvature(sl)
            t_arr[m] = tt
            c_arr[m] = kap[:, None] * np.column_stack([-tt[:, 1], tt[:, 0]])

    def vel_sq(t: FloatArray) -> FloatArray:
        with np.errstate(divide="ignore", over="ignore"):
            v = np.min(np.array(lim.v_max)[None, :] / np.abs(t), axis=1)
        if lim.v_path is not None:
            v = np.minimum(v, lim.v_path)
        return np.minimum(v**2, _BIG_X)

    zeros = np.zeros(J)
    ones = np.ones(J)
    rows = _axis_rows(t_a, c_a, two_ds, False, lim.a_max)
    rows += _axis_rows(t_b, c_b, two_ds, True, lim.a_max)
    rows.append((ones, zeros, vel_sq(t_a)))  # x_j <= V_a^2
    rows.append((ones, two_ds, vel_sq(t_b)))  # x_j + 2 ds u <= V_b^2
    rows.append((-ones, -two_ds, zeros))  # x_{j+1} >= 0
    if lim.a_path is not None:
        rows.append((zeros, ones, np.full(J, lim.a_path)))
        rows.append((zeros, -ones, np.full(J, lim.a_path)))
    gx = np.column_stack([r[0] for r in rows])
    gu = np.column_stack([r[1] for r in rows])
    h = np.column_stack([r[2] for r in rows])

    # Static bound on x_j: for every (lower row p, upper row q) pair, lower_p(x) <= upper_q(x).
    lower = gu < 0
    upper = ~lower
    alpha = gx[:, None, :] * gu[:, :, None] - gx[:, :, None] * gu[:, None, :]  # [j, p, q]
    beta = h[:, None, :] * gu[:, :, None] - h[:, :, None] * gu[:, None, :]
    # x = u = 0 is always feasible, so beta <= 0 exactly; clamp rounding that would forbid it.
    beta = np.minimum(beta, 0.0)
    valid = lower[:, :, None] & upper[:, None, :] & (alpha < 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        bounds = np.where(valid, beta / np.where(valid, alpha, -1.0), np.inf)
    x_static = np.clip(bounds.min(axis=(1, 2)), 0.0, None)

    # Pairs of each lower row with the controllability row x + 2 ds u <= K_{j+1}: x <= A K + B.
    al = gu - two_ds[:, None] * gx
    ok = lower & (al < 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        coef_k = np.where(ok, gu / np.where(ok, al, -1.0), 0.0)
        coef_0 = np.where(ok, -two_ds[:, None] * h / np.where(ok, al, -1.0), np.inf)

    stop = np.zeros(J + 1, dtype=bool)
    stop[0] = stop[-1] = True
    for i in path.corners:
        stop[int(np.searchsorted(s, path.breaks[i]))] = True
    k_max = np.zeros(J + 1)
    xs = x_static.tolist()
    ck = coef_k.tolist()
    c0 = coef_0.tolist()
    for j in range(J - 1, -1, -1):
        if stop[j]:
            continue
        kn = k_max[j + 1]
        val = xs[j]
        for a_, b_ in zip(ck[j], c0[j], strict=True):
            cand = a_ * kn + b_
            if cand < val:
                val = cand
        k_max[j] = max(val, 0.0)

    # Forward pass from rest.
    up_ok = gu > 1e-12
    x = np.zeros(J + 1)
    gxl, gul, hl, upl = gx.tolist(), gu.tolist(), h.tolist(), up_ok.tolist()
    for j in range(J):
        xj = x[j]
        u_hi = (k_max[j + 1] - xj) / two_ds[j]
        for gxq, guq, hq, okq in zip(gxl[j], gul[j], hl[j], upl[j], strict=True):
            if okq:
                cand = (hq - gxq * xj) / guq
                if cand < u_hi:
                    u_hi = cand
        x[j + 1] = min(max(xj + two_ds[j] * u_hi, 0.0), k_max[j + 1])

    sd = np.sqrt(x)
    denom = sd[:-1] + sd[1:]
    if np.any(denom <= 0):
        j = int(np.argmax(denom <= 0))
        raise InputError(
            "limits",
            lim,
            f"limits that allow motion along the path (the speed is zero on both ends of the "
            f"interval s in [{s[j]:.6g}, {s[j + 1]:.6g}] m)",
        )
    dt = two_ds / denom
    u = (x[1:] - x[:-1]) / two_ds
    t0 = np.concatenate([[0.0], np.cumsum(dt)])
    return _Profile(
        t0=t0[:-1], s0=s[:-1], v0=sd[:-1], a0=u, jk=np.zeros(J), t_end=float(t0[-1]),
        s_end=float(s[-1]),
    )


def _scurve_phases(L: float, V: float, A: float, Jk: float) -> list[tuple[float, float, float]]:
    """Rest-to-rest profile over distance L: list of (duration [s], start accel, jerk).

    Symmetric 7-phase S-curve with limits V [m/s], A [m/s^2], Jk [m/s^3] (inf: trapezoid).
    """

    def accel_phase(v: float) -> tuple[float, float, float]:
        """(time to reach v from rest, accel reached, jerk time) for a symmetric ramp."""
        if math.isinf(Jk):
            return v / A, A, 0.0
        if v * Jk >= A * A:
            return v / A + A / Jk, A, A / Jk
        ar = math.sqrt(v * Jk)
        return 2.0 * math.sqrt(v / Jk), ar, ar / Jk

    T_acc, _, _ = accel_phase(V)
    v_top = V
    if V * T_acc > L:  # two ramps (each covers v T / 2) do not fit: lower the top speed
        # Solve v * T_acc(v) = L in closed form for the case that applies.
        if math.isinf(Jk):
            v_top = math.sqrt(L * A)
        else:
            v_top = (L * math.sqrt(Jk) / 2.0) ** (2.0 / 3.0)  # no constant-acceleration phase
            if v_top * Jk >= A * A:  # A is reached: v^2 / A + v A / J = L
                r = A / Jk
                v_top = 0.5 * A * (-r + math.sqrt(r * r + 4.0 * L / A))
        v_top = min(v_top, V) * (1.0 - 1e-12)  # never past L through rounding
    T_acc, a_r, t_j = accel_phase(v_top)
    t_c = T_acc - 2.0 * t_j
    t_cruise = max(0.0, (L - v_top * T_acc) / v_top)
    ph: list[tuple[float, float, float]] = []
    if t_j > 0:
        ph += [(t_j, 0.0, Jk), (t_c, a_r, 0.0), (t_j, a_r, -Jk)]
        ph += [(t_cruise, 0.0, 0.0)]
        ph += [(t_j, 0.0, -Jk), (t_c, -a_r, 0.0), (t_j, -a_r, Jk)]
    else:
        ph += [(T_acc, a_r, 0.0), (t_cruise, 0.0, 0.0), (T_acc, -a_r, 0.0)]
    return [p for p in ph if p[0] > 0]


def _run_limits(
    path: ToolPath, segs: list[int], lim: FeedLimits
) -> tuple[float, float, float, float]:
    """Scalar (L, V, A, J) along a run of segments without curvature jumps.

    Lines: the exact per-axis scaling along the fixed direction t (V = min v_bar_i / |t_i|, ...).
    Arcs (curvature kappa): per-axis values are bounded by the Euclidean norms,
    |a| = sqrt(s''^2 + kappa^2 s'^4) and
    |j| <= sqrt((s''' + kappa^2 s'^3)^2 + 9 kappa^2 s'^2 s''^2),
    and (V, A_t, J_t) are chosen on a grid to minimise the run's duration under those bounds.
    """
    L = float(sum(path.segments[k].length for k in segs))
    vmax = np.array(lim.v_max)
    amax = np.array(lim.a_max)
    jmax = np.array(lim.j_max if lim.j_max is not None else (math.inf, math.inf))
    if not any(isinstance(path.segments[k], Arc) for k in segs):
        t = np.abs(path.segments[segs[0]].tangent(0.0)[0])
        with np.errstate(divide="ignore", over="ignore"):
            V = float(np.min(vmax / t))
            A = float(np.min(amax / t))
            Jk = float(np.min(jmax / t))
        if lim.v_path is not None:
            V = min(V, lim.v_path)
        if lim.a_path is not None:
            A = min(A, lim.a_path)
        return L, V, A, Jk
    kap = max(abs(float(path.segments[k].curvature(0.0)[0])) for k in segs)
    vm, am, jm = float(vmax.min()), float(amax.min()), float(jmax.min())
    v_cap = min(vm, math.sqrt(am / kap))
    if lim.v_path is not None:
        v_cap = min(v_cap, lim.v_path)
    best: tuple[float, float, float, float] | None = None
    best_T = math.inf
    for fv in np.linspace(0.02, 1.0, 50):
        V = fv * v_cap
        a_room = math.sqrt(max(am * am - (kap * V * V) ** 2, 0.0))
        for fa in np.linspace(0.02, 1.0, 25):
            A = fa * a_room
            if lim.a_path is not None:
                A = min(A, lim.a_path)
            if A <= 0:
                continue
            j_room = jm * jm - 9.0 * (kap * V * A) ** 2
            if j_room <= 0:
                continue
            Jk = math.sqrt(j_room) - kap * kap * V**3
            if Jk <= 0:
                continue
            T = sum(p[0] for p in _scurve_phases(L, V, A, Jk))
            if T < best_T:
                best_T, best = T, (L, V, A, Jk)
    if best is None:
        raise InputError("limits.j_max", lim.j_max, "a jerk limit that admits motion on the arcs")
    return best


def _jerk_profile(path: ToolPath, lim: FeedLimits) -> _Profile:
    """Jerk-limited profile: a rest-to-rest S-curve on every run between curvature jumps.

    The acceleration vector s'' t + kappa s'^2 n jumps wherever the curvature does unless the speed
    is zero there, so with a jerk limit the feed stops at corners and at curvature jumps (a line
    entering an arc). Within a run the profile is the 7-phase S-curve with the scalar limits of
    :func:`_run_limits`.
    """
    cuts = [0, *path.curvature_breaks, len(path.segments)]
    t0, s0, v0, a0, jk = [], [], [], [], []
    t_now = 0.0
    for r in range(len(cuts) - 1):
        segs = list(range(cuts[r], cuts[r + 1]))
        L, V, A, Jk = _run_limits(path, segs, lim)
        s_base = float(path.breaks[cuts[r]])
        s_c, v_c = 0.0, 0.0
        for dur, a_start, j in _scurve_phases(L, V, A, Jk):
            t0.append(t_now)
            s0.append(s_base + min(max(s_c, 0.0), L))
            v0.append(max(v_c, 0.0))
            a0.append(a_start)
            jk.append(j)
            s_c += dur * (v_c + dur * (a_start / 2 + dur * j / 6))
            v_c += dur * (a_start + dur * j / 2)
            t_now += dur
    return _Profile(
        t0=np.array(t0), s0=np.array(s0), v0=np.array(v0), a0=np.array(a0), jk=np.array(jk),
        t_end=t_now, s_end=path.length,
    )


# --------------------------------------------------------------------------------- trajectory


def _euler_va(p: FloatArray, Ts: float) -> tuple[FloatArray, FloatArray]:
    """Velocities and accelerations that make the Euler model Y(16) hold for positions p:
    forward differences (v[K] = a[K] = 0, which the rest padding makes exact)."""
    K = p.shape[0] - 1
    v = np.zeros_like(p)
    a = np.zeros_like(p)
    v[:K] = np.diff(p, axis=0) / Ts
    a[:K] = np.diff(v, axis=0) / Ts
    return v, a


def _zoh_run(L: float, V: float, A: float, Jk: float, Ts: float) -> FloatArray:
    """Rest-to-rest acceleration sequence [m/s^2] of the ZOH double integrator over distance L.

    The exact ZOH construction cannot take samples of a continuous profile (the positions then
    force v(k+1) = 2 (p(k+1) - p(k)) / Ts - v(k), whose undamped alternating mode makes the
    acceleration chatter and the final velocity nonzero). Along a line the profile is designed in
    discrete time instead: the shortest n for which an LP (HiGHS) finds a_0..a_{n-1} with
    |a| <= A, 0 <= v <= V, |a(k+1) - a(k)| <= Jk Ts (from and back to a = 0), v_n = 0, s_n = L.
    The LP uses limits reduced by 1e-7 so that the least-norm correction that makes the two end
    equalities hold in floating point stays inside the limits.
    """
    from scipy.optimize import linprog

    shrink = 1.0 - 1e-7
    T_cont = sum(p[0] for p in _scurve_phases(L, V, A, Jk))
    n0 = max(1, math.ceil(T_cont / Ts))
    for n in range(max(1, n0 - 3), n0 + 200):
        idx = np.arange(n)
        # v_k = Ts * sum_{i<k} a_i  (k = 1..n-1); s_n = Ts^2 sum_i a_i (n - i - 1/2).
        low = (idx[:, None] > idx[None, :]).astype(float)[1:]  # rows k = 1..n-1
        rows = [low * (Ts / V), -low]
        rhs = [np.full(n - 1, shrink), np.zeros(n - 1)]
        if math.isfinite(Jk):
            D = np.zeros((n + 1, n))
            D[idx, idx] = 1.0
            D[idx + 1, idx] -= 1.0  # a_i - a_{i-1} with a_{-1} = a_n = 0
            rows += [D / (Jk * Ts), -D / (Jk * Ts)]
            rhs += [np.full(n + 1, shrink), np.full(n + 1, shrink)]
        w = (n - idx - 0.5) * Ts * Ts
        A_eq = np.vstack([np.ones(n) / n, w / L])
        b_eq = np.array([0.0, 1.0])
        res = linprog(
            np.zeros(n), A_ub=np.vstack(rows), b_ub=np.concatenate(rhs), A_eq=A_eq, b_eq=b_eq,
            bounds=[(-A * shrink, A * shrink)] * n, method="highs",
        )
        if res.status != 0:
            continue
        a = res.x
        M = np.vstack([np.ones(n), w])
        a = a + M.T @ np.linalg.solve(M @ M.T, np.array([0.0, L]) - M @ a)
        return a
    raise InputError("limits", (V, A, Jk), f"limits that let the ZOH reference cover {L} m")


def _zoh_samples(
    path: ToolPath, lim: FeedLimits, Ts: float, pad: tuple[int, int]
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(s, p, v, a) of a ZOH reference on a path of lines: one discrete-time LP per run between
    corners, one rest sample between runs. Per axis v = t * speed and a = t * acceleration."""
    if any(isinstance(g, Arc) for g in path.segments):
        raise InputError(
            "kind",
            "zoh",
            "'euler' for paths with arcs (the exact-ZOH reference is designed in discrete time "
            "only on lines; sampling a continuous profile on a curve makes its input chatter)",
        )
    cuts = [0, *path.curvature_breaks, len(path.segments)]
    alpha = [np.zeros(pad[0])]
    tang = [np.zeros((pad[0], 2))]
    ends = []
    for r in range(len(cuts) - 1):
        segs = list(range(cuts[r], cuts[r + 1]))
        L, V, A, Jk = _run_limits(path, segs, lim)
        a_r = _zoh_run(L, V, A, Jk, Ts)
        alpha += [a_r, np.zeros(1)]
        tang += [np.broadcast_to(path.segments[segs[0]].tangent(0.0)[0], (a_r.size, 2)),
                 np.zeros((1, 2))]
        ends.append((sum(a.size for a in alpha) - 1, float(path.breaks[cuts[r + 1]])))
    alpha.append(np.zeros(pad[1]))
    tang.append(np.zeros((pad[1], 2)))
    al = np.concatenate(alpha)
    tg = np.concatenate(tang)
    K = al.size
    s = np.zeros(K + 1)
    sp = np.zeros(K + 1)
    k_end = dict(ends)
    for k in range(K):
        s[k + 1] = s[k] + Ts * sp[k] + 0.5 * Ts * Ts * al[k]
        sp[k + 1] = sp[k] + Ts * al[k]
        if k + 1 in k_end:  # end of a run: exactly at the corner, exactly at rest
            s[k + 1] = k_end[k + 1]
            sp[k + 1] = 0.0
    s[-1] = path.length
    p = path.point(s)
    v = np.zeros((K + 1, 2))
    a = np.zeros((K + 1, 2))
    v[:K] = tg * sp[:K, None]
    a[:K] = tg * al[:, None]
    return s, p, v, a


@dataclass(frozen=True)
class Trajectory:
    """A sampled reference generated by the reference model (DESIGN section 4).

    Attributes
    ----------
    Ts : float
        Sampling period [s].
    t : ndarray, shape (K+1,)
        Sample times k*Ts [s].
    p : ndarray, shape (K+1, 2)
        Positions (x^d, y^d) [m], exact samples of the path.
    v : ndarray, shape (K+1, 2)
        Reference velocities [m/s] (v[K] = 0).
    a : ndarray, shape (K+1, 2)
        Reference accelerations, the model input [m/s^2] (a[K] = 0).
    s : ndarray, shape (K+1,)
        Arc length of each sample [m].
    path : ToolPath
    limits : FeedLimits
        The limits the trajectory is checked against (the user's, not the reduced retry ones).
    kind : {"euler", "zoh"}
        Reference model the samples satisfy.
    limit_factor : float
        Factor by which the limits were reduced when the profile was computed (1.0: none).
    """

    Ts: float
    t: FloatArray
    p: FloatArray
    v: FloatArray
    a: FloatArray
    s: FloatArray
    path: ToolPath
    limits: FeedLimits
    kind: str = "euler"
    limit_factor: float = 1.0
    model: ReferenceModel = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # Read-only copies: the certificate assumes exactly these samples, so they must not be
        # edited in place after the checks.
        for name in ("t", "p", "v", "a", "s"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "model", ReferenceModel(self.Ts, self.kind))

    @property
    def K(self) -> int:
        """Index of the last sample."""
        return self.t.size - 1

    @property
    def duration(self) -> float:
        """Total duration including the rest padding [s]."""
        return float(self.t[-1])

    @property
    def jerk(self) -> FloatArray:
        """Sampled jerk (a(k+1) - a(k)) / Ts [m/s^3], shape (K, 2)."""
        return np.diff(self.a, axis=0) / self.Ts

    def axis(self, i: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(position [m], velocity [m/s], acceleration [m/s^2]) arrays of axis i (0 = x, 1 = y)."""
        if i not in (0, 1):
            raise InputError("axis", i, "0 (head axis x) or 1 (beam axis y)")
        return self.p[:, i].copy(), self.v[:, i].copy(), self.a[:, i].copy()

    def reference_state(self, k: int, axis: int) -> FloatArray:
        """r(k) = (position [m], velocity [m/s]) of one axis; k beyond K holds the final rest."""
        if axis not in (0, 1):
            raise InputError("axis", axis, "0 (head axis x) or 1 (beam axis y)")
        if k < 0:
            raise InputError("k", k, "a sample index >= 0")
        kk = min(int(k), self.K)
        return np.array([self.p[kk, axis], self.v[kk, axis]])

    def preview(self, k: int, N: int, axis: int) -> tuple[FloatArray, FloatArray]:
        """Reference preview for an N-step horizon starting at sample k.

        Returns
        -------
        r : ndarray, shape (N+1, 2)
            r(k), ..., r(k+N) (position [m], velocity [m/s]).
        a : ndarray, shape (N,)
            a(k), ..., a(k+N-1) [m/s^2], so that r[i+1] = A_r r[i] + B_r a[i].

        Past the end the final rest state is held with a = 0 (consistent with the model, since the
        final state has zero velocity).
        """
        if axis not in (0, 1):
            raise InputError("axis", axis, "0 (head axis x) or 1 (beam axis y)")
        if k < 0:
            raise InputError("k", k, "a sample index >= 0")
        if N < 1:
            raise InputError("N", N, "a horizon of at least 1 step")
        idx = np.minimum(np.arange(k, k + N + 1), self.K)
        r = np.column_stack([self.p[idx, axis], self.v[idx, axis]])
        a = self.a[idx[:-1], axis].copy()
        return r, a

    def violations(self) -> list[tuple[str, Any, str]]:
        """Every violated property as (field, value, allowed); empty if the trajectory is valid."""
        out: list[tuple[str, Any, str]] = []
        lim = self.limits

        def worst(field_name: str, vals: FloatArray, bound: tuple[float, float], unit: str) -> None:
            for i in range(2):
                col = np.abs(vals[:, i])
                k = int(np.argmax(col))
                if col[k] > bound[i]:
                    out.append(
                        (f"{field_name}[{k}, {i}]", float(vals[k, i]), f"|.| <= {bound[i]} {unit}")
                    )

        worst("trajectory.v", self.v, lim.v_max, "m/s")
        worst("trajectory.a", self.a, lim.a_max, "m/s^2")
        if lim.j_max is not None and self.K >= 1:
            worst("trajectory.jerk", self.jerk, lim.j_max, "m/s^3")
        if lim.v_path is not None:
            sp = np.hypot(self.v[:, 0], self.v[:, 1])
            k = int(np.argmax(sp))
            if sp[k] > lim.v_path:
                out.append((f"trajectory.speed[{k}]", float(sp[k]), f"<= {lim.v_path} m/s"))
        if lim.workspace is not None:
            for i in range(2):
                lo, hi = lim.workspace[i]
                bad = (self.p[:, i] < lo) | (self.p[:, i] > hi)
                if np.any(bad):
                    k = int(np.argmax(bad))
                    out.append(
                        (f"trajectory.p[{k}, {i}]", float(self.p[k, i]), f"in [{lo}, {hi}] m")
                    )
        dist = self.path.distance(self.p)
        k = int(np.argmax(dist))
        if dist[k] > ON_PATH_TOL:
            out.append(
                (f"trajectory.p[{k}]", float(dist[k]), f"distance to path <= {ON_PATH_TOL} m")
            )
        for name, val in (("v[0]", self.v[0]), ("v[K]", self.v[-1]), ("a[K]", self.a[-1])):
            if np.any(val != 0.0):
                out.append((f"trajectory.{name}", val.tolist(), "0 (at rest)"))
        # Relative to the trajectory's own magnitudes (position span, velocity span), so that
        # rounding noise on an exactly-zero rest velocity does not count as a residual.
        for i in range(2):
            r = np.column_stack([self.p[:, i], self.v[:, i]])
            pred = r[:-1] @ self.model.A_r.T + np.outer(self.a[:-1, i], self.model.B_r)
            scale = np.array(
                [np.max(np.abs(self.p[:, i])), np.max(np.abs(self.v[:, i])) + self.Ts * np.max(
                    np.abs(self.a[:, i]))]
            )
            scale = np.maximum(scale, np.max(np.abs(self.p)))
            res = np.abs(r[1:] - pred)
            bad = res > MODEL_RTOL * scale[None, :]
            if np.any(bad):
                k = int(np.argmax(bad.any(axis=1)))
                out.append(
                    (f"trajectory.model[{k}, {i}]", res[k].tolist(), "r(k+1) = A_r r(k) + B_r a(k)")
                )
        return out

    def check(self) -> None:
        """Raise :class:`InputError` on the first violated limit, off-path sample, non-rest end,
        or model residual; return None if the trajectory is valid."""
        v = self.violations()
        if v:
            raise InputError(*v[0])

    def plot(self, ax: Any = None) -> Any:
        """Plot the path and the sampled reference (imports matplotlib lazily)."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        ss = np.linspace(0.0, self.path.length, 2000)
        pts = self.path.point(ss)
        ax.plot(pts[:, 0], pts[:, 1], "-", lw=1, label="path")
        ax.plot(self.p[:, 0], self.p[:, 1], ".", ms=2, label="reference samples")
        ax.set_xlabel("x (head axis) [m]")
        ax.set_ylabel("y (beam axis) [m]")
        ax.set_aspect("equal")
        ax.legend()
        return ax


def time_parameterise(
    path: ToolPath,
    limits: FeedLimits,
    Ts: float,
    *,
    kind: Kind = "euler",
    pad: tuple[int, int] = (5, 5),
    ds: float | None = None,
    max_tries: int = len(RETRY_FACTORS),
) -> Trajectory:
    """Time-parameterise a path and sample it into a reference that obeys the reference model.

    Parameters
    ----------
    path : ToolPath
        The tool path [m].
    limits : FeedLimits
        Per-axis velocity/acceleration (and optional jerk, feed, workspace) limits.
    Ts : float
        Sampling period [s], > 0.
    kind : {"euler", "zoh"}
        Reference model the samples must satisfy ("euler" = Y(16), the default).
    pad : (int, int)
        Number of extra samples at rest before the motion starts and after it ends (>= 1 each, so
        that v[0] = 0 and v[K] = a[K] = 0 hold exactly).
    ds : float or None
        Arc-length grid of the phase-plane pass [m]; default min(1e-4 m, length / 2000).
    max_tries : int
        Number of entries of :data:`RETRY_FACTORS` to try.

    Returns
    -------
    Trajectory
        Checked: limits hold on the sampled values, every sample is on the path.

    Raises
    ------
    InputError
        Bad path, limits or Ts; a path outside ``limits.workspace`` (naming the segment); or limits
        that cannot be met on the sampled result within ``max_tries`` reductions.
    """
    if not isinstance(path, ToolPath):
        raise InputError("path", path, "a mpc_gantry.motion.paths.ToolPath")
    if not isinstance(limits, FeedLimits):
        raise InputError("limits", limits, "a FeedLimits")
    try:
        Ts_f = float(Ts)
    except (TypeError, ValueError):
        raise InputError("Ts", Ts, "a positive finite sampling period in s") from None
    if not (Ts_f > 0 and math.isfinite(Ts_f)):
        raise InputError("Ts", Ts, "a positive finite sampling period in s")
    if kind not in ("euler", "zoh"):
        raise InputError("kind", kind, "'euler' or 'zoh'")
    try:
        pad_i = (int(pad[0]), int(pad[1]))
    except (TypeError, ValueError, IndexError):
        raise InputError("pad", pad, "a pair of integers >= 1") from None
    if min(pad_i) < 1 or len(pad) != 2:
        raise InputError("pad", pad, "a pair of integers >= 1")
    if ds is None:
        ds_f = min(1e-4, path.length / 2000.0)
    else:
        ds_f = _pos_scalar(ds, "ds", "m")
    if not 1 <= max_tries <= len(RETRY_FACTORS):
        raise InputError("max_tries", max_tries, f"an integer in [1, {len(RETRY_FACTORS)}]")
    if limits.workspace is not None:
        path.check_workspace(*limits.workspace)

    last: list[tuple[str, Any, str]] = []
    for f in RETRY_FACTORS[:max_tries]:
        lim_f = limits.scaled(f)
        if kind == "zoh":
            s, p, v, a = _zoh_samples(path, lim_f, Ts_f, pad_i)
            t = np.arange(s.size) * Ts_f
        else:
            if limits.j_max is not None:
                prof = _jerk_profile(path, lim_f)
            else:
                prof = _topp(path, lim_f, ds_f)
            n_motion = math.ceil(prof.t_end / Ts_f)
            K = pad_i[0] + n_motion + pad_i[1]
            t = np.arange(K + 1) * Ts_f
            s = prof.s(t - pad_i[0] * Ts_f)
            s[: pad_i[0] + 1] = 0.0
            s[pad_i[0] + n_motion :] = path.length
            p = path.point(s)
            v, a = _euler_va(p, Ts_f)
        traj = Trajectory(
            Ts=Ts_f, t=t, p=p, v=v, a=a, s=s, path=path, limits=limits, kind=kind, limit_factor=f
        )
        last = traj.violations()
        if not last:
            return traj
    field_name, value, allowed = last[0]
    raise InputError(
        field_name,
        value,
        f"{allowed} (still violated after reducing the limits to {RETRY_FACTORS[max_tries - 1]:g}"
        f" of {limits}; {len(last)} violation(s))",
    )


# ------------------------------------------------------------------------ reference model, CI


@dataclass(frozen=True)
class ReferenceCISet:
    """Maximal control-invariant set of the reference model under box constraints.

    ``{r : H r <= h}`` with r = (position [m], velocity [m/s]); see :class:`ReferenceModel`.

    Attributes
    ----------
    H : ndarray, shape (m, 2)
    h : ndarray, shape (m,)
    model : ReferenceModel
    x_max, v_max, a_max : float
        The box: |position| <= x_max [m], |velocity| <= v_max [m/s], |a| <= a_max [m/s^2].
    """

    H: FloatArray
    h: FloatArray
    model: ReferenceModel
    x_max: float
    v_max: float
    a_max: float

    def contains(self, r: ArrayLike, tol: float = 0.0) -> NDArray[np.bool_]:
        """Whether state(s) r, shape (2,) or (n, 2), satisfy H r <= h + tol."""
        rr = np.atleast_2d(np.asarray(r, dtype=float))
        return np.all(rr @ self.H.T <= self.h + tol, axis=1)

    def admissible_inputs(self, r: ArrayLike, tol: float = 1e-12) -> tuple[float, float]:
        """Theta^a(r) = {a in [-a_max, a_max] : A_r r + B_r a in the set} as (a_lo, a_hi) [m/s^2].

        Parameters
        ----------
        r : array_like, shape (2,)
            Reference state (position [m], velocity [m/s]).
        tol : float
            Slack on every facet (rounding of states computed on the boundary) [m, m/s].

        Raises
        ------
        InputError
            If ``r`` is outside the set (then no admissible input exists).
        """
        rr = np.asarray(r, dtype=float).reshape(2)
        gb = self.H @ self.model.B_r
        rhs = self.h + tol - self.H @ (self.model.A_r @ rr)
        lo, hi = -self.a_max, self.a_max
        pos, neg = gb > 0, gb < 0
        if np.any(pos):
            hi = min(hi, float(np.min(rhs[pos] / gb[pos])))
        if np.any(neg):
            lo = max(lo, float(np.max(rhs[neg] / gb[neg])))
        if np.any((gb == 0) & (rhs < 0)) or lo > hi or not bool(self.contains(rr, tol)[0]):
            raise InputError("r", rr.tolist(), "a reference state inside the CI set")
        return lo, hi


class ReferenceModel:
    """Per-axis reference model r(k+1) = A_r r(k) + B_r a(k), r = (position, velocity).

    Parameters
    ----------
    Ts : float
        Sampling period T [s].
    kind : {"euler", "zoh"}
        ``"euler"`` (Y(16), the default): A_r = [[1, T], [0, 1]], B_r = [0, T];
        ``"zoh"`` (exact double integrator): B_r = [T^2/2, T].

    Notes
    -----
    Maximal CI set for |p| <= x_max, |v| <= v_max, |a| <= a_max (derivation; v >= 0 shown, the
    other side by symmetry). Every future position is minimised, term by term, by braking at -a_max
    (its coefficients on the inputs are positive), so (p, v) can stay below x_max only if the
    full-braking positions do: p + g(v) <= x_max with the stopping distance

    * Euler: ``g(v) = T (m v - T a m (m - 1) / 2)``, ``m = ceil(v / (T a))`` (positions grow by
      T v_j while v_j = v - j T a > 0; the last step brakes exactly to rest);
    * ZOH: ``g(v) = T (m v - T a m^2 / 2)``, ``m = ceil(v / (T a) - 1/2)`` (increments
      T (v_j - T a / 2) are positive while v_j > T a / 2).

    Both are convex, piecewise linear and continuous, so ``g(v) = max_m`` of its pieces and the set
    is the polytope of the facets ``p + m T v <= x_max + c_m`` (c_m = T^2 a m (m-1)/2 resp.
    T^2 a m^2/2) for m = 0..M, the mirror facets, and |v| <= v_max. It is also sufficient (CI):
    braking at -a_max (or exactly to rest when v < T a) maps the set into itself; for ZOH this needs
    x_max >= T^2 a_max and v_max >= T a_max, which are checked.
    """

    def __init__(self, Ts: float, kind: Kind = "euler"):
        try:
            T = float(Ts)
        except (TypeError, ValueError):
            raise InputError("Ts", Ts, "a positive finite sampling period in s") from None
        if not (T > 0 and math.isfinite(T)):
            raise InputError("Ts", Ts, "a positive finite sampling period in s")
        if kind not in ("euler", "zoh"):
            raise InputError("kind", kind, "'euler' or 'zoh'")
        self.Ts = T
        self.kind = kind
        self.A_r = np.array([[1.0, T], [0.0, 1.0]])
        self.B_r = np.array([0.0, T]) if kind == "euler" else np.array([T * T / 2.0, T])

    def __repr__(self) -> str:
        return f"ReferenceModel(Ts={self.Ts!r}, kind={self.kind!r})"

    def step(self, r: ArrayLike, a: float | ArrayLike) -> FloatArray:
        """Next state A_r r + B_r a; r shape (2,) or (n, 2), a scalar or (n,)."""
        rr = np.asarray(r, dtype=float)
        aa = np.asarray(a, dtype=float)
        return rr @ self.A_r.T + aa[..., None] * self.B_r

    def stopping_distance(self, v: ArrayLike, a_max: float) -> FloatArray:
        """g(v) [m]: largest further advance when braking from velocity v >= 0 [m/s] at a_max."""
        vv = np.maximum(np.asarray(v, dtype=float), 0.0)
        T, a = self.Ts, float(a_max)
        if self.kind == "euler":
            m = np.ceil(vv / (T * a))
            return T * (m * vv - T * a * m * (m - 1) / 2.0)
        m = np.maximum(np.ceil(vv / (T * a) - 0.5), 0.0)
        return T * (m * vv - T * a * m * m / 2.0)

    def ci_set(self, x_max: float, v_max: float, a_max: float) -> ReferenceCISet:
        """Maximal control-invariant set for |p| <= x_max, |v| <= v_max, |a| <= a_max.

        Parameters
        ----------
        x_max : float
            Position bound [m].
        v_max : float
            Velocity bound [m/s].
        a_max : float
            Acceleration bound [m/s^2].
        """
        x = _pos_scalar(x_max, "x_max", "m")
        v = _pos_scalar(v_max, "v_max", "m/s")
        a = _pos_scalar(a_max, "a_max", "m/s^2")
        T = self.Ts
        if self.kind == "zoh" and (x < T * T * a or v < T * a):
            raise InputError(
                "x_max", x, f"x_max >= Ts^2 a_max ({T * T * a:g} m) and v_max >= Ts a_max"
            )
        if self.kind == "euler":
            M = math.ceil(v / (T * a))
            ms = np.arange(1, M + 1, dtype=float)
            c = T * T * a * ms * (ms - 1) / 2.0
        else:
            M = max(math.ceil(v / (T * a) - 0.5), 0)
            ms = np.arange(1, M + 1, dtype=float)
            c = T * T * a * ms * ms / 2.0
        rows = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]
        rhs = [x, x, v, v]
        for mi, ci in zip(ms, c, strict=True):
            rows += [[1.0, mi * T], [-1.0, -mi * T]]
            rhs += [x + ci, x + ci]
        return ReferenceCISet(
            H=np.array(rows), h=np.array(rhs), model=self, x_max=x, v_max=v, a_max=a
        )

    def admissible_inputs(
        self, r: ArrayLike, x_max: float, v_max: float, a_max: float
    ) -> tuple[float, float]:
        """Theta^a(r) for the maximal CI set of the box (see ReferenceCISet.admissible_inputs)."""
        return self.ci_set(x_max, v_max, a_max).admissible_inputs(r)
