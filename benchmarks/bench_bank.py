"""Cost of building a set bank, sequentially and over two joblib workers, side by side in one run.

Not a test: prints a table and writes ``benchmarks/results/bench_bank.json``.

Each case computes and verifies a scenario's set pair from scratch (no cache), once with
``n_jobs=1`` and once with ``n_jobs=2``, and stores nothing:

* ``garcia_ballbar`` at its 0.1 mm: the ETEL ballbar bank (one common beam set; workers unused);
* ``garcia_ballbar`` at 0.075 mm: near its smallest certifiable tolerance (0.0738 mm on final main
  of session 5; the 0.05 mm case of before no longer certifies since the intra-sample terms of
  theory §4.4 empty its head set there);
* ``garcia_diagonal`` at its 0.1 mm: per-segment sets over ±0.21 m.

For per-segment sets it reports the construction and the check (every segment and every ordered
hand-over) separately, and the cost per segment. The per-segment arrays of the two runs are
compared bit for bit. Only ratios within one run mean anything on a shared machine.

Usage: ``python benchmarks/bench_bank.py``
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from mpc_gantry.fileio import write_atomic
from mpc_gantry.sets import compute_pair
from mpc_gantry.workflows.certification import replace_tolerance
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
CASES = (("garcia_ballbar", None), ("garcia_ballbar", 7.5e-5), ("garcia_diagonal", None))


def _one(name: str, eps_c: float | None, n_jobs: int) -> tuple[dict[str, Any], Any]:
    sc = load_scenario(name)
    if eps_c is not None:
        sc = replace_tolerance(sc, eps_c)
    m = load_scenario_machine(sc)
    t0 = time.perf_counter()
    pair = compute_pair(sc, m, n_jobs=n_jobs)
    wall = time.perf_counter() - t0
    b = pair.beam
    seg = b.segments is not None
    n = len(b.problem.models)
    rec: dict[str, Any] = {
        "scenario": name, "eps_c_m": sc.tolerance.eps_c, "n_jobs": n_jobs,
        "segments": n, "beam_kind": "per-segment" if seg else "common",
        "pair_s": wall, "head_s": pair.head.wall_time_s, "beam_s": b.wall_time_s,
        "beam_verification_s": float(b.verification.get("wall_time_s", float("nan"))),
        "certified_euclidean_m": pair.bounds.euclidean, "certified_lemma1_m": pair.bounds.lemma1,
    }
    if seg:
        ver_s = rec["beam_verification_s"]
        rec["beam_construction_s"] = b.wall_time_s - ver_s
        rec["per_segment_s"] = b.wall_time_s / n
        rec["ordered_pairs"] = len(b.verification["pairs"])
    return rec, b


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="workers of the parallel run")
    args = ap.parse_args()
    rows = []
    for name, eps in CASES:
        seq, b1 = _one(name, eps, 1)
        par, b2 = _one(name, eps, args.jobs)
        same = None
        if b1.segments is not None:
            same = all(np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1])
                       for x, y in zip(b1.segments, b2.segments, strict=True))
        rows.append({"sequential": seq, "parallel": par, "identical_sets": same,
                     "speedup_pair": seq["pair_s"] / par["pair_s"]})
        print(f"{name:16s} eps_c {seq['eps_c_m'] * 1e3:.3g} mm  {seq['beam_kind']:11s} "
              f"pair {seq['pair_s']:6.1f} s (1 worker) {par['pair_s']:6.1f} s "
              f"({args.jobs} workers)  beam {seq['beam_s']:5.1f} / {par['beam_s']:5.1f} s"
              + (f"  per segment {seq['per_segment_s']:.2f} / {par['per_segment_s']:.2f} s"
                 f"  identical={same}" if same is not None else ""))
    out = {"platform": platform.platform(), "python": platform.python_version(),
           "cases": rows}
    RESULTS.mkdir(parents=True, exist_ok=True)
    write_atomic(RESULTS / "bench_bank.json", json.dumps(out, indent=2))
    print(f"wrote {RESULTS / 'bench_bank.json'}")


if __name__ == "__main__":
    main()
