"""Per-axis bounded-error MPC on OSQP (Y(22)/Y(24), generic core) with an exact safety filter.

The controller receives one axis in scaled error coordinates (DESIGN sections 4 and 7)

    z+ = F_s z + G_s u + E_a,s a + E_w,s w,     w in W_s = {W_A w <= W_b} unknown,

where ``a`` collects the inputs known when ``u`` is chosen (reference acceleration; for the beam
also the head's force) and ``s`` is the active model (head-position segment). The certified set is
``R = C ∩ P`` with plant facets ``P = {A z <= b}`` and reference domain ``C = {C_A z <= C_b}``.

The QP solved at every step (sparse form: states and inputs are variables, dynamics are equality
rows) is

    min   sum_{i=1..N} ||H_s z_i||_Q^2 + sum_{i=0..N-1} ||u_i||_R^2 + ||u_i - u_{i-1}||_Rd^2
          + rho * sum_i sigma_i
    s.t.  z_{i+1} = F_s z_i + G_s u_i + E_a,s a_i                (nominal, known-input preview)
          A z_1 <= b - h_W(A E_w,s)                              (step 1, HARD, robust to w)
          Y_z z_0 + Y_u u_0 + Y_a a_0 <= Y_b                     (step 0 mixed rows, HARD)
          U_A u_i <= U_b                                         (all steps, HARD)
          A_sel z_i - sigma_i 1 <= b_sel,  i = 2..N              (later steps, SOFT)
          Y_z z_i + Y_u u_i + Y_a a_i - sigma'_i 1 <= Y_b, i=1..N-1 (later mixed rows, SOFT)
          sigma, sigma' >= 0

Differences from Y(22)/(24), decided here (see ``docs/mpc.md``):

* the paper sums the cost over i = 0..N-1, which includes the fixed current state; we weight the
  predicted states z_1..z_N instead, which is what the inputs can influence;
* the paper writes ``xi(i) in R`` for all i with the game ∃u ∀(w, a); since the preview makes a_0
  known, only the first predicted state needs the robust constraint (RCI of C ∩ P makes it feasible
  whenever z0 is in the set); later steps are nominal and softened with one slack per step (an
  exact L-infinity penalty when ``rho`` exceeds the multipliers), so the QP is feasible whenever the
  step-1 rows are;
* the C rows (reference domain) are not in the QP: they do not depend on u (checked at
  construction) and the reference generator guarantees them;
* the solver's input is never trusted: :class:`mpc_gantry.control.safety.SafetyFilter` checks the step-1
  rows exactly and projects if needed; a failed solve falls back to the projection of the previous
  plan's next input.

With ``formulation="condensed"`` (optional) the states are eliminated and only u_0..u_{N-1}
remain as variables (same optimum; needs no rows on later states).

Only vectors (``l``, ``u``, ``q``) change from step to step. Segment switching is either one OSQP
instance per segment (``switching="instances"``) or one instance whose matrix values are replaced
on a switch (``switching="update"``; same sparsity pattern, the union over the segments). See
``benchmarks/bench_mpc.py`` for the measurement that picks the default ("instances": equal or
faster in every run, up to 2.5x at active constraints).

Also here: the same QP written in cvxpy (what a user would write first) for comparison, and a
direct Clarabel build of the very same matrices (accurate interior-point reference solution).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from osqp.interface import SolverStatus

from mpc_gantry.control.safety import (
    KIND_INPUT,
    MixedConstraints,
    SafetyFilter,
    Step1Rows,
    build_step1_rows,
)
from mpc_gantry.errors import InputError

__all__ = [
    "AxisMPC",
    "AxisModel",
    "ClarabelQP",
    "CvxpyAxisQP",
    "MPCSettings",
    "MPCStepResult",
    "MixedConstraints",
    "OSQPSettings",
    "QPData",
]

#: OSQP's own infinity; bounds are clipped to it so no raw inf ever reaches the solver.
OSQP_INF = 1e30

_USABLE = (int(SolverStatus.OSQP_SOLVED), int(SolverStatus.OSQP_SOLVED_INACCURATE))


# ---------------------------------------------------------------------------------------------
# Inputs
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class AxisModel:
    """One discrete model of an axis in scaled error coordinates.

    ``z+ = F z + G u + E_a a + E_w w`` with ``w in {W_A w <= W_b}``; the tracking-cost output is
    ``e = H z``.

    Parameters
    ----------
    F : ndarray, shape (n, n)
        State matrix (scaled units, e.g. um, mm/s).
    G : ndarray, shape (n, m)
        Input matrix (state units per A).
    E_a : ndarray, shape (n, p)
        Known-input matrix (state units per known-input unit, e.g. per m/s^2 or per N).
    E_w : ndarray, shape (n, q)
        Disturbance matrix (state units per disturbance unit).
    W_A : ndarray, shape (k, q)
        Disturbance set normals.
    W_b : ndarray, shape (k,)
        Disturbance set offsets.
    H : ndarray, shape (r, n)
        Cost output, e.g. the position-error components (um per state unit).
    """

    F: NDArray
    G: NDArray
    E_a: NDArray
    E_w: NDArray
    W_A: NDArray
    W_b: NDArray
    H: NDArray


@dataclass(frozen=True)
class OSQPSettings:
    """OSQP settings passed at setup (osqp 1.x names).

    Defaults suit problems scaled to um / mm/s / A, where the step-1 rows are O(1..1e3): a
    tolerance of 1e-4 in those units is far below the encoder step, and the exact safety filter
    covers whatever the solver leaves.

    Parameters
    ----------
    eps_abs, eps_rel : float
        Termination tolerances (scaled units).
    max_iter : int
        Iteration cap.
    polishing : bool
        Active-set polish after ADMM (costs a factorisation).
    warm_starting : bool
        Let OSQP start from the previous (or the explicitly set) iterate.
    time_limit : float
        Per-solve limit [s]; 0 disables it.
    adaptive_rho : bool
        Adapt the ADMM step size.
    adaptive_rho_interval : int
        Iterations between rho updates (0 = automatic).
    rho, sigma, alpha : float
        ADMM parameters.
    scaling : int
        Ruiz equilibration iterations.
    check_termination : int
        Check termination every this many iterations.
    """

    eps_abs: float = 1e-4
    eps_rel: float = 1e-4
    max_iter: int = 4000
    polishing: bool = False
    warm_starting: bool = True
    time_limit: float = 0.0
    adaptive_rho: bool = True
    adaptive_rho_interval: int = 0
    rho: float = 0.1
    sigma: float = 1e-6
    alpha: float = 1.6
    scaling: int = 10
    check_termination: int = 10

    def as_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``osqp.OSQP.setup``."""
        kw: dict[str, Any] = {
            "eps_abs": float(self.eps_abs),
            "eps_rel": float(self.eps_rel),
            "max_iter": int(self.max_iter),
            "polishing": bool(self.polishing),
            "warm_starting": bool(self.warm_starting),
            "adaptive_rho": bool(self.adaptive_rho),
            "adaptive_rho_interval": int(self.adaptive_rho_interval),
            "rho": float(self.rho),
            "sigma": float(self.sigma),
            "alpha": float(self.alpha),
            "scaling": int(self.scaling),
            "check_termination": int(self.check_termination),
            "verbose": False,
        }
        if self.time_limit > 0:  # OSQP rejects 0; omitting the key keeps OSQP's "no limit"
            kw["time_limit"] = float(self.time_limit)
        return kw


@dataclass(frozen=True, eq=False)
class MPCSettings:
    """Settings of one axis MPC (all weights in the scaled units of the model).

    Parameters
    ----------
    N : int
        Horizon (steps).
    Q : float or array, shape (r, r)
        Weight on ``e = H z`` (per scaled output unit squared, e.g. 1/um^2).
    R : float or array, shape (m, m)
        Weight on the input (1/A^2). Must be positive definite.
    Rd : float or array, shape (m, m), optional
        Weight on input increments (1/A^2); the increment of u_0 is taken from the previously
        applied input.
    soft_weight : float
        Weight rho of the exact L-infinity penalty on the later-step slacks (per normalised row
        unit). Heavy by default.
    soft_quadratic : float
        Optional quadratic weight on the same slacks (per normalised row unit squared), added to
        the exact linear penalty; it makes the slack part strictly convex, which helps ADMM.
    later_rows : "all", "none" or tuple of int
        Which P rows (indices into the given ``P``) are carried, softened, at steps 2..N.
        Default "none": measured 3-15x more ADMM iterations when carried rows are active, for a
        guarantee that rests on step 1 alone (``docs/mpc.md``).
    later_mixed : bool
        Carry the mixed rows ``Y``, softened, at steps 1..N-1. Default False: on the real beam
        bank carrying them cost 3x the solve time (110 vs 40 median iterations).
    constrain_sets : bool
        False gives the comparison MPC without set constraints (same cost, only ``u in U``).
    warm_start : "shift", "previous" or "none"
        "shift": start from the previous solution shifted by one step (primal and dual);
        "previous": OSQP's own warm start from the unshifted previous solution; "none": cold.
    switching : "instances" or "update"
        One OSQP instance per model, or one instance whose matrices are replaced on a switch.
    formulation : "sparse" or "condensed"
        "sparse": states and inputs are variables, dynamics are equality rows (the reference
        build). "condensed": the states are eliminated (``z = S_x z0 + S_u U + S_a A``), leaving
        the N*m inputs as variables, the input set as bounds and the step-1 and mixed rows on
        u_0; the same optimum, a smaller and better-conditioned QP. Needs ``later_rows="none"``
        and ``later_mixed=False`` (no row acts on a later state).
    osqp_bindings : "direct" or "wrapper"
        "direct" calls the compiled solver object that ``osqp.OSQP`` wraps (osqp 1.x), skipping
        the wrapper's per-call bookkeeping (derivative cache, info namespace, constant look-ups:
        about 40 us per step on the benchmark machine); "wrapper" uses the public methods with
        ``raise_error=False``. Statuses are handled identically (nothing raises); "direct" falls
        back to "wrapper" if the osqp build has no such object.
    qp_backoff : float
        Extra tightening of the step-1 rows inside the QP only (normalised row units), so that an
        approximate solution usually passes the exact check without correction. The check itself
        always uses the exact rows. Keep it below the set's certified worst margin: otherwise the
        QP can be infeasible near the set's vertices and those steps fall back (safe, but slow).
    check_tol : float
        Tolerance of the exact check (normalised row units).
    proj_margin : float
        Projection target shrink (normalised row units).
    osqp : OSQPSettings
        Solver settings.
    """

    N: int = 15
    Q: Any = 1.0
    R: Any = 1e-3
    Rd: Any = None
    soft_weight: float = 1e3
    soft_quadratic: float = 100.0
    later_rows: Literal["all", "none"] | tuple[int, ...] = "none"
    later_mixed: bool = False
    constrain_sets: bool = True
    warm_start: Literal["shift", "previous", "none"] = "shift"
    switching: Literal["instances", "update"] = "instances"
    qp_backoff: float = 0.0
    osqp_bindings: Literal["direct", "wrapper"] = "direct"
    formulation: Literal["sparse", "condensed"] = "sparse"
    check_tol: float = 1e-9
    proj_margin: float = 1e-9
    osqp: OSQPSettings = field(default_factory=OSQPSettings)


@dataclass(frozen=True)
class MPCStepResult:
    """Result of one MPC step.

    Attributes
    ----------
    u : ndarray, shape (m,)
        The input to apply (scaled units, A). Passed the exact step-1 check unless ``recovery``.
    u_solver : ndarray, shape (m,)
        The solver's first input (NaN if the solve failed).
    status : str
        OSQP status string ("solved", "maximum iterations reached", ...).
    iterations : int
        OSQP iterations.
    solve_time_s : float
        Wall time of the OSQP ``solve()`` call only [s] (perf_counter; for logging).
    corrected : bool
        The solver's input failed the exact check (or the solve failed) and was replaced.
    recovery : bool
        No input satisfies the step-1 rows: the recovery law was applied; the caller must log it.
    fallback : bool
        The solve failed; the previous plan's next input (or 0) was projected instead.
    step1_margin : float
        Minimum slack of the step-1 rows at ``u`` (normalised units); >= 0 means safe.
    state_in_set : bool
        The current state satisfies C ∩ P (exact check, same tolerance).
    segment : int
        Model used.
    z_pred : ndarray, shape (N+1, n)
        Predicted states of the solver's plan, z_0 first (NaN if the solve failed).
    u_plan : ndarray, shape (N, m)
        The solver's input plan (NaN if the solve failed).
    """

    u: NDArray
    u_solver: NDArray
    status: str
    iterations: int
    solve_time_s: float
    corrected: bool
    recovery: bool
    fallback: bool
    step1_margin: float
    state_in_set: bool
    segment: int
    z_pred: NDArray
    u_plan: NDArray


def _hrep(obj: Any, name: str, dim: int | None = None) -> tuple[NDArray, NDArray]:
    if obj is None:
        raise InputError(name, None, "an H-representation (A, b) or an object with .A and .b")
    if hasattr(obj, "A") and hasattr(obj, "b"):
        A, b = obj.A, obj.b
    else:
        try:
            A, b = obj
        except (TypeError, ValueError) as exc:
            raise InputError(
                name, type(obj).__name__, "a pair (A, b) or an object with .A, .b"
            ) from exc
    A = np.atleast_2d(np.asarray(A, dtype=float))
    b = np.asarray(b, dtype=float).reshape(-1)
    if A.shape[0] != b.size:
        raise InputError(name, (A.shape, b.shape), "A with one row per entry of b")
    if dim is not None and A.shape[1] != dim:
        raise InputError(name, A.shape, f"A with {dim} columns")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise InputError(name, "non-finite entries", "finite numbers")
    return A, b


def _is_single_hrep(obj: Any) -> bool:
    """True for one (A, b) pair or an object with .A and .b; False for a sequence of them."""
    if hasattr(obj, "A") and hasattr(obj, "b"):
        return True
    if not (isinstance(obj, list | tuple) and len(obj) == 2):
        return False
    try:
        A = np.asarray(obj[0], dtype=float)
        b = np.asarray(obj[1], dtype=float)
    except (TypeError, ValueError):
        return False  # ragged: a pair of (A, b) pairs
    return A.ndim == 2 and b.ndim == 1


def _weight(x: Any, dim: int, name: str, definite: bool) -> NDArray:
    W = np.asarray(x, dtype=float)
    if W.ndim == 0:
        W = float(W) * np.eye(dim)
    elif W.ndim == 1 and W.size == dim:
        W = np.diag(W)
    if W.shape != (dim, dim) or not np.all(np.isfinite(W)):
        raise InputError(name, getattr(W, "shape", x), f"a scalar or a finite {dim}x{dim} matrix")
    if not np.allclose(W, W.T, rtol=1e-12, atol=0):
        raise InputError(name, "non-symmetric matrix", "a symmetric matrix")
    W = 0.5 * (W + W.T)
    ev = np.linalg.eigvalsh(W)
    if (definite and ev.min() <= 0) or (not definite and ev.min() < 0):
        kind = "positive definite" if definite else "positive semidefinite"
        raise InputError(name, f"min eigenvalue {ev.min():.3g}", f"a {kind} matrix")
    return W


def _is_box(UA: NDArray, Ub: NDArray) -> tuple[NDArray, NDArray] | None:
    """Bounds (lo, hi) if every row of U has exactly one nonzero, else None."""
    nz = np.abs(UA) > 0
    if not np.all(nz.sum(axis=1) == 1):
        return None
    m = UA.shape[1]
    lo = np.full(m, -np.inf)
    hi = np.full(m, np.inf)
    for row, rhs in zip(UA, Ub, strict=True):
        j = int(np.flatnonzero(row)[0])
        v = rhs / row[j]
        if row[j] > 0:
            hi[j] = min(hi[j], v)
        else:
            lo[j] = max(lo[j], v)
    if np.any(~np.isfinite(lo)) or np.any(~np.isfinite(hi)) or np.any(lo > hi):
        return None
    return lo, hi


@dataclass(frozen=True, eq=False)
class QPData:
    """The QP ``min 1/2 x'Px + q'x  s.t.  l <= A x <= u`` at one step (OSQP form, P upper).

    Attributes
    ----------
    P : scipy.sparse.csc_matrix
        Upper triangle of the cost Hessian.
    q : ndarray
        Linear cost.
    A : scipy.sparse.csc_matrix
        Constraint matrix.
    l, u : ndarray
        Bounds (infinite bounds are +-1e30).
    u0_index : slice
        Position of u_0 in x.
    """

    P: sp.csc_matrix
    q: NDArray
    A: sp.csc_matrix
    l: NDArray
    u: NDArray
    u0_index: slice


class _Triplets:
    """COO triplet collector whose entry order depends only on structure, not on values."""

    def __init__(self) -> None:
        self.rows: list[NDArray] = []
        self.cols: list[NDArray] = []
        self.vals: list[NDArray] = []

    def add(self, M: NDArray, mask: NDArray, r0: int, c0: int, upper_only: bool = False) -> None:
        ri, ci = np.nonzero(mask)
        if upper_only:
            keep = (ri + r0) <= (ci + c0)
            ri, ci = ri[keep], ci[keep]
        self.rows.append(ri + r0)
        self.cols.append(ci + c0)
        self.vals.append(M[ri, ci].astype(float))

    def csc(self, shape: tuple[int, int]) -> tuple[sp.csc_matrix, NDArray]:
        """CSC matrix and the permutation from triplet order to CSC data order."""
        rows = np.concatenate(self.rows) if self.rows else np.zeros(0, int)
        cols = np.concatenate(self.cols) if self.cols else np.zeros(0, int)
        vals = np.concatenate(self.vals) if self.vals else np.zeros(0)
        # Encode positions as 1-based ids so that explicit zeros survive and the order is known.
        ids = np.arange(1, rows.size + 1, dtype=float)
        M = sp.csc_matrix((ids, (rows, cols)), shape=shape)
        M.sort_indices()
        if M.nnz != rows.size:
            raise RuntimeError("duplicate entries in the QP pattern")
        perm = M.data.astype(np.int64) - 1
        out = sp.csc_matrix((vals[perm], M.indices.copy(), M.indptr.copy()), shape=shape)
        return out, perm


@dataclass(eq=False)
class _Segment:
    model: AxisModel
    A_n: NDArray  # normalised P rows
    b1: NDArray  # step-1 rhs b_n - h_W (exact)
    b_sel: NDArray  # later-step rhs for the selected rows
    A_sel: NDArray
    Y_full: NDArray | None  # normalised [Y_z Y_u Y_a]
    Y_b: NDArray | None
    rows: Step1Rows
    filt: SafetyFilter
    Px: NDArray | None = None
    Ax: NDArray | None = None
    l_base: NDArray | None = None
    u_base: NDArray | None = None
    cond: dict | None = None  # condensed-form data (formulation="condensed")


class _OSQPRunner:
    """One OSQP instance with the calls the MPC makes every step (see ``osqp_bindings``)."""

    def __init__(self, solver: osqp.OSQP, direct: bool):
        self.solver = solver
        ext = getattr(solver, "_solver", None)
        self.ext = ext if direct and all(
            hasattr(ext, k) for k in ("update_data_vec", "solve", "warm_start", "info")
        ) else None  # fmt: skip

    def update_vec(self, q: NDArray | None, l: NDArray, u: NDArray) -> None:
        if self.ext is not None:
            self.ext.update_data_vec(q=q, l=l, u=u)
        elif q is None:
            self.solver.update(l=l, u=u)
        else:
            self.solver.update(q=q, l=l, u=u)

    def update_mat(self, Px: NDArray, Ax: NDArray) -> None:
        # Rare (segment switch in "update" mode): the public call keeps the wrapper consistent.
        self.solver.update(Px=Px, Ax=Ax)

    def warm_start(self, x: NDArray, y: NDArray) -> None:
        if self.ext is not None:
            self.ext.warm_start(x, y)
        else:
            self.solver.warm_start(x=x, y=y)

    def solve(self) -> tuple[int, str, int, NDArray, NDArray, float]:
        """(status_val, status, iterations, x, y, wall time of the solve call [s])."""
        if self.ext is not None:
            t0 = time.perf_counter()
            self.ext.solve()
            dt = time.perf_counter() - t0
            info = self.ext.info
            sol = self.ext.solution
            return int(info.status_val), str(info.status), int(info.iter), sol.x, sol.y, dt
        t0 = time.perf_counter()
        res = self.solver.solve(raise_error=False)
        dt = time.perf_counter() - t0
        info = res.info
        return int(info.status_val), str(info.status), int(info.iter), res.x, res.y, dt


class AxisMPC:
    """Bounded-error MPC for one axis, built once on OSQP.

    Parameters
    ----------
    models : AxisModel or sequence of AxisModel
        One model per segment (all of equal dimensions).
    P : (A, b) or object with ``.A``, ``.b``, or a sequence of those (one per model)
        Plant facets ``{A z <= b}`` (scaled units).
    C : (A, b) or object with ``.A``, ``.b``, or None
        Reference domain ``{C_A z <= C_b}``; used for the ``state_in_set`` diagnostic. Its rows
        must not depend on the input (``C_A G = 0``): such rows belong in P.
    U : (A, b) or object with ``.A``, ``.b``
        Input set ``{U_A u <= U_b}`` (A); must be bounded.
    settings : MPCSettings
        Horizon, weights, solver settings.
    Y : MixedConstraints or sequence of them, optional
        Mixed state-input rows (one per model or shared).

    Raises
    ------
    InputError
        On inconsistent dimensions, non-finite data, bad weights or settings.
    """

    def __init__(
        self,
        models: AxisModel | Sequence[AxisModel],
        P: Any,
        C: Any,
        U: Any,
        settings: MPCSettings | None = None,
        Y: MixedConstraints | Sequence[MixedConstraints] | None = None,
    ) -> None:
        self.settings = settings if settings is not None else MPCSettings()
        st = self.settings
        models_l = [models] if isinstance(models, AxisModel) else list(models)
        if not models_l or not all(isinstance(m, AxisModel) for m in models_l):
            raise InputError("models", models, "an AxisModel or a nonempty sequence of them")
        S = len(models_l)
        m0 = models_l[0]
        F0 = np.atleast_2d(np.asarray(m0.F, dtype=float))
        n = F0.shape[0]
        G0 = np.asarray(m0.G, dtype=float).reshape(n, -1)
        m = G0.shape[1]
        p = np.asarray(m0.E_a, dtype=float).reshape(n, -1).shape[1]
        r = np.atleast_2d(np.asarray(m0.H, dtype=float)).shape[0]
        self.n, self.m, self.p, self.r, self.n_models = n, m, p, r, S
        if not isinstance(st.N, int | np.integer) or st.N < 1:
            raise InputError("settings.N", st.N, "an integer >= 1")
        N = int(st.N)
        self.N = N
        if st.warm_start not in ("shift", "previous", "none"):
            raise InputError("settings.warm_start", st.warm_start, '"shift", "previous" or "none"')
        if st.formulation not in ("sparse", "condensed"):
            raise InputError("settings.formulation", st.formulation, '"sparse" or "condensed"')
        if st.formulation == "condensed" and (
            st.later_rows != "none" or st.later_mixed
        ):
            raise InputError(
                "settings.formulation",
                "condensed with later rows",
                'formulation="condensed" with later_rows="none" and later_mixed=False',
            )
        if st.osqp_bindings not in ("direct", "wrapper"):
            raise InputError("settings.osqp_bindings", st.osqp_bindings, '"direct" or "wrapper"')
        if st.switching not in ("instances", "update"):
            raise InputError("settings.switching", st.switching, '"instances" or "update"')
        if not (np.isfinite(st.soft_weight) and st.soft_weight > 0):
            raise InputError("settings.soft_weight", st.soft_weight, "a finite number > 0")
        if not (np.isfinite(st.soft_quadratic) and st.soft_quadratic >= 0):
            raise InputError("settings.soft_quadratic", st.soft_quadratic, "a finite number >= 0")
        if not (np.isfinite(st.qp_backoff) and st.qp_backoff >= 0):
            raise InputError("settings.qp_backoff", st.qp_backoff, "a finite number >= 0")
        self.Q = _weight(st.Q, r, "settings.Q", definite=False)
        self.R = _weight(st.R, m, "settings.R", definite=True)
        self.Rd = None if st.Rd is None else _weight(st.Rd, m, "settings.Rd", definite=False)

        if _is_single_hrep(P):
            P_list = [P] * S
        elif isinstance(P, list | tuple) and len(P) == S:
            P_list = list(P)
        else:
            raise InputError(
                "P", type(P).__name__, f"one H-representation (A, b), or a sequence of {S}"
            )
        P_hr = [_hrep(Pi, f"P[{i}]", n) for i, Pi in enumerate(P_list)]
        k_P = P_hr[0][0].shape[0]
        if any(A.shape[0] != k_P for A, _ in P_hr):
            raise InputError("P", [A.shape for A, _ in P_hr], "the same number of rows per model")
        self.C = None if C is None else _hrep(C, "C", n)
        self.U_A, self.U_b = _hrep(U, "U", m)
        if Y is None or isinstance(Y, MixedConstraints):
            Y_list: list[MixedConstraints | None] = [Y] * S
        else:
            Y_list = list(Y)
            if len(Y_list) != S:
                raise InputError("Y", len(Y_list), f"one MixedConstraints per model ({S})")
        if st.later_rows == "all":
            sel = np.arange(k_P)
        elif st.later_rows == "none":
            sel = np.zeros(0, dtype=int)
        else:
            sel = np.asarray(st.later_rows, dtype=int).reshape(-1)
            if sel.size and (sel.min() < 0 or sel.max() >= k_P or np.unique(sel).size != sel.size):
                raise InputError(
                    "settings.later_rows", st.later_rows, f"distinct indices 0..{k_P - 1}"
                )
        self.later_sel = sel

        self._segs: list[_Segment] = []
        for i, (mod, (A, b), Yi) in enumerate(zip(models_l, P_hr, Y_list, strict=True)):
            F = np.asarray(mod.F, dtype=float)
            G = np.asarray(mod.G, dtype=float).reshape(n, -1)
            E_a = np.asarray(mod.E_a, dtype=float).reshape(n, -1)
            H = np.atleast_2d(np.asarray(mod.H, dtype=float))
            if F.shape != (n, n) or G.shape != (n, m) or E_a.shape != (n, p) or H.shape != (r, n):
                raise InputError(
                    f"models[{i}]",
                    (F.shape, G.shape, E_a.shape, H.shape),
                    f"F ({n},{n}), G ({n},{m}), E_a ({n},{p}), H ({r},{n}) like models[0]",
                )
            rows = build_step1_rows(
                F, G, E_a, mod.E_w, mod.W_A, mod.W_b, A, b, self.U_A, self.U_b, Yi
            )
            if i == 0 and self.C is not None:
                CG = self.C[0] @ G
                if np.max(np.abs(CG)) > 1e-12 * max(1.0, np.max(np.abs(self.C[0]))):
                    raise InputError(
                        "C", "rows that depend on the input (C_A G != 0)", "reference-only rows"
                    )
            norms = np.linalg.norm(A, axis=1)
            A_n = A / norms[:, None]
            b_n = b / norms
            b1 = b_n - rows.h_W
            Y_full = Y_b = None
            if Yi is not None:
                full = np.hstack(
                    [
                        np.asarray(Yi.Y_z, float),
                        np.asarray(Yi.Y_u, float),
                        np.asarray(Yi.Y_a, float),
                    ]
                )
                yn = np.linalg.norm(full, axis=1)
                Y_full = full / yn[:, None]
                Y_b = np.asarray(Yi.Y_b, float).reshape(-1) / yn
            filt = SafetyFilter(rows, check_tol=st.check_tol, proj_margin=st.proj_margin)
            self._segs.append(_Segment(mod, A_n, b1, b_n[sel], A_n[sel], Y_full, Y_b, rows, filt))
        if any((s.Y_full is None) != (self._segs[0].Y_full is None) for s in self._segs):
            raise InputError("Y", "given for some models only", "for all models or none")
        if self._segs[0].Y_full is not None and any(
            s.Y_full.shape != self._segs[0].Y_full.shape for s in self._segs
        ):
            raise InputError("Y", "different row counts per model", "the same rows per model")
        kinds = self._segs[0].rows.kind
        # Input-only filter: used by the comparison MPC without set constraints.
        U_only = [
            Step1Rows(
                D_u=s.rows.D_u[kinds == KIND_INPUT],
                D_z=s.rows.D_z[kinds == KIND_INPUT],
                D_a=s.rows.D_a[kinds == KIND_INPUT],
                d0=s.rows.d0[kinds == KIND_INPUT],
                kind=s.rows.kind[kinds == KIND_INPUT],
                h_W=np.zeros(0),
            )
            for s in self._segs[:1]
        ]
        self._u_filter = SafetyFilter(U_only[0], st.check_tol, st.proj_margin)
        self._condensed = st.formulation == "condensed"
        if self._condensed:
            self._build_condensed()
        else:
            self._build()
        self.reset()

    # -----------------------------------------------------------------------------------------
    # QP construction
    # -----------------------------------------------------------------------------------------

    def _build(self) -> None:
        st = self.settings
        n, m, p, N = self.n, self.m, self.p, self.N
        segs = self._segs
        cs = st.constrain_sets
        nb = m + n
        box = _is_box(self.U_A, self.U_b)
        self._U_box = box
        k_P = segs[0].A_n.shape[0] if cs else 0
        has_Y = cs and segs[0].Y_full is not None
        k_Y = segs[0].Y_full.shape[0] if has_Y else 0
        k_sel = self.later_sel.size if cs else 0
        soft_P = k_sel > 0 and N >= 2
        soft_Y = has_Y and st.later_mixed and N >= 2
        n_sP = (N - 1) if soft_P else 0
        n_sY = (N - 1) if soft_Y else 0
        nx = N * nb + n_sP + n_sY
        iu = lambda i: i * nb  # noqa: E731
        iz = lambda i: (i - 1) * nb + m  # noqa: E731  (z_i, i >= 1)
        isP = N * nb
        isY = N * nb + n_sP

        # Row offsets
        r_dyn = 0
        r_s1 = N * n
        r_y0 = r_s1 + k_P
        r_u = r_y0 + k_Y
        k_U = m if box is not None else self.U_A.shape[0]
        r_sp = r_u + N * k_U
        r_sy = r_sp + n_sP * k_sel
        r_sl = r_sy + n_sY * k_Y
        n_con = r_sl + n_sP + n_sY
        self._layout = dict(
            nx=nx, nb=nb, n_con=n_con, r_dyn=r_dyn, r_s1=r_s1, r_y0=r_y0, r_u=r_u, k_U=k_U,
            r_sp=r_sp, r_sy=r_sy, r_sl=r_sl, k_P=k_P, k_Y=k_Y, k_sel=k_sel, n_sP=n_sP, n_sY=n_sY,
            isP=isP, isY=isY,
        )  # fmt: skip

        def union(get) -> NDArray:
            mask = np.zeros_like(np.asarray(get(segs[0]), dtype=bool))
            for s in segs:
                mask |= np.abs(np.asarray(get(s), dtype=float)) > 0
            return mask

        mF = union(lambda s: s.model.F)
        mG = union(lambda s: np.asarray(s.model.G, float).reshape(n, m))
        HQH = [s.model.H.T @ self.Q @ s.model.H for s in segs]
        mH = np.zeros((n, n), bool)
        for M in HQH:
            mH |= np.abs(M) > 0
        mA = union(lambda s: s.A_n) if cs else None
        mAs = union(lambda s: s.A_sel) if soft_P else None
        mY = union(lambda s: s.Y_full) if has_Y else None

        R2 = 2.0 * self.R
        Rd2 = None if self.Rd is None else 2.0 * self.Rd
        eye_n = np.eye(n, dtype=bool)
        for si, s in enumerate(segs):
            F = np.asarray(s.model.F, float)
            G = np.asarray(s.model.G, float).reshape(n, m)
            # ---- cost (upper triangle) ----
            Pt = _Triplets()
            for i in range(N):
                Ru = R2.copy()
                if Rd2 is not None:
                    Ru = Ru + Rd2 + (Rd2 if i < N - 1 else 0.0)
                Pt.add(Ru, np.ones((m, m), bool), iu(i), iu(i), upper_only=True)
                if Rd2 is not None and i < N - 1:
                    Pt.add(-Rd2, np.ones((m, m), bool), iu(i), iu(i + 1))
                Pt.add(2.0 * HQH[si], mH, iz(i + 1), iz(i + 1), upper_only=True)
            if st.soft_quadratic > 0 and n_sP + n_sY:
                k = n_sP + n_sY
                Pt.add(2.0 * st.soft_quadratic * np.eye(k), np.eye(k, dtype=bool), isP, isP)
            Pm, _ = Pt.csc((nx, nx))
            # ---- constraints ----
            At = _Triplets()
            for i in range(N):
                r0 = r_dyn + i * n
                At.add(-G, mG, r0, iu(i))
                At.add(np.eye(n), eye_n, r0, iz(i + 1))
                if i >= 1:
                    At.add(-F, mF, r0, iz(i))
            if cs:
                At.add(s.A_n, mA, r_s1, iz(1))
            if has_Y:
                At.add(s.Y_full[:, n : n + m], mY[:, n : n + m], r_y0, iu(0))
            for i in range(N):
                if box is not None:
                    At.add(np.eye(m), np.eye(m, dtype=bool), r_u + i * k_U, iu(i))
                else:
                    At.add(self.U_A, np.abs(self.U_A) > 0, r_u + i * k_U, iu(i))
            if soft_P:
                for j, i in enumerate(range(2, N + 1)):
                    r0 = r_sp + j * k_sel
                    At.add(s.A_sel, mAs, r0, iz(i))
                    At.add(-np.ones((k_sel, 1)), np.ones((k_sel, 1), bool), r0, isP + j)
            if soft_Y:
                for j, i in enumerate(range(1, N)):
                    r0 = r_sy + j * k_Y
                    At.add(s.Y_full[:, :n], mY[:, :n], r0, iz(i))
                    At.add(s.Y_full[:, n : n + m], mY[:, n : n + m], r0, iu(i))
                    At.add(-np.ones((k_Y, 1)), np.ones((k_Y, 1), bool), r0, isY + j)
            if n_sP + n_sY:
                k = n_sP + n_sY
                At.add(np.eye(k), np.eye(k, dtype=bool), r_sl, isP)
            Am, _ = At.csc((n_con, nx))
            # ---- constant bounds ----
            lo = np.full(n_con, -OSQP_INF)
            hi = np.full(n_con, OSQP_INF)
            if cs:
                hi[r_s1 : r_s1 + k_P] = s.b1 - st.qp_backoff
            for i in range(N):
                sl = slice(r_u + i * k_U, r_u + (i + 1) * k_U)
                if box is not None:
                    lo[sl], hi[sl] = box
                else:
                    hi[sl] = self.U_b
            if soft_P:
                hi[r_sp : r_sp + n_sP * k_sel] = np.tile(s.b_sel, n_sP)
            if n_sP + n_sY:
                lo[r_sl : r_sl + n_sP + n_sY] = 0.0
            s.Px, s.Ax = Pm.data.copy(), Am.data.copy()
            s.l_base, s.u_base = lo, hi
            if si == 0:
                self._P0, self._A0 = Pm, Am
        # Linear cost: slacks carry the exact penalty; u_0 gets the Rd term at run time.
        q = np.zeros(nx)
        q[isP : isP + n_sP + n_sY] = st.soft_weight
        self._q = q
        self._u0 = slice(0, m)
        # Shift maps for warm starts: variable/row k of the new problem takes value src[k].
        src_x = np.arange(nx)
        for i in range(N - 1):
            src_x[iu(i) : iu(i) + nb] = np.arange(iu(i + 1), iu(i + 1) + nb)
        for base, cnt in ((isP, n_sP), (isY, n_sY)):
            for j in range(cnt - 1):
                src_x[base + j] = base + j + 1
        src_y = np.arange(n_con)

        def shift_rows(r0: int, per: int, cnt: int) -> None:
            for j in range(cnt - 1):
                src_y[r0 + j * per : r0 + (j + 1) * per] = np.arange(
                    r0 + (j + 1) * per, r0 + (j + 2) * per
                )

        shift_rows(r_dyn, n, N)
        shift_rows(r_u, k_U, N)
        shift_rows(r_sp, k_sel, n_sP)
        shift_rows(r_sy, k_Y, n_sY)
        shift_rows(r_sl, 1, n_sP)
        shift_rows(r_sl + n_sP, 1, n_sY)
        self._src_x, self._src_y = src_x, src_y
        # Views used every step.
        self._EaT = [np.asarray(s.model.E_a, float).reshape(n, p).T.copy() for s in segs]
        self._FT = [np.asarray(s.model.F, float) for s in segs]
        self._setup_solvers(q)

    def _build_condensed(self) -> None:
        """States eliminated: variables U = (u_0..u_{N-1}); rows: step-1 and step-0 mixed rows
        on u_0, then the input set at every step (bounds when U is a box)."""
        st = self.settings
        n, m, p, N = self.n, self.m, self.p, self.N
        segs = self._segs
        cs = st.constrain_sets
        box = _is_box(self.U_A, self.U_b)
        self._U_box = box
        k_P = segs[0].A_n.shape[0] if cs else 0
        has_Y = cs and segs[0].Y_full is not None
        k_Y = segs[0].Y_full.shape[0] if has_Y else 0
        k_U = m if box is not None else self.U_A.shape[0]
        nx = N * m
        r_s1, r_y0, r_u = 0, k_P, k_P + k_Y
        n_con = r_u + N * k_U
        self._layout = dict(
            nx=nx, nb=m, n_con=n_con, r_s1=r_s1, r_y0=r_y0, r_u=r_u, k_U=k_U, k_P=k_P, k_Y=k_Y,
            k_sel=0, n_sP=0, n_sY=0,
        )  # fmt: skip
        Rb = np.kron(np.eye(N), self.R)
        if self.Rd is not None:
            Dl = np.eye(N) - np.eye(N, k=-1)
            Rb = Rb + np.kron(Dl.T @ Dl, self.Rd)
        mats = []
        for seg in segs:
            F = np.asarray(seg.model.F, float)
            G = np.asarray(seg.model.G, float).reshape(n, m)
            Ea = np.asarray(seg.model.E_a, float).reshape(n, p)
            Hq = seg.model.H.T @ self.Q @ seg.model.H
            Fp = [np.eye(n)]
            for _ in range(N):
                Fp.append(F @ Fp[-1])
            Sx = np.vstack(Fp[1:])
            Su = np.zeros((N * n, N * m))
            Sa = np.zeros((N * n, N * p))
            for i in range(1, N + 1):
                for j in range(i):
                    Su[(i - 1) * n : i * n, j * m : (j + 1) * m] = Fp[i - 1 - j] @ G
                    Sa[(i - 1) * n : i * n, j * p : (j + 1) * p] = Fp[i - 1 - j] @ Ea
            QS = np.kron(np.eye(N), Hq) @ Su
            Hc = 2.0 * (Su.T @ QS + Rb)
            Hc = 0.5 * (Hc + Hc.T)
            seg.cond = dict(
                fx=2.0 * QS.T @ Sx, fa=2.0 * QS.T @ Sa, Sx=Sx, Su=Su, Sa=Sa,
                AF=seg.A_n @ F if cs else None, AEa=seg.A_n @ Ea if cs else None,
                AG=seg.A_n @ G if cs else None, H=Hc,
            )  # fmt: skip
            mats.append(seg.cond)
        full_m = np.ones((nx, nx), bool)
        mAG = np.zeros((k_P, m), bool)
        for c in mats:
            if cs:
                mAG |= np.abs(c["AG"]) > 0
        mYu = None
        if has_Y:
            mYu = np.zeros((k_Y, m), bool)
            for sg in segs:
                mYu |= np.abs(sg.Y_full[:, n : n + m]) > 0
        for si, seg in enumerate(segs):
            c = seg.cond
            Pt = _Triplets()
            Pt.add(c["H"], full_m, 0, 0, upper_only=True)
            Pm, _ = Pt.csc((nx, nx))
            At = _Triplets()
            if cs:
                At.add(c["AG"], mAG, r_s1, 0)
            if has_Y:
                At.add(seg.Y_full[:, n : n + m], mYu, r_y0, 0)
            for i in range(N):
                if box is not None:
                    At.add(np.eye(m), np.eye(m, dtype=bool), r_u + i * k_U, i * m)
                else:
                    At.add(self.U_A, np.abs(self.U_A) > 0, r_u + i * k_U, i * m)
            Am, _ = At.csc((n_con, nx))
            lo = np.full(n_con, -OSQP_INF)
            hi = np.full(n_con, OSQP_INF)
            for i in range(N):
                sl = slice(r_u + i * k_U, r_u + (i + 1) * k_U)
                if box is not None:
                    lo[sl], hi[sl] = box
                else:
                    hi[sl] = self.U_b
            seg.Px, seg.Ax = Pm.data.copy(), Am.data.copy()
            seg.l_base, seg.u_base = lo, hi
            if si == 0:
                self._P0, self._A0 = Pm, Am
        self._q = np.zeros(nx)
        self._u0 = slice(0, m)
        src_x = np.arange(nx)
        src_x[: (N - 1) * m] = np.arange(m, N * m)
        src_y = np.arange(n_con)
        for j in range(N - 1):
            src_y[r_u + j * k_U : r_u + (j + 1) * k_U] = np.arange(
                r_u + (j + 1) * k_U, r_u + (j + 2) * k_U
            )
        self._src_x, self._src_y = src_x, src_y
        self._setup_solvers(self._q)

    def _setup_solvers(self, q: NDArray) -> None:
        st = self.settings
        segs = self._segs
        kw = st.osqp.as_kwargs()
        if st.warm_start == "none":
            kw["warm_starting"] = False
        self._osqp_kwargs = kw
        n_inst = len(segs) if st.switching == "instances" else 1
        self._solvers: list[osqp.OSQP] = []
        for si in range(n_inst):
            s = segs[si]
            Pm = sp.csc_matrix((s.Px, self._P0.indices, self._P0.indptr), shape=self._P0.shape)
            Am = sp.csc_matrix((s.Ax, self._A0.indices, self._A0.indptr), shape=self._A0.shape)
            solver = osqp.OSQP()
            solver.setup(Pm, q.copy(), Am, s.l_base.copy(), s.u_base.copy(), **kw)
            self._solvers.append(solver)
        self._runners = [_OSQPRunner(sv, st.osqp_bindings == "direct") for sv in self._solvers]
        self._loaded = 0  # segment whose matrices the single instance holds ("update" mode)
        # Per-segment work vectors: only the state/preview-dependent slices change per step.
        self._lo = [sg.l_base.copy() for sg in segs]
        self._hi = [sg.u_base.copy() for sg in segs]
        # State-in-set rows (P and C, unit rows) for the diagnostic.
        self._in_rows = []
        for sg in segs:
            M, c = sg.A_n, sg.b1 + sg.rows.h_W
            if self.C is not None:
                cn = np.linalg.norm(self.C[0], axis=1)
                M = np.vstack([M, self.C[0] / cn[:, None]])
                c = np.concatenate([c, self.C[1] / cn])
            self._in_rows.append((M, c))

    # -----------------------------------------------------------------------------------------
    # Run time
    # -----------------------------------------------------------------------------------------

    def reset(self, u_prev: ArrayLike | None = None) -> None:
        """Forget the previous plan (cold start next step) and set the previous input [A]."""
        self._x_prev: NDArray | None = None
        self._y_prev: NDArray | None = None
        self._seg_prev: int | None = None
        self._u_prev = (
            np.zeros(self.m) if u_prev is None else np.asarray(u_prev, float).reshape(self.m)
        )

    def _vectors_condensed(
        self, s: int, z0: NDArray, a: NDArray, u_prev: NDArray
    ) -> tuple[NDArray, NDArray, NDArray]:
        lay = self._layout
        seg = self._segs[s]
        c = seg.cond
        n = self.n
        lo = self._lo[s]
        hi = self._hi[s]
        k_P, k_Y = lay["k_P"], lay["k_Y"]
        if k_P:
            hi[:k_P] = seg.b1 - self.settings.qp_backoff - c["AF"] @ z0 - c["AEa"] @ a[0]
        if k_Y:
            Yf = seg.Y_full
            hi[k_P : k_P + k_Y] = seg.Y_b - Yf[:, :n] @ z0 - Yf[:, n + self.m :] @ a[0]
        q = c["fx"] @ z0 + c["fa"] @ a.reshape(-1)
        if self.Rd is not None:
            q[self._u0] -= 2.0 * self.Rd @ u_prev
        return lo, hi, q

    def _vectors(self, s: int, z0: NDArray, a: NDArray) -> tuple[NDArray, NDArray]:
        lay = self._layout
        seg = self._segs[s]
        n, N = self.n, self.N
        lo = self._lo[s]
        hi = self._hi[s]
        rhs = a @ self._EaT[s]
        rhs[0] += self._FT[s] @ z0
        rd = rhs.reshape(-1)
        lo[: N * n] = rd
        hi[: N * n] = rd
        k_Y = lay["k_Y"]
        if k_Y:
            Yf = seg.Y_full
            Yz, Ya = Yf[:, :n], Yf[:, n + self.m :]
            hi[lay["r_y0"] : lay["r_y0"] + k_Y] = seg.Y_b - Yz @ z0 - Ya @ a[0]
            if lay["n_sY"]:
                hi[lay["r_sy"] : lay["r_sy"] + lay["n_sY"] * k_Y] = (
                    seg.Y_b[None, :] - a[1:N] @ Ya.T
                ).reshape(-1)
        # The base vectors hold +-OSQP_INF; the slices written here are finite because z0 and
        # the preview were checked finite, so no infinity can reach the solver.
        return lo, hi

    def _check_inputs(self, z0: ArrayLike, a_preview: ArrayLike, segment: int) -> tuple:
        z0 = np.asarray(z0, dtype=float).reshape(-1)
        if z0.size != self.n or not np.isfinite(z0).all():
            raise InputError("z0", z0, f"a finite state vector of length {self.n}")
        a = np.asarray(a_preview, dtype=float)
        if a.ndim == 1 and self.p == 1:
            a = a.reshape(-1, 1)
        if a.ndim != 2 or a.shape[1] != self.p or a.shape[0] < self.N or not (
            np.isfinite(a[: self.N]).all()
        ):  # fmt: skip
            raise InputError(
                "a_preview",
                getattr(a, "shape", a_preview),
                f"finite array of shape (>={self.N}, {self.p})",
            )
        if not isinstance(segment, int | np.integer) or not 0 <= segment < self.n_models:
            raise InputError("segment", segment, f"an integer in 0..{self.n_models - 1}")
        return z0, a[: self.N], int(segment)

    def qp_data(
        self, z0: ArrayLike, a_preview: ArrayLike, segment: int = 0, u_prev: ArrayLike | None = None
    ) -> QPData:
        """The exact QP the OSQP instance solves at this step, for use with other solvers."""
        z0, a, s = self._check_inputs(z0, a_preview, segment)
        up = self._u_prev if u_prev is None else np.asarray(u_prev, float).reshape(self.m)
        if self._condensed:
            lo, hi, q = (v.copy() for v in self._vectors_condensed(s, z0, a, up))
        else:
            lo, hi = (v.copy() for v in self._vectors(s, z0, a))
            q = self._q.copy()
            if self.Rd is not None:
                q[self._u0] = -2.0 * self.Rd @ up
        seg = self._segs[s]
        Pm = sp.csc_matrix((seg.Px, self._P0.indices, self._P0.indptr), shape=self._P0.shape)
        Am = sp.csc_matrix((seg.Ax, self._A0.indices, self._A0.indptr), shape=self._A0.shape)
        return QPData(Pm, q, Am, lo, hi, self._u0)

    def state_in_set(self, z0: ArrayLike, segment: int = 0) -> bool:
        """Exact check that z0 is in C ∩ P (tolerance ``check_tol`` on normalised rows)."""
        z0 = np.asarray(z0, float).reshape(-1)
        M, c = self._in_rows[segment]
        return bool((M @ z0 - c).max() <= self.settings.check_tol)

    def safety_filter(self, segment: int = 0) -> SafetyFilter:
        """The exact step-1 filter of a model."""
        return self._segs[segment].filt

    def step(
        self,
        z0: ArrayLike,
        a_preview: ArrayLike,
        segment: int = 0,
        u_prev: ArrayLike | None = None,
    ) -> MPCStepResult:
        """Compute the input for the current state.

        Parameters
        ----------
        z0 : ndarray, shape (n,)
            Current state in scaled units.
        a_preview : ndarray, shape (>= N, p) (or (>= N,) when p = 1)
            Known inputs a_0..a_{N-1} (scaled units); rows beyond N are ignored.
        segment : int
            Active model.
        u_prev : ndarray, shape (m,), optional
            Input applied at the previous step [A] (for the Rd term); defaults to the last input
            this controller returned.

        Returns
        -------
        MPCStepResult
        """
        z0, a, s = self._check_inputs(z0, a_preview, segment)
        st = self.settings
        m, n, N = self.m, self.n, self.N
        if u_prev is not None:
            self._u_prev = np.asarray(u_prev, float).reshape(m)
        inst = s if st.switching == "instances" else 0
        runner = self._runners[inst]
        seg = self._segs[s]
        if st.switching == "update" and self._loaded != s:
            runner.update_mat(seg.Px, seg.Ax)
            self._loaded = s
        if self._condensed:
            lo, hi, q = self._vectors_condensed(s, z0, a, self._u_prev)
        else:
            lo, hi = self._vectors(s, z0, a)
            q = None
            if self.Rd is not None:
                q = self._q.copy()
                q[self._u0] = -2.0 * self.Rd @ self._u_prev
        runner.update_vec(q, lo, hi)
        switched = self._seg_prev is not None and self._seg_prev != s
        if self._x_prev is not None:
            if st.warm_start == "shift":
                runner.warm_start(self._x_prev[self._src_x], self._y_prev[self._src_y])
            elif st.warm_start == "previous" and (switched and st.switching == "instances"):
                runner.warm_start(self._x_prev, self._y_prev)
        status_val, status, iters, x_sol, y_sol, solve_time = runner.solve()
        x = np.array(x_sol, dtype=float, copy=True)
        usable = status_val in _USABLE and bool(np.all(np.isfinite(x)))
        nb = m if self._condensed else m + n
        if usable:
            y = np.array(y_sol, dtype=float, copy=True)
            if self._condensed:
                c = seg.cond
                u_plan = x.reshape(N, m).copy()
                zs = c["Sx"] @ z0 + c["Su"] @ x + c["Sa"] @ a.reshape(-1)
                z_pred = np.vstack([z0, zs.reshape(N, n)])
            else:
                u_plan = x[: N * nb].reshape(N, nb)[:, :m].copy()
                z_pred = np.vstack([z0, x[: N * nb].reshape(N, nb)[:, m:]])
            u_sol = u_plan[0].copy()
            u_ref: NDArray | None = u_sol
        else:
            u_plan = np.full((N, m), np.nan)
            z_pred = np.full((N + 1, n), np.nan)
            u_sol = np.full(m, np.nan)
            if self._x_prev is not None and N >= 2:
                u_ref = self._x_prev[nb : nb + m].copy()  # previous plan's u_1, shifted
            elif self._x_prev is not None:
                u_ref = self._x_prev[:m].copy()
            else:
                u_ref = None
        a0 = a[0]
        if st.constrain_sets:
            fr = seg.filt.filter(u_ref, z0, a0)
        else:
            fr = self._u_filter.filter(u_ref, z0, a0)
        u = fr.u
        margin = fr.margin if st.constrain_sets else seg.filt.margin(u, z0, a0)
        if usable:
            self._x_prev, self._y_prev = x, y
        elif self._x_prev is not None:
            # Keep a shifted copy so that the next fallback uses the plan's following input.
            self._x_prev = self._x_prev[self._src_x]
            self._y_prev = self._y_prev[self._src_y]
        self._seg_prev = s
        self._u_prev = u.copy()
        return MPCStepResult(
            u=u,
            u_solver=u_sol,
            status=status,
            iterations=iters,
            solve_time_s=solve_time,
            corrected=bool(fr.corrected or not usable),
            recovery=bool(fr.recovery),
            fallback=not usable,
            step1_margin=margin,
            state_in_set=self.state_in_set(z0, s),
            segment=s,
            z_pred=z_pred,
            u_plan=u_plan,
        )


# ---------------------------------------------------------------------------------------------
# Comparison solvers for the same QP
# ---------------------------------------------------------------------------------------------


class ClarabelQP:
    """Direct Clarabel build of an :class:`AxisMPC` QP (interior point; accurate reference).

    Rows with ``l == u`` become a zero cone, finite upper and lower bounds nonnegative cones. The
    matrices are set up once per model; each solve updates only ``q`` and ``b``.

    Parameters
    ----------
    mpc : AxisMPC
        The controller whose QP is solved.
    segment : int
        Model.
    tol : float
        Clarabel's gap and feasibility tolerances.
    """

    def __init__(self, mpc: AxisMPC, segment: int = 0, tol: float = 1e-10):
        import clarabel

        self._clarabel = clarabel
        self.mpc = mpc
        self.segment = segment
        zero_z = np.zeros(mpc.n)
        zero_a = np.zeros((mpc.N, mpc.p))
        d = mpc.qp_data(zero_z, zero_a, segment)
        lo, hi = d.l, d.u
        self._eq = np.flatnonzero(lo == hi)
        self._up = np.flatnonzero((lo != hi) & (hi < OSQP_INF))
        self._lo = np.flatnonzero((lo != hi) & (lo > -OSQP_INF))
        A = d.A.tocsr()
        Ac = sp.vstack([A[self._eq], A[self._up], -A[self._lo]]).tocsc()
        b = self._b(lo, hi)
        cones = [clarabel.ZeroConeT(self._eq.size)] if self._eq.size else []
        if self._up.size + self._lo.size:
            cones.append(clarabel.NonnegativeConeT(self._up.size + self._lo.size))
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.presolve_enable = False  # keep the row structure fixed so that updates are allowed
        st.tol_gap_abs = tol
        st.tol_gap_rel = tol
        st.tol_feas = tol
        self.solver = clarabel.DefaultSolver(d.P, d.q, Ac, b, cones, st)

    def _b(self, lo: NDArray, hi: NDArray) -> NDArray:
        return np.concatenate([hi[self._eq], hi[self._up], -lo[self._lo]])

    def solve(
        self, z0: ArrayLike, a_preview: ArrayLike, u_prev: ArrayLike | None = None
    ) -> tuple[NDArray, str, float, int]:
        """Solve at one step: returns (x, status, solve time [s], iterations)."""
        d = self.mpc.qp_data(z0, a_preview, self.segment, u_prev)
        self.solver.update(q=d.q, b=self._b(d.l, d.u))
        t0 = time.perf_counter()
        sol = self.solver.solve()
        dt = time.perf_counter() - t0
        return np.asarray(sol.x, float), str(sol.status), dt, int(sol.iterations)


class CvxpyAxisQP:
    """The same MPC QP written in cvxpy, as a user would first write it.

    Parameters (``z0``, the preview and the previous input) are cvxpy Parameters, so the problem is
    canonicalised once and re-solved with new parameter values.

    Parameters
    ----------
    mpc : AxisMPC
        Controller providing model, rows and weights (its segment ``segment``).
    segment : int
        Model.
    """

    def __init__(self, mpc: AxisMPC, segment: int = 0):
        import cvxpy as cp

        self.mpc = mpc
        st = mpc.settings
        n, m, p, N = mpc.n, mpc.m, mpc.p, mpc.N
        seg = mpc._segs[segment]
        F = np.asarray(seg.model.F, float)
        G = np.asarray(seg.model.G, float).reshape(n, m)
        E_a = np.asarray(seg.model.E_a, float).reshape(n, p)
        H = np.atleast_2d(np.asarray(seg.model.H, float))
        self.z0 = cp.Parameter(n)
        self.a = cp.Parameter((N, p))
        self.u_prev = cp.Parameter(m)
        z = cp.Variable((N + 1, n))
        u = cp.Variable((N, m))
        cons = [z[0] == self.z0]
        cost = 0
        for i in range(N):
            cons.append(z[i + 1] == F @ z[i] + G @ u[i] + E_a @ self.a[i])
            cost += cp.quad_form(H @ z[i + 1], mpc.Q) + cp.quad_form(u[i], mpc.R)
            if mpc.Rd is not None:
                if i == 0:
                    # Expanded (constant term dropped) so that the problem stays DPP.
                    cost += cp.quad_form(u[0], mpc.Rd) - 2 * (mpc.Rd @ self.u_prev) @ u[0]
                else:
                    cost += cp.quad_form(u[i] - u[i - 1], mpc.Rd)
            cons.append(mpc.U_A @ u[i] <= mpc.U_b)
        lay = mpc._layout
        if st.constrain_sets:
            cons.append(seg.A_n @ z[1] <= seg.b1 - st.qp_backoff)
            if lay["k_Y"]:
                Yf = seg.Y_full
                cons.append(
                    Yf[:, :n] @ z[0] + Yf[:, n : n + m] @ u[0] + Yf[:, n + m :] @ self.a[0]
                    <= seg.Y_b
                )
            if lay["n_sP"]:
                sP = cp.Variable(lay["n_sP"], nonneg=True)
                cost += st.soft_weight * cp.sum(sP) + st.soft_quadratic * cp.sum_squares(sP)
                for j, i in enumerate(range(2, N + 1)):
                    cons.append(seg.A_sel @ z[i] <= seg.b_sel + sP[j])
            if lay["n_sY"]:
                sY = cp.Variable(lay["n_sY"], nonneg=True)
                cost += st.soft_weight * cp.sum(sY) + st.soft_quadratic * cp.sum_squares(sY)
                Yf = seg.Y_full
                for j, i in enumerate(range(1, N)):
                    cons.append(
                        Yf[:, :n] @ z[i] + Yf[:, n : n + m] @ u[i] + Yf[:, n + m :] @ self.a[i]
                        <= seg.Y_b + sY[j]
                    )
        self.u = u
        self.z = z
        self.problem = cp.Problem(cp.Minimize(cost), cons)

    def solve(
        self,
        z0: ArrayLike,
        a_preview: ArrayLike,
        solver: str = "OSQP",
        u_prev: ArrayLike | None = None,
        **solver_kwargs: Any,
    ) -> tuple[NDArray, str, float]:
        """Solve; returns (u plan (N, m), cvxpy status, wall time of ``problem.solve`` [s])."""
        a = np.asarray(a_preview, float)
        if a.ndim == 1:
            a = a.reshape(-1, 1)
        self.z0.value = np.asarray(z0, float).reshape(-1)
        self.a.value = a[: self.mpc.N]
        self.u_prev.value = (
            np.zeros(self.mpc.m) if u_prev is None else np.asarray(u_prev, float).reshape(-1)
        )
        t0 = time.perf_counter()
        self.problem.solve(solver=solver, **solver_kwargs)
        dt = time.perf_counter() - t0
        uv = self.u.value
        return (
            (np.full((self.mpc.N, self.mpc.m), np.nan) if uv is None else np.array(uv)),
            str(self.problem.status),
            dt,
        )
