"""Fixtures shared by the test modules: the shipped machines, the test scenarios' folder.

Stand-in axis problems (made-up, gantry-sized) live in :mod:`mpc_gantry.testing.standins`, so
that the benchmarks use the same ones without importing the tests.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mpc_gantry.machine.parameters import Machine, load_machine

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """``tests/data``: the small test scenarios."""
    return DATA


@pytest.fixture(scope="session")
def circle_7seg() -> Path:
    """Yuan's circle with 7 segment models instead of 23 (fast set computation)."""
    return DATA / "yuan2019_circle_7seg.toml"


@pytest.fixture(scope="session")
def laser() -> Machine:
    """The shipped laser cutter of Yuan et al."""
    return load_machine("yuan2019_laser")


@pytest.fixture(scope="session")
def etel() -> Machine:
    """The shipped ETEL H-gantry of García-Herreros et al."""
    return load_machine("etel_hgantry")
