"""The time-domain regressions: friction, masses, inertia and joint stiffness from motion runs.

All in Yuan's coordinates ``q = (x_m, y_N, theta)`` with ``F = k u`` (data-sheet force
constants); "G(n)" is equation n of Garcia-Herreros et al. 2013 (``docs/identification.md``).

``head_motion`` -> ``Me, bx, coulomb_x`` (:func:`fit_head`)
    ``Me (x_dd + d theta_dd) + bx x_d + f_cx sgn(x_d) = F_x`` (row 0 of the model).
``beam_motion`` -> ``Mt, by1, by2, coulomb_y1, coulomb_y2, Md`` (:func:`fit_beam`)
    G(18) on the sum ``F_1 + F_2``, G(19) on the difference ``F_2 - F_1`` in Yuan's frame.
``rotation_hold`` -> ``kr`` (:func:`fit_rotation_hold`)
    Static theta-row ``L cos(theta) (F_2 - F_1) = 2 kr theta`` over the hold plateaus.
``rotation_motion`` -> ``J0, c_theta`` (and ``kr``) (:func:`fit_rotation_motion`)
    G(20) in Yuan's form, the known head and drive couplings moved to the left-hand side.

One Savitzky-Golay smoothing filter is applied to the positions *and* the forces, and the
derivatives are central differences of the smoothed positions (:func:`motion_samples`), so both
sides of every equation are filtered alike. The standard errors are corrected for the residual
correlation that filter introduces (effective sample size from the residual autocorrelation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mpc_gantry.commissioning.estimates import Estimate, IdentifySettings, check_saturation
from mpc_gantry.commissioning.logs import MeasuredLog
from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import ControlParams

__all__ = ["MotionSamples", "RegressionFit", "fit_beam", "fit_head", "fit_rotation_hold",
           "fit_rotation_motion", "motion_samples"]


def _window(Ts: float, s: IdentifySettings) -> int:
    """Savitzky-Golay window length in samples (odd, longer than the polynomial order)."""
    return max(s.sg_order + 2, int(round(s.sg_window_s / Ts)) | 1)


def _savgol(x: np.ndarray, Ts: float, s: IdentifySettings, deriv: int) -> np.ndarray:
    from scipy.signal import savgol_filter

    out: np.ndarray = savgol_filter(x, _window(Ts, s), s.sg_order, deriv=deriv, delta=Ts, axis=0,
                                    mode="interp")
    return out


def _mid_force(u: np.ndarray) -> np.ndarray:
    # the ZOH input u_k acts on [t_k, t_k+1); the filtered motion at t_k sees the mean of the two
    # neighbouring intervals
    f = u.copy()
    f[1:] = 0.5 * (u[1:] + u[:-1])
    return f


def _lstsq(X: np.ndarray, y: np.ndarray, corr_lag: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Least squares with standard errors corrected for correlated residuals.

    Returns coefficients, their standard errors and the residual RMS.
    """
    n, p = X.shape
    scale = np.sqrt(np.sum(X**2, axis=0))
    scale[scale == 0] = 1.0
    Xs = X / scale
    coef, *_ = np.linalg.lstsq(Xs, y, rcond=None)
    r = y - Xs @ coef
    s2 = float(r @ r) / max(n - p, 1)
    # effective sample size from the residual autocorrelation (Bartlett), up to a few filter widths
    rc = r - r.mean()
    var = float(rc @ rc) / n if n else 0.0
    factor = 1.0
    if var > 0:
        for k in range(1, min(corr_lag, n - 1)):
            rho = float(rc[:-k] @ rc[k:]) / (n * var)
            factor += 2 * rho * (1 - k / corr_lag)
    factor = max(factor, 1.0)
    cov = s2 * factor * np.linalg.pinv(Xs.T @ Xs)
    se = np.sqrt(np.clip(np.diag(cov), 0, None)) / scale
    return coef / scale, se, math.sqrt(s2)


@dataclass(frozen=True)
class RegressionFit:
    """Outcome of one time-domain regression (for the report).

    Attributes
    ----------
    name : str
        Which equation.
    experiment : str
        The kind of run it was fitted to.
    files : tuple of str
        The log files.
    t : numpy.ndarray
        Times of the samples used [s].
    measured, fitted : numpy.ndarray
        Left-hand side as measured and as the fit reproduces it [N] or [N m].
    velocity : numpy.ndarray
        The velocity regressor (for friction curves) [m/s] or [rad/s].
    coef : dict of str to float
        Fitted coefficients [SI].
    se : dict of str to float
        Their standard errors (1 sigma) [SI].
    rms : float
        Residual RMS [N] or [N m].
    steady : numpy.ndarray or None
        Mask of the constant-velocity samples (for a friction curve), if the equation has one.
    friction : numpy.ndarray or None
        The fitted friction law ``b v + f_c sgn(v)`` at the samples [N].
    """

    name: str
    experiment: str
    files: tuple[str, ...]
    t: np.ndarray
    measured: np.ndarray
    fitted: np.ndarray
    velocity: np.ndarray
    coef: dict[str, Any]
    se: dict[str, Any]
    rms: float
    steady: np.ndarray | None = None
    friction: np.ndarray | None = None


@dataclass(frozen=True)
class MotionSamples:
    """Filtered signals of one motion log, the filter's end effects cut off.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times, shape (n,) [s].
    q : numpy.ndarray
        Smoothed ``(x_m [m], y_N [m], theta [rad])``, shape (n, 3).
    v : numpy.ndarray
        Their velocities [m/s, m/s, rad/s], shape (n, 3).
    a : numpy.ndarray
        Their accelerations [m/s^2, m/s^2, rad/s^2], shape (n, 3).
    F : numpy.ndarray
        Smoothed forces ``(F_x, F_1, F_2)`` [N], shape (n, 3).
    log : MeasuredLog
        The log they come from.
    window : int
        Savitzky-Golay window [samples].
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    F: np.ndarray
    log: MeasuredLog
    window: int


def _steady(acc: np.ndarray) -> np.ndarray:
    """Mask of the constant-velocity samples: acceleration below 5 % of its peak."""
    out: np.ndarray = np.abs(acc) < 0.05 * max(float(np.max(np.abs(acc))), 1e-30)
    return out


def motion_samples(logs: list[MeasuredLog], cp: ControlParams,
                   s: IdentifySettings) -> list[MotionSamples]:
    """Filtered signals of motion logs: positions, velocities, accelerations, forces, theta.

    Parameters
    ----------
    logs : list of MeasuredLog
        Motion runs (each refused if saturated).
    cp : ControlParams
        Base lumped parameters (``L`` [m], ``kx``, ``ky`` [N/A]).
    s : IdentifySettings
        Filter settings.

    Returns
    -------
    list of MotionSamples
    """
    out = []
    for lg in logs:
        check_saturation(lg, cp, s)
        Ts = lg.Ts
        q = np.column_stack([lg.y[:, 0], 0.5 * (lg.y[:, 1] + lg.y[:, 2]),
                             np.arcsin(np.clip((lg.y[:, 2] - lg.y[:, 1]) / (2 * cp.L), -1, 1))])
        F = _mid_force(lg.u) * np.array([cp.kx, cp.ky, cp.ky])
        # one smoothing filter on both sides of the equations, then central differences: the
        # filter commutes with the differences, and the second difference of a ZOH-driven mass
        # equals the mean of the two neighbouring inputs exactly. (Savitzky-Golay derivative
        # kernels would not match the smoothing kernel applied to the forces: a bias of ~1 % in
        # the masses at a 41 ms window.)
        qf = _savgol(q, Ts, s, 0)
        v = np.gradient(qf, Ts, axis=0)
        a = np.zeros_like(qf)
        a[1:-1] = (qf[2:] - 2 * qf[1:-1] + qf[:-2]) / Ts**2
        Ff = _savgol(F, Ts, s, 0)
        w = _window(Ts, s)
        edge = w  # the filter's end effects
        sl = slice(edge, lg.t.size - edge)
        out.append(MotionSamples(t=lg.t[sl], q=qf[sl], v=v[sl], a=a[sl], F=Ff[sl], log=lg,
                                 window=w))
    return out


def _plateau_speeds(v: np.ndarray, v_min: float) -> np.ndarray:
    """Distinct speeds the axis held for at least 0.1 s worth of samples (histogram modes)."""
    av = np.abs(v[np.abs(v) > v_min])
    if av.size == 0:
        return np.array([])
    hist, edges = np.histogram(av, bins=60)
    peaks = [0.5 * (edges[i] + edges[i + 1]) for i in range(hist.size)
             if hist[i] > 0.05 * av.size]
    return np.array(peaks)


def _require_speeds(samples: list[MotionSamples], idx: int, field_: str, s: IdentifySettings,
                    settings_key: str = "speeds") -> float:
    """The speed below which samples are left out [m/s or rad/s]; refuses < 2 plateau speeds."""
    speeds: list[float] = []
    for smp in samples:
        sp = smp.log.settings.get(settings_key)
        if sp:
            speeds += list(sp)
    vmax = max(float(np.max(np.abs(smp.v[:, idx]))) for smp in samples)
    v_min = s.v_min_frac * (min(speeds) if speeds else 0.1 * vmax)
    all_v = np.concatenate([smp.v[:, idx] for smp in samples])
    plateaus = _plateau_speeds(all_v, v_min)
    if plateaus.size < 2 or plateaus.max() < 1.5 * plateaus.min():
        example = "0.1 and 0.4 rad/s" if idx == 2 else "0.1 and 0.5 m/s"
        raise InputError(field_, f"{plateaus.size} distinct plateau speed(s)",
                         f"runs at >= 2 clearly different constant speeds (e.g. {example}) "
                         "so that viscous and Coulomb friction separate (a stroke too short for "
                         "the speed gives no plateau)", samples[0].log.source)
    return v_min


def _check_accel_content(a: np.ndarray, field_: str, source: str) -> None:
    if np.sum(np.abs(a) > 0.2 * np.max(np.abs(a) + 1e-30)) < 50 or np.max(np.abs(a)) < 1e-3:
        raise InputError(field_, "no constant-acceleration phases at speed",
                         "ramps of constant acceleration (e.g. 1-5 m/s^2) between the plateaus, "
                         "at least 0.05 s each, so that the mass is observable", source)


def fit_head(logs: list[MeasuredLog], cp: ControlParams,
             s: IdentifySettings | None = None) -> tuple[dict[str, Estimate], RegressionFit]:
    """``Me, bx, coulomb_x`` from head runs (beam held).

    Parameters
    ----------
    logs : list of MeasuredLog
        ``head_motion`` logs.
    cp : ControlParams
        Base machine's lumped parameters (``kx``, ``L``, limits).
    s : IdentifySettings, optional
        Filter and refusal settings.

    Returns
    -------
    estimates : dict of str to Estimate
        ``Me`` [kg], ``bx`` [N s/m], ``coulomb_x`` [N].
    fit : RegressionFit
    """
    s = s or IdentifySettings()
    smp = motion_samples(logs, cp, s)
    v_min = _require_speeds(smp, 0, "head_motion", s)
    X_parts, y_parts, t, vel = [], [], [], []
    for m in smp:
        keep = np.abs(m.v[:, 0]) > v_min
        # row 0 of the full model: Me (x_dd + d theta_dd); the beam's residual rotation matters
        acc = m.a[keep, 0] + cp.d * m.a[keep, 2]
        X_parts.append(np.column_stack([acc, m.v[keep, 0], np.sign(m.v[keep, 0])]))
        y_parts.append(m.F[keep, 0])
        t.append(m.t[keep])
        vel.append(m.v[keep, 0])
    X, y = np.vstack(X_parts), np.concatenate(y_parts)
    _check_accel_content(X[:, 0], "head_motion", logs[0].source)
    c, se, rms = _lstsq(X, y, 4 * smp[0].window)
    files = tuple(lg.source for lg in logs)
    exp = "head_motion (G sec. 2.4: constant-velocity and constant-acceleration cycles)"
    est = {
        "Me": Estimate("Me", c[0], se[0], "kg", exp, files),
        "bx": Estimate("bx", c[1], se[1], "N s/m", exp, files),
        "coulomb_x": Estimate("coulomb_x", c[2], se[2], "N", exp, files),
    }
    fit = RegressionFit("head: F_x = Me x_dd + bx x_d + fcx sgn(x_d)", "head_motion", files,
                        np.concatenate(t), y, X @ c, np.concatenate(vel),
                        dict(Me=c[0], bx=c[1], fcx=c[2]), dict(Me=se[0], bx=se[1], fcx=se[2]), rms,
                        _steady(X[:, 0]), X[:, 1:3] @ c[1:3])
    return est, fit


def fit_beam(logs: list[MeasuredLog], cp: ControlParams, Me: float,
             s: IdentifySettings | None = None) -> tuple[dict[str, Estimate], list[RegressionFit]]:
    """``Mt, by1, by2, coulomb_y1, coulomb_y2, Md`` from synchronised beam runs (G(18), G(19)).

    G(19) on the difference reads, in Yuan's coordinates (theta-row of the full model,
    ``theta ~ 0``), ``F_2 - F_1 = (Me x_bar/L - Md) y_N_dd + (by2 - by1) y_N_d + (fc2 - fc1) sgn
    + 2 kr theta / L``: ``Md`` needs ``Me`` (the head's lever ``Me x_bar`` is where G(19) and
    Yuan's frame differ).

    Parameters
    ----------
    logs : list of MeasuredLog
        ``beam_motion`` logs.
    cp : ControlParams
        Base lumped parameters (``ky``, ``L``).
    Me : float
        Head mass (identified or from the base file) [kg], for the lever ``Me x_bar`` in G(19).
    s : IdentifySettings, optional
        Filter and refusal settings.

    Returns
    -------
    estimates : dict of str to Estimate
        ``Mt, Md`` [kg], ``by1, by2`` [N s/m], ``coulomb_y1, coulomb_y2`` [N].
    fits : list of RegressionFit
        The sum and the difference equation.
    """
    s = s or IdentifySettings()
    smp = motion_samples(logs, cp, s)
    v_min = _require_speeds(smp, 1, "beam_motion", s)
    Xs_parts, ys_parts, Xd_parts, yd_parts, t, vel, xb_parts = [], [], [], [], [], [], []
    for m in smp:
        v = m.v[:, 1]
        keep = np.abs(v) > v_min
        sg = np.sign(v[keep])
        # theta_dd columns: the coupling (Me x_bar - Md L) theta_dd of row 1 and J theta_dd of
        # the theta-row, excited by the residual rotation under the servo
        Xs_parts.append(np.column_stack([m.a[keep, 1], v[keep], sg, m.a[keep, 2]]))
        ys_parts.append(m.F[keep, 1] + m.F[keep, 2])
        x_bar = m.log.x_bar_m
        Xd_parts.append(np.column_stack([m.a[keep, 1], v[keep], sg, 2 * m.q[keep, 2] / cp.L,
                                         np.full(keep.sum(), 1.0), m.a[keep, 2]]))
        yd_parts.append(m.F[keep, 2] - m.F[keep, 1])
        xb_parts.append(np.full(keep.sum(), x_bar))
        t.append(m.t[keep])
        vel.append(v[keep])
    Xs, ys = np.vstack(Xs_parts), np.concatenate(ys_parts)
    Xd, yd = np.vstack(Xd_parts), np.concatenate(yd_parts)
    xb = np.concatenate(xb_parts)
    _check_accel_content(Xs[:, 0], "beam_motion", logs[0].source)
    lag = 4 * smp[0].window
    cs, ses, rms_s = _lstsq(Xs, ys, lag)
    cd, sed, rms_d = _lstsq(Xd, yd, lag)
    files = tuple(lg.source for lg in logs)
    exp = "beam_motion (G(18)/(19): synchronised constant-velocity and -acceleration cycles)"
    x_bar = float(np.mean(xb))
    Md = Me * x_bar / cp.L - cd[0]
    se_c = 0.5 * math.hypot(ses[2], sed[2])
    est = {
        "Mt": Estimate("Mt", cs[0], ses[0], "kg", exp, files),
        "by1": Estimate("by1", 0.5 * (cs[1] - cd[1]), 0.5 * math.hypot(ses[1], sed[1]), "N s/m",
                        exp, files),
        "by2": Estimate("by2", 0.5 * (cs[1] + cd[1]), 0.5 * math.hypot(ses[1], sed[1]), "N s/m",
                        exp, files),
        "coulomb_y1": Estimate("coulomb_y1", 0.5 * (cs[2] - cd[2]), se_c, "N", exp, files),
        "coulomb_y2": Estimate("coulomb_y2", 0.5 * (cs[2] + cd[2]), se_c, "N", exp, files),
        "Md": Estimate("Md", Md, sed[0], "kg", exp, files),
    }
    fits = [
        RegressionFit("beam sum G(18): F1 + F2 = Mt yN_dd + (by1+by2) yN_d + (fc1+fc2) sgn",
                      "beam_motion", files, np.concatenate(t), ys, Xs @ cs, np.concatenate(vel),
                      dict(Mt=cs[0], b_sum=cs[1], fc_sum=cs[2]),
                      dict(Mt=ses[0], b_sum=ses[1], fc_sum=ses[2]), rms_s, _steady(Xs[:, 0]),
                      Xs[:, 1:3] @ cs[1:3]),
        RegressionFit("beam difference G(19): F2 - F1 = (Me x/L - Md) yN_dd + (by2-by1) yN_d + ...",
                      "beam_motion", files, np.concatenate(t), yd, Xd @ cd, np.concatenate(vel),
                      dict(lever=cd[0], b_diff=cd[1], fc_diff=cd[2]),
                      dict(lever=sed[0], b_diff=sed[1], fc_diff=sed[2]), rms_d),
    ]
    return est, fits


def _theta_torque(m: MotionSamples, cp: ControlParams) -> np.ndarray:
    """Drive torque about the beam centre ``L cos(theta) (F_2 - F_1)`` [N m]."""
    th = m.q[:, 2]
    out: np.ndarray = cp.L * np.cos(th) * (m.F[:, 2] - m.F[:, 1])
    return out


def _hold_points(smp: list[MotionSamples],
                 cp: ControlParams) -> tuple[list[float], list[float], list[float]]:
    """Angle [rad], torque [N m] and time [s] of every hold plateau (at rest >= 0.2 s).

    Each plateau gives the means over its second half (the first half still settles).
    """
    th_pts, T_pts, t_pts = [], [], []
    for m in smp:
        T = _theta_torque(m, cp)
        rate = np.abs(m.v[:, 2])
        th = m.q[:, 2]
        rest = rate < 0.05 * max(float(np.max(rate)), 1e-30)  # far slower than the ramps
        n_min = int(0.2 / m.log.Ts)
        k = 0
        n = rest.size
        while k < n:
            if not rest[k]:
                k += 1
                continue
            j = k
            while j < n and rest[j]:
                j += 1
            if j - k >= n_min:
                h = slice((k + j) // 2, j)
                th_pts.append(float(np.mean(th[h])))
                T_pts.append(float(np.mean(T[h])))
                t_pts.append(float(np.mean(m.t[h])))
            k = j
    return th_pts, T_pts, t_pts


def fit_rotation_hold(logs: list[MeasuredLog], cp: ControlParams, Me: float, Md: float,
                      s: IdentifySettings | None = None) -> tuple[dict[str, Estimate],
                                                                  RegressionFit]:
    """``kr`` from fixed-angle holds: ``L cos(theta)(F_2 - F_1) = 2 kr theta`` (G sec. 2.4).

    Each hold plateau (beam at rest for at least 0.2 s) gives one point (mean over its second
    half); the standard error comes from the scatter of the points about the line.

    Parameters
    ----------
    logs : list of MeasuredLog
        ``rotation_hold`` logs.
    cp : ControlParams
        Base lumped parameters (``L`` [m], ``encoder_m`` [m]).
    Me, Md : float
        Head mass and drive mass difference [kg] (for the small inertial correction).
    s : IdentifySettings, optional
        Filter and refusal settings.

    Returns
    -------
    estimates : dict of str to Estimate
        ``kr`` [N m/rad].
    fit : RegressionFit
    """
    s = s or IdentifySettings()
    smp = motion_samples(logs, cp, s)
    th_pts, T_pts, t_pts = _hold_points(smp, cp)
    th_pts_a, T_pts_a = np.array(th_pts), np.array(T_pts)
    src = logs[0].source
    distinct = (np.unique(np.round(th_pts_a / (np.ptp(th_pts_a) + 1e-30) * 20)).size
                if th_pts_a.size else 0)
    if th_pts_a.size < 3 or distinct < 3:
        raise InputError("rotation_hold", f"{th_pts_a.size} hold plateau(s)",
                         ">= 3 holds at different angles, each at rest for >= 0.2 s (e.g. -theta, "
                         "0, +theta; Garcia uses -0.1 ... +0.1 rad in 0.01 rad steps)", src)
    # angle resolution: the encoder must resolve the angle range
    if np.ptp(th_pts_a) * 2 * cp.L < 200 * cp.encoder_m:
        raise InputError("rotation_hold", f"angle range {np.ptp(th_pts_a):.3g} rad",
                         f"holds spanning at least {200 * cp.encoder_m / (2 * cp.L):.3g} rad "
                         "(200 encoder steps of y_2 - y_1): rotate further", src)
    X = np.column_stack([2 * th_pts_a, np.ones_like(th_pts_a)])
    c, se, rms = _lstsq(X, T_pts_a, 1)
    files = tuple(lg.source for lg in logs)
    exp = "rotation_hold (G sec. 2.4: fixed-angle holds)"
    est = {"kr": Estimate("kr", c[0], se[0], "N m/rad", exp, files)}
    fit = RegressionFit("holds: L cos(theta)(F2 - F1) = 2 kr theta + offset", "rotation_hold",
                        files, np.array(t_pts), T_pts_a, X @ c, th_pts_a,
                        dict(kr=c[0], offset=c[1]), dict(kr=se[0], offset=se[1]), rms)
    return est, fit


def fit_rotation_motion(logs: list[MeasuredLog], cp: ControlParams, known: dict[str, float],
                        s: IdentifySettings | None = None) -> tuple[dict[str, Estimate],
                                                                    RegressionFit]:
    """``J0, c_theta`` (and ``kr``) from rotation cycles, G(20) in Yuan's coordinates.

    ``L cos(theta)(F_2 - F_1) - Me d x_dd - (Me x_bar - Md L) y_N_dd = J(x_bar) theta_dd
    + (c_theta + (by1 + by2) L^2) theta_d + 2 kr theta + L (fc1 + fc2) sgn(theta_d)`` with
    ``J0 = J(x_bar) - Me x_bar^2``.

    Parameters
    ----------
    logs : list of MeasuredLog
        ``rotation_motion`` logs (any head positions).
    cp : ControlParams
        Base lumped parameters (``L``, ``d`` [m]).
    known : dict
        ``Me, Md, by1, by2, coulomb_y1, coulomb_y2`` (identified or base values) [SI].
    s : IdentifySettings, optional
        Filter and refusal settings.

    Returns
    -------
    estimates : dict of str to Estimate
        ``J0`` [kg m^2], ``c_theta`` [N m s/rad], ``kr`` [N m/rad].
    fit : RegressionFit
    """
    s = s or IdentifySettings()
    smp = motion_samples(logs, cp, s)
    v_min = _require_speeds(smp, 2, "rotation_motion", s, settings_key="rates")
    Me, Md, d, L = known["Me"], known["Md"], cp.d, cp.L
    fc = known["coulomb_y1"] + known["coulomb_y2"]
    X_parts, y_parts, t, vel = [], [], [], []
    for m in smp:
        x_bar = m.log.x_bar_m
        keep = np.abs(m.v[:, 2]) > v_min
        T = _theta_torque(m, cp)
        lhs = (T - Me * d * m.a[:, 0] - (Me * x_bar - Md * L) * m.a[:, 1]
               - L * fc * np.sign(m.v[:, 2]))[keep]
        X_parts.append(np.column_stack([m.a[keep, 2], m.v[keep, 2], 2 * m.q[keep, 2],
                                        np.full(keep.sum(), x_bar**2)]))
        y_parts.append(lhs)
        t.append(m.t[keep])
        vel.append(m.v[keep, 2])
    X4, y_all = np.vstack(X_parts), np.concatenate(y_parts)
    _check_accel_content(X4[:, 0], "rotation_motion", logs[0].source)
    # J(x_bar) = J0 + Me x_bar^2: move the known Me x_bar^2 theta_dd to the left-hand side
    y = y_all - Me * X4[:, 3] * X4[:, 0]
    X = X4[:, :3]
    c, se, rms = _lstsq(X, y, 4 * smp[0].window)
    files = tuple(lg.source for lg in logs)
    exp = "rotation_motion (G(20): rotation at constant rates and accelerations)"
    b_rot = (known["by1"] + known["by2"]) * L**2
    est = {
        "J0": Estimate("J0", c[0], se[0], "kg m^2", exp, files),
        "c_theta": Estimate("c_theta", c[1] - b_rot, se[1], "N m s/rad", exp, files),
        "kr": Estimate("kr", c[2], se[2], "N m/rad", exp, files),
    }
    fit = RegressionFit("rotation G(20): torque = J theta_dd + (c_theta + b L^2) theta_d + ...",
                        "rotation_motion", files, np.concatenate(t), y, X @ c, np.concatenate(vel),
                        dict(J0=c[0], c_rot=c[1], kr=c[2]), dict(J0=se[0], c_rot=se[1], kr=se[2]),
                        rms)
    return est, fit
