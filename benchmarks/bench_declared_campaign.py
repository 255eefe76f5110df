"""The default campaign on the shipped circle: plants drawn inside the declared uncertainty must
give 0 runs outside W and 0 broken bounds; at 1.5 lambda* (of the declared box) runs must be
flagged.

Two campaigns of the shipped ``yuan2019_circle`` (one sample of delay, 0.15 x the issue-10 goal
box, bounded noise) with the default variation (every path kind, 50-100 % feed): ``--runs``
runs at the declared scale, and ``--flag-runs`` runs at ``--flag-scale`` (1.5 lambda*, with
lambda* measured by ``mpc-gantry margin``: 2.18 for this box). Prints the outcome counts, the
worst use of W, the worst contour error against its bound and the run time, and writes
``benchmarks/results/bench_declared_campaign.json``. Not a test: it takes minutes.

Usage: ``python benchmarks/bench_declared_campaign.py [--runs 200] [--flag-runs 20]
[--flag-scale 3.27] [--jobs 1] [--cache DIR]``
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

from mpc_gantry.fileio import write_json_atomic
from mpc_gantry.workflows.campaign import DEFAULT_VARIATION, CampaignSettings, run_campaign

HERE = Path(__file__).resolve().parent


def _campaign(scale: float, runs: int, seed: int, jobs: int, cache: str | None,
              out: Path) -> dict[str, Any]:
    import dataclasses

    var = dataclasses.replace(DEFAULT_VARIATION, scale=scale)
    st = CampaignSettings(runs=runs, seed=seed, variation=var, jobs=jobs)
    t0 = time.perf_counter()
    res = run_campaign("yuan2019_circle", out, st, cache_dir=cache)
    wall = time.perf_counter() - t0
    recs = res.records
    ok = [r for r in recs if r.get("status") == "ok"]
    outside_w = sum(1 for r in ok if r["max_utilisation"] > 1.0)
    broke = sum(1 for r in ok if not r["bound_held"])
    box = sum(1 for r in ok if any("outside the declared box" in x for x in r["reasons"]))
    return {
        "scale": scale,
        "runs": runs,
        "errors": len(recs) - len(ok),
        "outcomes": dict(Counter(r["outcome"] for r in recs)),
        "runs_outside_W": outside_w,
        "runs_broke_bound": broke,
        "runs_outside_declared_box": box,
        "worst_utilisation": max((r["max_utilisation"] for r in ok), default=None),
        "worst_ratio_to_bound": max((r["ratio_to_bound"] for r in ok), default=None),
        "worst_contour_error_m": max((r["max_contour_error_m"] for r in ok), default=None),
        "path_kinds": dict(Counter(r["spec"]["path_kind"] for r in recs)),
        "wall_s": wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--flag-runs", type=int, default=20)
    ap.add_argument("--flag-scale", type=float, default=3.27, help="1.5 lambda* (2.18 here)")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--cache", default=None)
    a = ap.parse_args()
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as d:
        inside = _campaign(1.0, a.runs, 0, a.jobs, a.cache, Path(d) / "inside")
        flagged = _campaign(a.flag_scale, a.flag_runs, 1, a.jobs, a.cache, Path(d) / "flag")
    for name, c in (("declared box", inside), (f"{a.flag_scale:g} x box", flagged)):
        print(f"{name:>14}: {c['runs']} runs, outcomes {c['outcomes']}, outside W "
              f"{c['runs_outside_W']}, broke bound {c['runs_broke_bound']}, outside box "
              f"{c['runs_outside_declared_box']}, worst W use {c['worst_utilisation']:.3f}, "
              f"worst error/bound {c['worst_ratio_to_bound']:.3f}, {c['wall_s']:.0f} s")
    write_json_atomic(HERE / "results" / "bench_declared_campaign.json", {
        "scenario": "yuan2019_circle",
        "machine": platform.node(),
        "load_average_at_start": load0,
        "declared": inside,
        "scaled": flagged,
    })


if __name__ == "__main__":
    main()
