"""One set per mode of a switched system, with verified hand-overs between neighbouring modes.

A switched system has modes ``s = 0..M-1``, each a :class:`~invariant_sets.system.LinearSystem`
with its own state constraints ``S_s`` and linear witness ``u = K_s z + K_a,s a``; the reference
domain ``C`` is common. The mode may change from one step to the next, but only to a *successor*
mode given by a graph (``successors[s]``, the mode itself always included). The sets
``R_s = C ∩ P_s`` are switching-safe when, for every mode ``s`` and every successor ``t``, every
state of ``R_s`` has (under mode ``s``'s dynamics and input limits) an admissible input whose
successor lies in ``P_t`` for every ``w`` and known input ``a``. With one input for all targets
(the witness), the successor lies in the intersection of the successors' sets, whichever the next
mode turns out to be (docs/theory.md §7.2).

:func:`rpi_switched` builds such sets by the row propagation of
:func:`~invariant_sets.rci.rpi_inner`, extended across modes: a row of ``P_t`` is pulled back
through the closed loop of every mode that has ``t`` as a successor. It stops when no mode gains a
row; then every row of every ``P_t`` holds after one step from each predecessor mode's set, which
is the condition above with the witness as the input (with a slack of ``margin``).
The result is checked independently by
:func:`~invariant_sets.verify_witness.verify_handover_witness`, never trusted on its own status.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .hrep import irredundant_rows
from .polytope import Polytope
from .rci import _box_support, _closed_loop_constraints
from .system import LinearSystem, as_system_list
from .tolerances import CERT_MARGIN, EMPTY_TOL, REDUNDANCY_TOL

__all__ = ["SwitchedResult", "chain_successors", "rpi_switched"]


@dataclass(frozen=True)
class SwitchedResult:
    """Outcome of :func:`rpi_switched`.

    Attributes
    ----------
    P : tuple of Polytope
        The robust part ``P_s`` of each mode's set (caller units).
    C : Polytope
        The common reference domain.
    status : str
        ``"converged"`` (every mode's set is one-step hand-over safe under the witness),
        ``"empty"`` (some mode's set became empty: the witnesses cannot hold the constraints),
        ``"unbounded"`` or ``"cap_reached"`` (not hand-over safe).
    message : str
        Human-readable explanation (names the mode that failed).
    iterations : int
        Propagation rounds.
    facets : tuple of tuple of int
        Rows of each ``P_s`` after each round.
    wall_time_s : float
        Wall-clock time [s].
    successors : tuple of tuple of int
        The mode graph the sets were built for (each mode first in its own list).
    info : dict
        Details (``margin``, ``failed_mode``).
    """

    P: tuple[Polytope, ...]
    C: Polytope
    status: str
    message: str
    iterations: int
    facets: tuple[tuple[int, ...], ...]
    wall_time_s: float
    successors: tuple[tuple[int, ...], ...]
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        """Whether the construction's own argument holds (still to be verified)."""
        return self.status == "converged"


def chain_successors(count: int) -> tuple[tuple[int, ...], ...]:
    """The mode graph of a chain: from mode ``s`` the next mode is ``s - 1``, ``s`` or ``s + 1``.

    Parameters
    ----------
    count : int
        Number of modes (at least 1).
    """
    if count < 1:
        raise ValueError(f"count: got {count}; allowed: an integer >= 1")
    return tuple(tuple([s] + [t for t in (s - 1, s + 1) if 0 <= t < count])
                 for s in range(count))


def _check_graph(successors: Sequence[Sequence[int]], count: int) -> tuple[tuple[int, ...], ...]:
    if len(successors) != count:
        raise ValueError(f"successors: got {len(successors)} lists; allowed: one per mode "
                         f"({count})")
    out = []
    for s, succ in enumerate(successors):
        ts = [int(t) for t in succ]
        if any(not 0 <= t < count for t in ts):
            raise ValueError(f"successors[{s}]: got {ts}; allowed: modes in 0..{count - 1}")
        out.append(tuple([s] + sorted(set(ts) - {s})))
    return tuple(out)


def _pulled_back(m: LinearSystem, A_cl: np.ndarray, D_a: np.ndarray,
                 fronts: list[tuple[np.ndarray, np.ndarray]], margin: float, n: int) -> Polytope:
    """The rows ``h (F+GK) z <= g - h_box - h_W - margin`` of mode ``m``'s closed loop for the
    frontier rows ``h z <= g`` of every successor's set."""
    rows_A, rows_b = [np.zeros((0, n))], [np.zeros(0)]
    for fA, fb in fronts:
        if fb.size:
            rows_A.append(fA @ A_cl)
            rows_b.append(fb - _box_support(fA @ D_a, m.a_max) - m.disturbance_tightening(fA)
                          - margin)
    return Polytope(np.vstack(rows_A), np.concatenate(rows_b), n=n)


def _add_rows(P: Polytope, C: Polytope, cand: Polytope, it: int
              ) -> tuple[np.ndarray, np.ndarray, Polytope, bool]:
    """The candidate rows not redundant on ``C ∩ P`` (the new frontier), the grown ``P``, and
    whether it became empty."""
    n = P.n
    none = (np.zeros((0, n)), np.zeros(0))
    if cand.n_facets == 0:
        return *none, P, False
    new = P.intersect(C).support(cand.A) > cand.b + REDUNDANCY_TOL
    if not np.any(new):
        return *none, P, False
    addA, addb = cand.A[new], cand.b[new]
    keep = irredundant_rows(addA, addb, np.vstack([P.A, C.A]), np.concatenate([P.b, C.b]))
    if keep is None:
        return *none, Polytope(np.vstack([addA, P.A]), np.concatenate([addb, P.b]), n=n), True
    fA, fb = addA[keep], addb[keep]
    P = Polytope(np.vstack([P.A, fA]), np.concatenate([P.b, fb]), n=n)
    if it % 10 == 0:
        P = P.minimal(context=C)
    return fA, fb, P, False


def _cap_reason(P: Sequence[Polytope], facet_cap: int | None, time_budget_s: float | None,
                t0: float) -> str | None:
    """Why the construction stops before converging (``None``: it goes on)."""
    if facet_cap is not None:
        big = [s for s, p in enumerate(P) if p.n_facets > facet_cap]
        if big:
            return f"facet cap {facet_cap} reached (mode {big[0]}: {P[big[0]].n_facets} rows)"
    if time_budget_s is not None and time.perf_counter() - t0 > time_budget_s:
        return f"time budget {time_budget_s} s reached"
    return None


RoundTask = tuple[LinearSystem, np.ndarray, np.ndarray, list[tuple[np.ndarray, np.ndarray]],
                  Polytope, Polytope, float, int]
#: ``map_fn(function, tasks)`` -> the results in task order (e.g. a process pool's ``map``).
MapFn = Callable[[Callable[[RoundTask], Any], list[RoundTask]], Iterable[Any]]


def _serial_map(fn: Callable[[RoundTask], Any], tasks: list[RoundTask]) -> list[Any]:
    return [fn(t) for t in tasks]


def _mode_round(task: RoundTask) -> tuple[np.ndarray, np.ndarray, Polytope, bool]:
    """One mode's part of a round: pull back its successors' new rows, keep the irredundant."""
    m, A_cl, D_a, fronts, P, C, margin, it = task
    return _add_rows(P, C, _pulled_back(m, A_cl, D_a, fronts, margin, P.n), it)


def rpi_switched(
    systems: Sequence[LinearSystem],
    S: Sequence[Polytope],
    C: Polytope | None,
    K: Sequence[np.ndarray],
    K_a: Sequence[np.ndarray],
    successors: Sequence[Sequence[int]],
    max_iter: int = 5000,
    margin: float = CERT_MARGIN,
    time_budget_s: float | None = None,
    map_fn: MapFn | None = None,
    fixed: Mapping[int, Polytope] | None = None,
    facet_cap: int | None = None,
) -> SwitchedResult:
    """Per-mode closed-loop invariant sets whose successors land in every successor mode's set.

    Parameters
    ----------
    systems : sequence of LinearSystem
        One model per mode (equal dimensions).
    S : sequence of Polytope
        State constraints of each mode (caller units).
    C : Polytope or None
        Common reference domain (not made robust).
    K, K_a : sequences of arrays
        Each mode's witness ``u = K_s z + K_a,s a``: shapes (m, n) and (m, p).
    successors : sequence of sequences of int
        ``successors[s]``: the modes the next step may be in when this one is ``s`` (``s`` is
        added if missing); :func:`chain_successors` for modes along a line.
    max_iter : int
        Cap on propagation rounds (status ``"cap_reached"``).
    margin : float
        Built-in certification margin on every propagated row (distance on unit rows).
    time_budget_s : float, optional
        Wall-time cap [s] (status ``"cap_reached"``). An outcome decided by it depends on the
        machine's speed: a caller whose result must be reproducible caps by ``max_iter`` and
        ``facet_cap`` instead.
    map_fn : callable, optional
        ``map_fn(function, tasks)`` returning the results in task order: runs the modes of a
        round (a caller's process pool); default in this process. The result does not depend
        on it.
    fixed : mapping of int to Polytope, optional
        Modes whose sets are given and kept as they are (a stored bank's segments): their rows
        are pulled back into the other modes, they gain none. Whether the fixed modes' own
        successors land in the new sets is not part of this construction: check it.
    facet_cap : int, optional
        Cap on the rows of any one mode's ``P_s`` after a round (status ``"cap_reached"``, never
        ``"converged"``): a deterministic bound on the work, unlike ``time_budget_s``.

    Returns
    -------
    SwitchedResult
    """
    t0 = time.perf_counter()
    models = as_system_list(list(systems))
    M = len(models)
    n = models[0].n
    if len(S) != M or len(K) != M or len(K_a) != M:
        raise ValueError(f"S, K, K_a: got {len(S)}, {len(K)}, {len(K_a)} entries; allowed: one "
                         f"per mode ({M})")
    C = Polytope.full_space(n) if C is None else C
    graph = _check_graph(successors, M)
    # which modes pull back the rows of mode t: those with t among their successors
    preds = [[s for s in range(M) if t in graph[s]] for t in range(M)]
    A_cl = [m.F + m.G @ np.asarray(k, float) for m, k in zip(models, K, strict=True)]
    D_a = [m.E_a + m.G @ np.asarray(ka, float) for m, ka in zip(models, K_a, strict=True)]
    given = dict(fixed or {})
    P = [given[i] if i in given else
         _closed_loop_constraints([m], Ss, [np.asarray(k, float)], [np.asarray(ka, float)])
         .minimal(context=C) for i, (m, Ss, k, ka) in enumerate(zip(models, S, K, K_a,
                                                                   strict=True))]
    facets: list[list[int]] = [[p.n_facets] for p in P]
    info: dict[str, Any] = {"margin": margin}

    def done(status: str, msg: str, it: int, **extra: Any) -> SwitchedResult:
        return SwitchedResult(
            P=tuple(P), C=C, status=status, message=msg, iterations=it,
            facets=tuple(tuple(f) for f in facets), wall_time_s=time.perf_counter() - t0,
            successors=graph, info=info | extra)

    for s in range(M):
        if s not in given and P[s].intersect(C).is_empty(tol=EMPTY_TOL):
            return done("empty", f"mode {s}: S ∩ U_K ∩ Y_K is empty on C", 0, failed_mode=s)
    frontier = [(p.A, p.b) for p in P]
    run = map_fn if map_fn is not None else _serial_map
    for it in range(1, max_iter + 1):
        # the modes of one round are independent given the last round's rows: any executor gives
        # the same result, in mode order
        free = [s for s in range(M) if s not in given]
        tasks = [(models[s], A_cl[s], D_a[s], [frontier[t] for t in graph[s]], P[s], C, margin,
                  it) for s in free]
        out = dict(zip(free, run(_mode_round, tasks), strict=True))
        empty = (np.zeros((0, n)), np.zeros(0), None, False)
        new_frontier: list[tuple[np.ndarray, np.ndarray]] = []
        for s in range(M):
            fA, fb, P_s, emptied = out.get(s, empty)
            if P_s is None:  # a fixed mode keeps its set and gains no rows
                new_frontier.append((fA, fb))
                continue
            P[s] = P_s
            new_frontier.append((fA, fb))
            if emptied:
                facets[s].append(P[s].n_facets)
                return done("empty", f"mode {s}: the set became empty at round {it}; the "
                                     "witnesses cannot hold the hand-over", it, failed_mode=s)
        # rows found in this round are pulled back in the next: a row of P_t is propagated
        # through every mode that hands over into t (preds[t]), via graph[s] above
        frontier = new_frontier
        for s in range(M):
            facets[s].append(P[s].n_facets)
        if all(fb.size == 0 for _, fb in frontier):
            P = [p if i in given else p.minimal(context=C) for i, p in enumerate(P)]
            for s in range(M):
                if not P[s].intersect(C).is_bounded():
                    return done("unbounded", f"mode {s}: C ∩ P is unbounded", it, failed_mode=s)
            return done("converged", f"hand-over safe sets after {it} rounds "
                                     f"({sum(len(p) for p in preds)} mode pairs)", it)
        stop = _cap_reason(P, facet_cap, time_budget_s, t0)
        if stop is not None:
            return done("cap_reached", f"{stop} at round {it}", it)
    return done("cap_reached", f"round cap {max_iter} reached", max_iter)
