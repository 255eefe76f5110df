"""Per-step cost of the per-axis bounded-error MPC, side by side in one process.

Not a test: prints a table and writes ``benchmarks/results/bench_mpc.json``.

What runs: the head (3 states, 1 input) and beam (5 states, 2 inputs, 3 models switched by the
head position) stand-in axes of :mod:`mpc_gantry.testing.standins` (real structure, verified sets)
in closed loop along a circle-like reference (a_x = -a_max cos, a_y = -a_max sin, 0.5 m/s,
5 m/s^2) under random disturbances in W. At every step the same state and preview are handed to

* OSQP direct (:class:`mpc_gantry.control.mpc.AxisMPC`, the controller actually applied;
  warm-started),
* the same QP in cvxpy solved by OSQP (warm start on) and by Clarabel,
* the same matrices solved by Clarabel directly
  (:class:`mpc_gantry.control.qp_comparison.ClarabelQP`),

and the OSQP configuration sweep (horizon N, which later rows are carried, warm-start mode, the
two segment-switching strategies) is run on the same sequences. Times are wall-clock
(perf_counter): "solve" around the solver call only, "step" around the whole ``AxisMPC.step``
(vector updates, solve, exact safety check/projection). Only ratios within one run mean anything
on a shared machine.

Usage: ``python benchmarks/bench_mpc.py [--steps 3000] [--quick] [--bank DIR [--bank-only]]``

``--bank DIR`` also replays closed-loop states of each axis on the certified models of a stored set
bank (``mpc-gantry sets build``; e.g. the cached Yuan circle bank under
``~/.cache/mpc-gantry/sets/``) with the Y section V weights, and reports, besides the times, how far
the applied OSQP input is from Clarabel's on the same QP.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from mpc_gantry.control.geometry import clip_polygon
from mpc_gantry.control.mpc import AxisMPC, PredictionModel
from mpc_gantry.control.qp_comparison import ClarabelQP, CvxpyAxisQP
from mpc_gantry.control.safety import MixedConstraints
from mpc_gantry.control.settings import MPCSettings, OSQPSettings
from mpc_gantry.fileio import write_atomic
from mpc_gantry.testing.standins import TS, Problem, beam_standin, head_standin

ROOT = Path(__file__).resolve().parents[1]

RESULTS = ROOT / "benchmarks" / "results"
XM_SEGMENTS = (-0.05, 0.0, 0.05)  # beam models [m]; the head position picks one
ME_D = 35.0 * 0.2  # head mass x offset d [kg m]: the known head torque is Me d x_ddot


def circle_reference(steps: int, v: float = 0.5, a_max: float = 5.0):
    """Reference accelerations [m/s^2] of a circle at speed v [m/s] (Euler reference model),
    clipped so that |v_ref| <= 500 mm/s stays true (the generator's job)."""
    w = a_max / v
    t = TS * np.arange(steps)
    ax = -a_max * np.cos(w * t)
    ay = -a_max * np.sin(w * t)
    vx, vy = 0.0, v * 1e3
    for k in range(steps):
        ax[k] = np.clip(ax[k], (-500 - vx) / (TS * 1e3), (500 - vx) / (TS * 1e3))
        ay[k] = np.clip(ay[k], (-500 - vy) / (TS * 1e3), (500 - vy) / (TS * 1e3))
        vx += ax[k] * TS * 1e3
        vy += ay[k] * TS * 1e3
    x_m = 0.05 * np.sin(w * t)  # head position [m], selects the beam segment
    return ax, ay, x_m


def segment_of(x_m: float) -> int:
    edges = np.array([-0.025, 0.025])
    return int(np.searchsorted(edges, x_m))


def stats(x: list[float]) -> dict:
    a = np.asarray(x, dtype=float)
    return {
        "median_us": float(np.median(a) * 1e6),
        "p99_us": float(np.percentile(a, 99) * 1e6),
        "max_us": float(np.max(a) * 1e6),
    }


def it_stats(x: list[int]) -> dict:
    a = np.asarray(x)
    return {"it_median": float(np.median(a)), "it_p99": float(np.percentile(a, 99)),
            "it_max": int(np.max(a))}  # fmt: skip


def run_sequence(
    head: Problem, beam: Problem, beam_models, steps: int, seed: int, N: int, weights: dict
):
    """Closed loop with the default controllers: returns the visited states and previews."""
    ax, ay, x_m = circle_reference(steps + N + 1)
    mx = head.mpc(N=N, **weights)
    my = AxisMPC(beam_models, (beam.A, beam.b), beam.C, beam.U, MPCSettings(N=N, **weights))
    rng = np.random.default_rng(seed)
    zx, zy = np.zeros(3), np.zeros(5)
    zy[2] = zy[4] = 500.0  # on the reference: y_dot = v_ref = 0.5 m/s
    seq = []
    F, G = head.mod["F"], head.mod["G"]
    acc_per_A = 60.0 / 35.0
    for k in range(steps):
        px = ax[k : k + N, None]
        rx = mx.step(zx, px)
        # Known head torque on the beam: Me d x_ddot, from the head plan (held past it).
        xdd = acc_per_A * rx.u_plan[:, 0] if np.all(np.isfinite(rx.u_plan)) else np.zeros(N)
        xdd[0] = acc_per_A * rx.u[0] - (60.0 / 35.0) * zx[1] * 1e-3
        tau = np.clip(ME_D * xdd, -100.0, 100.0)
        py = np.column_stack([ay[k : k + N], tau])
        seg = segment_of(x_m[k])
        ry = my.step(zy, py, segment=seg)
        seq.append((zx.copy(), px.copy(), zy.copy(), py.copy(), seg))
        wx = rng.uniform(-2, 2, size=1)
        wy = rng.uniform(-1, 1, size=2) * beam.mod["w_max"]
        zx = F @ zx + G @ rx.u + head.mod["E_a"] @ px[0] + head.mod["E_w"] @ wx
        mod_y = beam_models[seg]
        zy = mod_y.F @ zy + mod_y.G @ ry.u + mod_y.E_a @ py[0] + mod_y.E_w @ wy
    return seq


def bench_osqp(pb_or_models, P, C, U, seq_axis, settings: MPCSettings) -> dict:
    mpc = AxisMPC(pb_or_models, P, C, U, settings)
    solve, step, its = [], [], []
    corr = rec = fb = 0
    for z, a, s in seq_axis:
        t0 = time.perf_counter()
        r = mpc.step(z, a, segment=s)
        step.append(time.perf_counter() - t0)
        solve.append(r.solve_time_s)
        its.append(r.iterations)
        corr += r.corrected
        rec += r.recovery
        fb += r.fallback
    out = {"solve": stats(solve), "step": stats(step), **it_stats(its)}
    out.update(corrected=corr, recovery=rec, fallback=fb, steps=len(seq_axis))
    return out, np.asarray(solve), np.asarray(step)


def bench_others(mpc: AxisMPC, seq_axis, every: int) -> dict:
    """cvxpy (OSQP, Clarabel) and direct Clarabel on the same states (single-model axes)."""
    # One cvxpy problem per solver: switching the solver of one problem recompiles it each time.
    cv = CvxpyAxisQP(mpc)
    cv_cl = CvxpyAxisQP(mpc)
    cl = ClarabelQP(mpc)
    res: dict[str, dict] = {}
    times: dict[str, list[float]] = {"cvxpy+OSQP": [], "cvxpy+Clarabel": [], "Clarabel direct": []}
    inner: dict[str, list[float]] = {"cvxpy+OSQP": [], "cvxpy+Clarabel": []}
    its_cl: list[int] = []
    for j, (z, a, _s) in enumerate(seq_axis):
        if j % every:
            continue
        _, _, dt = cv.solve(z, a, solver="OSQP", warm_start=True, eps_abs=1e-4, eps_rel=1e-4)
        times["cvxpy+OSQP"].append(dt)
        inner["cvxpy+OSQP"].append(cv.problem.solver_stats.solve_time or np.nan)
        _, _, dt = cv_cl.solve(z, a, solver="CLARABEL")
        times["cvxpy+Clarabel"].append(dt)
        inner["cvxpy+Clarabel"].append(cv_cl.problem.solver_stats.solve_time or np.nan)
        _, _, dt, it = cl.solve(z, a)
        times["Clarabel direct"].append(dt)
        its_cl.append(it)
    for k, v in times.items():
        res[k] = {"solve": stats(v), "samples": len(v)}
        if k in inner:
            res[k]["solver_reported"] = stats(inner[k])
    res["Clarabel direct"].update(it_stats(its_cl))
    return res


def atomic_write_json(path: Path, data: dict) -> None:
    write_atomic(path, json.dumps(data, indent=2))


class CondensedDAQP:
    """The same QP condensed onto the inputs (states eliminated) and solved by DAQP (dense dual
    active set). Only for ``later_rows="none"`` and no Rd: then the decision variables are
    u_0..u_{N-1}, the input box becomes simple bounds, and the step-1 rows act on u_0 only."""

    def __init__(self, mpc: AxisMPC, segment: int = 0):
        import daqp

        st = mpc.settings
        if st.later_rows != "none" or mpc.Rd is not None or mpc._U_box is None:
            raise ValueError("CondensedDAQP: needs later_rows='none', Rd=None and a box U")
        self.daqp = daqp
        seg = mpc.segment(segment)
        n, m, p, N = mpc.n, mpc.m, mpc.p, mpc.N
        F, G, Ea = seg.F, seg.G, seg.E_a
        Hq = seg.H.T @ mpc.Q @ seg.H
        Fp = [np.linalg.matrix_power(F, i) for i in range(N + 1)]
        Sx = np.vstack([Fp[i] for i in range(1, N + 1)])
        Su = np.zeros((N * n, N * m))
        Sa = np.zeros((N * n, N * p))
        for i in range(1, N + 1):
            for j in range(i):
                Su[(i - 1) * n : i * n, j * m : (j + 1) * m] = Fp[i - 1 - j] @ G
                Sa[(i - 1) * n : i * n, j * p : (j + 1) * p] = Fp[i - 1 - j] @ Ea
        Qb = np.kron(np.eye(N), Hq)
        self.H = 2.0 * (Su.T @ Qb @ Su + np.kron(np.eye(N), mpc.R))
        self.fx = 2.0 * Su.T @ Qb @ Sx
        self.fa = 2.0 * Su.T @ Qb @ Sa
        lo, hi = mpc._U_box
        self.lb = np.tile(lo, N)
        self.ub = np.tile(hi, N)
        rows = [seg.A_n @ G]
        self.rz = [seg.A_n @ F]
        self.ra = [seg.A_n @ Ea]
        self.r0 = [seg.b1 - st.qp_backoff]
        if seg.Y_full is not None:
            rows.append(seg.Y_full[:, n : n + m])
            self.rz.append(seg.Y_full[:, :n])
            self.ra.append(seg.Y_full[:, n + m :])
            self.r0.append(seg.Y_b)
        k = sum(r.shape[0] for r in rows)
        self.A = np.zeros((k, N * m))
        self.A[:, :m] = np.vstack(rows)
        self.rz = np.vstack(self.rz)
        self.ra = np.vstack(self.ra)
        self.r0 = np.concatenate(self.r0)
        self.N, self.m, self.p = N, m, p
        self.x_prev = None

    def solve(self, z0: np.ndarray, a: np.ndarray):
        a = np.asarray(a, float).reshape(self.N, self.p)
        f = self.fx @ z0 + self.fa @ a.reshape(-1)
        bu = np.concatenate([self.ub, self.r0 - self.rz @ z0 - self.ra @ a[0]])
        bl = np.concatenate([self.lb, np.full(self.A.shape[0], -1e30)])
        t0 = time.perf_counter()
        x, _fval, flag, info = self.daqp.solve(self.H, f, self.A, bu, bl)
        dt = time.perf_counter() - t0
        return np.asarray(x), int(flag), dt, int(info["iterations"])


def bench_daqp(mpc: AxisMPC, seq_axis, ref: ClarabelQP | None) -> dict | None:
    try:
        solver = CondensedDAQP(mpc)
    except ImportError:
        return None
    times, its, dev, bad = [], [], [], 0
    for j, (z, a, _s) in enumerate(seq_axis):
        x, flag, dt, it = solver.solve(z, a)
        times.append(dt)
        its.append(it)
        bad += flag != 1
        if ref is not None and j % 50 == 0:
            xr = ref.solve(z, a)[0]
            dev.append(float(np.max(np.abs(x[: mpc.m] - xr[: mpc.m]))))
    out = {"solve": stats(times), **it_stats(its), "not_optimal": bad, "samples": len(times)}
    if dev:
        out["max_abs_du0_vs_clarabel_A"] = max(dev)
    return out


# ---------------------------------------------------------------------------------------------
# A stored certificate bank (docs/theory.md §9): the real sets of a shipped scenario
# ---------------------------------------------------------------------------------------------


def load_bank(directory: Path) -> dict:
    """Head and beam certificates of a bank written by ``mpc-gantry sets build``."""
    man = json.loads((directory / "manifest.json").read_text())
    axes: dict[str, list] = {"x": [], "y": []}
    for entry in man["sets"]:
        d = np.load(directory / entry["file"], allow_pickle=False)
        meta = entry["metadata"]
        arr = {k: np.asarray(d[k], float) for k in d.files if k != "metadata"}
        arr["interval"] = meta.get("segment_interval_m")
        axes[meta["axis"]].append(arr)
    axes["y"].sort(key=lambda a: a["interval"][0] if a["interval"] else 0.0)
    for ax in axes.values():
        for a in ax:
            # Vertices of W (2-D or small): for drawing disturbances at the worst case.
            q = a["W_A"].shape[1]
            if q == 2:
                box = np.array([[-1e6, -1e6], [1e6, -1e6], [1e6, 1e6], [-1e6, 1e6]])
                a["W_V"] = clip_polygon(box, a["W_A"], a["W_b"])
            else:
                import cdd

                M = np.hstack([a["W_b"][:, None], -a["W_A"]])
                mat = cdd.matrix_from_array(M.tolist(), rep_type=cdd.RepType.INEQUALITY)
                g = np.array(cdd.copy_generators(cdd.polyhedron_from_matrix(mat)).array)
                a["W_V"] = g[:, 1:]
    return axes


def bank_axis_mpc(certs: list, N: int, Q: float, R: float) -> AxisMPC:
    models = [
        PredictionModel(F=c["F"], G=c["G"], E_a=c["E_a"], E_w=c["E_w"], W_A=c["W_A"], W_b=c["W_b"],
                  H=np.eye(1, c["F"].shape[0]))
        for c in certs
    ]  # fmt: skip
    c0 = certs[0]
    Y = None
    if c0["Y_b"].size:
        Y = [MixedConstraints(c["Y_z"], c["Y_u"], c["Y_a"], c["Y_b"]) for c in certs]
    P = [(c["A"], c["b"]) for c in certs] if len(certs) > 1 else (c0["A"], c0["b"])
    return AxisMPC(models, P, (c0["C_A"], c0["C_b"]), (c0["U_A"], c0["U_b"]),
                   MPCSettings(N=N, Q=Q, R=R), Y=Y)  # fmt: skip


def bank_sequence(certs: list, steps: int, N: int, seed: int, Q: float, R: float, known):
    """Closed loop of one axis on its own certified models; known inputs from ``known(k)``
    (shape (p,)), scaled back towards 0 where needed so that the reference stays in C."""
    rng = np.random.default_rng(seed)
    mpc = bank_axis_mpc(certs, N, Q, R)
    n = certs[0]["F"].shape[0]
    z = np.zeros(n)
    seq = []
    S = len(certs)
    for k in range(steps):
        s = int((k // 200) % S) if S > 1 else 0  # the head sweeps the segments
        c = certs[s]
        prev = np.array([known(k + i) for i in range(N)])
        zc = z.copy()
        for i in range(N):  # keep C along the preview (the generator's job)
            lam = 1.0
            while np.any(c["C_A"] @ (c["F"] @ zc + c["E_a"] @ (lam * prev[i])) > c["C_b"]):
                lam *= 0.5
                if lam < 1e-6:
                    lam = 0.0
                    break
            prev[i] *= lam
            zc = c["F"] @ zc + c["E_a"] @ prev[i]
        seq.append((z.copy(), prev.copy(), s))
        r = mpc.step(z, prev, segment=s)
        V = c["W_V"]
        w = V[rng.integers(V.shape[0])] if rng.random() < 0.7 else rng.dirichlet(
            np.ones(V.shape[0])) @ V  # fmt: skip
        z = c["F"] @ z + c["G"] @ r.u + c["E_a"] @ prev[0] + c["E_w"] @ w
    return seq


def run_bank(directory: Path, steps: int, seed: int, table: list, results: dict) -> None:
    certs = load_bank(directory)
    # Y section V weights in scaled units: Q = 1e5 1/m^2 = 1e-7 1/um^2, R = 0.02 1/A^2.
    Q, R, N = 1e-7, 0.02, 10
    ax_max = float(certs["x"][0]["a_max"][0])
    ay_max = float(certs["y"][0]["a_max"][0])
    f_max = float(certs["y"][0]["a_max"][1])
    om = 10.0  # rad/s: 0.5 m/s on a 0.05 m circle
    known_x = lambda k: np.array([-ax_max * np.cos(om * TS * k)])  # noqa: E731
    known_y = lambda k: np.array([-ay_max * np.sin(om * TS * k),  # noqa: E731
                                  0.5 * f_max * np.sin(3 * om * TS * k)])  # fmt: skip
    info = {"dir": str(directory), "head_facets": int(certs["x"][0]["A"].shape[0]),
            "beam_facets": int(certs["y"][0]["A"].shape[0]), "beam_models": len(certs["y"]),
            "Q": Q, "R": R, "N": N}  # fmt: skip
    print(f"bank {directory.name}: head {info['head_facets']} facets, beam "
          f"{info['beam_facets']} facets x {info['beam_models']} models")  # fmt: skip
    seq_x = bank_sequence(certs["x"], steps, N, seed, Q, R, known_x)
    seq_y = bank_sequence(certs["y"], steps, N, seed + 1, Q, R, known_y)
    out = {"meta": info, "osqp": []}
    base_x, base_y = bank_axis_mpc(certs["x"], N, Q, R), bank_axis_mpc(certs["y"], N, Q, R)
    eps3 = OSQPSettings(eps_abs=1e-3, eps_rel=1e-3)
    configs = (
        dict(), dict(later_mixed=True), dict(qp_backoff=1e-2), dict(later_rows="all"),
        dict(switching="update"), dict(osqp=eps3), dict(osqp=eps3, qp_backoff=1e-2),
        dict(formulation="condensed"), dict(formulation="condensed", qp_backoff=1e-2),
    )  # fmt: skip
    for cfg in configs:
        st = MPCSettings(N=N, Q=Q, R=R, **cfg)
        mx, my = _rebuild(base_x, certs["x"], st), _rebuild(base_y, certs["y"], st)
        refs_x = {s: ClarabelQP(mx, s) for s in range(mx.n_models)}
        refs_y = {s: ClarabelQP(my, s) for s in range(my.n_models)}
        rx, sx, tx = _bench_mpc_obj(mx, seq_x, refs_x)
        ry, sy, ty = _bench_mpc_obj(my, seq_y, refs_y)
        both = {"solve": stats(list(sx + sy)), "step": stats(list(tx + ty))}
        label = ", ".join(
            f"{k}={v.eps_abs if k == 'osqp' else v}".replace("osqp=", "eps=")
            for k, v in cfg.items()
        ) or "defaults"  # fmt: skip
        out["osqp"].append({"config": label, "head": rx, "beam": ry, "both": both})
        name = f"[bank] OSQP N={N} {label}"
        table += [_row(name, "head", rx), _row(name, "beam", ry), _row(name, "both", both)]
    # The same QPs (one per segment) condensed on DAQP, and Clarabel direct, on the same states.
    for ax, base, sq in (("head", base_x, seq_x), ("beam", base_y, seq_y)):
        try:
            dq = {s: CondensedDAQP(base, s) for s in range(base.n_models)}
        except ImportError:
            dq = None
        cl = {s: ClarabelQP(base, s) for s in range(base.n_models)}
        t_dq, t_cl, it_dq, dev = [], [], [], []
        for j, (z, a, s) in enumerate(sq):
            if dq is not None:
                x, flag, dt, it = dq[s].solve(z, a)
                t_dq.append(dt)
                it_dq.append(it)
            if j % 10 == 0:
                xr, _st, dt2, _it = cl[s].solve(z, a)
                t_cl.append(dt2)
                if dq is not None:
                    dev.append(float(np.max(np.abs(x[: base.m] - xr[: base.m]))))
        r_cl = {"solve": stats(t_cl), "samples": len(t_cl)}
        out[f"Clarabel direct/{ax}"] = r_cl
        table.append(_row(f"[bank] Clarabel direct N={N}", ax, r_cl))
        if dq is not None:
            r_dq = {"solve": stats(t_dq), **it_stats(it_dq), "max_abs_du0_vs_clarabel_A": max(dev)}
            out[f"DAQP condensed/{ax}"] = r_dq
            table.append(_row(f"[bank] DAQP condensed N={N}", ax, r_dq))
    print("[bank] accuracy of the applied solver input vs Clarabel on the same QP [A]:")
    for e in out["osqp"]:
        dx = e["head"].get("max_abs_du0_vs_clarabel_A", np.nan)
        dy = e["beam"].get("max_abs_du0_vs_clarabel_A", np.nan)
        print(f"  {e['config']:40s} head max {dx:.2e}  beam max {dy:.2e}  "
              f"fallbacks {e['head']['fallback']}/{e['beam']['fallback']}")  # fmt: skip
    results["bank"] = out


def _rebuild(mpc: AxisMPC, certs: list, st: MPCSettings) -> AxisMPC:
    models = list(mpc.models)
    c0 = certs[0]
    Y = None
    if c0["Y_b"].size:
        Y = [MixedConstraints(c["Y_z"], c["Y_u"], c["Y_a"], c["Y_b"]) for c in certs]
    P = [(c["A"], c["b"]) for c in certs] if len(certs) > 1 else (c0["A"], c0["b"])
    return AxisMPC(models, P, mpc.C, (mpc.U_A, mpc.U_b), st, Y=Y)


def _bench_mpc_obj(mpc: AxisMPC, seq_axis, refs: dict | None = None):
    """Replay the states through ``mpc``; with ``refs`` (segment -> ClarabelQP of the same QP,
    built with the same settings) also the largest |u_solver - u_Clarabel| on every 10th step."""
    solve, step, its, dev = [], [], [], []
    corr = rec = fb = 0
    for j, (z, a, s) in enumerate(seq_axis):
        u_prev = mpc._u_prev.copy()
        t0 = time.perf_counter()
        r = mpc.step(z, a, segment=s)
        step.append(time.perf_counter() - t0)
        if refs is not None and j % 10 == 0 and not r.fallback:
            xr = refs[s].solve(z, a, u_prev=u_prev)[0]
            dev.append(float(np.max(np.abs(r.u_solver - xr[: mpc.m]))))
        solve.append(r.solve_time_s)
        its.append(r.iterations)
        corr += r.corrected
        rec += r.recovery
        fb += r.fallback
    out = {"solve": stats(solve), "step": stats(step), **it_stats(its)}
    out.update(corrected=corr, recovery=rec, fallback=fb, steps=len(seq_axis))
    if dev:
        out["max_abs_du0_vs_clarabel_A"] = max(dev)
        out["median_abs_du0_vs_clarabel_A"] = float(np.median(dev))
    return out, np.asarray(solve), np.asarray(step)


REGIMES = {
    # Error a few um, far inside the sets: constraints inactive.
    "tracking": dict(Q=1.0, R=0.1),
    # Q/R of the order of Y section V's (1e5 1/m^2 and 0.02 1/A^2, i.e. 1e-7 1/um^2 and 0.02):
    # the error drifts to the facets, the step-1 rows are active.
    "boundary": dict(Q=1e-6, R=1.0),
}


def _row(name: str, ax: str, r: dict) -> tuple:
    step = r.get("step", {})
    return (name, ax, r["solve"]["median_us"], r["solve"]["p99_us"], r["solve"]["max_us"],
            step.get("median_us", np.nan), step.get("p99_us", np.nan),
            r.get("it_median", np.nan), r.get("it_max", np.nan), r.get("corrected", ""),
            r.get("recovery", ""))  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="fewer configurations")
    ap.add_argument("--every", type=int, default=10, help="cvxpy/Clarabel on every k-th step")
    ap.add_argument("--bank", type=Path, default=None,
                    help="also run on a stored certificate bank (DIR with manifest.json)")
    ap.add_argument("--bank-only", action="store_true", help="only the --bank run")
    args = ap.parse_args(argv)
    if args.bank_only and args.bank is None:
        ap.error("--bank-only needs --bank DIR")

    t_setup = time.perf_counter()
    head = Problem(head_standin())
    beam = Problem(beam_standin(0.0))
    mods = [beam_standin(x) for x in XM_SEGMENTS]
    beam_models = [
        PredictionModel(F=m["F"], G=m["G"], E_a=m["E_a"], E_w=m["E_w"], W_A=m["W_A"], W_b=m["W_b"],
                  H=m["H"])
        for m in mods
    ]  # fmt: skip
    t_setup = time.perf_counter() - t_setup
    print(f"stand-ins: head {head.A.shape[0]} facets, beam {beam.A.shape[0]} facets "
          f"(built and verified in {t_setup:.1f} s); load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores")  # fmt: skip

    horizons = (10,) if args.quick else (10, 15, 20)
    results: dict = {
        "meta": {
            "python": platform.python_version(),
            "machine": platform.machine(),
            "cpu_count": os.cpu_count(),
            "load_average_start": os.getloadavg()[0],
            "steps": args.steps,
            "Ts_s": TS,
            "head_facets": int(head.A.shape[0]),
            "beam_facets": int(beam.A.shape[0]),
            "beam_models": len(beam_models),
            "regimes": REGIMES,
        },
        "osqp": [],
        "others": {},
    }
    table: list[tuple] = []
    if args.bank is not None:
        run_bank(args.bank, args.steps, args.seed, table, results)
    for regime, w in (REGIMES.items() if not args.bank_only else ()):
        for N in horizons:
            seq = run_sequence(head, beam, beam_models, args.steps, args.seed, N, w)
            seq_x = [(zx, px, 0) for zx, px, _, _, _ in seq]
            seq_y = [(zy, py, s) for _, _, zy, py, s in seq]
            configs = [dict(later_rows=r) for r in ("none", "all")]
            if N == horizons[0]:
                configs += [
                    dict(later_rows="none", warm_start="previous"),
                    dict(later_rows="none", warm_start="none"),
                    dict(later_rows="none", switching="update"),
                    dict(later_rows="none", osqp_bindings="wrapper"),
                    dict(later_rows="none", osqp=OSQPSettings(eps_abs=1e-3, eps_rel=1e-3)),
                    dict(later_rows="none", formulation="condensed"),
                ]
            for cfg in configs:
                st = MPCSettings(N=N, **w, **cfg)
                rx, sx, tx = bench_osqp(head.model, (head.A, head.b), head.C, head.U, seq_x, st)
                ry, sy, ty = bench_osqp(beam_models, (beam.A, beam.b), beam.C, beam.U, seq_y, st)
                # Both axes of one control step, as they run one after the other.
                both = {"solve": stats(list(sx + sy)), "step": stats(list(tx + ty))}
                label = ", ".join(
                    f"{k}={v.eps_abs if k == 'osqp' else v}".replace("osqp=", "eps=")
                    for k, v in cfg.items()
                )
                results["osqp"].append({"regime": regime, "N": N, "config": label,
                                        "head": rx, "beam": ry, "both": both})  # fmt: skip
                name = f"[{regime}] OSQP N={N} {label}"
                table += [_row(name, "head", rx), _row(name, "beam", ry), _row(name, "both", both)]
            if N == horizons[0]:
                for ax, pb, sq in (("head", head, seq_x), ("beam", beam, seq_y)):
                    mpc = pb.mpc(N=N, **w)
                    sq1 = [(z, a, 0) for z, a, _ in sq]  # the comparison builds are single-model
                    oth = bench_others(mpc, sq1, args.every)
                    dq = bench_daqp(mpc, sq1, ClarabelQP(mpc))
                    if dq is not None:
                        oth["DAQP condensed"] = dq
                    results["others"][f"{regime}/{ax}"] = oth
                    for nm, r in oth.items():
                        table.append(_row(f"[{regime}] {nm} N={N} later_rows=none", ax, r))

    hdr = (f"{'configuration':62s} {'axis':5s} {'solve med':>9s} {'p99':>8s} {'max':>8s} "
           f"{'step med':>9s} {'p99':>8s} {'it med':>6s} {'it max':>6s} {'corr':>5s} "
           f"{'rec':>4s}")  # fmt: skip
    print(hdr)
    print("-" * len(hdr))
    for row in table:
        name, ax, m, p, mx, sm, sp, im, ix, c, rc = row
        print(f"{name:62s} {ax:5s} {m:9.1f} {p:8.1f} {mx:8.1f} {sm:9.1f} {sp:8.1f} "
              f"{im:6.0f} {ix:6.0f} {c!s:>5s} {rc!s:>4s}")  # fmt: skip
    print("(times in microseconds; 'solve' = solver call only, 'step' = whole AxisMPC.step;")
    print(" p99/max on a shared machine are dominated by descheduling: compare within a run)")
    results["meta"]["load_average_end"] = os.getloadavg()[0]
    out = RESULTS / "bench_mpc.json"
    atomic_write_json(out, results)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
