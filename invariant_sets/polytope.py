"""Immutable H-polytopes ``{x : A x <= b}`` with LP-based operations.

All rows are stored normalised to unit Euclidean norm, so ``b - A x`` is a vector of distances in
the caller's coordinates (see :mod:`invariant_sets.tolerances` for the tolerance policy). The set
may be unbounded (a polyhedron); operations that need boundedness say so.

LPs are solved by HiGHS (:mod:`invariant_sets._lp`); vertices come from cddlib (``import cdd``,
pycddlib-standalone 3.x) and are checked after enumeration. The array-level algorithms behind
:meth:`Polytope.minimal`, :meth:`Polytope.project` and :meth:`Polytope.vertices` are in
:mod:`invariant_sets.hrep`.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import cdd
import numpy as np
from numpy.typing import ArrayLike

from ._lp import solve_lp
from .hrep import (
    DeadlineExceeded,
    cdd_vertices,
    check_deadline,
    fm_eliminate,
    hull_contains,
    irredundant_rows,
)
from .tolerances import EMPTY_TOL, FEAS_TOL, REDUNDANCY_TOL, ZERO_ROW_TOL

# DeadlineExceeded is defined in .hrep and re-exported here, where callers of project() look.
__all__ = [
    "FM_CANDIDATE_CAP",
    "VERTEX_FALLBACK_MAX_DIM",
    "DeadlineExceeded",
    "Polytope",
    "box_vertices",
]

#: Default cap on the number of candidate rows one Fourier–Motzkin step may create before the
#: projection switches to the exact vertex-based method.
FM_CANDIDATE_CAP = 20000
#: Largest lifted dimension for which "auto" projection falls back to vertex enumeration.
VERTEX_FALLBACK_MAX_DIM = 6
#: Cap used once the vertex fallback has failed: FM carries on without a practical limit.
_NO_CAP = 10**9


def _as_matrix(A: ArrayLike, name: str) -> np.ndarray:
    A = np.asarray(A, dtype=float)
    if A.ndim == 1:
        A = A.reshape(1, -1)
    if A.ndim != 2:
        raise ValueError(f"{name}: got an array of shape {A.shape}; allowed: a 2-D array (k, n)")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{name}: got non-finite entries; allowed: finite numbers only")
    return A


def _normalise(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Return unit-norm rows, drop ``0 x <= b`` rows with ``b >= 0``; flag ``0 x <= b < 0``."""
    norms = np.linalg.norm(A, axis=1)
    zero = norms <= ZERO_ROW_TOL
    infeasible = bool(np.any(b[zero] < -FEAS_TOL))
    keep = ~zero
    A = A[keep] / norms[keep, None]
    b = b[keep] / norms[keep]
    return A, b, infeasible


def _dedupe_idx(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Indices of one row per group of (numerically) equal normals: the smallest b."""
    if A.shape[0] <= 1:
        return np.arange(A.shape[0])
    key = np.round(A, 11)
    _, inverse = np.unique(key, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    order = np.lexsort((b, inverse))
    first = np.ones(order.size, dtype=bool)
    first[1:] = inverse[order[1:]] != inverse[order[:-1]]
    return np.sort(order[first])


def _dedupe(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge rows with (numerically) equal normals, keeping the smallest right-hand side."""
    idx = _dedupe_idx(A, b)
    return A[idx], b[idx]


class Polytope:
    """An immutable H-polytope (or polyhedron) ``{x in R^n : A x <= b}``.

    Parameters
    ----------
    A : array_like, shape (k, n)
        Constraint normals (any scaling; stored normalised to unit rows). ``k`` may be 0 (the
        whole space), then ``n`` must be given.
    b : array_like, shape (k,)
        Right-hand sides, in the units of ``A x``.
    n : int, optional
        Dimension; only needed when ``A`` has no rows.

    Notes
    -----
    Rows ``0 x <= b`` with ``b >= 0`` are dropped; with ``b < 0`` the polytope is empty and is
    stored
    as the single row ``0 x <= -1`` so that emptiness survives every operation.
    """

    __slots__ = ("_A", "_b", "_n", "_minimal")

    def __init__(self, A: ArrayLike, b: ArrayLike, n: int | None = None) -> None:
        A_arr = np.asarray(A, dtype=float)
        if A_arr.size == 0:
            if n is None:
                if A_arr.ndim == 2:
                    n = A_arr.shape[1]
                else:
                    raise ValueError("n: got None with no rows in A; allowed: the dimension (int)")
            A_arr = np.zeros((0, int(n)))
        A_arr = _as_matrix(A_arr, "A")
        b_arr = np.asarray(b, dtype=float).ravel()
        if b_arr.shape[0] != A_arr.shape[0]:
            raise ValueError(
                f"b: got length {b_arr.shape[0]}; allowed: one entry per row of A "
                f"({A_arr.shape[0]})"
            )
        if np.any(np.isnan(b_arr)) or np.any(b_arr == -np.inf):
            raise ValueError("b: got NaN or -inf; allowed: finite numbers or +inf")
        if n is not None and A_arr.shape[1] != n:
            raise ValueError(f"n: got {n}; allowed: the number of columns of A ({A_arr.shape[1]})")
        finite = np.isfinite(b_arr)
        A_arr, b_arr = A_arr[finite], b_arr[finite]
        dim = A_arr.shape[1]
        if dim < 1:
            raise ValueError("A: got 0 columns; allowed: dimension n >= 1")
        A_n, b_n, infeasible = _normalise(A_arr, b_arr)
        if infeasible:
            A_n, b_n = np.zeros((1, dim)), np.array([-1.0])
        A_n.setflags(write=False)
        b_n.setflags(write=False)
        self._A, self._b = A_n, b_n
        self._n: int = int(dim)
        self._minimal = False

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_box(cls, lower: ArrayLike, upper: ArrayLike) -> Polytope:
        """The box ``lower <= x <= upper`` (entries may be infinite to leave a side open)."""
        lo = np.asarray(lower, dtype=float).ravel()
        hi = np.asarray(upper, dtype=float).ravel()
        if lo.shape != hi.shape:
            raise ValueError(
                f"upper: got shape {hi.shape}; allowed: the same shape as lower {lo.shape}"
            )
        if np.any(lo > hi):
            raise ValueError(f"lower: got {lo} > upper {hi}; allowed: lower <= upper entrywise")
        n = lo.size
        eye = np.eye(n)
        return cls(np.vstack([eye, -eye]), np.concatenate([hi, -lo]), n=n)

    @classmethod
    def from_symmetric_box(cls, half_widths: ArrayLike) -> Polytope:
        """The box ``|x_i| <= half_widths_i``."""
        h = np.asarray(half_widths, dtype=float).ravel()
        if np.any(h < 0):
            raise ValueError(f"half_widths: got {h}; allowed: non-negative numbers")
        return cls.from_box(-h, h)

    @classmethod
    def full_space(cls, n: int) -> Polytope:
        """The whole of ``R^n`` (no rows)."""
        return cls(np.zeros((0, n)), np.zeros(0), n=n)

    @classmethod
    def from_vertices(cls, V: np.ndarray) -> Polytope:
        """Convex hull of the rows of ``V``.

        Full-dimensional point sets go through qhull (robust in floating point; coplanar
        triangle facets are merged by redundancy removal), others through cddlib's V->H.
        """
        from scipy.spatial import ConvexHull, QhullError

        V = _as_matrix(V, "V")
        n = V.shape[1]
        if n == 1:
            return cls.from_box([V.min()], [V.max()])
        try:
            hull = ConvexHull(V)
            eq = hull.equations  # normal @ x + offset <= 0
            return cls(eq[:, :n], -eq[:, n], n=n).minimal()
        except (QhullError, ValueError):
            pass
        mat = cdd.matrix_from_array(
            np.hstack([np.ones((V.shape[0], 1)), V]).tolist(), rep_type=cdd.RepType.GENERATOR
        )
        poly = cdd.polyhedron_from_matrix(mat)
        H = cdd.copy_inequalities(poly)
        arr = np.array(H.array, dtype=float).reshape(-1, n + 1)
        lin = set(H.lin_set)
        rows_A, rows_b = [], []
        for i, row in enumerate(arr):
            # cdd's row [c, d] means c + d x >= 0, i.e. -d x <= c
            rows_A.append(-row[1:])
            rows_b.append(row[0])
            if i in lin:
                rows_A.append(row[1:])
                rows_b.append(-row[0])
        return cls(np.array(rows_A).reshape(-1, n), np.array(rows_b), n=n)

    # ------------------------------------------------------------------ basic properties
    @property
    def A(self) -> np.ndarray:
        """Unit-norm constraint normals, shape (k, n) (read-only)."""
        return self._A

    @property
    def b(self) -> np.ndarray:
        """Right-hand sides, shape (k,) (read-only)."""
        return self._b

    @property
    def n(self) -> int:
        """Dimension of the ambient space."""
        return self._n

    @property
    def n_facets(self) -> int:
        """Number of stored rows (facets once :meth:`minimal` has been applied)."""
        return int(self._A.shape[0])

    def __repr__(self) -> str:
        return f"Polytope(n={self._n}, rows={self.n_facets})"

    def contains(self, x: ArrayLike, tol: float = FEAS_TOL) -> bool | np.ndarray:
        """Whether ``x`` (shape (n,) or (N, n)) satisfies every row up to ``tol``."""
        X = np.asarray(x, dtype=float)
        single = X.ndim == 1
        X = np.atleast_2d(X)
        if X.shape[1] != self._n:
            raise ValueError(f"x: got dimension {X.shape[1]}; allowed: {self._n}")
        ok = np.all(X @ self._A.T <= self._b + tol, axis=1)
        return bool(ok[0]) if single else ok

    # ------------------------------------------------------------------ LP-based queries
    def chebyshev(self) -> tuple[np.ndarray | None, float]:
        """Chebyshev centre and radius (distance units).

        Returns ``(None, -inf)`` when empty and ``(x, inf)`` when the radius is unbounded.
        """
        k, n = self._A.shape
        if k == 0:
            return np.zeros(n), np.inf
        # variables (x, r): a_i x + r <= b_i (rows are unit norm)
        A_ub = np.hstack([self._A, np.ones((k, 1))])
        c = np.zeros(n + 1)
        c[-1] = 1.0
        res = solve_lp(c, A_ub, self._b.copy(), bounds=(None, None), maximize=True)
        if res.status == "unbounded":
            return None, np.inf
        if res.status != "optimal" or res.x is None:
            return None, -np.inf
        x, r = res.x[:n], float(res.x[n])
        return x, r

    def is_empty(self, tol: float = EMPTY_TOL) -> bool:
        """True when the Chebyshev radius is ``<= tol`` (empty or without interior)."""
        _, r = self.chebyshev()
        return r <= tol

    def is_feasible(self) -> bool:
        """True when some point satisfies every row (a lower-dimensional set counts)."""
        if self.n_facets == 0:
            return True
        res = solve_lp(np.zeros(self._n), self._A, self._b + FEAS_TOL)
        return res.status == "optimal"

    def support(self, directions: np.ndarray) -> np.ndarray:
        """Support function ``h(d) = max_{x in P} d @ x`` for each row of ``directions``.

        Closed form for an axis-aligned box, otherwise one LP per direction; ``inf`` when the
        polytope is unbounded in that direction, ``-inf`` when it is empty.
        """
        D = np.atleast_2d(np.asarray(directions, dtype=float))
        if D.shape[1] != self._n:
            raise ValueError(f"directions: got dimension {D.shape[1]}; allowed: {self._n}")
        box = self.as_box()
        if box is not None:
            lo, hi = box
            return np.asarray(np.where(D > 0, D * hi, D * lo).sum(axis=1))
        out = np.empty(D.shape[0])
        for i, d in enumerate(D):
            res = solve_lp(d, self._A, self._b, maximize=True)
            if res.status == "optimal":
                out[i] = res.value
            elif res.status == "unbounded":
                out[i] = np.inf
            else:
                out[i] = -np.inf
        return out

    def as_box(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(lower, upper)`` when the rows are exactly a bounded axis-aligned box, else None."""
        n = self._n
        if self.n_facets != 2 * n:
            return None
        lo, hi = np.full(n, np.nan), np.full(n, np.nan)
        for a, bi in zip(self._A, self._b, strict=True):
            j = int(np.argmax(np.abs(a)))
            if abs(abs(a[j]) - 1.0) > 1e-12 or np.count_nonzero(np.abs(a) > 1e-14) != 1:
                return None
            if a[j] > 0:
                if not np.isnan(hi[j]):
                    return None
                hi[j] = bi
            else:
                if not np.isnan(lo[j]):
                    return None
                lo[j] = -bi
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
            return None
        return lo, hi

    def is_bounded(self) -> bool:
        """True when the polyhedron is bounded (and non-empty).

        Bounded iff the recession cone ``{d : A d <= 0}`` is ``{0}``; checked by one LP per
        coordinate direction and sign on the cone cut by ``|d_i| <= 1``.
        """
        if not self.is_feasible():
            return False
        n = self._n
        if self.n_facets <= n:
            return False
        for j in range(n):
            for s in (1.0, -1.0):
                c = np.zeros(n)
                c[j] = s
                res = solve_lp(
                    c, self._A, np.zeros(self.n_facets), bounds=[(-1.0, 1.0)] * n, maximize=True
                )
                if res.status != "optimal" or res.value > 1e-9:
                    return False
        return True

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Tightest axis-aligned box (entries may be infinite)."""
        eye = np.eye(self._n)
        hi = self.support(eye)
        lo = -self.support(-eye)
        return lo, hi

    # ------------------------------------------------------------------ set operations
    def intersect(self, other: Polytope) -> Polytope:
        """Intersection (rows stacked, not simplified)."""
        self._check_dim(other, "other")
        A = np.vstack([self._A, other.A])
        return Polytope(A, np.concatenate([self._b, other.b]), n=self._n)

    def inverse_map(self, M: np.ndarray, c: np.ndarray | None = None) -> Polytope:
        """Preimage ``{x : M x + c in P}``; ``M`` has shape (n, n_x)."""
        M = _as_matrix(M, "M")
        if M.shape[0] != self._n:
            raise ValueError(f"M: got {M.shape[0]} rows; allowed: {self._n} (the set dimension)")
        c_vec = np.zeros(self._n) if c is None else np.asarray(c, dtype=float).ravel()
        if c_vec.shape[0] != self._n:
            raise ValueError(f"c: got length {c_vec.shape[0]}; allowed: {self._n}")
        return Polytope(self._A @ M, self._b - self._A @ c_vec, n=M.shape[1])

    def pontryagin_diff(self, other: Polytope) -> Polytope:
        """Pontryagin difference ``P ⊖ Q = {x : x + q in P for all q in Q}`` (exact, row-wise)."""
        self._check_dim(other, "other")
        h = other.support(self._A) if self.n_facets else np.zeros(0)
        if np.any(~np.isfinite(h)):
            raise ValueError("other: got an unbounded or empty set; allowed: a bounded polytope")
        return Polytope(self._A, self._b - h, n=self._n)

    def pontryagin_diff_box(self, half_widths: ArrayLike) -> Polytope:
        """``P ⊖ {|q_i| <= half_widths_i}`` in closed form."""
        h = np.asarray(half_widths, dtype=float).ravel()
        if h.shape[0] != self._n or np.any(h < 0):
            raise ValueError(f"half_widths: got {h}; allowed: {self._n} non-negative numbers")
        return Polytope(self._A, self._b - np.abs(self._A) @ h, n=self._n)

    def shrink(self, margin: float) -> Polytope:
        """``P ⊖ (margin-ball)``: every right-hand side reduced by ``margin`` (rows are unit)."""
        return Polytope(self._A, self._b - margin, n=self._n)

    def slice(self, dims: Sequence[int], values: ArrayLike) -> Polytope:
        """Section at ``x[dims] = values``, in the remaining coordinates (order kept)."""
        dims = [int(d) for d in dims]
        vals = np.asarray(values, dtype=float).ravel()
        if len(dims) != vals.size or len(set(dims)) != len(dims):
            raise ValueError(f"dims: got {dims}; allowed: distinct indices, one per value")
        if any(d < 0 or d >= self._n for d in dims):
            raise ValueError(f"dims: got {dims}; allowed: indices in [0, {self._n})")
        rest = [j for j in range(self._n) if j not in dims]
        if not rest:
            raise ValueError("dims: got every coordinate; allowed: leave at least one free")
        return Polytope(self._A[:, rest], self._b - self._A[:, dims] @ vals, n=len(rest))

    def contains_polytope(self, other: Polytope, tol: float = REDUNDANCY_TOL) -> bool:
        """Whether ``other ⊆ self`` (one LP per row of ``self``); an empty ``other`` is inside."""
        self._check_dim(other, "other")
        if not other.is_feasible():
            return True
        h = other.support(self._A) if self.n_facets else np.zeros(0)
        return bool(np.all(h <= self._b + tol))

    def _check_dim(self, other: Polytope, name: str) -> None:
        if not isinstance(other, Polytope):
            raise ValueError(f"{name}: got {type(other).__name__}; allowed: a Polytope")
        if other.n != self._n:
            raise ValueError(f"{name}: got dimension {other.n}; allowed: {self._n}")

    # ------------------------------------------------------------------ redundancy
    def minimal(self, context: Polytope | None = None) -> Polytope:
        """Remove redundant rows by LP (HiGHS).

        Parameters
        ----------
        context : Polytope, optional
            Rows redundant on ``context ∩ self`` are dropped too; the context's own rows are not
            part of the result (used for the reference domain ``C``).

        Returns
        -------
        Polytope
            Same set (on ``context``), irredundant rows; the canonical empty polytope
            ``0 x <= -1`` when the intersection is empty.
        """
        if context is not None:
            self._check_dim(context, "context")
        if self._minimal and context is None:
            return self
        A, b = _dedupe(self._A, self._b)
        if A.shape[0] == 0:
            return self
        CA = context.A if context is not None else np.zeros((0, self._n))
        Cb = context.b if context is not None else np.zeros(0)
        keep = irredundant_rows(A, b, CA, Cb)
        if keep is None:
            out = Polytope(np.zeros((1, self._n)), np.array([-1.0]), n=self._n)
        else:
            out = Polytope(A[keep], b[keep], n=self._n)
        if context is None:
            out._minimal = True
        return out

    # ------------------------------------------------------------------ projection
    def project(
        self,
        keep: Sequence[int],
        context: Polytope | None = None,
        method: str = "auto",
        fm_cap: int = FM_CANDIDATE_CAP,
        deadline: float | None = None,
    ) -> Polytope:
        """Projection onto the coordinates ``keep`` (in that order).

        ``deadline`` (a :func:`time.perf_counter` value) makes it raise
        :class:`DeadlineExceeded` once passed.

        Parameters
        ----------
        keep : sequence of int
            Coordinates kept.
        context : Polytope, optional
            A polytope in the kept coordinates; rows redundant on ``context`` are pruned after
            every elimination (the result is then exact only on ``context``).
        method : {"auto", "fm", "vertex"}
            Fourier–Motzkin with LP pruning after every elimination; "vertex" projects the
            vertices (cddlib) and takes their hull (needs a bounded set); "auto" runs FM and
            switches to "vertex" when one elimination would create more than ``fm_cap`` rows.
        """
        keep = [int(k) for k in keep]
        if len(set(keep)) != len(keep) or any(k < 0 or k >= self._n for k in keep):
            raise ValueError(f"keep: got {keep}; allowed: distinct indices in [0, {self._n})")
        if method not in ("auto", "fm", "vertex"):
            raise ValueError(f"method: got {method!r}; allowed: 'auto', 'fm' or 'vertex'")
        if context is not None and context.n != len(keep):
            raise ValueError(f"context: got dimension {context.n}; allowed: {len(keep)}")
        elim = [j for j in range(self._n) if j not in keep]
        order = keep + elim
        A = self._A[:, order]
        b = self._b.copy()
        nk = len(keep)
        if method == "vertex":
            return _project_vertex(Polytope(A, b, n=self._n), nk)
        # ancestors (original rows each row is a combination of) for Chernikov's rule: after
        # k eliminations a row built from more than k + 1 original rows is redundant
        anc = np.eye(A.shape[0], dtype=bool)
        for step in range(len(elim)):
            check_deadline(deadline)
            col = A.shape[1] - 1
            cand = fm_eliminate(A, b, anc, col, step + 1, cap=fm_cap)
            if cand is None:
                if method == "fm":
                    raise ValueError(
                        f"method: 'fm' would create more than fm_cap={fm_cap} rows; "
                        "allowed: 'auto' or 'vertex' for this projection"
                    )
                try:
                    if A.shape[1] > VERTEX_FALLBACK_MAX_DIM and method == "auto":
                        # cddlib's enumeration cannot be interrupted and grows fast with the
                        # dimension: stay with FM, which honours the deadline
                        raise ValueError("dimension too high for the vertex fallback")
                    return _project_vertex(Polytope(A, b, n=A.shape[1]), nk)
                except ValueError:
                    # floating-point vertex enumeration failed its checks: FM is exact, only
                    # slower, so carry on without the cap (the deadline still applies)
                    check_deadline(deadline)
                    cand = fm_eliminate(A, b, anc, col, step + 1, cap=_NO_CAP)
                    if cand is None:
                        raise ValueError(f"projection: more than {_NO_CAP} FM rows") from None
            A, b, anc = cand
            norms = np.linalg.norm(A, axis=1)
            zero = norms <= ZERO_ROW_TOL
            if np.any(b[zero] < -FEAS_TOL):
                return Polytope(np.zeros((1, nk)), np.array([-1.0]), n=nk)
            A, b, anc = A[~zero] / norms[~zero, None], b[~zero] / norms[~zero], anc[~zero]
            idx = _dedupe_idx(A, b)
            A, b, anc = A[idx], b[idx], anc[idx]
            ctx_A = np.zeros((0, A.shape[1]))
            ctx_b = np.zeros(0)
            if context is not None:
                ctx_A = np.hstack([context.A, np.zeros((context.n_facets, A.shape[1] - nk))])
                ctx_b = context.b
            if A.shape[0]:
                kept = irredundant_rows(A, b, ctx_A, ctx_b, deadline=deadline)
                if kept is None:
                    return Polytope(np.zeros((1, nk)), np.array([-1.0]), n=nk)
                A, b, anc = A[kept], b[kept], anc[kept]
        return Polytope(A.reshape(-1, nk), b, n=nk)

    # ------------------------------------------------------------------ vertices
    def vertices(self, tol: float = 1e-7) -> np.ndarray:
        """Vertices (rows) by cddlib on the normalised rows, verified afterwards.

        Floating-point cddlib may fail or, on degenerate input, return a wrong vertex set, so
        the rows are first mapped to the bounding box, several cddlib row orders are tried, and a
        result is accepted only when every point satisfies the rows, is active on ``>= n`` of
        them, and the convex hull of the points (qhull) contains the polytope (one LP per hull
        facet that is not a row of the polytope).

        Raises
        ------
        ValueError
            If the polytope is unbounded, or no row order gives a verified vertex set.
        """
        n = self._n
        if self.n_facets == 0:
            raise ValueError("self: got the whole space; allowed: a bounded polytope")
        if not self.is_feasible():
            return np.zeros((0, n))
        lo, hi = self.bounding_box()
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError("self: got an unbounded polyhedron; allowed: a bounded polytope")
        centre = (lo + hi) / 2
        half = np.maximum((hi - lo) / 2, 1e-12)
        scaled = Polytope(self._A * half, self._b - self._A @ centre, n=n)
        for order in (None, *cdd.RowOrderType):
            V = cdd_vertices(scaled.A, scaled.b, order, tol)
            if V is None:
                continue
            if n == 1 or hull_contains(V, scaled.A, scaled.b, scaled.support, tol):
                return np.asarray(centre + V * half)
        raise ValueError(
            "vertices: cddlib gave no verified vertex set for any row order; "
            "allowed: rescale the coordinates or remove redundant rows first"
        )

    def plot(
        self, dims: tuple[int, int] = (0, 1), ax: Any = None, **kwargs: Any
    ) -> Any:  # pragma: no cover
        """Draw the projection onto ``dims`` (lazy matplotlib import)."""
        import matplotlib.pyplot as plt

        V = self.vertices()[:, list(dims)]
        hull = Polytope.from_vertices(V)
        W = hull.vertices()
        c = W.mean(axis=0)
        order = np.argsort(np.arctan2(W[:, 1] - c[1], W[:, 0] - c[0]))
        W = W[order]
        ax = ax or plt.gca()
        ax.fill(W[:, 0], W[:, 1], alpha=kwargs.pop("alpha", 0.3), **kwargs)
        return ax


# ---------------------------------------------------------------------- helpers
def _project_vertex(P: Polytope, nk: int) -> Polytope:
    """Exact projection onto the first ``nk`` coordinates via vertices and a convex hull."""
    V = P.vertices()
    if V.shape[0] == 0:
        return Polytope(np.zeros((1, nk)), np.array([-1.0]), n=nk)
    return Polytope.from_vertices(V[:, :nk]).minimal()


def box_vertices(half_widths: np.ndarray) -> np.ndarray:
    """Vertices of ``{|a_i| <= half_widths_i}`` (one row ``[]`` when the box is 0-dimensional)."""
    h = np.asarray(half_widths, dtype=float).ravel()
    if h.size == 0:
        return np.zeros((1, 0))
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=h.size)))
    V = signs * h
    return np.unique(V, axis=0)
