"""Independent verification of a set that comes with its linear witness, facet by facet.

The vertex check of :mod:`invariant_sets.verify` needs every vertex of ``R = C ∩ P``; their number
explodes with the dimension, and floating-point enumeration fails on the near-degenerate faces
that Minkowski sums of flat disturbance sets produce. When the set comes with the feedback that
holds it, ``u = K z + K_a a`` (one gain per model), invariance is a finite list of LPs over ``R``,
none of which needs a vertex:

- every facet ``i`` of ``P`` and model: ``max_{z in R} A_i (F + G K) z + max_{a in box}
  A_i (E_a + G K_a) a + h_W(A_i E_w) <= b_i``;
- every row of ``U``: ``max_{z, a} U_j (K z + K_a a) <= U_b,j``;
- every mixed row: ``max_{z, a} (Y_z + Y_u K) z + (Y_a + Y_u K_a) a <= Y_b``;
- every row of ``S``: ``max_{z in R} S_j z <= S_b,j``.

Together they say that the witness's input is admissible at every point of ``R`` and every known
input, and that its successor lies in ``P`` for every disturbance: ``R`` is RCI (the witness is
one input that works), and the online step-1 constraint always has a solution. Each LP is exact,
so the check is exact for the witness; a set that is RCI only under another input law can fail it
(then the vertex check decides). The LPs are this module's own (HiGHS through
:func:`scipy.optimize.linprog` with the verifier's tolerances); like the vertex check it shares no
code with the algorithms that build sets, and reuses only the vertex verifier's row normalisation,
model reading and box corners (the support of ``W`` is an LP here too).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import linprog

from .tolerances import VERIFY_TOL
from .verify import (
    _VERIFY_HIGHS,
    VerificationResult,
    _as_models,
    _box_corners,
    _repeat_block,
    _unit_rows,
)

__all__ = ["verify_handover_witness", "verify_rci_witness"]


#: Objectives solved together in one block-diagonal LP (separable: maximising the sum maximises
#: each block), which is far faster than one solver call each.
_BLOCK = 200


def _max_over_R(D: np.ndarray, H_A: np.ndarray, H_b: np.ndarray) -> tuple[np.ndarray, int]:
    """``max_{z in R} d z`` for every row ``d`` of ``D``; status of the first failure (0 when
    all solved). The values are recomputed in floating point from the returned maximisers."""
    n = H_A.shape[1]
    out = np.empty(D.shape[0])
    for start in range(0, D.shape[0], _BLOCK):
        Dc = D[start : start + _BLOCK]
        N = Dc.shape[0]
        res = linprog(-Dc.ravel(), A_ub=_repeat_block(H_A, N),
                      b_ub=np.tile(H_b, N), bounds=[(None, None)] * (n * N), method="highs",
                      options=_VERIFY_HIGHS)
        if res.status != 0:
            return out, int(res.status)
        Z = res.x.reshape(N, n)
        out[start : start + N] = np.einsum("ij,ij->i", Dc, Z)
    return out, 0


def _max_over_box(D: np.ndarray, a_max: np.ndarray) -> np.ndarray:
    corners = _box_corners(a_max)
    if corners.shape[1] == 0:
        return np.zeros(D.shape[0])
    return np.asarray(np.max(D @ corners.T, axis=1))


def _gains(witness: Any, n_models: int, m: int, n: int, p: int
           ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``[(K, K_a)]`` per model from one pair or a list of pairs."""
    # one pair (K, K_a) has an array first; a list of pairs has a pair first
    if len(witness) == 2 and not isinstance(witness[0], (tuple, list)):
        pairs = [witness] * n_models
    else:
        pairs = list(witness)
    if len(pairs) != n_models:
        raise ValueError(f"witness: got {len(pairs)} gain pairs; allowed: one, or one per model "
                         f"({n_models})")
    out = []
    for i, (K, K_a) in enumerate(pairs):
        K = np.asarray(K, float).reshape(m, n)
        K_a = np.asarray(K_a, float).reshape(m, p) if p else np.zeros((m, 0))
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(K_a))):
            raise ValueError(f"witness[{i}]: got non-finite gains; allowed: finite arrays")
        out.append((K, K_a))
    return out


def _bounded_and_nonempty(H_A: np.ndarray, H_b: np.ndarray
                          ) -> tuple[str, dict[str, bool]] | None:
    """``None`` when ``R`` is non-empty and bounded (its bounding box by LP), else the failure."""
    n = H_A.shape[1]
    _, status = _max_over_R(np.vstack([np.eye(n), -np.eye(n)]), H_A, H_b)
    if status == 2:
        return "FAIL: C ∩ P is empty", {"nonempty": False}
    if status != 0:
        return f"FAIL: C ∩ P is unbounded or its LP failed (status {status})", {"bounded": False}
    return None


def _input_rows(mdl: Any, K: np.ndarray, K_a: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows of ``U`` and ``Y`` on the witness's input, as ``Dz z + Da a <= r`` (unit rows)."""
    n, p = K.shape[1], K_a.shape[1]
    rows, E_rows, rhs = [np.zeros((0, n))], [np.zeros((0, p))], [np.zeros(0)]
    if mdl.U_A.size:
        UA, Ub = _unit_rows(mdl.U_A, mdl.U_b)
        rows.append(UA @ K)
        E_rows.append(UA @ K_a)
        rhs.append(Ub)
    if mdl.Y_b.size:
        Yz, Ya = mdl.Y_z + mdl.Y_u @ K, mdl.Y_a + mdl.Y_u @ K_a
        nrm = np.linalg.norm(np.hstack([Yz, Ya]), axis=1)
        nrm = np.where(nrm > 0, nrm, 1.0)
        rows.append(Yz / nrm[:, None])
        E_rows.append(Ya / nrm[:, None])
        rhs.append(mdl.Y_b / nrm)
    return np.vstack(rows), np.vstack(E_rows), np.concatenate(rhs)


def verify_rci_witness(
    A: ArrayLike,
    b: ArrayLike,
    systems: Any,
    witness: tuple[ArrayLike, ArrayLike] | Sequence[tuple[ArrayLike, ArrayLike]],
    C_A: ArrayLike | None = None,
    C_b: ArrayLike | None = None,
    S_A: ArrayLike | None = None,
    S_b: ArrayLike | None = None,
    tol: float = VERIFY_TOL,
) -> VerificationResult:
    """Check that ``C ∩ {A z <= b}`` is RCI for every model under the witness feedback.

    Parameters
    ----------
    A, b : arrays (k, n), (k,)
        Facets of ``P`` (any row scaling; normalised here), caller units.
    systems : LinearSystem, mapping, or a list of them
        Models, as for :func:`~invariant_sets.verify.verify_rci`.
    witness : (K, K_a) or list of (K, K_a)
        The feedback ``u = K z + K_a a``, one for all models or one per model; ``K`` (m, n),
        ``K_a`` (m, p).
    C_A, C_b : arrays, optional
        Reference domain (not required to be invariant).
    S_A, S_b : arrays, optional
        State constraints; ``C ∩ P ⊆ S`` is checked by LP.
    tol : float
        Pass threshold on every margin (distance on unit rows): pass when ``>= -tol``.

    Returns
    -------
    VerificationResult
        ``n_vertices`` is 0 (none enumerated); ``details`` has ``method`` (``"witness"``) and
        ``model_margins`` (each model's worst facet margin) and ``model_input_violations``.
    """
    t0 = time.perf_counter()
    An, bn = _unit_rows(A, b)
    n = An.shape[1]
    models = _as_models(systems, n)
    H_A, H_b = An, bn
    if C_A is not None and np.asarray(C_A).size:
        CA, Cb = _unit_rows(C_A, np.asarray(C_b, float))
        H_A, H_b = np.vstack([An, CA]), np.concatenate([bn, Cb])
    m, p = models[0].G.shape[1], models[0].E_a.shape[1]
    gains = _gains(witness, len(models), m, n, p)
    n_lps = 0

    def result(passed: bool, msg: str, **kw: Any) -> VerificationResult:
        base: dict[str, Any] = dict(
            passed=passed, worst_margin=-np.inf, worst_vertex=None, worst_a=None,
            worst_model=None, n_lps=n_lps, n_vertices=0, nonempty=True, bounded=True,
            S_margin=np.nan, input_violation=np.nan, message=msg, tol=tol,
            wall_time_s=time.perf_counter() - t0, details={"method": "witness"},
        )
        base.update(kw)
        return VerificationResult(**base)

    failure = _bounded_and_nonempty(H_A, H_b)
    n_lps += 2 * n
    if failure is not None:
        return result(False, failure[0], **failure[1])
    S_margin = np.inf
    if S_A is not None and np.asarray(S_A).size:
        SA, Sb = _unit_rows(S_A, np.asarray(S_b, float))
        s_max, status = _max_over_R(SA, H_A, H_b)
        n_lps += SA.shape[0]
        S_margin = float(np.min(Sb - s_max))
    worst_margin, worst_model, input_viol = np.inf, None, 0.0
    model_margins: list[float] = []
    model_violations: list[float] = []
    for mi, (mdl, (K, K_a)) in enumerate(zip(models, gains, strict=True)):
        A_cl = mdl.F + mdl.G @ K
        E_cl = mdl.E_a + mdl.G @ K_a
        z_part, status = _max_over_R(An @ A_cl, H_A, H_b)
        n_lps += An.shape[0]
        if status != 0:
            return result(False, f"FAIL: a facet LP of model {mi} did not solve (status "
                                 f"{status})", worst_model=mi)
        WA, Wb = _unit_rows(mdl.W_A, mdl.W_b)
        h_W, status = _max_over_R(An @ mdl.E_w, WA, Wb)
        n_lps += An.shape[0]
        if status != 0:
            return result(False, f"FAIL: W of model {mi} is empty or unbounded (LP status "
                                 f"{status})", worst_model=mi)
        lhs = z_part + _max_over_box(An @ E_cl, mdl.a_max) + h_W
        margins = bn - lhs
        j = int(np.argmin(margins))
        model_margins.append(float(margins[j]))
        if margins[j] < worst_margin:
            worst_margin, worst_model = float(margins[j]), mi
        Dz, Da, r = _input_rows(mdl, K, K_a)
        if r.size:
            zmax, status = _max_over_R(Dz, H_A, H_b)
            n_lps += Dz.shape[0]
            if status != 0:
                return result(False, f"FAIL: an input LP of model {mi} did not solve (status "
                                     f"{status})", worst_model=mi)
            viol = float(np.max(zmax + _max_over_box(Da, mdl.a_max) - r))
            input_viol = max(input_viol, viol)
            model_violations.append(viol)
        else:
            model_violations.append(0.0)
    passed = worst_margin >= -tol and S_margin >= -tol and input_viol <= tol
    if passed:
        msg = (f"PASS (witness): worst margin {worst_margin:.3g} over {len(models)} models, "
               f"{n_lps} LPs")
    else:
        why = []
        if worst_margin < -tol:
            why.append(f"the witness's successor leaves P by {-worst_margin:.3g} (model "
                       f"{worst_model})")
        if S_margin < -tol:
            why.append(f"C ∩ P is not inside S (violation {-S_margin:.3g})")
        if input_viol > tol:
            why.append(f"the witness's input violates U or Y by {input_viol:.3g}")
        msg = "FAIL (witness): " + "; ".join(why)
    return result(passed, msg, worst_margin=worst_margin, worst_model=worst_model,
                  S_margin=S_margin, input_violation=input_viol,
                  details={"method": "witness", "model_margins": model_margins,
                           "model_input_violations": model_violations})


def verify_handover_witness(
    A_from: ArrayLike,
    b_from: ArrayLike,
    A_to: ArrayLike,
    b_to: ArrayLike,
    system: Any,
    witness: tuple[ArrayLike, ArrayLike],
    C_A: ArrayLike | None = None,
    C_b: ArrayLike | None = None,
    tol: float = VERIFY_TOL,
) -> VerificationResult:
    """Check that the witness keeps every successor of ``C ∩ {A_from z <= b_from}`` inside
    ``{A_to z <= b_to}``, for every disturbance and known input (a hand-over between two sets).

    One LP per facet ``i`` of the target: ``max_{z in C ∩ P_from} A_to,i (F + G K) z + max_a
    A_to,i (E_a + G K_a) a + h_W(A_to,i E_w) <= b_to,i`` (containment of the one-step image in a
    polytope, facet by facet). The witness's admissibility (``U``, ``Y``) on ``C ∩ P_from`` is
    checked by :func:`verify_rci_witness` on the source set with the same witness; together the
    two say that one admissible input puts the successor in both sets.

    Parameters
    ----------
    A_from, b_from : arrays (k, n), (k,)
        Facets of the source set ``P_from`` (caller units).
    A_to, b_to : arrays (l, n), (l,)
        Facets of the target set ``P_to``.
    system : LinearSystem or mapping
        The model that acts during the step (the source's).
    witness : (K, K_a)
        The source's feedback ``u = K z + K_a a``.
    C_A, C_b : arrays, optional
        Reference domain of the source set.
    tol : float
        Pass threshold on every margin (distance on unit rows of the target).

    Returns
    -------
    VerificationResult
        ``worst_margin`` is the smallest facet margin of the target; ``details["method"]`` is
        ``"handover"``.
    """
    t0 = time.perf_counter()
    Af, bf = _unit_rows(A_from, b_from)
    At, bt = _unit_rows(A_to, b_to)
    n = Af.shape[1]
    if At.shape[1] != n:
        raise ValueError(f"A_to: got {At.shape[1]} columns; allowed: {n} (as A_from)")
    (mdl,) = _as_models([system], n)
    H_A, H_b = Af, bf
    if C_A is not None and np.asarray(C_A).size:
        CA, Cb = _unit_rows(C_A, np.asarray(C_b, float))
        H_A, H_b = np.vstack([Af, CA]), np.concatenate([bf, Cb])
    ((K, K_a),) = _gains([witness], 1, mdl.G.shape[1], n, mdl.E_a.shape[1])
    n_lps = 2 * n

    def result(passed: bool, msg: str, margin: float = -np.inf, **kw: Any) -> VerificationResult:
        base: dict[str, Any] = dict(
            passed=passed, worst_margin=margin, worst_vertex=None, worst_a=None,
            worst_model=0, n_lps=n_lps, n_vertices=0, nonempty=True, bounded=True,
            S_margin=np.nan, input_violation=np.nan, message=msg, tol=tol,
            wall_time_s=time.perf_counter() - t0, details={"method": "handover"},
        )
        base.update(kw)
        return VerificationResult(**base)

    failure = _bounded_and_nonempty(H_A, H_b)
    if failure is not None:
        return result(False, failure[0], **failure[1])
    z_part, status = _max_over_R(At @ (mdl.F + mdl.G @ K), H_A, H_b)
    n_lps += At.shape[0]
    if status != 0:
        return result(False, f"FAIL: a hand-over LP did not solve (status {status})")
    WA, Wb = _unit_rows(mdl.W_A, mdl.W_b)
    h_W, status = _max_over_R(At @ mdl.E_w, WA, Wb)
    n_lps += At.shape[0]
    if status != 0:
        return result(False, f"FAIL: W is empty or unbounded (LP status {status})")
    margins = bt - (z_part + _max_over_box(At @ (mdl.E_a + mdl.G @ K_a), mdl.a_max) + h_W)
    worst = float(np.min(margins))
    if worst >= -tol:
        return result(True, f"PASS (hand-over): worst margin {worst:.3g} over {At.shape[0]} "
                            f"target facets", worst)
    return result(False, f"FAIL (hand-over): the witness's successor leaves the target set by "
                         f"{-worst:.3g} (facet {int(np.argmin(margins))})", worst)
