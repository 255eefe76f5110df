"""The frequency-domain step: the chirp's measured response and its fit to the linearised model.

``chirp`` -> ``J0, kr, c_theta`` (and ``Mt, by`` when no beam run is given), Yuan sec. III, but
fitted with the *full* linearised 3-DOF model (:func:`linear_model`, the one
:meth:`GantryPlant.frequency_response` uses: ``M_e x_bar`` coupling kept, head free) rather than
Y(15), because Y(15) drops that coupling and misplaces the anti-resonance by up to 5 Hz at
``x_bar = -0.66 m`` (``docs/models.md``). The measured response is the H1 estimate (Welch) from
the excited drive's current to the same drive's *position* (:func:`chirp_data`); the model is the
same response discretised exactly with a zero-order hold (:func:`discrete_position_frf`), so the
sample-and-hold phase is in the model, not in the residual. Logs at several head positions and
both drives are fitted jointly (:func:`fit_chirp`).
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

__all__ = ["ChirpData", "anti_resonance", "chirp_data", "discrete_position_frf", "fit_chirp",
           "head_gains", "linear_model"]

#: parameters the chirp fit works with in log space (positive, spanning decades)
_LOG_FITTED = ("J0", "kr", "Mt")
_CHIRP_BOUNDS = {"J0": (1e-4, 1e5), "kr": (1.0, 1e11), "c_theta": (0.0, 1e6), "Mt": (0.1, 1e5),
                 "b_sum": (0.0, 1e6)}


def linear_model(p: dict[str, float],
                 x_bar_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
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
        Mass [kg, kg m, kg m^2], damping, stiffness and input matrices, each (3, 3).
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


def discrete_position_frf(p: dict[str, float], x_bar_m: float, drive: int, f: np.ndarray,
                          Ts: float, head_kp: float = 0.0, head_kd: float = 0.0) -> np.ndarray:
    """Sampled (ZOH) response from drive input to the same drive's position, at ``f`` [Hz].

    With ``head_kp, head_kd`` > 0 the head is held by the discrete PD
    ``u_x,k = -kp x_k - kd (x_k - x_k-1) / Ts`` (deviations from x_bar), modelled exactly.

    Parameters
    ----------
    p : dict
        Lumped parameters (see :func:`linear_model`) [SI].
    x_bar_m : float
        Head position [m].
    drive : {1, 2}
        Excited (and measured) drive.
    f : numpy.ndarray
        Frequencies [Hz].
    Ts : float
        Sampling period [s].
    head_kp, head_kd : float
        Head servo gains [A/m], [A s/m]; 0 leaves the head free.

    Returns
    -------
    numpy.ndarray
        Complex response [m/A] (or [m/N]), shape of ``f``.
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
    out: np.ndarray = (cv * vb) @ (1.0 / (z[None, :] - lam[:, None]))
    return out


def head_gains(lg: MeasuredLog) -> tuple[float, float]:
    """Head servo gains of a chirp log (``head_kp`` [A/m], ``head_kd`` [A s/m]; 0 if free).

    Parameters
    ----------
    lg : MeasuredLog
        A chirp log; the gains are read from its header settings.

    Returns
    -------
    head_kp, head_kd : float

    Raises
    ------
    InputError
        For gains that are not finite numbers >= 0.
    """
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
        The chirp log.
    drive : int
        The excited drive (1 or 2).
    freqs_hz : numpy.ndarray
        Fit frequencies [Hz].
    frf_pos : numpy.ndarray
        H1 estimate, drive input to drive position [m/A] (or [m/N]).
    coherence : numpy.ndarray
        Coherence at the fit frequencies [-].
    band_hz : tuple of float
        Band the input actually excited [Hz].
    """

    log: MeasuredLog
    drive: int
    freqs_hz: np.ndarray
    frf_pos: np.ndarray
    coherence: np.ndarray
    band_hz: tuple[float, float]


def chirp_data(lg: MeasuredLog, cp: ControlParams, s: IdentifySettings) -> ChirpData:
    """The H1 estimate of one chirp log at the well-excited, coherent frequencies.

    Parameters
    ----------
    lg : MeasuredLog
        A chirp log (refused if saturated, shorter than 4 s or without an excited band).
    cp : ControlParams
        Base lumped parameters (the input limits).
    s : IdentifySettings
        Welch segment length and coherence threshold.

    Returns
    -------
    ChirpData
    """
    from scipy.signal import coherence, csd, welch

    check_saturation(lg, cp, s)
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
    kw: dict[str, Any] = dict(nperseg=nper, noverlap=nper // 2, detrend="linear")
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


def _start_vector(names: list[str], start: dict[str, float]
                  ) -> tuple[list[float], list[float], list[float], list[float]]:
    """Start, lower and upper bounds and scale of the fit variables (log space for masses and
    stiffness, which span decades)."""
    z0, lo, hi = [], [], []
    for k in names:
        v = start[k]
        a, b = _CHIRP_BOUNDS[k]
        if k in _LOG_FITTED:
            z0.append(math.log(v))
            lo.append(math.log(a))
            hi.append(math.log(b))
        else:
            z0.append(max(v, 0.0))
            lo.append(a)
            hi.append(b)
    x_scale = [1.0 if k in _LOG_FITTED else max(start[k], 1.0) for k in names]
    return z0, lo, hi, x_scale


def _chirp_estimates(names: list[str], z: np.ndarray, se_z: np.ndarray, split: float, exp: str,
                     files: tuple[str, ...]) -> dict[str, Estimate]:
    """Estimates from the fit variables; ``b_sum`` is shared out to ``by1, by2`` by ``split``."""
    est: dict[str, Estimate] = {}
    for k, zk, sk in zip(names, z, se_z, strict=True):
        if k in _LOG_FITTED:
            v = math.exp(zk)
            est[k] = Estimate(k, v, v * sk, {"J0": "kg m^2", "kr": "N m/rad", "Mt": "kg"}[k], exp,
                              files)
        elif k == "c_theta":
            est[k] = Estimate(k, zk, sk, "N m s/rad", exp, files)
        else:
            est["by1"] = Estimate("by1", (1 - split) * zk, (1 - split) * sk, "N s/m", exp, files)
            est["by2"] = Estimate("by2", split * zk, split * sk, "N s/m", exp, files)
    return est


def _check_band(data: list[ChirpData], p: dict[str, float]) -> None:
    """The band must reach the anti-resonance and the resonance the fit claims to identify."""
    for dd in data:
        ar, res = anti_resonance(p, dd.log.x_bar_m, dd.drive)
        for what, fz in (("anti-resonance", ar), ("resonance", res)):
            if math.isfinite(fz) and not (dd.band_hz[0] * 1.3 <= fz <= dd.band_hz[1] / 1.1):
                raise InputError(
                    "chirp", f"excited band {dd.band_hz[0]:.3g}-{dd.band_hz[1]:.3g} Hz",
                    f"a sweep that covers the {what} near {fz:.3g} Hz with margin (e.g. "
                    f"{max(0.5, fz / 5):.2g}-{min(0.45 / dd.log.Ts, 3 * fz):.3g} Hz)",
                    dd.log.source)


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
        Welch and coherence settings.

    Returns
    -------
    estimates : dict of str to Estimate
        ``J0`` [kg m^2], ``kr`` [N m/rad], ``c_theta`` [N m s/rad] (and ``Mt`` [kg],
        ``by1, by2`` [N s/m]).
    data : list of ChirpData
        The measured responses.
    params : dict of str to float
        The full lumped parameter set at the fit [SI].
    """
    from scipy.optimize import least_squares

    s = s or IdentifySettings()
    data = [chirp_data(lg, cp, s) for lg in logs]
    names = ["J0", "kr", "c_theta"] + (["Mt", "b_sum"] if fit_translation else [])
    split = known["by2"] / max(known["by1"] + known["by2"], 1e-12)

    def params(z: np.ndarray) -> dict[str, float]:
        p = dict(known, L=cp.L, d=cp.d, kx=cp.kx, ky=cp.ky)
        vals = dict(zip(names, z, strict=True))
        for k in _LOG_FITTED:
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
            G = discrete_position_frf(p, dd.log.x_bar_m, dd.drive, dd.freqs_hz, dd.log.Ts,
                                      *head_gains(dd.log))
            r = np.log(G / dd.frf_pos)
            w = np.sqrt(dd.coherence / np.maximum(1 - dd.coherence, 1e-3))
            out += [w * r.real, w * (np.angle(G / dd.frf_pos))]
        return np.concatenate(out)

    z0, lo, hi, x_scale = _start_vector(names, start)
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
    est = _chirp_estimates(names, sol.x, se_z, split, exp, files)
    p = params(sol.x)
    _check_band(data, p)
    return est, data, p


def anti_resonance(p: dict[str, float], x_bar_m: float, drive: int) -> tuple[float, float]:
    """Anti-resonance and resonance of the drive-input to drive-velocity response [Hz].

    Parameters
    ----------
    p : dict
        Lumped parameters (see :func:`linear_model`) [SI].
    x_bar_m : float
        Head position [m].
    drive : {1, 2}
        Excited (and measured) drive.

    Returns
    -------
    anti_resonance_hz, resonance_hz : float
        NaN where the response has no complex zero (pole) pair.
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
