"""Independent verification of robust control invariance.

This module shares no code with the algorithms that build the sets: it has its own row
normalisation, its own LP calls (HiGHS through :func:`scipy.optimize.linprog` with its own options),
its own vertex enumeration (cddlib) and computes the disturbance tightening from the *vertices* of
W rather than by LP. It imports nothing from the rest of :mod:`invariant_sets` except the tolerance
constants.

Claim checked: ``R = C ∩ P`` is RCI for each model. ``R`` is enumerated by its vertices ``v``; for
every vertex, every vertex ``a`` of the known-input box and every model, an LP looks for ``u`` with
``U_A u <= U_b``, ``Y_u u <= Y_b - Y_z v - Y_a a`` and the largest ``t`` such that
``A (F v + G u + E_a a) + h_W(A E_w) + t <= b`` (unit rows). By convexity of the set of feasible
``(z, a, u)``, the vertices cover the whole of ``R`` times the box. The margins are then recomputed
in floating point from the returned ``u`` (not read from the LP objective). The per-vertex LPs of
one (model, a) pair are solved together as one block-separable LP (maximising the sum of the
independent slacks maximises each), which is much faster than separate solver calls; the count
``n_lps`` reports the number of (vertex, a, model) subproblems.

A set built for the stricter ∃u∀a game passes too (its one ``u`` is a feasible witness for every
``a``).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cdd
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection

from .tolerances import VERIFY_TOL

__all__ = ["VerificationResult", "verify_rci", "verify_rci_systems"]

_VERIFY_HIGHS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
_CHUNK = 400


def _jsonable_number(x: Any) -> Any:
    """Arrays as lists, non-finite floats as strings (JSON has neither)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, float) and not np.isfinite(x):
        return str(x)
    return x


@dataclass(frozen=True)
class VerificationResult:
    """Outcome of :func:`verify_rci`.

    Attributes
    ----------
    passed : bool
        True when every check held.
    worst_margin : float
        Smallest slack of the successor constraints over all vertices, box vertices and models,
        as a distance on the unit-normalised rows of ``P`` (caller units). Positive = inside.
    worst_vertex, worst_a, worst_model :
        Where the worst margin occurs (state vertex, known-input vertex, model index).
    n_lps : int
        Number of (vertex, a-vertex, model) LP subproblems solved.
    n_vertices : int
        Vertices of ``C ∩ P``.
    nonempty, bounded : bool
        Whether ``C ∩ P`` has at least one vertex / no rays.
    S_margin : float
        ``min(S_b - S_A v)`` over vertices (unit rows), ``inf`` when no ``S`` was given.
    input_violation : float
        Largest violation of ``U`` and ``Y`` by the returned inputs (should be <= tol).
    message : str
        Human-readable verdict.
    """

    passed: bool
    worst_margin: float
    worst_vertex: np.ndarray | None
    worst_a: np.ndarray | None
    worst_model: int | None
    n_lps: int
    n_vertices: int
    nonempty: bool
    bounded: bool
    S_margin: float
    input_violation: float
    message: str
    tol: float = VERIFY_TOL
    wall_time_s: float = 0.0
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly summary."""
        conv = _jsonable_number
        return {
            "passed": bool(self.passed),
            "worst_margin": conv(float(self.worst_margin)),
            "worst_vertex": conv(self.worst_vertex),
            "worst_a": conv(self.worst_a),
            "worst_model": self.worst_model,
            "n_lps": int(self.n_lps),
            "n_vertices": int(self.n_vertices),
            "nonempty": bool(self.nonempty),
            "bounded": bool(self.bounded),
            "S_margin": conv(float(self.S_margin)),
            "input_violation": conv(float(self.input_violation)),
            "tol": float(self.tol),
            "message": self.message,
        }


def _unit_rows(A: ArrayLike, b: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    A = np.atleast_2d(np.asarray(A, float))
    b = np.asarray(b, float).ravel()
    nrm = np.linalg.norm(A, axis=1)
    if np.any(nrm == 0):
        bad = b[nrm == 0]
        if np.any(bad < 0):
            return np.zeros((1, A.shape[1])), np.array([-1.0])
        A, b, nrm = A[nrm > 0], b[nrm > 0], nrm[nrm > 0]
    return A / nrm[:, None], b / nrm


def _max_lp(c: np.ndarray, A: np.ndarray, b: np.ndarray) -> Any:
    """``max c x`` over ``{A x <= b}`` (free variables) by scipy's HiGHS with the verifier's
    tolerances; the scipy result object (``-fun`` is the maximum)."""
    return linprog(-c, A_ub=A, b_ub=b, bounds=[(None, None)] * c.size, method="highs",
                   options=_VERIFY_HIGHS)


def _cdd_vertices(
    A: np.ndarray, b: np.ndarray, row_order: cdd.RowOrderType | None
) -> tuple[np.ndarray, bool]:
    n = A.shape[1]
    mat = cdd.matrix_from_array(
        np.hstack([b[:, None], -A]).tolist(), rep_type=cdd.RepType.INEQUALITY
    )
    if row_order is None:
        poly = cdd.polyhedron_from_matrix(mat)
    else:
        poly = cdd.polyhedron_from_matrix(mat, row_order=row_order)
    gen = cdd.copy_generators(poly)
    arr = np.array(gen.array, dtype=float).reshape(-1, n + 1)
    bounded = len(gen.lin_set) == 0 and bool(np.all(arr[:, 0] > 0.5)) if arr.size else True
    pts = arr[arr[:, 0] > 0.5, 1:] if arr.size else np.zeros((0, n))
    return pts, bounded


def _hull_is_complete(V: np.ndarray, A: np.ndarray, b: np.ndarray, tol: float) -> bool:
    """True when conv(V) ⊇ {A x <= b}: every facet of conv(V) (qhull) is a row of (A, b) or
    is shown by LP to hold on the whole set."""
    n = A.shape[1]
    if V.shape[0] < n + 1:
        return False
    try:
        hull = ConvexHull(V)
    except Exception:  # noqa: BLE001 - qhull raises its own error types on flat input
        return False
    eqs = np.unique(np.round(hull.equations, 9), axis=0)
    for eq in eqs:
        nrm, off = eq[:n], -eq[n]
        scale = np.linalg.norm(nrm)
        nrm, off = nrm / scale, off / scale
        match = np.linalg.norm(A - nrm, axis=1) <= 1e-7
        if np.any(match & (np.abs(b - off) <= 1e-7 * max(1.0, abs(off)))):
            continue
        res = _max_lp(nrm, A, b)
        if res.status != 0 or -res.fun > off + tol:
            return False
    return True


def _bounding_box(
    A: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, None] | tuple[None, None, tuple[bool, str]]:
    """``(lo, hi, None)``, or ``(None, None, (bounded, note))`` when an LP shows the set is empty
    or unbounded, or fails."""
    n = A.shape[1]
    lo, hi = np.empty(n), np.empty(n)
    for j in range(n):
        for sgn in (1.0, -1.0):
            c = np.zeros(n)
            c[j] = -sgn
            res = linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * n, method="highs",
                          options=_VERIFY_HIGHS)
            if res.status == 2:
                return None, None, (True, "empty")
            if res.status == 3:
                return None, None, (False, "unbounded")
            if res.status != 0:
                return None, None, (True, f"bounding-box LP failed (status {res.status})")
            if sgn > 0:
                hi[j] = -res.fun
            else:
                lo[j] = res.fun
    return lo, hi, None


def _drop_redundant(As: np.ndarray, bs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows that own LPs show redundant are dropped before enumeration.

    Near-duplicate rows are what makes floating-point cddlib fail. Dropping a row can only
    enlarge the enumerated set (if the test errs), which keeps the vertex check sound; the
    successor target keeps every row.
    """
    n = As.shape[1]
    keep = np.ones(As.shape[0], dtype=bool)
    for i in range(As.shape[0]):
        keep[i] = False
        res = linprog(-As[i], A_ub=np.vstack([As[keep], As[i]]),
                      b_ub=np.append(bs[keep], bs[i] + 1.0), bounds=[(None, None)] * n,
                      method="highs", options=_VERIFY_HIGHS)
        if not (res.status == 0 and -res.fun <= bs[i] + 1e-10):
            keep[i] = True
    return As[keep], bs[keep]


def _vertex_candidates(As: np.ndarray, bs: np.ndarray) -> Iterator[tuple[np.ndarray, bool, str]]:
    """Candidate vertex sets ``(V, bounded, how)``: cddlib in every row order, then qhull from
    a Chebyshev centre (own LP) as a last resort."""
    n = As.shape[1]
    for ro in [None, *list(cdd.RowOrderType)]:
        try:
            yield (*_cdd_vertices(As, bs, ro), f"cddlib row order {ro}")
        except RuntimeError:
            continue
    k = As.shape[0]
    res = linprog(np.r_[np.zeros(n), -1.0], A_ub=np.hstack([As, np.ones((k, 1))]), b_ub=bs,
                  bounds=[(None, None)] * n + [(0, None)], method="highs")
    if res.status == 0 and res.x[-1] > 1e-9:
        try:
            hs = HalfspaceIntersection(np.hstack([As, -bs[:, None]]), res.x[:n])
            yield np.unique(hs.intersections, axis=0), True, "qhull"
        except Exception:  # noqa: BLE001 - qhull raises its own error types
            return


def _is_vertex_set(Vs: np.ndarray, As: np.ndarray, bs: np.ndarray) -> bool:
    """Every point feasible and active on >= n rows, and its hull provably covers the set."""
    n = As.shape[1]
    slack = bs[None, :] - Vs @ As.T
    if np.min(slack) < -1e-7 or np.min(np.sum(slack <= 1e-7, axis=1)) < n:
        return False
    return _hull_is_complete(Vs, As, bs, 1e-9)


def _enumerate_vertices(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, bool, str]:
    """Vertices of the bounded set {A x <= b} by cddlib, checked; returns (V, bounded, note).

    Floating-point cddlib can fail ("numerical inconsistency") or silently return a wrong vertex
    set on degenerate input, so the coordinates are first mapped to the bounding box (own LPs),
    several row orders are tried, and a result is accepted only when every point is feasible and
    active on >= n rows and its convex hull (qhull) provably contains the set.
    """
    n = A.shape[1]
    lo, hi, failure = _bounding_box(A, b)
    if lo is None or hi is None:
        bounded, note = failure if failure is not None else (True, "bounding box")
        return np.zeros((0, n)), bounded, note
    if n == 1:
        # an interval: its end points are the bounding-box LP values
        return np.unique(np.array([[lo[0]], [hi[0]]]), axis=0), True, "interval"
    centre = (hi + lo) / 2
    half = np.maximum((hi - lo) / 2, 1e-12)
    As = A * half[None, :]
    bs = b - A @ centre
    nrm = np.linalg.norm(As, axis=1)
    As, bs = As / nrm[:, None], bs / nrm
    # cddlib on every row first: most sets enumerate at once, and the result is accepted only by
    # the same check as below; the redundant rows (one LP each) are dropped only when it fails.
    # (The bounding box is finite, so rays here are a numerical failure, not unboundedness.)
    try:
        Vs, bounded = _cdd_vertices(As, bs, None)
        if bounded and Vs.shape[0] and _is_vertex_set(Vs, As, bs):
            return centre + Vs * half, True, "cddlib, every row"
    except RuntimeError:
        pass
    As, bs = _drop_redundant(As, bs)
    for Vs, bounded, how in _vertex_candidates(As, bs):
        if not bounded:
            return np.zeros((0, n)), False, "unbounded (cddlib rays)"
        if Vs.shape[0] == 0 or not _is_vertex_set(Vs, As, bs):
            continue
        return centre + Vs * half, True, how
    return np.zeros((0, n)), True, "vertex enumeration failed (cddlib and qhull)"


def _vertices_of_W(W_A: np.ndarray, W_b: np.ndarray) -> np.ndarray:
    A, b = _unit_rows(W_A, W_b)
    V, bounded, _ = _enumerate_vertices(A, b)
    if not bounded or V.shape[0] == 0:
        raise ValueError("W_A, W_b: got an unbounded or empty W; allowed: a bounded polytope")
    return V


def _support_W(W_A: np.ndarray, W_b: np.ndarray, D: np.ndarray) -> np.ndarray:
    """max over W of each row of D: from W's vertices, or one LP per row when W is flat."""
    try:
        Wv = _vertices_of_W(W_A, W_b)
        return np.asarray(np.max(D @ Wv.T, axis=1))
    except ValueError:
        pass
    out = np.empty(D.shape[0])
    for i, d in enumerate(D):
        res = _max_lp(d, W_A, W_b)
        if res.status != 0:
            raise ValueError("W_A, W_b: got an unbounded or empty W; allowed: a bounded polytope")
        out[i] = -res.fun
    return out


def _box_corners(a_max: np.ndarray) -> np.ndarray:
    a_max = np.asarray(a_max, float).ravel()
    if a_max.size == 0:
        return np.zeros((1, 0))
    return np.unique(
        np.array(list(itertools.product((-1.0, 1.0), repeat=a_max.size))) * a_max, axis=0
    )


@dataclass(frozen=True)
class _Model:
    F: np.ndarray
    G: np.ndarray
    E_a: np.ndarray
    a_max: np.ndarray
    E_w: np.ndarray
    W_A: np.ndarray
    W_b: np.ndarray
    U_A: np.ndarray
    U_b: np.ndarray
    Y_z: np.ndarray
    Y_u: np.ndarray
    Y_a: np.ndarray
    Y_b: np.ndarray


def _model_from(obj: Any) -> _Model:
    """Accept any object (or mapping) with the LinearSystem field names."""

    def get(k: str) -> Any:
        return obj[k] if isinstance(obj, dict) else getattr(obj, k)

    def arr(k: str) -> np.ndarray:
        return np.asarray(get(k), dtype=float)

    F = arr("F")
    n = F.shape[0]
    G = arr("G").reshape(n, -1)
    m = G.shape[1]
    E_a = arr("E_a").reshape(n, -1)
    p = E_a.shape[1]

    def opt(k: str, shape: tuple[int, ...]) -> np.ndarray:
        try:
            v = get(k)
        except (KeyError, AttributeError):
            v = None
        if v is None:
            return np.zeros(shape)
        v = np.asarray(v, float)
        return v.reshape(shape) if v.size == 0 else v

    Y_b = opt("Y_b", (0,)).ravel()
    ny = Y_b.size
    return _Model(
        F=F, G=G, E_a=E_a, a_max=arr("a_max").ravel(), E_w=arr("E_w").reshape(n, -1),
        W_A=arr("W_A"), W_b=arr("W_b").ravel(), U_A=arr("U_A").reshape(-1, m),
        U_b=arr("U_b").ravel(), Y_z=opt("Y_z", (ny, n)).reshape(ny, n),
        Y_u=opt("Y_u", (ny, m)).reshape(ny, m), Y_a=opt("Y_a", (ny, p)).reshape(ny, p), Y_b=Y_b,
    )


@dataclass
class _Worst:
    """Running worst case over the (model, a, vertex) subproblems."""

    margin: float = np.inf
    vertex: np.ndarray | None = None
    a: np.ndarray | None = None
    model: int | None = None
    input_violation: float = 0.0
    n_lps: int = 0
    failure: str | None = None


def _check_model(mi: int, mdl: _Model, V: np.ndarray, An: np.ndarray, bn: np.ndarray,
                 worst: _Worst) -> None:
    """The successor margins of every vertex and box vertex for one model (updates ``worst``;
    sets ``worst.failure`` when some LP does not solve)."""
    n = An.shape[1]
    hW = _support_W(mdl.W_A, mdl.W_b, An @ mdl.E_w)
    AG = An @ mdl.G
    UA, Ub = mdl.U_A, mdl.U_b
    for a in _box_corners(mdl.a_max):
        Ea_a = mdl.E_a @ a if a.size else np.zeros(n)
        for start in range(0, V.shape[0], _CHUNK):
            Vc = V[start : start + _CHUNK]
            rhs = bn[None, :] - hW[None, :] - (Vc @ mdl.F.T + Ea_a) @ An.T
            y_rhs = None
            if mdl.Y_b.size:
                y_rhs = mdl.Y_b[None, :] - Vc @ mdl.Y_z.T - (mdl.Y_a @ a if a.size else 0.0)
            U_sol, status = _block_lp(AG, rhs, UA, Ub, mdl.Y_u, y_rhs)
            worst.n_lps += Vc.shape[0]
            if U_sol is None:
                worst.failure = (
                    f"FAIL: the verification LP for model {mi}, a={a.tolist()} did not solve "
                    f"(HiGHS status {status}: some vertex has no admissible input)"
                )
                worst.model, worst.a = mi, a
                return
            margins = rhs - U_sol @ AG.T
            per_v = margins.min(axis=1)
            j = int(np.argmin(per_v))
            if per_v[j] < worst.margin:
                worst.margin, worst.vertex, worst.a, worst.model = float(per_v[j]), Vc[j], a, mi
            viol = float(np.max(U_sol @ UA.T - Ub[None, :])) if UA.size else 0.0
            if y_rhs is not None:
                viol = max(viol, float(np.max(U_sol @ mdl.Y_u.T - y_rhs)))
            worst.input_violation = max(worst.input_violation, viol)


def _as_models(systems: Any, n: int) -> list[_Model]:
    if isinstance(systems, (list, tuple)):
        models = [_model_from(s) for s in systems]
    else:
        models = [_model_from(systems)]
    if not models:
        raise ValueError("systems: got an empty list; allowed: at least one model")
    for i, mdl in enumerate(models):
        if mdl.F.shape != (n, n):
            raise ValueError(f"systems[{i}].F: got shape {mdl.F.shape}; allowed: ({n}, {n})")
    return models


def _verdict(worst: _Worst, S_margin: float, tol: float, n_vertices: int) -> tuple[bool, str]:
    passed = worst.margin >= -tol and S_margin >= -tol and worst.input_violation <= tol
    if passed:
        return True, (
            f"PASS: worst margin {worst.margin:.3g} over {n_vertices} vertices, {worst.n_lps} LPs"
        )
    reasons = []
    if worst.margin < -tol:
        reasons.append(
            f"successor leaves P by {-worst.margin:.3g} at vertex "
            f"{np.round(np.asarray(worst.vertex), 6).tolist()}, "
            f"a={np.asarray(worst.a).tolist()}, model {worst.model}"
        )
    if S_margin < -tol:
        reasons.append(f"C ∩ P is not inside S (violation {-S_margin:.3g})")
    if worst.input_violation > tol:
        reasons.append(f"inputs violate U or Y by {worst.input_violation:.3g}")
    return False, "FAIL: " + "; ".join(reasons)


def verify_rci(
    A: ArrayLike,
    b: ArrayLike,
    systems: Any,
    C_A: ArrayLike | None = None,
    C_b: ArrayLike | None = None,
    S_A: ArrayLike | None = None,
    S_b: ArrayLike | None = None,
    tol: float = VERIFY_TOL,
) -> VerificationResult:
    """Check independently that ``C ∩ {A z <= b}`` is RCI for every model of ``systems``.

    Parameters
    ----------
    A, b : arrays (k, n), (k,)
        Facets of ``P`` (any row scaling; normalised here), caller units.
    systems : LinearSystem, mapping, or a list of them
        Models; anything with attributes (or keys) ``F, G, E_a, a_max, E_w, W_A, W_b, U_A, U_b`` and
        optionally ``Y_z, Y_u, Y_a, Y_b``.
    C_A, C_b : arrays, optional
        Reference domain (not required to be invariant).
    S_A, S_b : arrays, optional
        State constraints; ``C ∩ P ⊆ S`` is checked at the vertices.
    tol : float
        Pass threshold on the worst margin (distance on unit rows): pass when ``>= -tol``.

    Returns
    -------
    VerificationResult
    """
    t0 = time.perf_counter()
    An, bn = _unit_rows(A, b)
    n = An.shape[1]
    models = _as_models(systems, n)
    H_A, H_b = An, bn
    if C_A is not None and np.asarray(C_A).size:
        CA, Cb = _unit_rows(C_A, np.asarray(C_b, float))
        H_A, H_b = np.vstack([An, CA]), np.concatenate([bn, Cb])
    V, bounded, note = _enumerate_vertices(H_A, H_b)

    def fail(msg: str, **kw: Any) -> VerificationResult:
        base: dict[str, Any] = dict(
            passed=False, worst_margin=-np.inf, worst_vertex=None, worst_a=None, worst_model=None,
            n_lps=0, n_vertices=int(V.shape[0]), nonempty=V.shape[0] > 0, bounded=bounded,
            S_margin=np.nan, input_violation=np.nan, message=msg, tol=tol,
            wall_time_s=time.perf_counter() - t0,
        )
        base.update(kw)
        return VerificationResult(**base)

    if not bounded:
        return fail(f"FAIL: C ∩ P is unbounded ({note})")
    if V.shape[0] == 0:
        if note == "empty":
            return fail("FAIL: C ∩ P is empty", nonempty=False)
        return fail(f"FAIL: could not enumerate the vertices of C ∩ P ({note})")
    if np.min(H_b[None, :] - V @ H_A.T) < -1e-6 * max(1.0, float(np.abs(V).max())):
        return fail("FAIL: vertex enumeration returned points outside the set (rescale)")
    S_margin = np.inf
    if S_A is not None and np.asarray(S_A).size:
        SA, Sb = _unit_rows(S_A, np.asarray(S_b, float))
        S_margin = float(np.min(Sb[None, :] - V @ SA.T))
    worst = _Worst()
    for mi, mdl in enumerate(models):
        _check_model(mi, mdl, V, An, bn, worst)
        if worst.failure is not None:
            return fail(worst.failure, n_lps=worst.n_lps, worst_model=worst.model,
                        worst_a=worst.a)
    passed, msg = _verdict(worst, S_margin, tol, int(V.shape[0]))
    return VerificationResult(
        passed=passed, worst_margin=worst.margin, worst_vertex=worst.vertex, worst_a=worst.a,
        worst_model=worst.model, n_lps=worst.n_lps, n_vertices=int(V.shape[0]), nonempty=True,
        bounded=True, S_margin=S_margin, input_violation=worst.input_violation, message=msg,
        tol=tol, wall_time_s=time.perf_counter() - t0,
    )


def _repeat_block(blk: np.ndarray, N: int) -> sp.csr_matrix:
    """``N`` copies of ``blk`` on the diagonal, as CSR, built from index arithmetic (the same
    matrix as ``scipy.sparse.block_diag([blk] * N)``, which spent more time assembling the
    verification LPs than HiGHS spent solving them)."""
    r, c = blk.shape
    b = sp.csr_matrix(blk)
    nnz = b.nnz
    data = np.tile(b.data, N)
    indices = (b.indices[None, :] + c * np.arange(N)[:, None]).ravel()
    indptr = np.concatenate([(b.indptr[:-1][None, :] + nnz * np.arange(N)[:, None]).ravel(),
                             [N * nnz]])
    return sp.csr_matrix((data, indices, indptr), shape=(N * r, N * c))


def _block_lp(
    AG: np.ndarray,
    rhs: np.ndarray,
    UA: np.ndarray,
    Ub: np.ndarray,
    Yu: np.ndarray,
    y_rhs: np.ndarray | None,
) -> tuple[np.ndarray | None, int]:
    """One LP per row of ``rhs``, stacked block-diagonally: max t_j s.t. AG u_j + t_j <= rhs_j."""
    N, k = rhs.shape
    m = AG.shape[1]
    nv = m + 1
    blk_rows = [np.hstack([AG, np.ones((k, 1))])]
    if UA.size:
        blk_rows.append(np.hstack([UA, np.zeros((UA.shape[0], 1))]))
    if y_rhs is not None:
        blk_rows.append(np.hstack([Yu, np.zeros((Yu.shape[0], 1))]))
    A_ub = _repeat_block(np.vstack(blk_rows), N)
    parts = [rhs]
    if UA.size:
        parts.append(np.broadcast_to(Ub, (N, Ub.size)))
    if y_rhs is not None:
        parts.append(y_rhs)
    b_ub = np.hstack(parts).ravel()
    c = np.zeros(N * nv)
    c[m::nv] = -1.0
    bounds = [(None, None)] * m + [(None, 1e6)]
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=bounds * N, method="highs",
                  options=_VERIFY_HIGHS)
    if res.status != 0:
        return None, int(res.status)
    X = res.x.reshape(N, nv)
    return X[:, :m], 0


def verify_rci_systems(
    A: ArrayLike, b: ArrayLike, systems: Sequence[Any] | Mapping[str, Any], **kwargs: Any
) -> list[VerificationResult]:
    """Verify model by model (one result per model)."""
    return [verify_rci(A, b, s, **kwargs) for s in systems]
