"""The measured state of an axis: velocities rebuilt from encoder readings and the inputs sent.

A machine measures positions only. For a ZOH-discretised mechanical model whose positions ``p``
are all measured, the step ``k-1 -> k`` reads

    p(k) = A_pp p(k-1) + A_pv v(k-1) + g_p(k-1) + r_p(k-1)
    v(k) = A_vp p(k-1) + A_vv v(k-1) + g_v(k-1) + r_v(k-1)

with ``g = Bd u + Bd_known a`` known to the controller (the inputs it sent and the known inputs it
used) and ``r`` the residual the sets are certified for. ``A_pv`` is invertible (about ``Ts I``),
so two readings and the known input give the velocity exactly up to the residual and the reading
errors ``n`` (``|n| <= q/2 + n_bar`` per position):

    v_hat(k-1) = A_pv^-1 (p~(k) - A_pp p~(k-1) - g_p(k-1))
    v_hat(k)   = A_vp p~(k-1) + A_vv v_hat(k-1) + g_v(k-1)

(a deadbeat observer: the velocity is exact after one sample of data). The error of the measured
state ``xi_hat = (p~, v_hat)`` is a fixed linear function of the last reading errors and the last
residual,

    eps(k) = E_n_cur n(k) + E_n_prev n(k-1) + E_r r(k-1),

so the residual of the measured state, which the controller computes and the sets must contain,

    r_hat(k) = xi_hat(k+1) - Ad xi_hat(k) - g(k) = r(k) + eps(k+1) - Ad eps(k)

is ``(I + E_r) r(k) - Ad E_r r(k-1) + E_n_cur n(k+1) + (E_n_prev - Ad E_n_cur) n(k)
- Ad E_n_prev n(k-1)``: two residuals of the bounded force and three reading errors, each entering
through a known matrix. Its support function is exact (docs/theory.md §5.5); no estimation-error
set has to be computed. This is the measured-state realisation of docs/theory.md §10 reduced to the
minimal coordinates: ``(p(k), p(k-1), u(k-1))`` and ``(p~(k), v_hat(k))`` carry the same
information about the future, and the second keeps the sets' dimension.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpc_gantry.errors import InputError
from mpc_gantry.models.lti import AxisModel

__all__ = ["ErrorMaps", "error_maps", "reconstruct_velocity", "velocity_indices"]


def velocity_indices(model: AxisModel) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the position and velocity coordinates of the plant state (``(pos, vel)`` pairs:
    head ``(x_m, x_dot_m)``, beam ``(y_N, y_dot_N, theta, theta_dot)``)."""
    n = model.Ad.shape[0]
    return np.arange(0, n, 2), np.arange(1, n, 2)


@dataclass(frozen=True)
class ErrorMaps:
    """How reading errors and the last residual enter the measured state and its residual.

    All matrices act on scaled plant units (the model's ``plant_scale``); ``n`` vectors have one
    entry per position coordinate.

    Attributes
    ----------
    E_n_cur, E_n_prev : ndarray, shape (n, p)
        ``eps(k)`` per reading error at ``k`` and at ``k - 1``.
    E_r : ndarray, shape (n, n)
        ``eps(k)`` per residual of the step ``k-1 -> k``.
    R_now, R_prev : ndarray, shape (n, n)
        ``r_hat(k)`` per residual of the step ``k -> k+1`` and of the step before.
    N_next, N_now, N_prev : ndarray, shape (n, p)
        ``r_hat(k)`` per reading error at ``k+1``, ``k`` and ``k-1``.
    """

    E_n_cur: np.ndarray
    E_n_prev: np.ndarray
    E_r: np.ndarray
    R_now: np.ndarray
    R_prev: np.ndarray
    N_next: np.ndarray
    N_now: np.ndarray
    N_prev: np.ndarray


def _blocks(model: AxisModel) -> tuple[np.ndarray, ...]:
    pos, vel = velocity_indices(model)
    Ad = model.Ad
    A_pp, A_pv = Ad[np.ix_(pos, pos)], Ad[np.ix_(pos, vel)]
    A_vp, A_vv = Ad[np.ix_(vel, pos)], Ad[np.ix_(vel, vel)]
    return pos, vel, A_pp, A_pv, A_vp, A_vv


def _estimate_maps(model: AxisModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``E_n_cur``, ``E_n_prev``, ``E_r`` of the model that produced the estimate."""
    pos, vel, A_pp, A_pv, A_vp, A_vv = _blocks(model)
    n, p = model.Ad.shape[0], pos.size
    if abs(np.linalg.det(A_pv)) < 1e-300 or np.linalg.cond(A_pv) > 1e12:
        raise InputError("model.Ad", "position-velocity block",
                         "an invertible block (every velocity must move a measured position)")
    G = A_vv @ np.linalg.inv(A_pv)
    E_n_cur = np.zeros((n, p))
    E_n_cur[pos] = np.eye(p)
    E_n_cur[vel] = G
    E_n_prev = np.zeros((n, p))
    E_n_prev[vel] = A_vp - G @ A_pp
    E_r = np.zeros((n, n))
    E_r[np.ix_(vel, pos)] = G
    E_r[np.ix_(vel, vel)] = -np.eye(vel.size)
    return E_n_cur, E_n_prev, E_r


def error_maps(model: AxisModel, previous: AxisModel | None = None) -> ErrorMaps:
    """The maps of the measured state's error and residual for the step ``k -> k+1`` of ``model``.

    Parameters
    ----------
    model : AxisModel
        The model of the step ``k -> k+1`` (it rebuilds ``v_hat(k+1)`` too).
    previous : AxisModel, optional
        The model of the step ``k-1 -> k``, which rebuilt ``v_hat(k)`` (another segment's model
        after a switch); ``model`` by default.

    Returns
    -------
    ErrorMaps
    """
    prev = model if previous is None else previous
    Ec, Ep, Er = _estimate_maps(model)
    Ec0, Ep0, Er0 = _estimate_maps(prev)
    Ad = model.Ad
    n = Ad.shape[0]
    return ErrorMaps(
        E_n_cur=Ec0,
        E_n_prev=Ep0,
        E_r=Er0,
        R_now=np.eye(n) + Er,
        R_prev=-Ad @ Er0,
        N_next=Ec,
        N_now=Ep - Ad @ Ec0,
        N_prev=-Ad @ Ep0,
    )


def reconstruct_velocity(
    model: AxisModel, p_prev: np.ndarray, p_now: np.ndarray, g_prev: np.ndarray
) -> np.ndarray:
    """Velocities at ``k`` from the readings at ``k-1`` and ``k`` and the known input of the step.

    Parameters
    ----------
    model : AxisModel
        The model of the step ``k-1 -> k``.
    p_prev, p_now : ndarray, shape (p,)
        Measured positions at ``k-1`` and ``k`` (scaled units: um, urad).
    g_prev : ndarray, shape (n,)
        ``Bd u(k-1) + Bd_known a(k-1)`` (scaled plant units).

    Returns
    -------
    ndarray, shape (p,)
        ``v_hat(k)`` (scaled units: mm/s, mrad/s).
    """
    pos, vel, A_pp, A_pv, A_vp, A_vv = _blocks(model)
    v_prev = np.linalg.solve(A_pv, np.asarray(p_now, float) - A_pp @ p_prev - g_prev[pos])
    out: np.ndarray = A_vp @ p_prev + A_vv @ v_prev + g_prev[vel]
    return out
