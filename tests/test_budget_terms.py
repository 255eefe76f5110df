"""Each term of the force budget against the plant: the effect alone, at its declared size, is a
generalised force inside that term's share of the budget, and uses a fair part of it.

The effect alone is isolated exactly: along states and inputs of a real closed-loop run, the
high-fidelity plant with the effect and the nominal one are stepped from the same state with the
same input. The difference of their accelerations (over the sample), times the plant's own mass
matrix at that state, is the generalised force the effect adds; seen by the models it is, per
channel: the head's ``Q_x / Me`` [m/s^2], the beam's ``(Q_y, Q_theta - d Q_x)`` [N, N m] (the
head force enters the beam model as a known input, so its error is a torque through ``d``). Its
share of the budget is what the declared effect adds to the budget of the exact machine.

Why the force and not the one-step residual: a beam model is linearised at its segment's centre,
the plant at the head's true position, so the residual of a pure torque also has a translation
part ``Me (x_m - x_bar_m) theta_ddot``; the budget bounds that with its own segment-mismatch term,
over the *total* angular acceleration (the contract), not inside each effect's share.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mpc_gantry.machine.plant import DriveForce, GantryPlant, PlantOptions
from mpc_gantry.machine.uncertainty import parse_uncertainty
from mpc_gantry.models.force_budget import force_budget
from mpc_gantry.sets import compute_pair
from mpc_gantry.sets.envelope import apriori_envelope, encoder_error
from mpc_gantry.sets.problems import scenario_models
from mpc_gantry.workflows.campaign_run import perturbed_machine
from mpc_gantry.workflows.runs import build_plant, build_trajectory, make_controller
from mpc_gantry.workflows.scenario import load_scenario
from mpc_gantry.workflows.simulation import simulate

_DETENT = {"amplitude": 10.0, "pitch": 0.024, "source": "t"}
#: (declared entry, native parameter factors of the plant that has the effect, its drive forces)
EFFECTS: dict[str, tuple[dict, dict, tuple[DriveForce, ...]]] = {
    "force constant ky +5 %": ({"ky": {"rel": 0.05, "source": "t"}}, {"k_y": 1.05}, ()),
    "force constant kx +5 %": ({"kx": {"rel": 0.05, "source": "t"}}, {"k_x": 1.05}, ()),
    "joint stiffness kr +10 %": ({"kr": {"rel": 0.10, "source": "t"}}, {"k_r": 1.10}, ()),
    "viscous friction b_y +30 %": ({"by1": {"rel": 0.30, "source": "t"},
                                    "by2": {"rel": 0.30, "source": "t"}}, {"b_y": 1.30}, ()),
    "viscous friction b_x +30 %": ({"bx": {"rel": 0.30, "source": "t"}}, {"b_x": 1.30}, ()),
    # 1 % of the drives' peak forces at a 24 mm pitch (the issue's detent)
    "detents on the beam drives": ({"detent_y1": _DETENT, "detent_y2": _DETENT}, {},
                                   (DriveForce("y1", 10.0, 0.024), DriveForce("y2", 10.0, 0.024))),
    "detent on the head drive": ({"detent_x": {**_DETENT, "amplitude": 6.0}}, {},
                                 (DriveForce("x", 6.0, 0.024, phase=1.0),)),
    "a constant cable-chain force on drive 2": (
        {"forces": {"chain": {"drive": "y2", "amplitude": 5.0, "source": "t"}}}, {},
        (DriveForce("y2", -5.0),)),
}


@pytest.fixture(scope="module")
def visited(circle_7seg, laser):
    """States and inputs of the nominal closed loop on the 7-segment circle (every 10th step
    of the cut, after the lead-in has brought the beam to speed), and the same states with the
    beam angle at either end of the envelope the budget is bounded over.

    Why the second half: the circle turns the beam by about 4 urad, while the sets allow the
    angle of their constraints (theta_level plus a reading, 50 urad here); a term that grows
    with the angle (the joint stiffness kr) must cover that, and the circle alone would use a
    tenth of it. The angle is a coordinate of its own, so any value inside the envelope is a
    state of the plant the sets may hold; the inputs stay the run's.
    """
    sc = load_scenario(circle_7seg)
    pair = compute_pair(sc, laser)
    res = simulate(build_plant(sc, laser), make_controller("mpc", sc, laser, pair),
                   build_trajectory(sc), laser)
    idx = np.arange(50, res.u_applied.shape[0], 10)
    q, qd, u = res.q[idx], res.qd[idx], res.u_applied[idx]
    theta = apriori_envelope(sc, scenario_models(sc, laser), encoder_error(laser)).theta
    tilted = [q.copy(), q.copy()]
    tilted[0][:, 2], tilted[1][:, 2] = theta, -theta
    return (sc, pair, np.vstack([q, *tilted]), np.vstack([qd, qd, qd]), np.vstack([u, u, u]))


def _next(plant: GantryPlant, q, qd, u):
    plant.reset(q, qd)
    plant.step(u)
    return plant.q.copy(), plant.qd.copy()


@pytest.mark.parametrize("effect", sorted(EFFECTS))
def test_each_effect_alone_stays_inside_its_share_of_the_budget_and_uses_a_fair_part(
        effect, visited, laser):
    sc, _, Q, QD, U = visited
    table, factors, drive_forces = EFFECTS[effect]
    cp = laser.control_params()
    sm = scenario_models(sc, laser)
    env = apriori_envelope(sc, sm, encoder_error(laser))
    nominal = dataclasses.asdict(cp)
    with_effect = force_budget(cp, parse_uncertainty(table, nominal), env)
    exact = force_budget(cp, parse_uncertainty(None, nominal), env)
    share = np.array([with_effect.head_box - exact.head_box,
                      *np.subtract(with_effect.beam_box, exact.beam_box)])
    assert np.all(share >= 0) and np.any(share > 0)
    opts = PlantOptions(saturate=False, quantise=False)
    p_nom = GantryPlant(laser, sc.Ts, opts)
    p_eff = GantryPlant(perturbed_machine(laser, factors), sc.Ts,
                        dataclasses.replace(opts, drive_forces=drive_forces))
    worst = np.zeros(3)
    for q, qd, u in zip(Q, QD, U, strict=True):
        (_, qda), (_, qdb) = _next(p_nom, q, qd, u), _next(p_eff, q, qd, u)
        dQ = p_nom.mass_matrix(q) @ ((qdb - qda) / sc.Ts)  # the effect's generalised force
        seen = np.abs([dQ[0] / cp.Me, dQ[1], dQ[2] - cp.d * dQ[0]])
        worst = np.maximum(worst, seen)
    # Channels compared as forces (the head channel as Me * accel). A channel whose share is
    # below 1e-3 of the effect's largest share carries only second-order terms (the effect
    # changes the velocities within the sample, so the two plants' Coriolis terms differ
    # slightly, and the budget's coupling terms grow a little): there the effect may reach
    # 1e-3 of its largest force on top of that share.
    to_force = np.array([cp.Me, 1.0, 1.0])
    share_f, worst_f = share * to_force, worst * to_force
    carrying = share_f >= 1e-3 * share_f.max()
    for ch, name in enumerate(("head [m/s^2]", "beam F_d1 [N]", "beam F_d2 [N m]")):
        if carrying[ch]:
            assert worst[ch] <= share[ch], f"{effect}: {name} {worst[ch]:.4g} > {share[ch]:.4g}"
        else:
            assert worst_f[ch] <= share_f[ch] + 1e-3 * worst_f.max(), (effect, name, worst)
    use = max(worst[ch] / share[ch] for ch in range(3) if carrying[ch])
    assert use >= 0.2, f"{effect}: its share of the budget is vacuous (uses {use:.1%})"
