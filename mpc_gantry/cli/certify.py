"""The ``certify`` and ``tolerance`` subcommands: certify a cut (sets, closed loop, report), and
search the smallest certifiable contour tolerance of a scenario."""

from __future__ import annotations

import argparse
import json

from mpc_gantry.cli.exit_codes import EXIT_FAIL, EXIT_OK
from mpc_gantry.cli.part_options import add_part_options, part_scenario_from_args
from mpc_gantry.cli.progress import Progress

__all__ = ["register"]


def _cmd_certify_part(args: argparse.Namespace) -> int:
    from mpc_gantry.reports.certification import write_report
    from mpc_gantry.workflows.part_certification import certify_part_scenario

    sc = part_scenario_from_args(args)
    prog = Progress(args.quiet)
    pc = certify_part_scenario(sc, cache_dir=args.cache, progress=prog)
    prog.done()
    html, js = write_report(pc, args.out)
    s = pc.summary()
    print(f"{s['verdict']}: {sc.name} on {s['machine']} (eps_c "
          f"{sc.tolerance.eps_c * 1e3:.4g} mm)")
    for c in s["part"]["contours"]:
        print(f"  {c['origin']}: feed {c['feed_m_s'] * 6e4:.5g} mm/min, certified bound "
              f"{c['drawing_bound_m'] * 1e3:.4g} mm, achieved {c['achieved_m'] * 1e3:.4g} mm")
    for r in s["reasons"]:
        print(f"  - {r}")
    print(f"report: {html}\nsummary: {js}")
    return EXIT_OK if s["verdict"] == "PASS" else EXIT_FAIL


def _is_part_scenario(name: str | None) -> bool:
    from mpc_gantry.workflows.scenario import load_scenario

    return name is not None and load_scenario(name).path.kind == "part"


def _cmd_certify(args: argparse.Namespace) -> int:
    # the API is imported when the subcommand runs, so that ``mpc-gantry --help`` stays fast
    from mpc_gantry.errors import InputError
    from mpc_gantry.reports.certification import write_report
    from mpc_gantry.workflows.certification import certify

    if args.part is not None or args.machine is not None or _is_part_scenario(args.scenario):
        return _cmd_certify_part(args)
    if args.scenario is None:
        raise InputError("scenario", None, "a scenario, or --part FILE --machine NAME")
    prog = Progress(args.quiet)
    cert = certify(args.scenario, cache_dir=args.cache, progress=prog,
                   compare=not args.no_compare, rebuild=args.rebuild, margin=args.margin)
    prog.done()
    html, js = write_report(cert, args.out)
    s = cert.summary()
    b, a = s["bounds"], s["achieved"]
    print(f"{s['verdict']}: {cert.scenario.name} on {s['machine']}")
    print(f"  certified contour bound {b['certified_contour_bound_m'] * 1e3:.4g} mm "
          f"({b['bound_kind']}); tolerance {b['eps_c_m'] * 1e3:.4g} mm")
    print(f"  achieved max contour error {a['max_contour_error_m'] * 1e3:.4g} mm, "
          f"|e_x| {a['max_abs_ex_m'] * 1e3:.4g} mm, |e_y| {a['max_abs_ey_m'] * 1e3:.4g} mm")
    print(f"  worst disturbance utilisation {s['disturbance']['max_utilisation']:.1%}")
    for r in s["reasons"]:
        print(f"  - {r}")
    print(f"report: {html}\nsummary: {js}")
    return EXIT_OK if s["verdict"] == "PASS" else EXIT_FAIL


def _cmd_tolerance(args: argparse.Namespace) -> int:
    from mpc_gantry.workflows.certification import smallest_tolerance

    prog = Progress(args.quiet)
    res = smallest_tolerance(args.scenario, rel_tol=args.rel_tol, progress=prog)
    prog.done()
    print(json.dumps(res, indent=2))
    return EXIT_OK


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``certify SCENARIO --out DIR`` and ``tolerance SCENARIO``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers`` returned; each subcommand sets ``func``.
    """
    c = subparsers.add_parser("certify", help="certify a cut: sets, closed loop, report")
    add_part_options(c)
    c.add_argument("--out", required=True, help="directory for report.html and summary.json")
    c.add_argument("--cache", default=None, help="set-bank cache directory")
    c.add_argument("--rebuild", action="store_true", help="recompute the set bank")
    c.add_argument("--no-compare", action="store_true", help="skip the baseline runs")
    c.add_argument("--margin", action="store_true",
                   help="also search the robustness margin lambda* of the declared uncertainty")
    c.set_defaults(func=_cmd_certify)

    t = subparsers.add_parser("tolerance",
                              help="smallest certifiable contour tolerance (bisection)")
    t.add_argument("scenario")
    t.add_argument("--rel-tol", type=float, default=0.05, help="relative bracket width")
    t.set_defaults(func=_cmd_tolerance)
