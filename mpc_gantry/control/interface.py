"""The interface between a controller and the closed loop: what a controller may read each step
(:class:`Feedback`) and what it must provide (:class:`Controller`).

It lives in the control layer so that controllers (the MPC and the baselines) do not import the
workflow layer that runs them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from mpc_gantry.machine.parameters import Machine
from mpc_gantry.motion.reference import Trajectory

__all__ = ["Controller", "Feedback"]


@dataclass(frozen=True)
class Feedback:
    """What a controller may use at step ``k`` (SI units): the encoder readings, nothing else.

    A machine measures positions only; a controller rebuilds velocities itself, from these
    readings and the inputs it sent (:mod:`mpc_gantry.control.estimation`). The plant's state
    never reaches a controller (``tests/test_encoders_only.py``).

    Attributes
    ----------
    k : int
        Sample index.
    x_m, y_N, theta : float
        Head position [m], beam position [m] and beam angle [rad] from the encoders
        (``y_N = (y_1 + y_2)/2``, ``theta = asin((y_2 - y_1) / 2L)``), quantised/noisy as the plant
        options say.
    y_1, y_2 : float
        Raw drive encoder positions [m].
    """

    k: int
    x_m: float
    y_N: float
    theta: float
    y_1: float
    y_2: float


class Controller(Protocol):
    """Anything that maps feedback and the reference to inputs ``(i_x, i_1, i_2)``."""

    name: str

    def reset(self, traj: Trajectory, machine: Machine) -> None:
        """Bind the reference and the machine before a run; forget any state.

        Parameters
        ----------
        traj : Trajectory
            The reference the run will follow.
        machine : Machine
            The machine being controlled.
        """
        ...

    def control(self, fb: Feedback) -> tuple[np.ndarray, dict[str, Any]]:
        """Inputs ``(i_x, i_1, i_2)`` for step ``fb.k`` and a dict of what happened.

        Parameters
        ----------
        fb : Feedback
            What the drives measured at step k.
        """
        ...

    def observe(self, fb_next: Feedback) -> dict[str, Any]:
        """What the controller learns from the measurements after the step.

        Parameters
        ----------
        fb_next : Feedback
            The measurement at step k + 1, after the input was applied.
        """
        ...
