"""A necessary condition for any robust control invariant set: holding one disturbance sequence.

If a set ``Ω ⊆ S ∩ C`` is robust control invariant for ``z+ = F z + G u + E_a a + E_w w``, then
for *every* admissible sequence of ``(a, w)`` some controller keeps the state in ``Ω``, so in
particular for a constant pair ``(a, w)`` held for ``N`` samples there is a trajectory
``z_0 … z_N`` in ``S ∩ C`` with inputs in ``U`` and the mixed rows ``Y`` satisfied. When the
linear program "find such a trajectory" is infeasible, no controller of any kind (linear,
nonlinear, dynamic, with any set) holds the constraints against that disturbance: the problem has
no RCI set at all. The infeasibility is proven by a dual (Farkas) certificate that
:func:`verify_not_held` re-checks with matrix products only, no solver.

The certificate: with ``A_ub x <= b_ub`` and ``A_eq x = b_eq`` the trajectory LP (``x`` the
stacked states and inputs), multipliers ``y >= 0`` and ``mu`` with residual
``r = A_ub^T y + A_eq^T mu`` give, for every solution ``x``, ``r^T x <= y^T b_ub + mu^T b_eq``;
since every solution lies in the box ``|x_i| <= X_i`` of ``S ∩ C`` and ``U``,
``y^T b_ub + mu^T b_eq + sum |r_i| X_i < 0`` contradicts the existence of a solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.optimize import linprog

from .polytope import Polytope
from .system import LinearSystem

__all__ = ["HoldingLP", "HoldingResult", "holding_lp", "holding_test", "verify_not_held"]

#: Smallest certified violation (relative to ``sum y_i |b_i|``) that counts as a proof; below it
#: the float64 sums of the check itself could decide the sign.
PROOF_REL = 1e-7
#: Relative room for rounding when the pair is checked to lie in ``W`` and the known-input box.
ADMISSIBLE_ROOM = 1e-9


@dataclass(frozen=True)
class HoldingResult:
    """Whether one constant disturbance can be held for ``horizon`` samples.

    Attributes
    ----------
    held : bool
        True when a trajectory inside the constraints exists (the test says nothing then).
    proven : bool
        True when it does not and the dual certificate verifies (:func:`verify_not_held`):
        then no RCI set exists for the problem.
    horizon : int
        Samples the pair was held for.
    w, a : ndarray
        The disturbance and the known input held constant.
    slack : float
        The smallest uniform relaxation of every inequality row (in units of the row's
        Euclidean norm) that makes a trajectory exist; ``<= 0`` when one exists.
    margin : float
        The certificate's verified violation, in the same units (``> 0`` proves infeasibility).
    weight : dict
        Share of the certificate's multipliers on each family of rows (``"S"``, ``"C"``,
        ``"U"``, ``"Y"``), each row family's total ``y_i |a_i|``, normalised to sum 1: which
        constraints the proof leans on.
    row_weight : dict
        The same per row of the family (``"S3"`` is row 3 of ``S``), summed over the samples.
    y, mu : ndarray
        The certificate's multipliers of the inequality and equality rows of
        :func:`holding_lp` (empty when nothing is proven), for :func:`verify_not_held`.
    """

    held: bool
    proven: bool
    horizon: int
    w: NDArray[np.float64]
    a: NDArray[np.float64]
    slack: float
    margin: float
    weight: dict[str, float] = field(default_factory=dict)
    row_weight: dict[str, float] = field(default_factory=dict)
    y: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    mu: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class HoldingLP:
    """The trajectory LP of :func:`holding_test`: ``A_ub x <= b_ub``, ``A_eq x = b_eq`` over
    ``x = (z_0 … z_N, u_0 … u_{N-1})``, with ``|x_i| <= X_i`` for every solution and the row
    family (``"S"``, ``"C"``, ``"U"``, ``"Y"``) and index of each inequality row."""

    A_ub: sp.csr_matrix
    b_ub: NDArray[np.float64]
    A_eq: sp.csr_matrix
    b_eq: NDArray[np.float64]
    X: NDArray[np.float64]  # |x_i| <= X_i for every solution
    family: list[tuple[str, int]]  # the row family and its row index, per inequality row


def holding_lp(system: LinearSystem, S: Polytope, C: Polytope | None, w: NDArray[np.float64],
               a: NDArray[np.float64], N: int) -> HoldingLP:
    """The LP "a trajectory of ``N`` samples inside ``S ∩ C``, ``U`` and ``Y`` under the
    constant pair ``(w, a)``" (parameters as for :func:`holding_test`)."""
    n, m = system.n, system.m
    nz = (N + 1) * n
    nv = nz + N * m
    SC_A = np.asarray(S.A, float)
    SC_b = np.asarray(S.b, float)
    fam = [("S", i) for i in range(SC_A.shape[0])]
    if C is not None:
        SC_A = np.vstack([SC_A, np.asarray(C.A, float)])
        SC_b = np.concatenate([SC_b, np.asarray(C.b, float)])
        fam += [("C", i) for i in range(np.asarray(C.A).shape[0])]
    drift = system.E_a @ a + system.E_w @ w
    # x = (z_0 … z_N, u_0 … u_{N-1}); the blocks are Kronecker products (building them block by
    # block costs seconds in scipy's constructors)
    shift = sp.eye(N, N + 1, k=1, format="csr")  # picks z_{t+1}
    here = sp.eye(N, N + 1, k=0, format="csr")  # picks z_t
    eye_N = sp.identity(N, format="csr")
    A_eq = sp.hstack([sp.kron(shift, sp.identity(n)) - sp.kron(here, sp.csr_matrix(system.F)),
                      -sp.kron(eye_N, sp.csr_matrix(system.G))], format="csr")
    ub = [sp.hstack([sp.kron(sp.identity(N + 1), sp.csr_matrix(SC_A)),
                     sp.csr_matrix(((N + 1) * SC_A.shape[0], N * m))]),
          sp.hstack([sp.csr_matrix((N * system.U_A.shape[0], nz)),
                     sp.kron(eye_N, sp.csr_matrix(system.U_A))])]
    b_ub = [np.tile(SC_b, N + 1), np.tile(system.U_b, N)]
    family = fam * (N + 1) + [("U", i) for i in range(system.U_A.shape[0])] * N
    if system.Y_z is not None:
        assert system.Y_u is not None and system.Y_a is not None and system.Y_b is not None
        ub.append(sp.hstack([sp.kron(here, sp.csr_matrix(system.Y_z)),
                             sp.kron(eye_N, sp.csr_matrix(system.Y_u))]))
        b_ub.append(np.tile(system.Y_b - system.Y_a @ a, N))
        family += [("Y", i) for i in range(system.Y_z.shape[0])] * N

    # every solution lies in the bounding box of S ∩ C (states) and of U (inputs)
    box_z = Polytope(SC_A, SC_b).bounding_box()
    box_u = Polytope(system.U_A, system.U_b).bounding_box()
    Xz = np.maximum(np.abs(box_z[0]), np.abs(box_z[1]))
    Xu = np.maximum(np.abs(box_u[0]), np.abs(box_u[1]))
    X = np.concatenate([np.tile(Xz, N + 1), np.tile(Xu, N)])
    assert X.size == nv
    return HoldingLP(sp.vstack(ub, format="csr"), np.concatenate(b_ub), A_eq,
                         np.tile(drift, N), X, family)


def verify_not_held(A_ub: sp.spmatrix, b_ub: NDArray[np.float64], A_eq: sp.spmatrix,
                    b_eq: NDArray[np.float64], X: NDArray[np.float64], y: NDArray[np.float64],
                    mu: NDArray[np.float64]) -> float:
    """The violation a Farkas certificate proves for ``A_ub x <= b_ub, A_eq x = b_eq`` (matrix
    products only, no solver).

    Parameters
    ----------
    A_ub, b_ub, A_eq, b_eq : arrays
        The system (sparse matrices accepted).
    X : ndarray
        ``|x_i| <= X_i`` for every solution (``inf`` allowed where the residual is exactly 0).
    y, mu : ndarray
        Multipliers of the inequality and equality rows.

    Returns
    -------
    float
        ``-(y^T b_ub + mu^T b_eq + sum |r_i| X_i)`` with ``r = A_ub^T y + A_eq^T mu``, when
        ``y >= 0``; ``-inf`` otherwise. Positive: the system has no solution (for the check's
        own float64 rounding, compare it with :data:`PROOF_REL` times ``sum y_i |b_i|``).
    """
    y = np.asarray(y, float)
    mu = np.asarray(mu, float)
    if y.size and float(np.min(y)) < 0.0:
        return -math.inf
    r = np.asarray(A_ub.T @ y + A_eq.T @ mu, float).ravel()
    nz = r != 0.0
    if np.any(~np.isfinite(X[nz])):
        return -math.inf
    slack = math.fsum(np.abs(r[nz]) * X[nz])
    return -(math.fsum(y * b_ub) + math.fsum(mu * b_eq) + slack)


def holding_test(system: LinearSystem, S: Polytope, C: Polytope | None, w: NDArray[np.float64],
                 a: NDArray[np.float64] | None = None, horizon: int = 200) -> HoldingResult:
    """Can any controller hold the disturbance ``w`` and the known input ``a``, both constant,
    for ``horizon`` samples inside the constraints?

    Parameters
    ----------
    system : LinearSystem
        The problem (``U``, ``Y`` and the matrices; its ``W`` and known-input box are not used:
        the caller picks the pair, which must lie in them for the conclusion to be about the
        problem).
    S : Polytope
        State constraints; they must bound every coordinate together with ``C``.
    C : Polytope or None
        Reference domain (the trajectory must stay in it too).
    w : ndarray
        The disturbance held (a point of ``W``).
    a : ndarray, optional
        The known input held (default 0).
    horizon : int
        Samples (>= 1).

    Returns
    -------
    HoldingResult
    """
    if not isinstance(horizon, int) or horizon < 1:
        raise ValueError(f"horizon: got {horizon!r}; allowed: an integer >= 1")
    w = np.asarray(w, float).reshape(-1)
    a = np.zeros(system.p) if a is None else np.asarray(a, float).reshape(-1)
    # the conclusion is about the problem only for an admissible pair: w in W, a in its box, and
    # the reference coordinates able to stay in C for the whole horizon (the set need not hold
    # a reference that leaves its domain)
    if w.shape != (system.q,) or np.any(system.W_A @ w > system.W_b + ADMISSIBLE_ROOM
                                        * (1.0 + np.abs(system.W_b))):
        raise ValueError(f"w: got {w.tolist()}; allowed: a point of W (not a point of W)")
    if a.shape != (system.p,) or np.any(np.abs(a) > system.a_max * (1.0 + ADMISSIBLE_ROOM)):
        raise ValueError(f"a: got {a.tolist()}; allowed: the known-input box "
                         f"{system.a_max.tolist()}")
    lp = holding_lp(system, S, C, w, a, horizon)
    if C is not None:
        on_c = np.array([f == "C" for f, _ in lp.family])
        free = linprog(np.zeros(lp.A_ub.shape[1]), A_ub=lp.A_ub[on_c], b_ub=lp.b_ub[on_c],
                       A_eq=lp.A_eq, b_eq=lp.b_eq, bounds=(None, None), method="highs")
        if free.status == 2:
            raise ValueError(f"horizon: got {horizon}; allowed: a horizon over which the pair "
                             "does not drive the reference out of C (an admissible sequence)")
    norms = np.sqrt(np.asarray(lp.A_ub.multiply(lp.A_ub).sum(axis=1)).ravel())
    norms = np.where(norms > 0.0, norms, 1.0)
    nv = lp.A_ub.shape[1]
    # min t subject to A_ub x - norms t <= b_ub, A_eq x = b_eq (t >= -1 keeps it bounded)
    A_ub = sp.hstack([lp.A_ub, sp.csr_matrix(-norms.reshape(-1, 1))], format="csr")
    A_eq = sp.hstack([lp.A_eq, sp.csr_matrix((lp.A_eq.shape[0], 1))], format="csr")
    c = np.zeros(nv + 1)
    c[-1] = 1.0
    bounds = [(None, None)] * nv + [(-1.0, None)]
    for method in ("highs-ds", "highs-ipm"):
        # the dual simplex is the fastest here; on long horizons it can stop without a status
        # (badly scaled rows), where the interior-point method still solves
        res = linprog(c, A_ub=A_ub, b_ub=lp.b_ub, A_eq=A_eq, b_eq=lp.b_eq, bounds=bounds,
                      method=method)
        if res.status == 0:
            break
    else:
        raise RuntimeError(f"holding test: the relaxed LP did not solve ({res.message})")
    slack = float(res.x[-1])
    if slack <= 0.0:
        return HoldingResult(True, False, horizon, w, a, slack, -math.inf)
    y = np.maximum(-np.asarray(res.ineqlin.marginals, float), 0.0)
    mu = -np.asarray(res.eqlin.marginals, float)
    ty = float(norms @ y)
    if ty <= 0.0:
        return HoldingResult(False, False, horizon, w, a, slack, -math.inf)
    y, mu = y / ty, mu / ty
    margin = verify_not_held(lp.A_ub, lp.b_ub, lp.A_eq, lp.b_eq, lp.X, y, mu)
    proven = margin > PROOF_REL * max(math.fsum(y * np.abs(lp.b_ub)), 1e-300)
    contrib = y * norms
    weight: dict[str, float] = {}
    row_weight: dict[str, float] = {}
    for (f, i), v in zip(lp.family, contrib, strict=True):
        weight[f] = weight.get(f, 0.0) + float(v)
        row_weight[f"{f}{i}"] = row_weight.get(f"{f}{i}", 0.0) + float(v)
    tot = sum(weight.values()) or 1.0
    weight = {k: v / tot for k, v in weight.items()}
    row_weight = {k: v / tot for k, v in sorted(row_weight.items(), key=lambda kv: -kv[1])
                  if v / tot > 1e-3}
    return HoldingResult(False, proven, horizon, w, a, slack, margin, weight, row_weight, y, mu)
