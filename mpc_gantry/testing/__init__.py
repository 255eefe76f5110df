"""Helpers for tests, benchmarks and examples (not used by the toolbox itself).

:mod:`mpc_gantry.testing.standins` holds the stand-in axis problems: made-up, gantry-sized
numbers with the real structure, so that the controller and the set library can be exercised
without a machine file.
"""

__all__: list[str] = []
