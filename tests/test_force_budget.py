"""The force budget: each term against a hand computation from the declared numbers."""

from __future__ import annotations

import dataclasses
import math

import pytest

from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import load_machine
from mpc_gantry.machine.uncertainty import parse_uncertainty
from mpc_gantry.models.force_budget import Envelope, force_budget

ENV = Envelope(x_abs=0.055, half_segment=0.0024, x_dot=0.8, y_dot=0.9, theta=5e-5,
               theta_dot=0.2, d_theta_ddot=4.0, Ts=1e-3)


@pytest.fixture(scope="module")
def cp():
    return load_machine("yuan2019_laser").control_params()


def _unc(cp, table):
    return parse_uncertainty(table, dataclasses.asdict(cp))


def _term(budget, axis, name):
    (t,) = [t for t in budget.terms if t.axis == axis and t.term == name]
    return t.value


def test_a_force_constant_range_costs_its_share_of_the_largest_current(cp):
    b = force_budget(cp, _unc(cp, {"kx": {"rel": 0.05, "source": "a"},
                                   "ky": {"rel": 0.05, "source": "a"}}), ENV)
    # 5 % of 60 N/A at 10 A over 35 kg; 5 % of 100 N/A at 10 A on each of two drives.
    assert _term(b, "x", "acceleration per ampere kx/Me") == pytest.approx(0.05 * 60 / 35 * 10)
    assert _term(b, "y.F_d1", "force constant ky (both drives)") == pytest.approx(2 * 5 * 10)
    assert _term(b, "y.F_d2", "force constant ky (torque)") == pytest.approx(2 * 0.75 * 5 * 10)


def test_a_lighter_head_raises_the_acceleration_per_ampere_most(cp):
    b = force_budget(cp, _unc(cp, {"Me": {"rel": 0.05, "source": "a"}}), ENV)
    assert _term(b, "x", "acceleration per ampere kx/Me") == pytest.approx(
        60 / 35 * (1 / 0.95 - 1) * 10)


def test_stiffness_and_inertia_ranges_act_through_the_angle_and_the_contract(cp):
    b = force_budget(cp, _unc(cp, {"kr": {"rel": 0.10, "source": "a"},
                                   "J0": {"rel": 0.05, "source": "a"}}), ENV)
    assert _term(b, "y.F_d2", "torsional stiffness kr") == pytest.approx(
        2 * 0.10 * cp.kr * ENV.theta)
    assert _term(b, "y.F_d2", "inertia J0") == pytest.approx(
        0.05 * cp.J0 * ENV.d_theta_ddot / cp.d)


def test_detents_and_named_forces_add_on_their_drives_and_as_torque(cp):
    b = force_budget(cp, _unc(cp, {
        "detent_y1": {"amplitude": 10.0, "pitch": 0.024, "source": "a"},
        "detent_y2": {"amplitude": 10.0, "pitch": 0.024, "source": "a"},
        "forces": {"chain": {"drive": "y2", "amplitude": 3.0, "source": "a"}},
    }), ENV)
    assert _term(b, "y.F_d1", "detent and named forces") == pytest.approx(23.0)
    assert _term(b, "y.F_d2", "detent and named forces (torque)") == pytest.approx(0.75 * 23.0)


def test_an_exact_machine_keeps_only_the_contract_and_the_nonlinear_couplings(cp):
    b = force_budget(cp, _unc(cp, None), ENV)
    for t in b.terms:
        if "uncertainty" in t.source and "machine" not in t.source:
            assert t.value == 0.0, t
    # The Coriolis term by hand: 2 Me x_dot theta_dot.
    assert _term(b, "y.F_d1", "Coriolis 2 Me x_dot_m theta_dot") == pytest.approx(
        2 * 35 * 0.8 * 0.2)
    assert b.head_box == pytest.approx(4.0 + 0.055 * 0.2**2 + _ydd(cp) * math.sin(5e-5))


def _ydd(cp):
    lever = ENV.y_dot + cp.L * ENV.theta_dot
    return (2 * cp.ky * cp.iy_max + (cp.by1 + cp.by2) * lever) / cp.Mt


def test_the_safety_factor_scales_every_channel_and_must_not_shrink_it(cp):
    u = _unc(cp, {"ky": {"rel": 0.05, "source": "a"}})
    b1, b2 = force_budget(cp, u, ENV), force_budget(cp, u, ENV, safety_factor=1.5)
    assert b2.beam_box[0] == pytest.approx(1.5 * b1.beam_box[0])
    assert b2.head_box == pytest.approx(1.5 * b1.head_box)
    assert b2.covers(b1) and not b1.covers(b2)
    with pytest.raises(InputError, match="sets.safety_factor"):
        force_budget(cp, u, ENV, safety_factor=0.9)


def test_the_budget_table_lists_every_term_with_axis_value_unit_and_source(cp):
    b = force_budget(cp, _unc(cp, {"Me": {"rel": 0.02, "source": "a"}}), ENV)
    rows = b.to_list()
    assert {"axis", "term", "value", "unit", "source"} <= set(rows[0])
    totals = [r for r in rows if r["term"].startswith("total")]
    assert [r["axis"] for r in totals] == ["x", "y.F_d1", "y.F_d2"]
    assert totals[1]["value"] == pytest.approx(b.beam_box[0])


def test_a_negative_envelope_is_refused_naming_the_field():
    with pytest.raises(InputError, match="envelope.theta"):
        dataclasses.replace(ENV, theta=-1e-5)
