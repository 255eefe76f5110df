"""Closed-loop simulation: a controller, a reference trajectory and the high-fidelity plant.

The loop is the same for every controller (the bounded-error MPC and the baselines), so that the
comparison is on the same plant, path and options. Per step it logs the true state, the commanded
and applied inputs, the tool point from the exact kinematics, the tracking errors, the exact contour
error (distance to the path, not to the time-stamped reference point), and whatever the controller
reports (set membership, residual utilisation, segment, solve times and statuses).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mpc_gantry.control.interface import Controller, Feedback

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mpc_gantry.machine.parameters import Machine
    from mpc_gantry.motion.reference import Trajectory

__all__ = ["SimulationResult", "feedback_from", "initial_state", "simulate"]


@dataclass
class SimulationResult:
    """Logged closed-loop run (SI units unless a name says otherwise).

    Attributes
    ----------
    controller : str
    t : ndarray (K+1,)
        Time [s].
    q, qd : ndarray (K+1, 3)
        True ``(x_m, y_N, theta)`` [m, m, rad] and rates.
    u_cmd, u_applied : ndarray (K, 3)
        Commanded and applied ``(i_x, i_1, i_2)`` [A].
    p_ref : ndarray (K+1, 2)
        Reference tool point [m].
    tool : ndarray (K+1, 2)
        True tool point from the exact kinematics [m].
    e_x, e_y : ndarray (K+1,)
        Tracking errors ``x^d - x_e``, ``y^d - y_e`` [m].
    contour : ndarray (K+1,)
        Exact distance of the tool point to the path [m].
    log : dict of ndarray
        Per-step controller reports (e.g. ``in_set_x``, ``util_x``, ``solve_time_x``).
    events : list of str
        Recovery activations, solver failures, set exits, with their step.
    """

    controller: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u_cmd: np.ndarray
    u_applied: np.ndarray
    p_ref: np.ndarray
    tool: np.ndarray
    e_x: np.ndarray
    e_y: np.ndarray
    contour: np.ndarray
    log: dict[str, Any] = field(default_factory=dict)
    events: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        """Worst-case figures of the run."""
        out = {
            "max_abs_ex_m": float(np.max(np.abs(self.e_x))),
            "max_abs_ey_m": float(np.max(np.abs(self.e_y))),
            "max_contour_error_m": float(np.max(self.contour)),
            "max_abs_theta_rad": float(np.max(np.abs(self.q[:, 2]))),
            "max_abs_current_A": float(np.max(np.abs(self.u_applied))),
            "sync_error_max_m": float(np.max(np.abs(self.sync_error()))),
        }
        return out

    def sync_error(self) -> np.ndarray:
        """Drive synchronisation error ``y_2 - y_1 = 2 L sin(theta)`` per unit ``L`` [m/m]:
        returned as ``2 sin(theta)`` so callers multiply by ``L``."""
        return 2.0 * np.sin(self.q[:, 2])

    def plot(self, path: str | None = None) -> Figure:
        """Tracking and contour errors over time (matplotlib figure).

        Parameters
        ----------
        path : str, optional
            Also save the figure there.
        """
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        ax[0].plot(self.t, self.e_x * 1e3)
        ax[0].set_ylabel("e_x [mm]")
        ax[1].plot(self.t, self.e_y * 1e3)
        ax[1].set_ylabel("e_y [mm]")
        ax[2].plot(self.t, self.contour * 1e3)
        ax[2].set_ylabel("contour [mm]")
        ax[2].set_xlabel("t [s]")
        fig.tight_layout()
        if path:
            fig.savefig(path)
        return fig


def feedback_from(meas: Any, k: int, L: float) -> Feedback:
    """Build the controller's feedback from a plant measurement: encoder readings only.

    Parameters
    ----------
    meas : Measurement
        Encoder readings ``x_m``, ``y_1``, ``y_2`` [m].
    k : int
        Sample index.
    L : float
        Half distance between the drives [m] (the beam angle is ``asin((y_2 - y_1) / 2L)``).

    Returns
    -------
    Feedback
    """
    y1, y2 = float(meas.y_1), float(meas.y_2)
    s = max(-1.0, min(1.0, (y2 - y1) / (2.0 * L)))
    return Feedback(
        k=k,
        x_m=float(meas.x_m),
        y_N=0.5 * (y1 + y2),
        theta=math.asin(s),
        y_1=y1,
        y_2=y2,
    )


def _reading_error(meas: Any) -> float:
    """Largest ``|read - true|`` over the three encoders of one measurement [m] (NaN stays NaN:
    a broken reading must not look small)."""
    err = [abs(meas.x_m - meas.x_m_true), abs(meas.y_1 - meas.y_1_true),
           abs(meas.y_2 - meas.y_2_true)]
    return float(np.max(err)) if np.all(np.isfinite(err)) else float("nan")


def initial_state(traj: Trajectory, d: float) -> np.ndarray:
    """Plant at rest with the tool point on the first reference sample: ``(x_m, y_N, theta)``.

    Parameters
    ----------
    traj : Trajectory
    d : float
        Head offset from the beam centre line [m] (``y_N = y + d`` for the tool point ``y``).

    Returns
    -------
    ndarray (3,)
        Positions [m, m, rad].
    """
    x0, y0 = traj.p[0]
    return np.array([x0, y0 + d, 0.0])


def simulate(
    plant: Any,
    controller: Controller,
    traj: Trajectory,
    machine: Machine,
    progress: Callable[[int, int], None] | None = None,
) -> SimulationResult:
    """Run ``controller`` on ``plant`` along ``traj``.

    Parameters
    ----------
    plant : GantryPlant
        High-fidelity plant (its options set quantisation, noise, delay, saturation), or a
        wrapper with its interface (a campaign's measurement guard).
    controller : Controller
    traj : Trajectory
        Reference trajectory sampled at the plant's ``Ts``.
    machine : Machine
    progress : callable, optional
        Called as ``progress(k, K)`` every few hundred steps.

    Returns
    -------
    SimulationResult
    """
    cp = machine.control_params()
    K = traj.p.shape[0] - 1
    plant.reset(initial_state(traj, cp.d), np.zeros(3))
    controller.reset(traj, machine)
    q = np.zeros((K + 1, 3))
    qd = np.zeros((K + 1, 3))
    u_cmd = np.zeros((K, 3))
    u_app = np.zeros((K, 3))
    tool = np.zeros((K + 1, 2))
    logs: dict[str, list[Any]] = {}
    events: list[str] = []
    meas = plant.measure()
    # The measurement error of every reading (quantisation plus noise), which the certificate
    # bounds by q/2 + n_bar: logged so that a run can be judged against the declared bound.
    meas_err = np.zeros(K + 1)
    meas_err[0] = _reading_error(meas)
    fb = feedback_from(meas, 0, cp.L)
    q[0], qd[0] = plant.q, plant.qd
    tool[0] = plant.end_effector()
    for k in range(K):
        u, info = controller.control(fb)
        u = np.asarray(u, float)
        u_cmd[k] = u
        meas = plant.step(u)
        meas_err[k + 1] = _reading_error(meas)
        u_app[k] = plant.applied_input()
        q[k + 1], qd[k + 1] = plant.q, plant.qd
        tool[k + 1] = plant.end_effector()
        fb = feedback_from(meas, k + 1, cp.L)
        post = controller.observe(fb)
        # both reports may carry events: merge them, never let one dict overwrite the other's
        events.extend(info.get("events", ()))
        events.extend(post.get("events", ()))
        for part in (info, post):
            for key, val in part.items():
                if key != "events":
                    logs.setdefault(key, []).append(val)
        if progress is not None and (k % 500 == 0 or k == K - 1):
            progress(k + 1, K)
    # the errors against the reference the controller tracks: the trajectory's, or (a
    # controller for a fractional delay) the one it tracks late on the path's chords
    p_ref = np.asarray(getattr(controller, "tracked_reference", traj.p), float)
    e_x = p_ref[:, 0] - tool[:, 0]
    e_y = p_ref[:, 1] - tool[:, 1]
    contour = np.asarray(traj.path.distance(tool), float)
    log: dict[str, Any] = {"reading_error_m": meas_err}
    for key, vals in logs.items():
        try:
            log[key] = np.asarray(vals)
        except (ValueError, TypeError):
            log[key] = vals
    return SimulationResult(
        controller=getattr(controller, "name", type(controller).__name__),
        t=np.asarray(traj.t, float),
        q=q,
        qd=qd,
        u_cmd=u_cmd,
        u_applied=u_app,
        p_ref=p_ref,
        tool=tool,
        e_x=e_x,
        e_y=e_y,
        contour=contour,
        log=log,
        events=events,
    )
