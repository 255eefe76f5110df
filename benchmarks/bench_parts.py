"""Part-program parsing cost: G-code programs of 1000, 5000 and 20 000 segments, side by side.

Prints the median parse time per segment of each size and its ratio to the smallest program's
(linear time means ratios near 1), and writes ``benchmarks/results/parts.json``. A benchmark,
not a test: timings on this shared machine are noisy, so only ratios measured in one run count.

    python benchmarks/bench_parts.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from mpc_gantry.fileio import write_json_atomic
from mpc_gantry.motion.gcode import read_gcode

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rows = []
    for n in (1000, 5000, 20000):
        text = program(n)
        times = []
        for _ in range(args.repeats):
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
    write_json_atomic(RESULTS / "parts.json", {"gcode_parse": rows})


if __name__ == "__main__":
    main()
