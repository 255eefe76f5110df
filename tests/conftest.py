"""Fixtures shared by the test modules: the shipped machines, the test scenarios' folder.

Stand-in axis problems (made-up, gantry-sized) live in :mod:`mpc_gantry.testing.standins`, so
that the benchmarks use the same ones without importing the tests.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from mpc_gantry.machine.parameters import Machine, load_machine

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session", autouse=True)
def private_set_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Every test session (every pytest-xdist worker) caches set banks in a folder of its own:
    a test never reuses a bank from the user's cache or from a session before it, and two workers
    never write the same bank."""
    old = os.environ.get("MPC_GANTRY_CACHE")
    cache = tmp_path_factory.mktemp("mpc_gantry_cache")
    os.environ["MPC_GANTRY_CACHE"] = str(cache)
    yield cache
    if old is None:
        os.environ.pop("MPC_GANTRY_CACHE", None)
    else:
        os.environ["MPC_GANTRY_CACHE"] = old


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
