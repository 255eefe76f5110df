"""Certifying a part program: the tolerance judged while the beam is on, per contour, against the
programmed path; the part placed inside the travel and the bank's head range; the same part as DXF
and as G-code giving the same path and the same certificate (docs/part_programs.md)."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from pathlib import Path

import ezdxf
import numpy as np
import pytest

from mpc_gantry.errors import InputError
from mpc_gantry.motion.corners import CornerPolicy
from mpc_gantry.motion.dxf import read_dxf
from mpc_gantry.motion.gcode import read_gcode
from mpc_gantry.sets import get_pair
from mpc_gantry.workflows.part_certification import certify_part
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import load_scenario

PARTS = Path(__file__).resolve().parents[1] / "scenarios" / "parts"
DATA = Path(__file__).parent / "data"
ALLOW = 50e-6
OFFSET = (-0.02, -0.01)  # inside the bank's head range [-0.025, 0.02] m


def _plate_module():
    spec = importlib.util.spec_from_file_location("make_sample_plate",
                                                  PARTS / "make_sample_plate.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _small_plate(path: Path) -> None:
    """A 20 x 12 mm plate with 2 mm corner radii (bulges) and a 4 mm hole, in mm."""
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    msp = doc.modelspace()
    b = math.tan(math.pi / 8)  # quarter-circle bulge
    msp.add_lwpolyline([(2, 0, 0, 0, 0), (18, 0, 0, 0, b), (20, 2, 0, 0, 0), (20, 10, 0, 0, b),
                        (18, 12, 0, 0, 0), (2, 12, 0, 0, b), (0, 10, 0, 0, 0), (0, 2, 0, 0, b)],
                       format="xyseb", close=True)
    msp.add_circle((6, 6), 2.0)
    doc.saveas(path)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """The tiny part scenario's settings with a bank over x in [-25, 20] mm (2 segment models),
    built once: the square and the plate are placed inside it."""
    base = load_scenario(DATA / "part_tiny.toml")
    sc = dataclasses.replace(base, sets=dataclasses.replace(base.sets, seg_lo=-0.025,
                                                            seg_hi=0.02, seg_count=2))
    pair, _ = get_pair(sc, load_scenario_machine(sc), tmp_path_factory.mktemp("bank"))
    return sc, pair


@pytest.fixture(scope="module")
def square_cert(setup):
    spec = importlib.util.spec_from_file_location("tc", Path(__file__).with_name(
        "test_corners.py"))
    assert spec is not None and spec.loader is not None
    tc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tc)
    sc, pair = setup
    return certify_part(sc, read_gcode(tc.SQUARE), policy=CornerPolicy("blend", ALLOW),
                        offset=OFFSET, feed=0.05, pair=pair)


@pytest.fixture(scope="module")
def plate_pair(setup, tmp_path_factory):
    sc, pair = setup
    d = tmp_path_factory.mktemp("plate")
    _small_plate(d / "plate.dxf")
    dxf = read_dxf(d / "plate.dxf", feed=0.1, lead_in=0.002)
    _plate_module().write_gcode(dxf, d / "plate.nc")
    nc = read_gcode(d / "plate.nc")
    certs = [certify_part(sc, p, offset=OFFSET, pair=pair) for p in (dxf, nc)]
    return dxf, nc, certs


def test_a_square_part_certifies_per_contour_with_its_blends_counted(square_cert, setup):
    sc, pair = setup
    pc = square_cert
    assert pc.verdict == "PASS", pc.certification.reasons
    bound = pair.bounds.euclidean
    sq, arc = pc.contours
    # the square's three blends deviate 50 um each: its bound is the controller's plus 50 um
    assert sq.corner_deviation == pytest.approx(ALLOW, rel=1e-12)
    assert sq.certified_bound == pytest.approx(bound + ALLOW, rel=1e-12)
    assert arc.corner_deviation == 0.0 and arc.certified_bound == bound
    assert sq.feed == arc.feed == 0.05  # the override, not the program's F1500 (0.025 m/s)
    for c in pc.contours:
        assert 0.0 < c.achieved <= c.certified_bound
    # the achieved error is the beam-on tool points' distance from the programmed path
    ref, res = pc.reference, pc.certification.result
    on = ref.beam_on & (ref.move == sq.move)
    assert sq.samples == int(on.sum())
    assert sq.achieved == pytest.approx(float(
        ref.plans[sq.move].programmed.distance(res.tool[on]).max()), rel=1e-12)
    assert any("on the beam-on samples" in r for r in pc.certification.reasons)


def test_a_part_outside_the_travel_or_the_banks_head_range_is_refused(setup):
    sc, pair = setup
    prog = read_gcode("G21 G90\nG0 X0 Y0\nM3 F1500\nG1 X10 Y0\nM5\n")
    with pytest.raises(InputError, match=r"part\.offset.*inside the travel"):
        certify_part(sc, prog, offset=(0.695, 0.0), pair=pair)
    # inside the travel (|x| <= 0.7 m) but beyond the bank's head range [-0.025, 0.02] m
    with pytest.raises(InputError, match=r"head range x in \[0\.015, 0\.025\] m"):
        certify_part(sc, prog, offset=(0.015, 0.0), pair=pair)


def test_the_same_part_as_dxf_and_as_gcode_has_the_same_path_and_certificate(plate_pair):
    dxf, nc, (c_dxf, c_nc) = plate_pair
    pd, pn = dxf.to_toolpath(OFFSET), nc.to_toolpath(OFFSET)
    pts = pn.point(np.linspace(0.0, pn.length, 20001))
    assert pd.distance(pts).max() <= 1e-6
    assert abs(pd.length - pn.length) <= 1e-6
    assert c_dxf.verdict == c_nc.verdict == "PASS"
    assert len(c_dxf.contours) == len(c_nc.contours) == 2
    for a, b in zip(c_dxf.contours, c_nc.contours, strict=True):
        assert a.certified_bound == pytest.approx(b.certified_bound, abs=1e-9)
        assert a.feed == pytest.approx(b.feed, rel=1e-12)
        assert a.achieved == pytest.approx(b.achieved, abs=1e-6)
        assert len(a.corners) == len(b.corners)
