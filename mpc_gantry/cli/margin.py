"""The ``margin`` subcommand: the robustness margin lambda* of a scenario's declared
uncertainty (the largest scale of it with a verified set pair inside the tolerances)."""

from __future__ import annotations

import argparse
import json

from mpc_gantry.cli.exit_codes import EXIT_OK
from mpc_gantry.cli.progress import Progress

__all__ = ["register"]


def _cmd_margin(args: argparse.Namespace) -> int:
    # the API is imported when the subcommand runs, so that ``mpc-gantry --help`` stays fast
    from mpc_gantry.workflows.margin import (
        contract_search,
        load_uncertainty_file,
        robustness_margin,
    )

    table = load_uncertainty_file(args.uncertainty) if args.uncertainty else None
    prog = Progress(args.quiet)
    if args.contracts:
        res = contract_search(args.scenario, args.contracts, uncertainty=table,
                              rel_tol=args.rel_tol, lambda_max=args.lambda_max, progress=prog)
        prog.done()
        print(json.dumps(res, indent=2))
        return EXIT_OK
    res = robustness_margin(args.scenario, uncertainty=table, rel_tol=args.rel_tol,
                            lambda_max=args.lambda_max, progress=prog,
                            ceiling=not args.no_ceiling,
                            any_contract_at=args.any_contract_at)
    prog.done()
    print(json.dumps(res, indent=2))
    return EXIT_OK


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``margin SCENARIO [--uncertainty FILE] [--rel-tol X] [--lambda-max X] [--no-ceiling]
    [--any-contract-at X]
    [--contracts C ...]``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers`` returned; the subcommand sets ``func``.
    """
    m = subparsers.add_parser(
        "margin", help="robustness margin: the largest scale of the declared uncertainty "
                       "that still certifies (bisection, verified answer)")
    m.add_argument("scenario")
    m.add_argument("--uncertainty", default=None,
                   help="TOML file with an [uncertainty] table overriding the declared one")
    m.add_argument("--rel-tol", type=float, default=0.05, help="relative bracket width")
    m.add_argument("--lambda-max", type=float, default=64.0, help="largest scale tried")
    m.add_argument("--no-ceiling", action="store_true",
                   help="skip the holding test (the scale no controller can certify)")
    m.add_argument("--any-contract-at", type=float, default=None, metavar="LAMBDA",
                   help="also ask whether every contract w_contract between the axes is "
                        "proven out of reach at this scale (a few minutes more)")
    m.add_argument("--contracts", type=float, nargs="+", default=None, metavar="C",
                   help="instead: lambda* for each of these contracts w_contract [m/s^2] and "
                        "the best (one margin search each, no ceiling)")
    m.set_defaults(func=_cmd_margin)
