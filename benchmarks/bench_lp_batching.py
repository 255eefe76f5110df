"""The LP batching of the set pipeline against the one-LP-per-call way it replaced, side by side.

Not a test: prints a table and writes ``benchmarks/results/bench_lp_batching.json``.

On the systems of a real scenario's beam (built from scratch in a temporary cache), in one
process, each pair computes the same numbers two ways and reports the time ratio and the
largest difference:

* ``h_W``: the support of the beam's residual set W in the directions of an inner-set
  iteration, from W's vertices enumerated once (now; the time includes the enumeration, as
  in the first call of an iteration) or one HiGHS LP per direction (before);
* ``block matrix``: the verifier's stacked LP matrix from index arithmetic (now) or
  ``scipy.sparse.block_diag`` (before);
* ``step-1 h_W``: the controller's step-1 rows' support values in one block-separable LP (now)
  or one ``linprog`` per row (before).

Usage: ``python benchmarks/bench_lp_batching.py [--scenario tests/data/yuan2019_circle_7seg.toml]``
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from invariant_sets import LinearSystem
from invariant_sets.verify import _repeat_block
from mpc_gantry.control.safety import support_function
from mpc_gantry.fileio import write_json_atomic
from mpc_gantry.sets import get_pair
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def _timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    """One call's time (it includes any once-off work, such as W's vertices) and its result."""
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def _per_row_support(W_A: np.ndarray, W_b: np.ndarray, C: np.ndarray) -> np.ndarray:
    """The step-1 support values as they were computed before: one linprog per row."""
    out = np.zeros(C.shape[0])
    for i, c in enumerate(C):
        if np.any(c):
            res = linprog(-c, A_ub=W_A, b_ub=W_b, bounds=[(None, None)] * W_A.shape[1],
                          method="highs")
            out[i] = -res.fun
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "tests/data/yuan2019_circle_7seg.toml"))
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    m = load_scenario_machine(sc)
    with tempfile.TemporaryDirectory() as tmp:
        pair, _ = get_pair(sc, m, Path(tmp))
    beam = pair.beam
    s = beam.problem.systems[0]
    rng = np.random.default_rng(0)
    # directions like an iteration's: the set's rows mapped through the dynamics, and random ones
    D = np.vstack([beam.A @ s.F, rng.normal(size=(2000, s.n))])
    rows: list[dict[str, Any]] = []

    # a fresh copy of the system, so that the time includes the enumeration of W's vertices
    fresh = LinearSystem(F=s.F, G=s.G, E_a=s.E_a, a_max=s.a_max, E_w=s.E_w, W_A=s.W_A,
                         W_b=s.W_b, U_A=s.U_A, U_b=s.U_b, Y_z=s.Y_z, Y_u=s.Y_u, Y_a=s.Y_a,
                         Y_b=s.Y_b)
    t_new, h_new = _timed(lambda: fresh.disturbance_tightening(D))
    t_old, h_old = _timed(lambda: s.W.support(D @ s.E_w))
    rows.append({"what": "h_W", "size": f"{D.shape[0]} directions, W {s.W_A.shape}",
                 "now_s": t_new, "before_s": t_old,
                 "max_rel_diff": float(np.max(np.abs(h_new - h_old)
                                              / np.maximum(1.0, np.abs(h_old))))})

    blk = np.hstack([beam.A @ s.G, np.ones((beam.A.shape[0], 1))])
    t_new, M_new = _timed(lambda: _repeat_block(blk, 400))
    t_old, M_old = _timed(lambda: sp.block_diag([sp.csr_matrix(blk)] * 400, format="csr"))
    rows.append({"what": "block matrix", "size": f"400 x {blk.shape}", "now_s": t_new,
                 "before_s": t_old, "max_rel_diff": float(abs(M_new - M_old).max())})

    C = beam.A @ s.E_w
    t_new, g_new = _timed(lambda: support_function(s.W_A, s.W_b, C))
    t_old, g_old = _timed(lambda: _per_row_support(s.W_A, s.W_b, C))
    rows.append({"what": "step-1 h_W", "size": f"{C.shape[0]} rows", "now_s": t_new,
                 "before_s": t_old, "max_rel_diff": float(np.max(
                     np.abs(g_new - g_old) / np.maximum(1.0, np.abs(g_old))))})

    print("what | size | now [ms] | before [ms] | speed-up | largest relative difference")
    for r in rows:
        r["speedup"] = r["before_s"] / r["now_s"]
        print(f"{r['what']} | {r['size']} | {r['now_s'] * 1e3:.2f} | {r['before_s'] * 1e3:.1f} | "
              f"{r['speedup']:.0f}x | {r['max_rel_diff']:.1e}")
    RESULTS.mkdir(parents=True, exist_ok=True)
    write_json_atomic(RESULTS / "bench_lp_batching.json", {
        "scenario": sc.name, "rows": rows, "machine": platform.node(),
        "python": platform.python_version()})


if __name__ == "__main__":
    main()
