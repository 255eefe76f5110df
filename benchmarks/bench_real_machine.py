"""Cost of the real-machine design against the nominal one, side by side in one run.

Not a test: prints a table and writes ``benchmarks/results/bench_real_machine.json``.

Two designs of the same scenario are built from scratch in a temporary cache and certified on the
high-fidelity plant, one after the other in one process:

* ``declared``: the scenario as shipped (``yuan2019_circle``: encoders only, one sample of delay
  declared and modelled, the declared parameter box and noise bound, a plant drawn inside the box
  with the delay and bounded noise);
* ``nominal``: the same scenario with its ``[uncertainty]`` table removed and an exact plant
  (no delay, no noise beyond the encoder's rounding, no mismatch): the design before issue 10.

For each: the offline time (set computation and verification, cold), the time to load and
re-verify the stored bank, the online MPC solve times per axis (median, p99, from the run's own
log) and the certified and achieved bounds. Only ratios within one run mean anything on a shared
machine.

Usage: ``python benchmarks/bench_real_machine.py [--scenario yuan2019_circle]``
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
from mpc_gantry.sets.cache import load_pair
from mpc_gantry.workflows.certification import certify
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import load_scenario, resolve_scenario_path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def _nominal_copy(src: Path, out: Path) -> Path:
    """The scenario without its declared uncertainty, on an exact, undelayed, noiseless plant."""
    text = src.read_text()
    text = re.sub(r'name = "[^"]+"', 'name = "nominal"', text, count=1)
    # the [uncertainty] table runs to the next table or the end of the file
    text = re.sub(r"(?ms)^\[uncertainty\]\n.*?(?=^\[|\Z)", "", text)
    for key, value in (("input_delay_steps", "0"), ("noise_bound_m", "0.0"),
                       ("mismatch", '"none"')):
        text = re.sub(rf"(?m)^{key} = .*$", f"{key} = {value}", text)
    out.write_text(text)
    return out


def _measure(name: str, path: Path, cache: Path) -> dict[str, Any]:
    t0 = time.perf_counter()
    cert = certify(str(path), cache_dir=cache, compare=False)
    row = certificate_row(name, cert, time.perf_counter() - t0)
    sc = load_scenario(str(path))
    m = load_scenario_machine(sc)
    bank = next(p for p in cache.iterdir() if p.is_dir() and p.name.startswith(sc.name))
    t0 = time.perf_counter()
    load_pair(bank, sc, m)
    row["load_and_reverify_s"] = time.perf_counter() - t0
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="yuan2019_circle")
    args = ap.parse_args()
    src = resolve_scenario_path(args.scenario)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        rows.append(_measure("nominal", _nominal_copy(src, t / "nominal.toml"), t / "sets0"))
        rows.append(_measure("declared", src, t / "sets1"))
    head = ("design", "verdict", "states", "facets", "sets [s]", "cold [s]", "load [s]",
            "median [us] x/y", "p99 [us] x/y", "certified [um]", "achieved [um]", "W use")
    print(" | ".join(head))
    for r in rows:
        print(" | ".join([
            str(r["design"]), str(r["verdict"]), "/".join(map(str, r["states"])),
            "/".join(map(str, r["facets"])),
            "/".join(f"{v:.1f}" for v in r["set_computation_s"]),
            f"{r['certify_cold_s']:.1f}", f"{r['load_and_reverify_s']:.1f}",
            "/".join(f"{v:.0f}" for v in r["solve_median_us"]),
            "/".join(f"{v:.0f}" for v in r["solve_p99_us"]),
            f"{r['certified_um']:.1f}", f"{r['achieved_um']:.1f}", f"{r['w_use']:.2f}",
        ]))
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = {"scenario": args.scenario, "machine": platform.node(), "rows": rows,
           "python": platform.python_version()}
    write_atomic(RESULTS / "bench_real_machine.json", json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
