"""The industrial baselines on the shipped scenarios, with an ablation of the decoupling parts.

For each scenario (García's point-to-point, diagonal and ballbar tests on the ETEL gantry, Yuan's
circle on the laser cutter) both baselines run on the same plant and path (the scenario's plant
options: Coulomb friction and quantisation on), with 0.5 s of rest after the move so that settling
is included. Reported per run: worst tracking errors, contour error, drive synchronisation error
max |y_2 - y_1|, peak beam-drive and head forces, and the controller's own time per step (median,
p99), measured side by side in the same process. On García's tests the decoupling controller is
also run without each of its parts (anticipation G(24), Coulomb compensation, off-diagonal modal
damping) to show what each buys, and once designed on a wrong model (``MISMATCH``) to show how
much of its advantage survives model error.

Prints a table and writes ``benchmarks/results/bench_baselines.json``.

Usage: ``python benchmarks/bench_baselines.py``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time
from pathlib import Path

import numpy as np

from mpc_gantry.control import baselines as B
from mpc_gantry.machine.parameters import load_machine
from mpc_gantry.motion.reference import time_parameterise
from mpc_gantry.workflows.runs import build_limits, build_path, build_plant
from mpc_gantry.workflows.scenario import load_scenario
from mpc_gantry.workflows.simulation import simulate

SCENARIOS = ("garcia_point_to_point", "garcia_diagonal", "garcia_ballbar", "yuan2019_circle")
SETTLE_SAMPLES = 500
SETTLE_BAND_M = 1e-6  # G sec. 2.4: +-1 um steady-state positioning precision
OUT = Path(__file__).resolve().parent / "results" / "bench_baselines.json"


class Mismatched:
    """A controller designed on a machine whose parameters differ from the plant's."""

    def __init__(self, inner, changes: dict[str, float]):
        self.inner = inner
        self.name = inner.name
        self.changes = changes

    def reset(self, traj, machine) -> None:
        p = machine.params
        scaled = {k: getattr(p, k) * f for k, f in self.changes.items()}
        model = dataclasses.replace(machine, params=dataclasses.replace(p, **scaled))
        self.inner.reset(traj, model)

    def control(self, fb):
        return self.inner.control(fb)

    def observe(self, fb_next):
        return self.inner.observe(fb_next)


#: model error for the robustness rows: payload +10 %, cross-arm -5 %, drive masses swapped in
#: their difference (X1 +5 %, X2 -5 %), viscous friction +20 %, Coulomb friction -20 %
MISMATCH = {"m_h": 1.10, "m_b": 0.95, "m_1": 1.05, "m_2": 0.95, "c_g1": 1.2, "c_g2": 1.2,
            "c_y": 1.2, "c_c1": 0.8, "c_c2": 0.8, "c_cy": 0.8}


class Timed:
    """Wraps a controller and records the wall time of every ``control`` call [s]."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name
        self.times: list[float] = []

    def reset(self, traj, machine) -> None:
        self.inner.reset(traj, machine)

    def control(self, fb):
        t0 = time.perf_counter()
        out = self.inner.control(fb)
        self.times.append(time.perf_counter() - t0)
        return out

    def observe(self, fb_next):
        return self.inner.observe(fb_next)


def run(scenario: str, label: str, ctrl) -> dict:
    sc = load_scenario(scenario)
    m = load_machine(sc.machine)
    cp = m.control_params()
    traj = time_parameterise(build_path(sc), build_limits(sc), sc.Ts, pad=(5, SETTLE_SAMPLES))
    timed = Timed(ctrl)
    res = simulate(build_plant(sc, m), timed, traj, m)
    s = res.summary()
    times = np.asarray(timed.times)
    f12 = np.c_[res.log["force_1_N"], res.log["force_2_N"]]
    # settling: time from the reference's stop until |e_x|, |e_y| stay within G's +-1 um
    k_stop = int(np.max(np.nonzero(np.any(traj.v != 0, axis=1))[0])) + 1
    outside = np.nonzero(np.maximum(np.abs(res.e_x), np.abs(res.e_y)) > SETTLE_BAND_M)[0]
    last = int(outside[-1]) if outside.size else -1
    settle = None if last >= traj.K else max(0, last + 1 - k_stop) * traj.Ts
    return {
        "scenario": scenario,
        "controller": label,
        "max_abs_ex_m": s["max_abs_ex_m"],
        "max_abs_ey_m": s["max_abs_ey_m"],
        "max_contour_error_m": s["max_contour_error_m"],
        "max_sync_error_m": s["sync_error_max_m"] * cp.L,
        "max_abs_theta_rad": s["max_abs_theta_rad"],
        "peak_beam_force_N": float(np.max(np.abs(f12))),
        "peak_head_force_N": float(np.max(np.abs(res.log["force_x_N"]))),
        "final_abs_e_m": float(max(abs(res.e_x[-1]), abs(res.e_y[-1]))),
        "settle_to_1um_s": settle,
        "control_median_us": float(np.median(times) * 1e6),
        "control_p99_us": float(np.percentile(times, 99) * 1e6),
        "steps": int(times.size),
    }


def settle_ms(r: dict) -> str:
    return "never" if r["settle_to_1um_s"] is None else f"{r['settle_to_1um_s'] * 1e3:.0f}"


def write_json(path: Path, data: dict) -> None:
    from mpc_gantry.fileio import write_atomic

    write_atomic(path, json.dumps(data, indent=2))


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    rows = []
    for scenario in SCENARIOS:
        m = load_machine(load_scenario(scenario).machine)
        rows.append(run(scenario, "independent", B.IndependentAxisControl()))
        rows.append(run(scenario, "decoupling", B.DecouplingControl()))
        if scenario.startswith("garcia"):
            base = B.DecouplingTuning.for_machine(m)
            for label, change in (("dec. no anticipation", {"anticipation": False}),
                                  ("dec. no Coulomb ff", {"coulomb_ff": False}),
                                  ("dec. G(37) diagonal C", {"full_modal_damping": False})):
                tuning = dataclasses.replace(base, **change)
                rows.append(run(scenario, label, B.DecouplingControl(tuning)))
            rows.append(run(scenario, "dec. model mismatch",
                            Mismatched(B.DecouplingControl(), MISMATCH)))
    hdr = (f"{'scenario':22s} {'controller':22s} {'|ex| um':>8s} {'|ey| um':>8s} "
           f"{'contour':>8s} {'sync um':>8s} {'F12 pk N':>9s} {'Fx pk N':>8s} "
           f"{'settle ms':>9s} {'ctrl us':>8s} {'p99 us':>7s}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['scenario']:22s} {r['controller']:22s} {r['max_abs_ex_m'] * 1e6:8.2f} "
              f"{r['max_abs_ey_m'] * 1e6:8.2f} {r['max_contour_error_m'] * 1e6:8.2f} "
              f"{r['max_sync_error_m'] * 1e6:8.2f} {r['peak_beam_force_N']:9.1f} "
              f"{r['peak_head_force_N']:8.1f} {settle_ms(r):>9s} {r['control_median_us']:8.1f} "
              f"{r['control_p99_us']:7.1f}")
    write_json(OUT, {"python": platform.python_version(), "machine": platform.machine(),
                     "settle_samples": SETTLE_SAMPLES, "runs": rows})
    print(f"\nwrote {OUT}")


if __name__ == "__main__":
    main()
