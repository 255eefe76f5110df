"""Per-segment beam sets with verified hand-overs, for where one common set is empty.

The common set of docs/theory.md §7.1 must satisfy every segment model and the tolerance rows at
both ends of the whole head range; over a wide range it is empty. Here each segment ``s`` has its
own set ``R_s = C ∩ P_s`` with the tolerance rows of its own interval and its own witness
``u = K_s z + K_a,s a``, built by :func:`invariant_sets.rpi_switched` so that from every state of
``R_s``, under model ``s``, the witness's successor lies in ``P_{s-1} ∩ P_s ∩ P_{s+1}`` for every
residual and known input: whichever segment the head is in at the next step, the state is in its
set (docs/theory.md §7.2). That needs the head to move less than one segment per step
(:func:`check_crossing`).

The construction is checked by the facet LPs of :mod:`invariant_sets.verify_witness`, which share
no code with it (:func:`verify_segments`): per segment, invariance, admissible witness input and
``R_s ⊆ S_s``; per ordered adjacent pair ``(s, s')``, the hand-over ``successor(R_s) ⊆ P_s'``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from invariant_sets import (
    Polytope,
    chain_successors,
    rpi_switched,
    verify_handover_witness,
    verify_rci_witness,
)
from mpc_gantry.errors import InputError, NotCertifiableError
from mpc_gantry.models.lti import SegmentGrid

from .problems import AxisProblem, tracking_gain

__all__ = [
    "R_SCALES",
    "SEGMENT_FACET_CAP",
    "SEGMENT_ROUND_CAP",
    "SegmentSets",
    "check_crossing",
    "handover_target",
    "rebuild_segments",
    "segment_gains",
    "segment_map",
    "segmented_sets",
    "verify_segments",
]

#: Scalings of the LQR input weight tried for the per-segment witnesses (softer first: a stiff
#: gain on one model overshoots the input limit on its neighbours' sets).
R_SCALES = (100.0, 1000.0, 10.0, 1.0)
#: Cap on the propagation rounds of one weighting's construction. Counted, not timed, so that
#: an outcome near the cap is the same on every machine (docs/theory.md §7.2): the shipped cases
#: converge in 4-5 rounds, the largest converging case measured took 10; past the cap the sets
#: count as not found (never as found).
SEGMENT_ROUND_CAP = 25
#: Cap on the rows of any one segment's set during the construction: the shipped cases end
#: with at most 42 rows per segment, the largest converging case measured with 142; a case that
#: ends empty grows by 15-25 rows per round for minutes first (docs/theory.md §7.2).
SEGMENT_FACET_CAP = 200

Gain = tuple[np.ndarray, np.ndarray]


class SegmentSets:
    """The per-segment sets of one axis with their witnesses and the verifier's result.

    Attributes
    ----------
    sets : tuple of (A, b)
        Facets of each segment's ``P_s`` (scaled units, unit rows).
    witness : tuple of (K, K_a)
        Each segment's feedback.
    successors : tuple of tuple of int
        The segments each one hands over into (itself first).
    verification : dict
        :func:`verify_segments`' result (``passed``, ``pairs``, ``segments``...).
    info : dict
        Construction details (``R_scale``, rounds, wall time).
    """

    def __init__(self, sets: tuple[tuple[np.ndarray, np.ndarray], ...],
                 witness: tuple[Gain, ...], successors: tuple[tuple[int, ...], ...],
                 verification: dict[str, Any], info: dict[str, Any]):
        self.sets = sets
        self.witness = witness
        self.successors = successors
        self.verification = verification
        self.info = info


def segment_gains(problem: AxisProblem, scale: float) -> tuple[Gain, ...]:
    """Each segment model's own tracking gain as a witness of its system (``R`` scaled by
    ``scale``; with delay, applied to the one-step prediction).

    Parameters
    ----------
    problem : AxisProblem
        The axis problem (with a gain design).
    scale : float
        Factor on the LQR input weight (dimensionless).
    """
    gd = problem.gain_design
    if gd is None:
        raise ValueError("problem: has no gain design; allowed: a problem with gain_design")
    return tuple(problem.witness_of(i, *tracking_gain(m, gd.vel_idx, gd.ref_idx, gd.Q,
                                                      gd.R * scale))
                 for i, m in enumerate(problem.models))


def check_crossing(grid: SegmentGrid, v_head_max: float, Ts: float, e_meas: float) -> None:
    """Refuse a grid whose segments the head can cross in one step (the hand-over is proved
    into the neighbours only).

    Parameters
    ----------
    grid : SegmentGrid
        The segments.
    v_head_max : float
        Largest head speed of the head set [m/s].
    Ts : float
        Sampling period [s].
    e_meas : float
        Error of one position reading [m] (the measured segment may be off by it at both ends).

    Raises
    ------
    NotCertifiableError
        When one step can move the measured head position by a segment width or more.
    """
    width = (grid.hi - grid.lo) / grid.count
    step = v_head_max * Ts + 2.0 * e_meas
    if step >= width:
        raise NotCertifiableError(
            f"sets.segments: a step moves the head up to {step * 1e3:.3g} mm, not less than the "
            f"segment width {width * 1e3:.3g} mm; per-segment hand-overs need more than one step "
            "per segment (fewer segments)")


def _check_segment(task: tuple[Any, ...]) -> tuple[dict[str, Any], list[dict[str, Any]], int]:
    """One segment's own check and the checks of its hand-overs into each successor."""
    s, sys_s, A, b, K, SA, Sb, C_A, C_b, targets = task
    v = verify_rci_witness(A, b, [sys_s], [K], C_A, C_b, SA, Sb)
    n_lps = v.n_lps
    own = {"segment": s, "passed": bool(v.passed), "worst_margin": float(v.worst_margin),
           "message": v.message}
    pairs = []
    for t, (At, bt) in targets:
        h = verify_handover_witness(A, b, At, bt, sys_s, K, C_A, C_b)
        n_lps += h.n_lps
        pairs.append({"pair": [s, t], "passed": bool(h.passed),
                      "worst_margin": float(h.worst_margin), "message": h.message})
    return own, pairs, n_lps


def verify_segments(problem: AxisProblem, sets: tuple[tuple[np.ndarray, np.ndarray], ...],
                    witness: tuple[Gain, ...], successors: tuple[tuple[int, ...], ...],
                    n_jobs: int = 1) -> dict[str, Any]:
    """The independent check of per-segment sets: every segment and every ordered pair.

    Parameters
    ----------
    problem : AxisProblem
        The axis problem (its systems, per-segment state constraints and reference domain).
    sets : tuple of (A, b)
        Each segment's facets.
    witness : tuple of (K, K_a)
        Each segment's feedback.
    successors : tuple of tuple of int
        The segments each one hands over into.
    n_jobs : int
        Worker processes (joblib) over the segments; the result does not depend on it.

    Returns
    -------
    dict
        ``passed``, ``worst_margin``, ``segments`` (one result per segment) and ``pairs`` (one
        per ordered pair ``[s, s']``, with its margin), ``method`` = ``"segments+handover"``.
    """
    t0 = time.perf_counter()
    tasks = [(s, problem.systems[s], A, b, witness[s], *problem.segment_S[s], problem.C_A,
              problem.C_b, [(t, sets[t]) for t in successors[s][1:]])
             for s, (A, b) in enumerate(sets)]
    out = list(segment_map(n_jobs)(_check_segment, tasks))
    seg_results = [o[0] for o in out]
    pair_results = [p for o in out for p in o[1]]
    n_lps = sum(o[2] for o in out)
    # pairs first: a failing hand-over is what a refusal should name
    allr = pair_results + seg_results
    passed = all(r["passed"] for r in allr)
    worst = min(r["worst_margin"] for r in allr)
    bad = [r for r in allr if not r["passed"]]
    failing = sorted({int(r["segment"]) if "segment" in r else int(r["pair"][0]) for r in bad})
    msg = (f"PASS (per-segment witness and hand-overs): {len(seg_results)} segments, "
           f"{len(pair_results)} ordered pairs, worst margin {worst:.3g}" if passed else
           "FAIL: " + "; ".join(r["message"] for r in bad[:3]))
    return {"passed": passed, "worst_margin": worst, "message": msg, "n_lps": n_lps,
            "method": "segments+handover", "segments": seg_results, "pairs": pair_results,
            "worst_model": failing[0] if failing else None, "failing_models": failing,
            "wall_time_s": time.perf_counter() - t0}


def segment_map(n_jobs: int) -> Callable[[Callable[[Any], Any], list[Any]], list[Any]]:
    """``map(function, tasks)`` in task order: in this process for ``n_jobs`` 1, else over
    joblib's worker processes (the current backend; loky by default).

    Parameters
    ----------
    n_jobs : int
        Worker processes (at least 1).

    Raises
    ------
    InputError
        For ``n_jobs`` below 1.
    """
    if not isinstance(n_jobs, int) or n_jobs < 1:
        raise InputError("n_jobs", n_jobs, "an integer >= 1")
    if n_jobs == 1:
        return lambda fn, tasks: [fn(t) for t in tasks]

    def par(fn: Callable[[Any], Any], tasks: list[Any]) -> list[Any]:
        import joblib  # only when asked for: importing the set layer stays cheap

        # ordered results: the same bank whatever the number of workers
        return list(joblib.Parallel(n_jobs=n_jobs)(joblib.delayed(fn)(t) for t in tasks))

    return par


def segmented_sets(problem: AxisProblem, verify_set: bool = True, n_jobs: int = 1
                   ) -> SegmentSets:
    """Build and (unless ``verify_set`` is False) independently verify per-segment sets.

    Tries the witnesses of :data:`R_SCALES` in turn; the first construction that converges within
    :data:`SEGMENT_ROUND_CAP` rounds and :data:`SEGMENT_FACET_CAP` rows per segment is verified,
    and a failing verification is an error (never stored). No wall time decides the outcome.

    Parameters
    ----------
    problem : AxisProblem
        The axis problem with one model and one ``segment_S`` per segment.
    verify_set : bool
        Run the verifier (False only for the existence trials of the tolerance search).
    n_jobs : int
        Worker processes over the segments (construction rounds and checks); the sets do not
        depend on it.

    Raises
    ------
    NotCertifiableError
        When no witness gives hand-over safe sets, or the sets fail the verifier.
    """
    if len(problem.segment_S) != len(problem.systems):
        raise ValueError("problem: lacks per-segment state constraints; allowed: a beam problem")
    C = Polytope(problem.C_A, problem.C_b)
    S = [Polytope(A, b) for A, b in problem.segment_S]
    graph = chain_successors(len(problem.systems))
    t0 = time.perf_counter()
    why = []
    for scale in R_SCALES:
        gains = segment_gains(problem, scale)
        res = rpi_switched(problem.systems, S, C, [g[0] for g in gains], [g[1] for g in gains],
                           graph, map_fn=None if n_jobs == 1 else segment_map(n_jobs),
                           max_iter=SEGMENT_ROUND_CAP, facet_cap=SEGMENT_FACET_CAP)
        if not res.converged:
            why.append(f"R x {scale:g}: {res.message}")
            continue
        sets = tuple((np.array(p.A), np.array(p.b)) for p in res.P)
        info = {"R_scale": scale, "rounds": res.iterations,
                "facets": [len(b) for _, b in sets]}
        if not verify_set:
            ver: dict[str, Any] = {"passed": True, "worst_margin": float("nan"),
                                   "message": "not verified", "method": "segments+handover"}
        else:
            ver = verify_segments(problem, sets, gains, graph, n_jobs)
            if not ver["passed"]:
                raise NotCertifiableError(f"{problem.axis}-axis per-segment sets failed "
                                          f"independent verification: {ver['message']}")
        info["wall_time_s"] = time.perf_counter() - t0
        # the weighting is kept so that one segment can be rebuilt with its own witness later
        return SegmentSets(sets, gains, graph, ver | {"R_scale": scale}, info)
    raise NotCertifiableError(f"{problem.axis}-axis: no per-segment hand-over safe sets: "
                              + "; ".join(why))


def rebuild_segments(problem: AxisProblem, sets: list[tuple[np.ndarray, np.ndarray] | None],
                     witness: list[Gain | None], scale: float) -> SegmentSets:
    """Rebuild the segments whose set is ``None`` alone, the others held as stored, and verify
    the whole bank again (docs/theory.md §7.3).

    The rebuilt segments get their designed witness (``R`` scaled by ``scale``, the bank's); the
    kept ones keep their stored witness and arrays, bit for bit. Every segment and every ordered
    hand-over is checked afterwards, the kept neighbours' hand-overs into a rebuilt set included.

    Parameters
    ----------
    problem : AxisProblem
        The axis problem the bank was built for.
    sets : list of (A, b) or None
        The stored sets; ``None`` for a missing, corrupted or stale segment.
    witness : list of (K, K_a) or None
        The stored witnesses (``None`` where the set is).
    scale : float
        The bank's witness weighting (``R_scale`` of its verification record).

    Raises
    ------
    NotCertifiableError
        When the rebuilt sets do not hand over (the caller then rebuilds the whole bank).
    """
    t0 = time.perf_counter()
    stale = [i for i, st in enumerate(sets) if st is None]
    designed = segment_gains(problem, scale)
    gains = tuple(w if w is not None and sets[i] is not None else designed[i]
                  for i, w in enumerate(witness))
    fixed = {i: Polytope(*st) for i, st in enumerate(sets) if st is not None}
    graph = chain_successors(len(problem.systems))
    res = rpi_switched(problem.systems, [Polytope(A, b) for A, b in problem.segment_S],
                       Polytope(problem.C_A, problem.C_b), [g[0] for g in gains],
                       [g[1] for g in gains], graph, fixed=fixed, max_iter=SEGMENT_ROUND_CAP,
                       facet_cap=SEGMENT_FACET_CAP)
    if not res.converged:
        raise NotCertifiableError(f"segments {stale} rebuilt alone: {res.message}")
    new = tuple(st if st is not None else (np.array(res.P[i].A), np.array(res.P[i].b))
                for i, st in enumerate(sets))
    ver = verify_segments(problem, new, gains, graph)
    if not ver["passed"]:
        raise NotCertifiableError(f"segments {stale} rebuilt alone do not hand over: "
                                  f"{ver['message']}")
    info = {"R_scale": scale, "rounds": res.iterations, "facets": [len(b) for _, b in new],
            "wall_time_s": time.perf_counter() - t0, "rebuilt": stale}
    return SegmentSets(new, gains, graph, ver | {"R_scale": scale, "rebuilt_segments": stale},
                       info)


def handover_target(sets: tuple[tuple[np.ndarray, np.ndarray], ...],
                    successors: tuple[tuple[int, ...], ...], C_A: np.ndarray, C_b: np.ndarray
                    ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per segment, the facets of ``P_s ∩ P_s'`` over its successors: the set the MPC's step-1
    successor must lie in (the sets it may hand over into), without rows redundant on ``C``.

    Every segment gets the same number of rows (the QP keeps one sparsity pattern): shorter ones
    repeat their first row, which changes neither the set nor the exact step-1 check.

    Parameters
    ----------
    sets : tuple of (A, b)
        Each segment's facets.
    successors : tuple of tuple of int
        The segments each one hands over into.
    C_A, C_b : ndarray
        Reference domain.
    """
    C = Polytope(C_A, C_b)
    out = []
    for succ in successors:
        P = Polytope(np.vstack([sets[t][0] for t in succ]),
                     np.concatenate([sets[t][1] for t in succ])).minimal(context=C)
        out.append((np.array(P.A), np.array(P.b)))
    k = max(b.size for _, b in out)
    return [(np.vstack([A] + [A[:1]] * (k - b.size)), np.concatenate([b] + [b[:1]] * (k - b.size)))
            for A, b in out]
