"""The interface between a controller and the closed loop: what a controller may read each step
(:class:`Feedback`) and what it must provide (:class:`Controller`).

It lives in the control layer so that controllers (the MPC and the baselines) do not import the
workflow layer that runs them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ["Controller", "Feedback"]


@dataclass(frozen=True)
class Feedback:
    """What a controller may use at step ``k`` (SI units).

    Attributes
    ----------
    k : int
        Sample index.
    x_m, y_N, theta : float
        Head position [m], beam position [m] and beam angle [rad] from the encoders
        (``y_N = (y_1 + y_2)/2``, ``theta = asin((y_2 - y_1) / 2L)``), quantised/noisy as the plant
        options say.
    x_dot_m, y_dot_N, theta_dot : float
        Velocities [m/s], [rad/s]. The plant's true velocities: the simulation assumes the drives'
        velocity estimates are exact (a stated limitation, see docs/certification.md).
    y_1, y_2 : float
        Raw drive encoder positions [m].
    """

    k: int
    x_m: float
    y_N: float
    theta: float
    x_dot_m: float
    y_dot_N: float
    theta_dot: float
    y_1: float
    y_2: float


class Controller(Protocol):
    """Anything that maps feedback and the reference to inputs ``(i_x, i_1, i_2)``."""

    name: str

    def reset(self, traj, machine) -> None: ...

    def control(self, fb: Feedback) -> tuple[np.ndarray, dict]: ...

    def observe(self, fb_next: Feedback) -> dict: ...
