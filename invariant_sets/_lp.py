"""Small LP helpers on top of :func:`scipy.optimize.linprog` (HiGHS) used by the algorithms."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from .tolerances import HIGHS_OPTIONS


@dataclass(frozen=True)
class LPResult:
    """Outcome of one LP: ``status`` is "optimal", "infeasible", "unbounded" or "error"."""

    status: str
    x: np.ndarray | None
    value: float


def solve_lp(
    c: np.ndarray,
    A_ub: np.ndarray | None,
    b_ub: np.ndarray | None,
    bounds: list[tuple[float | None, float | None]] | tuple | None = None,
    maximize: bool = False,
) -> LPResult:
    """Solve ``min c @ x`` (or max) subject to ``A_ub x <= b_ub`` with free variables by default."""
    c = np.asarray(c, dtype=float)
    sign = -1.0 if maximize else 1.0
    if bounds is None:
        bounds = (None, None)
    if A_ub is not None and A_ub.shape[0] == 0:
        A_ub, b_ub = None, None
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
