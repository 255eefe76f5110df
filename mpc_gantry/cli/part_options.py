"""The options that place a part program on a machine, shared by ``certify`` and ``feed``
(docs/part_programs.md): one definition, so the two subcommands cannot drift apart."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_part_options", "part_scenario_from_args"]


def add_part_options(parser: argparse.ArgumentParser) -> None:
    """Add ``SCENARIO``, ``--part``, ``--machine``, ``--eps-c``, ``--feed``, ``--offset``,
    ``--corners`` and ``--corner-tol`` to a subcommand.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument("scenario", nargs="?", default=None,
                        help="scenario file or name (a part scenario, or the settings for "
                             "--part)")
    parser.add_argument("--part", default=None,
                        help="part program (.nc .gcode .ngc .dxf; docs/part_programs.md)")
    parser.add_argument("--machine", default=None,
                        help="machine of the part (its template scenarios/parts/NAME.toml "
                             "gives the settings when no scenario is named)")
    parser.add_argument("--eps-c", type=float, default=None,
                        help="contour tolerance [m] (required unless a scenario gives it)")
    parser.add_argument("--feed", type=float, default=None,
                        help="feed of every cut [m/s] (default: the program's F; required "
                             "for DXF)")
    parser.add_argument("--offset", type=float, nargs=2, default=None, metavar=("X", "Y"),
                        help="placement of the part's origin on the bed [m]")
    parser.add_argument("--corners", choices=("stop", "blend"), default=None,
                        help="stop at every corner, or blend corners between lines")
    parser.add_argument("--corner-tol", type=float, default=None,
                        help="corner allowance [m] of --corners blend")


def part_scenario_from_args(args: argparse.Namespace) -> Any:
    """The part scenario the options of :func:`add_part_options` describe.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options.

    Returns
    -------
    Scenario
        The part placed on its machine (:func:`~mpc_gantry.workflows.part_certification.
        part_scenario`).
    """
    # the API is imported when the subcommand runs, so that ``mpc-gantry --help`` stays fast
    from mpc_gantry.workflows.part_certification import part_base_scenario, part_scenario

    base = part_base_scenario(args.scenario, args.machine, args.eps_c)
    return part_scenario(base, args.part, eps_c=args.eps_c, feed=args.feed, offset=args.offset,
                         corners=args.corners, corner_tolerance=args.corner_tol)
