"""The holding test against the set computation it bounds, side by side in one run.

Not a test: prints a table and writes ``benchmarks/results/bench_ceiling.json``.

On the 7-segment declared circle (``tests/data/yuan2019_circle_7seg_declared.toml``, one sample
of delay) with the issue-10 goal box scaled by ``lambda``, at each scale in turn: one margin
trial (the set pair, unverified, as the search's existence trials are, and cold: without the
envelope hint the search passes on from a certified trial, so 0.35 has no sets here although
the search certifies it), the holding test with constant pairs only, and the full one with the
switching trees (docs/theory.md §10.3). The scales: one the search certifies, the first it does
not, two between ``lambda*`` and the ceiling (the second above the switching ceiling), and one
above the constant ceiling. Only ratios within one run mean anything on a shared machine.

Usage: ``python benchmarks/bench_ceiling.py [--scales 0.35 0.42 1.0 1.8 2.5]``
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

from mpc_gantry.errors import NotCertifiableError
from mpc_gantry.fileio import write_atomic
from mpc_gantry.sets import compute_pair
from mpc_gantry.sets.ceiling import holding_test
from mpc_gantry.workflows.margin import load_uncertainty_file
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
SCENARIO = ROOT / "tests" / "data" / "yuan2019_circle_7seg_declared.toml"
GOAL = ROOT / "scenarios" / "uncertainty" / "yuan2019_laser_goal.toml"


def _measure(lam: float) -> dict[str, Any]:
    sc = load_scenario(SCENARIO)
    base = load_scenario_machine(sc).with_uncertainty_overrides(load_uncertainty_file(GOAL))
    m = base.with_uncertainty(base.uncertainty.scaled(lam), base.uncertainty_table)
    t0 = time.perf_counter()
    try:
        compute_pair(sc, m, verify_sets=False)
        trial = "sets exist"
    except NotCertifiableError:
        trial = "no sets"
    t_trial = time.perf_counter() - t0
    t0 = time.perf_counter()
    c = holding_test(sc, m, switching=False)
    t_const = time.perf_counter() - t0
    t0 = time.perf_counter()
    v = holding_test(sc, m)
    t_hold = time.perf_counter() - t0
    return {"lambda": lam, "trial": trial, "trial_s": t_trial,
            "constant": "proven" if c.proven else "not proven", "constant_s": t_const,
            "holding": "proven" if v.proven else "not proven", "holding_s": t_hold,
            "tested": v.tested, "switching_proof": bool(v.proven and v.result is not None
                                                        and v.result.depth > 1),
            "reason": v.reason}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scales", type=float, nargs="+", default=[0.35, 0.42, 1.0, 1.8, 2.5])
    args = ap.parse_args()
    rows = [_measure(lam) for lam in args.scales]
    print(f"{'lambda':>7} {'margin trial':>13} {'[s]':>7} {'constant only':>13} {'[s]':>7} "
          f"{'with trees':>19} {'[s]':>7} {'tested':>6} {'full/trial':>10}")
    for r in rows:
        full = r["holding"] + (" (tree)" if r["switching_proof"] else "")
        print(f"{r['lambda']:>7.3g} {r['trial']:>13} {r['trial_s']:>7.1f} {r['constant']:>13} "
              f"{r['constant_s']:>7.1f} {full:>19} {r['holding_s']:>7.1f} {r['tested']:>6} "
              f"{r['holding_s'] / r['trial_s']:>10.2f}")
    out = {"machine": platform.platform(), "scenario": str(SCENARIO.relative_to(ROOT)),
           "box": str(GOAL.relative_to(ROOT)), "rows": rows}
    RESULTS.mkdir(exist_ok=True)
    write_atomic(RESULTS / "bench_ceiling.json", json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
