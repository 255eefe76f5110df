"""Array-level algorithms on H-representations ``{x : A x <= b}``, the core of :class:`Polytope`.

* :func:`irredundant_rows` — Clarkson's redundancy removal (rays from an interior point find
  irredundant rows for free; every other row costs one LP over the rows already known);
* :func:`fm_eliminate` — one Fourier–Motzkin elimination step with Chernikov's rule;
* :func:`cdd_vertices` and :func:`hull_contains` — one cddlib vertex enumeration and the checks
  a vertex set must pass before it is trusted (floating-point cddlib can silently return a wrong
  vertex set on degenerate input, see ``docs/invariant_sets.md``).

The functions take and return plain arrays with unit-norm rows; the user-facing API is the set of
:class:`~invariant_sets.polytope.Polytope` methods (``minimal``, ``project``, ``vertices``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeAlias

import cdd
import numpy as np

from ._lp import solve_lp
from .tolerances import EMPTY_TOL, FEAS_TOL, REDUNDANCY_TOL

__all__ = [
    "DeadlineExceeded",
    "cdd_vertices",
    "check_deadline",
    "fm_eliminate",
    "hull_contains",
    "interior_point",
    "irredundant_rows",
]

#: Row-order argument of cddlib: ``None`` for its default order, else a ``cdd.RowOrderType``.
RowOrder: TypeAlias = cdd.RowOrderType | None


class DeadlineExceeded(RuntimeError):
    """Raised inside long operations when the caller's wall-clock deadline has passed."""


def check_deadline(deadline: float | None) -> None:
    """Raise :class:`DeadlineExceeded` once ``time.perf_counter()`` is past ``deadline``."""
    if deadline is not None and time.perf_counter() > deadline:
        raise DeadlineExceeded("wall-clock deadline passed")


# ---------------------------------------------------------------------- redundancy
def interior_point(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray | None, float]:
    """Chebyshev centre and radius of ``{A x <= b}`` (unit rows), the radius capped at 1e6.

    The cap keeps the point well defined for unbounded sets. ``(None, -inf)`` when infeasible.
    """
    k, n = A.shape
    A_ub = np.hstack([A, np.ones((k, 1))])
    c = np.zeros(n + 1)
    c[-1] = 1.0
    bounds: list[tuple[float | None, float | None]] = [(None, None)] * n + [(None, 1e6)]
    res = solve_lp(c, A_ub, b, bounds=bounds, maximize=True)
    if res.status != "optimal" or res.x is None:
        return None, -np.inf
    return res.x[:n], float(res.x[n])


def _feasible(A: np.ndarray, b: np.ndarray) -> bool:
    res = solve_lp(np.zeros(A.shape[1]), A, b + FEAS_TOL)
    return res.status == "optimal"


def _redundant_against(
    A: np.ndarray, b: np.ndarray, CA: np.ndarray, Cb: np.ndarray, mask: np.ndarray, i: int
) -> bool:
    """Whether row ``i`` is redundant on the rows ``mask`` of ``A`` and the context rows."""
    res = solve_lp(
        A[i], np.vstack([A[mask], CA, A[i]]), np.concatenate([b[mask], Cb, [b[i] + 1.0]]),
        maximize=True,
    )
    return res.status == "optimal" and res.value <= b[i] + REDUNDANCY_TOL


def _irredundant_rows_plain(
    A: np.ndarray, b: np.ndarray, CA: np.ndarray, Cb: np.ndarray
) -> np.ndarray:
    """One LP per row against all other remaining rows (for sets without interior)."""
    k = A.shape[0]
    active = np.ones(k, dtype=bool)
    for i in range(k):
        active[i] = False
        if not _redundant_against(A, b, CA, Cb, active, i):
            active[i] = True
    return np.flatnonzero(active)


class _Rays:
    """Rays from an interior point ``x0`` of ``{A x <= b} ∩ {CA x <= Cb}``: which row each
    ray crosses first (a row crossed first, strictly before every other row and before the
    context, is irredundant)."""

    def __init__(
        self, A: np.ndarray, b: np.ndarray, CA: np.ndarray, Cb: np.ndarray, x0: np.ndarray
    ) -> None:
        self.A, self.CA, self.Cb, self.x0 = A, CA, Cb, x0
        self.slack0 = b - A @ x0

    def first_hit(self, direction: np.ndarray) -> int | None:
        """The first row of ``A`` crossed along ``x0 + t d`` (None when inconclusive)."""
        A, CA, Cb, x0 = self.A, self.CA, self.Cb, self.x0
        ad = A @ direction
        cd = CA @ direction if CA.shape[0] else np.zeros(0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(ad > 1e-12, self.slack0 / ad, np.inf)
            tc = np.where(cd > 1e-12, (Cb - CA @ x0) / cd, np.inf) if cd.size else cd
        j = int(np.argmin(t))
        tj = t[j]
        if not np.isfinite(tj) or (tc.size and tc.min() < tj):
            return None
        others = np.delete(t, j)
        if others.size and others.min() - tj <= 1e-9 * max(1.0, abs(tj)):
            return None
        return j

    def random_hits(self) -> np.ndarray:
        """Rows hit first by a fixed set of random rays (seeded: results are reproducible)."""
        A, CA, Cb, x0 = self.A, self.CA, self.Cb, self.x0
        k, n = A.shape
        rng = np.random.default_rng(12345)
        n_dir = min(max(8 * n, 2 * k), 4000)
        D = rng.standard_normal((n_dir, n))
        AD = A @ D.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(AD > 1e-12, self.slack0[:, None] / AD, np.inf)
        if CA.shape[0]:
            CD = CA @ D.T
            with np.errstate(divide="ignore", invalid="ignore"):
                tc = np.where(CD > 1e-12, (Cb - CA @ x0)[:, None] / CD, np.inf).min(axis=0)
        else:
            tc = np.full(n_dir, np.inf)
        hit = np.argmin(t, axis=0)
        tmin = t[hit, np.arange(n_dir)]
        second = np.partition(t, 1, axis=0)[1] if k >= 2 else np.full(n_dir, np.inf)
        with np.errstate(invalid="ignore"):
            gap = second - tmin
        ok = np.isfinite(tmin) & (tmin < tc) & (gap > 1e-9 * np.maximum(1.0, tmin))
        return np.asarray(np.unique(hit[ok]))


def _decide_row(
    A: np.ndarray, b: np.ndarray, CA: np.ndarray, Cb: np.ndarray, rays: _Rays,
    status: np.ndarray, i: int,
) -> None:
    """Classify row ``i`` (status 1 keep, -1 redundant), learning irredundant rows on the way.

    One small LP over the rows known to be irredundant: if row ``i`` cannot be violated there it
    is redundant; otherwise the ray to the LP optimum shows the first row it crosses, which is
    irredundant and joins the known rows, and the test repeats.
    """
    k = A.shape[0]
    for _ in range(k + 1):
        I = np.flatnonzero(status == 1)
        LA = np.vstack([A[I], CA, A[i]])
        Lb = np.concatenate([b[I], Cb, [b[i] + 1.0]])
        res = solve_lp(A[i], LA, Lb, maximize=True)
        if res.status == "optimal" and res.value <= b[i] + REDUNDANCY_TOL:
            status[i] = -1
            return
        if res.status != "optimal" or res.x is None:
            # numerically awkward: fall back to the plain test against every other row
            mask = status != -1
            mask[i] = False
            status[i] = -1 if _redundant_against(A, b, CA, Cb, mask, i) else 1
            return
        j = rays.first_hit(res.x - rays.x0)
        if j == i:
            # the LP point is outside row i only: row i is irredundant
            status[i] = 1
            return
        if j is None or status[j] == 1:
            # the ray is inconclusive: decide row i by the plain LP against all rows not yet
            # known to be redundant
            mask = status != -1
            mask[i] = False
            status[i] = -1 if _redundant_against(A, b, CA, Cb, mask, i) else 1
            return
        status[j] = 1


def irredundant_rows(
    A: np.ndarray, b: np.ndarray, CA: np.ndarray, Cb: np.ndarray, deadline: float | None = None
) -> np.ndarray | None:
    """Indices of rows of (A, b) not redundant on {A x <= b} ∩ {CA x <= Cb}; None when empty.

    Clarkson's method: rows hit first by rays from an interior point are irredundant (set I);
    every other row i is tested by one small LP over I ∪ {context} only. If row i can be
    violated there, the ray from the interior point to the LP optimum shows the first row it
    crosses, which is irredundant and joins I, and the test repeats. LPs stay of the size of the
    result rather than of the candidate list.
    """
    k = A.shape[0]
    if k == 0:
        return np.zeros(0, dtype=int)
    fullA = np.vstack([A, CA])
    fullb = np.concatenate([b, Cb])
    x0, r = interior_point(fullA, fullb)
    if x0 is None:
        return None
    if r <= EMPTY_TOL:
        if not _feasible(fullA, fullb):
            return None
        return _irredundant_rows_plain(A, b, CA, Cb)
    rays = _Rays(A, b, CA, Cb, x0)
    status = np.zeros(k, dtype=int)  # 0 unknown, 1 keep, -1 redundant
    status[rays.random_hits()] = 1
    for count, i in enumerate(np.flatnonzero(status == 0)):
        if count % 64 == 0:
            check_deadline(deadline)
        if status[i] != 0:
            continue  # became known as irredundant through a ray of an earlier test
        _decide_row(A, b, CA, Cb, rays, status, int(i))
    return np.flatnonzero(status == 1)


# ---------------------------------------------------------------------- Fourier–Motzkin
def fm_eliminate(
    A: np.ndarray, b: np.ndarray, anc: np.ndarray, col: int, n_elim: int, cap: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Eliminate column ``col`` by Fourier–Motzkin; None if over ``cap`` candidate rows.

    ``anc[i]`` marks the original rows that row ``i`` combines. Combinations whose ancestor set
    has more than ``n_elim + 1`` original rows are dropped (Chernikov's rule: they are
    redundant).
    """
    c = A[:, col]
    pos = np.flatnonzero(c > 1e-13)
    neg = np.flatnonzero(c < -1e-13)
    zer = np.flatnonzero(np.abs(c) <= 1e-13)
    rest = [j for j in range(A.shape[1]) if j != col]
    new_A = [A[zer][:, rest]]
    new_b = [b[zer]]
    new_anc = [anc[zer]]
    if len(pos) and len(neg):
        P_anc = anc[pos]
        N_anc = anc[neg]
        # ancestor count of each pair without forming the full boolean tensor
        counts = (
            P_anc.sum(axis=1)[:, None] + N_anc.sum(axis=1)[None, :]
            - P_anc.astype(np.int32) @ N_anc.T.astype(np.int32)
        )
        ip, jn = np.nonzero(counts <= n_elim + 1)
        if ip.size + zer.size > cap:
            return None
        # row_p / c_p + row_n / |c_n| eliminates the column
        Ap = A[pos][:, rest] / c[pos, None]
        bp = b[pos] / c[pos]
        An = A[neg][:, rest] / -c[neg, None]
        bn = b[neg] / -c[neg]
        new_A.append(Ap[ip] + An[jn])
        new_b.append(bp[ip] + bn[jn])
        new_anc.append(P_anc[ip] | N_anc[jn])
    return np.vstack(new_A), np.concatenate(new_b), np.vstack(new_anc)


# ---------------------------------------------------------------------- vertices
def cdd_vertices(A: np.ndarray, b: np.ndarray, order: RowOrder, tol: float) -> np.ndarray | None:
    """Vertices of the bounded set ``{A x <= b}`` by cddlib with one row order, or None.

    None when cddlib fails, reports rays or lines, or returns a point that is infeasible or
    active on fewer than ``n`` rows (by ``tol``).
    """
    n = A.shape[1]
    mat = cdd.matrix_from_array(
        np.hstack([b[:, None], -A]).tolist(), rep_type=cdd.RepType.INEQUALITY
    )
    try:
        if order is None:
            poly = cdd.polyhedron_from_matrix(mat)
        else:
            poly = cdd.polyhedron_from_matrix(mat, row_order=order)
        gen = cdd.copy_generators(poly)
    except RuntimeError:
        return None
    arr = np.array(gen.array, dtype=float).reshape(-1, n + 1)
    if arr.shape[0] == 0 or len(gen.lin_set) or np.any(arr[:, 0] < 0.5):
        return None
    V = arr[:, 1:]
    slack = b[None, :] - V @ A.T
    if np.any(slack < -tol) or np.any(np.sum(slack <= tol, axis=1) < n):
        return None
    return V


def hull_contains(
    V: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    support: Callable[[np.ndarray], np.ndarray],
    tol: float,
) -> bool:
    """Whether conv(V) ⊇ {A x <= b}, via the facets of conv(V) from qhull.

    ``support(D)`` is the support function of ``{A x <= b}`` for the rows of ``D``; facets of the
    hull that coincide with a row of ``A`` hold trivially and are not tested.
    """
    from scipy.spatial import ConvexHull, QhullError

    n = A.shape[1]
    if V.shape[0] < n + 1:
        return False
    try:
        hull = ConvexHull(V)
    except (QhullError, ValueError):
        return False
    eq = np.unique(np.round(hull.equations, 9), axis=0)
    normals = eq[:, :n]
    nrm = np.linalg.norm(normals, axis=1)
    normals, offsets = normals / nrm[:, None], -eq[:, n] / nrm
    d = np.linalg.norm(normals[:, None, :] - A[None, :, :], axis=2)
    same = (d <= 1e-7) & (np.abs(offsets[:, None] - b[None, :]) <= 1e-7)
    rest = ~np.any(same, axis=1)
    if not np.any(rest):
        return True
    h = support(normals[rest])
    return bool(np.all(h <= offsets[rest] + tol))
