"""The plots of the certification report, and the computations behind them.

Computation is kept apart from drawing: :func:`support_points` (set projections and slices by
support-function LPs), :func:`axis_polytope` (one axis set as one inequality system),
:func:`reduced_trajectories` (closed-loop states in the sets' coordinates) and
:func:`signed_deviation` (foot points and signed contour deviation) compute what a plot shows; the
``_plot_*`` functions draw it (:mod:`mpc_gantry.reports.plots`: matplotlib's object API on the Agg
canvas, no pyplot state); :data:`PLOTS` lists them with their ids and :func:`make_plots` renders
every one that applies.

Public API: :data:`PLOTS`, :func:`make_plots`, :func:`support_points`, :func:`axis_polytope`,
:func:`reduced_trajectories`, :func:`signed_deviation`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from mpc_gantry.models.lti import MM_S, UM
from mpc_gantry.reports.plots import Plot, figure_png, new_figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.projections.polar import PolarAxes

    from mpc_gantry.motion.paths import Arc, ToolPath
    from mpc_gantry.sets import AxisSet

__all__ = ["PLOTS", "axis_polytope", "make_plots", "reduced_trajectories", "signed_deviation",
           "support_points"]

#: What a plot function returns: title, caption and the figure (None: the plot does not apply).
_Drawn = tuple[str, str, "Figure"]


# ---- data for the plots -------------------------------------------------------------------------


def support_points(
    A: np.ndarray, b: np.ndarray, M: np.ndarray, n_dir: int = 72,
    A_eq: np.ndarray | None = None, b_eq: np.ndarray | None = None,
) -> np.ndarray:
    """Boundary points of the image ``M {z : A z <= b, A_eq z = b_eq}`` (2-D), one per direction.

    The points maximise ``c' M z`` for ``n_dir`` directions ``c`` around the circle, so their
    convex hull lies inside the exact projection and touches it in every direction (an inner
    approximation whose gap shrinks with ``n_dir``).

    Parameters
    ----------
    A, b : ndarray, shapes (m, n) and (m,)
        The polytope ``{z : A z <= b}`` (any units).
    M : ndarray, shape (2, n)
        The linear map onto the plotted plane.
    n_dir : int
        Number of directions, evenly spaced in angle.
    A_eq, b_eq : ndarray, optional
        Equality constraints, for a slice instead of a projection.

    Returns
    -------
    ndarray, shape (k, 2)
        The points in angular order around their mean (``k <= n_dir``; ``k = 0`` if the
        polytope is empty).
    """
    from scipy.optimize import linprog

    pts = []
    n = A.shape[1]
    for phi in np.linspace(0.0, 2 * np.pi, n_dir, endpoint=False):
        c = np.array([math.cos(phi), math.sin(phi)]) @ M
        r = linprog(-c, A_ub=A, b_ub=b, A_eq=A_eq, b_eq=b_eq, bounds=[(None, None)] * n,
                    method="highs")
        if r.status == 0:
            pts.append(M @ r.x)
    if not pts:
        return np.zeros((0, 2))
    P = np.array(pts)
    ctr = P.mean(axis=0)
    order = np.argsort(np.arctan2(P[:, 1] - ctr[1], P[:, 0] - ctr[0]))
    return P[order]


def axis_polytope(ax: AxisSet) -> tuple[np.ndarray, np.ndarray]:
    """``C ∩ P`` of one axis set as one inequality system (scaled units).

    Parameters
    ----------
    ax : AxisSet
        The head or the beam set of a set pair.

    Returns
    -------
    A, b : ndarray
        ``{z : A z <= b}`` is ``C ∩ P`` (docs/theory.md §3).
    """
    pb = ax.problem
    return np.vstack([ax.A, pb.C_A]), np.concatenate([ax.b, pb.C_b])


def reduced_trajectories(cert: Any) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop states in the sets' reduced coordinates (true plant state, scaled units).

    Head ``(x^d - x_m, x_dot_m, v^d_x)``, beam ``(y^d + d - y_N, theta, y_dot_N, theta_dot,
    v^d_y)``, both as in :mod:`mpc_gantry.models.lti` (docs/theory.md §1); positions in µm,
    the angle in µrad, speeds in mm/s.

    Parameters
    ----------
    cert : Certification
        The outcome of :func:`mpc_gantry.workflows.certification.certify`.

    Returns
    -------
    zx : ndarray, shape (K + 1, 3)
        Head states, one row per sample.
    zy : ndarray, shape (K + 1, 5)
        Beam states.
    """
    res, traj = cert.result, cert.traj
    d = cert.machine.control_params().d
    p, v = np.asarray(traj.p), np.asarray(traj.v)
    zx = np.column_stack([(p[:, 0] - res.q[:, 0]) / UM, res.qd[:, 0] / MM_S, v[:, 0] / MM_S])
    zy = np.column_stack(
        [
            (p[:, 1] + d - res.q[:, 1]) / UM,
            res.q[:, 2] / UM,
            res.qd[:, 1] / MM_S,
            res.qd[:, 2] / MM_S,
            v[:, 1] / MM_S,
        ]
    )
    return zx, zy


def signed_deviation(
    path: ToolPath, tool: np.ndarray, s_ref: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Foot points on the path and signed normal deviation of the tool points.

    The foot point is searched near each sample's reference arc length (within 5 mm, since the
    errors are sub-millimetre; to about 5 nm along the path); the magnitude is the exact
    distance ``path.distance``, the sign that of the left normal there.

    Parameters
    ----------
    path : ToolPath
        The cut path.
    tool : ndarray, shape (K, 2)
        Tool points [m].
    s_ref : ndarray, shape (K,)
        Arc length of each sample's reference point [m], where the search starts.

    Returns
    -------
    foot : ndarray (K, 2)
        Nearest path points [m].
    dev : ndarray (K,)
        Signed deviation, positive to the left of the direction of travel [m].
    normal : ndarray (K, 2)
        Unit left normal of the path at the foot points.

    Rows with a non-finite tool point come back as NaN.
    """
    tool = np.asarray(tool, float)
    s_ref = np.asarray(s_ref, float)
    ok = np.all(np.isfinite(tool), axis=1)  # a diverged run: draw what is finite
    foot = np.full_like(tool, np.nan)
    nrm = np.full_like(tool, np.nan)
    dev = np.full(tool.shape[0], np.nan)
    if not np.any(ok):
        return foot, dev, nrm
    t_ok = tool[ok]
    s_best = s_ref[ok].copy()
    for i0 in range(0, len(s_best), 2000):  # chunks keep memory flat on long paths
        sl = slice(i0, i0 + 2000)
        s_best[sl] = _foot_search(path, t_ok[sl], s_best[sl])
    f_ok = path.point(s_best)
    n_ok = path.normal(s_best)
    sign = np.sign(np.sum((t_ok - f_ok) * n_ok, axis=1))
    sign[sign == 0] = 1.0
    foot[ok], nrm[ok] = f_ok, n_ok
    dev[ok] = sign * np.asarray(path.distance(t_ok), float)
    return foot, dev, nrm


def _foot_search(path: ToolPath, tool: np.ndarray, s0: np.ndarray) -> np.ndarray:
    """Arc length of the nearest path point within 5 mm of ``s0``: three nested grid searches
    (50 µm, then 0.5 µm, then 5 nm spacing along the path)."""
    s_best = s0.copy()
    half = 5e-3
    for _ in range(3):
        offs = np.linspace(-half, half, 201)
        s_all = np.clip(s_best[:, None] + offs[None, :], 0.0, path.length)
        pts = path.point(s_all.ravel()).reshape(s_all.shape + (2,))
        dist2 = np.sum((pts - tool[:, None, :]) ** 2, axis=2)
        j = np.argmin(dist2, axis=1)
        s_best = s_all[np.arange(len(j)), j]
        half = 2.0 * half / 200
    return s_best


def _worst(x: Any, default: float = 0.0) -> float:
    """``max |x|`` over the finite entries (a diverged run still gets its FAIL report drawn)."""
    a = np.abs(np.asarray(x, float)).ravel()
    a = a[np.isfinite(a)]
    return float(np.max(a)) if a.size else default


def _arcs(path: ToolPath) -> list[Arc]:
    from mpc_gantry.motion.paths import Arc

    return [s for s in path.segments if isinstance(s, Arc)]


# ---- plots --------------------------------------------------------------------------------------


def _plot_path(cert: Any) -> _Drawn:
    res, traj = cert.result, cert.traj
    path = traj.path
    foot, dev, nrm = signed_deviation(path, res.tool, np.asarray(traj.s))
    worst = _worst(dev)
    lo, hi = path.bounding_box()
    size = float(np.max(np.asarray(hi) - np.asarray(lo)))
    # magnify so that the worst deviation shows as ~4 % of the path's extent, in a round factor
    mag = 1.0 if worst <= 0 else 10 ** math.floor(math.log10(max(1.0, 0.04 * size / worst)))
    shown = foot + (mag * dev)[:, None] * nrm
    s_fine = np.linspace(0.0, path.length, 2000)
    P = path.point(s_fine)
    fig = new_figure(6.4, 6.0)
    ax = fig.add_subplot()
    ax.plot(P[:, 0] * 1e3, P[:, 1] * 1e3, color="0.55", lw=1.2, label="path")
    ax.plot(shown[:, 0] * 1e3, shown[:, 1] * 1e3, color="C3", lw=1.0,
            label=f"tool point, deviation x{mag:g}")
    bnd = cert.bound * mag
    for sgn in (1.0, -1.0):
        Q = P + sgn * bnd * path.normal(s_fine)
        ax.plot(Q[:, 0] * 1e3, Q[:, 1] * 1e3, color="C2", lw=0.8, ls="--",
                label="certified bound (same magnification)" if sgn > 0 else None)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    cap = (f"Cut path (grey) and the achieved tool point (red) with its normal deviation from the "
           f"path magnified {mag:g} times; dashed: the certified contour bound "
           f"{cert.bound * 1e3:.4g} mm at the same magnification. Worst deviation "
           f"{worst * 1e3:.4g} mm.")
    return "Path and achieved contour", cap, fig


def _plot_ballbar(cert: Any) -> _Drawn | None:
    arcs = _arcs(cert.traj.path)
    if not arcs:
        return None
    res, traj = cert.result, cert.traj
    arc = max(arcs, key=lambda a: a.length)
    c = np.asarray(arc.center)
    # samples whose reference lies on this arc (by arc length)
    # by identity: the segments' dataclass equality compares numpy arrays, and list.index would
    # raise on the first other arc it compares
    i = next(k for k, g in enumerate(traj.path.segments) if g is arc)
    s0, s1 = traj.path.breaks[i], traj.path.breaks[i + 1]
    sel = (np.asarray(traj.s) >= s0) & (np.asarray(traj.s) <= s1)
    rel = res.tool[sel] - c
    phi = np.arctan2(rel[:, 1], rel[:, 0])
    dr_um = (np.hypot(rel[:, 0], rel[:, 1]) - arc.radius) / UM
    B = cert.bound / UM
    eps = cert.scenario.tolerance.eps_c / UM
    lim = 1.3 * max(B, _worst(dr_um))
    show_eps = eps <= lim
    fig = new_figure(6.0, 6.0)
    ax = cast("PolarAxes", fig.add_subplot(projection="polar"))
    ring = np.linspace(0, 2 * np.pi, 361)
    ax.set_rorigin(-lim)
    ax.set_ylim(-lim, lim)
    ax.plot(ring, np.zeros_like(ring), color="0.4", lw=1.0,
            label=f"nominal r = {arc.radius * 1e3:g} mm")
    for sgn in (1, -1):
        ax.plot(ring, np.full_like(ring, sgn * B), color="C2", lw=0.9, ls="--",
                label="certified bound" if sgn > 0 else None)
        if show_eps:
            ax.plot(ring, np.full_like(ring, sgn * eps), color="C1", lw=0.9, ls=":",
                    label="tolerance eps_c" if sgn > 0 else None)
    ax.plot(phi, dr_um, color="C3", lw=1.2, label="radial deviation")
    ax.set_rlabel_position(100)
    ax.tick_params(labelsize=7)
    ax.legend(loc="lower left", bbox_to_anchor=(-0.12, -0.12), fontsize=7)
    worst = _worst(dr_um, float("nan"))
    cap = (f"Ballbar-style polar plot (as in García-Herreros et al. Fig. 7) of the radial "
           f"deviation |p - c| - rho on the circle (rho = {arc.radius * 1e3:g} mm): the radial "
           f"axis is the deviation in µm (0 = nominal circle, outward positive), not to scale "
           f"with the circle."
           f" Worst radial deviation {worst:.4g} µm; certified bound {B:.4g} µm; tolerance "
           f"{eps:.4g} µm" + ("." if show_eps else " (off the scale, which is set by the "
                               "certified bound)."))
    return "Ballbar plot of the circle", cap, fig


def _plot_errors(cert: Any) -> _Drawn:
    res, b = cert.result, cert.pair.bounds
    tol = cert.scenario.tolerance
    t = res.t
    fig = new_figure(7.5, 6.4)
    axs = fig.subplots(3, 1, sharex=True)
    rows = [
        (res.e_x, b.ex, tol.eps_x, "e_x [µm]"),
        (res.e_y, b.ey, tol.eps_y, "e_y [µm]"),
        (res.contour, cert.bound, tol.eps_c, "contour error [µm]"),
    ]
    off_scale = []
    for ax, (sig, cb, eps, lab) in zip(axs, rows, strict=True):
        sig_um = np.asarray(sig, float) / UM
        ax.plot(t, sig_um, color="C0", lw=0.9, label="achieved")
        lim = 1.3 * max(cb / UM, _worst(sig_um))
        one_sided = lab.startswith("contour")
        signs = (1.0,) if one_sided else (1.0, -1.0)
        for sgn in signs:
            ax.axhline(sgn * cb / UM, color="C2", ls="--", lw=0.9,
                       label="certified bound" if sgn > 0 else None)
            if eps / UM <= lim:
                ax.axhline(sgn * eps / UM, color="C1", ls=":", lw=0.9,
                           label="tolerance" if sgn > 0 else None)
        if eps / UM > lim:
            off_scale.append(f"{lab.split(' [')[0]}: {eps / UM:.4g} µm")
        ax.set_ylim(0.0 if one_sided else -lim, lim)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper right", fontsize=7, ncol=3)
    axs[-1].set_xlabel("t [s]")
    cap = ("Tracking errors e_x = x^d - x_e, e_y = y^d - y_e of the tool point and its exact "
           "distance to the path, against the certified bounds (dashed) and the requested "
           "tolerances (dotted)."
           + (" Tolerances off the scale (the plots are scaled to the certified bounds): "
              + "; ".join(off_scale) + "." if off_scale else ""))
    return "Tracking and contour errors", cap, fig


def _plot_theta(cert: Any) -> _Drawn:
    res, b = cert.result, cert.pair.bounds
    tmax = cert.scenario.tolerance.theta_max
    fig = new_figure(7.5, 3.0)
    ax = fig.add_subplot()
    ax.plot(res.t, res.q[:, 2] / UM, color="C0", lw=0.9, label="theta")
    for sgn in (1.0, -1.0):
        ax.axhline(sgn * b.theta / UM, color="C2", ls="--", lw=0.9,
                   label="certified bound" if sgn > 0 else None)
    if tmax:
        lim = max(_worst(res.q[:, 2]), b.theta) * 1.6 / UM
        if tmax / UM <= lim:
            for sgn in (1.0, -1.0):
                ax.axhline(sgn * tmax / UM, color="C1", ls=":", lw=0.9,
                           label="paper's theta_max" if sgn > 0 else None)
        ax.set_ylim(-lim, lim)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("theta [µrad]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=7, ncol=3)
    cap = (f"Beam yaw angle against the bound certified by the beam set ({b.theta / UM:.4g} µrad, "
           f"including the encoder error)" + (f"; the paper's hand-picked theta_max = "
                                              f"{tmax / UM:.4g} µrad" if tmax else "") + ".")
    return "Beam angle", cap, fig


def _plot_inputs(cert: Any) -> _Drawn:
    res = cert.result
    cp = cert.machine.control_params()
    t = res.t[:-1]
    fig = new_figure(7.5, 5.0)
    axs = fig.subplots(3, 1, sharex=True)
    for j, (ax, lab, lim) in enumerate(zip(
            axs, ("i_x (head) [A]", "i_1 (drive 1) [A]", "i_2 (drive 2) [A]"),
            (cp.ix_max, cp.iy_max, cp.iy_max), strict=True)):
        ax.plot(t, res.u_cmd[:, j], color="0.6", lw=0.8, label="commanded")
        ax.plot(t, res.u_applied[:, j], color="C0", lw=0.9, label="applied")
        for sgn in (1.0, -1.0):
            ax.axhline(sgn * lim, color="C3", ls="--", lw=0.9, label="limit" if sgn > 0 else None)
        ax.set_ylabel(lab, fontsize=8)
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper right", fontsize=7, ncol=3)
    axs[-1].set_xlabel("t [s]")
    return "Inputs", "Drive currents, commanded and applied, against the current limits.", fig


def _plot_utilisation(cert: Any) -> _Drawn:
    res = cert.result
    log = res.log
    fig = new_figure(7.5, 3.2)
    ax = fig.add_subplot()
    t = res.t[1: 1 + len(log["util_x"])]
    ax.plot(t, 100 * np.asarray(log["util_x"], float), color="C0", lw=0.8, label="head (W_x)")
    ax.plot(t, 100 * np.asarray(log["util_y"], float), color="C1", lw=0.8, label="beam (W_y)")
    ax.axhline(100.0, color="C3", ls="--", lw=1.0, label="100 % (edge of W)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("utilisation of W [%]")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=7, ncol=3)
    cap = ("Realised one-step disturbance (residual of the discrete model on the high-fidelity "
           "plant) as a fraction of the set W each axis' set was computed for; above 100 % the "
           "guarantee does not cover the run.")
    return "Disturbance utilisation", cap, fig


def _plot_solve_time(cert: Any) -> _Drawn:
    log = cert.result.log
    fig = new_figure(7.5, 3.0)
    axs = fig.subplots(1, 2, sharey=True)
    for ax, key, lab in zip(axs, ("solve_time_x", "solve_time_y"), ("head", "beam"),
                            strict=True):
        ts = np.asarray(log[key], float) * 1e6
        ts = ts[np.isfinite(ts)]
        if ts.size:
            lo_b, hi_b = max(float(np.min(ts)), 1e-1), max(float(np.max(ts)), 1.0)
            ax.hist(ts, bins=np.geomspace(lo_b, hi_b * 1.01, 60), color="C0")
            ax.set_xscale("log")
            ax.axvline(cert.scenario.Ts * 1e6, color="k", ls=":", lw=1.0, label="Ts")
            for q, ls in ((50, "-"), (99, "--")):
                ax.axvline(np.percentile(ts, q), color="C3", ls=ls, lw=0.9,
                           label=f"p{q} = {np.percentile(ts, q):.0f} µs")
            ax.legend(fontsize=7)
        ax.set_xlabel(f"{lab} solve time [µs]")
        ax.grid(alpha=0.3)
    axs[0].set_ylabel("steps")
    ts_us = cert.scenario.Ts * 1e6
    cap = (f"Per-step solve time of each axis' MPC (QP plus the exact step-1 check), on this "
           f"machine, in the simulation process; the sampling period is {ts_us:.0f} µs.")
    return "Solve times", cap, fig


def _set_figure(ax: Axes, poly_proj: np.ndarray, poly_slice: np.ndarray | None, pts: np.ndarray,
                xlabel: str, ylabel: str, slice_label: str) -> None:
    if len(poly_proj):
        P = np.vstack([poly_proj, poly_proj[:1]])
        ax.fill(P[:, 0], P[:, 1], color="C0", alpha=0.18, label="projection of the set")
        ax.plot(P[:, 0], P[:, 1], color="C0", lw=0.8)
    if poly_slice is not None and len(poly_slice):
        S = np.vstack([poly_slice, poly_slice[:1]])
        ax.plot(S[:, 0], S[:, 1], color="C2", lw=1.0, ls="--", label=slice_label)
    ax.plot(pts[:, 0], pts[:, 1], ".", color="C3", ms=1.5, label="closed-loop states")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=7, ncol=3,
              frameon=False)


def _pad(M: np.ndarray, n: int) -> np.ndarray:
    """``M`` with zero columns up to ``n`` (the delay states of a set are projected out)."""
    return np.hstack([M, np.zeros((M.shape[0], n - M.shape[1]))])


def _plot_set_head(cert: Any) -> _Drawn:
    A, b = axis_polytope(cert.pair.head)
    zx, _ = reduced_trajectories(cert)
    # (e_x, x_dot_m - v^d): the speed error is what the head set really constrains
    M = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -1.0]])
    n = A.shape[1]  # 3, plus the pending input with a computation delay
    proj = support_points(A, b, _pad(M, n))
    sl = support_points(A, b, _pad(M, n), A_eq=_pad(np.array([[0.0, 0.0, 1.0]]), n),
                        b_eq=np.array([0.0]))
    fig = new_figure(6.0, 4.8)
    ax = fig.add_subplot()
    _set_figure(ax, proj, sl, zx @ M.T, "e_x = x^d - x_m [µm]", "x_dot_m - v^d [mm/s]",
                "slice at v^d = 0")
    cap = (f"Head-axis set C ∩ P ({cert.pair.head.n_facets} facets in {n}-D) projected onto "
           "(x^d - x_m, x_dot_m - v^d) over all reference speeds (shaded; boundary points from "
           "72 support LPs), its slice at v^d = 0 (dashed), and the closed-loop states of the "
           "run (red; true plant state).")
    return "Head-axis invariant set", cap, fig


def _plot_set_beam(cert: Any) -> _Drawn:
    A, b = axis_polytope(cert.pair.beam)
    _, zy = reduced_trajectories(cert)
    M = np.array([[1.0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0]])
    n = A.shape[1]  # 5, plus the pending inputs and head force with a computation delay
    proj = support_points(A, b, _pad(M, n))
    # slice at rest: y_dot_N = theta_dot = v^d = 0
    Aeq = np.array([[0, 0, 1.0, 0, 0], [0, 0, 0, 1.0, 0], [0, 0, 0, 0, 1.0]])
    sl = support_points(A, b, _pad(M, n), A_eq=_pad(Aeq, n), b_eq=np.zeros(3))
    fig = new_figure(6.0, 4.8)
    ax = fig.add_subplot()
    _set_figure(ax, proj, sl, zy @ M.T, "y^d + d - y_N [µm]", "theta [µrad]",
                "slice at rest (y_dot_N = theta_dot = v^d = 0)")
    n_seg = len(cert.pair.beam.problem.models)
    shared = (f"one set shared by all {n_seg} segment models" if cert.pair.beam.segments is None
              else f"the centre segment's of {n_seg} per-segment sets")
    cap = (f"Beam-axes set C ∩ P ({cert.pair.beam.b.size} facets in {n}-D, {shared}) "
           "projected onto (y^d + d - y_N, theta) (shaded), its "
           "slice at rest (dashed), and the closed-loop states (red). The tool's e_y adds "
           "-x_m theta to the first coordinate.")
    return "Beam-axes invariant set", cap, fig


def _plot_comparison(cert: Any) -> _Drawn | None:
    runs = getattr(cert, "runs", None) or {}
    if len(runs) < 2:
        return None
    fig = new_figure(7.5, 3.4)
    ax = fig.add_subplot()
    for i, (name, r) in enumerate(runs.items()):
        ax.plot(r.t, np.asarray(r.contour) / UM, lw=0.9, color=f"C{i}", label=name)
    ax.axhline(cert.bound / UM, color="C2", ls="--", lw=1.0, label="certified bound (mpc)")
    ax.axhline(cert.scenario.tolerance.eps_c / UM, color="k", ls=":", lw=1.0, label="eps_c")
    ax.set_yscale("log")
    ax.set_ylim(bottom=1e-2)  # below 10 nm is numerical noise on this scale
    ax.set_xlabel("t [s]")
    ax.set_ylabel("contour error [µm]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower right", fontsize=7, ncol=3)
    cap = ("Contour error of every controller on the same plant and path (log scale, floor "
           "0.01 µm); only the bounded-error MPC carries a certificate.")
    return "Controllers compared", cap, fig


#: The report's plots in page order: (id, name of the function in this module that draws it). The
#: function is looked up at call time so that a test can replace one plot.
PLOTS: tuple[tuple[str, str], ...] = (
    ("path", "_plot_path"),
    ("ballbar", "_plot_ballbar"),
    ("errors", "_plot_errors"),
    ("theta", "_plot_theta"),
    ("inputs", "_plot_inputs"),
    ("utilisation", "_plot_utilisation"),
    ("solve_time", "_plot_solve_time"),
    ("set_head", "_plot_set_head"),
    ("set_beam", "_plot_set_beam"),
    ("comparison", "_plot_comparison"),
)


def make_plots(cert: Any, skip: tuple[str, ...] = ()) -> list[Plot]:
    """Render every applicable plot of the report, in the order of :data:`PLOTS`.

    Plots that do not apply (the ballbar plot of a path without arcs, the comparison without
    baseline runs) are left out.

    Parameters
    ----------
    cert : Certification
        The outcome of :func:`mpc_gantry.workflows.certification.certify`.
    skip : tuple of str
        Ids of :data:`PLOTS` to leave out (a part's report replaces ``path`` and ``ballbar`` by
        its drawing and its ISO 230-4 table).

    Returns
    -------
    list of Plot
    """
    out = []
    for pid, fname in PLOTS:
        if pid in skip:
            continue
        fn: Callable[[Any], _Drawn | None] = globals()[fname]
        made = fn(cert)
        if made is None:
            continue
        title, caption, fig = made
        out.append(Plot(id=pid, title=title, caption=caption, png=figure_png(fig)))
    return out

