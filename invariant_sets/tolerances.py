"""The single tolerance policy of :mod:`invariant_sets`.

Every H-representation is stored with unit-norm rows (Euclidean norm of each row of ``A`` is 1), so
every tolerance below is a *distance* in the caller's (scaled) coordinates, e.g. micrometres or
mm/s. Callers are expected to scale their coordinates so that the interesting quantities are of
order 1 to 1e4; the tolerances are then far below any physical resolution.

``FEAS_TOL``
    A point ``x`` satisfies a row when ``a @ x <= b + FEAS_TOL``. Also the HiGHS primal/dual
    feasibility tolerance requested for every LP.
``REDUNDANCY_TOL``
    A row is dropped as redundant when its maximum over the other rows is ``<= b + REDUNDANCY_TOL``.
    Dropping such a row enlarges the set by at most this distance, which the certification margin
    below absorbs.
``ZERO_ROW_TOL``
    A row whose norm is below this (before normalisation) is treated as ``0 @ x <= b``.
``EMPTY_TOL``
    A polytope whose Chebyshev radius is ``<= EMPTY_TOL`` is treated as empty (it has no interior
    that a certificate could rely on).
``CERT_MARGIN``
    The safety margin the RCI algorithms build in: successor constraints are imposed with the
    right-hand side reduced by this amount, so that the independent verifier sees a positive worst
    margin of about this size instead of a value at the level of floating-point noise.
``VERIFY_TOL``
    The verifier passes a set when its worst margin (recomputed in floating point from the LP's
    returned input, not read from the LP objective) is ``>= -VERIFY_TOL``.
"""

from __future__ import annotations

__all__ = [
    "CERT_MARGIN",
    "EMPTY_TOL",
    "FEAS_TOL",
    "HIGHS_OPTIONS",
    "REDUNDANCY_TOL",
    "VERIFY_TOL",
    "ZERO_ROW_TOL",
]

FEAS_TOL: float = 1e-9
REDUNDANCY_TOL: float = 1e-9
ZERO_ROW_TOL: float = 1e-12
EMPTY_TOL: float = 1e-9
CERT_MARGIN: float = 1e-6
VERIFY_TOL: float = 1e-9

#: HiGHS options used by every LP of the algorithms (the verifier sets its own).
HIGHS_OPTIONS: dict[str, float] = {
    "primal_feasibility_tolerance": FEAS_TOL,
    "dual_feasibility_tolerance": FEAS_TOL,
}
