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

__all__ = ["QUAD_INFLATION", "ResidualSet", "measurement_extra", "residual_set"]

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
        Residual coordinates.
    """

    W_A: np.ndarray
    W_b: np.ndarray
    w_box: np.ndarray
    extra: np.ndarray
    names: tuple[str, ...]
    units: tuple[str, ...]

    def utilisation(self, r: np.ndarray) -> float:
        """Worst facet utilisation of a residual ``r`` (or rows of residuals): ``max(W_A r / W_b)``.

        A value above 1 means the residual left the set the guarantee was computed for.
        """
        r = np.atleast_2d(r)
        return float(np.max((r @ self.W_A.T) / self.W_b))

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


def _kernel(model: AxisModel, n_cells: int) -> np.ndarray:
    """``S^-1 expm(Ac tau) Bc_w`` at cell midpoints, shape (n_cells, n, q), scaled units."""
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
    Kern = _kernel(model, n_cells)  # (cells, n, q)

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
