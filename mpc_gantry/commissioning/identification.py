"""Commissioning: identify a machine's parameters from its own measured logs.

Input: measured logs (CSV or ``.npz``, see :func:`load_log`) of the runs that
:mod:`mpc_gantry.commissioning.experiments` generates, and a *base* machine file (the builder's nominal file: it
supplies the geometry ``L, d, w_N, L_b, L_h``, the force constants from the data sheet, limits,
encoder and travel, and the starting point of the chirp fit). Output: a machine TOML of the same
schema as the shipped ones in which every identified number carries, in its ``source``, its
standard error and the experiment (and file) it came from.

Steps (all in Yuan's coordinates ``x_m, y_N, theta``; ``F = k u`` with the data-sheet constants):

``head_motion``  -> ``Me, bx, coulomb_x``
    ``Me (x_dd + d theta_dd) + bx x_d + f_cx sgn(x_d) = F_x`` (row 0 of the model), least squares.
``beam_motion``  -> ``Mt, by1, by2, coulomb_y1, coulomb_y2, Md``
    G(18) on the sum ``F_1 + F_2 = Mt y_N_dd + (by1 + by2) y_N_d + (fc1 + fc2) sgn``; G(19) on the
    difference, which in Yuan's coordinates (theta-row of the full model, ``theta ~ 0``) reads
    ``F_2 - F_1 = (Me x_bar/L - Md) y_N_dd + (by2 - by1) y_N_d + (fc2 - fc1) sgn + 2 kr theta / L``
    (so ``Md`` needs ``Me``; the head's lever ``Me x_bar`` is where G(19) and Yuan's frame differ).
``rotation_hold`` -> ``kr``
    Static theta-row: ``L cos(theta) (F_2 - F_1) = 2 kr theta`` over the hold plateaus.
``rotation_motion`` -> ``J0, c_theta`` (and ``kr``)
    G(20) in Yuan's form: ``L cos(theta)(F_2 - F_1) - Me d x_dd - (Me x_bar - Md L) y_N_dd
    = J(x_bar) theta_dd + (c_theta + (by1 + by2) L^2) theta_d + 2 kr theta
    + L (fc1 + fc2) sgn(theta_d)``, ``J0 = J(x_bar) - Me x_bar^2``.
``chirp`` -> ``J0, kr, c_theta`` (and ``Mt, by`` when no beam run is given)
    Yuan sec. III, but fitted with the *full* linearised 3-DOF model (the one
    :meth:`GantryPlant.frequency_response` uses: ``M_e x_bar`` coupling kept, head free) rather
    than Y(15), because Y(15) drops that coupling and misplaces the anti-resonance by up to 5 Hz at
    ``x_bar = -0.66 m`` (``docs/models.md``). The measured response is the H1 estimate
    (Welch) from the excited drive's current to the same drive's *position*; the model is the same
    response discretised exactly with a zero-order hold, so the sample-and-hold phase is in the
    model, not in the residual. Logs at several head positions and both drives are fitted jointly.

Derivatives of the encoder signals come from a Savitzky-Golay filter; the forces go through the
same filter so that both sides of every regression are filtered alike. The standard errors of the
regressions are corrected for the filter's correlation of the residuals (effective sample size
from the residual autocorrelation). The mass split (``M1, M2, M_n`` or ``m_1, m_2, m_b``) follows
from ``Mt, Md, J0`` and the bar-inertia assumption of G(21) (Yuan: Y(2)); it is only as good as
that assumption, which is why the report lists the lumped numbers the controller uses.

Bad data is refused with :class:`~mpc_gantry.errors.InputError` saying what is wrong and what to
record instead: missing channels, non-uniform or too short logs, saturated inputs, too few
plateau speeds or hold angles, a chirp whose band misses the anti-resonance.

Log convention: row k holds the readings at ``t_k`` and the input applied from ``t_k`` to
``t_{k+1}`` (what :func:`mpc_gantry.commissioning.experiments.simulate` writes).
"""

from __future__ import annotations

import io
import json
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mpc_gantry.commissioning.experiments import EXPERIMENT_KINDS, LOG_COLUMNS, write_csv_atomic
from mpc_gantry.errors import InputError
from mpc_gantry.fileio import write_atomic
from mpc_gantry.machine.parameters import ControlParams, Machine, load_machine, machine_from_dict

__all__ = ["Estimate", "IdentificationResult", "IdentifySettings", "MeasuredLog", "fit_beam",
           "fit_chirp", "fit_head", "fit_rotation_hold", "fit_rotation_motion", "identify",
           "linear_model", "load_log", "register_cli", "save_log", "write_machine_toml"]


# ---- logs ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MeasuredLog:
    """One measured identification run.

    Attributes
    ----------
    experiment : str
        One of ``experiments.EXPERIMENT_KINDS``.
    t : numpy.ndarray
        Sample times (uniform), shape (n,) [s].
    y : numpy.ndarray
        Encoder readings ``(x_m, y_1, y_2)``, shape (n, 3) [m].
    u : numpy.ndarray
        Applied inputs ``(u_x, u_1, u_2)``, shape (n, 3) [A] (or [N] for force-input machines).
    x_bar_m : float
        Head position of the run [m] (the median head reading).
    source : str
        File it was read from.
    settings : dict
        Header entries (amplitude, band, ...).
    """

    experiment: str
    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    x_bar_m: float
    source: str = "<memory>"
    settings: dict = field(default_factory=dict)

    @property
    def Ts(self) -> float:
        """Sampling period [s]."""
        return float(self.t[1] - self.t[0])


def _parse_value(s: str) -> Any:
    s = s.strip()
    try:
        return json.loads(s.replace("'", '"'))
    except ValueError:
        return s


def log_from_dict(d: dict, source: str = "<memory>") -> MeasuredLog:
    """Build and validate a :class:`MeasuredLog` from arrays (as :func:`experiments.simulate`
    returns them).

    Parameters
    ----------
    d : dict
        ``t, x_m, y_1, y_2, u_x, u_1, u_2`` arrays and ``experiment``.
    source : str
        For messages.

    Returns
    -------
    MeasuredLog
    """
    exp = d.get("experiment")
    if exp not in EXPERIMENT_KINDS:
        raise InputError("experiment", exp, f"one of {list(EXPERIMENT_KINDS)} (say in the log "
                         "header which run it is, e.g. '# experiment = chirp')", source)
    missing = [c for c in LOG_COLUMNS if c not in d]
    if missing:
        raise InputError("columns", missing, f"all of {list(LOG_COLUMNS)}: record time, the three "
                         "encoder positions and the three applied currents (forces)", source)
    try:
        arr = {c: np.asarray(d[c], dtype=float).reshape(-1) for c in LOG_COLUMNS}
    except (TypeError, ValueError) as exc:
        raise InputError("columns", "non-numeric data", "numbers in every column", source) from exc
    n = arr["t"].size
    if any(a.size != n for a in arr.values()):
        raise InputError("columns", {c: a.size for c, a in arr.items()},
                         "the same number of samples in every column", source)
    for c, a in arr.items():
        if not np.all(np.isfinite(a)):
            raise InputError(c, "NaN/inf", "finite samples (re-record without dropouts)", source)
    if n < 200:
        raise InputError("samples", n, "at least 200 samples (record the whole program)", source)
    dt = np.diff(arr["t"])
    Ts = float(np.median(dt))
    if Ts <= 0 or np.max(np.abs(dt - Ts)) > 1e-3 * Ts:
        raise InputError("t", f"steps from {dt.min():.3g} to {dt.max():.3g} s",
                         "uniformly sampled time (one fixed servo period, no gaps)", source)
    y = np.column_stack([arr["x_m"], arr["y_1"], arr["y_2"]])
    u = np.column_stack([arr["u_x"], arr["u_1"], arr["u_2"]])
    x_bar = d.get("x_bar_m")
    x_bar = float(np.median(y[:, 0])) if x_bar is None else float(x_bar)
    settings = dict(d.get("settings") or {})
    return MeasuredLog(str(exp), arr["t"], y, u, x_bar, source, settings)


def load_log(path: str | os.PathLike) -> MeasuredLog:
    """Read a measured log.

    CSV: ``#`` header lines ``key = value`` (at least ``experiment = <kind>``; optional
    ``x_bar_m``, settings), then a line with the column names ``t,x_m,y_1,y_2,u_x,u_1,u_2`` (any
    order, extra columns ignored), then the samples. ``.npz``: one array per column plus a string
    array ``experiment`` (optional ``x_bar_m``).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    MeasuredLog

    Raises
    ------
    InputError
        For an unreadable file, an unknown experiment, missing channels, non-uniform time,
        non-finite samples or fewer than 200 samples.
    """
    p = Path(path)
    src = str(p)
    if not p.is_file():
        raise InputError("log", src, "an existing .csv or .npz file", src)
    d: dict[str, Any] = {}
    if p.suffix == ".npz":
        try:
            with np.load(p, allow_pickle=False) as z:
                for k in z.files:
                    d[k] = z[k]
        except (OSError, ValueError) as exc:
            raise InputError("log", src, f"a readable .npz file ({exc})", src) from exc
        for key in ("experiment",):
            if key in d:
                d[key] = str(d[key])
        if "x_bar_m" in d:
            d["x_bar_m"] = float(d["x_bar_m"])
        return log_from_dict(d, src)
    if p.suffix != ".csv":
        raise InputError("log", src, "a .csv or .npz file", src)
    header: dict[str, Any] = {}
    names: list[str] | None = None
    rows: list[list[float]] = []
    with open(p) as fh:
        for i, line in enumerate(fh):
            s = line.strip()
            if not s:
                continue
            if s.startswith("#"):
                body = s.lstrip("#").strip()
                if "=" in body:
                    k, v = body.split("=", 1)
                    header[k.strip()] = _parse_value(v)
                elif "," in body and names is None:
                    names = [c.strip() for c in body.split(",")]
                continue
            if names is None and not s[0].isdigit() and s[0] not in "+-.":
                names = [c.strip() for c in s.split(",")]
                continue
            try:
                rows.append([float(c) for c in s.split(",")])
            except ValueError as exc:
                raise InputError(f"line {i + 1}", s[:60], "comma-separated numbers", src) from exc
    if names is None:
        raise InputError("columns", None, f"a header line naming the columns {list(LOG_COLUMNS)}",
                         src)
    if not rows or any(len(r) != len(names) for r in rows):
        raise InputError("rows", len(rows), f"rows of {len(names)} numbers", src)
    data = np.array(rows)
    for j, c in enumerate(names):
        d[c] = data[:, j]
    d["experiment"] = header.pop("experiment", None)
    if "x_bar_m" in header:
        d["x_bar_m"] = float(header.pop("x_bar_m"))
    header.pop("Ts", None)
    d["settings"] = header
    return log_from_dict(d, src)


def save_log(log: dict | MeasuredLog, path: str | os.PathLike) -> Path:
    """Write a log as CSV or ``.npz`` (by suffix), atomically; readable by :func:`load_log`.

    Parameters
    ----------
    log : dict or MeasuredLog
        As returned by :func:`mpc_gantry.commissioning.experiments.simulate`.
    path : path-like

    Returns
    -------
    Path
    """
    lg = log if isinstance(log, MeasuredLog) else log_from_dict(log)
    out = Path(path)
    cols = [lg.t, *lg.y.T, *lg.u.T]
    if out.suffix == ".npz":
        buf = io.BytesIO()
        np.savez(buf, **dict(zip(LOG_COLUMNS, cols, strict=True)),
                 experiment=np.array(lg.experiment), x_bar_m=np.array(lg.x_bar_m))
        return write_atomic(out, buf.getvalue())
    if out.suffix != ".csv":
        raise InputError("path", str(out), "a file name ending in .csv or .npz")
    header = [f"experiment = {lg.experiment}", f"x_bar_m = {lg.x_bar_m!r}"]
    header += [f"{k} = {json.dumps(v)}" for k, v in lg.settings.items()]
    header.append(",".join(LOG_COLUMNS))
    return write_csv_atomic(out, np.column_stack(cols), header)


# ---- settings and estimates ---------------------------------------------------------------------


@dataclass(frozen=True)
class IdentifySettings:
    """Settings of the identification.

    Attributes
    ----------
    sg_window_s : float
        Savitzky-Golay window for velocities and accelerations [s].
    sg_order : int
        Polynomial order of the Savitzky-Golay filter.
    v_min_frac : float
        Samples slower than this fraction of the slowest plateau speed are left out of the
        friction regressions (the sign of the Coulomb term is undefined near rest) [-].
    saturation_frac : float
        A log whose input sits at its limit for more than this fraction of the samples is refused.
    welch_segment_s : float
        Welch segment length of the chirp's H1 estimate [s] (frequency resolution 1/segment).
    min_coherence : float
        Chirp bins below this coherence are left out of the fit.
    """

    sg_window_s: float = 0.041
    sg_order: int = 3
    v_min_frac: float = 0.3
    saturation_frac: float = 1e-3
    welch_segment_s: float = 4.096
    min_coherence: float = 0.8


@dataclass(frozen=True)
class Estimate:
    """One identified number.

    Attributes
    ----------
    name : str
        Lumped parameter name (``ControlParams`` field) or native parameter name.
    value : float
        Estimate [unit].
    se : float
        Standard error (1 sigma) [unit].
    unit : str
    experiment : str
        Which run(s) it came from.
    files : tuple of str
        The log files.
    """

    name: str
    value: float
    se: float
    unit: str
    experiment: str
    files: tuple[str, ...] = ()

    def describe(self) -> str:
        """``"identified: v +- se unit (1 sigma) from <experiment> [files]"``."""
        files = ", ".join(Path(f).name for f in self.files)
        return (f"identified: {self.value:.6g} +- {self.se:.2g} {self.unit} (1 sigma) from "
                f"{self.experiment}" + (f" [{files}]" if files else ""))


def _savgol(x: np.ndarray, Ts: float, s: IdentifySettings, deriv: int) -> np.ndarray:
    from scipy.signal import savgol_filter

    w = max(s.sg_order + 2, int(round(s.sg_window_s / Ts)) | 1)
    return savgol_filter(x, w, s.sg_order, deriv=deriv, delta=Ts, axis=0, mode="interp")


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


def _check_saturation(log: MeasuredLog, cp: ControlParams, s: IdentifySettings) -> None:
    lim = np.array([cp.ix_max, cp.iy_max, cp.iy_max])
    at = np.abs(log.u) >= 0.999 * lim
    frac = at.mean(axis=0)
    if np.any(frac > s.saturation_frac):
        j = int(np.argmax(frac))
        ch = LOG_COLUMNS[4 + j]
        raise InputError(ch, f"at its limit +-{lim[j]:g} for {100 * frac[j]:.2g} % of the samples",
                         "an unsaturated run: lower the amplitude, speed or acceleration and "
                         "record again (a saturated input is not the force the model sees)",
                         log.source)


@dataclass(frozen=True)
class RegressionFit:
    """Outcome of one time-domain regression (for the report).

    Attributes
    ----------
    name : str
        Which equation.
    experiment : str
    files : tuple of str
    t : numpy.ndarray
        Times of the samples used [s].
    measured, fitted : numpy.ndarray
        Left-hand side as measured and as the fit reproduces it [N] or [N m].
    velocity : numpy.ndarray
        The velocity regressor (for friction curves) [m/s] or [rad/s].
    coef : dict of str to float
    se : dict of str to float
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
    coef: dict
    se: dict
    rms: float
    steady: np.ndarray | None = None
    friction: np.ndarray | None = None


def _steady(acc: np.ndarray) -> np.ndarray:
    return np.abs(acc) < 0.05 * max(float(np.max(np.abs(acc))), 1e-30)


def _logs_of(logs, kind: str) -> list[MeasuredLog]:
    return [lg for lg in logs if lg.experiment == kind]


def _motion_samples(logs: list[MeasuredLog], cp: ControlParams, s: IdentifySettings):
    """Filtered signals of motion logs: positions, velocities, accelerations, forces, theta."""
    out = []
    for lg in logs:
        _check_saturation(lg, cp, s)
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
        w = max(s.sg_order + 2, int(round(s.sg_window_s / Ts)) | 1)
        edge = w  # the filter's end effects
        sl = slice(edge, lg.t.size - edge)
        out.append(dict(t=lg.t[sl], q=qf[sl], v=v[sl], a=a[sl], F=Ff[sl], log=lg, w=w))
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


def _require_speeds(samples, idx: int, field_: str, s: IdentifySettings, settings_key="speeds"):
    speeds = []
    for smp in samples:
        sp = smp["log"].settings.get(settings_key)
        if sp:
            speeds += list(sp)
    vmax = max(float(np.max(np.abs(smp["v"][:, idx]))) for smp in samples)
    v_min = s.v_min_frac * (min(speeds) if speeds else 0.1 * vmax)
    all_v = np.concatenate([smp["v"][:, idx] for smp in samples])
    plateaus = _plateau_speeds(all_v, v_min)
    if plateaus.size < 2 or plateaus.max() < 1.5 * plateaus.min():
        example = "0.1 and 0.4 rad/s" if idx == 2 else "0.1 and 0.5 m/s"
        raise InputError(field_, f"{plateaus.size} distinct plateau speed(s)",
                         f"runs at >= 2 clearly different constant speeds (e.g. {example}) "
                         "so that viscous and Coulomb friction separate (a stroke too short for "
                         "the speed gives no plateau)", samples[0]["log"].source)
    return v_min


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

    Returns
    -------
    estimates, fit
    """
    s = s or IdentifySettings()
    smp = _motion_samples(logs, cp, s)
    v_min = _require_speeds(smp, 0, "head_motion", s)
    X, y, t, vel = [], [], [], []
    for m in smp:
        keep = np.abs(m["v"][:, 0]) > v_min
        # row 0 of the full model: Me (x_dd + d theta_dd); the beam's residual rotation matters
        acc = m["a"][keep, 0] + cp.d * m["a"][keep, 2]
        X.append(np.column_stack([acc, m["v"][keep, 0], np.sign(m["v"][keep, 0])]))
        y.append(m["F"][keep, 0])
        t.append(m["t"][keep])
        vel.append(m["v"][keep, 0])
    X, y = np.vstack(X), np.concatenate(y)
    _check_accel_content(X[:, 0], "head_motion", logs[0].source)
    c, se, rms = _lstsq(X, y, 4 * smp[0]["w"])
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


def _check_accel_content(a: np.ndarray, field_: str, source: str) -> None:
    if np.sum(np.abs(a) > 0.2 * np.max(np.abs(a) + 1e-30)) < 50 or np.max(np.abs(a)) < 1e-3:
        raise InputError(field_, "no constant-acceleration phases at speed",
                         "ramps of constant acceleration (e.g. 1-5 m/s^2) between the plateaus, "
                         "at least 0.05 s each, so that the mass is observable", source)


def fit_beam(logs: list[MeasuredLog], cp: ControlParams, Me: float,
             s: IdentifySettings | None = None) -> tuple[dict[str, Estimate], list[RegressionFit]]:
    """``Mt, by1, by2, coulomb_y1, coulomb_y2, Md`` from synchronised beam runs (G(18), G(19)).

    Parameters
    ----------
    logs : list of MeasuredLog
        ``beam_motion`` logs.
    cp : ControlParams
        Base lumped parameters (``ky``, ``L``).
    Me : float
        Head mass (identified or from the base file) [kg], for the lever ``Me x_bar`` in G(19).
    s : IdentifySettings, optional

    Returns
    -------
    estimates, fits
    """
    s = s or IdentifySettings()
    smp = _motion_samples(logs, cp, s)
    v_min = _require_speeds(smp, 1, "beam_motion", s)
    Xs, ys, Xd, yd, t, vel, xb = [], [], [], [], [], [], []
    for m in smp:
        v = m["v"][:, 1]
        keep = np.abs(v) > v_min
        sg = np.sign(v[keep])
        # theta_dd columns: the coupling (Me x_bar - Md L) theta_dd of row 1 and J theta_dd of
        # the theta-row, excited by the residual rotation under the servo
        Xs.append(np.column_stack([m["a"][keep, 1], v[keep], sg, m["a"][keep, 2]]))
        ys.append(m["F"][keep, 1] + m["F"][keep, 2])
        x_bar = m["log"].x_bar_m
        Xd.append(np.column_stack([m["a"][keep, 1], v[keep], sg, 2 * m["q"][keep, 2] / cp.L,
                                   np.full(keep.sum(), 1.0), m["a"][keep, 2]]))
        yd.append(m["F"][keep, 2] - m["F"][keep, 1])
        xb.append(np.full(keep.sum(), x_bar))
        t.append(m["t"][keep])
        vel.append(v[keep])
    Xs, ys = np.vstack(Xs), np.concatenate(ys)
    Xd, yd = np.vstack(Xd), np.concatenate(yd)
    xb = np.concatenate(xb)
    _check_accel_content(Xs[:, 0], "beam_motion", logs[0].source)
    lag = 4 * smp[0]["w"]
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


def _theta_torque(m: dict, cp: ControlParams) -> np.ndarray:
    th = m["q"][:, 2]
    return cp.L * np.cos(th) * (m["F"][:, 2] - m["F"][:, 1])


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
    Me, Md : float
        Head mass and drive mass difference [kg] (for the small inertial correction).
    s : IdentifySettings, optional

    Returns
    -------
    estimates, fit
    """
    s = s or IdentifySettings()
    smp = _motion_samples(logs, cp, s)
    th_pts, T_pts, t_pts = [], [], []
    for m in smp:
        T = _theta_torque(m, cp)
        rate = np.abs(m["v"][:, 2])
        th = m["q"][:, 2]
        rest = rate < 0.05 * max(float(np.max(rate)), 1e-30)  # far slower than the ramps
        n_min = int(0.2 / m["log"].Ts)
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
                t_pts.append(float(np.mean(m["t"][h])))
            k = j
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

    Parameters
    ----------
    logs : list of MeasuredLog
        ``rotation_motion`` logs (any head positions).
    cp : ControlParams
    known : dict
        ``Me, Md, by1, by2, coulomb_y1, coulomb_y2`` (identified or base values) [SI].
    s : IdentifySettings, optional

    Returns
    -------
    estimates, fit
    """
    s = s or IdentifySettings()
    smp = _motion_samples(logs, cp, s)
    v_min = _require_speeds(smp, 2, "rotation_motion", s, settings_key="rates")
    Me, Md, d, L = known["Me"], known["Md"], cp.d, cp.L
    fc = known["coulomb_y1"] + known["coulomb_y2"]
    X, y, t, vel = [], [], [], []
    for m in smp:
        x_bar = m["log"].x_bar_m
        keep = np.abs(m["v"][:, 2]) > v_min
        T = _theta_torque(m, cp)
        lhs = (T - Me * d * m["a"][:, 0] - (Me * x_bar - Md * L) * m["a"][:, 1]
               - L * fc * np.sign(m["v"][:, 2]))[keep]
        X.append(np.column_stack([m["a"][keep, 2], m["v"][keep, 2], 2 * m["q"][keep, 2],
                                  np.full(keep.sum(), x_bar**2)]))
        y.append(lhs)
        t.append(m["t"][keep])
        vel.append(m["v"][keep, 2])
    X, y = np.vstack(X), np.concatenate(y)
    _check_accel_content(X[:, 0], "rotation_motion", logs[0].source)
    # J(x_bar) = J0 + Me x_bar^2: move the known Me x_bar^2 theta_dd to the left-hand side
    y = y - Me * X[:, 3] * X[:, 0]
    X = X[:, :3]
    c, se, rms = _lstsq(X, y, 4 * smp[0]["w"])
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


# ---- the linear model and the chirp fit ---------------------------------------------------------


def linear_model(p: dict[str, float], x_bar_m: float) -> tuple[np.ndarray, ...]:
    """Full linearised 3-DOF model ``M q_dd + C q_d + K q = B u`` at ``(x_bar_m, 0, 0)``.

    The same matrices as :meth:`GantryPlant.linearise` (``docs/models.md``), from lumped
    parameters ``Me, Mt, Md, J0, L, d, bx, by1, by2, c_theta, kr, kx, ky``.

    Parameters
    ----------
    p : dict
        Lumped parameters [SI].
    x_bar_m : float
        Head position [m].

    Returns
    -------
    M, C, K, B : numpy.ndarray
    """
    Me, L = p["Me"], p["L"]
    c = Me * x_bar_m - p["Md"] * L
    M = np.array([[Me, 0.0, Me * p["d"]], [0.0, p["Mt"], c],
                  [Me * p["d"], c, p["J0"] + Me * x_bar_m**2]])
    C = np.array([[p["bx"], 0.0, 0.0], [0.0, p["by1"] + p["by2"], (p["by2"] - p["by1"]) * L],
                  [0.0, (p["by2"] - p["by1"]) * L, (p["by1"] + p["by2"]) * L**2 + p["c_theta"]]])
    K = np.diag([0.0, 0.0, 2 * p["kr"]])
    B = np.array([[p["kx"], 0.0, 0.0], [0.0, p["ky"], p["ky"]], [0.0, -p["ky"] * L, p["ky"] * L]])
    return M, C, K, B


def _discrete_position_frf(p: dict, x_bar_m: float, drive: int, f: np.ndarray, Ts: float,
                           head_kp: float = 0.0, head_kd: float = 0.0) -> np.ndarray:
    """Sampled (ZOH) response from drive input to the same drive's position, at ``f`` [Hz].

    With ``head_kp, head_kd`` > 0 the head is held by the discrete PD
    ``u_x,k = -kp x_k - kd (x_k - x_k-1) / Ts`` (deviations from x_bar), modelled exactly.
    """
    from scipy.linalg import expm

    M, C, K, B = linear_model(p, x_bar_m)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ C]])
    Bc = np.vstack([np.zeros((3, 3)), Minv @ B])
    sign = -1.0 if drive == 1 else 1.0
    c = np.concatenate([[0.0, 1.0, sign * p["L"]], np.zeros(3)])
    aug = np.zeros((9, 9))
    aug[:6, :6] = A * Ts
    aug[:6, 6:] = Bc * Ts
    E = expm(aug)
    Ad, Bd = E[:6, :6], E[:6, 6:]
    bd = Bd[:, drive]
    if head_kp > 0 or head_kd > 0:
        cx = np.zeros(6)
        cx[0] = 1.0
        # state (x_k, x_m at k-1); the head input is a feedback of the head encoder
        Acl = np.zeros((7, 7))
        Acl[:6, :6] = Ad - np.outer(Bd[:, 0], (head_kp + head_kd / Ts) * cx)
        Acl[:6, 6] = Bd[:, 0] * head_kd / Ts
        Acl[6, :6] = cx
        Ad = Acl
        bd = np.concatenate([bd, [0.0]])
        c = np.concatenate([c, [0.0]])
    # eigen-decomposition makes evaluating many frequencies cheap
    lam, V = np.linalg.eig(Ad)
    cv = c @ V
    vb = np.linalg.solve(V, bd)
    z = np.exp(2j * np.pi * f * Ts)
    return (cv * vb) @ (1.0 / (z[None, :] - lam[:, None]))


def _head_gains(lg: MeasuredLog) -> tuple[float, float]:
    """Head servo gains of a chirp log (``head_kp`` [A/m], ``head_kd`` [A s/m]; 0 if free)."""
    try:
        kp = float(lg.settings.get("head_kp", 0.0))
        kd = float(lg.settings.get("head_kd", 0.0))
    except (TypeError, ValueError) as exc:
        raise InputError("head_kp/head_kd", lg.settings, "numbers in the log header",
                         lg.source) from exc
    if not (math.isfinite(kp) and math.isfinite(kd) and kp >= 0 and kd >= 0):
        raise InputError("head_kp/head_kd", (kp, kd), "finite gains >= 0", lg.source)
    return kp, kd


@dataclass(frozen=True)
class ChirpData:
    """Measured response of one chirp log (for the fit and the report).

    Attributes
    ----------
    log : MeasuredLog
    drive : int
    freqs_hz : numpy.ndarray
        Fit frequencies [Hz].
    frf_pos : numpy.ndarray
        H1 estimate, drive input to drive position [m/A] (or [m/N]).
    coherence : numpy.ndarray
    band_hz : tuple of float
        Band the input actually excited [Hz].
    """

    log: MeasuredLog
    drive: int
    freqs_hz: np.ndarray
    frf_pos: np.ndarray
    coherence: np.ndarray
    band_hz: tuple[float, float]


def _chirp_data(lg: MeasuredLog, cp: ControlParams, s: IdentifySettings) -> ChirpData:
    from scipy.signal import coherence, csd, welch

    _check_saturation(lg, cp, s)
    rms = np.sqrt(np.mean(lg.u[:, 1:] ** 2, axis=0))
    drive = int(lg.settings.get("drive", 1 + int(np.argmax(rms))))
    if drive not in (1, 2):
        raise InputError("drive", drive, "1 or 2", lg.source)
    fs = 1.0 / lg.Ts
    nper = min(int(round(s.welch_segment_s * fs)), lg.t.size // 2)
    if lg.t.size * lg.Ts < 4.0 or nper < int(1.0 * fs):
        raise InputError("chirp", f"{lg.t.size * lg.Ts:.3g} s",
                         "a sweep of at least 4 s (2 Welch segments of >= 1 s; 16 s recommended)",
                         lg.source)
    u = lg.u[:, drive]
    y = lg.y[:, drive]
    # segments that tile the whole log (Welch drops a remainder, which would cut off the end of
    # the sweep, i.e. its highest frequencies)
    n_seg = math.ceil(2 * lg.t.size / nper - 1)
    nper = (2 * lg.t.size) // (n_seg + 1)
    kw = dict(nperseg=nper, noverlap=nper // 2, detrend="linear")
    f, Puu = welch(u, fs, **kw)
    _, Puy = csd(u, y, fs, **kw)
    _, coh = coherence(u, y, fs, **kw)
    # the band the input excited: f * Puu is flat for a logarithmic sweep (and rises for a linear
    # one); within 13 dB of its peak counts as excited
    fP = f * Puu
    strong = fP > 0.05 * fP.max()
    idx = np.flatnonzero(strong & (f > 0))
    if idx.size < 10:
        raise InputError("chirp", "no excited band", "a sweep covering the band of interest",
                         lg.source)
    band = (float(f[idx[0]]), float(f[idx[-1]]))
    sel = strong & (f >= band[0] * 1.3) & (f <= band[1] / 1.1) & (coh >= s.min_coherence)
    H = Puy[sel] / Puu[sel]
    return ChirpData(lg, drive, f[sel], H, coh[sel], band)


_CHIRP_BOUNDS = {"J0": (1e-4, 1e5), "kr": (1.0, 1e11), "c_theta": (0.0, 1e6), "Mt": (0.1, 1e5),
                 "b_sum": (0.0, 1e6)}


def fit_chirp(logs: list[MeasuredLog], cp: ControlParams, known: dict[str, float],
              start: dict[str, float], fit_translation: bool,
              s: IdentifySettings | None = None) -> tuple[dict[str, Estimate], list[ChirpData],
                                                          dict[str, float]]:
    """Fit ``J0, kr, c_theta`` (and ``Mt``, ``by1 + by2``) to chirp responses (Yuan sec. III).

    Parameters
    ----------
    logs : list of MeasuredLog
        ``chirp`` logs (one or more head positions, either drive).
    cp : ControlParams
        Base lumped parameters (``L, d, kx, ky``).
    known : dict
        Lumped values held fixed: ``Me, Md, bx, by1, by2`` (and ``Mt`` unless fitted) [SI].
    start : dict
        Starting values of ``J0, kr, c_theta, Mt, b_sum`` [SI].
    fit_translation : bool
        Also fit ``Mt`` and ``b_sum = by1 + by2`` (when no beam run is available).
    s : IdentifySettings, optional

    Returns
    -------
    estimates, data, fitted parameters
    """
    from scipy.optimize import least_squares

    s = s or IdentifySettings()
    data = [_chirp_data(lg, cp, s) for lg in logs]
    names = ["J0", "kr", "c_theta"] + (["Mt", "b_sum"] if fit_translation else [])
    split = known["by2"] / max(known["by1"] + known["by2"], 1e-12)

    def params(z: np.ndarray) -> dict[str, float]:
        p = dict(known, L=cp.L, d=cp.d, kx=cp.kx, ky=cp.ky)
        vals = dict(zip(names, z, strict=True))
        for k in ("J0", "kr", "Mt"):
            if k in vals:
                vals[k] = math.exp(vals[k])
        p.update({k: v for k, v in vals.items() if k in ("J0", "kr", "c_theta", "Mt")})
        if "b_sum" in vals:
            p["by1"], p["by2"] = (1 - split) * vals["b_sum"], split * vals["b_sum"]
        return p

    def resid(z: np.ndarray) -> np.ndarray:
        p = params(z)
        out = []
        for dd in data:
            G = _discrete_position_frf(p, dd.log.x_bar_m, dd.drive, dd.freqs_hz, dd.log.Ts,
                                       *_head_gains(dd.log))
            r = np.log(G / dd.frf_pos)
            w = np.sqrt(dd.coherence / np.maximum(1 - dd.coherence, 1e-3))
            out += [w * r.real, w * (np.angle(G / dd.frf_pos))]
        return np.concatenate(out)

    z0, lo, hi = [], [], []
    for k in names:
        v = start[k]
        a, b = _CHIRP_BOUNDS[k]
        if k in ("J0", "kr", "Mt"):
            z0.append(math.log(v))
            lo.append(math.log(a))
            hi.append(math.log(b))
        else:
            z0.append(max(v, 0.0))
            lo.append(a)
            hi.append(b)
    x_scale = [1.0 if k in ("J0", "kr", "Mt") else max(start[k], 1.0) for k in names]
    sol = least_squares(resid, np.array(z0), bounds=(lo, hi), x_scale=x_scale, method="trf")
    if not sol.success:
        raise InputError("chirp", sol.message, "chirp logs a response model can be fitted to",
                         logs[0].source)
    J = sol.jac
    m, n_p = J.shape
    s2 = 2 * sol.cost / max(m - n_p, 1)
    cov = s2 * np.linalg.pinv(J.T @ J)
    se_z = np.sqrt(np.clip(np.diag(cov), 0, None))
    files = tuple(lg.source for lg in logs)
    positions = sorted({round(lg.x_bar_m, 4) for lg in logs})
    exp = (f"chirp (Yuan sec. III; full 3-DOF linearised response fitted at x_bar_m = "
           f"{positions} m)")
    est: dict[str, Estimate] = {}
    for k, zk, sk in zip(names, sol.x, se_z, strict=True):
        if k in ("J0", "kr", "Mt"):
            v = math.exp(zk)
            est[k] = Estimate(k, v, v * sk, {"J0": "kg m^2", "kr": "N m/rad", "Mt": "kg"}[k], exp,
                              files)
        elif k == "c_theta":
            est[k] = Estimate(k, zk, sk, "N m s/rad", exp, files)
        else:
            est["by1"] = Estimate("by1", (1 - split) * zk, (1 - split) * sk, "N s/m", exp, files)
            est["by2"] = Estimate("by2", split * zk, split * sk, "N s/m", exp, files)
    p = params(sol.x)
    # the band must reach the anti-resonance and the resonance it claims to have identified
    for dd in data:
        ar, res = anti_resonance(p, dd.log.x_bar_m, dd.drive)
        for what, fz in (("anti-resonance", ar), ("resonance", res)):
            if math.isfinite(fz) and not (dd.band_hz[0] * 1.3 <= fz <= dd.band_hz[1] / 1.1):
                raise InputError(
                    "chirp", f"excited band {dd.band_hz[0]:.3g}-{dd.band_hz[1]:.3g} Hz",
                    f"a sweep that covers the {what} near {fz:.3g} Hz with margin (e.g. "
                    f"{max(0.5, fz / 5):.2g}-{min(0.45 / dd.log.Ts, 3 * fz):.3g} Hz)",
                    dd.log.source)
    return est, data, p


def anti_resonance(p: dict[str, float], x_bar_m: float, drive: int) -> tuple[float, float]:
    """Anti-resonance and resonance of the drive-input to drive-velocity response [Hz].

    Parameters
    ----------
    p : dict
        Lumped parameters (see :func:`linear_model`).
    x_bar_m : float
        Head position [m].
    drive : {1, 2}

    Returns
    -------
    (anti_resonance_hz, resonance_hz)
    """
    import scipy.linalg as sla

    M, C, K, B = linear_model(p, x_bar_m)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ C]])
    sign = -1.0 if drive == 1 else 1.0
    b = np.concatenate([np.zeros(3), Minv @ B[:, drive]])[:, None]
    c = np.concatenate([np.zeros(3), [0.0, 1.0, sign * p["L"]]])[None, :]
    R = np.block([[A, b], [c, np.zeros((1, 1))]])
    E = np.zeros((7, 7))
    E[:6, :6] = np.eye(6)
    zeros = sla.eigvals(R, E)
    zeros = zeros[np.isfinite(zeros)]
    poles = np.linalg.eigvals(A)

    def pair(v: np.ndarray) -> float:
        v = v[np.abs(v.imag) > 1e-6 * max(1.0, float(np.abs(v).max()))]
        return float(np.abs(v).max() / (2 * np.pi)) if v.size else float("nan")

    return pair(zeros), pair(poles)


# ---- assembling the machine file ----------------------------------------------------------------


@dataclass
class IdentificationResult:
    """Everything the identification produced.

    Attributes
    ----------
    base : Machine
        The base machine file.
    estimates : dict of str to Estimate
        Lumped estimates (``ControlParams`` names).
    native : dict of str to Estimate
        Native parameters of the machine kind derived from them.
    document : dict
        The machine TOML document (loadable by ``machine_from_dict``).
    regressions : list of RegressionFit
    chirps : list of ChirpData
    lumped : dict of str to float
        The full lumped parameter set of the identified model.
    warnings : list of str
    validation : list of dict
        Held-out logs: measured vs predicted forces.
    """

    base: Machine
    estimates: dict
    native: dict
    document: dict
    regressions: list
    chirps: list
    lumped: dict
    warnings: list
    validation: list = field(default_factory=list)

    def machine(self) -> Machine:
        """The identified machine."""
        return machine_from_dict(self.document, source="<identified>")

    def summary(self) -> dict:
        """JSON-able summary: every estimate with its standard error and experiment."""
        def e(x: Estimate) -> dict:
            return dict(value=x.value, se=x.se, unit=x.unit, experiment=x.experiment,
                        files=list(x.files))

        return {
            "schema_version": 1,
            "base_machine": self.base.name,
            "kind": self.base.kind,
            "lumped": {k: e(v) for k, v in self.estimates.items()},
            "native": {k: e(v) for k, v in self.native.items()},
            "anti_resonance_hz": [
                dict(x_bar_m=dd.log.x_bar_m, drive=dd.drive,
                     fitted=anti_resonance(self.lumped, dd.log.x_bar_m, dd.drive)[0],
                     band_hz=list(dd.band_hz), file=dd.log.source)
                for dd in self.chirps],
            "regressions": [dict(name=r.name, experiment=r.experiment, rms=r.rms, coef=r.coef,
                                 se=r.se) for r in self.regressions],
            "validation": self.validation,
            "warnings": list(self.warnings),
        }


def _lin_se(f, x: np.ndarray, se: np.ndarray) -> tuple[float, float]:
    """Value and first-order standard error of f(x) for independent x."""
    v = f(x)
    g = np.zeros_like(x)
    for i in range(x.size):
        h = 1e-6 * max(abs(x[i]), 1e-6)
        xp = x.copy()
        xp[i] += h
        g[i] = (f(xp) - v) / h
    return float(v), float(math.sqrt(np.sum((g * se) ** 2)))


def _native_estimates(base: Machine, est: dict[str, Estimate]) -> dict[str, Estimate]:
    """Native parameters from the lumped estimates (mass split by Y(2) / G(21))."""
    cp = base.control_params()
    p = base.params
    out: dict[str, Estimate] = {}

    def copy(name: str, key: str, unit: str, scale: float = 1.0) -> None:
        if key in est:
            x = est[key]
            out[name] = Estimate(name, x.value * scale, x.se * abs(scale), unit, x.experiment,
                                 x.files)

    have_split = all(k in est for k in ("Me", "Mt", "Md", "J0"))
    if have_split:
        names = ("Me", "Mt", "Md", "J0")
        x = np.array([est[k].value for k in names])
        se = np.array([est[k].se for k in names])
        exps = "; ".join(sorted({est[k].experiment.split(" (")[0] for k in names}))
        files = tuple(sorted({f for k in names for f in est[k].files}))
        d = cp.d
        if base.kind == "yuan":
            cc = (p.L**2 + p.w_N**2) / 3

            def S(v):
                return (v[3] - v[0] * d**2 - (v[1] - v[0]) * cc) / (p.L**2 - cc)

            fns = {"M1": lambda v: 0.5 * (S(v) + v[2]), "M2": lambda v: 0.5 * (S(v) - v[2]),
                   "Mn": lambda v: v[1] - v[0] - S(v)}
            how = "mass split from Mt, Md, J0 with Y(2) (I_N of a bar) and the file's L, w_N, d"
        else:
            Lb, Lh = p.L_b, p.L_h

            def S(v):
                return (v[3] - v[0] * Lh**2 / 12 - v[0] * d**2 - (v[1] - v[0]) * Lb**2 / 12) / (
                    Lb**2 / 6)

            fns = {"m_1": lambda v: 0.5 * (S(v) + v[2]), "m_2": lambda v: 0.5 * (S(v) - v[2]),
                   "m_b": lambda v: v[1] - v[0] - S(v),
                   "J_b": lambda v: (v[1] - v[0] - S(v)) * Lb**2 / 12,
                   "J_h": lambda v: v[0] * Lh**2 / 12}
            how = "mass split from Mt, Md, J0 with G(21) (bar inertias) and the file's L_b, L_h, d"
        for name, fn in fns.items():
            val, s_ = _lin_se(fn, x, se)
            unit = "kg m^2" if name.startswith("J") else "kg"
            out[name] = Estimate(name, val, s_, unit, f"{exps}; {how}", files)
    if base.kind == "yuan":
        copy("Me", "Me", "kg")
        copy("b_x", "bx", "N s/m")
        if "by1" in est and "by2" in est:
            a, b = est["by1"], est["by2"]
            out["b_y"] = Estimate("b_y", 0.5 * (a.value + b.value), 0.5 * math.hypot(a.se, b.se),
                                  "N s/m", a.experiment + " (mean of the two drives)", a.files)
        copy("k_r", "kr", "N m/rad")
    else:
        copy("m_h", "Me", "kg")
        copy("c_y", "bx", "N s/m")
        copy("c_cy", "coulomb_x", "N")
        copy("c_g1", "by1", "N s/m")
        copy("c_g2", "by2", "N s/m")
        copy("c_c1", "coulomb_y1", "N")
        copy("c_c2", "coulomb_y2", "N")
        copy("c_b1", "c_theta", "N m s/rad", 0.5)
        copy("c_b2", "c_theta", "N m s/rad", 0.5)
        copy("k_b1", "kr", "N m/rad")
        copy("k_b2", "kr", "N m/rad")
    return out


_UNITS_FROM_SPEC: dict[str, dict[str, str]] = {}


def _spec_units(kind: str) -> dict[str, str]:
    from mpc_gantry.machine.parameters import _SPEC

    return {k: v[0] for k, v in _SPEC[kind].items()}


def _document(base: Machine, native: dict[str, Estimate], name: str) -> dict:
    units = _spec_units(base.kind)
    params = {}
    for key, unit in units.items():
        if key in native:
            params[key] = dict(value=float(native[key].value), unit=unit,
                               source=native[key].describe())
        else:
            params[key] = dict(value=float(getattr(base.params, key)), unit=unit,
                               source=f"not identified: from base file "
                               f"{Path(base.source_file).name} ({base.sources.get(key, '')})")
    return dict(name=name, kind=base.kind,
                description=f"identified from measured logs; base file {base.name}",
                params=params)


def _toml_string(s: str) -> str:
    return json.dumps(s, ensure_ascii=False)


def machine_toml_text(document: dict) -> str:
    """The machine document as TOML text (one inline table per parameter)."""
    lines = ["# Machine file written by `mpc-gantry identify`: every identified number states its",
             "# standard error (1 sigma) and the experiment and log it came from.",
             f"name = {_toml_string(document['name'])}", f"kind = {_toml_string(document['kind'])}",
             f"description = {_toml_string(document.get('description', ''))}", "", "[params]"]
    for k, e in document["params"].items():
        lines.append(f"{k} = {{ value = {e['value']!r}, unit = {_toml_string(e['unit'])}, "
                     f"source = {_toml_string(e['source'])} }}")
    return "\n".join(lines) + "\n"


def _write_atomic(path: Path, text: str) -> Path:
    return write_atomic(path, text)


def write_machine_toml(result: IdentificationResult, path: str | os.PathLike) -> Path:
    """Write the identified machine file atomically, after checking it loads.

    Parameters
    ----------
    result : IdentificationResult
    path : path-like

    Returns
    -------
    Path
    """
    text = machine_toml_text(result.document)
    machine_from_dict(tomllib.loads(text), source=str(path))  # refuse to write an unloadable file
    return _write_atomic(Path(path), text)


def _predict_forces(p: dict[str, float], m: dict) -> np.ndarray:
    """Inverse dynamics of the identified linear model plus Coulomb friction along a run."""
    x_bar = m["log"].x_bar_m
    M, C, K, B = linear_model(p, x_bar)
    dq = m["q"] - np.array([x_bar, 0.0, 0.0])
    gen = m["a"] @ M.T + m["v"] @ C.T + dq @ K.T
    L = p["L"]
    v1 = m["v"][:, 1] - L * m["v"][:, 2]
    v2 = m["v"][:, 1] + L * m["v"][:, 2]
    gen[:, 0] += p["coulomb_x"] * np.sign(m["v"][:, 0])
    gen[:, 1] += p["coulomb_y1"] * np.sign(v1) + p["coulomb_y2"] * np.sign(v2)
    gen[:, 2] += L * (-p["coulomb_y1"] * np.sign(v1) + p["coulomb_y2"] * np.sign(v2))
    u = np.linalg.solve(B, gen.T).T
    return u * np.array([p["kx"], p["ky"], p["ky"]])


def identify(logs: list[MeasuredLog], base: Machine, name: str | None = None,
             validation_logs: list[MeasuredLog] | None = None,
             settings: IdentifySettings | None = None) -> IdentificationResult:
    """Run every identification step the logs allow and assemble the machine document.

    Order: head runs (``Me``), beam runs (``Mt, by, Coulomb, Md``), holds (``kr``), rotation runs
    (``J0, c_theta``), chirps (``J0, kr, c_theta``; also ``Mt, by`` if no beam run). A later step
    uses the earlier steps' estimates; values not identified come from the base file (and the
    TOML says so). When both rotation runs/holds and chirps are given, the chirp estimates of
    ``J0, kr`` are kept (they are what the anti-resonance depends on) and the others are reported
    as cross-checks in the warnings if they disagree beyond 3 standard errors.

    Parameters
    ----------
    logs : list of MeasuredLog
    base : Machine
        Nominal machine file (geometry, force constants, limits; start of the chirp fit).
    name : str, optional
        Name of the identified machine (``<base>_identified`` by default).
    validation_logs : list of MeasuredLog, optional
        Held-out motion logs: the identified model's inverse dynamics predicts their forces.
    settings : IdentifySettings, optional

    Returns
    -------
    IdentificationResult
    """
    s = settings or IdentifySettings()
    if not logs:
        raise InputError("logs", [], "at least one measured log")
    cp = base.control_params()
    est: dict[str, Estimate] = {}
    regs: list[RegressionFit] = []
    warnings: list[str] = []
    kinds = {lg.experiment for lg in logs}

    def val(k: str) -> float:
        return est[k].value if k in est else float(getattr(cp, k))

    if "head_motion" in kinds:
        e, f = fit_head(_logs_of(logs, "head_motion"), cp, s)
        est.update(e)
        regs.append(f)
    if "beam_motion" in kinds:
        e, fs = fit_beam(_logs_of(logs, "beam_motion"), cp, val("Me"), s)
        est.update(e)
        regs += fs
    if "rotation_hold" in kinds:
        e, f = fit_rotation_hold(_logs_of(logs, "rotation_hold"), cp, val("Me"), val("Md"), s)
        est.update(e)
        regs.append(f)
    if "rotation_motion" in kinds:
        known = {k: val(k) for k in ("Me", "Md", "by1", "by2", "coulomb_y1", "coulomb_y2")}
        e, f = fit_rotation_motion(_logs_of(logs, "rotation_motion"), cp, known, s)
        regs.append(f)
        if "kr" in est:  # holds measure kr directly; keep them
            e.pop("kr")
        est.update(e)
    chirps: list[ChirpData] = []
    lumped = {k: val(k) for k in ("Me", "Mt", "Md", "J0", "bx", "by1", "by2", "c_theta", "kr",
                                  "coulomb_x", "coulomb_y1", "coulomb_y2")}
    lumped.update(L=cp.L, d=cp.d, kx=cp.kx, ky=cp.ky)
    if "chirp" in kinds:
        known = {k: lumped[k] for k in ("Me", "Md", "bx", "by1", "by2", "Mt")}
        start = dict(J0=lumped["J0"], kr=lumped["kr"], c_theta=lumped["c_theta"],
                     Mt=lumped["Mt"], b_sum=lumped["by1"] + lumped["by2"])
        e, chirps, p = fit_chirp(_logs_of(logs, "chirp"), cp, known, start,
                                 fit_translation="beam_motion" not in kinds, s=s)
        for k, x in e.items():
            if k in est:
                old = est[k]
                if abs(old.value - x.value) > 3 * math.hypot(old.se, x.se):
                    warnings.append(
                        f"{k}: chirp gives {x.value:.5g} +- {x.se:.2g}, "
                        f"{old.experiment.split(' (')[0]} gives {old.value:.5g} +- "
                        f"{old.se:.2g} {x.unit}; the chirp value is kept")
        est.update(e)
        lumped.update({k: p[k] for k in ("J0", "kr", "c_theta", "Mt", "by1", "by2")})
        if "beam_motion" not in kinds:
            warnings.append("Mt and by come from the chirps alone: the fit band (above ~2.6 Hz) "
                            "barely sees the rigid-body response (in a laser round trip Mt came "
                            "out 3.5 % and by 30 % off); record beam_motion runs for them")
        if "head_motion" not in kinds:
            warnings.append("Me is the base file's value (no head_motion run); the chirp fit "
                            "depends on it through the head coupling M_e x_bar, M_e d")
    for k in ("coulomb_x", "coulomb_y1", "coulomb_y2"):
        if base.kind == "yuan" and k in est and abs(est[k].value) > max(3 * est[k].se, 1.0):
            warnings.append(f"{k} = {est[k].value:.3g} +- {est[k].se:.2g} N is significant but the "
                            "'yuan' machine schema has no Coulomb friction: it is not in the file")
    if base.kind == "yuan" and "by1" in est:
        a, b = est["by1"], est["by2"]
        if abs(a.value - b.value) > 3 * math.hypot(a.se, b.se):
            warnings.append(f"by1 = {a.value:.4g}, by2 = {b.value:.4g} N s/m differ, but the 'yuan'"
                            " schema has one b_y: their mean is written")
    advice = {"Me": "head_motion runs with longer constant-acceleration ramps",
              "Mt": "beam_motion runs with longer constant-acceleration ramps",
              "J0": "chirps through the anti-resonance (or rotation_motion with larger angular "
                    "accelerations)",
              "kr": "rotation_hold over a wider angle range, or chirps through the resonance"}
    for k in ("Me", "Mt", "J0", "kr"):
        if k in est and not est[k].se <= 0.05 * abs(est[k].value):
            raise InputError(k, f"{est[k].value:.4g} +- {est[k].se:.2g} {est[k].unit}",
                             f"a value these runs determine to 5 % (1 sigma); record {advice[k]}",
                             est[k].files[0] if est[k].files else None)
        if k in est and est[k].value <= 0:
            raise InputError(k, est[k].value, "a positive identified value: the logs do not "
                             "determine it (check the channel order and the sign of the currents)",
                             est[k].files[0] if est[k].files else None)
    native = _native_estimates(base, est)
    doc = _document(base, native, name or f"{base.name}_identified")
    # nonsense guard: the document must pass the loader's plausibility checks
    try:
        machine_from_dict(doc, source="<identified>")
    except InputError as exc:
        raise InputError(exc.field, exc.value, f"{exc.allowed}; the identified value is not "
                         "physical: check the logs (channels, units, experiment labels)") from exc
    res = IdentificationResult(base, est, native, doc, regs, chirps, lumped, warnings)
    for lg in validation_logs or []:
        if lg.experiment == "chirp":
            dd = _chirp_data(lg, cp, s)
            G = _discrete_position_frf(lumped, lg.x_bar_m, dd.drive, dd.freqs_hz, lg.Ts,
                                       *_head_gains(lg))
            err = np.abs(np.log(G / dd.frf_pos))
            res.validation.append(dict(file=lg.source, experiment=lg.experiment,
                                       median_abs_log_error=float(np.median(err))))
            continue
        m = _motion_samples([lg], cp, s)[0]
        pred = _predict_forces(lumped, m)
        # compare while moving: at rest the sign of the Coulomb term is undefined (stiction)
        # (on the axis the run moves: the others only carry noise)
        j_ax = int(np.argmax(np.ptp(m["q"], axis=0) * np.array([1.0, 1.0, cp.L])))
        vj = np.abs(m["v"][:, j_ax])
        moving = vj > 0.1 * vj.max()
        if moving.sum() < 100:
            raise InputError("validate", lg.source, "a held-out motion log with >= 100 samples "
                             "in motion", lg.source)
        err = pred[moving] - m["F"][moving]
        ref_rms = np.sqrt(np.mean(m["F"][moving] ** 2, axis=0))
        nrmse = {name: (float(np.sqrt(np.mean(err[:, j] ** 2)) / ref_rms[j])
                        if ref_rms[j] > 0.01 * ref_rms.max() else None)
                 for j, name in enumerate(("F_x", "F_1", "F_2"))}
        res.validation.append(dict(file=lg.source, experiment=lg.experiment, nrmse=nrmse,
                                   t=m["t"], measured=m["F"], predicted=pred))
    return res


# ---- CLI ----------------------------------------------------------------------------------------


def _cmd_identify(args) -> int:
    base = load_machine(args.base)
    logs = [load_log(p) for p in args.logs]
    val = [load_log(p) for p in (args.validate or [])]
    res = identify(logs, base, name=args.name, validation_logs=val)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError("--out", str(out), "a directory")
    from mpc_gantry.reports.identification import write_fit_report

    html_path, json_path, path = write_fit_report(res, out)
    for k, e in res.estimates.items():
        print(f"{k:>11} = {e.value:.6g} +- {e.se:.2g} {e.unit}   [{e.experiment.split(' (')[0]}]")
    for w in res.warnings:
        print(f"warning: {w}")
    print(f"wrote {path}, {html_path}, {json_path}")
    return 0


def _cmd_experiments(args) -> int:
    from mpc_gantry.commissioning import experiments as ex
    from mpc_gantry.machine.plant import PlantOptions

    machine = load_machine(args.machine)
    out = Path(args.out)
    progs = {
        "chirp": lambda: [ex.chirp(machine, x_bar_m=x, drive=dr) for x in args.x_bar
                          for dr in (1, 2)],
        "beam_motion": lambda: [ex.beam_motion(machine)],
        "head_motion": lambda: [ex.head_motion(machine)],
        "rotation_hold": lambda: [ex.rotation_hold(machine)],
        "rotation_motion": lambda: [ex.rotation_motion(machine)],
    }
    # defaults: what identifies each kind of machine (the laser's stiff joint leaves rotation
    # cycles no measurable inertia torque; chirps are validated on the laser only)
    default = (["chirp", "beam_motion", "head_motion", "rotation_hold"] if machine.kind == "yuan"
               else ["beam_motion", "head_motion", "rotation_hold", "rotation_motion"])
    kinds = args.kinds or default
    for k in kinds:
        if k not in progs:
            raise InputError("--kinds", k, f"one of {list(progs)}")
    for k in kinds:
        for i, e in enumerate(progs[k]()):
            stem = f"{k}_{i}"
            e.to_csv(out / f"{stem}_program.csv")
            if args.simulate:
                opts = PlantOptions(noise_std_m=args.noise_um * 1e-6, seed=args.seed + i)
                log = ex.simulate(e, machine, opts)
                save_log(log, out / f"{stem}_log.csv")
            print(f"wrote {out / stem}_*.csv ({e.duration:.3g} s)")
    return 0


def register_cli(subparsers) -> None:
    """Add the ``identify`` and ``experiments`` subcommands to an argparse subparsers object.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
    """
    p = subparsers.add_parser("identify", help="identify machine parameters from measured logs")
    p.add_argument("logs", nargs="+", help="measured logs (.csv or .npz) of identification runs")
    p.add_argument("--base", required=True, help="nominal machine file (geometry, data sheet)")
    p.add_argument("--out", required=True, help="output directory (machine.toml, fit report)")
    p.add_argument("--name", default=None, help="name of the identified machine")
    p.add_argument("--validate", nargs="*", default=None, help="held-out logs for validation")
    p.set_defaults(func=_cmd_identify)
    e = subparsers.add_parser("experiments",
                              help="write identification programs (and simulate them)")
    e.add_argument("machine", help="nominal machine file or name")
    e.add_argument("--out", required=True)
    e.add_argument("--kinds", nargs="*", default=None, help=f"subset of {list(EXPERIMENT_KINDS)}")
    e.add_argument("--x-bar", type=float, nargs="*", default=[0.0],
                   help="head positions of the chirps [m]")
    e.add_argument("--simulate", action="store_true",
                   help="also run them on the high-fidelity plant and write the logs")
    e.add_argument("--noise-um", type=float, default=0.0, help="encoder noise std [um]")
    e.add_argument("--seed", type=int, default=0)
    e.set_defaults(func=_cmd_experiments)
