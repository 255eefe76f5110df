"""The per-axis bounded-error MPC (mpc_gantry.control.mpc) on stand-in gantry axes.

The stand-ins (:mod:`mpc_gantry.testing.standins`: head axis with 3 states and 1 input, beam axes
with 5 states and 2 inputs, Ts = 1 ms, scaled units um, mm/s, A) carry the real structure, and
each one's set P is the maximal positively invariant set of an LQR loop checked by the independent
vertex-LP verifier of :mod:`invariant_sets` (``verify_rci``), so the closed-loop tests rest on a set
that is RCI for the stand-in, not on a guess.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from mpc_gantry.control.mpc import AxisMPC, PredictionModel
from mpc_gantry.control.qp_comparison import ClarabelQP, CvxpyAxisQP
from mpc_gantry.control.safety import MixedConstraints
from mpc_gantry.control.settings import MPCSettings, OSQPSettings
from mpc_gantry.errors import InputError
from mpc_gantry.testing.standins import TS, Problem, beam_standin, head_standin

# Weights in scaled units: "tracking" keeps the error at a few um, far inside the set; "boundary"
# (Q/R of the order of Y section V's, 1e5 1/m^2 and 0.02 1/A^2 = 1e-7 1/um^2 and 0.02) lets the
# error drift to the facets, where the constraints and the safety filter do the work.
REGIMES = {"tracking": dict(Q=1.0, R=0.1), "boundary": dict(Q=1e-6, R=1.0)}


@pytest.fixture(scope="module")
def head() -> Problem:
    return Problem(head_standin())


@pytest.fixture(scope="module")
def beam() -> Problem:
    return Problem(beam_standin(0.0))


def reference_accel(steps: int, amax: float, v_max: float, freq_hz: float, phase: float = 0.0):
    """a = amax sin(2 pi f t) clipped so that the Euler reference velocity stays in |v| <= v_max
    [mm/s] (the reference generator's job: C is never made robust)."""
    a = amax * np.sin(2 * np.pi * freq_hz * TS * np.arange(steps) + phase)
    v = 0.0
    for k in range(steps):
        a[k] = np.clip(a[k], (-v_max - v) / (TS * 1e3), (v_max - v) / (TS * 1e3))
        v += a[k] * TS * 1e3
    return a


# ---------------------------------------------------------------------------------------------
# the stand-ins themselves
# ---------------------------------------------------------------------------------------------


def test_standin_sets_are_verified_rci(head, beam):
    for pb in (head, beam):
        assert pb.verification.passed, pb.verification
        assert pb.verification.n_vertices == pb.V.shape[0]
    # The head set bounds the position error by its design value.
    assert np.max(np.abs(head.V[:, 0])) <= 500.0 + 1e-6
    assert np.max(np.abs(beam.V[:, 1])) <= 500.0 + 1e-6  # |theta| <= 500 urad


# ---------------------------------------------------------------------------------------------
# the guarantee: applied inputs pass the exact step-1 check
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("which,draws", [("head", 300), ("beam", 120)])
def test_applied_input_passes_exact_check_on_random_states(which, draws, request):
    pb: Problem = request.getfixturevalue(which)
    N = 10
    mpc = pb.mpc(N=N)
    rng = np.random.default_rng(10)
    n_corr = 0
    for k in range(draws):
        z0 = pb.sample(rng) if k % 4 else pb.V[rng.integers(pb.V.shape[0])]
        a = pb.a_preview(rng, N)
        if k % 2:
            mpc.reset()  # half cold, half warm from an unrelated previous state
        r = mpc.step(z0, a)
        assert r.state_in_set
        assert not r.recovery
        assert r.step1_margin >= -1e-9
        assert pb.step1_slack(z0, r.u, a[0]) >= -1e-9, (k, r.status)
        n_corr += r.corrected
    # Vertices of the set leave no slack; corrections must occur but stay a minority.
    assert n_corr < draws


def test_loose_solver_is_corrected_to_the_nearest_safe_input(head):
    import cvxpy as cp

    N = 10
    loose = OSQPSettings(eps_abs=1e-1, eps_rel=1e-1, check_termination=1)
    mpc = head.mpc(N=N, osqp=loose)
    rng = np.random.default_rng(11)
    F, G, Ea = head.mod["F"], head.mod["G"], head.mod["E_a"]
    n_corr = 0
    for _ in range(150):
        z0 = head.sample(rng, k=2)
        a = head.a_preview(rng, N)
        mpc.reset()
        r = mpc.step(z0, a)
        assert head.step1_slack(z0, r.u, a[0]) >= -1e-9
        if not r.corrected or r.fallback:
            continue
        n_corr += 1
        # Accurate projection of the solver's input onto the exact safe set (Clarabel QP).
        u = cp.Variable(1)
        z1 = F @ z0 + G @ u + Ea @ a[0]
        cons = [head.A_n @ z1 <= head.b_n - head.h, cp.abs(u) <= 10.0]
        prob = cp.Problem(cp.Minimize(cp.sum_squares(u - r.u_solver)), cons)
        prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
        assert abs(r.u[0] - u.value[0]) <= 1e-6
        assert abs(r.u[0] - r.u_solver[0]) <= abs(u.value[0] - r.u_solver[0]) + 1e-6
    assert n_corr >= 10


def test_state_outside_the_set_triggers_flagged_recovery(head):
    N = 10
    mpc = head.mpc(N=N)
    rng = np.random.default_rng(12)
    F, G, Ea = head.mod["F"], head.mod["G"], head.mod["E_a"]
    seen = 0
    for _ in range(40):
        v = head.V[rng.integers(head.V.shape[0])]
        z0 = v.copy()
        z0[:2] *= 1.6  # push the plant part well outside P (v_ref stays in C)
        a = head.a_preview(rng, N)
        r = mpc.step(z0, a)
        assert not r.state_in_set
        # Independent: min over |u| <= 10 of the max violation of the step-1 rows (LP).
        Dz = head.A_n @ G
        rhs = head.b_n - head.h - head.A_n @ (F @ z0 + Ea @ a[0])
        lp = linprog(
            [0.0, 1.0],
            A_ub=np.hstack([Dz, -np.ones((Dz.shape[0], 1))]),
            b_ub=rhs,
            bounds=[(-10, 10), (None, None)],
            method="highs",
        )
        if lp.fun <= 1e-9:
            assert not r.recovery  # still steerable back: an exactly safe input exists
            continue
        seen += 1
        assert r.recovery and r.corrected
        assert r.step1_margin < 0
        assert abs(r.u[0]) <= 10.0
        assert float(np.max(Dz @ r.u - rhs)) == pytest.approx(lp.fun, rel=1e-9, abs=1e-9)
    assert seen >= 10


def test_solver_failure_falls_back_to_projected_plan(head):
    N = 10
    mpc = head.mpc(N=N, osqp=OSQPSettings(max_iter=1, check_termination=1))
    rng = np.random.default_rng(13)
    for _ in range(20):
        z0 = head.sample(rng)
        a = head.a_preview(rng, N)
        r = mpc.step(z0, a)
        assert r.status == "maximum iterations reached"
        assert r.fallback and r.corrected
        assert np.all(np.isnan(r.u_solver))
        assert head.step1_slack(z0, r.u, a[0]) >= -1e-9


def test_time_limit_falls_back_and_stays_safe(head):
    N = 10
    mpc = head.mpc(N=N, osqp=OSQPSettings(time_limit=1e-9, check_termination=1))
    rng = np.random.default_rng(17)
    for _ in range(10):
        z0 = head.sample(rng)
        a = head.a_preview(rng, N)
        r = mpc.step(z0, a)
        assert r.status == "run time limit reached"
        assert r.fallback and not r.recovery
        assert head.step1_slack(z0, r.u, a[0]) >= -1e-9


def test_beam_state_outside_the_set_recovers_with_min_max_violation(beam):
    N = 8
    mpc = beam.mpc(N=N)
    rng = np.random.default_rng(18)
    F, G, Ea = beam.mod["F"], beam.mod["G"], beam.mod["E_a"]
    seen = 0
    for _ in range(30):
        z0 = beam.V[rng.integers(beam.V.shape[0])].copy()
        z0[:4] *= 1.8  # plant part well outside P; v_ref stays in C
        a = beam.a_preview(rng, N)
        r = mpc.step(z0, a)
        Dz = beam.A_n @ G
        rhs = beam.b_n - beam.h - beam.A_n @ (F @ z0 + Ea @ a[0])
        lp = linprog(
            [0.0, 0.0, 1.0],
            A_ub=np.hstack([Dz, -np.ones((Dz.shape[0], 1))]),
            b_ub=rhs,
            bounds=[(-10, 10), (-10, 10), (None, None)],
            method="highs",
        )
        if lp.fun <= 1e-9:
            assert not r.recovery
            continue
        seen += 1
        assert r.recovery and not r.state_in_set
        assert np.all(np.abs(r.u) <= 10.0 + 1e-12)
        assert float(np.max(Dz @ r.u - rhs)) == pytest.approx(lp.fun, rel=1e-7, abs=1e-7)
    assert seen >= 10


def test_direct_bindings_equal_the_public_wrapper(head):
    N = 10
    a_ref = reference_accel(200 + N, 5.0, 500.0, 2.0)[:, None]
    runs = {}
    for b in ("direct", "wrapper"):
        mpc = head.mpc(N=N, osqp_bindings=b, **REGIMES["boundary"])
        rng = np.random.default_rng(19)
        z = np.zeros(3)
        out = []
        for k in range(200):
            r = mpc.step(z, a_ref[k : k + N])
            out.append((r.u[0], r.iterations, r.status))
            w = rng.uniform(-2, 2)
            z = head.mod["F"] @ z + head.mod["G"] @ r.u + head.mod["E_a"] @ a_ref[k]
            z = z + head.mod["E_w"][:, 0] * w
        runs[b] = out
    assert runs["direct"] == runs["wrapper"]  # same solver, same iterates, bit for bit


# ---------------------------------------------------------------------------------------------
# solver behaviour
# ---------------------------------------------------------------------------------------------


def _replay_iterations(pb: Problem, states, previews, **kw) -> list[int]:
    mpc = pb.mpc(**kw)
    return [mpc.step(z, a).iterations for z, a in zip(states, previews, strict=True)]


def test_warm_start_reduces_iterations(head):
    N = 10
    mpc = head.mpc(N=N, **REGIMES["boundary"])  # active constraints: iterations matter
    rng = np.random.default_rng(14)
    steps = 300
    a_ref = reference_accel(steps + N, 5.0, 500.0, 2.0)
    z = np.zeros(3)
    states, previews = [], []
    for k in range(steps):
        prev = a_ref[k : k + N, None]
        states.append(z.copy())
        previews.append(prev)
        r = mpc.step(z, prev)
        w = rng.uniform(-2, 2)
        z = (
            head.mod["F"] @ z
            + head.mod["G"] @ r.u
            + head.mod["E_a"] @ prev[0]
            + head.mod["E_w"][:, 0] * w
        )
    kw = dict(N=N, **REGIMES["boundary"])
    it_shift = _replay_iterations(head, states, previews, warm_start="shift", **kw)
    it_prev = _replay_iterations(head, states, previews, warm_start="previous", **kw)
    it_cold = _replay_iterations(head, states, previews, warm_start="none", **kw)
    assert sum(it_shift) < 0.8 * sum(it_cold)
    assert sum(it_prev) < sum(it_cold)


@pytest.mark.parametrize("which", ["head", "beam"])
def test_osqp_matches_clarabel(which, request):
    pb: Problem = request.getfixturevalue(which)
    N = 10
    tight = OSQPSettings(eps_abs=1e-6, eps_rel=1e-6, polishing=True, max_iter=20000)
    mpc_t = pb.mpc(N=N, osqp=tight)
    mpc_d = pb.mpc(N=N)
    cl = ClarabelQP(mpc_t)
    rng = np.random.default_rng(15)
    dev_t, dev_d = [], []
    for _ in range(30):
        z0 = pb.sample(rng)
        a = pb.a_preview(rng, N)
        mpc_t.reset()
        mpc_d.reset()
        rt = mpc_t.step(z0, a)
        rd = mpc_d.step(z0, a)
        x, status, _, _ = cl.solve(z0, a)
        assert status == "Solved"
        assert rt.status == "solved" and rd.status == "solved"
        dev_t.append(np.max(np.abs(rt.u_solver - x[: pb.m])))
        dev_d.append(np.max(np.abs(rd.u_solver - x[: pb.m])))
    # Stated tolerances on the first input [A], cold starts near the set's boundary: OSQP at
    # eps 1e-6 with polishing 1e-4; default settings (eps 1e-4) 0.1, i.e. 1 % of the range.
    assert max(dev_t) <= 1e-4
    assert max(dev_d) <= 0.1


def test_cvxpy_formulation_is_the_same_qp(head):
    N = 8
    Y = MixedConstraints(
        Y_z=np.array([[0.0, -0.002, 0.0]]), Y_u=np.array([[1.0]]), Y_a=np.zeros((1, 1)),
        Y_b=np.array([9.5]),
    )  # fmt: skip
    mpc = AxisMPC(
        head.model, (head.A, head.b), head.C, head.U,
        MPCSettings(N=N, Q=1.0, R=0.1, Rd=0.5, later_rows=(0, 2, 5), later_mixed=True), Y=Y,
    )  # fmt: skip
    cl = ClarabelQP(mpc)
    cv = CvxpyAxisQP(mpc)
    rng = np.random.default_rng(16)
    for _ in range(8):
        z0 = head.sample(rng) * 0.8
        a = head.a_preview(rng, N)
        up = rng.uniform(-5, 5, size=1)
        x, status, _, _ = cl.solve(z0, a, u_prev=up)
        u_cv, st_cv, _ = cv.solve(z0, a, solver="CLARABEL", u_prev=up)
        assert status == "Solved" and st_cv == "optimal"
        np.testing.assert_allclose(x[0], u_cv[0, 0], atol=1e-6)


@pytest.mark.parametrize("which", ["head", "beam"])
def test_condensed_formulation_has_the_same_optimum(which, request):
    pb: Problem = request.getfixturevalue(which)
    N = 8
    Y = None
    if which == "head":  # exercise Rd and mixed rows too
        Y = MixedConstraints(
            Y_z=np.array([[0.0, -0.002, 0.0]]), Y_u=np.array([[1.0]]), Y_a=np.zeros((1, 1)),
            Y_b=np.array([9.5]),
        )  # fmt: skip
    kw = dict(N=N, Q=1.0, R=0.1, Rd=0.5 if which == "head" else None)
    tight = OSQPSettings(eps_abs=1e-6, eps_rel=1e-6, polishing=True, max_iter=20000)
    sparse = AxisMPC(pb.model, (pb.A, pb.b), pb.C, pb.U, MPCSettings(**kw), Y=Y)
    cond = AxisMPC(
        pb.model, (pb.A, pb.b), pb.C, pb.U,
        MPCSettings(formulation="condensed", osqp=tight, **kw), Y=Y,
    )  # fmt: skip
    assert cond._layout["nx"] == N * pb.m  # only the inputs are variables
    cl_s, cl_c = ClarabelQP(sparse), ClarabelQP(cond)
    rng = np.random.default_rng(26)
    for _ in range(12):
        z0 = pb.sample(rng) * 0.9
        a = pb.a_preview(rng, N)
        up = rng.uniform(-3, 3, size=pb.m)
        xs, st_s, _, _ = cl_s.solve(z0, a, u_prev=up)
        xc, st_c, _, _ = cl_c.solve(z0, a, u_prev=up)
        assert st_s == st_c == "Solved"
        np.testing.assert_allclose(xc[: N * pb.m].reshape(N, pb.m)[0], xs[: pb.m], atol=1e-6)
        cond.reset(u_prev=up)
        r = cond.step(z0, a)
        assert r.status == "solved"
        np.testing.assert_allclose(r.u_solver, xs[: pb.m], atol=1e-4)
        assert pb.step1_slack(z0, r.u, a[0]) >= -1e-9
        # The reported plan is consistent with the model.
        z1 = pb.mod["F"] @ z0 + pb.mod["G"] @ r.u_plan[0] + pb.mod["E_a"] @ a[0]
        np.testing.assert_allclose(r.z_pred[1], z1, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("which", ["head", "beam"])
def test_condensed_closed_loop_at_the_boundary_stays_in_set(which, request):
    pb: Problem = request.getfixturevalue(which)
    N = 10
    steps = 600
    ar = reference_accel(steps + N, 5.0, 500.0, 1.5)
    a = ar[:, None] if which == "head" else np.column_stack(
        [ar, 100.0 * np.sin(np.arange(steps + N) / 37.0)]
    )  # fmt: skip
    mpc = pb.mpc(N=N, formulation="condensed", **REGIMES["boundary"])
    st = _closed_loop(pb, mpc, a, steps, seed=27)
    assert st["left"] == 0 and st["recovery"] == 0 and st["fallback"] == 0


# ---------------------------------------------------------------------------------------------
# closed loop
# ---------------------------------------------------------------------------------------------


def _closed_loop(pb: Problem, mpc: AxisMPC, a_ref: np.ndarray, steps: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    N = mpc.N
    z = np.zeros(pb.n)
    stats = dict(corrected=0, recovery=0, fallback=0, left=0, max_err=0.0)
    w_max = pb.mod["w_max"]
    for k in range(steps):
        prev = a_ref[k : k + N]
        r = mpc.step(z, prev)
        assert pb.step1_slack(z, r.u, prev[0]) >= -1e-9
        stats["corrected"] += r.corrected
        stats["recovery"] += r.recovery
        stats["fallback"] += r.fallback
        # Disturbance: mostly at the vertices of W, the worst case for invariance.
        w = np.where(rng.random(w_max.size) < 0.7, np.sign(rng.normal(size=w_max.size)), 1.0)
        w = w * w_max * np.where(rng.random(w_max.size) < 0.7, 1.0, rng.uniform(-1, 1, w_max.size))
        z = pb.mod["F"] @ z + pb.mod["G"] @ r.u + pb.mod["E_a"] @ prev[0] + pb.mod["E_w"] @ w
        stats["left"] += not pb.in_set(z)
        stats["max_err"] = max(stats["max_err"], abs(z[0]))
    return stats


@pytest.mark.parametrize("regime", ["tracking", "boundary"])
def test_closed_loop_head_stays_in_set(head, regime):
    N = 10
    steps = 1500
    a = reference_accel(steps + N, 5.0, 500.0, 1.5)[:, None]
    st = _closed_loop(head, head.mpc(N=N, **REGIMES[regime]), a, steps, seed=20)
    assert st["left"] == 0 and st["recovery"] == 0
    assert st["max_err"] <= 500.0 + 1e-6
    if regime == "boundary":
        assert st["max_err"] > 450.0  # the set boundary was actually reached
        assert st["corrected"] > 0


@pytest.mark.parametrize("regime", ["tracking", "boundary"])
def test_closed_loop_beam_stays_in_set(beam, regime):
    N = 10
    steps = 800
    a = np.column_stack(
        [reference_accel(steps + N, 5.0, 500.0, 1.5), 100.0 * np.sin(np.arange(steps + N) / 37.0)]
    )
    st = _closed_loop(beam, beam.mpc(N=N, **REGIMES[regime]), a, steps, seed=21)
    assert st["left"] == 0 and st["recovery"] == 0
    if regime == "boundary":
        assert st["max_err"] > 100.0


def test_unconstrained_variant_uses_only_input_limits(head):
    N = 10
    mpc = head.mpc(N=N, constrain_sets=False)
    lay = mpc._layout
    assert lay["k_P"] == 0 and lay["n_sP"] == 0 and lay["k_Y"] == 0
    cl = ClarabelQP(mpc)
    cv = CvxpyAxisQP(mpc)
    rng = np.random.default_rng(22)
    for _ in range(10):
        z0 = head.sample(rng)
        a = head.a_preview(rng, N)
        mpc.reset()
        r = mpc.step(z0, a)
        assert not r.recovery and abs(r.u[0]) <= 10.0
        x, _, _, _ = cl.solve(z0, a)
        u_cv, _, _ = cv.solve(z0, a, solver="CLARABEL")
        np.testing.assert_allclose(x[0], u_cv[0, 0], atol=1e-6)
        assert abs(r.u_solver[0] - x[0]) <= 0.2


def test_later_rows_options_change_only_the_soft_part(head):
    N = 6
    k_P = head.A.shape[0]
    full = head.mpc(N=N, later_rows="all")._layout
    none = head.mpc(N=N, later_rows="none")._layout
    sub = head.mpc(N=N, later_rows=(0, 1))._layout
    assert full["k_P"] == none["k_P"] == sub["k_P"] == k_P  # step 1 always carries every row
    assert full["n_sP"] == N - 1 and none["n_sP"] == 0 and sub["k_sel"] == 2
    assert full["n_con"] - none["n_con"] == (N - 1) * (k_P + 1)
    # With the softened later rows the closed loop at the boundary stays in the set too, and
    # anticipates it: fewer corrections than with step-1 rows only.
    steps = 400
    a = reference_accel(steps + N, 5.0, 500.0, 3.0)[:, None]
    res = {}
    for rows in ("all", "none"):
        mpc = head.mpc(N=N, later_rows=rows, **REGIMES["boundary"])
        res[rows] = _closed_loop(head, mpc, a, steps, seed=23)
        assert res[rows]["left"] == 0 and res[rows]["recovery"] == 0
    assert res["all"]["corrected"] < res["none"]["corrected"]


def test_qp_backoff_reduces_corrections_without_loosening_the_check(head):
    N = 10
    steps = 400
    a = reference_accel(steps + N, 5.0, 500.0, 1.5)[:, None]
    res = {}
    for bo in (0.0, 1e-2):
        mpc = head.mpc(N=N, qp_backoff=bo, **REGIMES["boundary"])
        res[bo] = _closed_loop(head, mpc, a, steps, seed=25)  # asserts the exact check each step
        assert res[bo]["left"] == 0 and res[bo]["recovery"] == 0
    assert res[1e-2]["corrected"] < res[0.0]["corrected"]


# ---------------------------------------------------------------------------------------------
# several models (segments)
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("formulation", ["sparse", "condensed"])
def test_switching_instances_and_update_agree(beam, formulation):
    xs = (-0.05, 0.0, 0.05)
    mods = [beam_standin(x) for x in xs]
    models = [
        PredictionModel(
            F=m["F"], G=m["G"], E_a=m["E_a"], E_w=m["E_w"], W_A=m["W_A"], W_b=m["W_b"], H=m["H"]
        )
        for m in mods
    ]
    N = 8
    # eps 1e-7: at an unconstrained optimum the condensed QP's large linear term (S_x z0) makes
    # the relative residual test loose (1e-6 stopped 1.5e-3 A from the optimum; 1e-7: 7e-6 A).
    tight = OSQPSettings(eps_abs=1e-7, eps_rel=1e-7, polishing=True, max_iter=20000)
    mk = lambda mode: AxisMPC(  # noqa: E731
        models, (beam.A, beam.b), beam.C, beam.U,
        MPCSettings(N=N, Q=1.0, R=0.1, switching=mode, osqp=tight, formulation=formulation),
    )  # fmt: skip
    inst, upd = mk("instances"), mk("update")
    assert len(inst._solvers) == 3 and len(upd._solvers) == 1
    refs = [ClarabelQP(inst, s) for s in range(3)]
    rng = np.random.default_rng(24)
    seq = [0, 0, 1, 2, 2, 1, 0, 2, 1, 1]
    gaps = []
    for s in seq:
        z0 = beam.sample(rng) * 0.5
        a = beam.a_preview(rng, N)
        ri = inst.step(z0, a, segment=s)
        ru = upd.step(z0, a, segment=s)
        x, status, _, _ = refs[s].solve(z0, a, u_prev=None)
        assert ri.segment == ru.segment == s
        np.testing.assert_allclose(ri.u_solver, x[:2], atol=1e-3)
        np.testing.assert_allclose(ru.u_solver, x[:2], atol=1e-3)
        # The tolerance discriminates: another segment's QP has a clearly different solution.
        other = [refs[t].solve(z0, a)[0][:2] for t in range(3) if t != s]
        gaps.append(min(np.max(np.abs(o - x[:2])) for o in other))
        # The segment's own step-1 rows are the ones checked.
        assert inst.safety_filter(s).passes(ri.u, z0, a[0])
        assert upd.safety_filter(s).passes(ru.u, z0, a[0])
    assert np.median(gaps) > 1e-2, gaps


def test_p_shared_or_per_model(beam):
    mods = [beam_standin(x) for x in (-0.05, 0.05)]
    models = [
        PredictionModel(F=m["F"], G=m["G"], E_a=m["E_a"], E_w=m["E_w"], W_A=m["W_A"], W_b=m["W_b"],
                  H=m["H"])
        for m in mods
    ]  # fmt: skip
    st = MPCSettings(N=5)
    shared = AxisMPC(models, (beam.A, beam.b), beam.C, beam.U, st)
    per = AxisMPC(models, [(beam.A, beam.b), (beam.A, 2.0 * beam.b)], beam.C, beam.U, st)
    np.testing.assert_allclose(shared._segs[1].A_n, per._segs[1].A_n)
    # The second model's P has twice the offsets: its step-1 rhs is b_n - h with the larger b.
    assert np.all(per._segs[1].b1 > shared._segs[1].b1)
    np.testing.assert_allclose(per._segs[0].b1, shared._segs[0].b1)
    with pytest.raises(InputError, match="P"):
        AxisMPC(models, [(beam.A, beam.b)] * 3, beam.C, beam.U, st)


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------


def test_bad_input_raises_input_error(head):
    mpc = head.mpc(N=5)
    a = np.zeros((5, 1))
    with pytest.raises(InputError, match="z0"):
        mpc.step(np.zeros(2), a)
    with pytest.raises(InputError, match="z0"):
        mpc.step(np.array([np.nan, 0, 0]), a)
    with pytest.raises(InputError, match="a_preview"):
        mpc.step(np.zeros(3), np.zeros((4, 1)))
    with pytest.raises(InputError, match="segment"):
        mpc.step(np.zeros(3), a, segment=1)
    with pytest.raises(InputError, match="settings.N"):
        head.mpc(N=0)
    with pytest.raises(InputError, match="settings.R"):
        head.mpc(N=5, R=0.0)
    with pytest.raises(InputError, match="settings.Q"):
        head.mpc(N=5, Q=np.eye(2))
    with pytest.raises(InputError, match="later_rows"):
        head.mpc(N=5, later_rows=(0, 99))
    with pytest.raises(InputError, match="formulation"):
        head.mpc(N=5, formulation="condensed", later_rows="all")
    with pytest.raises(InputError, match="warm_start"):
        head.mpc(N=5, warm_start="sometimes")
    bad_C = (np.array([[0.0, 1.0, 0.0]]), np.array([1.0]))  # x_dot depends on the input
    with pytest.raises(InputError, match="C"):
        AxisMPC(head.model, (head.A, head.b), bad_C, head.U, MPCSettings(N=5))
    with pytest.raises(InputError, match="P"):
        AxisMPC(head.model, (head.A, head.b[:-1]), head.C, head.U, MPCSettings(N=5))


@pytest.mark.parametrize("formulation", ["sparse", "condensed"])
def test_an_input_target_moves_the_optimum_to_the_hand_computed_least_squares_one(
    head, formulation
):
    """``u_target`` replaces ||u||_R by ||u - t||_R: the optimum of the unconstrained QP is then
    the least-squares solution written out here from the model alone (states stacked by hand),
    in both formulations; the target changes the cost only, so the applied input still passes
    the exact step-1 check."""
    N, Q, R = 6, 0.01, 0.5
    tight = OSQPSettings(eps_abs=1e-8, eps_rel=1e-8, polishing=True, max_iter=50000)
    mpc = head.mpc(N=N, Q=Q, R=R, constrain_sets=False, formulation=formulation, osqp=tight)
    F, G, Ea, H = (head.mod[k] for k in ("F", "G", "E_a", "H"))
    n, m = G.shape
    rng = np.random.default_rng(61)
    for _ in range(5):
        z0 = head.sample(rng) * 0.05
        a = head.a_preview(rng, N)
        t = rng.uniform(-2.0, 2.0, size=(N, m))
        # z_i = F^i z0 + sum_j F^(i-1-j) (G u_j + Ea a_j), i = 1..N, as rows of one least squares
        rows, rhs = [], []
        for i in range(1, N + 1):
            Mi = np.zeros((n, N * m))
            ci = np.linalg.matrix_power(F, i) @ z0
            for j in range(i):
                Fp = np.linalg.matrix_power(F, i - 1 - j)
                Mi[:, j * m : (j + 1) * m] = Fp @ G
                ci = ci + Fp @ Ea @ a[j]
            rows.append(np.sqrt(Q) * H @ Mi)
            rhs.append(-np.sqrt(Q) * H @ ci)
        rows.append(np.sqrt(R) * np.eye(N * m))
        rhs.append(np.sqrt(R) * t.reshape(-1))
        u_ls = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
        assert np.all(np.abs(u_ls) < 9.0)  # the input limits (10 A) stay inactive
        mpc.reset()
        r = mpc.step(z0, a, u_target=t)
        np.testing.assert_allclose(r.u_solver, u_ls[:m], atol=1e-5)
        np.testing.assert_allclose(r.u_plan.reshape(-1), u_ls, atol=1e-5)
        mpc.reset()
        r0 = mpc.step(z0, a)  # no target: a different optimum (the target is not ignored)
        assert np.max(np.abs(r0.u_plan.reshape(-1) - u_ls)) > 1e-2


def test_an_input_target_of_the_wrong_shape_is_refused_naming_it(head):
    mpc = head.mpc(N=5)
    z0 = np.zeros(head.n)
    a = np.zeros((5, head.p))
    with pytest.raises(InputError, match="u_target"):
        mpc.step(z0, a, u_target=np.zeros((4, head.m)))
    with pytest.raises(InputError, match="u_target"):
        mpc.step(z0, a, u_target=np.full((5, head.m), np.nan))
