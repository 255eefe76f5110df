"""Exact input-space geometry of the safety filter: axis-aligned bounds, intervals (one input),
polygon clipping and Euclidean projection (two inputs).

Everything here is closed form or finite enumeration in plain float arithmetic; no iterative
solver is involved, so the step-1 guarantee (docs/theory.md §8) does not depend on a solver's
accuracy.

This module stays independent of :mod:`invariant_sets` on purpose, as its verifier does: it is the
run-time half of the guarantee, so a defect in the set algorithms must not be able to hide in the
check that every applied input passes. It is also the one box detection of the control layer:
:func:`axis_box` serves the disturbance tightening, the input set's bounding box and the MPC's
choice between input bounds and input rows, so the QP and the exact check read ``U`` the same way.
(:meth:`invariant_sets.Polytope.as_box` answers a narrower question: exactly ``2 n`` renormalised
rows, one per side, no redundant or one-sided rows.)
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Projector2D",
    "axis_box",
    "clip_polygon",
    "interval",
    "project_onto_halfplanes_2d",
    "project_onto_polygon",
]

FloatArray: TypeAlias = NDArray[np.float64]


def axis_box(A: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray] | None:
    """Per-coordinate bounds of ``{x : A x <= b}`` when every row has exactly one nonzero.

    Parameters
    ----------
    A : array_like, shape (k, n)
        Row normals (any scaling, finite).
    b : array_like, shape (k,)
        Right-hand sides, in the units of ``A x``.

    Returns
    -------
    (lo, hi) : tuple of ndarray, shape (n,), or None
        The tightest bounds the rows give per coordinate, in the units of ``x``; a side no row
        bounds is infinite, and ``lo > hi`` means the set is empty (callers decide what they
        accept). None when some row has zero or several nonzero entries. No rows give the
        whole space (all bounds infinite).
    """
    A_arr = np.asarray(A, dtype=float)
    b_arr = np.asarray(b, dtype=float).reshape(-1)
    if A_arr.shape[0] and not np.all(np.count_nonzero(A_arr, axis=1) == 1):
        return None
    n = A_arr.shape[1]
    lo = np.full(n, -np.inf)
    hi = np.full(n, np.inf)
    for row, rhs in zip(A_arr, b_arr, strict=True):
        j = int(np.flatnonzero(row)[0])
        bound = rhs / row[j]
        if row[j] > 0:
            hi[j] = min(hi[j], bound)
        else:
            lo[j] = max(lo[j], bound)
    return lo, hi


def interval(D: FloatArray, r: FloatArray, zero: float) -> tuple[float, float, bool]:
    """Interval ``{u : D u <= r}`` for a single input.

    Parameters
    ----------
    D : ndarray, shape (k, 1)
        Row coefficients.
    r : ndarray, shape (k,)
        Right-hand sides.
    zero : float
        Coefficients with ``|D_i| <= zero`` make a row input-independent.

    Returns
    -------
    (lo, hi, const_rows_ok) : tuple
        Bounds (infinite where no row bounds a side) and whether every input-independent row
        holds (``r_i >= 0``).
    """
    d = D[:, 0]
    pos = d > zero
    neg = d < -zero
    const = ~(pos | neg)
    ok = bool(np.all(r[const] >= 0.0))
    hi = float(np.min(r[pos] / d[pos])) if np.any(pos) else np.inf
    lo = float(np.max(r[neg] / d[neg])) if np.any(neg) else -np.inf
    return lo, hi, ok


def clip_polygon(V: FloatArray, normals: FloatArray, offsets: FloatArray) -> FloatArray:
    """Intersect a convex polygon with half-planes ``normals @ u <= offsets`` (exact clipping).

    Parameters
    ----------
    V : ndarray, shape (v, 2)
        Vertices of a convex polygon in order (either orientation).
    normals : ndarray, shape (k, 2)
        Half-plane normals.
    offsets : ndarray, shape (k,)
        Half-plane offsets.

    Returns
    -------
    ndarray, shape (v', 2)
        Vertices of the intersection in the same order; empty (0, 2) if it is empty.
    """
    for nrm, off in zip(normals, offsets, strict=True):
        if V.shape[0] == 0:
            break
        s = V @ nrm - off
        inside = s <= 0.0
        if np.all(inside):
            continue
        if not np.any(inside):
            return np.zeros((0, 2))
        out: list[FloatArray] = []
        k = V.shape[0]
        for i in range(k):
            j = (i + 1) % k
            if inside[i]:
                out.append(V[i])
            # Strict sign change only: a vertex exactly on the line is kept once, not twice.
            if (s[i] < 0.0 < s[j]) or (s[j] < 0.0 < s[i]):
                t = s[i] / (s[i] - s[j])
                out.append(V[i] + t * (V[j] - V[i]))
        V = np.asarray(out)
    return V


def project_onto_polygon(p: FloatArray, V: FloatArray) -> FloatArray:
    """Nearest point (Euclidean) to ``p`` on the boundary segments of the polygon ``V``.

    The caller decides beforehand whether ``p`` is inside; this returns the nearest boundary point,
    which is the projection when ``p`` is outside. Degenerate polygons (a segment or a point) work.

    Parameters
    ----------
    p : ndarray, shape (2,)
        The point.
    V : ndarray, shape (v, 2), v >= 1
        Polygon vertices in order.

    Returns
    -------
    ndarray, shape (2,)
    """
    P0 = V
    P1 = np.roll(V, -1, axis=0)
    d = P1 - P0
    dd = np.einsum("ij,ij->i", d, d)
    t = np.where(dd > 0, np.einsum("ij,ij->i", p - P0, d) / np.where(dd > 0, dd, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    Q = P0 + t[:, None] * d
    dist = np.einsum("ij,ij->i", Q - p, Q - p)
    nearest: FloatArray = Q[int(np.argmin(dist))].copy()
    return nearest


class Projector2D:
    """Euclidean projection onto ``{u in R^2 : D u <= r}`` for fixed ``D`` and changing ``r``.

    Exact, by enumeration, no iterations. The projection ``p*`` of an infeasible ``p``
    satisfies ``p - p* = sum of lambda_i D_i`` over its active rows with ``lambda >= 0``, and
    (taking the inner product with ``p - p*``) at least one active row is violated at ``p``.
    Hence:

    * if the projection of ``p`` onto the line of a violated row is feasible, it is ``p*`` (the
      distance to the polygon is at least the distance to that row's half-plane);
    * otherwise ``p*`` is a vertex formed by a violated row and some other row: the nearest
      feasible such intersection.

    Only the few violated rows generate candidates, so each call costs O(violated x rows).

    Parameters
    ----------
    D : ndarray, shape (k, 2)
        Row normals (any scaling).
    zero : float
        Rows with ``||D_i|| <= zero`` are input-independent: they only decide emptiness.
    """

    def __init__(self, D: ArrayLike, zero: float = 1e-12):
        D_arr = np.asarray(D, dtype=float)
        self.D = D_arr
        nrm = np.sqrt(np.einsum("ij,ij->i", D_arr, D_arr))
        self.const = nrm <= zero
        self.lines = np.flatnonzero(~self.const)
        self.Dl = D_arr[self.lines]
        self.nl = nrm[self.lines]
        self.DT = D_arr.T.copy()

    def project(self, p: FloatArray, r: FloatArray, tol: float | None = None) -> FloatArray | None:
        """Projection of ``p`` for right-hand side ``r`` (``p`` itself if feasible), or None
        if no candidate satisfies all rows within ``tol`` (the set is empty).

        Parameters
        ----------
        p : ndarray, shape (2,)
            The point (input units).
        r : ndarray, shape (k,)
            Right-hand sides (row units).
        tol : float, optional
            Feasibility tolerance of the candidates (row units). Defaults to
            ``1e-12 (1 + max |r|)``: a computed vertex lies on its two lines only up to rounding,
            and a zero tolerance would discard it.

        Returns
        -------
        ndarray, shape (2,), or None
        """
        if tol is None:
            tol = 1e-12 * (1.0 + float(np.max(np.abs(r))))
        if np.any(r[self.const] < -tol):
            return None
        Dl, nl = self.Dl, self.nl
        rl = r[self.lines]
        viol = Dl @ p - rl
        v = np.flatnonzero(viol > tol)
        if v.size == 0:
            return np.array(p, dtype=float) if np.all(self.D @ p <= r + tol) else None
        edges = p[None, :] - (viol[v] / nl[v] ** 2)[:, None] * Dl[v]
        feas = np.all(edges @ self.DT <= r[None, :] + tol, axis=1)
        if np.any(feas):
            on_edge: FloatArray = edges[int(np.flatnonzero(feas)[0])].copy()
            return on_edge
        # Vertices: every violated row with every other row.
        Dv, rv = Dl[v], rl[v]
        det = Dv[:, None, 0] * Dl[None, :, 1] - Dv[:, None, 1] * Dl[None, :, 0]
        ok = np.abs(det) > 1e-14 * nl[v][:, None] * nl[None, :]
        det = np.where(ok, det, 1.0)
        vx = (rv[:, None] * Dl[None, :, 1] - rl[None, :] * Dv[:, None, 1]) / det
        vy = (Dv[:, None, 0] * rl[None, :] - Dl[None, :, 0] * rv[:, None]) / det
        C = np.column_stack([vx[ok], vy[ok]])
        if C.shape[0] == 0:
            return None
        feas = np.all(C @ self.DT <= r[None, :] + tol, axis=1)
        if not np.any(feas):
            return None
        C = C[feas]
        d2 = np.einsum("ij,ij->i", C - p, C - p)
        vertex: FloatArray = C[int(np.argmin(d2))].copy()
        return vertex


def project_onto_halfplanes_2d(
    p: ArrayLike, D: ArrayLike, r: ArrayLike, tol: float | None = None, zero: float = 1e-12
) -> FloatArray | None:
    """Euclidean projection of ``p`` onto ``{u in R^2 : D u <= r}`` (see :class:`Projector2D`).

    Parameters
    ----------
    p : ndarray, shape (2,)
        The point (input units).
    D : ndarray, shape (k, 2)
        Row normals.
    r : ndarray, shape (k,)
        Right-hand sides.
    tol : float, optional
        Feasibility tolerance for the candidates (row units).
    zero : float
        Norm below which a row counts as input-independent.

    Returns
    -------
    ndarray, shape (2,), or None
        The projection, or None if the set is empty.
    """
    return Projector2D(D, zero).project(np.asarray(p, dtype=float), np.asarray(r, float), tol)
