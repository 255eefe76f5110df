"""Velocities from encoder readings: what a controller does with the positions it is given.

Two estimators, for two kinds of controller:

- :class:`DeadbeatVelocity` rebuilds an axis' velocities from its last two readings and the known
  input of the step, through the axis' own discrete model (:mod:`mpc_gantry.models.
  measured_state`). Its error is a fixed linear function of the reading errors and the last
  residual, which the bounded-error MPC's W contains exactly (docs/theory.md §5.5).
- :class:`BackwardDifference` is what an industrial drive does without a full model: the encoder
  increment over one sample, which lags by half a sample, corrected by half the velocity change
  the drive's last force commanded (``a T / 2``, with the drive's mass estimate). On a rigid
  mass this is exact. The baselines use it.

Both start from rest: before the second reading there is no increment, and the machine is at
standstill when a run starts (a stated assumption of the certificate, docs/certification.md).
"""

from __future__ import annotations

import numpy as np

from mpc_gantry.models.lti import AxisModel
from mpc_gantry.models.measured_state import reconstruct_velocity, velocity_indices

__all__ = ["BackwardDifference", "DeadbeatVelocity"]


class DeadbeatVelocity:
    """The measured state of one axis in scaled plant units: read positions, rebuilt velocities.

    Call :meth:`start` with the first reading, then :meth:`advance` after every step with the
    model of that step, the new reading and the known input ``Bd u + Bd_known a`` it applied.
    """

    def __init__(self) -> None:
        self._xi: np.ndarray | None = None

    @property
    def state(self) -> np.ndarray:
        """The current measured plant state (positions read, velocities rebuilt), scaled."""
        if self._xi is None:
            raise RuntimeError("DeadbeatVelocity used before start()")
        return self._xi.copy()

    def start(self, model: AxisModel, p: np.ndarray) -> np.ndarray:
        """Begin at rest at the reading ``p`` (scaled positions); returns the measured state.

        Parameters
        ----------
        model : AxisModel
            Any model of the axis (it fixes the coordinate order).
        p : ndarray, shape (p,)
            Positions as read (um, urad).
        """
        pos, _ = velocity_indices(model)
        xi = np.zeros(model.Ad.shape[0])
        xi[pos] = p
        self._xi = xi
        return self.state

    def advance(self, model: AxisModel, p: np.ndarray, g: np.ndarray) -> np.ndarray:
        """The measured state after a step of ``model`` that applied the known input ``g``.

        Parameters
        ----------
        model : AxisModel
            The model of the step just taken.
        p : ndarray, shape (p,)
            The new reading (scaled).
        g : ndarray, shape (n,)
            ``Bd u + Bd_known a`` of the step (scaled).
        """
        pos, vel = velocity_indices(model)
        prev = self.state
        xi = np.zeros_like(prev)
        xi[pos] = p
        xi[vel] = reconstruct_velocity(model, prev[pos], np.asarray(p, float), g)
        self._xi = xi
        return self.state


class BackwardDifference:
    """Speeds of several encoders from their increment over one sample and the commanded
    acceleration: ``(p(k) - p(k-1)) / Ts + a(k-1) Ts / 2``.

    Parameters
    ----------
    Ts : float
        Sampling period [s].
    """

    def __init__(self, Ts: float) -> None:
        self.Ts = float(Ts)
        self._prev: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the last reading (the next one starts at rest)."""
        self._prev = None

    def update(self, p: np.ndarray, a_prev: np.ndarray | None = None) -> np.ndarray:
        """Speeds at the reading ``p``; zero at the first reading (at rest).

        Parameters
        ----------
        p : ndarray
            Positions as read [m] (or [rad]).
        a_prev : ndarray, optional
            Accelerations the last commanded forces give [m/s^2] (force over the drive's mass
            estimate); omitted, the plain increment.
        """
        p = np.asarray(p, float)
        if self._prev is None:
            v = np.zeros_like(p)
        else:
            v = (p - self._prev) / self.Ts
            if a_prev is not None:
                v = v + 0.5 * self.Ts * np.asarray(a_prev, float)
        self._prev = p.copy()
        return v
