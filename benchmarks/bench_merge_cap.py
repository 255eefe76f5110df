"""The merge of the models' rows in ``rpi_inner``: by the set's width alone, capped by what a row
pays for a step (``merge_loss``), and not merged, side by side.

Not a test: prints a table and writes ``benchmarks/results/bench_merge_cap.json``.

Each case runs the three ways in one process and reports whether the inner set exists, its rows
and the time, with the time as a ratio to the width-only merge (the default):

* the beam stand-in of ``mpc_gantry.testing.standins`` at three head positions over the whole
  beam, at its own limits and at the two tighter ones of
  ``tests/invariant_sets/test_standins.py``;
* the undelayed beam problem of the 7-segment circle at a scale of the issue-10 goal box (its
  three computation models, one common gain; design-decisions §12).

Usage: ``python benchmarks/bench_merge_cap.py [--scale 0.15] [--merge-loss 0.5]``
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path
from typing import Any

from invariant_sets import LinearSystem, Polytope, rpi_inner
from mpc_gantry.fileio import write_json_atomic
from mpc_gantry.sets.delayed import (
    beam_problem_for,
)
from mpc_gantry.sets.envelope import scenario_allocation
from mpc_gantry.sets.problems import (
    head_force_bound,
    scenario_models,
    tracking_gain,
)
from mpc_gantry.testing.standins import beam_axis, beam_gains
from mpc_gantry.workflows.margin import load_uncertainty_file
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
#: The R scaling of the beam's gain design used for the gantry case (one of compute_axis's).
R_SCALE = 100.0
#: Head speed [m/s] for the known head force's bound: the head's speed cap, as its set reaches.
HEAD_SPEED = 0.55


Case = tuple[list[LinearSystem], Polytope, Polytope, Any, Any]


def _standin(a_max: float, i_max: float) -> Case:
    models = [beam_axis(head_pos=x, a_max=a_max, i_max=i_max)[0] for x in (-0.75, 0.0, 0.75)]
    _, S, C = beam_axis(a_max=a_max, i_max=i_max)
    return (models, S, C, *beam_gains(models[1]))


def _gantry(scale: float) -> Case:
    sc = load_scenario(str(ROOT / "tests" / "data" / "yuan2019_circle_7seg_declared.toml"))
    goal = load_uncertainty_file(ROOT / "scenarios" / "uncertainty" / "yuan2019_laser_goal.toml")
    base = load_scenario_machine(sc).with_uncertainty_overrides(goal)
    machine = base.with_uncertainty(base.uncertainty.scaled(scale), base.uncertainty_table)
    sm = scenario_models(sc, machine)
    e_meas, budget, alloc = scenario_allocation(sc, machine, sm)
    pb = beam_problem_for(sc, sm, alloc, head_force_bound(sm.cp, HEAD_SPEED), budget, e_meas)
    gd = pb.gain_design
    assert gd is not None
    K, K_a = tracking_gain(pb.models[gd.model_index], gd.vel_idx, gd.ref_idx, gd.Q,
                           gd.R * R_SCALE)
    n = len(pb.systems)
    models = [pb.systems[i] for i in sorted({0, n // 2, n - 1})]
    return models, Polytope(pb.S_A, pb.S_b), Polytope(pb.C_A, pb.C_b), K, K_a


def _run(case: Case, merge_loss: float) -> dict[str, dict[str, Any]]:
    models, S, C, K, K_a = case
    out = {}
    for way, kw in (("width only", {}), (f"capped {merge_loss:g}", {"merge_loss": merge_loss}),
                    ("not merged", {"merge_models": False})):
        t0 = time.perf_counter()
        r = rpi_inner(models, S, C, K=K, K_a=K_a, **kw)
        out[way] = {"status": r.status, "rows": int(r.facets[-1]) if r.rci else None,
                    "time_s": time.perf_counter() - t0}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--scale", type=float, default=0.15,
                    help="scale of the goal box for the gantry case (dimensionless)")
    ap.add_argument("--merge-loss", type=float, default=0.5,
                    help="the cap, as a fraction of what a row pays for a step")
    args = ap.parse_args()
    cases = {
        "stand-in, 3 m/s², 10 A": _standin(3.0, 10.0),
        "stand-in, 4.5 m/s², 10 A": _standin(4.5, 10.0),
        "stand-in, 3 m/s², 7 A": _standin(3.0, 7.0),
        f"7-segment circle beam, {args.scale:g} x goal": _gantry(args.scale),
    }
    rows = []
    print(f"{'case':42s} {'way':14s} {'status':10s} {'rows':>5s} {'time s':>8s} {'ratio':>6s}")
    for name, case in cases.items():
        res = _run(case, args.merge_loss)
        t_ref = res["width only"]["time_s"]
        for way, r in res.items():
            ratio = r["time_s"] / t_ref if t_ref > 0 else float("nan")
            rows.append({"case": name, "way": way, **r, "ratio": ratio})
            n_rows = "-" if r["rows"] is None else str(r["rows"])
            print(f"{name:42s} {way:14s} {r['status']:10s} {n_rows:>5s} {r['time_s']:8.2f} "
                  f"{ratio:6.2f}")
    write_json_atomic(RESULTS / "bench_merge_cap.json", {
        "rows": rows, "scale": args.scale, "merge_loss": args.merge_loss,
        "machine": platform.node(), "python": platform.python_version()})


if __name__ == "__main__":
    main()
