"""The MPC's QP solved by other solvers, for tests and benchmarks only (never in the loop).

* :class:`ClarabelQP`: a direct Clarabel build of the very same matrices
  (:meth:`mpc_gantry.control.mpc.AxisMPC.qp_data`), an accurate interior-point reference solution;
* :class:`CvxpyAxisQP`: the same QP written in cvxpy, as a user would first write it, to check
  the hand-assembled matrices against a modelling layer and to time that layer.

Both import their solver package when constructed, so the controller itself needs neither.
"""

from __future__ import annotations

import time
from typing import Any, TypeAlias

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from mpc_gantry.control.mpc import AxisMPC
from mpc_gantry.control.qp import OSQP_INF, Segment

__all__ = ["ClarabelQP", "CvxpyAxisQP"]

FloatArray: TypeAlias = NDArray[np.float64]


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

    def _b(self, lo: FloatArray, hi: FloatArray) -> FloatArray:
        return np.concatenate([hi[self._eq], hi[self._up], -lo[self._lo]])

    def solve(
        self, z0: ArrayLike, a_preview: ArrayLike, u_prev: ArrayLike | None = None
    ) -> tuple[FloatArray, str, float, int]:
        """Solve at one step: returns (x, status, solve time [s], iterations).

        Parameters
        ----------
        z0 : ndarray, shape (n,)
            Current state (scaled units).
        a_preview : ndarray, shape (>= N, p)
            Known inputs (scaled units).
        u_prev : ndarray, shape (m,), optional
            Previous input [A] for the Rd term; defaults to the controller's last input.
        """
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
        n, m, p, N = mpc.n, mpc.m, mpc.p, mpc.N
        seg = mpc.segment(segment)
        self.z0 = cp.Parameter(n)
        self.a = cp.Parameter((N, p))
        self.u_prev = cp.Parameter(m)
        z = cp.Variable((N + 1, n))
        u = cp.Variable((N, m))
        cons: list[Any] = [z[0] == self.z0]
        cost: Any = 0
        for i in range(N):
            cons.append(z[i + 1] == seg.F @ z[i] + seg.G @ u[i] + seg.E_a @ self.a[i])
            cost += _quad_form(seg.H @ z[i + 1], mpc.Q) + _quad_form(u[i], mpc.R)
            if mpc.Rd is not None:
                if i == 0:
                    # Expanded (constant term dropped) so that the problem stays DPP.
                    cost += _quad_form(u[0], mpc.Rd) - 2 * (mpc.Rd @ self.u_prev) @ u[0]
                else:
                    cost += _quad_form(u[i] - u[i - 1], mpc.Rd)
            cons.append(mpc.U_A @ u[i] <= mpc.U_b)
        if mpc.settings.constrain_sets:
            cost = self._set_rows(cp, seg, z, u, cons, cost)
        self.u = u
        self.z = z
        self.problem: Any = cp.Problem(cp.Minimize(cost), cons)

    def _set_rows(
        self, cp: Any, seg: Segment, z: Any, u: Any, cons: list[Any], cost: Any
    ) -> Any:
        """Add the step-1 rows, step-0 mixed rows and softened later rows; returns the cost with
        the slack penalties added."""
        mpc, st, lay = self.mpc, self.mpc.settings, self.mpc.layout
        n, m, N = mpc.n, mpc.m, mpc.N
        cons.append(seg.A_n @ z[1] <= seg.b1 - st.qp_backoff)
        Yf, Yb = seg.Y_full, seg.Y_b
        if lay["k_Y"] and Yf is not None:
            cons.append(
                Yf[:, :n] @ z[0] + Yf[:, n : n + m] @ u[0] + Yf[:, n + m :] @ self.a[0] <= Yb
            )
        if lay["n_sP"]:
            sP = cp.Variable(lay["n_sP"], nonneg=True)
            cost += st.soft_weight * _sum(sP) + st.soft_quadratic * _sum_squares(sP)
            for j, i in enumerate(range(2, N + 1)):
                cons.append(seg.A_sel @ z[i] <= seg.b_sel + sP[j])
        if lay["n_sY"] and Yf is not None and Yb is not None:
            sY = cp.Variable(lay["n_sY"], nonneg=True)
            cost += st.soft_weight * _sum(sY) + st.soft_quadratic * _sum_squares(sY)
            for j, i in enumerate(range(1, N)):
                cons.append(
                    Yf[:, :n] @ z[i] + Yf[:, n : n + m] @ u[i] + Yf[:, n + m :] @ self.a[i]
                    <= Yb + sY[j]
                )
        return cost

    def solve(
        self,
        z0: ArrayLike,
        a_preview: ArrayLike,
        solver: str = "OSQP",
        u_prev: ArrayLike | None = None,
        **solver_kwargs: Any,
    ) -> tuple[FloatArray, str, float]:
        """Solve; returns (u plan (N, m), cvxpy status, wall time of ``problem.solve`` [s]).

        Parameters
        ----------
        z0 : ndarray, shape (n,)
            Current state (scaled units).
        a_preview : ndarray, shape (>= N, p) (or (>= N,) when p = 1)
            Known inputs (scaled units).
        solver : str
            A cvxpy solver name ("OSQP", "CLARABEL", ...).
        u_prev : ndarray, shape (m,), optional
            Previous input [A] for the Rd term; zero if omitted.
        **solver_kwargs
            Passed to ``problem.solve``.
        """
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


# cvxpy's atoms, imported from their defining modules when first used (cvxpy's package namespace
# re-exports them implicitly, which a strict type checker does not follow).


def _quad_form(x: Any, P: FloatArray) -> Any:
    from cvxpy.atoms.quad_form import quad_form

    return quad_form(x, P)


def _sum(x: Any) -> Any:
    from cvxpy.atoms.affine.sum import sum as cp_sum

    return cp_sum(x)


def _sum_squares(x: Any) -> Any:
    from cvxpy.atoms.sum_squares import sum_squares

    return sum_squares(x)
