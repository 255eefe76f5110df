"""Shared fixtures: stand-in gantry problems and their sets (computed once per session)."""

from __future__ import annotations

import numpy as np
import pytest

from invariant_sets import lqr_gain, max_rci, rpi_inner
from mpc_gantry.testing.standins import beam_axis, head_axis

HEAD_Q = np.diag([1.0, 1e-2, 1e-2])
BEAM_Q = np.diag([1.0, 1.0, 1e-2, 1e-2, 1e-2])


def head_gains(sys):
    K = lqr_gain(sys.F, sys.G, HEAD_Q, np.eye(1) * 1e2, discount=0.999)
    # feedforward i = M a / k (SI), a in m/s², i in A
    K_a = np.array([[35.0 / 60.0]])
    return K, K_a


def beam_gains(sys):
    K = lqr_gain(sys.F, sys.G, BEAM_Q, np.eye(2) * 1e2, discount=0.999)
    K_a = np.array([[185.0 / 200.0], [185.0 / 200.0]])
    return K, K_a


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
