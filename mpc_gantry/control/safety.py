"""Exact step-1 safety check, projection onto the safe input set, and the recovery law.

The bounded-error guarantee of the MPC rests on one condition per step (docs/theory.md §8): the
first predicted state must lie in ``P`` tightened by the disturbance,

    A (F z0 + G u + E_a a0) <= b - h_W(A E_w),

together with the mixed state-input rows ``Y_z z0 + Y_u u + Y_a a0 <= Y_b`` and ``u in U``. For
fixed ``(z0, a0)`` all of these are half-spaces in the input ``u``, so the safe input set

    S(z0, a0) = {u : D_u u <= d0 - D_z z0 - D_a a0}

is an interval (one input) or a convex polygon (two inputs). This module builds those rows once per
model, checks a candidate input on them in plain float arithmetic with one tiny explicit tolerance,
and, when the check fails, replaces the input by its Euclidean projection onto ``S`` computed in
closed form (interval clipping, or half-plane clipping of a polygon and the nearest point on its
edges, :mod:`mpc_gantry.control.geometry`). No iterative solver is involved, so the guarantee does
not depend on the accuracy of the first-order QP solver that proposed the input.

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

Independent of :mod:`invariant_sets` on purpose
-----------------------------------------------
Like the set library's own verifier, this check shares no code with the algorithms that computed
the sets: it has its own row normalisation, its own support function (:func:`support_function`,
scipy's HiGHS rather than the algorithms' LP helper) and its own box detection
(:func:`mpc_gantry.control.geometry.axis_box`). It is the run-time half of the certificate, so a
defect in the set algorithms cannot hide in the check that every applied input passes. It also
answers differently where it must: an unbounded or empty ``W`` is an :class:`InputError` naming
``W`` (``Polytope.support`` returns ``+-inf``), and one-sided or redundant box rows stay closed
form.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog

from mpc_gantry.control.geometry import (
    Projector2D,
    axis_box,
    clip_polygon,
    interval,
    project_onto_polygon,
)
from mpc_gantry.errors import InputError
from mpc_gantry.validation import check_number

__all__ = [
    "KIND_MIXED",
    "KIND_PLANT",
    "KIND_INPUT",
    "FilterResult",
    "MixedConstraints",
    "SafetyFilter",
    "Step1Rows",
    "build_step1_rows",
    "support_function",
]

FloatArray: TypeAlias = NDArray[np.float64]

KIND_PLANT = 0
KIND_MIXED = 1
KIND_INPUT = 2

# Input coefficients below this (relative to the largest one) make a row input-independent: such a
# row is either satisfied for every u or for none, and dividing by it would blow up the bounds.
_REL_ZERO = 1e-12


def _as_matrix(
    x: ArrayLike, name: str, rows: int | None = None, cols: int | None = None
) -> FloatArray:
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


def _as_vector(x: ArrayLike, name: str, size: int | None = None) -> FloatArray:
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

    Y_z: FloatArray
    Y_u: FloatArray
    Y_a: FloatArray
    Y_b: FloatArray


def _box_support(lo: FloatArray, hi: FloatArray, C: FloatArray) -> FloatArray:
    """``max c.w`` over the box ``lo <= w <= hi`` for every row ``c`` of C (closed form)."""
    if np.any(lo > hi):
        raise InputError("W", "empty box", "a nonempty disturbance set")
    out = np.zeros(C.shape[0])
    for j in range(lo.size):
        cj = C[:, j]
        pos = cj > 0
        neg = cj < 0
        if (np.any(pos) and not np.isfinite(hi[j])) or (np.any(neg) and not np.isfinite(lo[j])):
            raise InputError("W", f"unbounded in coordinate {j}", "a bounded disturbance set")
        out[pos] += cj[pos] * hi[j]
        out[neg] += cj[neg] * lo[j]
    return out


def support_function(W_A: ArrayLike, W_b: ArrayLike, C: ArrayLike) -> FloatArray:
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
    box = axis_box(W_A, W_b)
    if box is not None:
        # Box (possibly one-sided per row): exact interval per coordinate, closed form.
        return _box_support(box[0], box[1], C)
    out = np.zeros(C.shape[0])
    rows = np.flatnonzero(np.any(C != 0, axis=1))
    if rows.size == 0:
        return out
    # one LP for all directions, block-separable (maximising the sum maximises each block): one
    # solver call instead of one per row, which made building the controller take seconds
    N = rows.size
    A_ub = sp.kron(sp.identity(N, format="csr"), sp.csr_matrix(W_A), format="csr")
    res = linprog(-C[rows].ravel(), A_ub=A_ub, b_ub=np.tile(W_b, N),
                  bounds=[(None, None)] * (q * N), method="highs")
    if res.status == 2:
        raise InputError("W", "empty polytope", "a nonempty disturbance set")
    if res.status != 0:
        raise InputError("W", f"LP status {res.status} ({res.message})", "a bounded set")
    # the values from the maximisers, row by row (not the summed objective)
    out[rows] = np.einsum("ij,ij->i", C[rows], res.x.reshape(N, q))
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

    D_u: FloatArray
    D_z: FloatArray
    D_a: FloatArray
    d0: FloatArray
    kind: NDArray[np.int8]
    h_W: FloatArray

    @property
    def m(self) -> int:
        """Number of inputs."""
        return int(self.D_u.shape[1])

    def rhs(self, z0: FloatArray, a0: FloatArray) -> FloatArray:
        """Right-hand side ``d0 - D_z z0 - D_a a0`` at the current state and known input.

        Parameters
        ----------
        z0 : ndarray, shape (n,)
            Current state (scaled units).
        a0 : ndarray, shape (p,)
            Known inputs at this step (scaled units).
        """
        r: FloatArray = self.d0 - self.D_z @ z0 - self.D_a @ a0
        return r

    def select(self, kind: int) -> Step1Rows:
        """The rows of one kind only (``h_W`` kept only when plant rows are selected).

        Parameters
        ----------
        kind : int
            ``KIND_PLANT``, ``KIND_MIXED`` or ``KIND_INPUT``.
        """
        keep = self.kind == kind
        return Step1Rows(
            D_u=self.D_u[keep],
            D_z=self.D_z[keep],
            D_a=self.D_a[keep],
            d0=self.d0[keep],
            kind=self.kind[keep],
            h_W=self.h_W if kind == KIND_PLANT else np.zeros(0),
        )


def _normalise_rows(
    M: FloatArray, b: FloatArray, name: str
) -> tuple[FloatArray, FloatArray, FloatArray]:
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
    F_ = _as_matrix(F, "F")
    n = F_.shape[0]
    F_ = _as_matrix(F_, "F", n, n)
    G_ = _as_matrix(G, "G", n)
    m = G_.shape[1]
    E_a_ = _as_matrix(E_a, "E_a", n)
    p = E_a_.shape[1]
    E_w_ = _as_matrix(E_w, "E_w", n)
    W_A_ = _as_matrix(W_A, "W_A", None, E_w_.shape[1])
    W_b_ = _as_vector(W_b, "W_b", W_A_.shape[0])
    A_ = _as_matrix(A, "P.A", None, n)
    b_ = _as_vector(b, "P.b", A_.shape[0])
    U_A_ = _as_matrix(U_A, "U.A", None, m)
    U_b_ = _as_vector(U_b, "U.b", U_A_.shape[0])

    A_n, b_n, _ = _normalise_rows(A_, b_, "P.A")
    h = support_function(W_A_, W_b_, A_n @ E_w_)
    blocks_u = [A_n @ G_]
    blocks_z = [A_n @ F_]
    blocks_a = [A_n @ E_a_]
    blocks_d = [b_n - h]
    kinds = [np.full(A_n.shape[0], KIND_PLANT)]
    if Y is not None:
        Yz = _as_matrix(Y.Y_z, "Y.Y_z", None, n)
        k = Yz.shape[0]
        Yu = _as_matrix(Y.Y_u, "Y.Y_u", k, m)
        Ya = _as_matrix(Y.Y_a, "Y.Y_a", k, p)
        Yb = _as_vector(Y.Y_b, "Y.Y_b", k)
        full, Yb_n, _ = _normalise_rows(np.hstack([Yz, Yu, Ya]), Yb, "Y")
        blocks_z.append(full[:, :n])
        blocks_u.append(full[:, n : n + m])
        blocks_a.append(full[:, n + m :])
        blocks_d.append(Yb_n)
        kinds.append(np.full(k, KIND_MIXED))
    UA_n, Ub_n, _ = _normalise_rows(U_A_, U_b_, "U.A")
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


def _input_bounds(DU: FloatArray, dU: FloatArray, m: int) -> tuple[FloatArray, FloatArray]:
    """Bounding box of the input set ``{D_U u <= d_U}`` (closed form when it is a box)."""
    box = axis_box(DU, dU) if DU.size else None
    if box is not None:
        # Axis-aligned rows: the bounding box is the box itself.
        lo, hi = box
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
            raise InputError("U", "unbounded or empty box", "a bounded, nonempty input set")
        return lo, hi
    lo = np.full(m, -np.inf)
    hi = np.full(m, np.inf)
    for j in range(m):
        for sgn, store in ((1.0, lo), (-1.0, hi)):
            c = np.zeros(m)
            c[j] = sgn
            res = linprog(c, A_ub=DU, b_ub=dU, bounds=[(None, None)] * m, method="highs")
            if res.status != 0:
                raise InputError("U", f"LP status {res.status}", "a bounded, nonempty input set")
            store[j] = sgn * res.fun
    return lo, hi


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

    u: FloatArray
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
        self.rows = rows
        self.check_tol = check_number("check_tol", check_tol, low=0.0)
        self.proj_margin = check_number("proj_margin", proj_margin, low=0.0)
        self._zero = _REL_ZERO * max(1.0, float(np.max(np.abs(rows.D_u))))
        self._violable = rows.kind != KIND_INPUT
        self._proj2d = Projector2D(rows.D_u, self._zero) if rows.m == 2 else None
        U = rows.kind == KIND_INPUT
        # Bounding box of U (needed to start the polygon clipping and the 1-D recovery search).
        self.u_lo, self.u_hi = _input_bounds(rows.D_u[U], rows.d0[U], rows.m)

    # -- checks ---------------------------------------------------------------------------------

    def slacks(self, u: FloatArray, z0: FloatArray, a0: FloatArray) -> FloatArray:
        """Slack of every step-1 row at input ``u`` (normalised units; negative = violated).

        Parameters
        ----------
        u : ndarray, shape (m,)
            Input (scaled units, e.g. A).
        z0 : ndarray, shape (n,)
            Current state (scaled units).
        a0 : ndarray, shape (p,)
            Known inputs at this step (scaled units).
        """
        s: FloatArray = self.rows.rhs(z0, a0) - self.rows.D_u @ u
        return s

    def margin(self, u: FloatArray, z0: FloatArray, a0: FloatArray) -> float:
        """Minimum slack over all step-1 rows at ``u``.

        Parameters
        ----------
        u, z0, a0 : ndarray
            Input, state and known inputs as in :meth:`slacks`.
        """
        return float(np.min(self.slacks(u, z0, a0)))

    def passes(self, u: ArrayLike, z0: FloatArray, a0: FloatArray) -> bool:
        """The exact check: every row's slack is >= ``-check_tol`` and u is finite.

        Parameters
        ----------
        u, z0, a0 : ndarray
            Input, state and known inputs as in :meth:`slacks`.
        """
        u_arr = np.asarray(u, dtype=float)
        return bool(
            np.all(np.isfinite(u_arr)) and self.margin(u_arr, z0, a0) >= -self.check_tol
        )

    # -- safe set -------------------------------------------------------------------------------

    def safe_set(self, z0: FloatArray, a0: FloatArray, shrink: float = 0.0) -> FloatArray:
        """The exact safe input set at ``(z0, a0)``, shrunk by ``shrink`` on every row.

        Parameters
        ----------
        z0 : ndarray, shape (n,)
            Current state (scaled units).
        a0 : ndarray, shape (p,)
            Known inputs at this step (scaled units).
        shrink : float
            Distance every row is moved inwards (normalised row units).

        Returns
        -------
        ndarray
            For one input: ``[lo, hi]`` (empty array if empty). For two inputs: polygon vertices,
            shape (v, 2) (v = 0 if empty).
        """
        r = self.rows.rhs(z0, a0) - shrink
        return self._safe_set_from_rhs(r)

    def _safe_set_from_rhs(self, r: FloatArray) -> FloatArray:
        D = self.rows.D_u
        if self.rows.m == 1:
            lo, hi, ok = interval(D, r, self._zero)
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

    def _project(self, u_ref: FloatArray, S: FloatArray) -> FloatArray:
        if self.rows.m == 1:
            return np.array([min(max(float(u_ref[0]), S[0]), S[1])])
        if S.shape[0] == 0:
            raise ValueError("cannot project onto an empty polygon")
        return project_onto_polygon(np.asarray(u_ref, dtype=float), S)

    def project(self, u_ref: ArrayLike, z0: FloatArray, a0: FloatArray) -> FloatArray | None:
        """Nearest input to ``u_ref`` in the safe set (shrunk by ``proj_margin`` if possible).

        Parameters
        ----------
        u_ref : ndarray, shape (m,)
            The input to project (scaled units).
        z0, a0 : ndarray
            State and known inputs as in :meth:`slacks`.

        Returns
        -------
        ndarray, shape (m,), or None
            None when the safe set is empty or no point of it passes the check.
        """
        return self._project_r(np.asarray(u_ref, dtype=float).reshape(-1), self.rows.rhs(z0, a0))

    def _passes_r(self, u: FloatArray, r: FloatArray) -> bool:
        return bool(
            np.all(np.isfinite(u)) and float(np.min(r - self.rows.D_u @ u)) >= -self.check_tol
        )

    def _project_r(self, u_ref: FloatArray, r: FloatArray) -> FloatArray | None:
        if not np.all(np.isfinite(u_ref)):
            u_ref = np.zeros(self.rows.m)
        if self._proj2d is not None:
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

    def recover(self, u_ref: ArrayLike, z0: FloatArray, a0: FloatArray) -> FloatArray:
        """Recovery input: minimise the largest violation of the set and mixed rows over U.

        Among the minimisers the one nearest ``u_ref`` is returned. Closed form for one input,
        a three-variable HiGHS LP followed by an exact polygon projection for two.

        Parameters
        ----------
        u_ref : ndarray, shape (m,)
            The proposed input (scaled units).
        z0, a0 : ndarray
            State and known inputs as in :meth:`slacks`.
        """
        return self._recover_r(np.asarray(u_ref, dtype=float).reshape(-1), self.rows.rhs(z0, a0))

    def _recover_r(self, u_ref: FloatArray, r: FloatArray) -> FloatArray:
        if not np.all(np.isfinite(u_ref)):
            u_ref = np.zeros(self.rows.m)
        if self.rows.m == 1:
            return self._recover_1d(u_ref, r)
        return self._recover_2d(u_ref, r)

    def _relaxed_rhs(self, r: FloatArray, t_star: float) -> FloatArray:
        """Right-hand side with the violable rows relaxed by the least achievable violation."""
        V = self._violable
        # Rounding may put the minimiser a few ulps outside; a relative pad keeps it nonempty.
        pad = 1e-12 * (1.0 + abs(t_star) + float(np.max(np.abs(r[V]))))
        r2 = r.copy()
        r2[V] = r[V] + max(t_star, 0.0) + pad
        return r2

    def _recover_1d(self, u_ref: FloatArray, r: FloatArray) -> FloatArray:
        V = self._violable
        d = self.rows.D_u[V, 0]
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
        S = self._safe_set_from_rhs(self._relaxed_rhs(r, t_star))
        if S.shape[0] == 0:
            return np.array([float(cand_arr[int(np.argmin(g))])])
        return self._project(u_ref, S)

    def _recover_2d(self, u_ref: FloatArray, r: FloatArray) -> FloatArray:
        D = self.rows.D_u
        V = self._violable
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
            clipped: FloatArray = np.clip(u_ref, self.u_lo, self.u_hi)
            return clipped
        u_lp = np.asarray(res.x[:m], dtype=float)
        # The violation evaluated at the LP's input is achievable by construction (no LP
        # tolerance enters), and exceeds the true minimum only by HiGHS's optimality error.
        t_star = float(np.max(D[V] @ u_lp - r[V]))
        r2 = self._relaxed_rhs(r, t_star)
        S = self._safe_set_from_rhs(r2)
        if S.shape[0] == 0:
            return u_lp.copy()
        if np.all(D @ u_ref <= r2):
            return u_ref.copy()
        return self._project(u_ref, S)

    # -- the filter -----------------------------------------------------------------------------

    def filter(
        self, u_candidate: ArrayLike | None, z0: FloatArray, a0: FloatArray
    ) -> FilterResult:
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
