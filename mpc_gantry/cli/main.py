"""The ``mpc-gantry`` command line: a thin layer over the Python API.

Exit codes: 0 success / PASS, 1 certification FAIL (or a set that fails verification), 2 bad input
(unknown key, bad value, corrupted or stale set file, a tolerance that is not certifiable).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from mpc_gantry.errors import CacheError, InputError, NotCertifiableError

EXIT_OK, EXIT_FAIL, EXIT_INPUT = 0, 1, 2


class _Progress:
    """A one-line progress bar on stderr (no dependency; silent when stderr is not a TTY
    unless ``force``)."""

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.last = 0.0
        self.stage = None

    def __call__(self, stage: str, k: int = 0, K: int = 0) -> None:
        if self.quiet:
            return
        now = time.monotonic()
        if stage != self.stage:
            if self.stage is not None and self.tty:
                sys.stderr.write("\n")
            self.stage = stage
            if not self.tty:
                sys.stderr.write(f"[mpc-gantry] {stage}\n")
        if self.tty and (now - self.last > 0.1 or (K and k == K)):
            self.last = now
            if K:
                w = 30
                f = int(w * k / K)
                sys.stderr.write(f"\r{stage:<24} [{'#' * f}{'.' * (w - f)}] {k}/{K}")
            else:
                sys.stderr.write(f"\r{stage}")
            sys.stderr.flush()

    def done(self) -> None:
        if self.tty and not self.quiet and self.stage is not None:
            sys.stderr.write("\n")


def _cmd_sets_build(args) -> int:
    from mpc_gantry.machine.parameters import load_machine
    from mpc_gantry.sets.bank import compute_pair, save_pair
    from mpc_gantry.workflows.scenario import load_scenario

    sc = load_scenario(args.scenario)
    machine = load_machine(sc.machine)
    prog = _Progress(args.quiet)
    pair = compute_pair(sc, machine, progress=lambda m: prog(m))
    prog.done()
    save_pair(pair, args.out, sc, machine)
    b = pair.bounds
    print(f"wrote {1 + len(pair.beam.problem.models)} certificates to {args.out}")
    print(f"head set: {pair.head.n_facets} facets, verified={pair.head.verification['passed']}")
    print(f"beam set: {pair.beam.n_facets} facets, verified={pair.beam.verification['passed']} "
          f"for {len(pair.beam.problem.models)} segment models")
    print(f"certified |e_x| <= {b.ex * 1e3:.4g} mm, |e_y| <= {b.ey * 1e3:.4g} mm, "
          f"contour <= {b.euclidean * 1e3:.4g} mm (Euclidean), {b.lemma1 * 1e3:.4g} mm (Lemma 1)")
    return EXIT_OK


def _cmd_sets_verify(args) -> int:
    from invariant_sets.certificate import CertificateError, check_certificate, read_bank

    try:
        bank = read_bank(args.dir)
    except CertificateError as exc:
        raise CacheError(str(exc)) from None
    ok = True
    for cert in bank.certificates:
        res = check_certificate(cert.path)
        ok &= bool(res.passed)
        print(f"{cert.path.name}: {'PASS' if res.passed else 'FAIL'} "
              f"(worst margin {res.worst_margin:.3g}, {res.n_vertices} vertices, {res.n_lps} LPs)")
    sw = bank.manifest.get("bank_metadata", {}).get("switching", {})
    if sw:
        print(f"switching: {sw.get('method')}: verified={sw.get('verified')}")
        ok &= bool(sw.get("verified"))
    print("all sets verified" if ok else "VERIFICATION FAILED")
    return EXIT_OK if ok else EXIT_FAIL


def _cmd_certify(args) -> int:
    from mpc_gantry.reports.certification import write_report
    from mpc_gantry.workflows.certification import certify

    prog = _Progress(args.quiet)
    cert = certify(args.scenario, cache_dir=args.cache, progress=prog,
                   compare=not args.no_compare, rebuild=args.rebuild)
    prog.done()
    html, js = write_report(cert, args.out)
    s = cert.summary()
    b, a = s["bounds"], s["achieved"]
    print(f"{s['verdict']}: {sc_name(cert)} on {s['machine']}")
    print(f"  certified contour bound {b['certified_contour_bound_m'] * 1e3:.4g} mm "
          f"({b['bound_kind']}); tolerance {b['eps_c_m'] * 1e3:.4g} mm")
    print(f"  achieved max contour error {a['max_contour_error_m'] * 1e3:.4g} mm, "
          f"|e_x| {a['max_abs_ex_m'] * 1e3:.4g} mm, |e_y| {a['max_abs_ey_m'] * 1e3:.4g} mm")
    print(f"  worst disturbance utilisation {s['disturbance']['max_utilisation']:.1%}")
    for r in s["reasons"]:
        print(f"  - {r}")
    print(f"report: {html}\nsummary: {js}")
    return EXIT_OK if s["verdict"] == "PASS" else EXIT_FAIL


def sc_name(cert) -> str:
    return cert.scenario.name


def _cmd_simulate(args) -> int:
    import numpy as np

    from mpc_gantry.machine.parameters import load_machine
    from mpc_gantry.workflows.certification import build_plant, build_trajectory, make_controller
    from mpc_gantry.workflows.scenario import load_scenario
    from mpc_gantry.workflows.simulation import simulate

    sc = load_scenario(args.scenario)
    machine = load_machine(sc.machine)
    traj = build_trajectory(sc)
    pair = None
    if args.controller in ("mpc", "mpc-nosets"):
        from mpc_gantry.sets.bank import get_pair

        pair, _ = get_pair(sc, machine, args.cache)
    prog = _Progress(args.quiet)
    ctrl = make_controller(args.controller, sc, machine, pair)
    res = simulate(build_plant(sc, machine), ctrl, traj, machine, progress=lambda k, K:
                   prog(args.controller, k, K))
    prog.done()
    summ = res.summary()
    print(json.dumps({"scenario": sc.name, "controller": res.controller, **summ}, indent=2))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        tmp = out / ".simulation.npz.tmp"
        with open(tmp, "wb") as fh:
            np.savez(fh, t=res.t, q=res.q, qd=res.qd, u_cmd=res.u_cmd, u_applied=res.u_applied,
                     p_ref=res.p_ref, tool=res.tool, e_x=res.e_x, e_y=res.e_y,
                     contour=res.contour)
        tmp.replace(out / f"simulation_{args.controller}.npz")
    return EXIT_OK


def _cmd_tolerance(args) -> int:
    from mpc_gantry.workflows.certification import smallest_tolerance

    prog = _Progress(args.quiet)
    res = smallest_tolerance(args.scenario, rel_tol=args.rel_tol, progress=lambda m: prog(m))
    prog.done()
    print(json.dumps(res, indent=2))
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mpc-gantry",
        description="Certified contour tolerance for dual-drive gantries (bounded-error MPC).",
    )
    p.add_argument("--quiet", action="store_true", help="no progress output")
    sub = p.add_subparsers(dest="cmd", required=True)

    sets = sub.add_parser("sets", help="build or verify an invariant-set bank")
    ss = sets.add_subparsers(dest="sets_cmd", required=True)
    b = ss.add_parser("build", help="compute, verify and store the set bank of a scenario")
    b.add_argument("scenario", help="scenario name (scenarios/NAME.toml) or path to a .toml")
    b.add_argument("--out", required=True, help="bank directory to write")
    b.set_defaults(func=_cmd_sets_build)
    v = ss.add_parser("verify", help="re-verify every certificate of a bank from the files alone")
    v.add_argument("dir", help="bank directory (with manifest.json)")
    v.set_defaults(func=_cmd_sets_verify)

    c = sub.add_parser("certify", help="certify a cut: sets, closed loop, report")
    c.add_argument("scenario")
    c.add_argument("--out", required=True, help="directory for report.html and summary.json")
    c.add_argument("--cache", default=None, help="set-bank cache directory")
    c.add_argument("--rebuild", action="store_true", help="recompute the set bank")
    c.add_argument("--no-compare", action="store_true", help="skip the baseline runs")
    c.set_defaults(func=_cmd_certify)

    s = sub.add_parser("simulate", help="run one controller in closed loop on the plant")
    s.add_argument("scenario")
    s.add_argument("--controller", default="mpc",
                   choices=["mpc", "mpc-nosets", "independent", "decoupling"])
    s.add_argument("--out", default=None, help="directory for the logged run (.npz)")
    s.add_argument("--cache", default=None)
    s.set_defaults(func=_cmd_simulate)

    t = sub.add_parser("tolerance", help="smallest certifiable contour tolerance (bisection)")
    t.add_argument("scenario")
    t.add_argument("--rel-tol", type=float, default=0.05, help="relative bracket width")
    t.set_defaults(func=_cmd_tolerance)

    # Subcommands that live with their own modules (campaign, identification).
    import importlib

    for mod in ("mpc_gantry.workflows.campaign", "mpc_gantry.commissioning.identification"):
        try:
            module = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise
            continue
        module.register_cli(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except InputError as exc:
        print(f"mpc-gantry: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except CacheError as exc:
        print(f"mpc-gantry: error: refused set bank: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except NotCertifiableError as exc:
        print(f"mpc-gantry: not certifiable: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("mpc-gantry: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
