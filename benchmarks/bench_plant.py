"""Cost and accuracy of one 1 ms plant step, for several RK4 substep counts.

For each shipped machine and two input signals (a 0.5 s current chirp on the drives with a
head input, and a circle-like pair of sinusoids), the plant is run with 1, 2, 3, 4 and 8 RK4
substeps per 1 ms sample and compared with a reference run at 100x the automatic default
substep count (itself checked against 200x). Side by side in one run: the same RK4 written
with numpy arrays and ``np.linalg.solve``, and scipy's ``solve_ivp`` (DOP853, rtol 1e-9).

Prints a table and writes ``benchmarks/results/bench_plant.json``.

Usage: ``python benchmarks/bench_plant.py [--quick]``
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from mpc_gantry.fileio import write_json_atomic
from mpc_gantry.machine.parameters import load_machine
from mpc_gantry.machine.plant import GantryPlant, PlantOptions

TS = 1e-3
T_END = 0.5


def chirp_input(cp, n: int) -> np.ndarray:
    """1 -> 150 Hz linear chirp on both drives (antiphase part excites the rotation)."""
    t = np.arange(n) * TS
    phase = 2 * np.pi * (1.0 * t + 0.5 * (150.0 - 1.0) / T_END * t**2)
    u = np.empty((n, 3))
    u[:, 0] = 0.4 * cp.ix_max * np.sin(2 * np.pi * 3 * t)
    u[:, 1] = 0.4 * cp.iy_max * np.sin(phase)
    u[:, 2] = 0.4 * cp.iy_max * np.sin(phase + 0.5 * np.pi * t / T_END)
    return u


def circle_input(cp, n: int) -> np.ndarray:
    """Head and beam forced with quadrature sinusoids at 4 Hz, as on a circular contour."""
    t = np.arange(n) * TS
    w = 2 * np.pi * 4.0
    u = np.empty((n, 3))
    u[:, 0] = 0.5 * cp.ix_max * np.cos(w * t)
    u[:, 1] = 0.5 * cp.iy_max * np.sin(w * t)
    u[:, 2] = 0.5 * cp.iy_max * np.sin(w * t) * 1.02
    return u


def run_plant(machine, substeps: int, u: np.ndarray, timed: bool = False):
    plant = GantryPlant(machine, TS, PlantOptions(substeps=substeps, quantise=False,
                                                  saturate=False))
    plant.reset((0.05, 0.0, 0.0))
    states = np.empty((len(u), 6))
    times = np.empty(len(u))
    pc = time.perf_counter
    for k, uk in enumerate(u):
        t0 = pc()
        plant.step(uk)
        times[k] = pc() - t0
        states[k] = plant.state
    return states, (times if timed else None)


def numpy_rk4(machine, plant: GantryPlant, u: np.ndarray, substeps: int):
    """The same RK4 written the way one would first: sympy.lambdify to numpy, then arrays and
    np.linalg.solve in every evaluation."""
    import sympy as sp

    from mpc_gantry.machine import derivation as pd
    eom = pd.equations_of_motion(
        pd.yuan_coordinates_model("rigid" if machine.kind == "yuan" else "guided"))
    m = eom.model
    vals = {m.params[k]: v for k, v in plant.params.items()}
    v_s = plant.options.coulomb_v_scale_mps
    rhs = eom.rhs().subs(vals).replace(pd.sgn, lambda a: sp.tanh(a / v_s))
    f_M = sp.lambdify([*m.q], eom.M.subs(vals).tolist(), "numpy")
    f_r = sp.lambdify([*m.q, *m.qd, *m.u], [e for e in rhs], "numpy")
    h = TS / substeps

    def f(s, uk):
        M = np.array(f_M(*s[:3]), dtype=float)
        r = np.array(f_r(*s, *uk), dtype=float)
        return np.concatenate([s[3:], np.linalg.solve(M, r)])

    s = np.array([0.05, 0, 0, 0, 0, 0], dtype=float)
    times = np.empty(len(u))
    out = np.empty((len(u), 6))
    for k, uk in enumerate(u):
        t0 = time.perf_counter()
        for _ in range(substeps):
            k1 = f(s, uk)
            k2 = f(s + 0.5 * h * k1, uk)
            k3 = f(s + 0.5 * h * k2, uk)
            k4 = f(s + h * k3, uk)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        times[k] = time.perf_counter() - t0
        out[k] = s
    return out, times


def scipy_ivp(plant: GantryPlant, u: np.ndarray, n_steps: int):
    acc = plant._acc
    s = np.array([0.05, 0, 0, 0, 0, 0], dtype=float)
    times = np.empty(n_steps)
    out = np.empty((n_steps, 6))
    for k in range(n_steps):
        uk = tuple(u[k])

        def f(_t, z, uk=uk):
            return [z[3], z[4], z[5], *acc(*z, *uk)]

        t0 = time.perf_counter()
        sol = solve_ivp(f, (0.0, TS), s, method="DOP853", rtol=1e-9, atol=1e-12)
        times[k] = time.perf_counter() - t0
        s = sol.y[:, -1]
        out[k] = s
    return out, times


def errors(states: np.ndarray, ref: np.ndarray, L: float) -> dict[str, float]:
    """Max abs errors of the encoder positions [m] and of theta [rad] over all samples."""
    def enc(s):
        return np.stack([s[:, 0], s[:, 1] - L * np.sin(s[:, 2]), s[:, 1] + L * np.sin(s[:, 2])],
                        axis=1)

    e = np.abs(enc(states) - enc(ref))
    return {"max_err_pos_m": float(e.max()),
            "max_err_theta_rad": float(np.abs(states[:, 2] - ref[:, 2]).max())}


def stats(times: np.ndarray) -> dict[str, float]:
    return {"median_us": float(np.median(times) * 1e6),
            "p99_us": float(np.percentile(times, 99) * 1e6)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer substep counts, no scipy")
    args = ap.parse_args()
    n = int(round(T_END / TS))
    counts = (1, 2, 4) if args.quick else (1, 2, 3, 4, 8)
    rows = []
    results = {"Ts_s": TS, "T_end_s": T_END, "python": platform.python_version(),
               "machine": platform.machine(), "cases": []}
    for name in ("yuan2019_laser", "etel_hgantry"):
        m = load_machine(name)
        cp = m.control_params()
        default = GantryPlant(m, TS).substeps  # the automatic choice
        for sig_name, make in (("chirp", chirp_input), ("circle", circle_input)):
            u = make(cp, n)
            ref, _ = run_plant(m, 100 * default, u)
            ref2, _ = run_plant(m, 200 * default, u)
            ref_err = errors(ref, ref2, cp.L)
            case = {"machine": name, "signal": sig_name, "default_substeps": default,
                    "reference_substeps": 100 * default,
                    "reference_vs_200x": ref_err, "runs": []}
            for sub in counts:
                states, times = run_plant(m, sub, u, timed=True)
                r = {"method": "plain-python RK4", "substeps": sub, **stats(times),
                     **errors(states, ref, cp.L)}
                case["runs"].append(r)
                rows.append((name, sig_name, r))
            plant = GantryPlant(m, TS, PlantOptions(substeps=default))
            states, times = numpy_rk4(m, plant, u, default)
            r = {"method": "numpy RK4", "substeps": default, **stats(times),
                 **errors(states, ref, cp.L)}
            case["runs"].append(r)
            rows.append((name, sig_name, r))
            if not args.quick:
                k = 100
                states, times = scipy_ivp(plant, u, k)
                r = {"method": "solve_ivp DOP853", "substeps": 0, **stats(times),
                     **errors(states, ref[:k], cp.L)}
                case["runs"].append(r)
                rows.append((name, sig_name, r))
            results["cases"].append(case)
            print(f"{name:15s} {sig_name:6s} reference error (100x vs 200x): "
                  f"{ref_err['max_err_pos_m']:.2e} m")
    print()
    hdr = (f"{'machine':15s} {'signal':6s} {'method':17s} {'sub':>3s} {'median us':>10s} "
           f"{'p99 us':>8s} {'max pos err m':>14s} {'max theta err':>14s}")
    print(hdr)
    print("-" * len(hdr))
    for name, sig_name, r in rows:
        sub = str(r["substeps"]) if r["substeps"] else "-"
        print(f"{name:15s} {sig_name:6s} {r['method']:17s} {sub:>3s} {r['median_us']:10.1f} "
              f"{r['p99_us']:8.1f} {r['max_err_pos_m']:14.3e} {r['max_err_theta_rad']:14.3e}")
    out = Path(__file__).resolve().parent / "results" / "bench_plant.json"
    write_json_atomic(out, results, indent=2, sort_keys=False)
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
