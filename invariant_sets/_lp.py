"""Small LP helper for the algorithms: HiGHS through ``highspy`` (one reused solver object).

The algorithms solve many thousands of tiny LPs, for which the Python overhead of
:func:`scipy.optimize.linprog` (about 10x the solve time) dominates; the HiGHS bindings are called
directly instead, with :func:`scipy.optimize.linprog` (also HiGHS) as the fallback whenever the
direct call does not return a clear status. The independent verifier (:mod:`.verify`) does not use
this module.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
from scipy.optimize import linprog

from .tolerances import HIGHS_OPTIONS

try:  # pragma: no cover - import guard
    import highspy

    _HighsClass: Any = getattr(highspy, "_Highs", None) or highspy.Highs
    _INF: float = highspy.kHighsInf
    _HAVE_HIGHSPY = True
except ImportError:  # pragma: no cover
    _HAVE_HIGHSPY = False

__all__ = ["Bound", "Bounds", "LPResult", "solve_lp"]

#: One variable's ``(lower, upper)``; ``None`` is unbounded on that side.
Bound: TypeAlias = tuple[float | None, float | None]
#: One bound for every variable, or one per variable.
Bounds: TypeAlias = Bound | Sequence[Bound] | None

_local = threading.local()


@dataclass(frozen=True)
class LPResult:
    """Outcome of one LP: ``status`` is "optimal", "infeasible", "unbounded" or "error"."""

    status: str
    x: np.ndarray | None
    value: float


def _solver() -> Any:
    h = getattr(_local, "h", None)
    if h is None:
        h = _HighsClass()
        h.setOptionValue("output_flag", False)
        for k, v in HIGHS_OPTIONS.items():
            h.setOptionValue(k, v)
        _local.h = h
    return h


def _bounds_arrays(bounds: Bounds, n: int) -> tuple[np.ndarray, np.ndarray]:
    if bounds is None:
        bounds = (None, None)
    per_var: Sequence[Any]
    if isinstance(bounds, tuple) and len(bounds) == 2 and not isinstance(bounds[0], tuple):
        per_var = [bounds] * n
    else:
        per_var = bounds
    lo = np.array([-_INF if b[0] is None else float(b[0]) for b in per_var])
    hi = np.array([_INF if b[1] is None else float(b[1]) for b in per_var])
    return lo, hi


def _solve_highspy(
    c: np.ndarray, A_ub: np.ndarray | None, b_ub: np.ndarray | None, bounds: Bounds, sign: float
) -> LPResult | None:
    n = c.size
    h = _solver()
    lp = highspy.HighsLp()
    lp.num_col_ = n
    lo, hi = _bounds_arrays(bounds, n)
    lp.col_cost_ = sign * c
    lp.col_lower_ = lo
    lp.col_upper_ = hi
    if A_ub is None:
        A_ub = np.zeros((0, n))
        b_ub = np.zeros(0)
    k = A_ub.shape[0]
    lp.num_row_ = k
    lp.row_lower_ = np.full(k, -_INF)
    lp.row_upper_ = np.asarray(b_ub, dtype=float)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = np.arange(n + 1, dtype=np.int32) * k
    lp.a_matrix_.index_ = np.tile(np.arange(k, dtype=np.int32), n)
    lp.a_matrix_.value_ = np.ascontiguousarray(A_ub.T).ravel()
    h.clearModel()
    h.passModel(lp)
    h.run()
    st = h.getModelStatus()
    MS = highspy.HighsModelStatus
    if st == MS.kOptimal:
        x = np.array(h.getSolution().col_value)
        return LPResult("optimal", x, float(c @ x))
    if st == MS.kInfeasible:
        return LPResult("infeasible", None, np.nan)
    if st == MS.kUnbounded:
        return LPResult("unbounded", None, np.inf if sign < 0 else -np.inf)
    return None


def solve_lp(
    c: np.ndarray,
    A_ub: np.ndarray | None,
    b_ub: np.ndarray | None,
    bounds: Bounds = None,
    maximize: bool = False,
) -> LPResult:
    """Solve ``min c @ x`` (or max) subject to ``A_ub x <= b_ub`` with free variables by default."""
    c = np.asarray(c, dtype=float).ravel()
    sign = -1.0 if maximize else 1.0
    if A_ub is not None and A_ub.shape[0] == 0:
        A_ub, b_ub = None, None
    if _HAVE_HIGHSPY:
        res = _solve_highspy(c, A_ub, b_ub, bounds, sign)
        if res is not None:
            return res
    if bounds is None:
        bounds = (None, None)
    res = linprog(
        sign * c, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs", options=HIGHS_OPTIONS
    )
    if res.status == 0:
        return LPResult("optimal", res.x, sign * float(res.fun))
    if res.status == 2:
        return LPResult("infeasible", None, np.nan)
    if res.status == 3:
        return LPResult("unbounded", None, np.inf if maximize else -np.inf)
    return LPResult("error", None, np.nan)
