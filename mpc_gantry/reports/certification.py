"""The certification report: a self-contained HTML certificate and its JSON summary.

:func:`write_report` turns a :class:`mpc_gantry.workflows.certification.Certification` into ``report.html`` (what
a machine builder hands to a customer: machine, cut, tolerances, the certified bound and the
evidence behind it, the achieved errors, the plots) and ``summary.json`` (the dict of
``cert.summary()``, the machine-readable part that CI pipelines script against; its schema is
``mpc_gantry/schemas/summary.schema.json``, checked by :func:`validate_summary`).

Both files are written atomically as a pair: they are built in a temporary directory next to the
output directory and moved into place only when both are complete, so a crash or an error never
leaves a report that looks valid (a previous report in ``out_dir`` is replaced as a whole, or
left untouched when writing fails).

The HTML opens offline: CSS inline, plots as base64 PNG, no external script or font. One tiny
inline script marks ``<body>`` with the number of plots the browser decoded (``data-plots-loaded``)
so that a headless browser can check that every plot rendered.

Computation is kept apart from drawing: :func:`_support_points` (set projections and slices by
support-function LPs), :func:`_signed_deviation` (foot points and signed contour deviation) and
:func:`_reduced_trajectories` (closed-loop states in the sets' coordinates) compute what a plot
shows; the ``_plot_*`` functions draw it with matplotlib's object API on the Agg canvas (no pyplot
state); :data:`PLOTS` lists them with their ids.

Public API: :func:`write_report`, :func:`validate_summary`, :func:`load_schema`,
:func:`make_plots`, :func:`render_html`, :class:`Plot`.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from mpc_gantry.errors import InputError
from mpc_gantry.fileio import replace_dir_atomic
from mpc_gantry.models.lti import MM_S, UM

__all__ = ["PLOTS", "Plot", "load_schema", "make_plots", "render_html", "validate_summary",
           "write_report"]

REPORT_FILES = ("report.html", "summary.json")
SCHEMA_FILE = "summary.schema.json"


# ---- summary.json and its schema ---------------------------------------------------------------


def load_schema() -> dict:
    """The JSON schema (draft 2020-12) of ``summary.json``."""
    text = resources.files("mpc_gantry.schemas").joinpath(SCHEMA_FILE).read_text("utf-8")
    return json.loads(text)


def _jsonable(x: Any) -> Any:
    """Plain JSON data: numpy scalars/arrays to Python, non-finite floats to ``None``.

    Non-finite numbers are not JSON; ``None`` makes the schema reject them where a PASS needs a
    number, so a diverged run cannot masquerade as a certified one.
    """
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if x is None or isinstance(x, str):
        return x
    return str(x)


def validate_summary(d: dict) -> None:
    """Check a summary dict against the schema and the cross-field rules a schema cannot state.

    The cross-field rules: the certified bound is at most the Lemma-1 bound (when present); a
    PASS has the achieved contour error within the certified bound and the certified bound
    within ``eps_c``.

    Parameters
    ----------
    d : dict
        The parsed ``summary.json``.

    Raises
    ------
    InputError
        Naming the offending key path, its value and what the schema allows.
    """
    import jsonschema

    schema = load_schema()
    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(d), key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        where = ".".join(str(p) for p in e.absolute_path) or "(top level)"
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise InputError(f"summary.{where}", e.instance, f"{e.message}{more}")
    b, a = d["bounds"], d["achieved"]
    bound = b["certified_contour_bound_m"]
    # Lemma 1 is the loosest bound the toolbox states; the Euclidean and any path-specific bound
    # are tighter, so a certified bound above it is an error in the summary
    lemma1 = b.get("lemma1_bound_m")
    if lemma1 is not None and bound > lemma1 * (1 + 1e-12):
        raise InputError("summary.bounds.certified_contour_bound_m", bound,
                         f"<= the Lemma-1 bound lemma1_bound_m = {lemma1}")
    if d["verdict"] == "PASS":
        if bound > b["eps_c_m"]:
            raise InputError("summary.bounds.certified_contour_bound_m", bound,
                             f"<= eps_c_m = {b['eps_c_m']} for a PASS")
        if a["max_contour_error_m"] > bound:
            raise InputError("summary.achieved.max_contour_error_m", a["max_contour_error_m"],
                             f"<= the certified bound {bound} for a PASS")


# ---- data for the plots -------------------------------------------------------------------------


def _support_points(
    A: np.ndarray, b: np.ndarray, M: np.ndarray, n_dir: int = 72,
    A_eq: np.ndarray | None = None, b_eq: np.ndarray | None = None,
) -> np.ndarray:
    """Boundary points of the image ``M {z : A z <= b}`` (2-D), one per direction.

    The points maximise ``c' M z`` for ``n_dir`` directions ``c`` around the circle, so their
    convex hull lies inside the exact projection and touches it in every direction (an inner
    approximation whose gap shrinks with ``n_dir``). Returned in angular order, shape (k, 2).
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


def _axis_polytope(ax) -> tuple[np.ndarray, np.ndarray]:
    """``C ∩ P`` of one axis set as one inequality system (scaled units)."""
    pb = ax.problem
    return np.vstack([ax.A, pb.C_A]), np.concatenate([ax.b, pb.C_b])


def _reduced_trajectories(cert) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop states in the sets' reduced coordinates (true plant state, scaled units).

    Head ``(x^d - x_m, x_dot_m, v^d_x)``, beam ``(y^d + d - y_N, theta, y_dot_N, theta_dot,
    v^d_y)``, both as in :mod:`mpc_gantry.models.lti`.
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


def _signed_deviation(path, tool: np.ndarray, s_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Foot points on the path and signed normal deviation of the tool points.

    The foot point is searched near each sample's reference arc length (within 5 mm, since the
    errors are sub-millimetre; to about 5 nm along the path); the magnitude is the exact
    distance ``path.distance``, the sign that of the left normal there.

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


def _foot_search(path, tool: np.ndarray, s0: np.ndarray) -> np.ndarray:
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


def _arcs(path) -> list:
    from mpc_gantry.motion.paths import Arc

    return [s for s in path.segments if isinstance(s, Arc)]


# ---- plots --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Plot:
    """One rendered figure of the report.

    Attributes
    ----------
    id : str
        Stable identifier (``data-plot`` attribute in the HTML).
    title : str
    caption : str
        What is shown and how to read it.
    png : bytes
    """

    id: str
    title: str
    caption: str
    png: bytes


def _new_figure(w: float = 7.5, h: float = 3.6):
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=100, layout="constrained")


def _png(fig) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def _plot_path(cert) -> tuple[str, str, Any]:
    res, traj = cert.result, cert.traj
    path = traj.path
    foot, dev, nrm = _signed_deviation(path, res.tool, np.asarray(traj.s))
    worst = _worst(dev)
    lo, hi = path.bounding_box()
    size = float(np.max(np.asarray(hi) - np.asarray(lo)))
    # magnify so that the worst deviation shows as ~4 % of the path's extent, in a round factor
    mag = 1.0 if worst <= 0 else 10 ** math.floor(math.log10(max(1.0, 0.04 * size / worst)))
    shown = foot + (mag * dev)[:, None] * nrm
    s_fine = np.linspace(0.0, path.length, 2000)
    P = path.point(s_fine)
    fig = _new_figure(6.4, 6.0)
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


def _plot_ballbar(cert) -> tuple[str, str, Any] | None:
    arcs = _arcs(cert.traj.path)
    if not arcs:
        return None
    res, traj = cert.result, cert.traj
    arc = max(arcs, key=lambda a: a.length)
    c = np.asarray(arc.center)
    # samples whose reference lies on this arc (by arc length)
    segs = list(traj.path.segments)
    i = segs.index(arc)
    s0, s1 = traj.path.breaks[i], traj.path.breaks[i + 1]
    sel = (np.asarray(traj.s) >= s0) & (np.asarray(traj.s) <= s1)
    rel = res.tool[sel] - c
    phi = np.arctan2(rel[:, 1], rel[:, 0])
    dr_um = (np.hypot(rel[:, 0], rel[:, 1]) - arc.radius) / UM
    B = cert.bound / UM
    eps = cert.scenario.tolerance.eps_c / UM
    lim = 1.3 * max(B, _worst(dr_um))
    show_eps = eps <= lim
    fig = _new_figure(6.0, 6.0)
    ax = fig.add_subplot(projection="polar")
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


def _plot_errors(cert) -> tuple[str, str, Any]:
    res, b = cert.result, cert.pair.bounds
    tol = cert.scenario.tolerance
    t = res.t
    fig = _new_figure(7.5, 6.4)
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


def _plot_theta(cert) -> tuple[str, str, Any]:
    res, b = cert.result, cert.pair.bounds
    tmax = cert.scenario.tolerance.theta_max
    fig = _new_figure(7.5, 3.0)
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


def _plot_inputs(cert) -> tuple[str, str, Any]:
    res = cert.result
    cp = cert.machine.control_params()
    t = res.t[:-1]
    fig = _new_figure(7.5, 5.0)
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


def _plot_utilisation(cert) -> tuple[str, str, Any]:
    res = cert.result
    log = res.log
    fig = _new_figure(7.5, 3.2)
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


def _plot_solve_time(cert) -> tuple[str, str, Any]:
    log = cert.result.log
    fig = _new_figure(7.5, 3.0)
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


def _set_figure(ax, poly_proj, poly_slice, pts, xlabel, ylabel, slice_label):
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


def _plot_set_head(cert) -> tuple[str, str, Any]:
    A, b = _axis_polytope(cert.pair.head)
    zx, _ = _reduced_trajectories(cert)
    # (e_x, x_dot_m - v^d): the speed error is what the head set really constrains
    M = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -1.0]])
    proj = _support_points(A, b, M)
    sl = _support_points(A, b, M, A_eq=np.array([[0.0, 0.0, 1.0]]), b_eq=np.array([0.0]))
    fig = _new_figure(6.0, 4.8)
    ax = fig.add_subplot()
    _set_figure(ax, proj, sl, zx @ M.T, "e_x = x^d - x_m [µm]", "x_dot_m - v^d [mm/s]",
                "slice at v^d = 0")
    cap = (f"Head-axis set C ∩ P ({cert.pair.head.n_facets} facets in 3-D) projected onto "
           "(x^d - x_m, x_dot_m - v^d) over all reference speeds (shaded; boundary points from "
           "72 support LPs), its slice at v^d = 0 (dashed), and the closed-loop states of the "
           "run (red; true plant state).")
    return "Head-axis invariant set", cap, fig


def _plot_set_beam(cert) -> tuple[str, str, Any]:
    A, b = _axis_polytope(cert.pair.beam)
    _, zy = _reduced_trajectories(cert)
    M = np.array([[1.0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0]])
    proj = _support_points(A, b, M)
    # slice at rest: y_dot_N = theta_dot = v^d = 0
    Aeq = np.array([[0, 0, 1.0, 0, 0], [0, 0, 0, 1.0, 0], [0, 0, 0, 0, 1.0]])
    sl = _support_points(A, b, M, A_eq=Aeq, b_eq=np.zeros(3))
    fig = _new_figure(6.0, 4.8)
    ax = fig.add_subplot()
    _set_figure(ax, proj, sl, zy @ M.T, "y^d + d - y_N [µm]", "theta [µrad]",
                "slice at rest (y_dot_N = theta_dot = v^d = 0)")
    n_seg = len(cert.pair.beam.problem.models)
    cap = (f"Beam-axes set C ∩ P ({cert.pair.beam.n_facets} facets in 5-D, one set shared by "
           f"all {n_seg} segment models) projected onto (y^d + d - y_N, theta) (shaded), its "
           "slice at rest (dashed), and the closed-loop states (red). The tool's e_y adds "
           "-x_m theta to the first coordinate.")
    return "Beam-axes invariant set", cap, fig


def _plot_comparison(cert) -> tuple[str, str, Any] | None:
    runs = getattr(cert, "runs", None) or {}
    if len(runs) < 2:
        return None
    fig = _new_figure(7.5, 3.4)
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


# (id, function name): looked up at call time so that each plot can be replaced in tests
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


def make_plots(cert) -> list[Plot]:
    """Render every applicable plot of the report (those that do not apply, e.g. the ballbar
    plot of a path without arcs, are left out)."""
    out = []
    for pid, fname in PLOTS:
        fn: Callable = globals()[fname]
        made = fn(cert)
        if made is None:
            continue
        title, caption, fig = made
        out.append(Plot(id=pid, title=title, caption=caption, png=_png(fig)))
    return out


# ---- HTML ---------------------------------------------------------------------------------------

_CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:0 auto;max-width:1100px;
padding:16px 28px 60px;color:#1d232b;line-height:1.45;font-size:14px}
h1{font-size:22px;margin:8px 0 2px}h2{font-size:17px;border-bottom:1px solid #ccd3db;
padding-bottom:3px;margin-top:30px}h3{font-size:14px;margin:16px 0 6px}
.sub{color:#56606b;margin:0 0 12px}
.verdict{border-radius:6px;padding:12px 18px;margin:12px 0 18px;border:2px solid}
.verdict.pass{background:#e9f7ee;border-color:#2e8b57}.verdict.fail{background:#fdecec;
border-color:#c62828}.verdict .word{font-size:26px;font-weight:700;letter-spacing:1px}
.verdict.pass .word{color:#1e6b40}.verdict.fail .word{color:#b71c1c}
.verdict ul{margin:6px 0 0 0;padding-left:20px}.verdict table{background:#fff;font-size:14px}
table{border-collapse:collapse;margin:6px 0 10px;font-size:13px}
th,td{border:1px solid #d5dbe1;padding:3px 8px;text-align:left;vertical-align:top}
th{background:#f1f4f7;font-weight:600}td.num{text-align:right;font-variant-numeric:tabular-nums}
.ok{color:#1e6b40;font-weight:600}.bad{color:#b71c1c;font-weight:700}
.grid{display:flex;flex-wrap:wrap;gap:18px}.grid>div{flex:1 1 420px}
figure{margin:14px 0 22px;page-break-inside:avoid}figure img{max-width:100%;height:auto;
border:1px solid #e3e7eb}figcaption{font-size:12.5px;color:#3e4852;max-width:820px}
.key{font-size:12.5px;color:#56606b}code{font-size:12px;background:#f4f6f8;padding:0 3px}
.events{max-height:220px;overflow:auto;font-family:monospace;font-size:12px;background:#f8f9fa;
border:1px solid #e3e7eb;padding:6px 10px}
@media print{.events{max-height:none}}
"""

# marks <body> once every plot image has decoded, so a headless browser can check the plots
_SCRIPT = """
window.addEventListener('load', function () {
  var imgs = document.querySelectorAll('img[data-plot]');
  var ok = 0;
  imgs.forEach(function (im) { if (im.complete && im.naturalWidth > 0) { ok += 1; } });
  document.body.setAttribute('data-plots-total', String(imgs.length));
  document.body.setAttribute('data-plots-loaded', String(ok));
});
"""


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _num(x: Any, scale: float = 1.0, fmt: str = ".4g") -> str:
    if x is None:
        return "n/a"
    try:
        v = float(x) * scale
    except (TypeError, ValueError):
        return _e(x)
    return format(v, fmt) if math.isfinite(v) else str(v)


def _table(header: list[str] | None, rows: list[list[str]],
           num_cols: tuple[int, ...] = ()) -> str:
    """A table; cells are trusted HTML (escape before). ``header=None``: key/value rows."""
    h = "".join(f"<th>{c}</th>" for c in header or ())
    body = []
    for r in rows:
        cells = "".join(
            f'<td class="num">{c}</td>' if i in num_cols else f"<td>{c}</td>"
            for i, c in enumerate(r)
        )
        body.append(f"<tr>{cells}</tr>")
    head = f"<tr>{h}</tr>" if header else ""
    return f"<table>{head}{''.join(body)}</table>"


def _okcell(ok: bool) -> str:
    return '<span class="ok">yes</span>' if ok else '<span class="bad">NO</span>'


def _path_rows(path) -> list[list[str]]:
    from mpc_gantry.motion.paths import Arc

    rows = []
    for i, s in enumerate(path.segments):
        if isinstance(s, Arc):
            c = np.asarray(s.center) * 1e3
            what = (f"arc, centre ({c[0]:.4g}, {c[1]:.4g}) mm, radius {s.radius * 1e3:.4g} mm, "
                    f"sweep {math.degrees(s.sweep):.4g}°")
        else:
            a, b = np.asarray(s.start) * 1e3, np.asarray(s.end) * 1e3
            what = f"line ({a[0]:.4g}, {a[1]:.4g}) → ({b[0]:.4g}, {b[1]:.4g}) mm"
        rows.append([str(i), _e(what), _num(s.length, 1e3)])
    return rows


def _section_header(cert, s: dict) -> str:
    sc = cert.scenario
    word = s["verdict"]
    cls = "pass" if word == "PASS" else "fail"
    if word == "PASS":
        bnd = s["bounds"]["certified_contour_bound_m"]
        head = (f"The cut is certified to keep the contour error within <b>{_num(bnd, 1e3)} mm"
                f"</b> (tolerance {_num(sc.tolerance.eps_c, 1e3)} mm) for every disturbance in "
                "the sets W below. Every link of the argument was checked:")
    else:
        head = ("<b>This cut is NOT certified.</b> The following links of the argument failed "
                "(any one of them voids the guarantee):")
    reasons = "".join(f"<li>{_e(r)}</li>" for r in s["reasons"])
    b, a = s["bounds"], s["achieved"]
    util = s["disturbance"].get("max_utilisation")
    strip = _table(
        ["tolerance eps_c", "certified contour bound", "achieved max contour error",
         "worst use of W"],
        [[f"{_num(b['eps_c_m'], 1e3)} mm", f"{_num(b['certified_contour_bound_m'], 1e3)} mm",
          f"{_num(a['max_contour_error_m'], 1e3)} mm",
          f"{_num(util, 100, '.3g')} %" if util is not None else "n/a"]],
        (0, 1, 2, 3),
    )
    h1 = ("Contour-tolerance certificate" if word == "PASS"
          else "Contour-tolerance check: NOT CERTIFIED")
    return (
        f'<h1>{h1}: {_e(sc.name)}</h1>'
        f'<p class="sub">Machine <b>{_e(cert.machine.name)}</b> · scenario <b>{_e(sc.name)}</b>'
        f" · mpc-gantry {_e(s.get('toolbox_version', ''))} · summary schema "
        f"{_e(s['schema_version'])}</p>"
        f'<div class="verdict {cls}" id="verdict" data-verdict="{_e(word)}">'
        f'<div class="word">{_e(word)}</div>{strip}<div>{head}</div><ul>{reasons}</ul></div>'
    )


def _section_cut(cert, s: dict) -> str:
    sc, m = cert.scenario, cert.machine
    cp = m.control_params()
    f = sc.feed
    traj = cert.traj
    mrows = [
        ["machine", _e(m.name)],
        ["description", _e(m.description or "")],
        ["head offset d", f"{_num(cp.d, 1e3)} mm"],
        ["half drive distance L", f"{_num(cp.L, 1e3)} mm"],
        ["current limits", f"head {_num(cp.ix_max)} A, drives {_num(cp.iy_max)} A"],
        ["encoder step", f"{_num(cp.encoder_m, 1e6)} µm"],
        ["parameter file", f"<code>{_e(m.source_file)}</code>"],
    ]
    srows = [
        ["scenario", _e(sc.name)],
        ["description", _e(sc.description)],
        ["sampling period Ts", f"{_num(sc.Ts, 1e3)} ms"],
        ["feed limits", f"v ≤ ({_num(f.v_max[0])}, {_num(f.v_max[1])}) m/s, "
                        f"a ≤ ({_num(f.a_max[0])}, {_num(f.a_max[1])}) m/s²"
                        + (f", path speed {_num(f.v_path)} m/s" if f.v_path else "")
                        + (f", jerk time {_num(f.jerk_time, 1e3)} ms" if f.jerk_time else "")],
        ["cut duration", f"{_num(traj.t[-1])} s ({len(traj.t) - 1} samples)"],
        ["MPC", f"horizon {sc.mpc.horizon}, Q = ({_num(sc.mpc.Q_x)}, {_num(sc.mpc.Q_y)}) 1/m², "
                f"R = ({_num(sc.mpc.R_x)}, {_num(sc.mpc.R_y)}) 1/A²"],
        ["plant options", _e(", ".join(f"{k} = {v}" for k, v in vars(sc.plant).items()))],
    ]
    return (
        '<h2 id="cut">Machine, scenario and path</h2><div class="grid">'
        f"<div><h3>Machine</h3>{_table(None, mrows)}</div>"
        f"<div><h3>Scenario</h3>{_table(None, srows)}</div></div>"
        f"<h3>Path ({_num(traj.path.length, 1e3)} mm)</h3>"
        + _table(["#", "segment", "length [mm]"], _path_rows(traj.path), (2,))
    )


def _section_bounds(cert, s: dict) -> str:
    b = cert.pair.bounds
    tol = cert.scenario.tolerance
    sb = s["bounds"]
    used = cert.bound_kind
    is_euc = math.isclose(cert.bound, b.euclidean, rel_tol=1e-12)
    is_l1 = not is_euc and math.isclose(cert.bound, b.lemma1, rel_tol=1e-12)
    rows = [
        ["requested: tolerance eps_c", _num(tol.eps_c, 1e3), "", "scenario"],
        ["requested: eps_x, eps_y", f"{_num(tol.eps_x, 1e3)}, {_num(tol.eps_y, 1e3)}", "",
         "scenario (Lemma 1 split)"],
        ["certified |e_x|, |e_y|", f"{_num(b.ex, 1e3)}, {_num(b.ey, 1e3)}", "",
         "extents of the computed sets + budget terms"],
        ["certified |theta|", f"{_num(b.theta, 1e6)} µrad", "", "max |theta| over the beam set"
         " + encoder error"],
        ["Lemma 1: |e_x| + |e_y|", _num(b.lemma1, 1e3), "<b>used</b>" if is_l1 else "",
         "Yuan et al. Lemma 1"],
        ["Euclidean: √(e_x² + e_y²)", _num(b.euclidean, 1e3), "<b>used</b>" if is_euc else "",
         "distance to the reference point bounds the distance to the path"],
    ]
    if not (is_euc or is_l1):
        rows.append([_e(f"path-specific: {used}"), _num(cert.bound, 1e3), "<b>used</b>",
                     "tighter bound for this path"])
    paper = cert.scenario.paper_result or {}
    ach = s["achieved"]
    prow = [
        ["max contour error [mm]", _num(paper.get("max_contour_error_m"), 1e3),
         _num(ach["max_contour_error_m"], 1e3)],
        ["contour bound [mm]", _num(paper.get("bound_m"), 1e3), _num(sb[
            "certified_contour_bound_m"], 1e3)],
        ["theta bound [µrad]", _num(tol.theta_max, 1e6) + " (hand-picked)",
         _num(b.theta, 1e6) + " (certified)"],
    ]
    return (
        '<h2 id="bounds">Tolerances and the certified bound</h2>'
        f"<p>Certified contour bound: <b>{_num(cert.bound, 1e3)} mm</b> ({_e(used)}), against "
        f"the tolerance {_num(tol.eps_c, 1e3)} mm. Lemma 1 of Yuan et al. would give "
        f"{_num(b.lemma1, 1e3)} mm; the Euclidean bound {_num(b.euclidean, 1e3)} mm is the "
        "tighter sound one (the tool point lies in the certified error box around a point of "
        "the path).</p>"
        + _table(["quantity", "value [mm]", "", "from"], rows, (1,))
        + "<h3>The paper's figure beside ours</h3>"
        + _table(["", "paper", "this run"], prow, (1, 2))
    )


def _section_budget(cert) -> str:
    al = cert.pair.allocation
    parts = []
    for axis, total, setv, lab in (("x", al.eps_x, al.eps_x_set, "|x^d - x_m| (head set)"),
                                   ("y", al.eps_y, al.eps_y_set,
                                    "|y^d + d - y_N - x theta| (beam set)")):
        rows = [[_e(k), _num(v, 1e6)] for k, v in al.terms.get(axis, {}).items()]
        rows.append([f"<b>left for the set: {_e(lab)}</b>", f"<b>{_num(setv, 1e6)}</b>"])
        parts.append(f"<div><h3>eps_{axis} = {_num(total, 1e6)} µm</h3>"
                     + _table(["term", "µm"], rows, (1,)) + "</div>")
    return (
        '<h2 id="budget">Error budget</h2>'
        f"<p>Each tolerance is split into the constraint the invariant set enforces and the "
        f"terms the linear model leaves out (design angle theta_level = "
        f"{_num(al.theta_level, 1e6)} µrad, head range |x_m| ≤ {_num(al.x_abs_max, 1e3)} mm).</p>"
        f'<div class="grid">{"".join(parts)}</div>'
    )


def _verification_row(name: str, v: dict) -> list[str]:
    used = v.get("models_in_computation")
    return [
        _e(name),
        _okcell(bool(v.get("passed"))),
        _num(v.get("worst_margin")),
        _e(v.get("n_lps", "n/a")),
        _e(v.get("n_vertices", "n/a")),
        _e(v.get("worst_model", "n/a")),
        _num(v.get("S_margin")),
        _e(used if used is not None else "all"),
        _num(v.get("wall_time_s"), 1.0, ".3g"),
        _e(v.get("message", "")),
    ]


def _section_sets(cert, s: dict) -> str:
    pair = cert.pair
    rows, vrows = [], []
    for name, ax in (("head (x)", pair.head), ("beam (y)", pair.beam)):
        pb = ax.problem
        rows.append([
            _e(name), str(len(pb.models)), str(pb.models[0].n), str(ax.n_facets),
            _e(ax.algorithm), _e(ax.status), str(ax.iterations),
            _e(" → ".join(str(f) for f in ax.facets)), _num(ax.wall_time_s, 1.0, ".3g"),
        ])
        vrows.append(_verification_row(name, ax.verification))
    table = _table(
        ["axis", "models", "states", "facets", "algorithm", "status", "iterations",
         "facets per iteration", "time [s]"], rows, (1, 2, 3, 6, 8))
    vtable = _table(
        ["axis", "verified", "worst margin", "LPs", "vertices", "worst model", "margin to S",
         "models used to compute", "time [s]", "message"], vrows, (2, 3, 4, 6, 8))
    ext_rows = []
    for name, ax in (("head", pair.head), ("beam", pair.beam)):
        m0 = ax.problem.models[0]
        units = dict(zip(m0.state_names, m0.state_units, strict=True))
        for k, v in ax.extents.items():
            ext_rows.append([name, _e(k), _num(v), _e(units.get(k, ""))])
    g = pair.grid
    sw_ok = _okcell(s["sets"]["switching_verified"])
    sw = (f"One beam set shared by all {g.count} segment models over x_m ∈ "
          f"[{_num(g.lo, 1e3)}, {_num(g.hi, 1e3)}] mm, verified for every model, so every switch"
          f" between adjacent segments ({g.count - 1} pairs) hands over into a set that is "
          f"invariant for the next model: switching verified {sw_ok}.")
    crow = []
    for k, c in pair.consistency.checks.items():
        crow.append([_e(k), _num(c["assumed"]), _num(c["implied"]), _e(c.get("unit", "")),
                     _okcell(bool(c["ok"]))])
    return (
        '<h2 id="sets">Set bank</h2>'
        f"<p>Origin: {_e(cert.origin)} · design key <code>{_e(pair.key[:16])}</code> · "
        f"{s['sets']['count']} set files. Each set is C ∩ P (reference domain C, plant facets P)"
        " and was checked by the independent verifier (one LP per vertex of the set and vertex "
        "of the known-input box; it shares no code with the algorithms that built the set).</p>"
        + table
        + "<h3>Independent verification</h3><p>Worst margin: the smallest slack over all the "
        "verifier's LPs (positive: every vertex has an admissible input that keeps the next "
        "state inside the set for every disturbance in W and every vertex of the known-input "
        "box), in the set's scaled units; margin to S: how far inside the required constraints "
        "the set lies.</p>"
        + vtable
        + f"<h3>Switching</h3><p>{sw}</p>"
        + "<h3>Consistency between the axes</h3><p>What each axis' set assumes about the other"
        " (the margins it was computed for) against what the other axis' computed set and "
        "inputs imply.</p>"
        + _table(["assumption", "assumed", "implied", "unit", "holds"], crow, (1, 2))
        + "<h3>Extents of the sets (max |z_i| over C ∩ P)</h3>"
        + _table(["set", "coordinate", "max |z_i|", "unit"], ext_rows, (2,))
    )


def _section_disturbance(cert, s: dict) -> str:
    dist = s["disturbance"]
    info_x, info_y = cert.pair.head.problem.info, cert.pair.beam.problem.info
    wy = info_y.get("w_box_N_Nm", [None, None])
    ux, uy = dist.get("max_utilisation_x"), dist.get("max_utilisation_y")
    rows = [
        ["head W_x", f"|F_dx| ≤ {_num(info_x.get('w_head_m_s2'))} m/s²", _num(ux, 100, ".3g"),
         _okcell(ux is not None and ux <= 1.0)],
        ["beam W_y", f"|F_d1| ≤ {_num(wy[0])} N, |F_d2| ≤ {_num(wy[1])} N·m; contract "
         f"|d theta_ddot| ≤ {_num(info_y.get('theta_ddot_limit_m_s2'))} m/s²",
         _num(uy, 100, ".3g"), _okcell(uy is not None and uy <= 1.0)],
    ]
    res_rows = []
    for name, ax in (("head", cert.pair.head), ("beam", cert.pair.beam)):
        rs = ax.problem.residuals
        facets = sorted({int(r.W_b.size) for r in rs})
        r0 = rs[0]
        coords = ", ".join(f"{n} [{u}]" for n, u in zip(r0.names, r0.units, strict=True))
        res_rows.append([_e(name), str(len(rs)), _e("/".join(str(f) for f in facets)),
                         _e(coords), _e(", ".join(_num(v) for v in np.ravel(r0.extra)))])
    return (
        '<h2 id="disturbance">Disturbance: W as used and as realised</h2>'
        "<p>The continuous disturbance bounds below are mapped through one sample into "
        "polytopic outer approximations W of the one-step residual of each discrete model, plus "
        "the per-sample terms (encoder quantisation). The realised residual is measured at every "
        "step on the high-fidelity plant; its utilisation is max(W_A r / W_b), above 100 % "
        "outside W.</p>"
        + _table(["set", "as used in the set computation", "worst realised [% of W]",
                  "inside W"], rows, (2,))
        + "<h3>Residual sets W (discrete, scaled units)</h3>"
        + _table(["axis", "models", "facets", "coordinates", "per-sample terms added"],
                 res_rows, (1,))
    )


def _section_achieved(cert, s: dict) -> str:
    a, b = s["achieved"], cert.pair.bounds
    cp = cert.machine.control_params()
    # force-input machines (force constant 1 N per unit) command newtons, not amperes
    force_input = cp.kx == 1.0 and cp.ky == 1.0
    rows = [
        ["|e_x|", _num(a["max_abs_ex_m"], 1e3), _num(b.ex, 1e3), "mm"],
        ["|e_y|", _num(a["max_abs_ey_m"], 1e3), _num(b.ey, 1e3), "mm"],
        ["contour error", _num(a["max_contour_error_m"], 1e3), _num(cert.bound, 1e3), "mm"],
        ["|theta|", _num(a["max_abs_theta_rad"], 1e6), _num(b.theta, 1e6), "µrad"],
        ["|force|" if force_input else "|current|", _num(a.get("max_abs_current_A")),
         _num(max(cp.ix_max, cp.iy_max)), "N (limit)" if force_input else "A (limit)"],
    ]
    st = s["solve_time_s"]
    Ts = cert.scenario.Ts
    log = cert.result.log
    both = (np.asarray(log.get("solve_time_x", []), float)
            + np.asarray(log.get("solve_time_y", []), float))
    trows = []
    for ax in ("x", "y"):
        ts = np.asarray(log.get(f"solve_time_{ax}", []), float)
        trows.append([ax, _num(st[ax]["median"], 1e6, ".1f"), _num(st[ax]["p99"], 1e6, ".1f"),
                      _num(st[ax]["max"], 1e6, ".1f"), str(int(np.sum(ts > Ts)))])
    trows.append(["x + y", _num(np.median(both), 1e6, ".1f") if both.size else "n/a",
                  _num(np.percentile(both, 99), 1e6, ".1f") if both.size else "n/a",
                  _num(np.max(both), 1e6, ".1f") if both.size else "n/a",
                  str(int(np.sum(both > Ts)))])
    sf = s.get("safety_filter", {})
    run = s.get("run", {})
    filt = ""
    if sf:
        filt = (f"<p>Safety filter: {sf.get('corrected_x', 0)} head and "
                f"{sf.get('corrected_y', 0)} beam inputs corrected to the exact step-1 safe set;"
                f" recovery law {sf.get('recovery_x', 0)} + {sf.get('recovery_y', 0)} times; "
                f"states outside their sets: head {run.get('left_set_x', 0)}, beam "
                f"{run.get('left_set_y', 0)} of {sf.get('steps', 0)} steps.</p>")
    return (
        '<h2 id="achieved">Achieved in closed loop (high-fidelity plant)</h2>'
        + _table(["worst", "achieved", "certified", "unit"], rows, (1, 2)) + filt
        + f"<h3>Solve time per step [µs] (Ts = {_num(Ts, 1e6, '.0f')} µs)</h3>"
        + "<p class='key'>Measured in the simulation process on the machine that ran it (wall "
        "clock, includes Python overhead and any load from other processes).</p>"
        + _table(["axis", "median", "p99", "max", f"steps > Ts (of {both.size})"], trows,
                 (1, 2, 3, 4))
    )


def _section_comparison(cert) -> str:
    comp = cert.comparison or {}
    if not comp:
        return ""
    names = {"mpc": "bounded-error MPC (certified)", "mpc-nosets": "MPC without sets",
             "independent": "independent-axis (P/PI + feedforward)",
             "decoupling": "model-based decoupling (García-Herreros)"}
    rows = []
    for k, r in comp.items():
        rows.append([_e(names.get(k, k)), _num(r.get("max_contour_error_m"), 1e3),
                     _num(r.get("max_abs_ex_m"), 1e3), _num(r.get("max_abs_ey_m"), 1e3),
                     _num(r.get("max_abs_theta_rad"), 1e6), _num(r.get("max_abs_current_A"))])
    return ('<h2 id="comparison">Controllers compared on the same plant and path</h2>'
            + _table(["controller", "max contour [mm]", "max |e_x| [mm]", "max |e_y| [mm]",
                      "max |theta| [µrad]", "max |i| [A]"], rows, (1, 2, 3, 4, 5)))


def _section_events(cert, s: dict) -> str:
    ev = list(cert.result.events)
    if not ev:
        return ('<h2 id="events">Events</h2><p>None: no recovery, no solver failure, no set exit,'
                " no disturbance outside W.</p>")
    shown = ev[:500]
    more = f"<p class='key'>… and {len(ev) - len(shown)} more.</p>" if len(ev) > len(shown) else ""
    lines = "<br>".join(_e(x) for x in shown)
    return (f'<h2 id="events">Events ({len(ev)})</h2><div class="events">{lines}</div>{more}')


def _section_plots(plots: list[Plot]) -> str:
    out = ['<h2 id="plots">Plots</h2>']
    for p in plots:
        b64 = base64.b64encode(p.png).decode("ascii")
        out.append(
            f'<figure id="plot-{_e(p.id)}"><h3>{_e(p.title)}</h3>'
            f'<img data-plot="{_e(p.id)}" alt="{_e(p.title)}" src="data:image/png;base64,{b64}">'
            f"<figcaption>{_e(p.caption)}</figcaption></figure>"
        )
    return "".join(out)


def render_html(cert, summary: dict, plots: list[Plot]) -> str:
    """The report as one self-contained HTML document."""
    body = "".join([
        _section_header(cert, summary),
        _section_cut(cert, summary),
        _section_bounds(cert, summary),
        _section_achieved(cert, summary),
        _section_budget(cert),
        _section_sets(cert, summary),
        _section_disturbance(cert, summary),
        _section_comparison(cert),
        _section_events(cert, summary),
        _section_plots(plots),
        "<p class='key'>Machine-readable summary: <code>summary.json</code> (schema "
        "<code>mpc_gantry/schemas/summary.schema.json</code>). How to read this certificate: "
        "<code>docs/certification.md</code>.</p>",
    ])
    title = f"{summary['verdict']}: {cert.scenario.name} on {cert.machine.name}"
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>{_e(title)}</title><style>{_CSS}</style>"
        f"<script>{_SCRIPT}</script></head>"
        f"<body data-verdict='{_e(summary['verdict'])}'>{body}</body></html>\n"
    )


# ---- writing ------------------------------------------------------------------------------------


def _check_out_dir(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise InputError("out_dir", str(out), "a directory (this path is a file)")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in REPORT_FILES)
        if foreign:
            # the directory is replaced as a whole; refuse to delete anything we did not write
            raise InputError(
                "out_dir", str(out),
                f"a new directory or one holding only a previous report ({', '.join(REPORT_FILES)}"
                f"); it also holds {foreign[:5]}",
            )


def write_report(cert, out_dir: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``out_dir/report.html`` and ``out_dir/summary.json`` atomically, as a pair.

    Everything is computed and validated in memory first; both files are then written (and
    fsynced) into a fresh temporary directory beside ``out_dir`` and moved into place by two
    renames: an existing report directory is moved aside, the new one takes its name, and the old
    one is deleted. A failure at any point before that leaves a previous report untouched and
    removes the temporary files; a crash between the two renames leaves no report at ``out_dir``
    at all (never a half-written one, never a mix of old and new). A FAIL verdict is written too.

    Parameters
    ----------
    cert : Certification
        The outcome of :func:`mpc_gantry.workflows.certification.certify`.
    out_dir : path-like
        Output directory; created (with its parents) if missing. If it exists it may hold only a
        previous report's files, since it is replaced as a whole.

    Returns
    -------
    html_path, json_path : Path

    Raises
    ------
    InputError
        ``out_dir`` is a file or holds other files; or the summary does not satisfy its schema.
    """
    out = Path(out_dir).absolute()
    _check_out_dir(out)
    summary = _jsonable(cert.summary())
    validate_summary(summary)
    text_json = json.dumps(summary, indent=2, allow_nan=False) + "\n"
    plots = make_plots(cert)
    text_html = render_html(cert, summary, plots)

    replace_dir_atomic(
        out,
        {"summary.json": text_json.encode("utf-8"), "report.html": text_html.encode("utf-8")},
    )
    return out / "report.html", out / "summary.json"
