"""The robust predecessor operator for the ∀a ∃u ∀w game.

For a list of models and a target ``P = {z : A z <= b}``::

    Pre_box(P) = ⋂_models ⋂_{a in vert(box)} {z : ∃u ∈ U, (z, u, a) ∈ Y,
                                                 A (F z + G u + E_a a) <= b - h_W(A E_w)}

The tightening ``h_W(A E_w)`` (support function of W, one LP per row or closed form for a box) is
exact because ``w`` enters additively and is chosen after ``u``. The existential ``u`` is removed by
one projection of the lifted set in ``(z, a, u)`` onto ``(z, a)`` (Fourier–Motzkin with pruning),
which is then sliced at every vertex of the known-input box: because the controller knows ``a``
before choosing ``u``, ``u`` may depend on ``a``, and by convexity the vertices of the box suffice.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .polytope import Polytope
from .system import LinearSystem, as_system_list

__all__ = ["pre_box"]


def _lifted(sys: LinearSystem, P: Polytope, margin: float) -> Polytope:
    """The set of (z, a, u) with an admissible u that reaches P ⊖ margin for every w."""
    n, m, p = sys.n, sys.m, sys.p
    A, b = P.A, P.b - margin
    h = sys.disturbance_tightening(A)
    rows = [np.hstack([A @ sys.F, A @ sys.E_a, A @ sys.G])]
    rhs = [b - h]
    rows.append(np.hstack([np.zeros((sys.U_A.shape[0], n + p)), sys.U_A]))
    rhs.append(sys.U_b)
    if sys.has_mixed:
        rows.append(np.hstack([sys.Y_z, sys.Y_a, sys.Y_u]))
        rhs.append(sys.Y_b)
    if p:
        eye = np.eye(p)
        rows.append(np.hstack([np.zeros((2 * p, n)), np.vstack([eye, -eye]), np.zeros((2 * p, m))]))
        rhs.append(np.concatenate([sys.a_max, sys.a_max]))
    return Polytope(np.vstack(rows), np.concatenate(rhs), n=n + p + m)


def pre_box(
    systems: LinearSystem | Sequence[LinearSystem],
    P: Polytope,
    C: Polytope | None = None,
    margin: float = 0.0,
    context: Polytope | None = None,
    method: str = "auto",
    deadline: float | None = None,
) -> Polytope:
    """Robust predecessor of ``P`` for every model of ``systems`` (∀a ∃u ∀w game).

    Parameters
    ----------
    systems : LinearSystem or list of LinearSystem
        One model or several with the same dimensions (the result is the intersection).
    P : Polytope
        Target set in state coordinates (caller units).
    C : Polytope, optional
        Reference domain. Rows of the result that are redundant on ``C ∩ context ∩ result`` are
        dropped (the result is exact on ``C``, which is all the algorithms need).
    margin : float
        Distance (state units on the unit rows of ``P``) by which the target is shrunk: the
        successor must lie in ``P ⊖ margin·ball``. 0 gives the exact operator.
    context : Polytope, optional
        Further region on which the result only needs to be exact (e.g. ``C ∩ P`` when the
        caller intersects with ``P`` anyway); used to prune during the projection.
    method : {"auto", "fm", "vertex"}
        Projection method, see :meth:`Polytope.project`.
    deadline : float, optional
        A :func:`time.perf_counter` value after which :class:`DeadlineExceeded` is raised.

    Returns
    -------
    Polytope
        ``Pre_box(P)``, exact on ``C ∩ context``; the canonical empty polytope when it is empty
        there.
    """
    models = as_system_list(systems)
    n, p = models[0].n, models[0].p
    if not isinstance(P, Polytope) or P.n != n:
        raise ValueError(f"P: got {P!r}; allowed: a Polytope of dimension {n}")
    if margin < 0:
        raise ValueError(f"margin: got {margin}; allowed: a non-negative distance")
    ctx = context
    if C is not None:
        if C.n != n:
            raise ValueError(f"C: got dimension {C.n}; allowed: {n}")
        ctx = C if ctx is None else C.intersect(ctx)
    ctx_za = None
    if ctx is not None:
        ctx_za = ctx
        if p:
            a_max = models[0].a_max
            for s in models[1:]:
                a_max = np.maximum(a_max, s.a_max)
            box = Polytope.from_box(-a_max, a_max)
            ctx_za = Polytope(
                np.block([[ctx.A, np.zeros((ctx.n_facets, p))], [np.zeros((2 * p, n)), box.A]]),
                np.concatenate([ctx.b, box.b]),
                n=n + p,
            )
    rows_A, rows_b = [], []
    for sys in models:
        lifted = _lifted(sys, P, margin)
        proj = lifted.project(
            list(range(n + p)), context=ctx_za, method=method, deadline=deadline
        )
        for a in sys.a_vertices():
            sl = proj.slice(list(range(n, n + p)), a) if p else proj
            rows_A.append(sl.A)
            rows_b.append(sl.b)
    out = Polytope(np.vstack(rows_A), np.concatenate(rows_b), n=n)
    return out.minimal(context=ctx)
