"""Encoders only: the controller sees readings and its own inputs, and the W of the measured
state (velocities rebuilt from two readings) contains what a plant produces (docs/theory.md
§5.5)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm

from mpc_gantry.control.estimation import DeadbeatVelocity
from mpc_gantry.control.interface import Feedback
from mpc_gantry.models.disturbance import measured_residual_set, velocity_error_bound
from mpc_gantry.models.lti import AxisModel, SegmentGrid, SwitchedBank
from mpc_gantry.models.measured_state import velocity_indices
from mpc_gantry.workflows.runs import build_plant, build_trajectory, load_scenario_machine
from mpc_gantry.workflows.scenario import load_scenario
from mpc_gantry.workflows.simulation import simulate


def test_the_feedback_carries_encoder_readings_and_nothing_else():
    names = {f.name for f in dataclasses.fields(Feedback)}
    assert names == {"k", "x_m", "y_N", "theta", "y_1", "y_2"}


class _Recorder:
    """Wraps a controller and keeps every feedback and input of a run."""

    def __init__(self, inner):
        self.inner, self.name = inner, inner.name
        self.feedback: list[Feedback] = []
        self.next_feedback: list[Feedback] = []
        self.inputs: list[np.ndarray] = []

    def reset(self, traj, machine):
        self.inner.reset(traj, machine)

    def control(self, fb):
        u, info = self.inner.control(fb)
        self.feedback.append(fb)
        self.inputs.append(np.array(u, float))
        return u, info

    def observe(self, fb):
        self.next_feedback.append(fb)
        return self.inner.observe(fb)


@pytest.mark.slow
def test_the_controller_never_sees_the_plant_state(circle_7seg, tmp_path):
    """Replaying a run's readings into a fresh controller, with no plant at all, gives the same
    inputs bit for bit: the inputs are a function of the readings (and the controller's own
    memory) only."""
    from mpc_gantry.workflows.certification import certify

    cert = certify(str(circle_7seg), cache_dir=tmp_path / "sets", compare=False)
    sc = load_scenario(str(circle_7seg))
    m = load_scenario_machine(sc)
    traj = build_trajectory(sc)
    from mpc_gantry.workflows.runs import make_controller

    rec = _Recorder(make_controller("mpc", sc, m, cert.pair))
    simulate(build_plant(sc, m), rec, traj, m)
    replay = make_controller("mpc", sc, m, cert.pair)
    replay.reset(traj, m)
    K = min(len(rec.feedback), 400)
    for k in range(K):
        u, _ = replay.control(rec.feedback[k])
        assert np.array_equal(np.asarray(u, float), rec.inputs[k])
        replay.observe(rec.next_feedback[k])


def _bank(laser) -> SwitchedBank:
    return SwitchedBank.build(laser.control_params(), 1e-3, SegmentGrid(-0.055, 0.055, 3))


def _simulate_linear(model: AxisModel, w_box, e_pos, steps, rng, u_max=3.0):
    """The model's own continuous plant with inputs held, a force that switches sign at random
    instants within each sample (|w_j| = w_box_j), and readings off by up to e_pos: returns the
    true states, the readings and the known inputs (scaled units)."""
    n, m = model.Ac.shape[0], model.Bc.shape[1]
    q = model.Bc_w.shape[1]
    s = model.plant_scale
    Si = np.diag(1.0 / s)
    sub = 20
    Aug = np.zeros((n + m + q, n + m + q))
    Aug[:n, :n] = model.Ac
    Aug[:n, n:n + m] = model.Bc
    Aug[:n, n + m:] = model.Bc_w
    E = expm(Aug * model.Ts / sub)
    pos, _ = velocity_indices(model)
    xi = np.zeros(n)  # SI
    states, readings, g = [], [], []
    for _k in range(steps):
        states.append(Si @ xi)
        readings.append((Si @ xi)[pos] + rng.uniform(-1, 1, pos.size) * e_pos)
        u = rng.uniform(-u_max, u_max, m)
        g.append(model.Bd @ u)
        sign = rng.choice([-1.0, 1.0], q)
        for _j in range(sub):
            if rng.random() < 0.15:
                sign = -sign
            z = E @ np.concatenate([xi, u, sign * np.asarray(w_box)])
            xi = z[:n]
    return np.array(states), np.array(readings), np.array(g)


@pytest.mark.parametrize("axis", ["head", "beam"])
def test_rebuilt_velocity_is_exact_on_the_nominal_model_without_errors(laser, axis):
    bank = _bank(laser)
    model = bank.head if axis == "head" else bank.beams[1]
    q = model.Bc_w.shape[1]
    rng = np.random.default_rng(1)
    states, _, g = _simulate_linear(model, np.zeros(q), 0.0, 30, rng)
    pos, vel = velocity_indices(model)
    est = DeadbeatVelocity()
    est.start(model, states[0][pos])
    for k in range(1, 30):
        xi = est.advance(model, states[k][pos], g[k - 1])
        assert np.allclose(xi[vel], states[k][vel], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("axis", ["head", "beam"])
def test_the_measured_residual_stays_in_w_and_uses_most_of_it(laser, axis):
    """On the model's own plant with a sign-switching force at its bound and reading errors at
    theirs, the residual the controller computes stays inside W and uses a fair part of it; the
    rebuilt velocity's error stays inside its bound and uses most of it; the residual's velocity
    part is A_vv A_pv^-1 times its position part (W lives in the positions)."""
    cp = laser.control_params()
    bank = _bank(laser)
    e = 0.5 * cp.encoder_m / 1e-6
    if axis == "head":
        model, w_box, e_pos = bank.head, np.array([4.0]), np.array([e])
    else:
        model, w_box, e_pos = bank.beams[1], np.array([16.0, 2.2]), np.array([e, e / cp.L])
    W = measured_residual_set(model, w_box, e_pos)
    dv_bound = velocity_error_bound(model, w_box, e_pos)
    rng = np.random.default_rng(7)
    states, readings, g = _simulate_linear(model, w_box, e_pos, 1500, rng)
    pos, vel = velocity_indices(model)
    est = DeadbeatVelocity()
    est.start(model, readings[0])
    xi_prev = est.state
    util, dv = [], []
    for k in range(1, len(readings)):
        xi = est.advance(model, readings[k], g[k - 1])
        if k >= 3:  # the first estimates start from rest, not from two readings
            r = xi - model.Ad @ xi_prev - g[k - 1]
            util.append(W.utilisation(r))
            lift = W.lift_matrix
            assert np.allclose(r, lift @ r[pos], atol=1e-9)
            dv.append(np.abs(xi[vel] - states[k][vel]) / dv_bound)
        xi_prev = xi
    assert max(util) <= 1.0
    assert max(util) > 0.5
    dv_a = np.array(dv)
    assert dv_a.max() <= 1.0
    assert dv_a.max(axis=0).min() > 0.5


def test_w_of_the_measured_state_lives_in_the_positions(laser):
    bank = _bank(laser)
    W = measured_residual_set(bank.beams[0], np.array([10.0, 1.0]), np.array([0.05, 0.07]),
                              previous=bank.beams)
    assert W.W_A.shape[1] == 2 and W.names == ("r_y_N", "r_theta")
    assert W.lift_matrix.shape == (4, 2)
    # a switch brings another model's estimate: the set covers every model as the previous one
    alone = measured_residual_set(bank.beams[0], np.array([10.0, 1.0]), np.array([0.05, 0.07]))
    assert np.all(W.W_b >= alone.W_b - 1e-12)
