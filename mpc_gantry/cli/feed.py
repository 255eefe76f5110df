"""The ``feed`` subcommand: the fastest certified feed of a part and of each of its contours
(docs/part_programs.md, "The fastest certified feed"); the certificate at that feed is written
as the report."""

from __future__ import annotations

import argparse

from mpc_gantry.cli.exit_codes import EXIT_FAIL, EXIT_OK
from mpc_gantry.cli.part_options import add_part_options, part_scenario_from_args

__all__ = ["register"]


def _cmd_feed(args: argparse.Namespace) -> int:
    # the API is imported when the subcommand runs, so that ``mpc-gantry --help`` stays fast
    from mpc_gantry.reports.certification import write_report
    from mpc_gantry.workflows.part_certification import part_of_scenario
    from mpc_gantry.workflows.part_feed import contour_program, fastest_feed

    say = (lambda msg: None) if args.quiet else (lambda msg: print(f"[mpc-gantry] {msg}"))
    sc = part_scenario_from_args(args)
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
    add_part_options(f)
    f.add_argument("--no-contours", action="store_true", help="search the whole part only")
    f.add_argument("--out", required=True, help="directory for report.html and summary.json")
    f.add_argument("--cache", default=None, help="set-bank cache directory")
    f.set_defaults(func=_cmd_feed)
