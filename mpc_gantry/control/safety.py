"""Exact step-1 safety check, projection onto the safe input set, and the recovery law.

The bounded-error guarantee of the MPC rests on one condition per step (DESIGN section 7): the
first predicted state must lie in ``P`` tightened by the disturbance,

    A (F z0 + G u + E_a a0) <= b - h_W(A E_w),

together with the mixed state-input rows ``Y_z z0 + Y_u u + Y_a a0 <= Y_b`` and ``u in U``. For
fixed ``(z0, a0)`` all of these are half-spaces in the input ``u``, so the safe input set

    S(z0, a0) = {u : D_u u <= d0 - D_z z0 - D_a a0}

is an interval (one input) or a convex polygon (two inputs). This module builds those rows once per
model, checks a candidate input on them in plain float arithmetic with one tiny explicit tolerance,
and, when the check fails, replaces the input by its Euclidean projection onto ``S`` computed in
closed form (interval clipping, or half-plane clipping of a polygon and the nearest point on its
edges). No iterative solver is involved, so the guarantee does not depend on the accuracy of the
first-order QP solver that proposed the input.

When ``S`` is empty the state has left the certified set (model error, or a disturbance outside
``W``); the recovery law then applies the input that minimises the largest violation of the step-1
rows (set rows and mixed rows; ``u in U`` stays hard), choosing among the minimisers the one nearest
the proposed input. Such an input is returned with ``recovery=True``.

Row scaling: every row is normalised once (plant rows by ``||A_i||_2`` in state space, mixed rows by
the norm of their whole coefficient row, input rows by ``||U_A,i||_2``), so slacks, the check
tolerance and the projection margin are all in the same "normalised row" units; for plant rows this
is the Euclidean distance to the facet in scaled state units (um, mm/s, ...).

Tightening ``h_W(c) = max_{w in W} c.w`` is closed form when ``W`` is a box (rows of ``W_A`` with a
single nonzero each) and one HiGHS LP per row otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog

from mpc_gantry.errors import InputError

__all__ = [
    "KIND_MIXED",
    "KIND_PLANT",
    "KIND_INPUT",
    "FilterResult",
    "MixedConstraints",
    "Projector2D",
    "SafetyFilter",
    "Step1Rows",
    "build_step1_rows",
    "clip_polygon",
    "project_onto_halfplanes_2d",
    "project_onto_polygon",
    "support_function",
]

KIND_PLANT = 0
KIND_MIXED = 1
KIND_INPUT = 2

# Input coefficients below this (relative to the largest one) make a row input-independent: such a
# row is either satisfied for every u or for none, and dividing by it would blow up the bounds.
_REL_ZERO = 1e-12


def _as_matrix(
    x: ArrayLike, name: str, rows: int | None = None, cols: int | None = None
) -> NDArray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1 and cols is not None and rows is None:
        arr = arr.reshape(1, -1) if arr.size == cols else arr.reshape(-1, cols)
    if arr.ndim != 2:
        raise InputError(name, getattr(arr, "shape", x), "a 2-D array")
    if (rows is not None and arr.shape[0] != rows) or (cols is not None and arr.shape[1] != cols):
        raise InputError(name, arr.shape, f"shape ({rows or 'any'}, {cols or 'any'})")
    if not np.all(np.isfinite(arr)):
        raise InputError(name, "non-finite entries", "finite numbers")
    return arr


def _as_vector(x: ArrayLike, name: str, size: int | None = None) -> NDArray:
    arr = np.asarray(x, dtype=float).reshape(-1)
    if size is not None and arr.size != size:
        raise InputError(name, arr.shape, f"a vector of length {size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(name, "non-finite entries", "finite numbers")
    return arr


@dataclass(frozen=True, eq=False)
class MixedConstraints:
    """Mixed state-input rows ``Y_z z + Y_u u + Y_a a <= Y_b`` (scaled units of z, u, a).

    Parameters
    ----------
    Y_z : ndarray, shape (k, n)
        Coefficients on the state.
    Y_u : ndarray, shape (k, m)
        Coefficients on the input.
    Y_a : ndarray, shape (k, p)
        Coefficients on the known inputs.
    Y_b : ndarray, shape (k,)
        Right-hand side, in the units of each row.
    """

    Y_z: NDArray
    Y_u: NDArray
    Y_a: NDArray
    Y_b: NDArray


def support_function(W_A: ArrayLike, W_b: ArrayLike, C: ArrayLike) -> NDArray:
    """Support function ``h_W(c_i) = max {c_i . w : W_A w <= W_b}`` for every row ``c_i`` of C.

    Parameters
    ----------
    W_A : ndarray, shape (k, q)
        Facet normals of the disturbance set (scaled disturbance units).
    W_b : ndarray, shape (k,)
        Facet offsets.
    C : ndarray, shape (r, q)
        Directions, e.g. ``A @ E_w``.

    Returns
    -------
    ndarray, shape (r,)
        The support values, in the units of ``C @ w``.

    Raises
    ------
    InputError
        If W is empty or unbounded in a needed direction.
    """
    W_A = np.asarray(W_A, dtype=float)
    W_b = np.asarray(W_b, dtype=float).reshape(-1)
    C = np.atleast_2d(np.asarray(C, dtype=float))
    q = W_A.shape[1]
    nz = np.abs(W_A) > 0
    if np.all(nz.sum(axis=1) == 1):
        # Box (possibly one-sided per row): exact interval per coordinate, closed form.
        lo = np.full(q, -np.inf)
        hi = np.full(q, np.inf)
        for row, rhs in zip(W_A, W_b, strict=True):
            j = int(np.flatnonzero(row)[0])
            bound = rhs / row[j]
            if row[j] > 0:
                hi[j] = min(hi[j], bound)
            else:
                lo[j] = max(lo[j], bound)
        if np.any(lo > hi):
            raise InputError("W", "empty box", "a nonempty disturbance set")
        out = np.zeros(C.shape[0])
        for j in range(q):
            cj = C[:, j]
            pos = cj > 0
            neg = cj < 0
            if (np.any(pos) and not np.isfinite(hi[j])) or (np.any(neg) and not np.isfinite(lo[j])):
                raise InputError("W", f"unbounded in coordinate {j}", "a bounded disturbance set")
            out[pos] += cj[pos] * hi[j]
            out[neg] += cj[neg] * lo[j]
        return out
    out = np.empty(C.shape[0])
    for i, c in enumerate(C):
        if not np.any(c):
            out[i] = 0.0
            continue
        res = linprog(-c, A_ub=W_A, b_ub=W_b, bounds=[(None, None)] * q, method="highs")
        if res.status == 2:
            raise InputError("W", "empty polytope", "a nonempty disturbance set")
        if res.status != 0:
            raise InputError("W", f"LP status {res.status} ({res.message})", "a bounded set")
        out[i] = -res.fun
    return out


@dataclass(frozen=True, eq=False)
class Step1Rows:
    """The step-1 safety rows of one model, in input space, each row normalised.

    The safe input set is ``{u : D_u u <= d0 - D_z z0 - D_a a0}``.

    Attributes
    ----------
    D_u : ndarray, shape (k, m)
        Input coefficients.
    D_z : ndarray, shape (k, n)
        State coefficients.
    D_a : ndarray, shape (k, p)
        Known-input coefficients.
    d0 : ndarray, shape (k,)
        Constant part (for plant rows: ``b - h_W(A E_w)``, normalised).
    kind : ndarray of int, shape (k,)
        ``KIND_PLANT``, ``KIND_MIXED`` or ``KIND_INPUT`` per row.
    h_W : ndarray, shape (k_P,)
        Disturbance tightening of the normalised plant rows (scaled state units).
    """

    D_u: NDArray
    D_z: NDArray
    D_a: NDArray
    d0: NDArray
    kind: NDArray
    h_W: NDArray

    @property
    def m(self) -> int:
        """Number of inputs."""
        return self.D_u.shape[1]

    def rhs(self, z0: NDArray, a0: NDArray) -> NDArray:
        """Right-hand side ``d0 - D_z z0 - D_a a0`` at the current state and known input."""
        return self.d0 - self.D_z @ z0 - self.D_a @ a0


def _normalise_rows(M: NDArray, b: NDArray, name: str) -> tuple[NDArray, NDArray, NDArray]:
    norms = np.linalg.norm(M, axis=1)
    if np.any(norms == 0):
        raise InputError(name, f"zero row(s) {np.flatnonzero(norms == 0).tolist()}", "nonzero rows")
    return M / norms[:, None], b / norms, norms


def build_step1_rows(
    F: ArrayLike,
    G: ArrayLike,
    E_a: ArrayLike,
    E_w: ArrayLike,
    W_A: ArrayLike,
    W_b: ArrayLike,
    A: ArrayLike,
    b: ArrayLike,
    U_A: ArrayLike,
    U_b: ArrayLike,
    Y: MixedConstraints | None = None,
) -> Step1Rows:
    """Build the normalised step-1 rows of one model.

    Parameters
    ----------
    F, G, E_a, E_w : ndarray
        Model ``z+ = F z + G u + E_a a + E_w w`` in scaled units; shapes (n, n), (n, m), (n, p),
        (n, q).
    W_A, W_b : ndarray
        Disturbance set ``{W_A w <= W_b}`` (scaled disturbance units).
    A, b : ndarray
        Plant facets ``P = {A z <= b}`` (scaled state units).
    U_A, U_b : ndarray
        Input set ``{U_A u <= U_b}`` (scaled input units, e.g. A).
    Y : MixedConstraints, optional
        Mixed rows imposed at ``(z0, u0, a0)``.

    Returns
    -------
    Step1Rows
    """
    F = _as_matrix(F, "F")
    n = F.shape[0]
    F = _as_matrix(F, "F", n, n)
    G = _as_matrix(G, "G", n)
    m = G.shape[1]
    E_a = _as_matrix(E_a, "E_a", n)
    p = E_a.shape[1]
    E_w = _as_matrix(E_w, "E_w", n)
    W_A = _as_matrix(W_A, "W_A", None, E_w.shape[1])
    W_b = _as_vector(W_b, "W_b", W_A.shape[0])
    A = _as_matrix(A, "P.A", None, n)
    b = _as_vector(b, "P.b", A.shape[0])
    U_A = _as_matrix(U_A, "U.A", None, m)
    U_b = _as_vector(U_b, "U.b", U_A.shape[0])

    A_n, b_n, _ = _normalise_rows(A, b, "P.A")
    h = support_function(W_A, W_b, A_n @ E_w)
    blocks_u = [A_n @ G]
    blocks_z = [A_n @ F]
    blocks_a = [A_n @ E_a]
    blocks_d = [b_n - h]
    kinds = [np.full(A_n.shape[0], KIND_PLANT)]
    if Y is not None:
        Yz = _as_matrix(Y.Y_z, "Y.Y_z", None, n)
        k = Yz.shape[0]
        Yu = _as_matrix(Y.Y_u, "Y.Y_u", k, m)
        Ya = _as_matrix(Y.Y_a, "Y.Y_a", k, p)
        Yb = _as_vector(Y.Y_b, "Y.Y_b", k)
        full, Yb_n, norms = _normalise_rows(np.hstack([Yz, Yu, Ya]), Yb, "Y")
        blocks_z.append(full[:, :n])
        blocks_u.append(full[:, n : n + m])
        blocks_a.append(full[:, n + m :])
        blocks_d.append(Yb_n)
        kinds.append(np.full(k, KIND_MIXED))
    UA_n, Ub_n, _ = _normalise_rows(U_A, U_b, "U.A")
    blocks_u.append(UA_n)
    blocks_z.append(np.zeros((UA_n.shape[0], n)))
    blocks_a.append(np.zeros((UA_n.shape[0], p)))
    blocks_d.append(Ub_n)
    kinds.append(np.full(UA_n.shape[0], KIND_INPUT))
    return Step1Rows(
        D_u=np.vstack(blocks_u),
        D_z=np.vstack(blocks_z),
        D_a=np.vstack(blocks_a),
        d0=np.concatenate(blocks_d),
        kind=np.concatenate(kinds).astype(np.int8),
        h_W=h,
    )


# ---------------------------------------------------------------------------------------------
# Exact geometry in one and two input dimensions
# ---------------------------------------------------------------------------------------------


def _interval(D: NDArray, r: NDArray, zero: float) -> tuple[float, float, bool]:
    """Interval ``{u : D u <= r}`` for a single input; returns (lo, hi, const_rows_ok)."""
    d = D[:, 0]
    pos = d > zero
    neg = d < -zero
    const = ~(pos | neg)
    ok = bool(np.all(r[const] >= 0.0))
    hi = float(np.min(r[pos] / d[pos])) if np.any(pos) else np.inf
    lo = float(np.max(r[neg] / d[neg])) if np.any(neg) else -np.inf
    return lo, hi, ok


def clip_polygon(V: NDArray, normals: NDArray, offsets: NDArray) -> NDArray:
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
        out: list[NDArray] = []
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


def project_onto_polygon(p: NDArray, V: NDArray) -> NDArray:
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
    return Q[int(np.argmin(dist))].copy()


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

    def __init__(self, D: NDArray, zero: float = 1e-12):
        D = np.asarray(D, dtype=float)
        self.D = D
        nrm = np.sqrt(np.einsum("ij,ij->i", D, D))
        self.const = nrm <= zero
        self.lines = np.flatnonzero(~self.const)
        self.Dl = D[self.lines]
        self.nl = nrm[self.lines]
        self.DT = D.T.copy()

    def project(self, p: NDArray, r: NDArray, tol: float | None = None) -> NDArray | None:
        """Projection of ``p`` for right-hand side ``r`` (``p`` itself if feasible), or None
        if no candidate satisfies all rows within ``tol`` (the set is empty).

        ``tol`` defaults to ``1e-12 (1 + max |r|)``: a computed vertex lies on its two lines only
        up to rounding, and a zero tolerance would discard it.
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
            return edges[int(np.flatnonzero(feas)[0])].copy()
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
        return C[int(np.argmin(d2))].copy()


def project_onto_halfplanes_2d(
    p: NDArray, D: NDArray, r: NDArray, tol: float | None = None, zero: float = 1e-12
) -> NDArray | None:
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


@dataclass(frozen=True)
class FilterResult:
    """Outcome of the safety filter for one step.

    Attributes
    ----------
    u : ndarray, shape (m,)
        The input to apply (scaled input units).
    corrected : bool
        The candidate failed the exact check and was replaced.
    recovery : bool
        No input passes the check (the state has left the certified set); ``u`` is the recovery
        input that minimises the largest violation. Only then may ``u`` fail the check.
    margin : float
        Minimum slack of all step-1 rows at ``u`` (normalised row units); >= -tol means safe.
    safe_set_empty : bool
        The exact safe input set was empty at this state.
    """

    u: NDArray
    corrected: bool
    recovery: bool
    margin: float
    safe_set_empty: bool


class SafetyFilter:
    """Exact step-1 check and projection for one model.

    Parameters
    ----------
    rows : Step1Rows
        The model's step-1 rows (from :func:`build_step1_rows`).
    check_tol : float
        A row passes when its slack is >= ``-check_tol`` (normalised row units). Default 1e-9
        (for plant rows: 1e-9 um in scaled units).
    proj_margin : float
        Projections aim at the set shrunk by this much on every row (when that set is nonempty),
        so that a projected input passes the check with room for the rounding of the projection.

    Raises
    ------
    InputError
        For more than two inputs, or an unbounded input set.
    """

    def __init__(self, rows: Step1Rows, check_tol: float = 1e-9, proj_margin: float = 1e-9):
        if rows.m not in (1, 2):
            raise InputError("G", f"{rows.m} inputs", "1 or 2 inputs per axis")
        if not (np.isfinite(check_tol) and check_tol >= 0):
            raise InputError("check_tol", check_tol, "a finite number >= 0")
        if not (np.isfinite(proj_margin) and proj_margin >= 0):
            raise InputError("proj_margin", proj_margin, "a finite number >= 0")
        self.rows = rows
        self.check_tol = float(check_tol)
        self.proj_margin = float(proj_margin)
        self._zero = _REL_ZERO * max(1.0, float(np.max(np.abs(rows.D_u))))
        self._violable = rows.kind != KIND_INPUT
        self._proj2d = Projector2D(rows.D_u, self._zero) if rows.m == 2 else None
        U = rows.kind == KIND_INPUT
        m = rows.m
        # Bounding box of U (needed to start the polygon clipping and the 1-D recovery search).
        lo = np.full(m, -np.inf)
        hi = np.full(m, np.inf)
        DU, dU = rows.D_u[U], rows.d0[U]
        axis_rows = np.all(np.count_nonzero(DU, axis=1) == 1) if DU.size else False
        if axis_rows:
            # Axis-aligned rows: the bounding box is the box itself (closed form).
            for row, rhs in zip(DU, dU, strict=True):
                j = int(np.flatnonzero(row)[0])
                if row[j] > 0:
                    hi[j] = min(hi[j], rhs / row[j])
                else:
                    lo[j] = max(lo[j], rhs / row[j])
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
                raise InputError("U", "unbounded or empty box", "a bounded, nonempty input set")
        for j in range(m) if not axis_rows else ():
            for sgn, store in ((1.0, lo), (-1.0, hi)):
                c = np.zeros(m)
                c[j] = sgn
                res = linprog(c, A_ub=DU, b_ub=dU, bounds=[(None, None)] * m, method="highs")
                if res.status != 0:
                    raise InputError(
                        "U", f"LP status {res.status}", "a bounded, nonempty input set"
                    )
                store[j] = sgn * res.fun
        self.u_lo = lo
        self.u_hi = hi

    # -- checks ---------------------------------------------------------------------------------

    def slacks(self, u: NDArray, z0: NDArray, a0: NDArray) -> NDArray:
        """Slack of every step-1 row at input ``u`` (normalised units; negative = violated)."""
        return self.rows.rhs(z0, a0) - self.rows.D_u @ u

    def margin(self, u: NDArray, z0: NDArray, a0: NDArray) -> float:
        """Minimum slack over all step-1 rows at ``u``."""
        return float(np.min(self.slacks(u, z0, a0)))

    def passes(self, u: NDArray, z0: NDArray, a0: NDArray) -> bool:
        """The exact check: every row's slack is >= ``-check_tol`` and u is finite."""
        u = np.asarray(u, dtype=float)
        return bool(np.all(np.isfinite(u)) and self.margin(u, z0, a0) >= -self.check_tol)

    # -- safe set -------------------------------------------------------------------------------

    def safe_set(self, z0: NDArray, a0: NDArray, shrink: float = 0.0) -> NDArray:
        """The exact safe input set at ``(z0, a0)``, shrunk by ``shrink`` on every row.

        Returns
        -------
        ndarray
            For one input: ``[lo, hi]`` (empty array if empty). For two inputs: polygon vertices,
            shape (v, 2) (v = 0 if empty).
        """
        r = self.rows.rhs(z0, a0) - shrink
        return self._safe_set_from_rhs(r)

    def _safe_set_from_rhs(self, r: NDArray) -> NDArray:
        D = self.rows.D_u
        if self.rows.m == 1:
            lo, hi, ok = _interval(D, r, self._zero)
            if not ok or lo > hi:
                return np.zeros(0)
            return np.array([lo, hi])
        const = np.all(np.abs(D) <= self._zero, axis=1)
        if np.any(r[const] < 0.0):
            return np.zeros((0, 2))
        c = 0.5 * (self.u_lo + self.u_hi)
        hw = 0.5 * (self.u_hi - self.u_lo) + 1.0
        # Rows that cannot cut the (enlarged) bounding box of U are skipped: exact, and most rows.
        active = (~const) & (D @ c + np.abs(D) @ hw > r)
        box = np.array(
            [
                [c[0] - hw[0], c[1] - hw[1]],
                [c[0] + hw[0], c[1] - hw[1]],
                [c[0] + hw[0], c[1] + hw[1]],
                [c[0] - hw[0], c[1] + hw[1]],
            ]
        )
        return clip_polygon(box, D[active], r[active])

    def _project(self, u_ref: NDArray, S: NDArray) -> NDArray:
        if self.rows.m == 1:
            return np.array([min(max(float(u_ref[0]), S[0]), S[1])])
        if S.shape[0] == 0:
            raise ValueError("cannot project onto an empty polygon")
        return project_onto_polygon(np.asarray(u_ref, dtype=float), S)

    def project(self, u_ref: NDArray, z0: NDArray, a0: NDArray) -> NDArray | None:
        """Nearest input to ``u_ref`` in the safe set (shrunk by ``proj_margin`` if possible).

        Returns ``None`` when the safe set is empty or no point of it passes the check.
        """
        return self._project_r(np.asarray(u_ref, dtype=float).reshape(-1), self.rows.rhs(z0, a0))

    def _passes_r(self, u: NDArray, r: NDArray) -> bool:
        return bool(
            np.all(np.isfinite(u)) and float(np.min(r - self.rows.D_u @ u)) >= -self.check_tol
        )

    def _project_r(self, u_ref: NDArray, r: NDArray) -> NDArray | None:
        if not np.all(np.isfinite(u_ref)):
            u_ref = np.zeros(self.rows.m)
        if self.rows.m == 2:
            # Fast exact path (enumeration of edge and vertex candidates); the polygon clipping
            # below is the fallback for degenerate cases.
            for shrink in (self.proj_margin, 0.0):
                u = self._proj2d.project(u_ref, r - shrink, tol=0.25 * self.proj_margin)
                if u is not None and self._passes_r(u, r):
                    return u
        for shrink in (self.proj_margin, 0.0):
            S = self._safe_set_from_rhs(r - shrink)
            if S.shape[0] == 0:
                continue
            if self.rows.m == 2 and np.all(self.rows.D_u @ u_ref <= r - shrink):
                return u_ref.copy()
            u = self._project(u_ref, S)
            if self._passes_r(u, r):
                return u
            # Rounding put the projection just outside: fall back to an interior point.
            u = np.array([0.5 * (S[0] + S[1])]) if self.rows.m == 1 else S.mean(axis=0)
            if self._passes_r(u, r):
                return u
        return None

    # -- recovery -------------------------------------------------------------------------------

    def recover(self, u_ref: NDArray, z0: NDArray, a0: NDArray) -> NDArray:
        """Recovery input: minimise the largest violation of the set and mixed rows over U.

        Among the minimisers the one nearest ``u_ref`` is returned. Closed form for one input,
        a three-variable HiGHS LP followed by an exact polygon projection for two.
        """
        return self._recover_r(np.asarray(u_ref, dtype=float).reshape(-1), self.rows.rhs(z0, a0))

    def _recover_r(self, u_ref: NDArray, r: NDArray) -> NDArray:
        if not np.all(np.isfinite(u_ref)):
            u_ref = np.zeros(self.rows.m)
        D = self.rows.D_u
        V = self._violable
        if self.rows.m == 1:
            d = D[V, 0]
            rv = r[V]
            lo, hi = float(self.u_lo[0]), float(self.u_hi[0])
            # max_i (d_i u - r_i) is convex piecewise linear: its minimum over [lo, hi] is at an end
            # or where a rising line crosses a falling one.
            cand = [lo, hi]
            pos = d > self._zero
            neg = d < -self._zero
            if np.any(pos) and np.any(neg):
                dp, rp = d[pos][:, None], rv[pos][:, None]
                dn, rn = d[neg][None, :], rv[neg][None, :]
                x = (rp - rn) / (dp - dn)
                cand.extend(x[(x >= lo) & (x <= hi)].ravel().tolist())
            cand_arr = np.asarray(cand)
            g = np.max(d[:, None] * cand_arr[None, :] - rv[:, None], axis=0)
            t_star = float(np.min(g))
            # Rounding may put the minimiser a few ulps outside; a relative pad keeps it nonempty.
            pad = 1e-12 * (1.0 + abs(t_star) + float(np.max(np.abs(rv))))
            r2 = r.copy()
            r2[V] = r[V] + max(t_star, 0.0) + pad
            S = self._safe_set_from_rhs(r2)
            if S.shape[0] == 0:
                return np.array([float(cand_arr[int(np.argmin(g))])])
            return self._project(u_ref, S)
        m = self.rows.m
        nv = int(np.count_nonzero(V))
        A_ub = np.block(
            [
                [D[V], -np.ones((nv, 1))],
                [D[~V], np.zeros((int(np.count_nonzero(~V)), 1))],
            ]
        )
        b_ub = np.concatenate([r[V], r[~V]])
        c = np.zeros(m + 1)
        c[-1] = 1.0
        res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * (m + 1), method="highs")
        if res.status != 0:
            return np.clip(u_ref, self.u_lo, self.u_hi)
        u_lp = res.x[:m]
        # The violation evaluated at the LP's input is achievable by construction (no LP
        # tolerance enters), and exceeds the true minimum only by HiGHS's optimality error.
        t_star = float(np.max(D[V] @ u_lp - r[V]))
        pad = 1e-12 * (1.0 + abs(t_star) + float(np.max(np.abs(r[V]))))
        r2 = r.copy()
        r2[V] = r[V] + max(t_star, 0.0) + pad
        S = self._safe_set_from_rhs(r2)
        if S.shape[0] == 0:
            return u_lp.copy()
        if np.all(D @ u_ref <= r2):
            return u_ref.copy()
        return self._project(u_ref, S)

    # -- the filter -----------------------------------------------------------------------------

    def filter(self, u_candidate: NDArray | None, z0: NDArray, a0: NDArray) -> FilterResult:
        """Apply the exact check to a candidate and correct or recover if needed.

        Parameters
        ----------
        u_candidate : ndarray, shape (m,), or None
            The proposed input (scaled units, e.g. A); None or non-finite means "no proposal", and
            the projection of zero is used.
        z0 : ndarray, shape (n,)
            Current state (scaled units).
        a0 : ndarray, shape (p,)
            Known inputs at this step (scaled units).

        Returns
        -------
        FilterResult
        """
        m = self.rows.m
        D = self.rows.D_u
        r = self.rows.d0 - self.rows.D_z @ z0 - self.rows.D_a @ a0
        if u_candidate is None:
            u_c = np.zeros(m)
        else:
            u_c = np.array(u_candidate, dtype=float).reshape(-1)
            if np.all(np.isfinite(u_c)):
                margin = float(np.min(r - D @ u_c))
                if margin >= -self.check_tol:
                    return FilterResult(u_c, False, False, margin, False)
            else:
                u_c = np.zeros(m)
        u = self._project_r(u_c, r)
        if u is not None:
            return FilterResult(u, True, False, float(np.min(r - D @ u)), False)
        u = self._recover_r(u_c, r)
        margin = float(np.min(r - D @ u))
        return FilterResult(u, True, margin < -self.check_tol, margin, True)
