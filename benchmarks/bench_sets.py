"""Benchmark of the RCI set algorithms on the stand-in head (3 states) and beam (5 states) problems.

Runs, in one process and side by side: (a) ``max_rci`` (outside-in), (b) ``rpi_inner``
(closed-loop RPI), (c) ``grow_rci`` (inside-out from (b); exact and with a fixed template), and a
plain projection-based outside-in iteration without the shortcuts (one projection per known-input
vertex, no pruning relative to C ∩ P during the projection, no simplification relative to C),
each with a wall-time cap. Every returned set that claims RCI is checked by the independent
verifier. Prints a table and writes JSON to ``benchmarks/results/bench_sets.json``.

Usage: ``python benchmarks/bench_sets.py [--cap SECONDS] [--repeat N]``
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from invariant_sets import (
    Polytope,
    grow_rci,
    max_rci,
    rpi_inner,
    verify_rci,
)
from invariant_sets.polytope import DeadlineExceeded
from invariant_sets.tolerances import CERT_MARGIN, REDUNDANCY_TOL
from mpc_gantry.testing.standins import beam_axis, beam_gains, head_axis, head_gains

ROOT = Path(__file__).resolve().parents[1]


def _problems():
    hs, hS, hC = head_axis()
    bs, bS, bC = beam_axis()
    return {
        "head (n=3, m=1)": (hs, hS, hC, *head_gains(hs)),
        "beam (n=5, m=2)": (bs, bS, bC, *beam_gains(bs)),
    }


def _plain_pre(sys, P: Polytope, margin: float, deadline: float) -> Polytope:
    """Pre_box without shortcuts: a separate (z, u) projection per a-vertex, no context."""
    n, m = sys.n, sys.m
    A, b = P.A, P.b - margin
    h = sys.disturbance_tightening(A)
    rows = []
    for a in sys.a_vertices():
        Ea = sys.E_a @ a if sys.p else np.zeros(n)
        lifted = Polytope(
            np.vstack([np.hstack([A @ sys.F, A @ sys.G]),
                       np.hstack([np.zeros((sys.U_A.shape[0], n)), sys.U_A])]),
            np.concatenate([b - h - A @ Ea, sys.U_b]), n=n + m,
        )
        rows.append(lifted.project(list(range(n)), deadline=deadline))
    out = rows[0]
    for r in rows[1:]:
        out = out.intersect(r)
    return out.minimal()


def plain_iteration(sys, S: Polytope, C: Polytope, cap_s: float, max_iter: int = 200) -> dict:
    t0 = time.perf_counter()
    deadline = t0 + cap_s
    P = S.minimal()
    facets = [P.n_facets]
    status = "cap_reached"
    it = 0
    try:
        while it < max_iter:
            it += 1
            Q = _plain_pre(sys, P, CERT_MARGIN, deadline)
            ctx = P.intersect(C)
            if Q.n_facets == 0 or np.all(ctx.support(Q.A) <= Q.b + REDUNDANCY_TOL):
                status = "converged"
                break
            P = P.intersect(Q).minimal()
            facets.append(P.n_facets)
            if time.perf_counter() > deadline:
                break
    except DeadlineExceeded:
        pass
    return {"status": status, "iterations": it, "facets": facets, "P": P,
            "wall_time_s": time.perf_counter() - t0}


def _verify(P: Polytope, C: Polytope, sys, S: Polytope) -> dict:
    t = time.perf_counter()
    v = verify_rci(P.A, P.b, sys, C_A=C.A, C_b=C.b, S_A=S.A, S_b=S.b)
    return {"passed": v.passed, "worst_margin": v.worst_margin, "n_vertices": v.n_vertices,
            "n_lps": v.n_lps, "time_s": time.perf_counter() - t, "message": v.message}


def run(cap_s: float, repeat: int) -> list[dict]:
    rows = []
    for name, (model, S, C, K, K_a) in _problems().items():
        for _ in range(repeat):
            b = rpi_inner(model, S, C, K=K, K_a=K_a, time_budget_s=cap_s)
            rows.append(_row(name, "(b) rpi_inner", b.status, b.iterations, b.facets,
                             b.wall_time_s, b.P, C, model, S, b.rci))
            c = grow_rci(model, S, b, max_iter=50, time_budget_s=cap_s) if b.rci else None
            if c is not None:
                rows.append(_row(name, "(c) grow_rci from (b)", c.status, c.iterations,
                                 c.facets, c.wall_time_s, c.P, C, model, S, c.rci))
            ct = (grow_rci(model, S, b, max_iter=50, time_budget_s=cap_s, template=True)
                  if b.rci else None)
            if ct is not None:
                rows.append(_row(name, "(c') grow_rci template", ct.status, ct.iterations,
                                 ct.facets, ct.wall_time_s, ct.P, C, model, S, ct.rci))
            a = max_rci(model, S, C, time_budget_s=cap_s)
            rows.append(_row(name, "(a) max_rci", a.status, a.iterations, a.facets,
                             a.wall_time_s, a.P, C, model, S, a.rci))
            pl = plain_iteration(model, S, C, cap_s)
            rows.append(_row(name, "plain projection iteration", pl["status"],
                             pl["iterations"], pl["facets"], pl["wall_time_s"], pl["P"], C,
                             model, S, pl["status"] == "converged"))
            print(f"done: {name}", flush=True)
    return rows


def _row(problem, algo, status, iters, facets, wall, P, C, sys, S, claims_rci) -> dict:
    ver = _verify(P, C, sys, S) if claims_rci else None
    return {"problem": problem, "algorithm": algo, "status": status, "iterations": int(iters),
            "facets_per_iteration": [int(f) for f in facets], "final_facets": int(facets[-1]),
            "wall_time_s": float(wall), "verification": ver}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cap", type=float, default=60.0, help="wall-time cap per run, seconds")
    ap.add_argument("--repeat", type=int, default=1, help="repetitions per algorithm")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    rows = run(args.cap, args.repeat)
    hdr = f"{'problem':<16} {'algorithm':<28} {'status':<12} {'iter':>5} {'facets':>7} " \
          f"{'time s':>8} {'verified':>9} {'margin':>9} {'verify s':>8}"
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        v = r["verification"]
        ok = "-" if v is None else ("yes" if v["passed"] else "NO")
        margin = "-" if v is None else f"{v['worst_margin']:.2e}"
        vt = "-" if v is None else f"{v['time_s']:.2f}"
        print(f"{r['problem']:<16} {r['algorithm']:<28} {r['status']:<12} {r['iterations']:>5} "
              f"{r['final_facets']:>7} {r['wall_time_s']:>8.2f} {ok:>9} {margin:>9} {vt:>8}")
    args.out.mkdir(parents=True, exist_ok=True)
    payload = {"benchmark": "bench_sets", "cap_s": args.cap, "repeat": args.repeat,
               "python": platform.python_version(), "machine": platform.machine(),
               "created_unix": time.time(), "rows": rows}
    target = args.out / "bench_sets.json"
    from mpc_gantry.fileio import write_atomic

    write_atomic(target, json.dumps(payload, indent=2, default=float))
    print(f"\nwrote {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
