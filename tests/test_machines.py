"""Tests of machine-file loading, validation and the mapping to ControlParams."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import (
    MACHINE_DIR,
    available_machines,
    load_machine,
    machine_from_dict,
)


def _doc(name: str) -> dict:
    with open(MACHINE_DIR / f"{name}.toml", "rb") as fh:
        return tomllib.load(fh)


def test_shipped_machines_load_with_a_source_for_every_parameter():
    assert {"yuan2019_laser", "etel_hgantry"} <= set(available_machines())
    for name in ("yuan2019_laser", "etel_hgantry"):
        m = load_machine(name)
        assert m.name == name
        assert set(m.sources) == set(_doc(name)["params"])
        assert all(len(s) > 5 for s in m.sources.values())
    assert "assumed" in load_machine("etel_hgantry").sources["F_x_max"]
    assert "Table I" in load_machine("etel_hgantry").sources["m_b"]


def test_load_by_path_equals_load_by_name():
    a = load_machine("yuan2019_laser")
    b = load_machine(MACHINE_DIR / "yuan2019_laser.toml")
    c = load_machine("yuan2019_laser.toml")
    assert a.params == b.params == c.params


def test_yuan_control_params_by_hand():
    cp = load_machine("yuan2019_laser").control_params()
    assert cp.Mt == 185.0 and cp.Md == 0.0 and cp.Me == 35.0
    # J0 = L^2 (M1 + M2) + Mn (L^2 + w_N^2) / 3 + Me d^2 = 39.375 + 15.2667 + 1.4
    assert cp.J0 == pytest.approx(39.375 + 80 * 0.5725 / 3 + 1.4, rel=1e-12)
    assert cp.J0 == pytest.approx(56.04, abs=0.01)
    assert cp.J(-0.66) == pytest.approx(cp.J0 + 35 * 0.4356, rel=1e-12)
    assert (cp.by1, cp.by2, cp.c_theta, cp.kx, cp.ky) == (100.0, 100.0, 0.0, 60.0, 100.0)
    assert (cp.coulomb_x, cp.coulomb_y1, cp.coulomb_y2) == (0.0, 0.0, 0.0)
    assert cp.encoder_m == 1e-7 and cp.ix_max == cp.iy_max == 10.0
    # kr was chosen for a 47 Hz Y(15) zero at x_bar_m = 0: recompute the choice
    kr = (2 * math.pi * 47) ** 2 * (cp.J0 + cp.L**2 * cp.Mt) / 2
    assert cp.kr == pytest.approx(kr, rel=1e-3)


def test_garcia_control_params_follow_the_design_mapping():
    m = load_machine("etel_hgantry")
    g, cp = m.params, m.control_params()
    assert cp.L == pytest.approx(0.3625)
    assert cp.Mt == pytest.approx(22.8 + 10.1 + 10.2 + 10.7)
    assert cp.Md == pytest.approx(10.2 - 10.7)
    # J0 = J_b + J_h + (m1 + m2) L_b^2 / 4 + m_h d^2 = 1 + 0.05 + 20.9 * 0.13140625 + 0.101
    assert cp.J0 == pytest.approx(1.05 + 20.9 * 0.13140625 + 0.101, rel=1e-12)
    assert cp.kr == pytest.approx(1987.5)
    assert (cp.by1, cp.by2, cp.bx, cp.c_theta) == (14.5, 20.3, 10.0, 18.0)
    assert (cp.coulomb_x, cp.coulomb_y1, cp.coulomb_y2) == (11.6, 16.8, 18.35)
    assert cp.kx == cp.ky == 1.0
    assert cp.ix_max == g.F_y_max and cp.iy_max == g.F_x_max
    # the assumed force limits allow 20 m/s^2 (G sec. 2.4) with margin
    need_x = cp.Mt * 20 / 2 + 18.35 + 20.3 * 2 + g.m_h * g.d * 20 / g.L_b
    assert cp.iy_max > 2 * need_x
    assert cp.ix_max > 2 * (g.m_h * 20 + g.c_cy + g.c_y * 2)
    (xlo, xhi), (ylo, yhi) = m.travel()
    assert xhi - xlo == pytest.approx(0.45) and yhi - ylo == pytest.approx(0.45)


def _write(tmp_path: Path, doc: dict) -> Path:
    def fmt(v):
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {fmt(x)}" for k, x in v.items()) + " }"
        if isinstance(v, str):
            return '"' + v.replace('"', '\\"') + '"'
        if isinstance(v, bool):
            return "true" if v else "false"
        return repr(v)

    lines = [f"{k} = {fmt(v)}" for k, v in doc.items() if k != "params"]
    lines.append("[params]")
    lines += [f"{k} = {fmt(v)}" for k, v in doc["params"].items()]
    path = tmp_path / "m.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_roundtrip_writer_is_faithful(tmp_path):
    assert load_machine(_write(tmp_path, _doc("etel_hgantry"))).params == load_machine(
        "etel_hgantry").params


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d["params"].update(colour={"value": 1.0, "unit": "m", "source": "x"}),
         "params.colour"),
        (lambda d: d.update(owner="me"), "owner"),
        (lambda d: d["params"]["Me"].update(value=-35.0), "params.Me.value"),
        (lambda d: d["params"]["M1"].update(value=0.0), "params.M1.value"),
        (lambda d: d["params"].pop("k_r"), "params.k_r"),
        (lambda d: d["params"]["L"].update(value="0.75"), "params.L.value"),
        (lambda d: d["params"]["L"].update(value=True), "params.L.value"),
        (lambda d: d["params"]["L"].update(unit="mm"), "params.L.unit"),
        (lambda d: d["params"]["Mn"].update(value=8.0e6), "params.Mn.value"),
        (lambda d: d["params"]["encoder"].update(value=0.1), "params.encoder.value"),
        (lambda d: d["params"]["b_x"].pop("source"), "params.b_x.source"),
        (lambda d: d["params"]["b_x"].update(source=" "), "params.b_x.source"),
        (lambda d: d["params"]["b_x"].update(note="x"), "params.b_x.note"),
        (lambda d: d["params"].update(k_y=100.0), "params.k_y"),
        (lambda d: d["params"]["x_max"].update(value=-0.8), "params.x_max.value"),
        (lambda d: d["params"]["x_max"].update(value=0.9), "params.x_max.value"),
        (lambda d: d.update(kind="scara"), "kind"),
        (lambda d: d.pop("name"), "name"),
    ],
)
def test_bad_yuan_files_name_the_field(tmp_path, mutate, field):
    doc = _doc("yuan2019_laser")
    mutate(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(InputError) as exc:
        load_machine(path)
    assert exc.value.field == field
    assert exc.value.source == str(path)


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d["params"]["m_h"].update(value=-10.1), "params.m_h.value"),
        (lambda d: d["params"].pop("c_c1"), "params.c_c1"),
        (lambda d: d["params"]["c_cy"].update(value=-1.0), "params.c_cy.value"),
        (lambda d: d["params"]["J_b"].update(unit="kg m2"), "params.J_b.unit"),
        (lambda d: d["params"]["k_b1"].update(value=0.0), "params.k_b1.value"),
        (lambda d: d["params"].update(M1={"value": 1.0, "unit": "kg", "source": "x"}),
         "params.M1"),
    ],
)
def test_bad_garcia_files_name_the_field(tmp_path, mutate, field):
    doc = _doc("etel_hgantry")
    mutate(doc)
    with pytest.raises(InputError) as exc:
        load_machine(_write(tmp_path, doc))
    assert exc.value.field == field


def test_friction_may_be_zero_but_not_negative():
    doc = _doc("etel_hgantry")
    doc["params"]["c_y"]["value"] = 0.0
    assert machine_from_dict(doc).params.c_y == 0.0
    doc["params"]["c_y"]["value"] = -0.1
    with pytest.raises(InputError):
        machine_from_dict(doc)


def test_nan_missing_file_and_bad_toml(tmp_path):
    doc = _doc("yuan2019_laser")
    doc["params"]["d"]["value"] = float("nan")
    with pytest.raises(InputError) as exc:
        machine_from_dict(doc)
    assert exc.value.field == "params.d.value"
    with pytest.raises(InputError) as exc:
        load_machine("no_such_machine")
    assert exc.value.field == "machine"
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed\n")
    with pytest.raises(InputError) as exc:
        load_machine(bad)
    assert exc.value.field == "machine"
