"""A computation that ends inside the sample against one that waits for the next sample pulse,
side by side in one run.

Not a test: prints a table and writes ``benchmarks/results/bench_fractional_delay.json``.

The same scenario (the shipped ``yuan2019_circle`` by default: its declared box, the plant drawn
inside it with bounded noise) is certified cold with four declared computation delays, each on a
plant with that delay: one whole sample (as shipped), a computation ending at ``f = 0.3`` and
``f = 0.7`` of the sample (``delay = { samples = 0, fraction = f }``, docs/theory.md §8.6), and
one sample plus 0.3 (``samples = 1, fraction = 0.3``: two layers of pending inputs). For
each: the set sizes and computation times, the online solve times, the certified and achieved
bounds, W's use, and the baselines' contour errors on the same plant. Only ratios within one run
mean anything on a shared machine.

Usage: ``python benchmarks/bench_fractional_delay.py [--scenario yuan2019_circle]``
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import tempfile
import time
from pathlib import Path
from typing import Any

from _rows import certificate_row

from mpc_gantry.fileio import write_atomic
from mpc_gantry.workflows.certification import certify
from mpc_gantry.workflows.scenario import resolve_scenario_path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def _with_delay(src: Path, out: Path, samples: int, fraction: float) -> Path:
    """The scenario with ``samples + fraction`` of computation delay (``1 + 0``: the scenario as
    it is), declared and on the plant."""
    text = src.read_text()
    if (samples, fraction) != (1, 0.0):
        text = re.sub(r'name = "[^"]+"', f'name = "delay{samples + fraction:g}"', text, count=1)
        text = re.sub(r"(?m)^input_delay_steps = .*$",
                      f"input_delay_steps = {samples}\ninput_delay_fraction = {fraction}", text)
        text, n = re.subn(r"(?m)^delay = \{.*\}$",
                          f'delay = {{ samples = {samples}, fraction = {fraction}, source = '
                          '"benchmark: the computation ends inside the sample" }', text)
        if n != 1:
            raise SystemExit(f"{src}: no single 'delay = {{...}}' line to replace")
    out.write_text(text)
    return out


def _measure(name: str, path: Path, cache: Path) -> dict[str, Any]:
    t0 = time.perf_counter()
    cert = certify(str(path), cache_dir=cache, compare=True)
    row = certificate_row(name, cert, time.perf_counter() - t0)
    s = cert.summary()
    row["certified_ex_ey_um"] = [s["bounds"]["certified_ex_m"] * 1e6,
                                 s["bounds"]["certified_ey_m"] * 1e6]
    row["intra_sample_um"] = [cert.pair.bounds.intra_x * 1e6, cert.pair.bounds.intra_y * 1e6]
    row["baselines_um"] = {k: v["max_contour_error_m"] * 1e6
                           for k, v in s["comparison"].items() if k != "mpc"}
    row["reasons"] = cert.reasons if cert.verdict != "PASS" else []
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="yuan2019_circle")
    args = ap.parse_args()
    src = resolve_scenario_path(args.scenario)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        for i, (name, ns, f) in enumerate((("one sample", 1, 0.0), ("f = 0.3", 0, 0.3),
                                           ("f = 0.7", 0, 0.7), ("1 + 0.3", 1, 0.3))):
            path = _with_delay(src, t / f"d{i}.toml", ns, f)
            rows.append(_measure(name, path, t / f"sets{i}"))
    head = ("delay", "verdict", "states", "facets", "sets [s]", "cold [s]", "median [us] x/y",
            "p99 [us] x/y", "certified [um]", "of it intra+chord x/y [um]", "achieved [um]",
            "W use", "baselines [um]")
    print(" | ".join(head))
    for r in rows:
        print(" | ".join([
            str(r["design"]), str(r["verdict"]), "/".join(map(str, r["states"])),
            "/".join(map(str, r["facets"])),
            "/".join(f"{v:.1f}" for v in r["set_computation_s"]),
            f"{r['certify_cold_s']:.1f}",
            "/".join(f"{v:.0f}" for v in r["solve_median_us"]),
            "/".join(f"{v:.0f}" for v in r["solve_p99_us"]),
            f"{r['certified_um']:.1f}", "/".join(f"{v:.2f}" for v in r["intra_sample_um"]),
            f"{r['achieved_um']:.2f}", f"{r['w_use']:.2f}",
            ", ".join(f"{k} {v:.1f}" for k, v in r["baselines_um"].items()),
        ]))
        for reason in r["reasons"]:
            print("   FAIL:", reason)
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = {"scenario": args.scenario, "machine": platform.node(), "rows": rows,
           "python": platform.python_version()}
    write_atomic(RESULTS / "bench_fractional_delay.json", json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
