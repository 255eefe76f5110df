"""A necessary condition for any robust control invariant set: holding one disturbance sequence.

If a set ``Ω ⊆ S ∩ C`` is robust control invariant for ``z+ = F z + G u + E_a a + E_w w``, then
for *every* admissible sequence of ``(a, w)`` some controller keeps the state in ``Ω``, so in
particular for a constant pair ``(a, w)`` held for ``N`` samples there is a trajectory
``z_0 … z_N`` in ``S ∩ C`` with inputs in ``U`` and the mixed rows ``Y`` satisfied. When the
linear program "find such a trajectory" is infeasible, no controller of any kind (linear,
nonlinear, dynamic, with any set) holds the constraints against that disturbance: the problem has
no RCI set at all. The infeasibility is proven by a dual (Farkas) certificate that
:func:`verify_not_held` re-checks with matrix products only, no solver.

A constant disturbance lets a controller lean against it for good; a disturbance that may switch
does not. :func:`switching_test` poses the same question over a *scenario tree*: every ``dwell``
samples the disturbance may jump to any of ``k`` points of ``W`` (``depth`` times, then the last
one is held for ``tail`` samples), and the inputs are causal: one input per node, chosen before
the branch it is followed by is known. An RCI set's controller, started anywhere in the set,
gives such a causal tree for every admissible sequence, so an infeasible tree proves, as the
constant test does, that no RCI set exists (docs/theory.md §10.3). The constant test is the tree
with one branch.

The certificate: with ``A_ub x <= b_ub`` and ``A_eq x = b_eq`` the trajectory LP (``x`` the
stacked states and inputs), multipliers ``y >= 0`` and ``mu`` with residual
``r = A_ub^T y + A_eq^T mu`` give, for every solution ``x``, ``r^T x <= y^T b_ub + mu^T b_eq``;
since every solution lies in the box ``|x_i| <= X_i`` of ``S ∩ C`` and ``U``,
``y^T b_ub + mu^T b_eq + sum |r_i| X_i < 0`` contradicts the existence of a solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.optimize import linprog

from .polytope import Polytope
from .system import LinearSystem

__all__ = [
    "HoldingLP",
    "HoldingResult",
    "holding_lp",
    "holding_test",
    "switching_lp",
    "switching_test",
    "verify_not_held",
]

#: Smallest certified violation (relative to ``sum y_i |b_i|``) that counts as a proof; below it
#: the float64 sums of the check itself could decide the sign.
PROOF_REL = 1e-7
#: Relative room for rounding when the pair is checked to lie in ``W`` and the known-input box.
ADMISSIBLE_ROOM = 1e-9


@dataclass(frozen=True)
class HoldingResult:
    """Whether a disturbance sequence (one constant pair, or a switching tree) can be held.

    Attributes
    ----------
    held : bool
        True when a trajectory inside the constraints exists (the test says nothing then).
    proven : bool
        True when it does not and the dual certificate verifies (:func:`verify_not_held`):
        then no RCI set exists for the problem.
    horizon : int
        Samples of the sequence (``depth * dwell + tail``).
    w, a : ndarray
        The disturbance (the first branch of a tree) and the known input held constant.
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
        :func:`switching_lp` (empty when nothing is proven), for :func:`verify_not_held`.
    branches : ndarray
        The points of ``W`` the disturbance may switch between, one per row (one row for the
        constant test).
    dwell, depth, tail : int
        The tree: a switch every ``dwell`` samples, ``depth`` times, then ``tail`` samples
        more (``dwell = horizon, depth = 1, tail = 0`` for the constant test).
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
    branches: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    dwell: int = 0
    depth: int = 1
    tail: int = 0

    def lp(self, system: LinearSystem, S: Polytope, C: Polytope | None) -> HoldingLP:
        """The LP this result is about, rebuilt from the problem (to re-check the certificate
        with :func:`verify_not_held`)."""
        return switching_lp(system, S, C, self.branches, self.a, self.dwell, self.depth,
                            self.tail)


@dataclass(frozen=True)
class HoldingLP:
    """The trajectory LP of :func:`holding_test` and :func:`switching_test`: ``A_ub x <= b_ub``,
    ``A_eq x = b_eq`` over ``x`` = (the states of every node, then the inputs of every node
    before the last sample), with ``|x_i| <= X_i`` for every solution and the row family
    (``"S"``, ``"C"``, ``"U"``, ``"Y"``) and index of each inequality row. The nodes are in time
    order; for one branch they are ``z_0 … z_N`` and ``u_0 … u_{N-1}``."""

    A_ub: sp.csr_matrix
    b_ub: NDArray[np.float64]
    A_eq: sp.csr_matrix
    b_eq: NDArray[np.float64]
    X: NDArray[np.float64]  # |x_i| <= X_i for every solution
    family: list[tuple[str, int]]  # the row family and its row index, per inequality row


#: Largest number of tree nodes :func:`switching_lp` builds (each carries a state and an input).
MAX_TREE_NODES = 400_000


def _levels(dwell: int, depth: int, tail: int) -> list[int]:
    """Branch choices made before each sample ``t = 0 … depth * dwell + tail``: the node count
    at ``t`` is ``k`` to that power."""
    return [min(-(-t // dwell), depth) for t in range(depth * dwell + tail + 1)]


def _tree_edges(k: int, dwell: int, depth: int, tail: int
                ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], int, int]:
    """The edges of the scenario tree: source node, destination node and the branch (the point
    of ``W``) acting on the edge; with the number of nodes and of nodes that carry an input.

    Node ``(t, p)`` is the state at sample ``t`` after the branch choices ``p`` made so far:
    ``min(ceil(t / dwell), depth)`` of them (the disturbance acting on samples ``[j dwell,
    (j + 1) dwell)`` is choice ``j``, the last one held through the tail). Its index is the
    count of earlier nodes plus ``p`` read as a base-``k`` number, the latest choice last.
    """
    T = depth * dwell + tail
    level = _levels(dwell, depth, tail)
    count = [k ** lv for lv in level]
    offset = np.concatenate([[0], np.cumsum(count)]).astype(np.int64)
    src, dst, branch = [], [], []
    for t in range(T):
        p = np.arange(count[t], dtype=np.int64)
        if level[t + 1] > level[t]:  # a switch: every branch from every node
            for c in range(k):
                src.append(offset[t] + p)
                dst.append(offset[t + 1] + p * k + c)
                branch.append(np.full(p.size, c, dtype=np.int64))
        else:  # inside a dwell: the node's own latest choice acts
            src.append(offset[t] + p)
            dst.append(offset[t + 1] + p)
            branch.append(p % k)
    return (np.concatenate(src), np.concatenate(dst), np.concatenate(branch), int(offset[-1]),
            int(offset[T]))


def switching_lp(system: LinearSystem, S: Polytope, C: Polytope | None,
                 branches: NDArray[np.float64], a: NDArray[np.float64], dwell: int, depth: int,
                 tail: int = 0) -> HoldingLP:
    """The LP "a causal tree of trajectories inside ``S ∩ C``, ``U`` and ``Y`` for a
    disturbance that may switch between the rows of ``branches`` every ``dwell`` samples"
    (parameters as for :func:`switching_test`; not validated here)."""
    n, m = system.n, system.m
    W = np.atleast_2d(np.asarray(branches, float))
    k = W.shape[0]
    src, dst, branch, nodes, nu = _tree_edges(k, dwell, depth, tail)
    E = src.size
    ones = np.ones(E)
    rows = np.arange(E)

    def pick(cols: NDArray[np.int64], width: int) -> sp.csr_matrix:
        return sp.csr_matrix((ones, (rows, cols)), shape=(E, width))

    # the blocks are Kronecker products of selection matrices (building them block by block
    # costs seconds in scipy's constructors)
    A_eq = sp.hstack([sp.kron(pick(dst, nodes), sp.identity(n))
                      - sp.kron(pick(src, nodes), sp.csr_matrix(system.F)),
                      -sp.kron(pick(src, nu), sp.csr_matrix(system.G))], format="csr")
    drift = (system.E_a @ a)[None, :] + W @ system.E_w.T
    b_eq = drift[branch].ravel()
    SC_A = np.asarray(S.A, float)
    SC_b = np.asarray(S.b, float)
    fam = [("S", i) for i in range(SC_A.shape[0])]
    if C is not None:
        SC_A = np.vstack([SC_A, np.asarray(C.A, float)])
        SC_b = np.concatenate([SC_b, np.asarray(C.b, float)])
        fam += [("C", i) for i in range(np.asarray(C.A).shape[0])]
    nz = nodes * n
    ub = [sp.hstack([sp.kron(sp.identity(nodes), sp.csr_matrix(SC_A)),
                     sp.csr_matrix((nodes * SC_A.shape[0], nu * m))]),
          sp.hstack([sp.csr_matrix((nu * system.U_A.shape[0], nz)),
                     sp.kron(sp.identity(nu), sp.csr_matrix(system.U_A))])]
    b_ub = [np.tile(SC_b, nodes), np.tile(system.U_b, nu)]
    family = fam * nodes + [("U", i) for i in range(system.U_A.shape[0])] * nu
    if system.Y_z is not None:
        assert system.Y_u is not None and system.Y_a is not None and system.Y_b is not None
        # the nodes that carry an input are the first nu (time order)
        ub.append(sp.hstack([sp.kron(sp.eye(nu, nodes, format="csr"), sp.csr_matrix(system.Y_z)),
                             sp.kron(sp.identity(nu), sp.csr_matrix(system.Y_u))]))
        b_ub.append(np.tile(system.Y_b - system.Y_a @ a, nu))
        family += [("Y", i) for i in range(system.Y_z.shape[0])] * nu

    # every solution lies in the bounding box of S ∩ C (states) and of U (inputs)
    box_z = Polytope(SC_A, SC_b).bounding_box()
    box_u = Polytope(system.U_A, system.U_b).bounding_box()
    Xz = np.maximum(np.abs(box_z[0]), np.abs(box_z[1]))
    Xu = np.maximum(np.abs(box_u[0]), np.abs(box_u[1]))
    X = np.concatenate([np.tile(Xz, nodes), np.tile(Xu, nu)])
    assert X.size == nz + nu * m
    return HoldingLP(sp.vstack(ub, format="csr"), np.concatenate(b_ub), A_eq, b_eq, X, family)


def holding_lp(system: LinearSystem, S: Polytope, C: Polytope | None, w: NDArray[np.float64],
               a: NDArray[np.float64], N: int) -> HoldingLP:
    """The LP "a trajectory of ``N`` samples inside ``S ∩ C``, ``U`` and ``Y`` under the
    constant pair ``(w, a)``" (parameters as for :func:`holding_test`): the tree of one
    branch, with ``x = (z_0 … z_N, u_0 … u_{N-1})``."""
    return switching_lp(system, S, C, np.asarray(w, float).reshape(1, -1), a, N, 1)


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


def _check_pair(system: LinearSystem, branches: NDArray[np.float64],
                a: NDArray[np.float64] | None, name: str) -> NDArray[np.float64]:
    """The known input (default 0), after checking that every branch lies in ``W`` and the
    known input in its box (the conclusion is about the problem only for admissible pairs)."""
    a = np.zeros(system.p) if a is None else np.asarray(a, float).reshape(-1)
    for w in branches:
        if w.shape != (system.q,) or np.any(system.W_A @ w > system.W_b + ADMISSIBLE_ROOM
                                            * (1.0 + np.abs(system.W_b))):
            raise ValueError(f"{name}: got {w.tolist()}; allowed: a point of W (not a point "
                             "of W)")
    if a.shape != (system.p,) or np.any(np.abs(a) > system.a_max * (1.0 + ADMISSIBLE_ROOM)):
        raise ValueError(f"a: got {a.tolist()}; allowed: the known-input box "
                         f"{system.a_max.tolist()}")
    return a


def _decide(lp: HoldingLP, C: Polytope | None, branches: NDArray[np.float64],
            a: NDArray[np.float64], dwell: int, depth: int, tail: int,
            field_name: str) -> HoldingResult:
    """Solve the relaxed LP of ``lp`` and turn its dual into a verified proof, or report the
    sequence held."""
    horizon = depth * dwell + tail
    w = branches[0]
    if C is not None:
        # the reference coordinates must be able to stay in C for the whole sequence (the set
        # need not hold a reference that leaves its domain)
        on_c = np.array([f == "C" for f, _ in lp.family])
        free = linprog(np.zeros(lp.A_ub.shape[1]), A_ub=lp.A_ub[on_c], b_ub=lp.b_ub[on_c],
                       A_eq=lp.A_eq, b_eq=lp.b_eq, bounds=(None, None), method="highs")
        if free.status == 2:
            value = horizon if field_name == "horizon" else depth
            raise ValueError(f"{field_name}: got {value} ({horizon} samples); allowed: a "
                             "sequence over which the pair does not drive the reference out of "
                             "C (an admissible sequence)")
    tree = HoldingResult(True, False, horizon, w, a, -math.inf, -math.inf, branches=branches,
                         dwell=dwell, depth=depth, tail=tail)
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
        return replace(tree, slack=slack)
    y = np.maximum(-np.asarray(res.ineqlin.marginals, float), 0.0)
    mu = -np.asarray(res.eqlin.marginals, float)
    ty = float(norms @ y)
    if ty <= 0.0:
        return replace(tree, held=False, slack=slack)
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
    return replace(tree, held=False, proven=proven, slack=slack, margin=margin, weight=weight,
                   row_weight=row_weight, y=y, mu=mu)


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
    branches = np.asarray(w, float).reshape(1, -1)
    a = _check_pair(system, branches, a, "w")
    lp = switching_lp(system, S, C, branches, a, horizon, 1)
    return _decide(lp, C, branches, a, horizon, 1, 0, "horizon")


def switching_test(system: LinearSystem, S: Polytope, C: Polytope | None,
                   branches: NDArray[np.float64], a: NDArray[np.float64] | None = None,
                   dwell: int = 2, depth: int = 8, tail: int = 0) -> HoldingResult:
    """Can any controller hold a disturbance that may switch between points of ``W``?

    Every ``dwell`` samples the disturbance may jump to any row of ``branches``, ``depth``
    times; the last choice is then held for ``tail`` samples. The controller is causal (it
    learns a branch only through the states it produces). The known input is held constant.

    Parameters
    ----------
    system : LinearSystem
        The problem (as for :func:`holding_test`).
    S : Polytope
        State constraints; they must bound every coordinate together with ``C``.
    C : Polytope or None
        Reference domain (every branch must stay in it too).
    branches : ndarray, shape (k, q)
        The points of ``W`` the disturbance switches between (``k >= 1``).
    a : ndarray, optional
        The known input held (default 0).
    dwell : int
        Samples between switches (>= 1).
    depth : int
        Switches (>= 1); the tree has ``k**depth`` leaves.
    tail : int
        Samples the last choice is held for after the last switch (>= 0).

    Returns
    -------
    HoldingResult
        ``proven`` when no causal tree inside the constraints exists: then the problem has no
        RCI set at all.
    """
    for name, value, low in (("dwell", dwell, 1), ("depth", depth, 1), ("tail", tail, 0)):
        if not isinstance(value, int) or isinstance(value, bool) or value < low:
            raise ValueError(f"{name}: got {value!r}; allowed: an integer >= {low}")
    W = np.atleast_2d(np.asarray(branches, float))
    if W.ndim != 2 or W.shape[0] < 1:
        raise ValueError(f"branches: got shape {W.shape}; allowed: (k, {system.q}) with k >= 1")
    k = W.shape[0]
    nodes = sum(k ** lv for lv in _levels(dwell, depth, tail))
    if nodes > MAX_TREE_NODES:
        raise ValueError(f"depth: got {depth} (with {k} branches and dwell {dwell}: {nodes} "
                         f"nodes); allowed: a tree of at most {MAX_TREE_NODES} nodes")
    a = _check_pair(system, W, a, "branches")
    lp = switching_lp(system, S, C, W, a, dwell, depth, tail)
    return _decide(lp, C, W, a, dwell, depth, tail, "depth")
