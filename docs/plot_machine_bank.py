"""The certified bound of the laser cutter's machine bank as a function of head position.

Reads ``benchmarks/results/bench_machine_bank.json`` (written by
``benchmarks/bench_machine_bank.py``), writes ``docs/img/machine_bank_bound.png`` and prints the
numbers as a Markdown table (docs/theory.md §7.3). Each segment's bound is what a path whose head
stays in that segment is certified to (the bound of the segment used alone).

Usage: ``python docs/plot_machine_bank.py [RESULTS.json]``
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "bench_machine_bank.json"
OUT = ROOT / "docs" / "img" / "machine_bank_bound.png"


def main() -> None:
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else RESULTS
    data = json.loads(path.read_text("utf-8"))["machine_bank"]
    per = data["per_segment_bounds"]
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for key, label, style in (("euclidean_m", "contour, Euclidean", "-"),
                              ("lemma1_m", "contour, Lemma 1", "--"),
                              ("ex_m", "|e_x|", ":"), ("ey_m", "|e_y|", "-.")):
        xs, ys = [], []
        for r in per:
            lo, hi = r["interval_m"]
            xs += [lo * 1e3, hi * 1e3]
            ys += [r[key] * 1e6] * 2
        ax.plot(xs, ys, style, label=label)
    ax.set_xlabel("head position x_m [mm]")
    ax.set_ylabel("certified bound [um]")
    seq = data["sequential"]
    ax.set_title(f"yuan2019_laser machine bank: {seq['segments']} segments of "
                 f"{data['pitch_m'] * 1e3:g} mm, each used alone")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}")
    print("| segment | head interval [mm] | Euclidean [µm] | Lemma 1 [µm] | e_x [µm] | e_y [µm] |")
    print("| --- | --- | --- | --- | --- | --- |")
    for r in per:
        lo, hi = r["interval_m"]
        print(f"| {r['segment']} | {lo * 1e3:.0f} .. {hi * 1e3:.0f} | {r['euclidean_m'] * 1e6:.1f}"
              f" | {r['lemma1_m'] * 1e6:.1f} | {r['ex_m'] * 1e6:.1f} | {r['ey_m'] * 1e6:.1f} |")


if __name__ == "__main__":
    main()
