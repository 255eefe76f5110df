"""The closed-loop runner itself: logging and event bookkeeping."""

import numpy as np

from mpc_gantry.control.baselines import IndependentAxisControl
from mpc_gantry.machine.parameters import load_machine
from mpc_gantry.workflows.runs import build_plant, build_trajectory
from mpc_gantry.workflows.scenario import load_scenario
from mpc_gantry.workflows.simulation import simulate


class _Reporting(IndependentAxisControl):
    """The industrial baseline, reporting an event from both hooks every 100 steps."""

    def control(self, fb):
        u, info = super().control(fb)
        info = dict(info)
        info["events"] = [f"control {fb.k}"] if fb.k % 100 == 0 else []
        return u, info

    def observe(self, fb_next):
        post = dict(super().observe(fb_next))
        post["events"] = [f"observe {fb_next.k}"] if fb_next.k % 100 == 0 else []
        post["k_seen"] = fb_next.k
        return post


def test_events_from_both_hooks_are_kept_and_logs_align():
    sc = load_scenario("yuan2019_circle")
    machine = load_machine(sc.machine)
    traj = build_trajectory(sc)
    res = simulate(build_plant(sc, machine), _Reporting(), traj, machine)
    K = traj.p.shape[0] - 1
    assert sum(e.startswith("control") for e in res.events) == len(range(0, K, 100))
    assert sum(e.startswith("observe") for e in res.events) == len(range(100, K + 1, 100))
    np.testing.assert_array_equal(res.log["k_seen"], np.arange(1, K + 1))
    # the tool point follows the exact kinematics of the logged state
    d = machine.control_params().d
    xm, th = res.q[:, 0], res.q[:, 2]
    np.testing.assert_allclose(res.tool[:, 0], xm * np.cos(th) + d * np.sin(th), atol=1e-12)
    np.testing.assert_allclose(res.p_ref[:, 0] - res.tool[:, 0], res.e_x, atol=1e-15)
