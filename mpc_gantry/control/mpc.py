"""Per-axis bounded-error MPC on OSQP (Y(22)/Y(24), generic core) with an exact safety filter.

The controller receives one axis in scaled error coordinates (docs/theory.md §1 and §7)

    z+ = F_s z + G_s u + E_a,s a + E_w,s w,     w in W_s = {W_A w <= W_b} unknown,

where ``a`` collects the inputs known when ``u`` is chosen (reference acceleration; for the beam
also the head's force) and ``s`` is the active model (head-position segment). The certified set is
``R = C ∩ P`` with plant facets ``P = {A z <= b}`` and reference domain ``C = {C_A z <= C_b}``.
The QP it solves every step, and its condensed variant, are assembled in
:mod:`mpc_gantry.control.qp`; its settings are :mod:`mpc_gantry.control.settings`.

Differences from Y(22)/(24), decided here (docs/theory.md §8, ``docs/mpc.md``):

* the paper sums the cost over i = 0..N-1, which includes the fixed current state; we weight the
  predicted states z_1..z_N instead, which is what the inputs can influence;
* the paper writes ``xi(i) in R`` for all i with the game ∃u ∀(w, a); since the preview makes a_0
  known, only the first predicted state needs the robust constraint (RCI of C ∩ P makes it feasible
  whenever z0 is in the set); later steps are nominal and softened with one slack per step (an
  exact L-infinity penalty when ``rho`` exceeds the multipliers), so the QP is feasible whenever the
  step-1 rows are;
* the C rows (reference domain) are not in the QP: they do not depend on u (checked at
  construction) and the reference generator guarantees them;
* the solver's input is never trusted: :class:`mpc_gantry.control.safety.SafetyFilter` checks the
  step-1 rows exactly and projects if needed; a failed solve falls back to the projection of the
  previous plan's next input.

Only vectors (``l``, ``u``, ``q``) change from step to step. Segment switching is either one OSQP
instance per segment (``switching="instances"``) or one instance whose matrix values are replaced
on a switch (``switching="update"``; same sparsity pattern, the union over the segments). See
``benchmarks/bench_mpc.py`` for the measurement that picks the default ("instances": equal or
faster in every run, up to 2.5x at active constraints). Comparison solvers of the very same QP
(Clarabel, cvxpy) are in :mod:`mpc_gantry.control.qp_comparison`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
import osqp
from numpy.typing import ArrayLike, NDArray
from osqp.interface import SolverStatus

from mpc_gantry.control.qp import (
    QPData,
    QPStructure,
    Segment,
    build_condensed,
    build_sparse,
)
from mpc_gantry.control.safety import (
    KIND_INPUT,
    MixedConstraints,
    SafetyFilter,
    build_step1_rows,
)
from mpc_gantry.control.settings import MPCSettings, weight_matrix
from mpc_gantry.errors import InputError

__all__ = ["AxisMPC", "MPCStepResult", "PredictionModel"]

FloatArray: TypeAlias = NDArray[np.float64]
HRep: TypeAlias = tuple[FloatArray, FloatArray]

_USABLE = (int(SolverStatus.OSQP_SOLVED), int(SolverStatus.OSQP_SOLVED_INACCURATE))


# ---------------------------------------------------------------------------------------------
# Inputs and results
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PredictionModel:
    """One discrete model of an axis in scaled error coordinates, as the MPC predicts with it.

    ``z+ = F z + G u + E_a a + E_w w`` with ``w in {W_A w <= W_b}``; the tracking-cost output is
    ``e = H z``. (The control-oriented model it comes from is
    :class:`mpc_gantry.models.lti.AxisModel`; this one adds the disturbance set and the cost
    output.)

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

    F: FloatArray
    G: FloatArray
    E_a: FloatArray
    E_w: FloatArray
    W_A: FloatArray
    W_b: FloatArray
    H: FloatArray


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

    u: FloatArray
    u_solver: FloatArray
    status: str
    iterations: int
    solve_time_s: float
    corrected: bool
    recovery: bool
    fallback: bool
    step1_margin: float
    state_in_set: bool
    segment: int
    z_pred: FloatArray
    u_plan: FloatArray


def _hrep(obj: Any, name: str, dim: int | None = None) -> HRep:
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


def _per_model(P: Any, S: int, n: int) -> list[HRep]:
    """The plant facets of every model: one shared (A, b) or one per model."""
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
    return P_hr


def _mixed_per_model(
    Y: MixedConstraints | Sequence[MixedConstraints] | None, S: int
) -> list[MixedConstraints | None]:
    if Y is None or isinstance(Y, MixedConstraints):
        return [Y] * S
    Y_list: list[MixedConstraints | None] = list(Y)
    if len(Y_list) != S:
        raise InputError("Y", len(Y_list), f"one MixedConstraints per model ({S})")
    return Y_list


def _normalised_mixed(Yi: MixedConstraints | None) -> tuple[FloatArray | None, FloatArray | None]:
    """Mixed rows ``[Y_z Y_u Y_a]`` and ``Y_b`` scaled to unit coefficient rows (or None)."""
    if Yi is None:
        return None, None
    full = np.hstack(
        [np.asarray(Yi.Y_z, float), np.asarray(Yi.Y_u, float), np.asarray(Yi.Y_a, float)]
    )
    yn = np.linalg.norm(full, axis=1)
    return full / yn[:, None], np.asarray(Yi.Y_b, float).reshape(-1) / yn


class _OSQPRunner:
    """One OSQP instance with the calls the MPC makes every step (see ``osqp_bindings``)."""

    def __init__(self, solver: osqp.OSQP, direct: bool):
        self.solver = solver
        ext = getattr(solver, "_solver", None)
        self.ext = ext if direct and all(
            hasattr(ext, k) for k in ("update_data_vec", "solve", "warm_start", "info")
        ) else None  # fmt: skip

    def update_vec(self, q: FloatArray | None, l: FloatArray, u: FloatArray) -> None:
        if self.ext is not None:
            self.ext.update_data_vec(q=q, l=l, u=u)
        elif q is None:
            self.solver.update(l=l, u=u)
        else:
            self.solver.update(q=q, l=l, u=u)

    def update_mat(self, Px: FloatArray, Ax: FloatArray) -> None:
        # Rare (segment switch in "update" mode): the public call keeps the wrapper consistent.
        self.solver.update(Px=Px, Ax=Ax)

    def warm_start(self, x: FloatArray, y: FloatArray) -> None:
        if self.ext is not None:
            self.ext.warm_start(x, y)
        else:
            self.solver.warm_start(x=x, y=y)

    def solve(self) -> tuple[int, str, int, Any, Any, float]:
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


# ---------------------------------------------------------------------------------------------
# The controller
# ---------------------------------------------------------------------------------------------


class AxisMPC:
    """Bounded-error MPC for one axis, built once on OSQP.

    Parameters
    ----------
    models : PredictionModel or sequence of PredictionModel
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
        models: PredictionModel | Sequence[PredictionModel],
        P: Any,
        C: Any,
        U: Any,
        settings: MPCSettings | None = None,
        Y: MixedConstraints | Sequence[MixedConstraints] | None = None,
    ) -> None:
        self.settings = settings if settings is not None else MPCSettings()
        if not isinstance(self.settings, MPCSettings):
            raise InputError("settings", type(settings).__name__, "an MPCSettings")
        st = self.settings
        models_l = self._check_models(models)
        self.models: tuple[PredictionModel, ...] = tuple(models_l)
        S = self.n_models
        n, m, r = self.n, self.m, self.r
        self.N = int(st.N)
        self.Q = weight_matrix(st.Q, r, "settings.Q", definite=False)
        self.R = weight_matrix(st.R, m, "settings.R", definite=True)
        self.Rd = None if st.Rd is None else weight_matrix(st.Rd, m, "settings.Rd", definite=False)
        P_hr = _per_model(P, S, n)
        self.C = None if C is None else _hrep(C, "C", n)
        self.U_A, self.U_b = _hrep(U, "U", m)
        self.later_sel = st.selected_rows(P_hr[0][0].shape[0])
        Y_list = _mixed_per_model(Y, S)
        self._segs: list[Segment] = [
            self._segment(i, mod, A, b, Yi)
            for i, (mod, (A, b), Yi) in enumerate(zip(models_l, P_hr, Y_list, strict=True))
        ]
        self._check_mixed()
        # Input-only filter: used by the comparison MPC without set constraints.
        self._u_filter = SafetyFilter(
            self._segs[0].rows.select(KIND_INPUT), st.check_tol, st.proj_margin
        )
        self._condensed = st.formulation == "condensed"
        weights = (self.Q, self.R, self.Rd)
        if self._condensed:
            qp = build_condensed(self._segs, weights, self.U_A, self.U_b, st)
        else:
            qp = build_sparse(self._segs, weights, self.U_A, self.U_b, self.later_sel.size, st)
        self._qp: QPStructure = qp
        self._layout = qp.layout
        self._U_box = qp.box
        self._q, self._u0 = qp.q, qp.u0
        # the sparse solvers (by runner) that hold a q other than the constant one
        self._q_changed: set[int] = set()
        self._src_x, self._src_y = qp.src_x, qp.src_y
        # Views used every step (sparse form).
        self._EaT = [s.E_a.T.copy() for s in self._segs]
        self._FT = [s.F for s in self._segs]
        self._setup_solvers()
        self.reset()

    # -----------------------------------------------------------------------------------------
    # Construction
    # -----------------------------------------------------------------------------------------

    def _check_models(
        self, models: PredictionModel | Sequence[PredictionModel]
    ) -> list[PredictionModel]:
        models_l = [models] if isinstance(models, PredictionModel) else list(models)
        if not models_l or not all(isinstance(m, PredictionModel) for m in models_l):
            raise InputError(
                "models", models, "a PredictionModel or a nonempty sequence of them"
            )
        m0 = models_l[0]
        n = np.atleast_2d(np.asarray(m0.F, dtype=float)).shape[0]
        self.n = n
        self.m = np.asarray(m0.G, dtype=float).reshape(n, -1).shape[1]
        self.p = np.asarray(m0.E_a, dtype=float).reshape(n, -1).shape[1]
        self.r = np.atleast_2d(np.asarray(m0.H, dtype=float)).shape[0]
        self.n_models = len(models_l)
        return models_l

    def _segment(
        self, i: int, mod: PredictionModel, A: FloatArray, b: FloatArray,
        Yi: MixedConstraints | None,
    ) -> Segment:  # fmt: skip
        """Model ``i`` with its normalised rows and its exact step-1 filter."""
        n, m, p, r = self.n, self.m, self.p, self.r
        st = self.settings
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
        rows = build_step1_rows(F, G, E_a, mod.E_w, mod.W_A, mod.W_b, A, b, self.U_A, self.U_b, Yi)
        if i == 0 and self.C is not None:
            CG = self.C[0] @ G
            if np.max(np.abs(CG)) > 1e-12 * max(1.0, np.max(np.abs(self.C[0]))):
                raise InputError(
                    "C", "rows that depend on the input (C_A G != 0)", "reference-only rows"
                )
        norms = np.linalg.norm(A, axis=1)
        A_n = A / norms[:, None]
        b_n = b / norms
        Y_full, Y_b = _normalised_mixed(Yi)
        sel = self.later_sel
        filt = SafetyFilter(rows, check_tol=st.check_tol, proj_margin=st.proj_margin)
        return Segment(
            F=F, G=G, E_a=E_a, H=H, A_n=A_n, b1=b_n - rows.h_W, b_sel=b_n[sel], A_sel=A_n[sel],
            Y_full=Y_full, Y_b=Y_b, rows=rows, filt=filt,
        )  # fmt: skip

    def _check_mixed(self) -> None:
        Y0 = self._segs[0].Y_full
        if any((s.Y_full is None) != (Y0 is None) for s in self._segs):
            raise InputError("Y", "given for some models only", "for all models or none")
        if Y0 is not None and any(
            s.Y_full is not None and s.Y_full.shape != Y0.shape for s in self._segs
        ):
            raise InputError("Y", "different row counts per model", "the same rows per model")

    def _setup_solvers(self) -> None:
        st = self.settings
        qp = self._qp
        kw = st.osqp.as_kwargs()
        if st.warm_start == "none":
            kw["warm_starting"] = False
        self._osqp_kwargs = kw
        n_inst = len(self._segs) if st.switching == "instances" else 1
        self._solvers: list[osqp.OSQP] = []
        for si in range(n_inst):
            Pm, Am = qp.matrices(si)
            solver = osqp.OSQP()
            solver.setup(Pm, qp.q.copy(), Am, qp.l_base[si].copy(), qp.u_base[si].copy(), **kw)
            self._solvers.append(solver)
        self._runners = [_OSQPRunner(sv, st.osqp_bindings == "direct") for sv in self._solvers]
        self._loaded = 0  # segment whose matrices the single instance holds ("update" mode)
        # Per-segment work vectors: only the state/preview-dependent slices change per step.
        self._lo = [lo.copy() for lo in qp.l_base]
        self._hi = [hi.copy() for hi in qp.u_base]
        # State-in-set rows (P and C, unit rows) for the diagnostic.
        self._in_rows: list[HRep] = []
        for sg in self._segs:
            M, c = sg.A_n, sg.b1 + sg.rows.h_W
            if self.C is not None:
                cn = np.linalg.norm(self.C[0], axis=1)
                M = np.vstack([M, self.C[0] / cn[:, None]])
                c = np.concatenate([c, self.C[1] / cn])
            self._in_rows.append((M, c))

    # -----------------------------------------------------------------------------------------
    # Read access for comparison solvers and diagnostics
    # -----------------------------------------------------------------------------------------

    @property
    def layout(self) -> dict[str, int]:
        """Sizes and offsets of the QP (``nx``, ``n_con``, ``k_P``, ``k_Y``, ``n_sP``, ...)."""
        return dict(self._layout)

    def segment(self, s: int = 0) -> Segment:
        """Model ``s`` with its normalised rows and step-1 filter (read only).

        Parameters
        ----------
        s : int
            Segment.
        """
        return self._segs[s]

    # -----------------------------------------------------------------------------------------
    # Run time
    # -----------------------------------------------------------------------------------------

    def reset(self, u_prev: ArrayLike | None = None) -> None:
        """Forget the previous plan (cold start next step) and set the previous input [A].

        Parameters
        ----------
        u_prev : ndarray, shape (m,), optional
            Input applied before the next step [A]; zero if omitted.
        """
        self._x_prev: FloatArray | None = None
        self._y_prev: FloatArray | None = None
        self._seg_prev: int | None = None
        self._u_prev = (
            np.zeros(self.m) if u_prev is None else np.asarray(u_prev, float).reshape(self.m)
        )

    def _vectors_condensed(
        self, s: int, z0: FloatArray, a: FloatArray, u_prev: FloatArray,
        tgt: FloatArray | None,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:  # fmt: skip
        lay = self._layout
        seg = self._segs[s]
        assert self._qp.cond is not None
        c = self._qp.cond[s]
        n = self.n
        lo = self._lo[s]
        hi = self._hi[s]
        k_P, k_Y = lay["k_P"], lay["k_Y"]
        if k_P:
            hi[:k_P] = seg.b1 - self.settings.qp_backoff - c.AF @ z0 - c.AEa @ a[0]
        if k_Y and seg.Y_full is not None and seg.Y_b is not None:
            Yf = seg.Y_full
            hi[k_P : k_P + k_Y] = seg.Y_b - Yf[:, :n] @ z0 - Yf[:, n + self.m :] @ a[0]
        q = c.fx @ z0 + c.fa @ a.reshape(-1)
        if tgt is not None:
            q -= 2.0 * (tgt @ self.R).reshape(-1)
        if self.Rd is not None:
            q[self._u0] -= 2.0 * self.Rd @ u_prev
        return lo, hi, q

    def _vectors(self, s: int, z0: FloatArray, a: FloatArray) -> tuple[FloatArray, FloatArray]:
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
        if k_Y and seg.Y_full is not None and seg.Y_b is not None:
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

    def _step_vectors(
        self, s: int, z0: FloatArray, a: FloatArray, u_prev: FloatArray,
        tgt: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray | None]:  # fmt: skip
        """Bounds and linear cost at this step (``q`` None: the constant one is unchanged)."""
        if self._condensed:
            return self._vectors_condensed(s, z0, a, u_prev, tgt)
        lo, hi = self._vectors(s, z0, a)
        key = s if self.settings.switching == "instances" else 0
        if self.Rd is None and tgt is None:
            # each solver keeps the last q it was given: restore the constant one after a target
            restore = key in self._q_changed
            self._q_changed.discard(key)
            return lo, hi, (self._q if restore else None)
        self._q_changed.add(key)
        q = self._q.copy()
        if tgt is not None:
            nb, m = self._layout["nb"], self.m
            lin = -2.0 * (tgt @ self.R)
            for i in range(self.N):  # u_i sits at i * nb in the sparse variable vector
                q[i * nb : i * nb + m] += lin[i]
        if self.Rd is not None:
            q[self._u0] += -2.0 * self.Rd @ u_prev
        return lo, hi, q

    def _check_target(self, u_target: ArrayLike | None) -> FloatArray | None:
        if u_target is None:
            return None
        t = np.asarray(u_target, dtype=float)
        if t.ndim == 1 and self.m == 1:
            t = t.reshape(-1, 1)
        if t.ndim != 2 or t.shape[0] < self.N or t.shape[1] != self.m or not np.isfinite(t).all():
            shape = getattr(t, "shape", u_target)
            raise InputError("u_target", shape, f"a finite array of shape (>= {self.N}, {self.m})")
        return np.ascontiguousarray(t[: self.N])

    def _check_inputs(
        self, z0: ArrayLike, a_preview: ArrayLike, segment: int
    ) -> tuple[FloatArray, FloatArray, int]:
        z = np.asarray(z0, dtype=float).reshape(-1)
        if z.size != self.n or not np.isfinite(z).all():
            raise InputError("z0", z, f"a finite state vector of length {self.n}")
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
        return z, a[: self.N], int(segment)

    def qp_data(
        self, z0: ArrayLike, a_preview: ArrayLike, segment: int = 0,
        u_prev: ArrayLike | None = None, u_target: ArrayLike | None = None,
    ) -> QPData:  # fmt: skip
        """The exact QP the OSQP instance solves at this step, for use with other solvers.

        Parameters
        ----------
        z0 : ndarray, shape (n,)
            Current state in scaled units.
        a_preview : ndarray, shape (>= N, p) (or (>= N,) when p = 1)
            Known inputs a_0..a_{N-1} (scaled units).
        segment : int
            Active model.
        u_prev : ndarray, shape (m,), optional
            Input applied at the previous step [A]; defaults to the last input returned.
        u_target : ndarray, shape (N, m), optional
            Input target of the cost (see :meth:`step`).
        """
        z, a, s = self._check_inputs(z0, a_preview, segment)
        up = self._u_prev if u_prev is None else np.asarray(u_prev, float).reshape(self.m)
        lo, hi, q = self._step_vectors(s, z, a, up, self._check_target(u_target))
        lo, hi = lo.copy(), hi.copy()
        q = self._q.copy() if q is None else q.copy()
        Pm, Am = self._qp.matrices(s)
        return QPData(Pm, q, Am, lo, hi, self._u0)

    def state_in_set(self, z0: ArrayLike, segment: int = 0) -> bool:
        """Exact check that z0 is in C ∩ P (tolerance ``check_tol`` on normalised rows).

        Parameters
        ----------
        z0 : ndarray, shape (n,)
            State in scaled units.
        segment : int
            Model whose set is checked.
        """
        z = np.asarray(z0, float).reshape(-1)
        M, c = self._in_rows[segment]
        return bool((M @ z - c).max() <= self.settings.check_tol)

    def safety_filter(self, segment: int = 0) -> SafetyFilter:
        """The exact step-1 filter of a model.

        Parameters
        ----------
        segment : int
            Model.
        """
        return self._segs[segment].filt

    def _warm_start(self, runner: _OSQPRunner, switched: bool) -> None:
        st = self.settings
        if self._x_prev is None or self._y_prev is None:
            return
        if st.warm_start == "shift":
            runner.warm_start(self._x_prev[self._src_x], self._y_prev[self._src_y])
        elif st.warm_start == "previous" and (switched and st.switching == "instances"):
            runner.warm_start(self._x_prev, self._y_prev)

    def _plan(self, s: int, x: FloatArray, z0: FloatArray, a: FloatArray) -> tuple[
        FloatArray, FloatArray
    ]:  # fmt: skip
        """Input plan (N, m) and predicted states (N+1, n) of a usable solution."""
        m, n, N = self.m, self.n, self.N
        if self._condensed:
            assert self._qp.cond is not None
            c = self._qp.cond[s]
            u_plan = x.reshape(N, m).copy()
            zs = c.Sx @ z0 + c.Su @ x + c.Sa @ a.reshape(-1)
            return u_plan, np.vstack([z0, zs.reshape(N, n)])
        nb = m + n
        u_plan = x[: N * nb].reshape(N, nb)[:, :m].copy()
        return u_plan, np.vstack([z0, x[: N * nb].reshape(N, nb)[:, m:]])

    def _fallback_reference(self) -> FloatArray | None:
        """The previous plan's next input (what a failed solve projects), or None."""
        if self._x_prev is None:
            return None
        nb = self.m if self._condensed else self.m + self.n
        if self.N >= 2:
            return self._x_prev[nb : nb + self.m].copy()  # previous plan's u_1, shifted
        return self._x_prev[: self.m].copy()

    def step(
        self,
        z0: ArrayLike,
        a_preview: ArrayLike,
        segment: int = 0,
        u_prev: ArrayLike | None = None,
        u_target: ArrayLike | None = None,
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
        u_target : ndarray, shape (N, m), optional
            Inputs u_0..u_{N-1} that ``R`` pulls the plan towards [A] (the cost term becomes
            ``||u_i - u_target,i||_R^2``); default zero, the input itself as in Y(22). A
            feedforward here removes the offset that penalising the whole current leaves under
            a sustained reference acceleration (docs/mpc.md). It changes the linear cost only,
            never a constraint, so the step-1 guarantee is untouched.

        Returns
        -------
        MPCStepResult
        """
        z, a, s = self._check_inputs(z0, a_preview, segment)
        tgt = self._check_target(u_target)
        st = self.settings
        m, n, N = self.m, self.n, self.N
        if u_prev is not None:
            self._u_prev = np.asarray(u_prev, float).reshape(m)
        runner = self._runners[s if st.switching == "instances" else 0]
        seg = self._segs[s]
        if st.switching == "update" and self._loaded != s:
            runner.update_mat(self._qp.Px[s], self._qp.Ax[s])
            self._loaded = s
        lo, hi, q = self._step_vectors(s, z, a, self._u_prev, tgt)
        runner.update_vec(q, lo, hi)
        self._warm_start(runner, self._seg_prev is not None and self._seg_prev != s)
        status_val, status, iters, x_sol, y_sol, solve_time = runner.solve()
        x = np.array(x_sol, dtype=float, copy=True)
        usable = status_val in _USABLE and bool(np.all(np.isfinite(x)))
        if usable:
            u_plan, z_pred = self._plan(s, x, z, a)
            u_sol = u_plan[0].copy()
            u_ref: FloatArray | None = u_sol
        else:
            u_plan = np.full((N, m), np.nan)
            z_pred = np.full((N + 1, n), np.nan)
            u_sol = np.full(m, np.nan)
            u_ref = self._fallback_reference()
        a0 = a[0]
        fr = (seg.filt if st.constrain_sets else self._u_filter).filter(u_ref, z, a0)
        u = fr.u
        margin = fr.margin if st.constrain_sets else seg.filt.margin(u, z, a0)
        if usable:
            self._x_prev, self._y_prev = x, np.array(y_sol, dtype=float, copy=True)
        elif self._x_prev is not None and self._y_prev is not None:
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
            state_in_set=self.state_in_set(z, s),
            segment=s,
            z_pred=z_pred,
            u_plan=u_plan,
        )
