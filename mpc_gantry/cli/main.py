"""The ``mpc-gantry`` command line: the parser, the dispatch and the exit codes.

Each subcommand's parser and handler live in their own module of this package (``sets``,
``certify`` with ``tolerance``, ``simulate``, ``campaign``, ``commissioning`` with
``identify`` and ``experiments``); every handler is a thin layer over the Python API. This module
turns the errors that reach the user into one line on stderr and an exit code
(:mod:`mpc_gantry.cli.exit_codes`): 0 success / PASS, 1 certification FAIL (or a set that fails
verification), 2 bad input (unknown key, bad value, corrupted or stale set file, a tolerance that
is not certifiable), 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys

from mpc_gantry.cli import campaign, certify, commissioning, feed, margin, sets, simulate
from mpc_gantry.cli.exit_codes import EXIT_FAIL, EXIT_INPUT, EXIT_INTERRUPTED, EXIT_OK
from mpc_gantry.errors import CacheError, InputError, NotCertifiableError

__all__ = ["EXIT_FAIL", "EXIT_INPUT", "EXIT_OK", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand (each module's ``register``, in a fixed order).

    Returns
    -------
    argparse.ArgumentParser
        Its namespace's ``func`` is the handler of the chosen subcommand.
    """
    p = argparse.ArgumentParser(
        prog="mpc-gantry",
        description="Certified contour tolerance for dual-drive gantries (bounded-error MPC).",
    )
    p.add_argument("--quiet", action="store_true", help="no progress output")
    sub = p.add_subparsers(dest="cmd", required=True)
    for module in (sets, certify, feed, margin, simulate, campaign, commissioning):
        module.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (without the program name); None reads ``sys.argv``.

    Returns
    -------
    int
        The exit code (see the module docstring).
    """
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
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
