"""The ``feed`` subcommand: the fastest certified feed of a part and of each of its contours
(docs/part_programs.md, "The fastest certified feed"); the certificate at that feed is written
as the report."""

from __future__ import annotations

import argparse

from mpc_gantry.cli.exit_codes import EXIT_FAIL, EXIT_OK

__all__ = ["register"]


def _cmd_feed(args: argparse.Namespace) -> int:
    # the API is imported when the subcommand runs, so that ``mpc-gantry --help`` stays fast
    from mpc_gantry.reports.certification import write_report
    from mpc_gantry.workflows.part_certification import (
        part_base_scenario,
        part_of_scenario,
        part_scenario,
    )
    from mpc_gantry.workflows.part_feed import contour_program, fastest_feed

    say = (lambda msg: None) if args.quiet else (lambda msg: print(f"[mpc-gantry] {msg}"))
    base = part_base_scenario(args.scenario, args.machine, args.eps_c)
    sc = part_scenario(base, args.part, eps_c=args.eps_c, feed=args.feed, offset=args.offset,
                       corners=args.corners, corner_tolerance=args.corner_tol)
    part = fastest_feed(sc, cache_dir=args.cache, progress=say)
    found = [part]
    if not args.no_contours:
        prog = part_of_scenario(sc)[0]
        for i, m in enumerate(prog.moves):
            if m.cut:
                found.append(fastest_feed(sc, program=contour_program(prog, i), label=m.origin,
                                          cache_dir=args.cache, progress=say))
    for r in found:
        if r.feed is None:
            print(f"{r.label}: no certified feed down to the search's smallest scale")
        else:
            above = (f"; {r.above * 6e4:.5g} mm/min does not certify" if r.above is not None
                     else " (the machine's speed limit)")
            print(f"{r.label}: fastest certified feed {r.feed * 6e4:.5g} mm/min "
                  f"({r.feed:.4g} m/s){above}; {len(r.trials)} trials")
    if part.certification is None:
        return EXIT_FAIL
    pc = part.certification
    pc.fastest_feed = [r.to_dict() for r in found]
    html, js = write_report(pc, args.out)
    print(f"report (the part at its fastest certified feed): {html}\nsummary: {js}")
    return EXIT_OK


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``feed --part FILE --machine NAME --eps-c M --out DIR``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers`` returned; each subcommand sets ``func``.
    """
    f = subparsers.add_parser("feed", help="fastest certified feed of a part (bisection)")
    f.add_argument("scenario", nargs="?", default=None,
                   help="a part scenario, or the settings for --part")
    f.add_argument("--part", default=None, help="part program (.nc .gcode .ngc .dxf)")
    f.add_argument("--machine", default=None, help="machine (its scenarios/parts/NAME.toml)")
    f.add_argument("--eps-c", type=float, default=None,
                   help="contour tolerance [m] (required unless a scenario gives it)")
    f.add_argument("--feed", type=float, default=None,
                   help="starting feed of every cut [m/s] (default: the program's F)")
    f.add_argument("--offset", type=float, nargs=2, default=None, metavar=("X", "Y"),
                   help="placement of the part's origin on the bed [m]")
    f.add_argument("--corners", choices=("stop", "blend"), default=None)
    f.add_argument("--corner-tol", type=float, default=None, help="corner allowance [m]")
    f.add_argument("--no-contours", action="store_true", help="search the whole part only")
    f.add_argument("--out", required=True, help="directory for report.html and summary.json")
    f.add_argument("--cache", default=None, help="set-bank cache directory")
    f.set_defaults(func=_cmd_feed)
