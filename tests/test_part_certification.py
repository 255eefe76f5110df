"""Certifying a part program: the tolerance judged while the beam is on, per contour, against the
programmed path; the part placed inside the travel and the bank's head range; the same part as DXF
and as G-code giving the same path and the same certificate (docs/part_programs.md)."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import ezdxf
import numpy as np
import pytest

from mpc_gantry.errors import InputError
from mpc_gantry.motion.corners import CornerPolicy
from mpc_gantry.motion.dxf import read_dxf
from mpc_gantry.motion.gcode import read_gcode
from mpc_gantry.reports.certification import write_report
from mpc_gantry.sets import get_pair
from mpc_gantry.workflows.circular_test import FullCircle, circular_metrics, full_circles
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
    assert sq.max_speed == pytest.approx(0.05, rel=1e-6)  # reached on the 10 mm sides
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


def test_iso_230_4_metrics_of_hand_made_traces_are_exact():
    c = FullCircle(0, (0.01, 0.02), 0.002, 1.0)
    phi = np.linspace(0.0, 2 * np.pi, 721)[:-1]
    ref = np.column_stack([0.01 + 0.002 * np.cos(phi), 0.02 + 0.002 * np.sin(phi)])
    # a circle 3 um larger whose centre is 5 um off: F = 3 -+ 5 um, G = 0, offset 5 um
    shifted = np.column_stack([0.01 + 5e-6 + 0.002003 * np.cos(phi),
                               0.02 + 0.002003 * np.sin(phi)])
    m = circular_metrics(c, shifted, ref)
    assert m["samples"] == 720
    assert m["F_max_m"] == pytest.approx(8e-6, abs=1e-11)
    assert m["F_min_m"] == pytest.approx(-2e-6, abs=1e-11)
    assert m["G_m"] == pytest.approx(0.0, abs=1e-12)
    assert m["lsc_center_offset_m"] == pytest.approx(5e-6, rel=1e-6)
    # an oval r = R + a cos(2 phi) about the nominal centre: G = 2 a, centred
    oval = np.column_stack([0.01 + (0.002 + 4e-6 * np.cos(2 * phi)) * np.cos(phi),
                            0.02 + (0.002 + 4e-6 * np.cos(2 * phi)) * np.sin(phi)])
    m = circular_metrics(c, oval, ref)
    assert m["G_m"] == pytest.approx(8e-6, rel=1e-6)
    assert m["lsc_center_offset_m"] < 1e-12


def test_the_plates_hole_is_its_one_full_circle_and_its_report_renders_in_chromium(
        plate_pair, tmp_path):
    dxf, nc, (c_dxf, _) = plate_pair
    for prog in (dxf, nc):
        (circ,) = full_circles(prog, OFFSET)  # the 2 mm corner radii are quarter arcs
        assert circ.radius == pytest.approx(0.002, abs=1e-9)
        assert circ.center == pytest.approx((0.006 + OFFSET[0], 0.006 + OFFSET[1]), abs=1e-9)
    (m,) = c_dxf.summary()["part"]["circles"]
    assert m["samples"] > 100
    # the traced hole lies within the certified bound of the nominal circle
    assert max(abs(m["F_max_m"]), abs(m["F_min_m"])) <= c_dxf.contours[0].certified_bound
    assert 0.0 < m["G_m"] <= m["F_max_m"] - m["F_min_m"] + 1e-12
    html, _ = write_report(c_dxf, tmp_path / "rep")
    exe = shutil.which("chromium")
    if exe is None:
        pytest.fail("chromium not found on PATH (`.ci/run` installs it: apt-get install chromium)")
    r = subprocess.run(
        [exe, "--headless", "--disable-gpu", "--no-sandbox", "--disable-dev-shm-usage",
         "--no-first-run", "--disable-extensions", f"--user-data-dir={tmp_path / 'profile'}",
         "--dump-dom", html.as_uri()],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
        env=dict(os.environ, HOME=str(tmp_path)), check=False)
    assert r.returncode == 0, r.stderr[-2000:]
    tot = re.search(r'<body[^>]*data-plots-total="(\d+)"', r.stdout)
    ok = re.search(r'<body[^>]*data-plots-loaded="(\d+)"', r.stdout)
    assert tot and ok and int(ok.group(1)) == int(tot.group(1)) >= 2
    assert 'data-plot="part"' in r.stdout and 'id="circles"' in r.stdout
    assert "Circular deviation G" in r.stdout


def test_the_shipped_sample_plate_certifies_a_short_version_its_first_hole_and_inclined_slot(
        setup):
    sc, pair = setup
    plate = read_gcode(PARTS / "sample_plate.nc")
    hole = dataclasses.replace(plate, moves=(plate.moves[0],))
    slot = dataclasses.replace(plate, moves=(plate.moves[6],))
    # placed inside the bank's head range [-25, 20] mm (hole x in [11, 19] mm, slot [91, 121])
    c_hole = certify_part(sc, hole, offset=(-0.03, -0.015), feed=0.05, pair=pair)
    c_slot = certify_part(sc, slot, offset=(-0.11, -0.08), feed=0.1, pair=pair)
    for pc in (c_hole, c_slot):
        assert pc.verdict == "PASS", pc.certification.reasons
        (c,) = pc.contours
        assert 0.0 < c.achieved <= c.certified_bound <= sc.tolerance.eps_c
    # the slot's words leave kinks of 5e-7 rad: passed at speed, only the lead-in stops
    assert [round(math.degrees(abs(k.turn))) for k in c_slot.contours[0].corners] == [90]
    (m,) = c_hole.summary()["part"]["circles"]
    assert m["radius_m"] == pytest.approx(0.004, abs=1e-9)
    assert max(abs(m["F_max_m"]), abs(m["F_min_m"])) <= c_hole.contours[0].certified_bound
