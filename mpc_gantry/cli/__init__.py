"""The ``mpc-gantry`` command line: one module per subcommand, a thin layer over the Python API."""

from mpc_gantry.cli.main import main

__all__ = ["main"]
