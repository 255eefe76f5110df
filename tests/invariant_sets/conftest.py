"""Shared fixtures: stand-in gantry problems and their sets (computed once per session)."""

from __future__ import annotations

import pytest

from invariant_sets import max_rci, rpi_inner
from mpc_gantry.testing.standins import beam_axis, beam_gains, head_axis, head_gains

__all__ = ["beam_gains", "head_gains"]


@pytest.fixture(scope="session")
def head():
    return head_axis()


@pytest.fixture(scope="session")
def beam():
    return beam_axis()


@pytest.fixture(scope="session")
def head_rpi(head):
    sys, S, C = head
    K, K_a = head_gains(sys)
    return rpi_inner(sys, S, C, K=K, K_a=K_a)


@pytest.fixture(scope="session")
def head_max(head):
    sys, S, C = head
    return max_rci(sys, S, C, max_iter=100)


@pytest.fixture(scope="session")
def beam_rpi(beam):
    sys, S, C = beam
    K, K_a = beam_gains(sys)
    return rpi_inner(sys, S, C, K=K, K_a=K_a)
