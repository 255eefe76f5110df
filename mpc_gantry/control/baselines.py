"""Industrial baselines: independent-axis control and García-Herreros's model-based decoupling.

Both controllers implement the :class:`mpc_gantry.control.interface.Controller` protocol and run
on either machine through its :class:`~mpc_gantry.machine.parameters.ControlParams` (Yuan's
coordinates ``q = (x_m, y_N, theta)``, inputs ``u = (i_x, i_1, i_2)`` in the machine's units: A
for the laser cutter, N for the ETEL gantry whose force constants are 1 N/N). Neither saturates
anything (the plant does); each reports per step the commanded drive forces [N] so that peak
forces can be compared (``force_x_N``, ``force_1_N``, ``force_2_N``).

Reference conventions (shared by both)
--------------------------------------
The trajectory gives samples ``p(k)`` on the path and Euler differences ``v(k) = (p(k+1) -
p(k))/Ts``, ``a(k) = (v(k+1) - v(k))/Ts``. ``v(k)`` is the mean velocity over ``[k, k+1]``, i.e.
the velocity half a sample *later* than ``p(k)``; used as "the velocity at k" it leaves a
velocity error ``a Ts / 2`` (10 mm/s at 20 m/s^2, which a 40 1/s position loop turns into a
250 um lag). The controllers therefore use the centred values ``v_c(k) = (v(k) + v(k-1))/2``
(velocity at ``t_k``) and ``a_c(k) = (v(k+1) - v(k-1)) / (2 Ts)`` (mean acceleration over the
hold interval ``[k, k+1]``, the right feedforward for a zero-order-hold force), with
``v(-1) = 0`` (the trajectory starts at rest). The tool point is ``y_N - d`` at ``theta = 0``, so
the beam-drive position references are ``y^d + d`` and the angle reference is 0.

Drive velocities come from the feedback's true rates: ``y_1_dot = y_N_dot - L cos(theta)
theta_dot``, ``y_2_dot = y_N_dot + L cos(theta) theta_dot`` (drive 1 at beam coordinate -L).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mpc_gantry.control.estimation import BackwardDifference
from mpc_gantry.control.interface import Feedback
from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import ControlParams, Machine
from mpc_gantry.models.lti import linearised_matrices
from mpc_gantry.motion.reference import Trajectory
from mpc_gantry.validation import check_number

__all__ = [
    "IndependentTuning",
    "IndependentAxisControl",
    "DecouplingTuning",
    "DecouplingControl",
    "ReferenceSampler",
    "modal_transform",
    "make",
    "BASELINES",
]

BASELINES = ("independent", "decoupling")


# --------------------------------------------------------------------------------- reference


class ReferenceSampler:
    """Centred reference values at sample ``k`` from a Euler-model trajectory.

    Parameters
    ----------
    traj : Trajectory
        ``p``, ``v``, ``a`` of shape (K+1, 2) [m, m/s, m/s^2], sampled at ``traj.Ts`` [s].
    d : float
        Head offset [m]; the beam-drive reference is ``y^d + d``.

    Notes
    -----
    ``ref(k)`` returns ``(p, v_c, a_c)`` per axis, see the module docstring. Past the last
    sample the final rest state is held.
    """

    def __init__(self, traj: Trajectory, d: float):
        p = np.asarray(traj.p, float)
        v = np.asarray(traj.v, float)
        Ts = float(traj.Ts)
        v_ext = np.vstack([np.zeros((1, 2)), v, v[-1:]])  # v(-1) = 0 ... v(K+1) = v(K)
        self.p = p.copy()
        self.p[:, 1] += d
        self.v_c = 0.5 * (v_ext[1:-1] + v_ext[:-2])
        self.a_c = (v_ext[2:] - v_ext[:-2]) / (2.0 * Ts)
        self.K = p.shape[0] - 1

    def ref(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position [m], velocity [m/s], acceleration [m/s^2] of (x, y-drive) at sample k.

        Parameters
        ----------
        k : int
            Sample index (clamped to the trajectory).
        """
        kk = min(max(int(k), 0), self.K)
        return self.p[kk], self.v_c[kk], self.a_c[kk]


def _encoder_speeds(diff: BackwardDifference, fb: Feedback, a_prev: np.ndarray) -> np.ndarray:
    """Speeds of the head and the two drives from their encoders ``(x_m, y_1, y_2)`` [m/s]: the
    encoder increment over one sample corrected by the last commanded accelerations ``a_prev``
    [m/s^2], as an industrial drive computes them."""
    return diff.update(np.array([fb.x_m, fb.y_1, fb.y_2]), a_prev)


# ------------------------------------------------------------------------ independent axes


@dataclass(frozen=True)
class IndependentTuning:
    """Per-drive cascade of the independent-axis controller (G sec. 2.4 and 4).

    Each drive (head x, beam drives 1 and 2) runs ``v_cmd = v_ff + K_p (p_ref - p)`` and
    ``F = m_hat a_ff + K_v (v_cmd - v) + K_i int(v_cmd - v) dt`` with ``K_p = 2 pi f_position``,
    ``K_v = m_hat 2 pi f_velocity``, ``K_i = K_v 2 pi f_integral``. ``m_hat`` is what the
    commissioning engineer knows per drive: the head mass ``Me`` for x, and *half* the beam
    assembly ``Mt / 2`` for each beam drive (no knowledge of the head position, of the mass or
    friction difference of the drives, or of the coupling).

    Attributes
    ----------
    f_velocity_x, f_velocity_y : float
        Velocity-loop bandwidths of the head drive and of each beam drive [Hz].
    f_integral_x, f_integral_y : float
        PI corner frequencies [Hz] (a quarter of the velocity bandwidth is the usual rule).
    f_position_x, f_position_y : float
        Position-loop bandwidths (the "K_v factor") [Hz].
    velocity_ff, acceleration_ff : bool
        Feed the reference velocity into the velocity loop, and ``m_hat a_ref`` into the force.
    """

    f_velocity_x: float
    f_velocity_y: float
    f_integral_x: float
    f_integral_y: float
    f_position_x: float
    f_position_y: float
    velocity_ff: bool = True
    acceleration_ff: bool = True

    def __post_init__(self) -> None:
        for name in ("f_velocity_x", "f_velocity_y", "f_integral_x", "f_integral_y",
                     "f_position_x", "f_position_y"):
            check_number(f"tuning.{name}", getattr(self, name), unit="Hz", low=0.0, low_open=True)

    @classmethod
    def for_machine(cls, machine: Machine) -> IndependentTuning:
        """The commissioning tuning shipped for each machine kind.

        Laser cutter (``kind = "yuan"``): the drive current-to-velocity anti-resonance is 47 Hz
        (Y(15); the full model gives 41-50 Hz over the head travel, ``docs/models.md``). A
        commissioning engineer keeps the velocity loop at about a third of it: 15 Hz, PI corner
        3.75 Hz, position loop 4 Hz (K_v factor 25 1/s), on every drive.

        ETEL gantry (``kind = "garcia"``): the model's only flexible pair (rotation pole about
        5 Hz, drive anti-resonance about 3 Hz) is collocated and lies below the loops, so the
        limit is the unmodelled 37.7 Hz first resonance of the base (G sec. 2.4): velocity loop
        25 Hz (two thirds of it), PI corner 6.25 Hz, position loop 6 Hz (K_v factor 38 1/s).
        """
        if machine.kind == "yuan":
            return cls(15.0, 15.0, 3.75, 3.75, 4.0, 4.0)
        return cls(25.0, 25.0, 6.25, 6.25, 6.0, 6.0)


class IndependentAxisControl:
    """Industrial independent-axis control: one cascaded P / PI loop per drive.

    Parameters
    ----------
    tuning : IndependentTuning, optional
        Defaults to :meth:`IndependentTuning.for_machine` at :meth:`reset`.

    Notes
    -----
    All three drives share the same reference timing; the beam drives both follow ``y^d + d``
    (master/master, G sec. 1). The integrators have no anti-windup: the shipped scenarios never
    saturate the drives, and clipping is the plant's job.
    """

    name = "independent"

    def __init__(self, tuning: IndependentTuning | None = None):
        if tuning is not None and not isinstance(tuning, IndependentTuning):
            raise InputError("tuning", tuning, "an IndependentTuning or None")
        self._tuning_arg = tuning
        self.tuning: IndependentTuning | None = tuning

    def reset(self, traj: Trajectory, machine: Machine) -> None:
        """Bind the trajectory and machine; zero the integrators.

        Parameters
        ----------
        traj : Trajectory
            The reference (SI units).
        machine : Machine
            Gives the control parameters and the default tuning.
        """
        cp = machine.control_params()
        self.cp: ControlParams = cp
        self.tuning = self._tuning_arg or IndependentTuning.for_machine(machine)
        t = self.tuning
        self.Ts = float(traj.Ts)
        self.speeds = BackwardDifference(self.Ts)
        self.a_sent = np.zeros(3)
        self.ref = ReferenceSampler(traj, cp.d)
        tau = 2.0 * math.pi
        m_hat = np.array([cp.Me, cp.Mt / 2.0, cp.Mt / 2.0])
        self.m_hat = m_hat
        self.Kp = tau * np.array([t.f_position_x, t.f_position_y, t.f_position_y])
        self.Kv = m_hat * tau * np.array([t.f_velocity_x, t.f_velocity_y, t.f_velocity_y])
        self.Ki = self.Kv * tau * np.array([t.f_integral_x, t.f_integral_y, t.f_integral_y])
        self.gain = np.array([cp.kx, cp.ky, cp.ky])
        self.integ = np.zeros(3)

    def control(self, fb: Feedback) -> tuple[np.ndarray, dict[str, Any]]:
        """Drive inputs ``(i_x, i_1, i_2)`` [A or N] for step ``fb.k``.

        Parameters
        ----------
        fb : Feedback
            Measurements at step ``fb.k`` (SI units).
        """
        t = self.tuning
        if t is None:
            raise RuntimeError("control() called before reset()")
        p_r, v_r, a_r = self.ref.ref(fb.k)
        pos = np.array([fb.x_m, fb.y_1, fb.y_2])
        vel = _encoder_speeds(self.speeds, fb, self.a_sent)
        p_ref = np.array([p_r[0], p_r[1], p_r[1]])
        v_ref = np.array([v_r[0], v_r[1], v_r[1]])
        a_ref = np.array([a_r[0], a_r[1], a_r[1]])
        v_cmd = self.Kp * (p_ref - pos) + (v_ref if t.velocity_ff else 0.0)
        e_v = v_cmd - vel
        ff = self.m_hat * a_ref if t.acceleration_ff else np.zeros(3)
        force = ff + self.Kv * e_v + self.integ
        self.a_sent = force / self.m_hat
        self.integ = self.integ + self.Ki * self.Ts * e_v
        info = {"force_x_N": force[0], "force_1_N": force[1], "force_2_N": force[2],
                "ff_1_N": ff[1], "ff_2_N": ff[2]}
        return force / self.gain, info

    def observe(self, fb_next: Feedback) -> dict[str, Any]:
        """Nothing to learn after the step.

        Parameters
        ----------
        fb_next : Feedback
            Measurements after the step (unused).
        """
        return {}


# ----------------------------------------------------------------------------- decoupling


def modal_transform(cp: ControlParams, x_m: float) -> dict[str, float]:
    """García's modal basis G(29), G(33)-(35) derived in Yuan's coordinates at head position x_m.

    With the head's reaction removed by anticipation (G(24)), the beam subsystem
    ``(y_N, theta)`` has ``M_s = [[Mt, m12], [m12, J]]``, ``m12 = Me x_m - Md L``,
    ``J = J0 + Me x_m^2``, ``K_s = diag(0, 2 kr)`` and ``C_s = [[c11, c12], [c12, c22]]`` with
    ``c11 = by1 + by2``, ``c12 = (by2 - by1) L``, ``c22 = (by1 + by2) L^2 + c_theta``.
    ``(K_s - w^2 M_s) phi = 0`` gives the rigid translation ``phi_1 = (1, 0)`` and the rotation
    ``phi_2 = (phi12, 1)`` with ``phi12 = -m12 / Mt = (Md L - Me x_m) / Mt``, so
    ``eta_1 = y_N - phi12 theta`` is the beam-axis position of the centre of mass and
    ``eta_2 = theta`` the rotation about it. (García's phi12 is the negative of this one because
    ``Theta = -theta``; his M12 and phi12 carry the same flip, his products do not.)

    Parameters
    ----------
    cp : ControlParams
    x_m : float
        Head position [m].

    Returns
    -------
    dict
        ``phi12`` [m/rad], ``m1`` = Mt [kg], ``m2`` = J - m12^2/Mt [kg m^2] (G(33)),
        ``c1`` = c11 [N s/m], ``c2`` = c11 phi12^2 + 2 c12 phi12 + c22 [N m s/rad],
        ``c12`` = c11 phi12 + c12 [N s] (the off-diagonal G(37)-(38) neglect), ``k2`` = 2 kr
        [N m/rad] (G(35)), ``w2`` = sqrt(k2 / m2) [rad/s] (G(28)).

    Notes
    -----
    G(34) prints the (2, 2) damping entry as ``c_b + (c_g1 + c_g2)(L_b^2/4 + L_b phi12 +
    phi12^2)``; the congruence ``Phi^T C_s Phi`` gives ``(c_g1 - c_g2) L_b phi12`` for the middle
    term (the printed ``+`` is a typo; the two agree only for equal drive friction).
    """
    m12 = cp.Me * x_m - cp.Md * cp.L
    J = cp.J(x_m)
    phi12 = -m12 / cp.Mt
    c11 = cp.by1 + cp.by2
    c12 = (cp.by2 - cp.by1) * cp.L
    c22 = c11 * cp.L**2 + cp.c_theta
    m2 = J - m12**2 / cp.Mt
    k2 = 2.0 * cp.kr
    return {
        "phi12": phi12,
        "m1": cp.Mt,
        "m2": m2,
        "c1": c11,
        "c2": c11 * phi12**2 + 2.0 * c12 * phi12 + c22,
        "c12": c11 * phi12 + c12,
        "k2": k2,
        "w2": math.sqrt(k2 / m2),
    }


@dataclass(frozen=True)
class DecouplingTuning:
    """Settings of García-Herreros's decoupling controller.

    A cascade ``P (f_position) / PI (f_velocity, f_integral)`` with velocity feedforward is,
    from the position error ``e``, exactly the PID ``F = K_v e_dot + (K_v K_p + K_i) e +
    K_i K_p int(e)``. The PID of each decoupled coordinate (head x, translation eta_1, rotation
    eta_2) uses those gains per unit of its modal mass ``m``: ``K_d = m w_v``,
    ``K_p = m w_v (w_p + w_i) - k``, ``K_i = m w_v w_i w_p`` (``w = 2 pi f``), so on each modal
    model ``m s^2 + k`` it places the closed-loop poles the independent cascade places on a pure
    mass. The feedback of both baselines is then the same in kind and strength, and the
    comparison credits what García adds: the modal basis, the model-inversion feedforward and
    the anticipation. Where the stiffness alone exceeds ``m w_v (w_p + w_i)`` (the laser's
    80 Hz rotation) ``K_p = 0`` and ``K_i = k w_i w_p / (w_p + w_i)`` keeps the integral corner
    there (``m w_v w_i w_p`` would put the integrator pole at ``m w_v w_i w_p / k``, near 0);
    Routh's condition ``K_d (K_p + k) > m K_i`` holds in both branches.

    Attributes
    ----------
    f_velocity, f_integral, f_position : float
        Cascade-equivalent bandwidths of every decoupled coordinate [Hz].
    coulomb_ff : bool
        Add Coulomb friction compensation ``f_c tanh(v_ref / v_c)`` per drive (G Table I
        identifies c_c1, c_c2, c_cy); an extension of G(40)-(42), which list masses, viscous
        friction and stiffness only.
    coulomb_v_scale : float
        ``v_c`` [m/s]: the compensation fades in over a few mm/s so it does not chatter at rest.
        The default 3 mm/s is the identified friction model of the shipped plant (its ``tanh``
        regularisation scale, ``PlantOptions.coulomb_v_scale_mps``).
    full_modal_damping : bool
        Keep the off-diagonal modal damping ``c12`` (exact for the linear model; G(37)-(38)
        neglect it) in the feedforward.
    anticipation : bool
        Apply G(24), the feedforward of the head's reaction torque.
    """

    f_velocity: float
    f_integral: float
    f_position: float
    coulomb_ff: bool = True
    coulomb_v_scale: float = 3e-3
    full_modal_damping: bool = True
    anticipation: bool = True

    def __post_init__(self) -> None:
        for name in ("f_velocity", "f_integral", "f_position"):
            check_number(f"tuning.{name}", getattr(self, name), unit="Hz", low=0.0, low_open=True)
        check_number(
            "tuning.coulomb_v_scale", self.coulomb_v_scale, unit="m/s", low=0.0, low_open=True
        )

    @classmethod
    def for_machine(cls, machine: Machine) -> DecouplingTuning:
        """The beam-drive bandwidths of :meth:`IndependentTuning.for_machine` (laser 15 / 3.75 /
        4 Hz, ETEL 25 / 6.25 / 6 Hz) on every decoupled coordinate."""
        t = IndependentTuning.for_machine(machine)
        return cls(f_velocity=t.f_velocity_y, f_integral=t.f_integral_y,
                   f_position=t.f_position_y)

    def pid_gains(self, m: float, k: float = 0.0) -> tuple[float, float, float]:
        """``(K_p [N/m], K_i [N/(m s)], K_d [N s/m])`` for the modal model ``m s^2 + k``
        (rotational units for eta_2: N m/rad, N m/(rad s), N m s/rad).

        Parameters
        ----------
        m : float
            Modal mass [kg] or inertia [kg m^2].
        k : float
            Modal stiffness [N/m] or [N m/rad].
        """
        tau = 2.0 * math.pi
        wv, wi, wp = tau * self.f_velocity, tau * self.f_integral, tau * self.f_position
        a1 = wv * (wp + wi)
        if m * a1 >= k:
            return m * a1 - k, m * wv * wi * wp, m * wv
        return 0.0, k * wi * wp / (wp + wi), m * wv


class DecouplingControl:
    """García-Herreros's model-based decoupling control (G sec. 3), in Yuan's coordinates.

    Per step, at the reference head position ``x^d`` (the modal basis depends on it):

    1. references ``eta_1 = y^d + d`` (``theta_ref = 0``), ``eta_2 = 0``, G(39);
    2. feedforward by model inversion, G(40)-(42): ``F_eta1 = Mt a + c1 v``,
       ``F_eta2 = c12 v`` (zero rotation reference; ``c12`` only with ``full_modal_damping``),
       ``F_x = Me a_x + bx v_x``;
    3. PID feedback on the errors of ``eta = (y_N - phi12 theta, theta)`` and ``x_m``, with the
       independent cascade's gains per unit modal mass (:meth:`DecouplingTuning.pid_gains`);
    4. back to generalised forces ``(f_yN, f_theta) = Phi^-T F_eta`` and to the drives through
       ``P^-1``, G(43): ``F_1 = f_yN/2 - f_theta/(2L)``, ``F_2 = f_yN/2 + f_theta/(2L)``;
    5. anticipation, G(24): ``f_theta += Me d a_x^d``. In Yuan's coordinates the head
       acceleration enters the theta equation as ``+Me d x_m_ddot`` on the inertia side, so the
       drives must supply ``F_2 - F_1 = Me d a_x / L``, i.e. ``F_1 = -Me d a_x / (2L)``. (With
       García's ``Theta = -theta``, G(22)-(23) give ``F_1 - F_2 = -2 m_h d Y_ddot / L_b``; the
       printed G(24) has the opposite sign, and G(23) prints ``m_b`` for ``m_h``. We follow the
       derivation; a test checks the sign on the plant.)
    6. optional Coulomb compensation ``f_c tanh(v_ref / v_c)`` per drive.

    Parameters
    ----------
    tuning : DecouplingTuning, optional
        Defaults to :meth:`DecouplingTuning.for_machine` at :meth:`reset`.
    """

    name = "decoupling"

    def __init__(self, tuning: DecouplingTuning | None = None):
        if tuning is not None and not isinstance(tuning, DecouplingTuning):
            raise InputError("tuning", tuning, "a DecouplingTuning or None")
        self._tuning_arg = tuning
        self.tuning: DecouplingTuning | None = tuning

    def reset(self, traj: Trajectory, machine: Machine) -> None:
        """Bind the trajectory and machine; zero the integrators.

        Parameters
        ----------
        traj : Trajectory
            The reference (SI units).
        machine : Machine
            Gives the control parameters and the default tuning.
        """
        cp = machine.control_params()
        self.cp = cp
        self.tuning = self._tuning_arg or DecouplingTuning.for_machine(machine)
        self.Ts = float(traj.Ts)
        self.speeds = BackwardDifference(self.Ts)
        self.a_sent = np.zeros(3)
        self.ref = ReferenceSampler(traj, cp.d)
        self.integ = np.zeros(3)  # integrals of the (x, eta1, eta2) position errors [m s, rad s]

    def control(self, fb: Feedback) -> tuple[np.ndarray, dict[str, Any]]:
        """Drive inputs ``(i_x, i_1, i_2)`` [A or N] for step ``fb.k``.

        Parameters
        ----------
        fb : Feedback
            Measurements at step ``fb.k`` (SI units).
        """
        cp, t = self.cp, self.tuning
        if t is None:
            raise RuntimeError("control() called before reset()")
        p_r, v_r, a_r = self.ref.ref(fb.k)
        mt = modal_transform(cp, float(p_r[0]))
        phi12 = mt["phi12"]
        # feedforward (model inversion)
        F_x_ff = cp.Me * a_r[0] + cp.bx * v_r[0]
        F_eta1_ff = mt["m1"] * a_r[1] + mt["c1"] * v_r[1]
        F_eta2_ff = mt["c12"] * v_r[1] if t.full_modal_damping else 0.0
        # feedback on the decoupled errors
        x_dot, v1, v2 = _encoder_speeds(self.speeds, fb, self.a_sent)
        y_dot = 0.5 * (v1 + v2)
        theta_dot = (v2 - v1) / (2.0 * cp.L * math.cos(fb.theta))
        eta1 = fb.y_N - phi12 * fb.theta
        eta1_dot = y_dot - phi12 * theta_dot
        e = np.array([p_r[0] - fb.x_m, p_r[1] - eta1, 0.0 - fb.theta])
        e_dot = np.array([v_r[0] - x_dot, v_r[1] - eta1_dot, 0.0 - theta_dot])
        gains = (t.pid_gains(cp.Me), t.pid_gains(mt["m1"]), t.pid_gains(mt["m2"], mt["k2"]))
        fb_force = np.array([kp * e[i] + ki * self.integ[i] + kd * e_dot[i]
                             for i, (kp, ki, kd) in enumerate(gains)])
        self.integ = self.integ + self.Ts * e
        F_eta1 = F_eta1_ff + fb_force[1]
        F_eta2 = F_eta2_ff + fb_force[2]
        # Phi^-T: generalised forces on (y_N, theta)
        f_yN = F_eta1
        f_th = F_eta2 - phi12 * F_eta1
        if t.anticipation:
            f_th += cp.Me * cp.d * a_r[0]
        F1 = 0.5 * f_yN - f_th / (2.0 * cp.L)
        F2 = 0.5 * f_yN + f_th / (2.0 * cp.L)
        Fx = F_x_ff + fb_force[0]
        if t.coulomb_ff:
            vc = t.coulomb_v_scale
            Fx += cp.coulomb_x * math.tanh(v_r[0] / vc)
            s = math.tanh(v_r[1] / vc)  # both drives follow v_y when theta_ref = 0
            F1 += cp.coulomb_y1 * s
            F2 += cp.coulomb_y2 * s
        info = {"force_x_N": Fx, "force_1_N": F1, "force_2_N": F2, "phi12": phi12,
                "eta1_err_m": e[1], "eta2_err_rad": e[2]}
        # what the forces do to the rigid body (its inertia at the reference head position), for
        # the drives' speed estimate
        M = linearised_matrices(cp, float(p_r[0]))[0]
        xdd, ydd, thdd = np.linalg.solve(M, np.array([Fx, F1 + F2, cp.L * (F2 - F1)]))
        self.a_sent = np.array([xdd, ydd - cp.L * thdd, ydd + cp.L * thdd])
        return np.array([Fx / cp.kx, F1 / cp.ky, F2 / cp.ky]), info

    def observe(self, fb_next: Feedback) -> dict[str, Any]:
        """Nothing to learn after the step.

        Parameters
        ----------
        fb_next : Feedback
            Measurements after the step (unused).
        """
        return {}


# ----------------------------------------------------------------------------------- factory


def make(
    name: str, scenario: Any = None, machine: Machine | None = None
) -> IndependentAxisControl | DecouplingControl:
    """A baseline controller by name.

    Parameters
    ----------
    name : str
        ``"independent"`` or ``"decoupling"``.
    scenario : Scenario, optional
        Unused for now (the tuning follows the machine); accepted so that all controllers are
        built the same way.
    machine : Machine, optional
        Unused at construction; the tuning is chosen from the machine at ``reset``.

    Returns
    -------
    IndependentAxisControl or DecouplingControl

    Raises
    ------
    InputError
        For an unknown name.
    """
    if name == "independent":
        return IndependentAxisControl()
    if name == "decoupling":
        return DecouplingControl()
    raise InputError("controller", name, f"one of {', '.join(BASELINES)}")
