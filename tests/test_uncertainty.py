"""The declared-uncertainty table of a machine file: what it means and what it refuses."""

from __future__ import annotations

import dataclasses

import pytest

from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import load_machine
from mpc_gantry.machine.uncertainty import parse_uncertainty


@pytest.fixture(scope="module")
def nominal():
    return dataclasses.asdict(load_machine("yuan2019_laser").control_params())


def test_relative_and_absolute_ranges_give_the_hand_computed_parameter_box(nominal):
    unc = parse_uncertainty({
        "Me": {"rel": 0.05, "source": "assumed"},
        "kr": {"rel": [-0.10, 0.05], "source": "assumed"},
        "bx": {"abs": 20.0, "unit": "N s/m", "source": "assumed"},
    }, nominal)
    box = unc.box(nominal)
    assert box["Me"] == pytest.approx((35.0 * 0.95, 35.0 * 1.05))
    assert box["kr"] == pytest.approx((nominal["kr"] * 0.90, nominal["kr"] * 1.05))
    assert box["bx"] == pytest.approx((nominal["bx"] - 20.0, nominal["bx"] + 20.0))


def test_scaling_multiplies_every_range_and_bound_but_not_the_delay(nominal):
    unc = parse_uncertainty({
        "Me": {"rel": 0.05, "source": "a"},
        "detent_y1": {"amplitude": 10.0, "pitch": 0.024, "source": "a"},
        "noise_bound": {"value": 2e-7, "unit": "m", "source": "a"},
        "delay": {"samples": 1, "fraction": 0.25, "source": "a"},
        "forces": {"cable_chain": {"drive": "y2", "amplitude": 4.0, "source": "a"}},
    }, nominal)
    s = unc.scaled(2.0)
    assert s.box(nominal)["Me"] == pytest.approx((35.0 * 0.9, 35.0 * 1.1))
    assert s.detents[0].amplitude == 20.0 and s.detents[0].pitch == 0.024
    assert s.noise_bound_m == pytest.approx(4e-7)
    assert s.forces[0].amplitude == 8.0
    assert s.delay.total == 1.25 and s.scale == 2.0
    d = s.to_dict(nominal)
    assert d["delay_samples"] == 1.25 and d["noise_bound_m"] == pytest.approx(4e-7)
    assert d["parameters"]["Me"]["low"] == pytest.approx(31.5)


def test_an_empty_table_declares_an_exact_machine(nominal):
    unc = parse_uncertainty(None, nominal)
    assert unc.parameters == {} and unc.noise_bound_m == 0.0 and unc.delay.total == 0.0


@pytest.mark.parametrize(
    ("table", "field"),
    [
        ({"Me": {"rel": -0.05, "source": "a"}}, "uncertainty.Me.rel"),
        ({"Me": {"rel": [0.05, -0.05], "source": "a"}}, "uncertainty.Me.rel[0]"),
        ({"Me": {"rel": [-0.05], "source": "a"}}, "uncertainty.Me.rel"),
        ({"Me": {"rel": 1.0, "source": "a"}}, "uncertainty.Me"),
        ({"kx": {"abs": 60.0, "source": "a"}}, "uncertainty.kx"),
        ({"bx": {"abs": 1e3, "source": "a"}}, "uncertainty.bx"),
        ({"Me": {"rel": 0.05}}, "uncertainty.Me.source"),
        ({"Me": {"rel": 0.05, "abs": 1.0, "source": "a"}}, "uncertainty.Me"),
        ({"Me": {"rel": float("nan"), "source": "a"}}, "uncertainty.Me.rel"),
        ({"Me": {"rel": True, "source": "a"}}, "uncertainty.Me.rel"),
        ({"mass": {"rel": 0.05, "source": "a"}}, "uncertainty.mass"),
        ({"delay": {"samples": -1, "source": "a"}}, "uncertainty.delay.samples"),
        ({"delay": {"samples": 1.5, "source": "a"}}, "uncertainty.delay.samples"),
        ({"delay": {"samples": 0, "fraction": float("inf"), "source": "a"}},
         "uncertainty.delay.fraction"),
        ({"delay": {"samples": 0, "fraction": 1.0, "source": "a"}},
         "uncertainty.delay.fraction"),
        ({"noise_bound": {"value": -1e-7, "unit": "m", "source": "a"}},
         "uncertainty.noise_bound.value"),
        ({"noise_bound": {"value": 1e-7, "unit": "um", "source": "a"}},
         "uncertainty.noise_bound.unit"),
        ({"detent_z": {"amplitude": 1.0, "pitch": 0.02, "source": "a"}}, "uncertainty.detent_z"),
        ({"detent_x": {"amplitude": 1.0, "pitch": 0.0, "source": "a"}},
         "uncertainty.detent_x.pitch"),
        ({"forces": {"chain": {"drive": "z", "amplitude": 1.0, "source": "a"}}},
         "uncertainty.forces.chain.drive"),
        ({"coulomb_x": {"rel": 0.3, "source": "a"}}, "uncertainty.coulomb_x.rel"),
    ],
)
def test_bad_uncertainty_is_refused_naming_the_field(nominal, table, field):
    with pytest.raises(InputError) as exc:
        parse_uncertainty(table, nominal, source="test.toml")
    assert exc.value.field == field
    assert "test.toml" in str(exc.value)


def test_a_friction_range_may_reach_zero_but_a_mass_may_not(nominal):
    ok = parse_uncertainty({"bx": {"abs": nominal["bx"], "source": "a"}}, nominal)
    assert ok.box(nominal)["bx"][0] == 0.0
    with pytest.raises(InputError, match="> 0"):
        parse_uncertainty({"Me": {"abs": nominal["Me"], "source": "a"}}, nominal)
