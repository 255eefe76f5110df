"""Part-program cost: parsing (G-code of 1000, 5000 and 20 000 segments), and the whole pipeline
of a part (parse, time-parameterise, closed loop, report) at 1000, 2500 and 5000 segments, side
by side.

Prints the time per segment of each size and stage and its ratio to the smallest program's
(linear time means ratios near 1), the peak memory of parsing and time-parameterising
(tracemalloc) and the process's peak resident memory, and writes ``benchmarks/results/parts.json``.
A benchmark, not a test: timings on this shared machine are noisy, so only ratios measured in one
run count.

The pipeline's part is a CAM-style polyline: 0.5 mm lines along the beam axis y, wiggling in x
(amplitude 2 mm, wavelength 100 mm), so every joint turns by up to 0.23 degrees: a corner above
the 1e-4 rad corner angle, blended within 10 um (the blends double the segments followed). Its head
range is 6 mm (one small bank, built once and cached); its length 0.5 m per 1000 segments.

    python benchmarks/bench_parts.py [--repeats 5] [--pipeline-only | --parse-only]
"""

from __future__ import annotations

import argparse
import math
import resource
import statistics
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

from mpc_gantry.fileio import write_json_atomic
from mpc_gantry.motion.corners import CornerPolicy
from mpc_gantry.motion.gcode import read_gcode
from mpc_gantry.motion.part_reference import build_part_reference
from mpc_gantry.reports.certification import write_report
from mpc_gantry.sets import get_pair
from mpc_gantry.workflows.part_certification import certify_part, part_scenario
from mpc_gantry.workflows.runs import build_limits, load_scenario_machine
from mpc_gantry.workflows.scenario import load_scenario

SETTINGS = Path(__file__).resolve().parents[1] / "tests" / "data" / "part_tiny.toml"
POLICY = CornerPolicy("blend", 10e-6)

RESULTS = Path(__file__).resolve().parent / "results"
HEAD = ("G21 G90 G17", "G0 X0 Y0", "M3", "F600")


def program(n_segments: int) -> str:
    """Lines, I/J arcs and R arcs in turn, ``n_segments`` moves in all (a multiple of 4)."""
    body = []
    for k in range(n_segments // 4):
        x = 10.0 * k
        body += [f"G1 X{x + 5:.4f} Y0", f"G2 X{x + 10:.4f} Y0 I2.5 J0", f"G3 X{x + 5:.4f} Y0 R2.5",
                 f"G1 X{x + 10:.4f}"]
    return "\n".join([*HEAD, *body]) + "\n"


def wiggle(n_segments: int) -> str:
    """The pipeline's CAM-style polyline of ``n_segments`` 0.5 mm lines (mm words, 0.0001 mm)."""
    y0 = -0.25 * n_segments
    pts = [(2.0 * math.sin(2 * math.pi * (0.5 * k) / 100.0), y0 + 0.5 * k)
           for k in range(n_segments + 1)]
    body = [f"G0 X{pts[0][0]:.4f} Y{pts[0][1]:.4f}", "M3", "F30000"]
    body += [f"G1 X{x:.4f} Y{y:.4f}" for x, y in pts[1:]]
    return "\n".join(["G21 G90 G17", *body, "M5"]) + "\n"


def pipeline(sizes: tuple[int, ...]) -> list[dict[str, Any]]:
    """Per size: the time of each stage [s], per segment [us], and memory."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            f = Path(tmp) / f"wiggle_{n}.nc"
            f.write_text(wiggle(n))
            sc = part_scenario(load_scenario(SETTINGS), f, offset=(0.0, 0.0), corners="blend",
                               corner_tolerance=POLICY.tolerance)
            pair, _ = get_pair(sc, load_scenario_machine(sc))  # one bank: the same head range
            t0 = time.perf_counter()
            prog = read_gcode(f)
            t_parse = time.perf_counter() - t0
            t0 = time.perf_counter()
            pc = certify_part(sc, prog, policy=POLICY, pair=pair)
            t_cert = time.perf_counter() - t0
            ref = pc.reference
            t_ref = pc.certification.timings["trajectory"]
            t_loop = pc.certification.timings["closed_loop"]
            t0 = time.perf_counter()
            write_report(pc, Path(tmp) / f"report_{n}")
            t_rep = time.perf_counter() - t0
            tracemalloc.start()
            read_gcode(f)
            build_part_reference(prog, build_limits(sc), sc.Ts, POLICY)
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            rows.append({
                "segments": n, "followed_segments": len(ref.trajectory.path.segments),
                "samples": ref.trajectory.K + 1, "verdict": pc.verdict,
                "parse_s": t_parse, "reference_s": t_ref, "closed_loop_s": t_loop,
                "judge_s": t_cert - t_loop - t_ref,
                "report_s": t_rep, "peak_parse_reference_MB": peak / 1e6,
                "max_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3,
                "achieved_um": max(c.achieved for c in pc.contours) * 1e6,
                "bound_um": max(c.certified_bound for c in pc.contours) * 1e6,
            })
            print(f"  {n} segments done ({rows[-1]['samples']} samples)", flush=True)
    stages = ("parse_s", "reference_s", "closed_loop_s", "judge_s", "report_s")
    base = rows[0]
    print(f"{'segments':>9} {'samples':>8}" + "".join(f" {st[:-2] + ' [us/seg]':>22}"
                                                      for st in stages)
          + f" {'peak MB':>8} {'rss MB':>7}")
    for r in rows:
        cells = []
        for st in stages:
            per = r[st] / r["segments"] * 1e6
            r[st[:-2] + "_per_segment_us"] = per
            ratio = per / (base[st] / base["segments"] * 1e6)
            r[st[:-2] + "_ratio"] = ratio
            cells.append(f" {per:>14.1f} ({ratio:4.2f})")
        print(f"{r['segments']:>9} {r['samples']:>8}" + "".join(cells)
              + f" {r['peak_parse_reference_MB']:>8.1f} {r['max_rss_MB']:>7.0f}")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--pipeline-only", action="store_true")
    ap.add_argument("--parse-only", action="store_true")
    args = ap.parse_args()
    out: dict[str, Any] = {}
    if not args.parse_only:
        out["pipeline"] = pipeline((1000, 2500, 5000))
    if not args.pipeline_only:
        out["gcode_parse"] = parse_rows(args.repeats)
    write_json_atomic(RESULTS / "parts.json", out)


def parse_rows(repeats: int) -> list[dict[str, Any]]:
    """Median parse time per segment of G-code programs of 1000, 5000 and 20 000 segments."""
    rows = []
    for n in (1000, 5000, 20000):
        text = program(n)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            read_gcode(text)
            times.append(time.perf_counter() - t0)
        rows.append({"segments": n, "median_s": statistics.median(times),
                     "per_segment_us": statistics.median(times) / n * 1e6})
    base = rows[0]["per_segment_us"]
    print(f"{'segments':>9} {'median [s]':>11} {'per segment [us]':>17} {'ratio':>6}")
    for r in rows:
        r["ratio_per_segment"] = r["per_segment_us"] / base
        print(f"{r['segments']:>9} {r['median_s']:>11.4f} {r['per_segment_us']:>17.1f} "
              f"{r['ratio_per_segment']:>6.2f}")
    return rows


if __name__ == "__main__":
    main()
