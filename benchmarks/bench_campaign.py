"""Campaign throughput: runs per second sequential vs ``--jobs 2`` (joblib loky), side by side.

The same campaign (same seeds, hence the same runs) is executed sequentially and with two loky
workers, alternating the order over ``--repeats`` rounds, each into a fresh directory; the
results of the two modes are checked to be identical. The ratio of the median throughputs is the
speed-up on this machine (2 cores). Workers pay a start-up cost (process spawn, imports, loading
the set bank once per process), which the table shows separately by timing a 1-run campaign.

Prints a table and writes ``benchmarks/results/bench_campaign.json``.

Usage: ``python benchmarks/bench_campaign.py [--runs 8] [--repeats 2] [--scenario S]``
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from mpc_gantry.fileio import write_json_atomic
from mpc_gantry.workflows.campaign import CampaignSettings, Variation, run_campaign

HERE = Path(__file__).resolve().parent
DEFAULT_SCENARIO = str(HERE.parent / "tests" / "data" / "yuan2019_circle_7seg.toml")
KEYS = ("outcome", "max_contour_error_m", "max_utilisation", "spec_key")


CPU = {"sequential": [], "jobs=2": []}


def _once(scenario: str, st: CampaignSettings, cache: str, name: str | None = None):
    with tempfile.TemporaryDirectory() as d:
        c0 = time.process_time()
        t0 = time.perf_counter()
        res = run_campaign(scenario, Path(d) / "c", st, cache_dir=cache)
        dt = time.perf_counter() - t0
        if name:
            # parent CPU / wall: above 1 sequentially means threaded BLAS already uses 2 cores
            CPU[name].append((time.process_time() - c0) / dt)
    return dt, [tuple(r.get(k) for k in KEYS) for r in res.records]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=DEFAULT_SCENARIO)
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--cache", default=None, help="set-bank cache (default: a temp dir)")
    a = ap.parse_args()
    var = Variation(mass=0.1, friction=0.1, noise_std_m=(0.0, 2e-7),
                    paths=("scenario", "circle", "rounded_rect", "figure_eight", "random"),
                    feed_fraction=(0.5, 1.0))
    load0 = os.getloadavg()[0]  # the machine is shared: say how busy it was
    cache_tmp = None if a.cache else tempfile.TemporaryDirectory()
    cache = a.cache or cache_tmp.name
    seq = CampaignSettings(runs=a.runs, seed=0, variation=var)
    par = CampaignSettings(runs=a.runs, seed=0, variation=var, jobs=2)
    _once(a.scenario, CampaignSettings(runs=1, variation=var), cache)  # builds/warms the bank
    times: dict[str, list[float]] = {"sequential": [], "jobs=2": []}
    ref = None
    for r in range(a.repeats):
        order = [("sequential", seq), ("jobs=2", par)]
        for name, st in order if r % 2 == 0 else order[::-1]:
            dt, recs = _once(a.scenario, st, cache, name)
            times[name].append(dt)
            ref = ref or recs
            if recs != ref:
                raise SystemExit(f"{name}: results differ from the first execution")
    startup = _once(a.scenario, CampaignSettings(runs=1, variation=var, jobs=2), cache)[0]
    one_seq = _once(a.scenario, CampaignSettings(runs=1, variation=var), cache)[0]
    rows = []
    out = {"runs": a.runs, "repeats": a.repeats, "cpu_count": os.cpu_count(),
           "python": platform.python_version(), "modes": {}, "loadavg_1min_end":
           os.getloadavg()[0], "loadavg_1min_start": load0,
           "parent_cpu_per_wall": {k: statistics.median(v) for k, v in CPU.items()}}
    for name, ts in times.items():
        med = statistics.median(ts)
        out["modes"][name] = {"wall_s": ts, "median_s": med, "runs_per_s": a.runs / med}
        rows.append((name, med, a.runs / med))
    ratio = out["modes"]["jobs=2"]["runs_per_s"] / out["modes"]["sequential"]["runs_per_s"]
    out["speedup_jobs2"] = ratio
    out["one_run_campaign_s"] = {"sequential": one_seq, "jobs=2": startup}
    print(f"campaign of {a.runs} runs, {a.repeats} repeats, {os.cpu_count()} CPUs")
    print(f"{'mode':<12}{'median wall [s]':>16}{'runs/s':>10}")
    for name, med, rps in rows:
        print(f"{name:<12}{med:>16.2f}{rps:>10.3f}")
    print(f"speed-up jobs=2 / sequential: {ratio:.2f}x")
    print(f"parent CPU/wall: {out['parent_cpu_per_wall']}; 1-min load average "
          f"{load0:.2f} at start, {out['loadavg_1min_end']:.2f} at end (other users)")
    print(f"1-run campaign: sequential {one_seq:.2f} s, jobs=2 {startup:.2f} s (worker start-up)")
    write_json_atomic(HERE / "results" / "bench_campaign.json", out)
    if cache_tmp is not None:
        cache_tmp.cleanup()


if __name__ == "__main__":
    main()
