"""Time parameterisation of a tool path: continuous speed profiles s(t) and the discrete-time
ZOH design.

:func:`topp_profile` is the time-optimal profile under the per-axis box limits (phase-plane
forward/backward pass on a fine arc-length grid); :func:`jerk_profile` the jerk-limited S-curve
between the points where the path's curvature jumps; :func:`zoh_samples` the rest-to-rest input
sequences of the exact-ZOH double integrator on paths of lines (one LP per run). How these
profiles become the sampled reference, and why that reference obeys its model exactly, is in
:mod:`mpc_gantry.motion.reference` and docs/theory.md §2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mpc_gantry.errors import InputError
from mpc_gantry.motion.limits import FeedLimits
from mpc_gantry.motion.paths import Arc, ToolPath

__all__ = [
    "Profile",
    "topp_profile",
    "jerk_profile",
    "scurve_phases",
    "run_limits",
    "zoh_run",
    "zoh_samples",
]

FloatArray = NDArray[np.float64]
_BIG_X = 1e12  # finite stand-in for "no velocity bound" in the phase plane [m^2/s^2]


# ------------------------------------------------------------------------- continuous profiles


@dataclass(frozen=True)
class Profile:
    """Piecewise-cubic arc length s(t) along a path, at rest at both ends.

    Piece i starts at time ``t0[i]`` [s] with arc length ``s0[i]`` [m], speed ``v0[i] = s'``
    [m/s], tangential acceleration ``a0[i] = s''`` [m/s^2] and constant jerk ``jk[i]`` [m/s^3].

    Attributes
    ----------
    t0, s0, v0, a0, jk : ndarray, shape (pieces,)
        Start of each piece, as above.
    t_end : float
        End of the motion [s]; ``s(t) = s_end`` from then on.
    s_end : float
        Length of the path [m].
    """

    t0: FloatArray
    s0: FloatArray
    v0: FloatArray
    a0: FloatArray
    jk: FloatArray
    t_end: float
    s_end: float

    def s(self, t: FloatArray) -> FloatArray:
        """Arc length [m] at times ``t`` [s] (``s_end`` from ``t_end`` on)."""
        i = np.clip(np.searchsorted(self.t0, t, side="right") - 1, 0, self.t0.size - 1)
        tau = np.clip(t - self.t0[i], 0.0, None)
        val = self.s0[i] + tau * (self.v0[i] + tau * (self.a0[i] / 2 + tau * self.jk[i] / 6))
        # The next piece's start bounds this one (rounding must not run past a stop point).
        upper = np.append(self.s0[1:], self.s_end)[i]
        val = np.minimum(np.maximum(val, self.s0[i]), upper)
        out: FloatArray = np.where(t >= self.t_end, self.s_end, val)
        return out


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


def _grid(path: ToolPath, ds: float) -> tuple[FloatArray, NDArray[np.int_]]:
    """Arc-length nodes [m] (every segment boundary is one) and the segment of each interval."""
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
    seg_of = np.concatenate([np.full(n, k) for k, n in enumerate(n_int)])
    return s, seg_of


def _interval_geometry(
    path: ToolPath, s: FloatArray, seg_of: NDArray[np.int_]
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(t_a, c_a, t_b, c_b): unit tangent t and curvature vector c = kappa * (left normal) at the
    start (a) and the end (b) of every interval, both with that interval's segment."""
    J = s.size - 1
    t_a = np.empty((J, 2))
    t_b = np.empty((J, 2))
    c_a = np.empty((J, 2))
    c_b = np.empty((J, 2))
    # seg_of is sorted: each segment's intervals are one slice (linear in segments + intervals)
    starts = np.searchsorted(seg_of, np.arange(len(path.segments) + 1))
    for k, seg in enumerate(path.segments):
        m = slice(int(starts[k]), int(starts[k + 1]))
        sa = s[:-1][m] - path.breaks[k]
        sb = s[1:][m] - path.breaks[k]
        for t_arr, c_arr, sl in ((t_a, c_a, sa), (t_b, c_b, sb)):
            tt = seg.tangent(sl)
            kap = seg.curvature(sl)
            t_arr[m] = tt
            c_arr[m] = kap[:, None] * np.column_stack([-tt[:, 1], tt[:, 0]])
    return t_a, c_a, t_b, c_b


def _vel_sq(t: FloatArray, lim: FeedLimits) -> FloatArray:
    """Largest s'^2 [m^2/s^2] the velocity limits allow along tangents t (capped at _BIG_X)."""
    with np.errstate(divide="ignore", over="ignore"):
        v = np.min(np.array(lim.v_max)[None, :] / np.abs(t), axis=1)
    if lim.v_path is not None:
        v = np.minimum(v, lim.v_path)
    out: FloatArray = np.minimum(v**2, _BIG_X)
    return out


def _constraint_rows(
    lim: FeedLimits,
    geometry: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    two_ds: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(gx, gu, h), shape (J, rows) each: the constraints gx x_j + gu u_j <= h of every interval."""
    t_a, c_a, t_b, c_b = geometry
    J = two_ds.size
    zeros = np.zeros(J)
    ones = np.ones(J)
    rows = _axis_rows(t_a, c_a, two_ds, False, lim.a_max)
    rows += _axis_rows(t_b, c_b, two_ds, True, lim.a_max)
    rows.append((ones, zeros, _vel_sq(t_a, lim)))  # x_j <= V_a^2
    rows.append((ones, two_ds, _vel_sq(t_b, lim)))  # x_j + 2 ds u <= V_b^2
    rows.append((-ones, -two_ds, zeros))  # x_{j+1} >= 0
    if lim.a_path is not None:
        rows.append((zeros, ones, np.full(J, lim.a_path)))
        rows.append((zeros, -ones, np.full(J, lim.a_path)))
    gx = np.column_stack([r[0] for r in rows])
    gu = np.column_stack([r[1] for r in rows])
    h = np.column_stack([r[2] for r in rows])
    return gx, gu, h


def _backward_pass(
    path: ToolPath,
    s: FloatArray,
    rows: tuple[FloatArray, FloatArray, FloatArray],
    two_ds: FloatArray,
) -> FloatArray:
    """Largest controllable x = s'^2 at each node [m^2/s^2]: zero at corners and at both ends."""
    gx, gu, h = rows
    J = two_ds.size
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
    return k_max


def _forward_pass(
    rows: tuple[FloatArray, FloatArray, FloatArray], two_ds: FloatArray, k_max: FloatArray
) -> FloatArray:
    """x = s'^2 at each node [m^2/s^2] from rest, with the largest admissible u that keeps the
    next node controllable."""
    gx, gu, h = rows
    J = two_ds.size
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
    return x


def topp_profile(path: ToolPath, lim: FeedLimits, ds: float) -> Profile:
    """Time-optimal profile under per-axis box limits by the phase-plane reachability pass.

    The path is cut into intervals of at most ``ds`` (segment boundaries are grid nodes); on each
    interval s'' = u is constant, so x = s'^2 is linear in s. The constraints are imposed at both
    ends of each interval with that interval's segment geometry, giving a small 2-D LP in
    (x_j, u_j).
    A backward pass computes the largest controllable x at each node (zero at corners and at the
    end), and a forward pass from rest takes the largest admissible u that keeps the next node
    controllable.

    Parameters
    ----------
    path : ToolPath
        The tool path [m].
    lim : FeedLimits
        Limits of the profile.
    ds : float
        Largest interval of the arc-length grid [m].

    Returns
    -------
    Profile

    Raises
    ------
    InputError
        If the limits leave the speed zero on both ends of some interval (no motion possible).
    """
    s, seg_of = _grid(path, ds)
    J = s.size - 1
    dsj = np.diff(s)
    two_ds = 2.0 * dsj
    rows = _constraint_rows(lim, _interval_geometry(path, s, seg_of), two_ds)
    k_max = _backward_pass(path, s, rows, two_ds)
    x = _forward_pass(rows, two_ds, k_max)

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
    return Profile(
        t0=t0[:-1], s0=s[:-1], v0=sd[:-1], a0=u, jk=np.zeros(J), t_end=float(t0[-1]),
        s_end=float(s[-1]),
    )


def scurve_phases(L: float, V: float, A: float, Jk: float) -> list[tuple[float, float, float]]:
    """Rest-to-rest profile over distance L: list of (duration [s], start accel, jerk).

    Symmetric 7-phase S-curve (phases of zero duration dropped).

    Parameters
    ----------
    L : float
        Distance [m].
    V, A, Jk : float
        Speed [m/s], acceleration [m/s^2] and jerk [m/s^3] limits along the run (``Jk = inf``:
        a trapezoid).

    Returns
    -------
    list of (float, float, float)
        (duration [s], acceleration at the start of the phase [m/s^2], jerk [m/s^3]).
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


def run_limits(
    path: ToolPath, segs: list[int], lim: FeedLimits
) -> tuple[float, float, float, float]:
    """Scalar (L, V, A, J) along a run of segments without curvature jumps.

    Lines: the exact per-axis scaling along the fixed direction t (V = min v_bar_i / |t_i|, ...).
    Arcs (curvature kappa): per-axis values are bounded by the Euclidean norms,
    |a| = sqrt(s''^2 + kappa^2 s'^4) and
    |j| <= sqrt((s''' + kappa^2 s'^3)^2 + 9 kappa^2 s'^2 s''^2),
    and (V, A_t, J_t) are chosen on a grid to minimise the run's duration under those bounds.

    Parameters
    ----------
    path : ToolPath
        The tool path [m].
    segs : list of int
        Indices of consecutive segments of the run.
    lim : FeedLimits
        Per-axis and feed limits.

    Returns
    -------
    (float, float, float, float)
        Length [m], speed [m/s], tangential acceleration [m/s^2] and jerk [m/s^3] limits.

    Raises
    ------
    InputError
        If no jerk along the arcs is admissible under ``lim.j_max``.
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
            T = sum(p[0] for p in scurve_phases(L, V, A, Jk))
            if T < best_T:
                best_T, best = T, (L, V, A, Jk)
    if best is None:
        raise InputError("limits.j_max", lim.j_max, "a jerk limit that admits motion on the arcs")
    return best


def jerk_profile(path: ToolPath, lim: FeedLimits) -> Profile:
    """Jerk-limited profile: a rest-to-rest S-curve on every run between curvature jumps.

    The acceleration vector s'' t + kappa s'^2 n jumps wherever the curvature does unless the speed
    is zero there, so with a jerk limit the feed stops at corners and at curvature jumps (a line
    entering an arc). Within a run the profile is the 7-phase S-curve with the scalar limits of
    :func:`run_limits`.

    Parameters
    ----------
    path : ToolPath
        The tool path [m].
    lim : FeedLimits
        Limits with a jerk limit (``lim.j_max``; without one the runs are trapezoids).

    Returns
    -------
    Profile
    """
    cuts = [0, *path.curvature_breaks, len(path.segments)]
    t0, s0, v0, a0, jk = [], [], [], [], []
    t_now = 0.0
    for r in range(len(cuts) - 1):
        segs = list(range(cuts[r], cuts[r + 1]))
        L, V, A, Jk = run_limits(path, segs, lim)
        s_base = float(path.breaks[cuts[r]])
        s_c, v_c = 0.0, 0.0
        for dur, a_start, j in scurve_phases(L, V, A, Jk):
            t0.append(t_now)
            s0.append(s_base + min(max(s_c, 0.0), L))
            v0.append(max(v_c, 0.0))
            a0.append(a_start)
            jk.append(j)
            s_c += dur * (v_c + dur * (a_start / 2 + dur * j / 6))
            v_c += dur * (a_start + dur * j / 2)
            t_now += dur
    return Profile(
        t0=np.array(t0), s0=np.array(s0), v0=np.array(v0), a0=np.array(a0), jk=np.array(jk),
        t_end=t_now, s_end=path.length,
    )


# ------------------------------------------------------------------ discrete-time ZOH design


def zoh_run(L: float, V: float, A: float, Jk: float, Ts: float) -> FloatArray:
    """Rest-to-rest acceleration sequence [m/s^2] of the ZOH double integrator over distance L.

    The exact ZOH construction cannot take samples of a continuous profile (the positions then
    force v(k+1) = 2 (p(k+1) - p(k)) / Ts - v(k), whose undamped alternating mode makes the
    acceleration chatter and the final velocity nonzero). Along a line the profile is designed in
    discrete time instead: the shortest n for which an LP (HiGHS) finds a_0..a_{n-1} with
    |a| <= A, 0 <= v <= V, |a(k+1) - a(k)| <= Jk Ts (from and back to a = 0), v_n = 0, s_n = L.
    The LP uses limits reduced by 1e-7 so that the least-norm correction that makes the two end
    equalities hold in floating point stays inside the limits.

    Parameters
    ----------
    L : float
        Distance [m].
    V, A, Jk : float
        Speed [m/s], acceleration [m/s^2] and jerk [m/s^3] limits along the line.
    Ts : float
        Sampling period [s].

    Returns
    -------
    ndarray, shape (n,)
        Accelerations a_0..a_{n-1} [m/s^2]; the run is at rest after sample n.

    Raises
    ------
    InputError
        If no n up to 200 samples past the continuous duration admits such a sequence.
    """
    from scipy.optimize import linprog

    shrink = 1.0 - 1e-7
    T_cont = sum(p[0] for p in scurve_phases(L, V, A, Jk))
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
        a_fit: FloatArray = a + M.T @ np.linalg.solve(M @ M.T, np.array([0.0, L]) - M @ a)
        return a_fit
    raise InputError("limits", (V, A, Jk), f"limits that let the ZOH reference cover {L} m")


def zoh_samples(
    path: ToolPath, lim: FeedLimits, Ts: float, pad: tuple[int, int]
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(s, p, v, a) of a ZOH reference on a path of lines: one discrete-time LP per run between
    corners, one rest sample between runs. Per axis v = t * speed and a = t * acceleration.

    Parameters
    ----------
    path : ToolPath
        A path of lines only [m].
    lim : FeedLimits
        Limits of the runs.
    Ts : float
        Sampling period [s].
    pad : (int, int)
        Rest samples before the motion and after it.

    Returns
    -------
    s, p, v, a : ndarray
        Arc length [m], shape (K+1,); positions [m], velocities [m/s] and accelerations [m/s^2],
        shape (K+1, 2) each.

    Raises
    ------
    InputError
        ``kind`` for a path with arcs.
    """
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
        L, V, A, Jk = run_limits(path, segs, lim)
        a_r = zoh_run(L, V, A, Jk, Ts)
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


