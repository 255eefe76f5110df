"""Cost of a machine bank over the full head travel, sequential and over workers, side by side.

Not a test: prints a table, writes ``benchmarks/results/bench_machine_bank.json`` (the per-segment
certified bounds included, which ``docs/plot_machine_bank.py`` turns into the plot of
docs/theory.md §7.3) and stores nothing in the cache.

* the laser cutter's bank ``scenarios/banks/yuan2019_laser.toml`` over its whole travel (or
  ``--range LO HI``), built once with 1 worker and once with ``--jobs`` workers; the arrays of
  the two are compared bit for bit; the construction and the check are reported per segment;
* with ``--ballbar``, the ETEL ballbar bank (``garcia_ballbar`` at its 0.1 mm, one common beam
  set) from scratch, sequential.

Only ratios within one run mean anything on a shared machine.

Usage: ``python benchmarks/bench_machine_bank.py [--jobs 2] [--range LO HI] [--ballbar]``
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
from mpc_gantry.sets.machine_bank import segments_for
from mpc_gantry.sets.machine_cache import (
    bank_machine,
    build_run,
    clear_design_cache,
    segment_bounds,
)
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import load_bank_design, load_scenario

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def _build(bank: str, lo: float | None, hi: float | None, n_jobs: int
           ) -> tuple[dict[str, Any], Any, Any]:
    clear_design_cache()  # each run pays the machine-wide budget and problems
    design = load_bank_design(bank)
    m = bank_machine(design)
    run = segments_for(design, design.lo if lo is None else lo, design.hi if hi is None else hi)
    t0 = time.perf_counter()
    pair = build_run(design, m, run, n_jobs)
    wall = time.perf_counter() - t0
    b = pair.beam
    n = run[1] - run[0]
    ver_s = float(b.verification.get("wall_time_s", float("nan")))
    rec = {"bank": bank, "run": list(run), "segments": n, "n_jobs": n_jobs, "total_s": wall,
           "head_s": pair.head.wall_time_s, "beam_s": b.wall_time_s,
           "beam_construction_s": b.wall_time_s - ver_s, "beam_verification_s": ver_s,
           "per_segment_s": b.wall_time_s / n, "rounds": b.iterations,
           "max_rows_per_segment": max(int(bb.size) for _, bb in b.segments),
           "R_scale": b.verification.get("R_scale"),
           "ordered_pairs": len(b.verification["pairs"]),
           "verified": bool(b.verification["passed"]),
           "certified_euclidean_m": pair.bounds.euclidean,
           "certified_lemma1_m": pair.bounds.lemma1}
    return rec, pair, (design, m, run)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bank", default="yuan2019_laser", help="bank design (scenarios/banks)")
    ap.add_argument("--jobs", type=int, default=2, help="workers of the parallel run")
    ap.add_argument("--range", type=float, nargs=2, default=(None, None), metavar=("LO", "HI"),
                    help="head range [m] (default: the bank's whole travel)")
    ap.add_argument("--ballbar", action="store_true", help="also time the ETEL ballbar bank")
    args = ap.parse_args()
    lo, hi = args.range
    seq, p1, (design, m, run) = _build(args.bank, lo, hi, 1)
    print(f"{args.bank} segments {run[0]}..{run[1] - 1}: 1 worker {seq['total_s']:.1f} s "
          f"(beam {seq['beam_s']:.1f} s, {seq['per_segment_s']:.2f} s per segment)", flush=True)
    par, p2, _ = _build(args.bank, lo, hi, args.jobs)
    same = all(np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1])
               for x, y in zip(p1.beam.segments, p2.beam.segments, strict=True))
    print(f"{args.bank} segments {run[0]}..{run[1] - 1}: {args.jobs} workers "
          f"{par['total_s']:.1f} s (beam {par['beam_s']:.1f} s, {par['per_segment_s']:.2f} s "
          f"per segment); identical sets: {same}", flush=True)
    t0 = time.perf_counter()
    per = segment_bounds(p1, design, m, run)
    bounds_s = time.perf_counter() - t0
    out: dict[str, Any] = {
        "platform": platform.platform(), "python": platform.python_version(),
        "machine_bank": {"sequential": seq, "parallel": par, "identical_sets": same,
                         "speedup": seq["total_s"] / par["total_s"],
                         "pitch_m": design.pitch, "per_segment_bounds": per,
                         "per_segment_bounds_s": bounds_s}}
    eu = [r["euclidean_m"] for r in per]
    print(f"certified contour per segment {min(eu) * 1e6:.1f}-{max(eu) * 1e6:.1f} um "
          f"(Euclidean), whole run {seq['certified_euclidean_m'] * 1e6:.1f} um")
    if args.ballbar:
        sc = load_scenario("garcia_ballbar")
        t0 = time.perf_counter()
        pair = compute_pair(sc, load_scenario_machine(sc))
        wall = time.perf_counter() - t0
        out["ballbar"] = {"pair_s": wall, "head_s": pair.head.wall_time_s,
                          "beam_s": pair.beam.wall_time_s,
                          "beam_kind": "per-segment" if pair.beam.segments is not None
                          else "common",
                          "certified_euclidean_m": pair.bounds.euclidean}
        print(f"garcia_ballbar bank: {wall:.1f} s (beam {pair.beam.wall_time_s:.1f} s, "
              f"{out['ballbar']['beam_kind']}), certified {pair.bounds.euclidean * 1e6:.2f} um")
    RESULTS.mkdir(parents=True, exist_ok=True)
    write_atomic(RESULTS / "bench_machine_bank.json", json.dumps(out, indent=2))
    print(f"wrote {RESULTS / 'bench_machine_bank.json'}")


if __name__ == "__main__":
    main()
