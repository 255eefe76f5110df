"""Assembly of the per-axis MPC's quadratic program, sparse or condensed, for OSQP.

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

With the condensed form the states are eliminated (``z = S_x z0 + S_u U + S_a A``) and only
u_0..u_{N-1} remain as variables (same optimum; needs no rows on later states).

Both builds fix the sparsity pattern once, as the union over the models (segments), so that a
segment switch can replace the matrix values of one OSQP instance; only the vectors ``l``, ``u``
and ``q`` change from step to step (:class:`mpc_gantry.control.mpc.AxisMPC` fills them). The input
set becomes variable bounds when it is a box (:func:`mpc_gantry.control.geometry.axis_box`, the
same reading of ``U`` as the exact check). Why the QP looks like this (which rows are hard, which
soft, which left out): docs/theory.md §8 and ``docs/mpc.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from mpc_gantry.control.geometry import axis_box
from mpc_gantry.control.safety import SafetyFilter, Step1Rows
from mpc_gantry.control.settings import MPCSettings

__all__ = [
    "OSQP_INF",
    "Condensed",
    "QPData",
    "QPStructure",
    "Segment",
    "Triplets",
    "build_condensed",
    "build_sparse",
    "input_box",
]

FloatArray: TypeAlias = NDArray[np.float64]
BoolArray: TypeAlias = NDArray[np.bool_]
IndexArray: TypeAlias = NDArray[np.intp]
Box: TypeAlias = tuple[FloatArray, FloatArray]

#: OSQP's own infinity; bounds are clipped to it so no raw inf ever reaches the solver.
OSQP_INF = 1e30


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
    q: FloatArray
    A: sp.csc_matrix
    l: FloatArray
    u: FloatArray
    u0_index: slice


class Triplets:
    """COO triplet collector whose entry order depends only on structure, not on values."""

    def __init__(self) -> None:
        self.rows: list[IndexArray] = []
        self.cols: list[IndexArray] = []
        self.vals: list[FloatArray] = []

    def add(
        self, M: FloatArray, mask: BoolArray, r0: int, c0: int, upper_only: bool = False
    ) -> None:
        """Add the entries of ``M`` where ``mask`` holds, at offset ``(r0, c0)``.

        Parameters
        ----------
        M : ndarray, shape (k, l)
            Values.
        mask : ndarray of bool, shape (k, l)
            Structural nonzeros (a union over the models: explicit zeros are kept).
        r0, c0 : int
            Row and column offset of the block.
        upper_only : bool
            Keep only entries on or above the global diagonal (OSQP's cost matrix).
        """
        ri, ci = np.nonzero(mask)
        if upper_only:
            keep = (ri + r0) <= (ci + c0)
            ri, ci = ri[keep], ci[keep]
        self.rows.append(ri + r0)
        self.cols.append(ci + c0)
        self.vals.append(M[ri, ci].astype(float))

    def csc(self, shape: tuple[int, int]) -> tuple[sp.csc_matrix, IndexArray]:
        """CSC matrix and the permutation from triplet order to CSC data order.

        Parameters
        ----------
        shape : (int, int)
            Matrix shape.
        """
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


@dataclass(frozen=True, eq=False)
class Condensed:
    """Condensed-form data of one model (states eliminated over the horizon).

    Attributes
    ----------
    Sx, Su, Sa : ndarray
        Stacked predictions ``(z_1..z_N) = Sx z0 + Su U + Sa A``.
    fx, fa : ndarray
        Linear-cost maps ``q = fx z0 + fa A``.
    AF, AEa, AG : ndarray
        Normalised step-1 rows times ``F``, ``E_a`` and ``G``.
    hessian : ndarray, shape (N m, N m)
        Cost Hessian (both triangles).
    """

    Sx: FloatArray
    Su: FloatArray
    Sa: FloatArray
    fx: FloatArray
    fa: FloatArray
    AF: FloatArray
    AEa: FloatArray
    AG: FloatArray
    hessian: FloatArray


@dataclass(frozen=True, eq=False)
class Segment:
    """One model of the axis with its normalised rows and its exact step-1 filter.

    Attributes
    ----------
    F, G, E_a, H : ndarray
        The model's matrices, shapes (n, n), (n, m), (n, p), (r, n) (scaled units).
    A_n : ndarray, shape (k_P, n)
        Unit-norm rows of P.
    b1 : ndarray, shape (k_P,)
        Exact step-1 right-hand side ``b_n - h_W(A_n E_w)`` (scaled state units).
    A_sel, b_sel : ndarray
        The rows of P carried, softened, at later steps, and their right-hand sides.
    Y_full, Y_b : ndarray or None
        Mixed rows ``[Y_z Y_u Y_a]`` and ``Y_b`` scaled to unit coefficient rows.
    rows : Step1Rows
        The step-1 rows in input space.
    filt : SafetyFilter
        The exact check on those rows.
    """

    F: FloatArray
    G: FloatArray
    E_a: FloatArray
    H: FloatArray
    A_n: FloatArray
    b1: FloatArray
    b_sel: FloatArray
    A_sel: FloatArray
    Y_full: FloatArray | None
    Y_b: FloatArray | None
    rows: Step1Rows
    filt: SafetyFilter


@dataclass(frozen=True, eq=False)
class QPStructure:
    """The assembled QP of every segment: one sparsity pattern, per-segment values.

    Attributes
    ----------
    P0, A0 : scipy.sparse.csc_matrix
        Cost and constraint matrices of segment 0 (their pattern is every segment's).
    Px, Ax : list of ndarray
        Per segment: the CSC data of the cost and constraint matrices on that pattern.
    l_base, u_base : list of ndarray
        Per segment: the constant bounds (state- and preview-dependent slices are filled per step).
    cond : list of Condensed, or None
        Per segment: the condensed-form data (condensed build only).
    q : ndarray
        Constant linear cost.
    u0 : slice
        Position of u_0 in the variables.
    layout : dict of str to int
        Sizes and row/column offsets (``nx``, ``n_con``, ``k_P``, ``k_Y``, ...).
    src_x, src_y : ndarray of int
        Warm-start shift maps: variable/row k of the next problem starts from ``src[k]``.
    box : (lo, hi) or None
        The input set as bounds, when it is a box.
    """

    P0: sp.csc_matrix
    A0: sp.csc_matrix
    Px: list[FloatArray]
    Ax: list[FloatArray]
    l_base: list[FloatArray]
    u_base: list[FloatArray]
    q: FloatArray
    u0: slice
    layout: dict[str, int]
    src_x: IndexArray
    src_y: IndexArray
    box: Box | None
    cond: list[Condensed] | None = None

    def matrices(self, s: int) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """Cost (upper triangle) and constraint matrices of segment ``s``.

        Parameters
        ----------
        s : int
            Segment.
        """
        P0, A0 = self.P0, self.A0
        Pm = sp.csc_matrix((self.Px[s], P0.indices, P0.indptr), shape=P0.shape)
        Am = sp.csc_matrix((self.Ax[s], A0.indices, A0.indptr), shape=A0.shape)
        return Pm, Am


def input_box(U_A: FloatArray, U_b: FloatArray) -> Box | None:
    """Bounds ``(lo, hi)`` if every row of U has exactly one nonzero and U is a bounded box.

    Parameters
    ----------
    U_A, U_b : ndarray
        Input set ``{U_A u <= U_b}`` (scaled input units).
    """
    box = axis_box(U_A, U_b)
    if box is None:
        return None
    lo, hi = box
    if np.any(~np.isfinite(lo)) or np.any(~np.isfinite(hi)) or np.any(lo > hi):
        return None
    return lo, hi


# ---------------------------------------------------------------------------------------------
# Shared pieces
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Inputs:
    """The input set as the QP carries it, at every step of the horizon."""

    U_A: FloatArray
    U_b: FloatArray
    box: Box | None
    N: int

    @property
    def k_U(self) -> int:
        return int(self.U_A.shape[1] if self.box is not None else self.U_A.shape[0])

    def add_rows(self, At: Triplets, r_u: int, col: Callable[[int], int]) -> None:
        m = self.U_A.shape[1]
        for i in range(self.N):
            if self.box is not None:
                At.add(np.eye(m), np.eye(m, dtype=bool), r_u + i * self.k_U, col(i))
            else:
                At.add(self.U_A, np.abs(self.U_A) > 0, r_u + i * self.k_U, col(i))

    def set_bounds(self, lo: FloatArray, hi: FloatArray, r_u: int) -> None:
        for i in range(self.N):
            sl = slice(r_u + i * self.k_U, r_u + (i + 1) * self.k_U)
            if self.box is not None:
                lo[sl], hi[sl] = self.box
            else:
                hi[sl] = self.U_b


def _union(segs: list[Segment], get: Callable[[Segment], FloatArray]) -> BoolArray:
    """Structural nonzeros of a per-segment block: the union over the segments."""
    mask = np.zeros_like(np.asarray(get(segs[0]), dtype=bool))
    for s in segs:
        mask |= np.abs(np.asarray(get(s), dtype=float)) > 0
    return mask


# ---------------------------------------------------------------------------------------------
# Sparse form
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Sparse:
    """Everything the per-segment sparse assembly needs (shared by the segments)."""

    n: int
    m: int
    N: int
    lay: dict[str, int]
    st: MPCSettings
    inputs: _Inputs
    masks: dict[str, BoolArray]

    def iu(self, i: int) -> int:
        return i * self.lay["nb"]

    def iz(self, i: int) -> int:  # z_i, i >= 1
        return (i - 1) * self.lay["nb"] + self.m


def _sparse_layout(
    n: int, m: int, N: int, k_P: int, k_Y: int, k_sel: int, k_U: int, n_sP: int, n_sY: int
) -> dict[str, int]:
    nb = m + n
    nx = N * nb + n_sP + n_sY
    r_dyn = 0
    r_s1 = N * n
    r_y0 = r_s1 + k_P
    r_u = r_y0 + k_Y
    r_sp = r_u + N * k_U
    r_sy = r_sp + n_sP * k_sel
    r_sl = r_sy + n_sY * k_Y
    n_con = r_sl + n_sP + n_sY
    return dict(
        nx=nx, nb=nb, n_con=n_con, r_dyn=r_dyn, r_s1=r_s1, r_y0=r_y0, r_u=r_u, k_U=k_U,
        r_sp=r_sp, r_sy=r_sy, r_sl=r_sl, k_P=k_P, k_Y=k_Y, k_sel=k_sel, n_sP=n_sP, n_sY=n_sY,
        isP=N * nb, isY=N * nb + n_sP,
    )  # fmt: skip


def _sparse_cost(
    ctx: _Sparse, HQH: FloatArray, R2: FloatArray, Rd2: FloatArray | None
) -> sp.csc_matrix:
    m, N, lay = ctx.m, ctx.N, ctx.lay
    full = np.ones((m, m), bool)
    Pt = Triplets()
    for i in range(N):
        Ru = R2.copy()
        if Rd2 is not None:
            Ru = Ru + Rd2 + (Rd2 if i < N - 1 else 0.0)
        Pt.add(Ru, full, ctx.iu(i), ctx.iu(i), upper_only=True)
        if Rd2 is not None and i < N - 1:
            Pt.add(-Rd2, full, ctx.iu(i), ctx.iu(i + 1))
        Pt.add(2.0 * HQH, ctx.masks["H"], ctx.iz(i + 1), ctx.iz(i + 1), upper_only=True)
    k = lay["n_sP"] + lay["n_sY"]
    if ctx.st.soft_quadratic > 0 and k:
        eye = np.eye(k)
        Pt.add(2.0 * ctx.st.soft_quadratic * eye, np.eye(k, dtype=bool), lay["isP"], lay["isP"])
    Pm, _ = Pt.csc((lay["nx"], lay["nx"]))
    return Pm


def _sparse_soft_rows(ctx: _Sparse, s: Segment, At: Triplets) -> None:
    """Softened rows at later steps with their slack columns."""
    n, m, N, lay, mk = ctx.n, ctx.m, ctx.N, ctx.lay, ctx.masks
    k_sel, k_Y = lay["k_sel"], lay["k_Y"]
    if lay["n_sP"]:
        for j, i in enumerate(range(2, N + 1)):
            r0 = lay["r_sp"] + j * k_sel
            At.add(s.A_sel, mk["A_sel"], r0, ctx.iz(i))
            At.add(-np.ones((k_sel, 1)), np.ones((k_sel, 1), bool), r0, lay["isP"] + j)
    if lay["n_sY"] and s.Y_full is not None:
        for j, i in enumerate(range(1, N)):
            r0 = lay["r_sy"] + j * k_Y
            At.add(s.Y_full[:, :n], mk["Y"][:, :n], r0, ctx.iz(i))
            At.add(s.Y_full[:, n : n + m], mk["Y"][:, n : n + m], r0, ctx.iu(i))
            At.add(-np.ones((k_Y, 1)), np.ones((k_Y, 1), bool), r0, lay["isY"] + j)
    k = lay["n_sP"] + lay["n_sY"]
    if k:
        At.add(np.eye(k), np.eye(k, dtype=bool), lay["r_sl"], lay["isP"])


def _sparse_constraints(ctx: _Sparse, s: Segment) -> sp.csc_matrix:
    n, m, N, lay, mk = ctx.n, ctx.m, ctx.N, ctx.lay, ctx.masks
    At = Triplets()
    eye_n = np.eye(n, dtype=bool)
    for i in range(N):
        r0 = lay["r_dyn"] + i * n
        At.add(-s.G, mk["G"], r0, ctx.iu(i))
        At.add(np.eye(n), eye_n, r0, ctx.iz(i + 1))
        if i >= 1:
            At.add(-s.F, mk["F"], r0, ctx.iz(i))
    if lay["k_P"]:
        At.add(s.A_n, mk["A"], lay["r_s1"], ctx.iz(1))
    if lay["k_Y"] and s.Y_full is not None:
        At.add(s.Y_full[:, n : n + m], mk["Y"][:, n : n + m], lay["r_y0"], ctx.iu(0))
    ctx.inputs.add_rows(At, lay["r_u"], ctx.iu)
    _sparse_soft_rows(ctx, s, At)
    Am, _ = At.csc((lay["n_con"], lay["nx"]))
    return Am


def _sparse_bounds(ctx: _Sparse, s: Segment) -> tuple[FloatArray, FloatArray]:
    lay = ctx.lay
    lo = np.full(lay["n_con"], -OSQP_INF)
    hi = np.full(lay["n_con"], OSQP_INF)
    if lay["k_P"]:
        hi[lay["r_s1"] : lay["r_s1"] + lay["k_P"]] = s.b1 - ctx.st.qp_backoff
    ctx.inputs.set_bounds(lo, hi, lay["r_u"])
    n_sP, n_sY = lay["n_sP"], lay["n_sY"]
    if n_sP:
        hi[lay["r_sp"] : lay["r_sp"] + n_sP * lay["k_sel"]] = np.tile(s.b_sel, n_sP)
    if n_sP + n_sY:
        lo[lay["r_sl"] : lay["r_sl"] + n_sP + n_sY] = 0.0
    return lo, hi


def _sparse_shift_maps(ctx: _Sparse) -> tuple[IndexArray, IndexArray]:
    lay, N, n = ctx.lay, ctx.N, ctx.n
    nb = lay["nb"]
    src_x = np.arange(lay["nx"])
    for i in range(N - 1):
        src_x[ctx.iu(i) : ctx.iu(i) + nb] = np.arange(ctx.iu(i + 1), ctx.iu(i + 1) + nb)
    for base, cnt in ((lay["isP"], lay["n_sP"]), (lay["isY"], lay["n_sY"])):
        for j in range(cnt - 1):
            src_x[base + j] = base + j + 1
    src_y = np.arange(lay["n_con"])

    def shift_rows(r0: int, per: int, cnt: int) -> None:
        for j in range(cnt - 1):
            src_y[r0 + j * per : r0 + (j + 1) * per] = np.arange(
                r0 + (j + 1) * per, r0 + (j + 2) * per
            )

    shift_rows(lay["r_dyn"], n, N)
    shift_rows(lay["r_u"], lay["k_U"], N)
    shift_rows(lay["r_sp"], lay["k_sel"], lay["n_sP"])
    shift_rows(lay["r_sy"], lay["k_Y"], lay["n_sY"])
    shift_rows(lay["r_sl"], 1, lay["n_sP"])
    shift_rows(lay["r_sl"] + lay["n_sP"], 1, lay["n_sY"])
    return src_x, src_y


def _sparse_masks(
    segs: list[Segment], HQH: list[FloatArray], lay: dict[str, int]
) -> dict[str, BoolArray]:
    n = segs[0].F.shape[0]
    mH = np.zeros((n, n), bool)
    for M in HQH:
        mH |= np.abs(M) > 0
    masks = {"F": _union(segs, lambda s: s.F), "G": _union(segs, lambda s: s.G), "H": mH}
    if lay["k_P"]:
        masks["A"] = _union(segs, lambda s: s.A_n)
    if lay["n_sP"]:
        masks["A_sel"] = _union(segs, lambda s: s.A_sel)
    if segs[0].Y_full is not None:
        masks["Y"] = _union(segs, lambda s: s.Y_full if s.Y_full is not None else np.zeros(0))
    return masks


def build_sparse(
    segs: list[Segment],
    weights: tuple[FloatArray, FloatArray, FloatArray | None],
    U_A: FloatArray,
    U_b: FloatArray,
    k_sel: int,
    st: MPCSettings,
) -> QPStructure:
    """Sparse QP: variables ``(u_0, z_1, u_1, z_2, ..., u_{N-1}, z_N, slacks)``.

    Parameters
    ----------
    segs : list of Segment
        The models, all of equal dimensions.
    weights : (Q, R, Rd)
        Checked weight matrices (Rd may be None).
    U_A, U_b : ndarray
        Input set (scaled input units).
    k_sel : int
        Number of P rows carried, softened, at steps 2..N.
    st : MPCSettings
        Horizon, soft weights, back-off and which rows are carried.
    """
    Q, R, Rd = weights
    n, m = segs[0].G.shape
    N = int(st.N)
    cs = st.constrain_sets
    inputs = _Inputs(U_A, U_b, input_box(U_A, U_b), N)
    has_Y = cs and segs[0].Y_full is not None
    k_Y = segs[0].Y_full.shape[0] if has_Y and segs[0].Y_full is not None else 0
    k_sel = k_sel if cs else 0
    n_sP = (N - 1) if (k_sel > 0 and N >= 2) else 0
    n_sY = (N - 1) if (has_Y and st.later_mixed and N >= 2) else 0
    k_P = segs[0].A_n.shape[0] if cs else 0
    lay = _sparse_layout(n, m, N, k_P, k_Y, k_sel, inputs.k_U, n_sP, n_sY)
    HQH = [s.H.T @ Q @ s.H for s in segs]
    ctx = _Sparse(n, m, N, lay, st, inputs, _sparse_masks(segs, HQH, lay))
    R2 = 2.0 * R
    Rd2 = None if Rd is None else 2.0 * Rd
    Ps = [_sparse_cost(ctx, HQH[si], R2, Rd2) for si in range(len(segs))]
    As = [_sparse_constraints(ctx, s) for s in segs]
    bounds = [_sparse_bounds(ctx, s) for s in segs]
    # Linear cost: slacks carry the exact penalty; u_0 gets the Rd term at run time.
    q = np.zeros(lay["nx"])
    q[lay["isP"] : lay["isP"] + n_sP + n_sY] = st.soft_weight
    src_x, src_y = _sparse_shift_maps(ctx)
    return QPStructure(
        P0=Ps[0], A0=As[0], Px=[P.data.copy() for P in Ps], Ax=[A.data.copy() for A in As],
        l_base=[lo for lo, _ in bounds], u_base=[hi for _, hi in bounds], q=q, u0=slice(0, m),
        layout=lay, src_x=src_x, src_y=src_y, box=inputs.box,
    )  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Condensed form
# ---------------------------------------------------------------------------------------------


def _condense(seg: Segment, Q: FloatArray, Rb: FloatArray, N: int) -> Condensed:
    """Prediction matrices and cost of one model with the states eliminated."""
    F, G, Ea = seg.F, seg.G, seg.E_a
    n, m = G.shape
    p = Ea.shape[1]
    Hq = seg.H.T @ Q @ seg.H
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
    QS = np.asarray(np.kron(np.eye(N), Hq) @ Su, dtype=float)
    Hc = 2.0 * (Su.T @ QS + Rb)
    Hc = 0.5 * (Hc + Hc.T)
    return Condensed(
        Sx=Sx, Su=Su, Sa=Sa, fx=2.0 * QS.T @ Sx, fa=2.0 * QS.T @ Sa,
        AF=seg.A_n @ F, AEa=seg.A_n @ Ea, AG=seg.A_n @ G, hessian=Hc,
    )  # fmt: skip


def _condensed_masks(
    segs: list[Segment], conds: list[Condensed], k_P: int, k_Y: int
) -> tuple[BoolArray, BoolArray]:
    n, m = segs[0].G.shape
    mAG = np.zeros((k_P, m), bool)
    mYu = np.zeros((k_Y, m), bool)
    for sg, c in zip(segs, conds, strict=True):
        if k_P:
            mAG |= np.abs(c.AG) > 0
        if k_Y and sg.Y_full is not None:
            mYu |= np.abs(sg.Y_full[:, n : n + m]) > 0
    return mAG, mYu


def build_condensed(
    segs: list[Segment],
    weights: tuple[FloatArray, FloatArray, FloatArray | None],
    U_A: FloatArray,
    U_b: FloatArray,
    st: MPCSettings,
) -> QPStructure:
    """Condensed QP: variables ``U = (u_0..u_{N-1})``; rows: step-1 and step-0 mixed rows on
    u_0, then the input set at every step (bounds when U is a box).

    Parameters
    ----------
    segs : list of Segment
        The models, all of equal dimensions.
    weights : (Q, R, Rd)
        Checked weight matrices (Rd may be None).
    U_A, U_b : ndarray
        Input set (scaled input units).
    st : MPCSettings
        Horizon and whether the set rows are carried.
    """
    Q, R, Rd = weights
    n, m = segs[0].G.shape
    N = int(st.N)
    cs = st.constrain_sets
    inputs = _Inputs(U_A, U_b, input_box(U_A, U_b), N)
    k_P = segs[0].A_n.shape[0] if cs else 0
    has_Y = cs and segs[0].Y_full is not None
    k_Y = segs[0].Y_full.shape[0] if has_Y and segs[0].Y_full is not None else 0
    k_U = inputs.k_U
    nx = N * m
    r_s1, r_y0, r_u = 0, k_P, k_P + k_Y
    n_con = r_u + N * k_U
    lay = dict(
        nx=nx, nb=m, n_con=n_con, r_s1=r_s1, r_y0=r_y0, r_u=r_u, k_U=k_U, k_P=k_P, k_Y=k_Y,
        k_sel=0, n_sP=0, n_sY=0,
    )  # fmt: skip
    Rb = np.asarray(np.kron(np.eye(N), R), dtype=float)
    if Rd is not None:
        Dl = np.eye(N) - np.eye(N, k=-1)
        Rb = Rb + np.kron(Dl.T @ Dl, Rd)
    conds = [_condense(seg, Q, Rb, N) for seg in segs]
    mAG, mYu = _condensed_masks(segs, conds, k_P, k_Y)
    full_m = np.ones((nx, nx), bool)
    Ps, As, los, his = [], [], [], []
    for seg, c in zip(segs, conds, strict=True):
        Pt = Triplets()
        Pt.add(c.hessian, full_m, 0, 0, upper_only=True)
        Ps.append(Pt.csc((nx, nx))[0])
        At = Triplets()
        if k_P:
            At.add(c.AG, mAG, r_s1, 0)
        if k_Y and seg.Y_full is not None:
            At.add(seg.Y_full[:, n : n + m], mYu, r_y0, 0)
        inputs.add_rows(At, r_u, lambda i: i * m)
        As.append(At.csc((n_con, nx))[0])
        lo = np.full(n_con, -OSQP_INF)
        hi = np.full(n_con, OSQP_INF)
        inputs.set_bounds(lo, hi, r_u)
        los.append(lo)
        his.append(hi)
    src_x = np.arange(nx)
    src_x[: (N - 1) * m] = np.arange(m, N * m)
    src_y = np.arange(n_con)
    for j in range(N - 1):
        src_y[r_u + j * k_U : r_u + (j + 1) * k_U] = np.arange(
            r_u + (j + 1) * k_U, r_u + (j + 2) * k_U
        )
    return QPStructure(
        P0=Ps[0], A0=As[0], Px=[P.data.copy() for P in Ps], Ax=[A.data.copy() for A in As],
        l_base=los, u_base=his, q=np.zeros(nx), u0=slice(0, m), layout=lay, src_x=src_x,
        src_y=src_y, box=inputs.box, cond=conds,
    )  # fmt: skip
