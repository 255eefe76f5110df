"""Identification experiments: excitation signals and motion programs, and their simulation.

Each generator returns an :class:`Experiment`: the sampled program of one identification run, in
Yuan's coordinates and input order (``x_m``, ``y_1``, ``y_2``; ``i_x``, ``i_1``, ``i_2``):

``chirp``
    Yuan sec. III: a logarithmic sine sweep on the current of one Y drive (4 A peak in the paper),
    the head parked at ``x_bar_m``, run open loop (the sweep is tapered and zero-mean, so the beam
    drifts by centimetres only; see :class:`ServoSettings` for why no hold loop is used).
``beam_motion``
    Garcia sec. 2.4: both Y drives moved in synchronisation through trapezoidal velocity cycles
    (constant-acceleration phases and constant-velocity plateaus at several speeds), head parked.
``head_motion``
    The same for the head (x_m) with the beam held.
``rotation_hold``
    Garcia sec. 2.4: the beam rotated to fixed angles (drives moved in opposite directions), held.
``rotation_motion``
    The beam rotated back and forth through trapezoidal angle cycles (constant angular accelerations
    and rates).

Motion programs are position references; :func:`simulate` runs them on the high-fidelity
:class:`~mpc_gantry.machine.plant.GantryPlant` under an independent-axis PID loop with mass
feedforward (the kind of servo a commissioning engineer has before a model exists) and logs what a
real machine would log: time, the three encoder readings and the applied currents (forces). On a
real machine the same reference file (:meth:`Experiment.to_csv`) is fed to the machine's own
servo.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mpc_gantry.errors import InputError
from mpc_gantry.fileio import write_atomic
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.validation import check_int, check_number

if TYPE_CHECKING:
    from mpc_gantry.machine.plant import PlantOptions

__all__ = ["EXPERIMENT_KINDS", "LOG_COLUMNS", "Experiment", "ServoSettings", "beam_motion", "chirp",
           "head_motion", "rotation_hold", "rotation_motion", "simulate", "write_csv_atomic"]

#: the identification runs, one generator each
EXPERIMENT_KINDS = ("chirp", "beam_motion", "head_motion", "rotation_hold", "rotation_motion")
#: columns of a measured log, in order
LOG_COLUMNS = ("t", "x_m", "y_1", "y_2", "u_x", "u_1", "u_2")


@dataclass(frozen=True)
class Experiment:
    """The program of one identification run.

    Attributes
    ----------
    kind : str
        One of :data:`EXPERIMENT_KINDS`.
    Ts : float
        Sampling period [s].
    t : numpy.ndarray
        Sample times, shape (n,) [s].
    ref : numpy.ndarray
        Position references ``(x_m, y_1, y_2)``, shape (n, 3) [m].
    u_ff : numpy.ndarray
        Open-loop input added to the servo's output, ``(i_x, i_1, i_2)``, shape (n, 3) [A] or [N]
        (the chirp; zero for motion programs, whose servo computes its own feedforward).
    x_bar_m : float
        Head position the run is made at [m].
    settings : dict
        The generator's arguments (amplitude, band, speeds, ...), written into log headers.
    """

    kind: str
    Ts: float
    t: np.ndarray
    ref: np.ndarray
    u_ff: np.ndarray
    x_bar_m: float
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Length of the run [s]."""
        return float(self.t[-1] + self.Ts)

    def to_csv(self, path: str | os.PathLike[str]) -> Path:
        """Write the program (t, references, open-loop inputs) as CSV, atomically.

        Parameters
        ----------
        path : path-like
            Output file.

        Returns
        -------
        Path
        """
        header = [f"experiment = {self.kind}", f"Ts = {self.Ts!r}", f"x_bar_m = {self.x_bar_m!r}"]
        header += [f"{k} = {v!r}" for k, v in self.settings.items()]
        header.append("t,x_m_ref,y_1_ref,y_2_ref,u_x_ff,u_1_ff,u_2_ff")
        data = np.column_stack([self.t, self.ref, self.u_ff])
        return write_csv_atomic(path, data, header)


def write_csv_atomic(path: str | os.PathLike[str], data: np.ndarray,
                     header_lines: list[str]) -> Path:
    """Write ``data`` as CSV with ``#``-comment header lines (last one: column names), atomically.

    Parameters
    ----------
    path : path-like
        Output file.
    data : numpy.ndarray
        Shape (n, k).
    header_lines : list of str
        Lines written after ``# ``.

    Returns
    -------
    Path
    """
    buf = io.StringIO()
    for line in header_lines:
        buf.write(f"# {line}\n")
    np.savetxt(buf, data, delimiter=",", fmt="%.12g")
    return write_atomic(path, buf.getvalue())


def _x_bar_in_travel(machine: Machine, x_bar_m: float) -> float:
    """``x_bar_m`` [m] if it lies in the machine's head travel."""
    (lo, hi), _ = machine.travel()
    return check_number("x_bar_m", x_bar_m, unit="m", low=lo, high=hi)


def chirp(machine: Machine, x_bar_m: float = 0.0, drive: int = 1, amplitude: float | None = None,
          f0_hz: float = 2.0, f1_hz: float = 150.0, duration_s: float = 16.0,
          Ts: float = 1e-3, head_hold_hz: float = 0.0) -> Experiment:
    """Logarithmic current sweep on one Y drive (Yuan sec. III), head parked at ``x_bar_m``.

    The Y drives run open loop. The head is free (``head_hold_hz = 0``) or held by a PD servo
    ``u_x,k = kp (x_bar - x_k) - kd (x_k - x_k-1) / Ts`` on its encoder (Yuan: "X-axis motor held
    constant"); its gains go into the settings (``head_kp`` [A/m], ``head_kd`` [A s/m]) and hence
    into the log header, and the chirp fit models that loop exactly. On a real machine with a
    different head servo, write its PD gains into the log header the same way.

    Parameters
    ----------
    machine : Machine
        The machine's nominal file (for limits and travel).
    x_bar_m : float
        Head position [m].
    drive : {1, 2}
        The excited drive.
    amplitude : float, optional
        Peak current [A] (or force [N]); 40 % of the drive limit by default (Yuan: 4 A of 10 A).
    f0_hz, f1_hz : float
        Start and end frequency of the sweep [Hz]; ``f1_hz`` below the Nyquist frequency.
    duration_s : float
        Sweep length [s].
    Ts : float
        Sampling period [s].
    head_hold_hz : float
        Bandwidth of the head's position servo during the sweep [Hz] (damping 0.8, gains from
        the nominal head mass); 0 leaves the head free.

    Returns
    -------
    Experiment
    """
    cp = machine.control_params()
    x_bar_m = _x_bar_in_travel(machine, x_bar_m)
    wh = 2 * math.pi * check_number("head_hold_hz", head_hold_hz, unit="Hz", low=0.0,
                                    high=0.1 / Ts)
    head_kp = cp.Me / cp.kx * wh**2
    head_kd = cp.Me / cp.kx * 2 * 0.8 * wh
    if drive not in (1, 2):
        raise InputError("drive", drive, "1 or 2")
    Ts = check_number("Ts", Ts, unit="s", low=0.0, high=0.1, low_open=True)
    amp = 0.4 * cp.iy_max if amplitude is None else check_number(
        "amplitude", amplitude, unit="A or N", low=0.0, high=cp.iy_max, low_open=True)
    f0 = check_number("f0_hz", f0_hz, unit="Hz", low=0.0, high=0.5 / Ts, low_open=True)
    f1 = check_number("f1_hz", f1_hz, unit="Hz", low=0.0, high=0.45 / Ts, low_open=True)
    if f1 <= f0:
        raise InputError("f1_hz", f1_hz, f"greater than f0_hz = {f0:g} Hz")
    T = check_number("duration_s", duration_s, unit="s", low=0.0, high=3600.0, low_open=True)
    # open loop, the beam moves like a free mass at the start of the sweep: amplitude of
    # ky i / (Mt w0^2) [m]; it must stay well inside the Y travel
    _, (ylo, yhi) = machine.travel()
    excursion = amp * cp.ky / (cp.Mt * (2 * math.pi * f0) ** 2)
    if excursion > 0.25 * (yhi - ylo):
        f_ok = math.sqrt(amp * cp.ky / (cp.Mt * 0.25 * (yhi - ylo))) / (2 * math.pi)
        raise InputError("f0_hz", f0_hz, f">= {f_ok:.3g} Hz at this amplitude (the open-loop "
                         f"beam would swing {excursion:.3g} m at {f0:g} Hz, more than a quarter "
                         "of the Y travel), or a smaller amplitude")
    n = int(round(T / Ts))
    t = np.arange(n) * Ts
    k = math.log(f1 / f0) / T
    phase = 2 * math.pi * f0 * (np.exp(k * t) - 1.0) / k
    # cosine taper over the first and last 0.2 s so that the sweep starts and ends smoothly
    taper = np.minimum(1.0, np.minimum(t, T - t) / min(0.2, T / 4))
    taper = 0.5 - 0.5 * np.cos(np.pi * np.clip(taper, 0.0, 1.0))
    u = np.zeros((n, 3))
    u[:, drive] = amp * taper * np.sin(phase)
    ref = np.zeros((n, 3))
    ref[:, 0] = x_bar_m
    return Experiment("chirp", Ts, t, ref, u, x_bar_m,
                      dict(drive=drive, amplitude=amp, f0_hz=f0, f1_hz=f1, duration_s=T,
                           head_kp=head_kp, head_kd=head_kd))


def _trapezoid(dist: float, v: float, a: float, Ts: float) -> np.ndarray:
    """Positions of a rest-to-rest move of length ``dist`` [m], speed ``v``, acceleration ``a``."""
    t_acc = v / a
    d_acc = 0.5 * a * t_acc**2
    if 2 * d_acc > dist:  # triangular profile
        t_acc = math.sqrt(dist / a)
        v = a * t_acc
        d_acc = 0.5 * dist
    t_cruise = (dist - 2 * d_acc) / v
    T = 2 * t_acc + t_cruise
    t = np.arange(int(math.ceil(T / Ts)) + 1) * Ts
    s = np.where(t < t_acc, 0.5 * a * t**2,
                 np.where(t < t_acc + t_cruise, d_acc + v * (t - t_acc),
                          dist - 0.5 * a * np.clip(T - t, 0.0, None) ** 2))
    return np.minimum(s, dist)


def _cycles(span: float, speeds: tuple[float, ...], accel: float, Ts: float,
            pause_s: float = 0.2) -> np.ndarray:
    """Back-and-forth moves over ``[-span/2, span/2]`` at each speed, with pauses."""
    pause = np.zeros(int(round(pause_s / Ts)))
    parts = [pause - span / 2]
    for v in speeds:
        s = _trapezoid(span, v, accel, Ts)
        parts += [s - span / 2, pause + span / 2, span / 2 - s, pause - span / 2]
    lead = _trapezoid(span / 2, max(speeds), accel, Ts)
    # start from 0: move to -span/2 first, and return to 0 at the end
    return np.concatenate([-lead, *parts, lead - span / 2])


def _check_plateaus(speeds: tuple[float, ...], accel: float, span: float, name: str,
                    unit: str) -> None:
    # each move must cruise for at least 30 % of its stroke, or there is no constant-speed data
    v_ok = math.sqrt(0.7 * span * accel)
    bad = [v for v in speeds if v > v_ok]
    if bad:
        raise InputError(name, list(speeds), f"speeds <= {v_ok:.3g} {unit} for this stroke "
                         f"({span:.3g}) and acceleration ({accel:g}); {bad} would have no "
                         "constant-speed plateau: lower them or raise the acceleration")


def _speeds(speeds: Iterable[float], name: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in speeds)
    except TypeError as exc:
        raise InputError(name, speeds, "a sequence of positive speeds") from exc
    if len(vals) < 2 or not all(math.isfinite(v) and v > 0 for v in vals):
        raise InputError(name, speeds, "at least 2 positive finite speeds (m/s or rad/s)")
    return vals


def beam_motion(machine: Machine, speeds: Iterable[float] = (0.1, 0.2, 0.3, 0.5),
                accel: float = 2.0, span_m: float | None = None, x_bar_m: float = 0.0,
                Ts: float = 1e-3) -> Experiment:
    """Synchronised Y-drive cycles (Garcia sec. 2.4): plateaus at ``speeds``, ramps at ``accel``.

    Parameters
    ----------
    machine : Machine
        Nominal machine file (travel).
    speeds : sequence of float
        Plateau speeds [m/s], at least two (viscous and Coulomb friction are separated by them).
    accel : float
        Acceleration of the ramps [m/s^2].
    span_m : float, optional
        Stroke [m]; 60 % of the Y travel, at most 0.5 m, by default.
    x_bar_m : float
        Head position [m].
    Ts : float
        Sampling period [s].

    Returns
    -------
    Experiment
    """
    (_, _), (ylo, yhi) = machine.travel()
    x_bar_m = _x_bar_in_travel(machine, x_bar_m)
    span = (min(0.6 * (yhi - ylo), 0.5) if span_m is None
            else check_number("span_m", span_m, unit="m", low=0.0, high=yhi - ylo,
                              low_open=True))
    vs = _speeds(speeds, "speeds")
    a = check_number("accel", accel, unit="m/s^2", low=0.0, high=100.0, low_open=True)
    Ts = check_number("Ts", Ts, unit="s", low=0.0, high=0.1, low_open=True)
    _check_plateaus(vs, a, span, "speeds", "m/s")
    y = _cycles(span, vs, a, Ts) + 0.5 * (ylo + yhi)
    n = y.size
    ref = np.column_stack([np.full(n, x_bar_m), y, y])
    return Experiment("beam_motion", Ts, np.arange(n) * Ts, ref, np.zeros((n, 3)), x_bar_m,
                      dict(speeds=list(vs), accel=a, span_m=span))


def head_motion(machine: Machine, speeds: Iterable[float] = (0.1, 0.2, 0.3, 0.5),
                accel: float = 2.0, span_m: float | None = None, Ts: float = 1e-3) -> Experiment:
    """Head cycles with the beam held (Garcia sec. 2.4, the payload axis first).

    Parameters
    ----------
    machine : Machine
        Nominal machine file (travel).
    speeds : sequence of float
        Plateau speeds [m/s].
    accel : float
        Ramp acceleration [m/s^2].
    span_m : float, optional
        Stroke [m]; 60 % of the head travel, at most 0.5 m, by default.
    Ts : float
        Sampling period [s].

    Returns
    -------
    Experiment
    """
    (xlo, xhi), _ = machine.travel()
    span = (min(0.6 * (xhi - xlo), 0.5) if span_m is None
            else check_number("span_m", span_m, unit="m", low=0.0, high=xhi - xlo,
                              low_open=True))
    vs = _speeds(speeds, "speeds")
    a = check_number("accel", accel, unit="m/s^2", low=0.0, high=100.0, low_open=True)
    Ts = check_number("Ts", Ts, unit="s", low=0.0, high=0.1, low_open=True)
    _check_plateaus(vs, a, span, "speeds", "m/s")
    x = _cycles(span, vs, a, Ts) + 0.5 * (xlo + xhi)
    n = x.size
    ref = np.column_stack([x, np.zeros(n), np.zeros(n)])
    return Experiment("head_motion", Ts, np.arange(n) * Ts, ref, np.zeros((n, 3)),
                      0.5 * (xlo + xhi), dict(speeds=list(vs), accel=a, span_m=span))


def _default_theta_max(machine: Machine) -> float:
    # static torque at half the drive force limit against the nominal stiffness, at most 0.1 rad
    cp = machine.control_params()
    return min(0.1, 0.5 * 2 * cp.iy_max * cp.ky * cp.L / (2 * cp.kr))


def rotation_hold(machine: Machine, theta_max_rad: float | None = None, n_angles: int = 9,
                  hold_s: float = 0.8, ramp_s: float = 0.3, x_bar_m: float = 0.0,
                  Ts: float = 1e-3) -> Experiment:
    """Beam rotated to fixed angles in ``[-theta_max, theta_max]`` and held (Garcia sec. 2.4).

    The angles are visited in alternating order (-, +, -, ...) so that a drive's static friction
    biases the holds in both directions and averages out of the stiffness fit.

    Parameters
    ----------
    machine : Machine
        Nominal machine file; the default angle range asks for half the drive force limit against
        its nominal stiffness (at most 0.1 rad, Garcia's range).
    theta_max_rad : float, optional
        Largest angle [rad].
    n_angles : int
        Number of hold angles (at least 3).
    hold_s, ramp_s : float
        Hold time and ramp time between angles [s].
    x_bar_m : float
        Head position [m].
    Ts : float
        Sampling period [s].

    Returns
    -------
    Experiment
    """
    cp = machine.control_params()
    x_bar_m = _x_bar_in_travel(machine, x_bar_m)
    th_max = _default_theta_max(machine) if theta_max_rad is None else check_number(
        "theta_max_rad", theta_max_rad, unit="rad", low=0.0, high=0.3, low_open=True)
    n_angles = check_int("n_angles", n_angles, low=3)
    hold = check_number("hold_s", hold_s, unit="s", low=0.0, high=100.0, low_open=True)
    ramp = check_number("ramp_s", ramp_s, unit="s", low=0.0, high=100.0, low_open=True)
    Ts = check_number("Ts", Ts, unit="s", low=0.0, high=0.1, low_open=True)
    levels = np.linspace(-th_max, th_max, n_angles)
    order = np.argsort(np.abs(levels) + 1e-9 * levels)[::-1]  # large first, alternating sign
    targets = [0.0, *levels[order], 0.0]
    nh, nr = int(round(hold / Ts)), int(round(ramp / Ts))
    parts = [np.zeros(nh // 2)]
    for a, b in zip(targets[:-1], targets[1:], strict=True):
        s = 0.5 - 0.5 * np.cos(np.pi * np.arange(1, nr + 1) / nr)
        parts += [a + (b - a) * s, np.full(nh, b)]
    th = np.concatenate(parts)
    n = th.size
    ys = cp.L * np.sin(th)
    ref = np.column_stack([np.full(n, x_bar_m), -ys, ys])
    return Experiment("rotation_hold", Ts, np.arange(n) * Ts, ref, np.zeros((n, 3)), x_bar_m,
                      dict(theta_max_rad=th_max, n_angles=n_angles, hold_s=hold, ramp_s=ramp))


def rotation_motion(machine: Machine, rates: Iterable[float] = (0.1, 0.2, 0.4),
                    accel: float = 4.0, theta_max_rad: float | None = None, x_bar_m: float = 0.0,
                    Ts: float = 1e-3) -> Experiment:
    """Beam rotated back and forth at constant rates and accelerations (Garcia sec. 2.4, G(20)).

    Parameters
    ----------
    machine : Machine
        Nominal machine file.
    rates : sequence of float
        Plateau angular rates [rad/s].
    accel : float
        Angular acceleration of the ramps [rad/s^2].
    theta_max_rad : float, optional
        Amplitude [rad]; as :func:`rotation_hold` by default.
    x_bar_m : float
        Head position [m].
    Ts : float
        Sampling period [s].

    Returns
    -------
    Experiment
    """
    cp = machine.control_params()
    x_bar_m = _x_bar_in_travel(machine, x_bar_m)
    th_max = _default_theta_max(machine) if theta_max_rad is None else check_number(
        "theta_max_rad", theta_max_rad, unit="rad", low=0.0, high=0.3, low_open=True)
    rs = _speeds(rates, "rates")
    a = check_number("accel", accel, unit="rad/s^2", low=0.0, high=1e4, low_open=True)
    Ts = check_number("Ts", Ts, unit="s", low=0.0, high=0.1, low_open=True)
    _check_plateaus(rs, a, 2 * th_max, "rates", "rad/s")
    th = _cycles(2 * th_max, rs, a, Ts)
    n = th.size
    ys = cp.L * np.sin(th)
    ref = np.column_stack([np.full(n, x_bar_m), -ys, ys])
    return Experiment("rotation_motion", Ts, np.arange(n) * Ts, ref, np.zeros((n, 3)), x_bar_m,
                      dict(rates=list(rs), accel=a, theta_max_rad=th_max))


@dataclass(frozen=True)
class ServoSettings:
    """Independent-axis PID servo used to run motion programs on the simulator.

    Attributes
    ----------
    bandwidth_hz : float
        Closed-loop bandwidth of each axis for the motion programs [Hz].
    hold_bandwidth_hz : float
        Bandwidth of a weak position hold during a chirp [Hz]; 0 (default) runs the chirp open
        loop. Any hold feeds the other drive's motion back into its current, and near the
        anti-resonance (where the excited drive barely moves) that cross-feed biases the
        single-input response estimate: with a 1 Hz hold the fitted k_r came out 1 % high and
        the anti-resonance 0.26 Hz high on the laser machine.
    damping : float
        Damping ratio of each loop [-].
    """

    bandwidth_hz: float = 15.0
    hold_bandwidth_hz: float = 0.0
    damping: float = 0.8


def simulate(experiment: Experiment, machine: Machine, options: PlantOptions | None = None,
             nominal: Machine | None = None, servo: ServoSettings | None = None) -> dict[str, Any]:
    """Run an experiment on the high-fidelity plant and return its log (what a machine records).

    Parameters
    ----------
    experiment : Experiment
        The program.
    machine : Machine
        The *true* machine (the simulated plant).
    options : PlantOptions, optional
        Plant options (quantisation, noise, seed, ...).
    nominal : Machine, optional
        The machine file the servo is tuned with (masses for gains and feedforward); ``machine``
        by default.
    servo : ServoSettings, optional

    Returns
    -------
    dict
        ``{"t", "x_m", "y_1", "y_2", "u_x", "u_1", "u_2"}`` arrays [s, m, A or N] plus
        ``"experiment"``, ``"x_bar_m"``, ``"Ts"`` and ``"settings"``.
    """
    from mpc_gantry.machine.plant import GantryPlant

    servo = ServoSettings() if servo is None else servo
    nom = (nominal or machine).control_params()
    cp = machine.control_params()
    plant = GantryPlant(machine, experiment.Ts, options)
    ex = experiment
    r0 = ex.ref[0]
    plant.reset((r0[0], 0.5 * (r0[1] + r0[2]), math.asin((r0[2] - r0[1]) / (2 * cp.L))))
    bw = servo.hold_bandwidth_hz if ex.kind == "chirp" else servo.bandwidth_hz
    w = 2 * math.pi * bw
    m_axis = np.array([nom.Me / nom.kx, 0.5 * nom.Mt / nom.ky, 0.5 * nom.Mt / nom.ky])
    kp = m_axis * w**2
    kd = m_axis * 2 * servo.damping * w
    if ex.kind == "chirp":  # only the head servo of the program (if any) acts during a sweep
        kp = np.array([float(ex.settings.get("head_kp", 0.0)), 0.0, 0.0]) + kp
        kd = np.array([float(ex.settings.get("head_kd", 0.0)), 0.0, 0.0]) + kd
        bw = 1.0 if kp[0] > 0 or bw > 0 else 0.0
    Ts = ex.Ts
    # reference velocity and acceleration by central differences of the program
    rv = np.gradient(ex.ref, Ts, axis=0)
    ra = np.gradient(rv, Ts, axis=0)
    n = ex.t.size
    log_y = np.empty((n, 3))
    log_u = np.empty((n, 3))
    meas = plant.measure().as_array()
    prev = meas.copy()
    # log row k: readings at t_k and the input applied (held) from t_k to t_k+1
    ff_mass = np.zeros(3) if ex.kind == "chirp" else m_axis
    # integral action (corner at bandwidth / 4) on the motion programs: a stiff beam joint (the
    # laser's kr) needs far more force to hold an angle than a PD's position error gives
    ki = np.zeros(3) if ex.kind == "chirp" else kp * w / 4
    integ = np.zeros(3)
    # joint-stiffness feedforward from the nominal kr: F_2 = -F_1 = kr theta_ref / L holds the
    # reference angle statically (the integral action removes what the nominal kr gets wrong)
    th_ref = np.arcsin(np.clip((ex.ref[:, 2] - ex.ref[:, 1]) / (2 * nom.L), -1.0, 1.0))
    u_k = np.zeros((n, 3))
    if ex.kind != "chirp":
        u_k[:, 2] = nom.kr * th_ref / (nom.L * nom.ky)
        u_k[:, 1] = -u_k[:, 2]
    for k in range(n):
        vel = (meas - prev) / Ts
        err = ex.ref[k] - meas
        integ += err * Ts
        u = ex.u_ff[k] + (0.0 if bw == 0 else
                          kp * err + ki * integ + kd * (rv[k] - vel) + ff_mass * ra[k] + u_k[k])
        prev = meas
        log_y[k] = meas
        meas = plant.step(u).as_array()
        log_u[k] = plant.applied_input()
    return {"t": ex.t.copy(), "x_m": log_y[:, 0], "y_1": log_y[:, 1], "y_2": log_y[:, 2],
            "u_x": log_u[:, 0], "u_1": log_u[:, 1], "u_2": log_u[:, 2],
            "experiment": ex.kind, "x_bar_m": ex.x_bar_m, "Ts": Ts, "settings": dict(ex.settings)}
