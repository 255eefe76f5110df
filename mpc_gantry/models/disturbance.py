"""Disturbance sets for the per-axis models.

The certified disturbance is the one-step residual ``r = xi+ - Ad xi - Bd u - Bd_known a`` of the
discrete plant part. A continuous disturbance ``w_c(t)`` that stays in a box during the sample,
but is otherwise arbitrary (it need not be constant over the sample), produces

    r = int_0^T expm(Ac (T - s)) Bc_w w_c(s) ds,

a convex set whose support function in direction ``c`` is exact and closed-form in ``w_c``:

    h(c) = sum_j wbar_j int_0^T |c' S^-1 expm(Ac tau) b_j| d tau.

The residual set is outer-approximated by a polytope with one facet per direction (sound: every
halfspace ``c' r <= h(c)`` contains the set). Using the ZOH image ``Ed W`` (a constant disturbance)
instead would be optimistic: a disturbance that reverses sign within the sample moves the position
by up to ``wbar T^2 / 4`` with zero net velocity change, which ``Ed W`` excludes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from mpc_gantry.errors import InputError
from mpc_gantry.models.lti import AxisModel
from mpc_gantry.models.measured_state import error_maps, velocity_indices

__all__ = [
    "QUAD_INFLATION",
    "ResidualSet",
    "force_support",
    "kernel",
    "measured_residual_set",
    "measurement_extra",
    "residual_set",
    "velocity_error_bound",
]

#: Relative inflation of the numerically integrated support function (midpoint rule on a
#: 400-cell grid of a smooth integrand has relative error far below this).
QUAD_INFLATION = 1e-3


@dataclass(frozen=True)
class ResidualSet:
    """A polytopic outer approximation of the one-step residual set, in scaled plant units.

    Attributes
    ----------
    W_A, W_b : ndarray
        ``{r : W_A r <= W_b}``.
    w_box : ndarray
        Half-widths of the continuous disturbance box it came from (SI units of ``Bc_w``'s input).
    extra : ndarray
        Half-widths added directly to the residual (scaled units): quantisation and other
        per-sample terms that are not continuous forces.
    names, units : tuple of str
        Coordinates of the set (the plant residual's, or the measured position residual's).
    lift : ndarray or None
        When the residual lies in a subspace, ``r = lift @ delta`` with ``delta`` the set's
        coordinates (the measured state's residual: velocities follow from positions, docs/theory.md
        §5.5); ``None`` when the set is in the full plant residual.
    coords : tuple of int
        The plant residual coordinates that are ``delta`` (all of them when ``lift`` is None).
    """

    W_A: np.ndarray
    W_b: np.ndarray
    w_box: np.ndarray
    extra: np.ndarray
    names: tuple[str, ...]
    units: tuple[str, ...]
    lift: np.ndarray | None = None
    coords: tuple[int, ...] = ()

    @property
    def lift_matrix(self) -> np.ndarray:
        """``lift``, or the identity when the set is in the full plant residual."""
        if self.lift is None:
            return np.eye(self.W_A.shape[1])
        return self.lift

    def in_coordinates(self, r: np.ndarray) -> np.ndarray:
        """The set's coordinates of plant residuals ``r`` (rows)."""
        r = np.atleast_2d(np.asarray(r, float))
        if self.lift is None:
            return r
        out: np.ndarray = r[:, list(self.coords)]
        return out

    def utilisation(self, r: np.ndarray) -> float:
        """Worst facet utilisation of a plant residual ``r`` (or rows): ``max(W_A r / W_b)``.

        A value above 1 means the residual left the set the guarantee was computed for.
        """
        d = self.in_coordinates(r)
        return float(np.max((d @ self.W_A.T) / self.W_b))

    def half_widths(self) -> np.ndarray:
        """Box hull half-widths along each residual coordinate (scaled)."""
        out = np.zeros(self.W_A.shape[1])
        for i in range(out.size):
            e = np.zeros(out.size)
            e[i] = 1.0
            # rows that are exactly +-e_i exist by construction
            hit = np.all(np.isclose(self.W_A, e), axis=1)
            out[i] = float(self.W_b[hit].min())
        return out


#: Kernels by model content: a bank's W, contract margins and speed errors evaluate the same
#: model's kernel many times (one per pair of segment models).
_KERNELS: dict[bytes, np.ndarray] = {}


def kernel(model: AxisModel, n_cells: int = 400) -> np.ndarray:
    """``S^-1 expm(Ac tau) Bc_w`` at cell midpoints, shape (n_cells, n, q), scaled units."""
    key = b"".join(np.ascontiguousarray(a, dtype=float).tobytes() for a in (
        np.array([model.Ts, float(n_cells)]), model.Ac, model.Bc_w, model.plant_scale))
    key += repr((model.Ac.shape, model.Bc_w.shape)).encode()
    hit = _KERNELS.get(key)
    if hit is None:
        if len(_KERNELS) > 256:
            _KERNELS.clear()
        hit = _KERNELS[key] = _compute_kernel(model, n_cells)
    return hit


def _compute_kernel(model: AxisModel, n_cells: int) -> np.ndarray:
    T = model.Ts
    tau = (np.arange(n_cells) + 0.5) * (T / n_cells)
    S_inv = np.diag(1.0 / model.plant_scale)
    dA = expm(model.Ac * (T / n_cells))
    E0 = expm(model.Ac * tau[0])
    out = np.empty((n_cells, model.Ac.shape[0], model.Bc_w.shape[1]))
    E = E0
    for k in range(n_cells):
        out[k] = S_inv @ E @ model.Bc_w
        E = E @ dA
    kern: np.ndarray = out * (T / n_cells)
    return kern


def _directions(n: int, scale: np.ndarray) -> np.ndarray:
    """Facet directions in the frame normalised by each coordinate's extent.

    The residual coordinates come in (position, velocity) pairs, strongly correlated within a
    pair. Directions are taken in each pair's plane (16 per plane), so that the polytope is the
    product of one polygon per pair: a sound outer approximation with few, well-conditioned facets
    and vertices (cross-pair correlation, which is weak, is given away).
    """
    ang = np.linspace(0, 2 * np.pi, 16 if n > 2 else 48, endpoint=False)
    circle = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    circle[np.abs(circle) < 1e-12] = 0.0  # exact axis directions
    rows = []
    for p0 in range(0, n - 1, 2):
        D = np.zeros((circle.shape[0], n))
        D[:, p0], D[:, p0 + 1] = circle[:, 0], circle[:, 1]
        rows.append(D)
    D = np.vstack(rows) / scale
    unit: np.ndarray = D / np.linalg.norm(D, axis=1, keepdims=True)
    return unit


def residual_set(
    model: AxisModel,
    w_box: np.ndarray,
    extra: np.ndarray | None = None,
    n_cells: int = 400,
) -> ResidualSet:
    """Polytopic outer approximation of the residual set of ``model`` for a disturbance box.

    Parameters
    ----------
    model : AxisModel
        The axis model (its continuous plant part is used).
    w_box : array_like, shape (q,)
        Half-widths of the continuous disturbance: head ``[m/s^2]``, beam ``(F_d1 [N],
        F_d2 [N m])``.
    extra : array_like, shape (n_plant,), optional
        Half-widths added to the residual directly (scaled units), e.g. the encoder step.
    n_cells : int
        Quadrature cells over the sample.

    Returns
    -------
    ResidualSet
    """
    w_box = np.asarray(w_box, float)
    q = model.Bc_w.shape[1]
    if w_box.shape != (q,) or not np.all(np.isfinite(w_box)) or np.any(w_box < 0):
        raise InputError("w_box", w_box.tolist(), f"{q} finite non-negative half-widths")
    n = model.Ac.shape[0]
    extra = np.zeros(n) if extra is None else np.asarray(extra, float)
    if extra.shape != (n,) or np.any(extra < 0) or not np.all(np.isfinite(extra)):
        raise InputError("extra", extra.tolist(), f"{n} finite non-negative half-widths")
    Kern = kernel(model, n_cells)  # (cells, n, q)

    def support(D: np.ndarray) -> np.ndarray:
        g = np.einsum("dn,knq->dkq", D, Kern)  # (dirs, cells, q)
        h = np.abs(g).sum(axis=1) @ w_box
        out: np.ndarray = h * (1.0 + QUAD_INFLATION) + np.abs(D) @ extra
        return out

    h_axes = support(np.eye(n))
    scale = np.where(h_axes > 0, h_axes, 1.0)
    D = _directions(n, scale)
    h = support(D)
    if np.any(h <= 0):
        # A zero-width direction (no disturbance at all): keep the set full-dimensional with a
        # tiny floor so that downstream polytopes stay bounded and well-posed.
        h = np.maximum(h, 1e-12)
    return ResidualSet(
        W_A=D,
        W_b=h,
        w_box=w_box,
        extra=extra,
        names=model.residual_names,
        units=model.residual_units,
    )


def measurement_extra(model: AxisModel, e_plant: np.ndarray) -> np.ndarray:
    """Residual half-widths added by measurement error, exactly propagated through ``Ad``.

    The sets hold the *measured* plant state ``xi_m = xi + e`` with ``|e_i| <= e_plant_i``
    (positions from encoders; zero where a coordinate is not measured with error). The residual
    computed from measured states is ``r_m = r + e(k+1) - Ad e(k)``, so each coordinate of it
    carries at most ``e_plant + |Ad| e_plant`` on top of the true residual (docs/theory.md §5):
    the rounding of the beam angle reaches the angular rate through the stiffness entry of
    ``Ad``, which a per-coordinate ``2 e`` would miss.

    Parameters
    ----------
    model : AxisModel
        The axis model (its discrete plant matrix ``Ad``, scaled units).
    e_plant : array_like, shape (n_plant,)
        Measurement-error bound of each plant coordinate, in the model's scaled units.

    Returns
    -------
    ndarray, shape (n_plant,)
        Half-widths to pass as ``extra`` to :func:`residual_set`.
    """
    e = np.asarray(e_plant, float)
    n = model.Ad.shape[0]
    if e.shape != (n,) or np.any(e < 0) or not np.all(np.isfinite(e)):
        raise InputError("e_plant", e.tolist(), f"{n} finite non-negative half-widths")
    return e + np.abs(model.Ad) @ e


def _check_inputs(model: AxisModel, w_box: np.ndarray, e_pos: np.ndarray) -> None:
    q = model.Bc_w.shape[1]
    if w_box.shape != (q,) or not np.all(np.isfinite(w_box)) or np.any(w_box < 0):
        raise InputError("w_box", w_box.tolist(), f"{q} finite non-negative half-widths")
    p = velocity_indices(model)[0].size
    if e_pos.shape != (p,) or np.any(e_pos < 0) or not np.all(np.isfinite(e_pos)):
        raise InputError("e_pos", e_pos.tolist(), f"{p} finite non-negative half-widths")


def force_support(Kern: np.ndarray, D: np.ndarray, w_box: np.ndarray) -> np.ndarray:
    """Exact support of the one-sample residual of the force box in the directions ``D``."""
    g = np.einsum("dn,knq->dkq", D, Kern)
    out: np.ndarray = (np.abs(g).sum(axis=1) @ w_box) * (1.0 + QUAD_INFLATION)
    return out


def measured_residual_set(
    model: AxisModel,
    w_box: np.ndarray,
    e_pos: np.ndarray,
    previous: tuple[AxisModel, ...] = (),
    n_cells: int = 400,
) -> ResidualSet:
    """Outer approximation of the residual of the *measured* state (encoders only).

    The controller knows positions to ``e_pos`` and rebuilds velocities from two readings and the
    inputs it sent (:mod:`mpc_gantry.models.measured_state`). Its residual is
    ``R_now r(k) + R_prev r(k-1) + N_next n(k+1) + N_now n(k) + N_prev n(k-1)``, with ``r`` the
    intra-sample images of the force box and ``|n| <= e_pos``. Whatever the readings, its velocity
    part is ``A_vv A_pv^-1`` times its position part (the rebuilt velocity moves with the rebuilt
    position), so the set lives in the positions: ``r = lift @ delta``, ``delta`` the position
    residual, a polytope of dimension 1 (head) or 2 (beam) whose support is the sum of the parts'
    supports, exact for each (docs/theory.md §5.5). After a segment switch the previous estimate
    came from another model: the support is the largest over ``previous``.

    Parameters
    ----------
    model : AxisModel
        The model of the step.
    w_box : array_like, shape (q,)
        Half-widths of the continuous disturbance: head ``[m/s^2]``, beam ``(F_d1 [N],
        F_d2 [N m])``.
    e_pos : array_like, shape (p,)
        Bound on the reading error of each measured position (scaled: um, urad).
    previous : tuple of AxisModel
        Models that may have produced the previous velocity estimate (``model`` is always one).
    n_cells : int
        Quadrature cells over the sample.

    Returns
    -------
    ResidualSet
        In the position residual ``delta``; ``extra`` holds the reading errors' share of its box
        hull (scaled).
    """
    w_box = np.asarray(w_box, float)
    e = np.asarray(e_pos, float)
    _check_inputs(model, w_box, e)
    n = model.Ac.shape[0]
    pos, vel = velocity_indices(model)
    p = pos.size
    lift = np.zeros((n, p))
    lift[pos] = np.eye(p)
    A_pv, A_vv = model.Ad[np.ix_(pos, vel)], model.Ad[np.ix_(vel, vel)]
    lift[vel] = A_vv @ np.linalg.inv(A_pv)
    prevs = (model,) + tuple(m for m in previous if m is not model)
    kern_now = kernel(model, n_cells)
    parts = [(error_maps(model, pm), kernel(pm, n_cells)) for pm in prevs]
    base = parts[0][0]  # prevs[0] is the model itself; the k+1 maps do not depend on the previous

    def support(Dp: np.ndarray, with_forces: bool = True) -> np.ndarray:
        D = np.zeros((Dp.shape[0], n))
        D[:, pos] = Dp  # a direction on the position residual
        now = np.abs(D @ base.N_next) @ e
        if with_forces:
            now = now + force_support(kern_now, D @ base.R_now, w_box)
        worst = np.full(D.shape[0], -np.inf)
        for maps, kern_prev in parts:
            h = np.abs(D @ maps.N_now) @ e + np.abs(D @ maps.N_prev) @ e
            if with_forces:
                h = h + force_support(kern_prev, D @ maps.R_prev, w_box)
            worst = np.maximum(worst, h)
        out: np.ndarray = now + worst
        return out

    if p == 1:
        D = np.array([[1.0], [-1.0]])
    else:
        h_axes = support(np.eye(p))
        D = _directions(p, np.where(h_axes > 0, h_axes, 1.0))
    h = np.maximum(support(D), 1e-12)
    return ResidualSet(
        W_A=D,
        W_b=h,
        w_box=w_box,
        extra=support(np.eye(p), with_forces=False),
        names=tuple(model.residual_names[i] for i in pos),
        units=tuple(model.residual_units[i] for i in pos),
        lift=lift,
        coords=tuple(int(i) for i in pos),
    )


def velocity_error_bound(
    model: AxisModel, w_box: np.ndarray, e_pos: np.ndarray, n_cells: int = 400
) -> np.ndarray:
    """Bound on ``|v_hat - v|`` per velocity coordinate of the measured state (scaled units).

    ``eps(k) = E_n_cur n(k) + E_n_prev n(k-1) + E_r r(k-1)`` (:func:`~mpc_gantry.models.
    measured_state.error_maps`); its velocity rows are bounded exactly by their supports.

    Parameters
    ----------
    model : AxisModel
        The model that rebuilt the velocity.
    w_box : array_like, shape (q,)
        Continuous disturbance half-widths (as for :func:`measured_residual_set`).
    e_pos : array_like, shape (p,)
        Reading-error bounds of the positions (scaled).
    n_cells : int
        Quadrature cells over the sample.

    Returns
    -------
    ndarray, shape (p,)
        mm/s (and mrad/s for an angle).
    """
    w_box = np.asarray(w_box, float)
    e = np.asarray(e_pos, float)
    _check_inputs(model, w_box, e)
    maps = error_maps(model)
    vel = velocity_indices(model)[1]
    D = np.eye(model.Ac.shape[0])[vel]
    kern = kernel(model, n_cells)
    out: np.ndarray = (np.abs(D @ maps.E_n_cur) @ e + np.abs(D @ maps.E_n_prev) @ e
                       + force_support(kern, D @ maps.E_r, w_box))
    return out
