"""High-fidelity nonlinear gantry plants, sampled with zero-order-hold inputs.

One class, :class:`GantryPlant`, runs both machine kinds in Yuan's coordinates
``q = (x_m, y_N, theta)`` with inputs ``u = (i_x, i_1, i_2)`` (Yuan's order; [A] for a
``"yuan"`` machine, [N] for a ``"garcia"`` machine, whose force constants are 1):

* ``kind = "yuan"``: Yuan's 3-DOF Lagrangian model Y(1)-(9) (rigid drive carriages), derived
  symbolically in :mod:`mpc_gantry.machine.derivation`. The derived equations agree with the
  printed Y(7)-(9) term by term once Y(5)-(6) are read with the exact drive velocities
  ``y_i_dot = y_N_dot -/+ L cos(theta) theta_dot`` (``tests/test_plant.py``).
* ``kind = "garcia"``: Garcia-Herreros's G(3)-(8) with Coulomb friction (guided drive carriages,
  joint damping, M1 != M2, cg1 != cg2), written in Yuan's coordinates through
  ``y_N = X``, ``theta = -Theta``, ``x_m = Y`` and inputs ``(F_Y, F_1, F_2)``. Use
  :func:`garcia_from_yuan` / :func:`yuan_from_garcia` to move states to Garcia's coordinates.

Coulomb friction ``f_c sign(v)`` is regularised as ``f_c tanh(v / v_s)`` with a velocity scale
``v_s`` (``PlantOptions.coulomb_v_scale_mps``, default 3 mm/s). Below ``v_s`` the friction acts
as a stiff viscous damper ``f_c / v_s`` (a creep of at most ``v_s`` under forces below the
breakaway force) instead of exact sticking; its steepness bounds the integrator step, and
:class:`GantryPlant` refuses step sizes for which RK4 would be unstable on it.

The integrator is classical fixed-step RK4 with ``substeps`` steps per sample on plain-Python
floats (``benchmarks/bench_plant.py`` measures cost and error against a 100x finer solution).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, overload

import numpy as np

from mpc_gantry.errors import InputError
from mpc_gantry.machine import generated as _gen
from mpc_gantry.machine.parameters import GarciaParams, Machine, YuanParams
from mpc_gantry.validation import check_int, check_number

__all__ = [
    "RK4_STABILITY_LIMIT",
    "AUTO_SUBSTEP_RATE",
    "DriveForce",
    "PlantOptions",
    "Measurement",
    "FrequencyResponse",
    "plant_parameters",
    "garcia_from_yuan",
    "yuan_from_garcia",
    "garcia_inputs_from_yuan",
    "yuan_inputs_from_garcia",
    "GantryPlant",
]

#: RK4's stability interval on the negative real axis is about [-2.785, 0] and on the imaginary
#: axis about [-2.83i, 2.83i]; keep h * |lambda| below this for every mode.
RK4_STABILITY_LIMIT = 2.5
#: Automatic substep rule: the smallest count >= 2 with h * |lambda|_max <= this. Chosen with
#: ``benchmarks/bench_plant.py``: it keeps the 0.5 s chirp/circle error below the 0.1 um encoder
#: step for the laser cutter and below 1 um for the ETEL gantry (whose error comes from the
#: Coulomb reversals), at about 30 us per 1 ms sample.
AUTO_SUBSTEP_RATE = 0.15


@dataclass(frozen=True)
class DriveForce:
    """A force on one drive that the models leave out: a detent/cogging force
    ``amplitude sin(2 pi s / pitch + phase)`` of the drive's position ``s``, or, with
    ``pitch = 0``, a constant force ``amplitude`` (a cable chain pulling one way).

    It acts where the drive's own force acts (it is added to the drive's force after the input
    saturation), so a detent declared in ``[uncertainty]`` can be simulated at its declared size.

    Attributes
    ----------
    drive : str
        ``"x"`` (head), ``"y1"`` or ``"y2"`` (beam drives at ``y_N -/+ L sin(theta)``).
    amplitude : float
        Peak force [N] (signed for a constant force).
    pitch : float
        Spatial period [m]; 0 for a constant force.
    phase : float
        Phase at position 0 [rad].
    """

    drive: str
    amplitude: float
    pitch: float = 0.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        if self.drive not in ("x", "y1", "y2"):
            raise InputError("options.drive_forces.drive", self.drive, "one of x, y1, y2")
        check_number("options.drive_forces.amplitude", self.amplitude, unit="N")
        check_number("options.drive_forces.pitch", self.pitch, unit="m", low=0.0)
        check_number("options.drive_forces.phase", self.phase, unit="rad")

    def force(self, s: float) -> float:
        """The force at drive position ``s`` [m], in [N].

        Parameters
        ----------
        s : float
            Position of the drive [m].
        """
        if self.pitch == 0.0:
            return self.amplitude
        return self.amplitude * math.sin(2.0 * math.pi * s / self.pitch + self.phase)


@dataclass(frozen=True)
class PlantOptions:
    """Simulation options of :class:`GantryPlant`.

    Attributes
    ----------
    substeps : int or None
        RK4 steps per control sample; None (default) picks the smallest count >= 2 with
        ``(Ts / substeps) * |lambda|_max <= AUTO_SUBSTEP_RATE`` (4 for both shipped machines at
        Ts = 1 ms; see ``benchmarks/bench_plant.py``). The count in use is
        :attr:`GantryPlant.substeps`.
    saturate : bool
        Clip each input to the machine's limit (``ix_max``, ``iy_max``).
    quantise : bool
        Round encoder readings to the nearest multiple of the encoder resolution.
    noise_std_m : float
        Standard deviation of white Gaussian noise added to each encoder reading before
        quantisation [m] (unbounded: a certificate covers it only where the readings stay
        within the declared bound).
    noise_bound_m : float
        Half-width of white noise drawn uniformly from ``[-b, b]`` and added to each reading
        before quantisation [m]: bounded noise, the kind a declared noise bound describes.
    input_delay_steps : int
        The input given at step k is applied during sample k + input_delay_steps (zero input
        before that).
    input_delay_fraction : float
        A further fraction ``f`` of a sample in ``[0, 1)``: during the first ``f Ts`` of each
        sample the previous input still acts, the new one for the remaining ``(1 - f) Ts`` (a
        computation delay of ``input_delay_steps + f`` samples).
    seed : int or None
        Seed of the noise generator.
    coulomb : bool
        Include Coulomb friction (only the Garcia machine has any).
    coulomb_v_scale_mps : float
        Velocity scale v_s of the ``tanh(v / v_s)`` regularisation of sign(v) [m/s]. The
        default 3 mm/s gives 96 % of the Coulomb force at 6 mm/s (far below the 0.5-2 m/s
        feeds of the shipped scenarios); a smaller v_s is sharper but stiffer (more substeps).
    drive_forces : tuple of DriveForce
        Detents and other forces on the drives (none by default).
    """

    substeps: int | None = None
    saturate: bool = True
    quantise: bool = True
    noise_std_m: float = 0.0
    input_delay_steps: int = 0
    seed: int | None = None
    coulomb: bool = True
    coulomb_v_scale_mps: float = 3e-3
    drive_forces: tuple[DriveForce, ...] = ()
    noise_bound_m: float = 0.0
    input_delay_fraction: float = 0.0

    def __post_init__(self) -> None:
        # Counts are stored as int (an integral float such as 4.0 from a file is one).
        if self.substeps is not None:
            n = check_int("options.substeps", self.substeps, low=1, high=10_000)
            object.__setattr__(self, "substeps", n)
        for name in ("saturate", "quantise", "coulomb"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"options.{name}", getattr(self, name), "True or False")
        check_number("options.noise_std_m", self.noise_std_m, unit="m", low=0.0)
        check_number("options.noise_bound_m", self.noise_bound_m, unit="m", low=0.0, high=1e-3)
        d = check_int("options.input_delay_steps", self.input_delay_steps, low=0, high=1000)
        object.__setattr__(self, "input_delay_steps", d)
        check_number("options.input_delay_fraction", self.input_delay_fraction, unit="samples",
                     low=0.0, high=1.0, high_open=True)
        if self.seed is not None:
            object.__setattr__(self, "seed", check_int("options.seed", self.seed, low=0))
        check_number("options.coulomb_v_scale_mps", self.coulomb_v_scale_mps, unit="m/s",
                     low=0.0, high=1.0, low_open=True)
        forces = tuple(self.drive_forces)
        if not all(isinstance(f, DriveForce) for f in forces):
            raise InputError("options.drive_forces", self.drive_forces, "a tuple of DriveForce")
        object.__setattr__(self, "drive_forces", forces)


@dataclass(frozen=True)
class Measurement:
    """Encoder readings after one sample, with the true values for logging.

    Attributes
    ----------
    t : float
        Time of the reading [s].
    x_m, y_1, y_2 : float
        Head encoder and drive encoders as read (noisy, quantised) [m].
    x_m_true, y_1_true, y_2_true : float
        The exact positions ``x_m``, ``y_N -/+ L sin(theta)`` [m].
    """

    t: float
    x_m: float
    y_1: float
    y_2: float
    x_m_true: float
    y_1_true: float
    y_2_true: float

    def as_array(self) -> np.ndarray:
        """Readings ``(x_m, y_1, y_2)`` [m]."""
        return np.array([self.x_m, self.y_1, self.y_2])


@dataclass(frozen=True)
class FrequencyResponse:
    """Drive current (force) to drive velocity response of the linearised plant (Y Figs. 2-3).

    Attributes
    ----------
    x_bar_m : float
        Head operating point [m].
    drive : int
        1 or 2: input i_drive, output the velocity of the same drive.
    freqs_hz : numpy.ndarray
        Frequencies [Hz].
    response : numpy.ndarray
        Complex response [m/s per A] (or [m/s per N]).
    anti_resonance_hz : float
        |zero| of the lightly damped complex zero pair [Hz].
    resonance_hz : float
        |pole| of the lightly damped complex pole pair (the beam's rotation mode) [Hz].
    """

    x_bar_m: float
    drive: int
    freqs_hz: np.ndarray
    response: np.ndarray
    anti_resonance_hz: float
    resonance_hz: float

    def plot(self, ax: Any = None) -> Any:
        """Bode magnitude plot in dB (imports matplotlib lazily); returns the axes.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw on; a new figure by default.
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _fig, ax = plt.subplots()
        ax.semilogx(self.freqs_hz, 20 * np.log10(np.abs(self.response)),
                    label=f"i{self.drive} -> y{self.drive}_dot, x_bar_m = {self.x_bar_m:g} m")
        ax.axvline(self.anti_resonance_hz, ls=":", c="k")
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("magnitude [dB]")
        ax.legend()
        return ax


def plant_parameters(machine: Machine) -> dict[str, float]:
    """Parameters of the Yuan-coordinate model (``mpc_gantry.machine.derivation.PARAM_NAMES``) [SI].

    Parameters
    ----------
    machine : Machine

    Returns
    -------
    dict of str to float
    """
    p = machine.params
    if isinstance(p, YuanParams):
        return dict(Me=p.Me, M1=p.M1, M2=p.M2, Mn=p.Mn, I_N=p.I_N, J_h=0.0, L=p.L, d=p.d,
                    b_x=p.b_x, b_y1=p.b_y, b_y2=p.b_y, c_theta=0.0, k_r=p.k_r, k_s=p.k_s,
                    k_x=p.k_x, k_y=p.k_y, f_cx=0.0, f_c1=0.0, f_c2=0.0)
    if isinstance(p, GarciaParams):
        return dict(Me=p.m_h, M1=p.m_1, M2=p.m_2, Mn=p.m_b, I_N=p.J_b, J_h=p.J_h, L=p.L_b / 2,
                    d=p.d, b_x=p.c_y, b_y1=p.c_g1, b_y2=p.c_g2, c_theta=p.c_b1 + p.c_b2,
                    k_r=(p.k_b1 + p.k_b2) / 2, k_s=0.0, k_x=1.0, k_y=1.0, f_cx=p.c_cy,
                    f_c1=p.c_c1, f_c2=p.c_c2)
    raise InputError("machine.kind", machine.kind, "'yuan' or 'garcia'", machine.source_file)


@overload
def garcia_from_yuan(q: Sequence[float], qd: None = None) -> np.ndarray: ...
@overload
def garcia_from_yuan(
    q: Sequence[float], qd: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]: ...
def garcia_from_yuan(
    q: Sequence[float], qd: Sequence[float] | None = None
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Yuan's ``(x_m, y_N, theta)`` to Garcia's ``(X, Theta, Y)``: X = y_N, Theta = -theta, Y = x_m.

    Parameters
    ----------
    q : sequence of 3 floats
        Yuan coordinates [m, m, rad].
    qd : sequence of 3 floats, optional
        Their rates [m/s, m/s, rad/s].

    Returns
    -------
    numpy.ndarray or tuple of numpy.ndarray
        Garcia coordinates (and rates if ``qd`` was given).
    """
    qg = np.array([q[1], -q[2], q[0]], dtype=float)
    if qd is None:
        return qg
    return qg, np.array([qd[1], -qd[2], qd[0]], dtype=float)


@overload
def yuan_from_garcia(qg: Sequence[float], qgd: None = None) -> np.ndarray: ...
@overload
def yuan_from_garcia(
    qg: Sequence[float], qgd: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]: ...
def yuan_from_garcia(
    qg: Sequence[float], qgd: Sequence[float] | None = None
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Garcia's ``(X, Theta, Y)`` to Yuan's ``(x_m, y_N, theta)`` (inverse of garcia_from_yuan).

    Parameters
    ----------
    qg : sequence of 3 floats
        Garcia coordinates [m, rad, m].
    qgd : sequence of 3 floats, optional
        Their rates [m/s, rad/s, m/s].

    Returns
    -------
    numpy.ndarray or tuple of numpy.ndarray
        Yuan coordinates (and rates if ``qgd`` was given).
    """
    q = np.array([qg[2], qg[0], -qg[1]], dtype=float)
    if qgd is None:
        return q
    return q, np.array([qgd[2], qgd[0], -qgd[1]], dtype=float)


def garcia_inputs_from_yuan(u: Sequence[float]) -> np.ndarray:
    """Yuan-order inputs ``(F_Y, F_1, F_2)`` to Garcia's order ``(F_1, F_2, F_Y)`` [N]."""
    return np.array([u[1], u[2], u[0]], dtype=float)


def yuan_inputs_from_garcia(ug: Sequence[float]) -> np.ndarray:
    """Garcia-order inputs ``(F_1, F_2, F_Y)`` to Yuan's order ``(F_Y, F_1, F_2)`` [N]."""
    return np.array([ug[2], ug[0], ug[1]], dtype=float)


class GantryPlant:
    """Nonlinear gantry sampled at Ts with zero-order-hold inputs.

    Parameters
    ----------
    machine : Machine
        A loaded machine (kind ``"yuan"`` or ``"garcia"``).
    Ts : float
        Sampling period [s].
    options : PlantOptions
        Integrator and measurement options.

    Raises
    ------
    InputError
        For a bad Ts, or a substep count for which RK4 would be unstable on the stiffest mode
        (including the slope f_c / v_s of the regularised Coulomb friction).
    """

    def __init__(self, machine: Machine, Ts: float, options: PlantOptions | None = None):
        Ts = check_number("Ts", Ts, unit="s", low=0.0, high=0.1, low_open=True)
        options = PlantOptions() if options is None else options
        if not isinstance(options, PlantOptions):
            raise InputError("options", options, "a PlantOptions")
        self.machine = machine
        self.Ts = float(Ts)
        self.options = options
        self.cp = machine.control_params()
        self.params = plant_parameters(machine)
        if not options.coulomb:
            self.params.update(f_cx=0.0, f_c1=0.0, f_c2=0.0)
        drives = "rigid" if machine.kind == "yuan" else "guided"
        self._fns = getattr(_gen, f"make_{drives}")(
            *(self.params[n] for n in _gen.PARAM_NAMES), options.coulomb_v_scale_mps
        )
        self._acc_free = self._fns["accelerations"]
        self._L = self.params["L"]
        self._d = self.params["d"]
        # with drive forces the accelerations carry them (built once, not on every step)
        self._acc = self._acc_free if not options.drive_forces else self._with_drive_forces()
        self._umax = (self.cp.ix_max, self.cp.iy_max, self.cp.iy_max)
        self._rng = np.random.default_rng(options.seed)
        #: largest |eigenvalue| of the linearised dynamics over the travel [1/s]
        self.max_rate = self._max_rate()
        if options.substeps is None:
            self.substeps = max(2, math.ceil(self.Ts * self.max_rate / AUTO_SUBSTEP_RATE))
        else:
            self.substeps = options.substeps
        self._h = self.Ts / self.substeps
        if self._h * self.max_rate > RK4_STABILITY_LIMIT:
            need = math.ceil(self.Ts * self.max_rate / RK4_STABILITY_LIMIT)
            raise InputError(
                "options.substeps", options.substeps,
                f">= {need} at Ts = {self.Ts:g} s (stiffest mode |lambda| = "
                f"{self.max_rate:.4g} 1/s, RK4 needs h |lambda| <= {RK4_STABILITY_LIMIT})",
            )
        self.reset((0.0, 0.0, 0.0))

    # ------------------------------------------------------------------ state
    def reset(self, q0: Sequence[float], qd0: Sequence[float] | None = None) -> None:
        """Set the state (Yuan coordinates, SI), time 0, and clear the delay line.

        Parameters
        ----------
        q0 : sequence of 3 floats
            ``(x_m, y_N, theta)`` [m, m, rad].
        qd0 : sequence of 3 floats, optional
            Rates [m/s, m/s, rad/s]; zero by default.
        """
        q = self._vec3("q0", q0)
        qd = (0.0, 0.0, 0.0) if qd0 is None else self._vec3("qd0", qd0)
        self._s = [*q, *qd]
        self._t = 0.0
        self._k = 0
        self._delay: deque[tuple[float, float, float]] = deque(
            [(0.0, 0.0, 0.0)] * self.options.input_delay_steps
        )
        self._u_applied = (0.0, 0.0, 0.0)

    @staticmethod
    def _vec3(field: str, v: Sequence[float]) -> tuple[float, float, float]:
        try:
            vals = tuple(float(x) for x in v)
        except (TypeError, ValueError) as exc:
            raise InputError(field, v, "3 finite numbers") from exc
        if len(vals) != 3 or not all(math.isfinite(x) for x in vals):
            raise InputError(field, v, "3 finite numbers")
        return vals[0], vals[1], vals[2]

    @property
    def q(self) -> np.ndarray:
        """Generalised coordinates ``(x_m, y_N, theta)`` [m, m, rad]."""
        return np.array(self._s[:3])

    @property
    def qd(self) -> np.ndarray:
        """Rates ``(x_m_dot, y_N_dot, theta_dot)`` [m/s, m/s, rad/s]."""
        return np.array(self._s[3:])

    @property
    def state(self) -> np.ndarray:
        """``(q, qd)``, shape (6,)."""
        return np.array(self._s)

    @property
    def t(self) -> float:
        """Simulated time [s]."""
        return self._t

    def applied_input(self) -> np.ndarray:
        """Input applied during the last step (after saturation and delay) [A] or [N]; with a
        fractional delay, the one in effect at its end (the previous one acted before)."""
        return np.array(self._u_applied)

    # ------------------------------------------------------------------ stepping
    def step(self, u: Sequence[float]) -> Measurement:
        """Advance one sample Ts with input u held constant.

        Parameters
        ----------
        u : sequence of 3 floats
            ``(i_x, i_1, i_2)`` [A] (Garcia machine: ``(F_Y, F_1, F_2)`` [N]).

        Returns
        -------
        Measurement
            The encoder readings at the end of the sample.
        """
        ux, u1, u2 = self._vec3("u", u)
        if self.options.saturate:
            mx, my, _ = self._umax
            ux = min(max(ux, -mx), mx)
            u1 = min(max(u1, -my), my)
            u2 = min(max(u2, -my), my)
        if self.options.input_delay_steps:
            self._delay.append((ux, u1, u2))
            ux, u1, u2 = self._delay.popleft()
        f = self.options.input_delay_fraction
        if f > 0.0:
            # the previous input acts for f Ts, the new one for the rest of the sample; each
            # piece gets its share of the substeps (at least one), so h never grows
            n_old = max(1, math.ceil(f * self.substeps))
            n_new = max(1, math.ceil((1.0 - f) * self.substeps))
            self._integrate(*self._u_applied, n_old, f * self.Ts / n_old)
            self._integrate(ux, u1, u2, n_new, (1.0 - f) * self.Ts / n_new)
        else:
            self._integrate(ux, u1, u2, self.substeps, self._h)
        self._u_applied = (ux, u1, u2)
        self._k += 1
        self._t = self._k * self.Ts
        return self.measure()

    def _with_drive_forces(self) -> Callable[..., tuple[float, float, float]]:
        """The accelerations with the drive forces added as input-equivalent forces (each drive
        force enters exactly like the drive's own force, ``k i``)."""
        acc = self._acc_free
        forces = self.options.drive_forces
        L = self._L
        kx, ky = self.cp.kx, self.cp.ky

        def f(x: float, y: float, th: float, xd: float, yd: float, thd: float,
              ux: float, u1: float, u2: float) -> tuple[float, float, float]:
            s = L * math.sin(th)
            pos = {"x": x, "y1": y - s, "y2": y + s}
            fx = f1 = f2 = 0.0
            for df in forces:
                v = df.force(pos[df.drive])
                if df.drive == "x":
                    fx += v
                elif df.drive == "y1":
                    f1 += v
                else:
                    f2 += v
            return acc(x, y, th, xd, yd, thd, ux + fx / kx, u1 + f1 / ky, u2 + f2 / ky)

        return f

    def _integrate(self, ux: float, u1: float, u2: float, n: int, h: float) -> None:
        f = self._acc
        h2 = 0.5 * h
        h6 = h / 6.0
        x, y, th, xd, yd, thd = self._s
        for _ in range(n):
            a1, b1, c1 = f(x, y, th, xd, yd, thd, ux, u1, u2)
            xd2, yd2, thd2 = xd + h2 * a1, yd + h2 * b1, thd + h2 * c1
            a2, b2, c2 = f(x + h2 * xd, y + h2 * yd, th + h2 * thd, xd2, yd2, thd2, ux, u1, u2)
            xd3, yd3, thd3 = xd + h2 * a2, yd + h2 * b2, thd + h2 * c2
            a3, b3, c3 = f(x + h2 * xd2, y + h2 * yd2, th + h2 * thd2, xd3, yd3, thd3, ux, u1, u2)
            xd4, yd4, thd4 = xd + h * a3, yd + h * b3, thd + h * c3
            a4, b4, c4 = f(x + h * xd3, y + h * yd3, th + h * thd3, xd4, yd4, thd4, ux, u1, u2)
            x += h6 * (xd + 2.0 * (xd2 + xd3) + xd4)
            y += h6 * (yd + 2.0 * (yd2 + yd3) + yd4)
            th += h6 * (thd + 2.0 * (thd2 + thd3) + thd4)
            xd += h6 * (a1 + 2.0 * (a2 + a3) + a4)
            yd += h6 * (b1 + 2.0 * (b2 + b3) + b4)
            thd += h6 * (c1 + 2.0 * (c2 + c3) + c4)
        self._s = [x, y, th, xd, yd, thd]

    def measure(self) -> Measurement:
        """Read the encoders now (fresh noise on every call).

        Returns
        -------
        Measurement
        """
        x, y, th = self._s[:3]
        s = self._L * math.sin(th)
        true = (x, y - s, y + s)
        read: tuple[float, ...] = true
        if self.options.noise_std_m > 0:
            noise = self._rng.normal(0.0, self.options.noise_std_m, 3)
            read = tuple(v + float(n) for v, n in zip(read, noise, strict=True))
        if self.options.noise_bound_m > 0:
            b = self.options.noise_bound_m
            noise = self._rng.uniform(-b, b, 3)
            read = tuple(v + float(n) for v, n in zip(read, noise, strict=True))
        if self.options.quantise:
            e = self.cp.encoder_m
            read = tuple(round(v / e) * e for v in read)
        return Measurement(self._t, read[0], read[1], read[2], *true)

    # ------------------------------------------------------------------ model access
    def end_effector(self, q: Sequence[float] | None = None) -> tuple[float, float]:
        """Exact head position P_e of Y section II.

        Parameters
        ----------
        q : sequence of 3 floats, optional
            ``(x_m, y_N, theta)``; the current state by default.

        Returns
        -------
        (x_e, y_e) : tuple of float
            ``(x_m cos(theta) + d sin(theta), y_N + x_m sin(theta) - d cos(theta))`` [m].
        """
        x, y, th = self._s[:3] if q is None else self._vec3("q", q)
        c, s = math.cos(th), math.sin(th)
        return x * c + self._d * s, y + x * s - self._d * c

    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        """Mass matrix M(q), 3x3 [kg, kg m, kg m^2].

        Parameters
        ----------
        q : array_like, shape (3,)
            Generalised coordinates (x_m [m], y_N [m], theta [rad]).
        """
        m00, m01, m02, m11, m12, m22 = self._fns["mass_matrix"](*self._vec3("q", q))
        return np.array([[m00, m01, m02], [m01, m11, m12], [m02, m12, m22]])

    def accelerations(self, q: Sequence[float], qd: Sequence[float],
                      u: Sequence[float]) -> np.ndarray:
        """``q_dd`` of the nonlinear model (no saturation or delay applied).

        Parameters
        ----------
        q, qd : sequence of 3 floats
            State [m, m, rad] and rates [m/s, m/s, rad/s].
        u : sequence of 3 floats
            Inputs [A] (or [N]).

        Returns
        -------
        numpy.ndarray
            ``(x_m_dd, y_N_dd, theta_dd)`` [m/s^2, m/s^2, rad/s^2].
        """
        return np.array(self._acc(*self._vec3("q", q), *self._vec3("qd", qd),
                                  *self._vec3("u", u)))

    def generalised_forces(self, q: Sequence[float], qd: Sequence[float],
                           u: Sequence[float]) -> np.ndarray:
        """Non-conservative generalised forces Q (inputs and friction) [N, N, N m].

        The drive forces of ``options.drive_forces`` are not included (they enter the
        accelerations as input-equivalent forces).

        Parameters
        ----------
        q : array_like, shape (3,)
            Generalised coordinates (x_m [m], y_N [m], theta [rad]).
        qd : array_like, shape (3,)
            Their rates [m/s], [m/s], [rad/s].
        u : array_like, shape (3,)
            Inputs (i_x, i_1, i_2) [A] (or [N] on force-input machines).
        """
        return np.array(self._fns["generalised_forces"](
            *self._vec3("q", q), *self._vec3("qd", qd), *self._vec3("u", u)))

    def energy(self, q: Sequence[float], qd: Sequence[float]) -> float:
        """Mechanical energy ``qd^T M(q) qd / 2 + P(q)`` [J].

        Parameters
        ----------
        q : array_like, shape (3,)
            Generalised coordinates (x_m [m], y_N [m], theta [rad]).
        qd : array_like, shape (3,)
            Their rates [m/s], [m/s], [rad/s].
        """
        qd_ = np.asarray(self._vec3("qd", qd))
        return float(0.5 * qd_ @ self.mass_matrix(q) @ qd_ + self._fns["potential"](*q))

    def linearise(self, x_bar_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Linear model ``M q_dd + C q_d + K q = B u`` at ``q = (x_bar_m, 0, 0)``, at rest.

        Viscous friction only (Coulomb friction is excluded), Yuan coordinates and input order.

        Parameters
        ----------
        x_bar_m : float
            Head operating point [m].

        Returns
        -------
        M, C, K, B : numpy.ndarray
            3x3 each [SI].
        """
        x_bar = check_number("x_bar_m", x_bar_m, unit="m")
        M, C, K, B = (np.array(a) for a in self._fns["linear"](x_bar))
        return M, C, K, B

    def frequency_response(self, x_bar_m: float, freqs_hz: Sequence[float] | None = None,
                           drive: int = 1) -> FrequencyResponse:
        """Response from drive current to the same drive's velocity, linearised at x_bar_m.

        The full 3-DOF linearisation (head free, its input zero); compare Y(15), which drops
        the M_e x_bar_m coupling (see ``docs/models.md``).

        Parameters
        ----------
        x_bar_m : float
            Head operating point [m].
        freqs_hz : sequence of float, optional
            Frequencies [Hz]; 1-200 Hz (400 points, log-spaced) by default.
        drive : {1, 2}
            Which drive is excited and measured.

        Returns
        -------
        FrequencyResponse
        """
        if drive not in (1, 2):
            raise InputError("drive", drive, "1 or 2")
        f = np.logspace(0, np.log10(200.0), 400) if freqs_hz is None else np.asarray(
            freqs_hz, dtype=float)
        if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise InputError("freqs_hz", freqs_hz, "a non-empty 1-D array of positive Hz")
        M, C, K, B = self.linearise(x_bar_m)
        sign = -1.0 if drive == 1 else 1.0
        out = np.array([0.0, 1.0, sign * self._L])  # y_i_dot = y_N_dot -/+ L theta_dot
        b = B[:, drive]
        resp = np.empty(f.size, dtype=complex)
        for k, fk in enumerate(f):
            s = 2j * np.pi * fk
            resp[k] = s * (out @ np.linalg.solve(M * s**2 + C * s + K, b))
        Minv = np.linalg.inv(M)
        A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ C]])
        poles = np.linalg.eigvals(A)
        # zeros of the SISO system: finite generalised eigenvalues of the Rosenbrock pencil
        import scipy.linalg as sla

        Bs = np.concatenate([np.zeros(3), Minv @ b])[:, None]
        Cs = np.concatenate([np.zeros(3), out])[None, :]
        R = np.block([[A, Bs], [Cs, np.zeros((1, 1))]])
        E = np.zeros((7, 7))
        E[:6, :6] = np.eye(6)
        zeros = sla.eigvals(R, E)
        zeros = zeros[np.isfinite(zeros)]

        def pair(v: np.ndarray) -> float:
            v = v[np.abs(v.imag) > 1e-6 * max(1.0, float(np.abs(v).max()))]
            return float(np.abs(v).max() / (2 * np.pi)) if v.size else float("nan")

        return FrequencyResponse(float(x_bar_m), drive, f, resp, pair(zeros), pair(poles))

    def _max_rate(self) -> float:
        """Largest |eigenvalue| [1/s] of the linearised dynamics over the head travel.

        The Coulomb regularisation enters with its steepest slope f_c / v_s at zero velocity.
        """
        (x_lo, x_hi), _ = self.machine.travel()
        L = self._L
        vs = self.options.coulomb_v_scale_mps
        jac = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -L], [0.0, 1.0, L]])
        fc = np.diag([self.params["f_cx"], self.params["f_c1"], self.params["f_c2"]]) / vs
        Cc = jac.T @ fc @ jac
        worst = 0.0
        for xb in np.linspace(x_lo, x_hi, 5):
            M, C, K, _B = self.linearise(float(xb))
            Minv = np.linalg.inv(M)
            A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ (C + Cc)]])
            worst = max(worst, float(np.max(np.abs(np.linalg.eigvals(A)))))
        return worst
