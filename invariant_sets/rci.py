"""Robust control invariant (RCI) set algorithms for the ∀a ∃u ∀w game with a reference domain.

A set ``R = C ∩ P`` with ``P = {z : A z <= b}`` is RCI for a list of models when, for every model,
every ``z ∈ C ∩ P`` and every ``a`` in the known-input box there is ``u ∈ U`` with
``(z, u, a) ∈ Y`` and ``F z + G u + E_a a + E_w w ∈ P`` for all ``w ∈ W``, and ``C ∩ P ⊆ S``.
``C`` (the reference domain) is not made robust: the reference generator keeps the reference part
of the state in ``C`` by construction, so only ``P`` has to be reached (docs/theory.md §3).

Three algorithms, each returning an :class:`RCIResult`:

* :func:`max_rci` — outside-in: ``P0 = S``, ``P <- P ∩ Pre_box(P)`` simplified on ``C``, exact
  termination ``C ∩ P ⊆ Pre_box(P)``; RCI only once converged.
* :func:`rpi_inner` — the robust positively invariant set of the closed loop
  ``u = K z + K_a a``; no projection; finitely determined on ``C``.
* :func:`grow_rci` — inside-out growth ``K <- S ∩ Pre_box(K)`` from an RCI seed; every returned
  iterate is checked to be RCI (see its docstring for why the check is needed with ``C``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, TypeAlias

import numpy as np

from ._lp import solve_lp
from .gains import lqr_gain
from .hrep import DeadlineExceeded, irredundant_rows
from .polytope import Polytope
from .pre import pre_box
from .system import LinearSystem, as_system_list
from .tolerances import CERT_MARGIN, EMPTY_TOL, REDUNDANCY_TOL

__all__ = [
    "STATUSES",
    "Gains",
    "RCIResult",
    "grow_rci",
    "max_rci",
    "rpi_inner",
]

STATUSES = ("converged", "stopped", "empty", "unbounded", "cap_reached", "error")


@dataclass(frozen=True)
class RCIResult:
    """Outcome of an RCI computation.

    Attributes
    ----------
    P : Polytope
        The robust part of the set (``A z <= b``); the canonical empty polytope when empty.
    C : Polytope
        The reference domain (whole space when none was given).
    status : str
        "converged", "stopped" (inside-out growth stopped early: still RCI), "empty",
        "unbounded", "cap_reached" (outside-in iteration hit its cap: NOT RCI) or "error".
    rci : bool
        Whether the algorithm's own argument makes ``C ∩ P`` RCI. Check with
        :func:`invariant_sets.verify_rci` independently before relying on it.
    message : str
        Human-readable explanation.
    iterations : int
        Iterations performed.
    facets : tuple of int
        Number of rows of ``P`` after each iteration (index 0 = initial set).
    wall_time_s : float
        Wall-clock time in seconds.
    algorithm : str
        "max_rci", "rpi_inner" or "grow_rci".
    info : dict
        Algorithm-specific details (gains, margins, per-iteration certification flags).
    """

    P: Polytope
    C: Polytope
    status: str
    rci: bool
    message: str
    iterations: int
    facets: tuple[int, ...]
    wall_time_s: float
    algorithm: str
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def set(self) -> Polytope:
        """``C ∩ P`` as one polytope."""
        return self.P.intersect(self.C)


# ---------------------------------------------------------------------- helpers
#: A feedback (or feedforward) gain for all models, one per model, or None for the default.
Gains: TypeAlias = np.ndarray | Sequence[np.ndarray] | None


def _check_common(
    systems: LinearSystem | Sequence[LinearSystem], S: Polytope, C: Polytope | None
) -> tuple[list[LinearSystem], int, Polytope]:
    models = as_system_list(systems)
    n = models[0].n
    if not isinstance(S, Polytope) or S.n != n:
        raise ValueError(f"S: got {S!r}; allowed: a Polytope of dimension {n}")
    if C is None:
        C = Polytope.full_space(n)
    if not isinstance(C, Polytope) or C.n != n:
        raise ValueError(f"C: got {C!r}; allowed: a Polytope of dimension {n} or None")
    return models, n, C


def _box_support(M: np.ndarray, a_max: np.ndarray) -> np.ndarray:
    """``max over |a| <= a_max of M a``, row by row (0 when there is no known input).

    The closed form of :meth:`Polytope.support` for a symmetric box, kept as one matrix product:
    the support method sums the same terms in another order, which moves the certified sets in
    the last bit (measured: 3.6e-15 on the beam set of the circle scenario).
    """
    if M.shape[1] == 0:
        return np.zeros(M.shape[0])
    return np.asarray(np.abs(M) @ a_max)


def _bounded_on(P: Polytope, C: Polytope) -> bool:
    return P.intersect(C).is_bounded()


def _empty_on(P: Polytope, C: Polytope) -> bool:
    return P.intersect(C).is_empty(tol=EMPTY_TOL)


def _result(
    P: Polytope,
    C: Polytope,
    status: str,
    rci: bool,
    message: str,
    it: int,
    facets: Sequence[int],
    t0: float,
    algorithm: str,
    info: dict[str, Any] | None = None,
) -> RCIResult:
    return RCIResult(
        P=P, C=C, status=status, rci=rci, message=message, iterations=it,
        facets=tuple(int(f) for f in facets), wall_time_s=time.perf_counter() - t0,
        algorithm=algorithm, info=info or {},
    )


def _cap_reason(
    t0: float, time_budget_s: float | None, facet_cap: int | None, n_facets: int
) -> str | None:
    """Which cap (facet cap first, then time) ends an iteration, or None."""
    if facet_cap is not None and n_facets > facet_cap:
        return f"facet cap {facet_cap}"
    if time_budget_s is not None and time.perf_counter() - t0 > time_budget_s:
        return f"time budget {time_budget_s} s"
    return None


# ---------------------------------------------------------------------- (b) RPI inner set
def rpi_inner(
    systems: LinearSystem | Sequence[LinearSystem],
    S: Polytope,
    C: Polytope | None = None,
    K: Gains = None,
    K_a: Gains = None,
    max_iter: int = 5000,
    margin: float = CERT_MARGIN,
    time_budget_s: float | None = None,
    facet_cap: int | None = None,
    merge_models: bool = True,
    merge_rel: float = 1e-2,
    merge_loss: float | None = None,
) -> RCIResult:
    """Robust positively invariant set of the closed loop ``u = K z + K_a a`` (an inner RCI set).

    ``a`` (in its box) and ``w`` (in W) act as disturbances of ``z+ = (F+GK) z + (E_a+GK_a) a +
    E_w w``; the constraints ``S``, ``U`` (``U_A (K z + K_a a) <= U_b`` for every ``a``) and ``Y``
    are mapped through the feedback. Only the facets of ``P`` are propagated: a new row
    ``h (F+GK) z <= g - h_box - h_W - margin`` from a row ``h z <= g`` is added only when it is not
    redundant on ``C ∩ P``. The iteration stops when no new row is added; then for every row of
    ``P`` its predecessor row holds on ``C ∩ P`` (either it is a row of ``P`` or it was found
    redundant there), i.e. ``C ∩ P ⊆ Pre_cl(P)``, which with the feedback as witness makes
    ``C ∩ P`` RCI (with a slack of ``margin``).

    Parameters
    ----------
    systems : LinearSystem or list
        Model(s); with several, the set is invariant for each closed loop.
    S : Polytope
        State constraints (caller units).
    C : Polytope, optional
        Reference domain (not made robust).
    K : array (m, n) or list of arrays, optional
        Feedback gain(s) (one per model, or one for all). Default: LQR with identity weights on
        the first model (discounted by 0.999 when the plain DARE has no stabilising solution);
        identity weights are rarely a good choice in scaled units, so pass your own.
    K_a : array (m, p) or list, optional
        Known-input feedforward (default 0).
    max_iter : int
        Iteration cap (status "cap_reached", not RCI).
    margin : float
        Built-in certification margin (distance, see :mod:`invariant_sets.tolerances`).
    time_budget_s : float, optional
        Wall-time cap in seconds (status "cap_reached").
    facet_cap : int, optional
        Cap on the number of rows of ``P`` (status "cap_reached").
    merge_models : bool
        With several models, propagate one row per row of ``P`` instead of one per model: the
        mean of the models' normals ``n̄``, with right-hand side ``min_j (g_j - h_B(n_j - n̄))``
        where ``B`` is the bounding box of the current ``C ∩ P`` (which contains every later
        iterate), so the row implies each model's row on the final set. Slightly conservative,
        but it avoids the sliver facets that near-identical models create (which make
        floating-point vertex enumeration, and hence verification, fail). Applied to a row only
        when the tightening is at most ``merge_rel`` times the box width along the row.
    merge_rel : float
        Relative tightening allowed for merging (dimensionless).
    merge_loss : float, optional
        A second condition for merging a row: its tightening is at most ``merge_loss`` times
        what the row already pays for one step of ``a`` and ``W`` (``h_box + h_W + margin``,
        the smallest over the models). ``merge_rel`` alone measures the tightening against the
        set's width, which a wide reference coordinate makes large: a tightening of 1 % of a
        1000 mm/s width can exceed a whole step's disturbance on an input row and empty a set
        that exists (docs/design-decisions.md §12). Default None (``merge_rel`` alone).
    """
    if merge_loss is not None and not (np.isfinite(merge_loss) and merge_loss > 0):
        raise ValueError(f"merge_loss: got {merge_loss!r}; allowed: None or a finite number > 0")
    t0 = time.perf_counter()
    models, n, C = _check_common(systems, S, C)
    Ks, Kas = _closed_loop_gains(models, K, K_a)
    A_cl = [s.F + s.G @ k for s, k in zip(models, Ks, strict=True)]
    D_a = [s.E_a + s.G @ ka for s, ka in zip(models, Kas, strict=True)]
    info: dict[str, Any] = {
        "K": [k.tolist() for k in Ks], "K_a": [k.tolist() for k in Kas], "margin": margin,
    }
    P = _closed_loop_constraints(models, S, Ks, Kas).minimal(context=C)
    facets = [P.n_facets]
    if _empty_on(P, C):
        return _result(P, C, "empty", False, "the constraint set S ∩ U_K ∩ Y_K is empty on C",
                       0, facets, t0, "rpi_inner", info)
    frontier_A, frontier_b = P.A, P.b
    for it in range(1, max_iter + 1):
        cand_A, cand_b = _closed_loop_predecessors(models, A_cl, D_a, frontier_A, frontier_b,
                                                   margin)
        ctx = P.intersect(C)
        merged = False
        if len(models) > 1 and merge_models:
            # a merge may cost a row merge_loss of what it pays for one step of a and W
            cap = None if merge_loss is None else merge_loss * np.min(
                np.stack([frontier_b - cb for cb in cand_b]), axis=0)
            cand_A, cand_b, merged = _merge_model_rows(cand_A, cand_b, ctx, merge_rel, cap)
        info["merged_models"] = merged or info.get("merged_models", False)
        cand = Polytope(np.vstack(cand_A), np.concatenate(cand_b), n=n)
        h = ctx.support(cand.A) if cand.n_facets else np.zeros(0)
        new = h > cand.b + REDUNDANCY_TOL
        if not np.any(new):
            P = P.minimal(context=C)
            facets.append(P.n_facets)
            if not _bounded_on(P, C):
                return _result(P, C, "unbounded", False,
                               "the iteration converged but C ∩ P is unbounded; add state bounds",
                               it, facets, t0, "rpi_inner", info)
            return _result(P, C, "converged", True,
                           f"closed-loop RPI set finitely determined after {it} iterations",
                           it, facets, t0, "rpi_inner", info)
        add = Polytope(cand.A[new], cand.b[new], n=n)
        # keep only the new rows that are irredundant among themselves on C ∩ P
        keep = irredundant_rows(add.A, add.b, np.vstack([P.A, C.A]), np.concatenate([P.b, C.b]))
        if keep is None:
            P = Polytope(np.vstack([add.A, P.A]), np.concatenate([add.b, P.b]), n=n)
            facets.append(P.n_facets)
            return _result(P, C, "empty", False,
                           f"the closed-loop invariant set is empty on C (iteration {it}); the "
                           "feedback cannot hold the constraints against a and W",
                           it, facets, t0, "rpi_inner", info)
        frontier_A, frontier_b = add.A[keep], add.b[keep]
        P = Polytope(np.vstack([P.A, frontier_A]), np.concatenate([P.b, frontier_b]), n=n)
        if it % 10 == 0:
            P = P.minimal(context=C)
        facets.append(P.n_facets)
        if _empty_on(P, C):
            return _result(P, C, "empty", False,
                           f"the closed-loop invariant set became empty on C at iteration {it}",
                           it, facets, t0, "rpi_inner", info)
        if time_budget_s is not None and time.perf_counter() - t0 > time_budget_s:
            return _result(P, C, "cap_reached", False,
                           f"time budget {time_budget_s} s reached after {it} iterations; not RCI",
                           it, facets, t0, "rpi_inner", info)
        if facet_cap is not None and P.n_facets > facet_cap:
            return _result(P, C, "cap_reached", False,
                           f"facet cap {facet_cap} exceeded after {it} iterations; not RCI",
                           it, facets, t0, "rpi_inner", info)
    return _result(P, C, "cap_reached", False,
                   f"iteration cap {max_iter} reached before finite determination; not RCI",
                   max_iter, facets, t0, "rpi_inner", info)


def _closed_loop_gains(
    models: list[LinearSystem], K: Gains, K_a: Gains
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """One ``(K, K_a)`` per model; defaults: LQR with identity weights on the first model, no
    feedforward."""
    n, m, p = models[0].n, models[0].m, models[0].p
    Ks = _per_model(K, len(models), (m, n), "K")
    if Ks is None:
        try:
            k0 = lqr_gain(models[0].F, models[0].G, np.eye(n), np.eye(m))
        except ValueError:
            # reference states (uncontrollable modes at 1): the discounted problem has a solution
            k0 = lqr_gain(models[0].F, models[0].G, np.eye(n), np.eye(m), discount=0.999)
        Ks = [k0] * len(models)
    Kas = _per_model(K_a, len(models), (m, p), "K_a")
    if Kas is None:
        Kas = [np.zeros((m, p))] * len(models)
    return Ks, Kas


def _closed_loop_constraints(
    models: list[LinearSystem], S: Polytope, Ks: list[np.ndarray], Kas: list[np.ndarray]
) -> Polytope:
    """``S ∩ U_K ∩ Y_K``: the state constraints and, for every model, the input and mixed
    constraints mapped through ``u = K z + K_a a`` for every ``a`` in the box."""
    rows_A = [S.A]
    rows_b = [S.b]
    for s, k, ka in zip(models, Ks, Kas, strict=True):
        rows_A.append(s.U_A @ k)
        rows_b.append(s.U_b - _box_support(s.U_A @ ka, s.a_max))
        if s.has_mixed:
            My = s.Y_u @ ka + s.Y_a
            rows_A.append(s.Y_z + s.Y_u @ k)
            rows_b.append(s.Y_b - _box_support(My, s.a_max))
    return Polytope(np.vstack(rows_A), np.concatenate(rows_b), n=S.n)


def _closed_loop_predecessors(
    models: list[LinearSystem],
    A_cl: list[np.ndarray],
    D_a: list[np.ndarray],
    frontier_A: np.ndarray,
    frontier_b: np.ndarray,
    margin: float,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per model, the rows ``h (F+GK) z <= g - h_box - h_W - margin`` of the frontier rows."""
    cand_A, cand_b = [], []
    for s, Acl, Da in zip(models, A_cl, D_a, strict=True):
        cand_A.append(frontier_A @ Acl)
        cand_b.append(
            frontier_b - _box_support(frontier_A @ Da, s.a_max)
            - s.disturbance_tightening(frontier_A) - margin
        )
    return cand_A, cand_b


def _merge_model_rows(
    cand_A: list[np.ndarray], cand_b: list[np.ndarray], ctx: Polytope, merge_rel: float,
    loss_cap: np.ndarray | None = None,
) -> tuple[list[np.ndarray], list[np.ndarray], bool]:
    """One row per frontier row where the models' rows nearly agree: the mean normal, with the
    right-hand side tightened so that it implies every model's row on the bounding box of the
    current set (which contains the final set); with ``loss_cap``, only rows whose tightening is
    within it (one value per frontier row)."""
    lo, hi = ctx.bounding_box()
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return cand_A, cand_b, False
    N = np.stack(cand_A)  # (models, rows, n)
    g = np.stack(cand_b)
    n_mean = N.mean(axis=0)
    dev = N - n_mean[None]
    box = Polytope.from_box(lo, hi)
    h_box = box.support(dev.reshape(-1, dev.shape[2])).reshape(dev.shape[:2])
    width = np.abs(n_mean) @ (hi - lo)
    cheap = np.max(h_box, axis=0) <= merge_rel * np.maximum(width, 1e-12)
    if loss_cap is not None:
        cheap &= np.max(h_box, axis=0) <= loss_cap
    if not np.any(cheap):
        return cand_A, cand_b, False
    rest = ~cheap
    merged_A = [n_mean[cheap]] + [Nj[rest] for Nj in N]
    merged_b = [np.min(g - h_box, axis=0)[cheap]] + [gj[rest] for gj in g]
    return merged_A, merged_b, True


def _per_model(K: Gains, count: int, shape: tuple[int, int], name: str) -> list[np.ndarray] | None:
    if K is None:
        return None
    if isinstance(K, np.ndarray) or (
        isinstance(K, (list, tuple)) and len(K) and np.ndim(K[0]) == 1
    ):
        K = [np.asarray(K, float)] * count
    Ks = [np.atleast_2d(np.asarray(k, float)) for k in K]
    if shape[1] == 0:
        Ks = [np.zeros(shape) if k.size == 0 else k for k in Ks]
    if len(Ks) != count:
        raise ValueError(f"{name}: got {len(Ks)} gains; allowed: one, or one per model ({count})")
    for k in Ks:
        if k.shape != shape:
            raise ValueError(f"{name}: got shape {k.shape}; allowed: {shape}")
    return Ks


# ---------------------------------------------------------------------- (a) outside-in
def max_rci(
    systems: LinearSystem | Sequence[LinearSystem],
    S: Polytope,
    C: Polytope | None = None,
    max_iter: int = 200,
    margin: float = CERT_MARGIN,
    time_budget_s: float | None = None,
    facet_cap: int | None = None,
    method: str = "auto",
) -> RCIResult:
    """Maximal RCI set by the outside-in iteration ``P <- P ∩ Pre_box(P ⊖ margin)`` from ``P0 = S``.

    Every iterate contains the maximal RCI set (for the margin-shrunk game), but only the
    converged one is RCI: the iteration stops exactly when ``C ∩ P ⊆ Pre_box(P ⊖ margin)`` (every
    row of the predecessor is redundant on ``C ∩ P``). Any cap (iterations, time, facets) ends
    with status "cap_reached" and ``rci=False``.

    Parameters
    ----------
    systems : LinearSystem or list
        Model(s) with the same dimensions.
    S : Polytope
        State constraints (caller units).
    C : Polytope, optional
        Reference domain (not made robust).
    max_iter : int
        Iteration cap.
    margin : float
        Built-in certification margin (distance on unit rows).
    time_budget_s : float, optional
        Wall-time cap in seconds.
    facet_cap : int, optional
        Cap on the rows of ``P``.
    method : str
        Projection method for :func:`pre_box`.
    """
    t0 = time.perf_counter()
    models, n, C = _check_common(systems, S, C)
    P = S.minimal(context=C)
    facets = [P.n_facets]
    info: dict[str, Any] = {"margin": margin}
    if _empty_on(P, C):
        return _result(P, C, "empty", False, "S ∩ C is empty", 0, facets, t0, "max_rci", info)
    deadline = None if time_budget_s is None else t0 + time_budget_s
    for it in range(1, max_iter + 1):
        ctx = P.intersect(C)
        try:
            Q = pre_box(models, P, C=C, margin=margin, context=P, method=method,
                        deadline=deadline)
        except DeadlineExceeded:
            return _result(P, C, "cap_reached", False,
                           f"time budget {time_budget_s} s reached in iteration {it}; "
                           "the outside-in iterate is NOT RCI",
                           it - 1, facets, t0, "max_rci", info)
        except ValueError as exc:
            return _result(P, C, "error", False,
                           f"the predecessor computation failed in iteration {it} ({exc}); "
                           "the outside-in iterate is NOT RCI", it - 1, facets, t0, "max_rci",
                           info)
        if _empty_on(Q.intersect(P), C):
            return _result(Q.intersect(P), C, "empty", False,
                           f"no RCI set exists inside S on C (empty at iteration {it})",
                           it, facets + [0], t0, "max_rci", info)
        h = ctx.support(Q.A) if Q.n_facets else np.zeros(0)
        if np.all(h <= Q.b + REDUNDANCY_TOL):
            if not _bounded_on(P, C):
                return _result(P, C, "unbounded", False,
                               "converged, but C ∩ P is unbounded; add state bounds",
                               it, facets, t0, "max_rci", info)
            return _result(P, C, "converged", True,
                           f"C ∩ P ⊆ Pre_box(P) after {it} iterations (exact termination)",
                           it, facets, t0, "max_rci", info)
        P = P.intersect(Q).minimal(context=C)
        facets.append(P.n_facets)
        if time_budget_s is not None and time.perf_counter() - t0 > time_budget_s:
            return _result(P, C, "cap_reached", False,
                           f"time budget {time_budget_s} s reached after {it} iterations; "
                           "the outside-in iterate is NOT RCI",
                           it, facets, t0, "max_rci", info)
        if facet_cap is not None and P.n_facets > facet_cap:
            return _result(P, C, "cap_reached", False,
                           f"facet cap {facet_cap} exceeded after {it} iterations; NOT RCI",
                           it, facets, t0, "max_rci", info)
    return _result(P, C, "cap_reached", False,
                   f"iteration cap {max_iter} reached; the outside-in iterate is NOT RCI",
                   max_iter, facets, t0, "max_rci", info)


# ---------------------------------------------------------------------- (c) inside-out
def grow_rci(
    systems: LinearSystem | Sequence[LinearSystem],
    S: Polytope,
    seed: Polytope | RCIResult,
    C: Polytope | None = None,
    max_iter: int = 50,
    margin: float = CERT_MARGIN,
    time_budget_s: float | None = None,
    facet_cap: int | None = None,
    method: str = "auto",
    template: bool = False,
) -> RCIResult:
    """Grow an RCI set from the inside out: ``K <- S ∩ Pre_box(K ⊖ margin)``, stoppable any time.

    Why it is sound (without a reference domain, ``C = R^n``): if ``Ω ⊆ S`` and
    ``Ω ⊆ Pre(Ω)`` then ``Ω' = S ∩ Pre(Ω) ⊇ Ω``, and every ``z ∈ Ω'`` has an input with
    ``z+ ∈ Ω ⊆ Ω'`` for all ``a, w``: ``Ω'`` is RCI, and by induction (``Pre`` is monotone) so is
    every iterate; the sequence increases towards the maximal RCI set.

    With a reference domain the inclusion ``C ∩ Ω ⊆ Pre(Ω)`` only holds on ``C``, while the
    successor ``z+`` may leave ``C`` for box values of ``a`` the reference generator never uses;
    then ``z+ ∈ Ω`` does not imply ``z+ ∈ Pre(Ω)`` and the argument above (the plain one, see
    docs/theory.md §6) breaks. So every iterate is *checked* before it is accepted: one LP per
    vertex of ``C ∩ K``, vertex of the known-input box and model (is there an admissible ``u``
    with the successor in ``K ⊖ margin`` for every ``w``? by convexity this decides RCI). The
    result is the last accepted iterate; ``info["certified"]`` lists the check per iteration.

    Parameters
    ----------
    systems : LinearSystem or list
        Model(s).
    S : Polytope
        State constraints.
    seed : Polytope or RCIResult
        An RCI set (its ``P``) to start from, e.g. from :func:`rpi_inner`.
    C : Polytope, optional
        Reference domain; taken from ``seed`` when it is an :class:`RCIResult` and ``C`` is None.
    max_iter, time_budget_s, facet_cap :
        Stopping rules; any of them ends with status "stopped" and the last accepted iterate.
        The time budget is also enforced inside a running projection.
    margin : float
        Built-in certification margin.
    method : str
        Projection method for :func:`pre_box`.
    template : bool
        Keep the seed's facet normals fixed (facet growth in check): each step moves the rows
        of ``K = {A z <= b}`` outward, ``b <- b + t``, as far as ``C ∩ K ⊆ S ∩ Pre_box(K_old)``
        allows (bisection on a common ``t`` for the rows not yet blocked, rows that block are
        frozen, a few rounds). Then ``K_old ⊆ K`` on the whole space, so every ``z ∈ C ∩ K`` has
        an input with ``z+ ∈ K_old ⊆ K``: each iterate is RCI by construction, with or without
        ``C`` (and is still checked). The limit is the largest such template set, not the
        maximal RCI set, but every ``Pre`` starts from the seed's few facets.
    """
    t0 = time.perf_counter()
    deadline = None if time_budget_s is None else t0 + time_budget_s
    if isinstance(seed, RCIResult):
        if C is None:
            C = seed.C
        seed_P = seed.P
    else:
        seed_P = seed
    models, n, C = _check_common(systems, S, C)
    if not isinstance(seed_P, Polytope) or seed_P.n != n:
        raise ValueError(f"seed: got {seed!r}; allowed: a Polytope or RCIResult of dimension {n}")
    info: dict[str, Any] = {"margin": margin, "certified": []}
    K = seed_P.minimal(context=C)
    facets = [K.n_facets]
    defect = _seed_defect(models, S, K, C, margin)
    if defect is not None:
        return _result(K, C, defect[0], False, defect[1], 0, facets, t0, "grow_rci", info)
    best, best_it = K, 0
    for it in range(1, max_iter + 1):
        try:
            Q = pre_box(models, K, C=C, margin=margin, context=S, method=method,
                        deadline=deadline)
        except DeadlineExceeded:
            return _result(best, C, "stopped", True,
                           f"time budget {time_budget_s} s reached in iteration {it}; returning "
                           f"the last certified iterate ({best_it})", it - 1, facets, t0,
                           "grow_rci", info)
        except ValueError as exc:
            return _result(best, C, "stopped", True,
                           f"the predecessor computation failed in iteration {it} ({exc}); "
                           f"returning the last certified iterate ({best_it})", it - 1, facets,
                           t0, "grow_rci", info)
        K_new, fixed_point = _next_iterate(K, S, Q, C, template)
        if fixed_point is not None:
            info["certified"].append(True)
            return _result(best, C, "converged", True, f"{fixed_point} after {it} iterations",
                           it, facets, t0, "grow_rci", info)
        K = K_new
        facets.append(K.n_facets)
        certified = _bounded_on(K, C) and _vertex_check(models, K, C, margin / 2)
        info["certified"].append(bool(certified))
        if certified:
            best, best_it = K, it
        stop = _cap_reason(t0, time_budget_s, facet_cap, K.n_facets)
        if stop:
            return _result(best, C, "stopped", True,
                           f"{stop} reached after {it} iterations; returning the last certified "
                           f"iterate ({best_it})", it, facets, t0, "grow_rci", info)
    return _result(best, C, "stopped", True,
                   f"iteration cap {max_iter} reached; returning the last certified iterate "
                   f"({best_it})", max_iter, facets, t0, "grow_rci", info)


def _seed_defect(
    models: list[LinearSystem], S: Polytope, K: Polytope, C: Polytope, margin: float
) -> tuple[str, str] | None:
    """``(status, message)`` when the seed cannot start the growth, else None."""
    if _empty_on(K, C):
        return "empty", "the seed is empty on C"
    if not _bounded_on(K, C):
        return "unbounded", "the seed is unbounded on C"
    if not (S.intersect(C).contains_polytope(K.intersect(C))
            and _vertex_check(models, K, C, margin / 2)):
        return "error", ("the seed is not RCI (C ∩ K ⊄ S or some vertex cannot be kept in K); "
                         "start from an RCI set")
    return None


def _next_iterate(
    K: Polytope, S: Polytope, Q: Polytope, C: Polytope, template: bool
) -> tuple[Polytope, str | None]:
    """The next iterate from ``Q = Pre_box(K ⊖ margin)``, and what fixed point it is, if one."""
    target = S.intersect(Q).minimal(context=C)
    if template:
        K_new = _template_step(K, C, target)
        if np.max(K_new.b - K.b) <= 1e-6 * max(1.0, float(np.max(np.abs(K.b)))):
            return K_new, "template fixed point reached"
    else:
        K_new = target
    if K.intersect(C).contains_polytope(K_new.intersect(C)):
        what = "template fixed point" if template else "fixed point (maximal RCI set)"
        return K_new, f"{what} reached"
    return K_new, None


def _template_step(K: Polytope, C: Polytope, target: Polytope, rounds: int = 4) -> Polytope:
    """Move the rows of K outward (same normals) while C ∩ K stays inside ``target``."""
    A = K.A
    b = K.b.copy()
    free = np.ones(A.shape[0], dtype=bool)
    CA, Cb = C.A, C.b

    def inside(bb: np.ndarray) -> bool:
        X = Polytope(np.vstack([A, CA]), np.concatenate([bb, Cb]), n=K.n)
        return _is_inside(X, target)

    scale = max(1.0, float(np.max(np.abs(b))))
    for _ in range(rounds):
        if not np.any(free):
            break
        lo, hi = 0.0, scale
        step = np.where(free, 1.0, 0.0)
        if inside(b + hi * step):
            lo = hi
        else:
            for _ in range(30):
                mid = (lo + hi) / 2
                if inside(b + mid * step):
                    lo = mid
                else:
                    hi = mid
                if hi - lo <= 1e-7 * scale:
                    break
        b = b + lo * step
        # freeze the rows that block a further step: those active where C ∩ K touches target
        X = Polytope(np.vstack([A, CA]), np.concatenate([b + (hi - lo + 1e-9) * step, Cb]),
                     n=K.n)
        h = X.support(target.A)
        blocked = np.zeros(A.shape[0], dtype=bool)
        for j in np.flatnonzero(h > target.b + REDUNDANCY_TOL):
            res = solve_lp(target.A[j], X.A, X.b, maximize=True)
            if res.status == "optimal":
                act = np.abs(X.b[: A.shape[0]] - A @ res.x) <= 1e-7 * scale
                blocked |= act
        if not np.any(blocked & free):
            break
        free &= ~blocked
    return Polytope(A, b, n=K.n)


def _vertex_check(models: list[LinearSystem], K: Polytope, C: Polytope, slack: float) -> bool:
    """RCI test of C ∩ K by one LP per (vertex, a-vertex, model): max t with the successor
    inside K ⊖ (t + w-tightening), u ∈ U, (z, u, a) ∈ Y; accept when t >= slack everywhere."""
    try:
        V = K.intersect(C).minimal().vertices()
    except ValueError:
        return False
    if V.shape[0] == 0:
        return False
    A, b = K.A, K.b
    for s in models:
        hW = s.disturbance_tightening(A)
        m = s.m
        rows = [np.hstack([A @ s.G, np.ones((A.shape[0], 1))]),
                np.hstack([s.U_A, np.zeros((s.U_A.shape[0], 1))])]
        if s.has_mixed:
            rows.append(np.hstack([s.Y_u, np.zeros((s.Y_u.shape[0], 1))]))
        A_ub = np.vstack(rows)
        c = np.zeros(m + 1)
        c[-1] = 1.0
        for a in s.a_vertices():
            Ea = s.E_a @ a if s.p else np.zeros(s.n)
            for v in V:
                rhs = [b - hW - A @ (s.F @ v + Ea), s.U_b]
                if s.has_mixed:
                    rhs.append(s.Y_b - s.Y_z @ v - (s.Y_a @ a if s.p else 0.0))
                res = solve_lp(c, A_ub, np.concatenate(rhs),
                               bounds=[(None, None)] * m + [(None, 1e6)], maximize=True)
                if res.status != "optimal" or res.value < slack:
                    return False
    return True


def _is_inside(X: Polytope, Q: Polytope) -> bool:
    if Q.n_facets == 0:
        return True
    h = X.support(Q.A)
    return bool(np.all(h <= Q.b + REDUNDANCY_TOL))
