"""DXF reader: exact bulge arcs, chaining, refusals, fitted curves, ordering, lead-ins, and the
sample plate read as DXF and as G-code."""

from __future__ import annotations

import importlib.util
import math
import random
from pathlib import Path

import ezdxf
import numpy as np
import pytest

from mpc_gantry.errors import InputError
from mpc_gantry.motion.dxf import read_dxf
from mpc_gantry.motion.gcode import read_gcode
from mpc_gantry.motion.part import ArcSegment, LineSegment, Move, PartProgram
from mpc_gantry.motion.paths import ToolPath

PARTS = Path(__file__).resolve().parent.parent / "scenarios" / "parts"
FEED = 0.02


def new_doc(units: int = 4):
    doc = ezdxf.new("R2010")
    doc.units = units
    return doc, doc.modelspace()


def read(doc, tmp_path: Path, **kw) -> PartProgram:
    f = tmp_path / "part.dxf"
    doc.saveas(f)
    kw.setdefault("feed", FEED)
    return read_dxf(f, **kw)


def contour(move: Move) -> ToolPath:
    """The cut move without its lead-in."""
    return ToolPath([s.to_path() for s in move.segments[move.lead_in :]])


def signed_area(path: ToolPath, n: int = 20_000) -> float:
    p = path.point(np.linspace(0.0, path.length, n))
    return 0.5 * float(np.sum(p[:-1, 0] * p[1:, 1] - p[1:, 0] * p[:-1, 1]))


def load_script():
    script = PARTS / "make_sample_plate.py"
    spec = importlib.util.spec_from_file_location("make_sample_plate", script)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ----------------------------------------------------------------------------- exact entities


def test_a_bulge_polyline_gives_exact_arcs(tmp_path):
    # chord (0, 0)-(100, 0) mm with bulge 0.5: sweep 4 atan(0.5), radius 62.5 mm,
    # centre 37.5 mm left of the chord (a 3-4-5 triangle); bulge -0.5 mirrors it
    doc, msp = new_doc()
    msp.add_lwpolyline([(0, 0, 0.5), (100, 0, 0), (100, 60, 0), (0, 60, 0)],
                       format="xyb", close=True)
    msp.add_lwpolyline([(0, 100, -0.5), (100, 100, 0), (100, 200, 0), (0, 200, 0)],
                       format="xyb", close=True)
    p = read(doc, tmp_path, lead_in=0.0)
    arcs = [s for m in p.cuts for s in m.segments if isinstance(s, ArcSegment)]
    lower = [a for a in arcs if a.start[1] < 0.08]  # the first polyline (y from 0 to 60 mm)
    upper = [a for a in arcs if a.start[1] > 0.08]
    assert lower and upper
    for a in lower:
        assert a.center == pytest.approx((0.05, 0.0375), abs=1e-9)
        assert a.radius == pytest.approx(0.0625, abs=1e-9)
    for a in upper:
        assert a.center == pytest.approx((0.05, 0.1 - 0.0375), abs=1e-9)
        assert a.radius == pytest.approx(0.0625, abs=1e-9)
    for group in (lower, upper):
        assert sum(abs(a.sweep) for a in group) == pytest.approx(4 * math.atan(0.5), abs=1e-12)
    assert p.max_deviation == 0.0


def test_half_circle_bulges_and_quarter_corners_are_exact(tmp_path):
    doc, msp = new_doc()
    b = math.tan(math.pi / 8)
    msp.add_lwpolyline([(10, 0, 0), (90, 0, b), (100, 10, 0), (100, 40, 1), (80, 40, 0),
                        (10, 40, 0), (0, 30, 0), (0, 10, b)], format="xyb", close=True)
    (cut,) = read(doc, tmp_path, lead_in=0.0).cuts
    arcs = [s for s in cut.segments if isinstance(s, ArcSegment)]
    centres = sorted({(round(a.center[0], 12), round(a.center[1], 12)) for a in arcs})
    assert centres == [(0.01, 0.01), (0.09, 0.01), (0.09, 0.04)]
    radii = sorted({round(a.radius, 12) for a in arcs})
    assert radii == [0.01]


def test_circles_arcs_and_a_mirrored_ocs_are_placed_in_world_coordinates(tmp_path):
    doc, msp = new_doc()
    msp.add_circle((10, 5), 3, dxfattribs={"extrusion": (0, 0, -1)})  # world centre (-10, 5)
    (cut,) = read(doc, tmp_path, lead_in=0.0).cuts
    for s in cut.segments:
        assert isinstance(s, ArcSegment)
        assert s.center == pytest.approx((-0.01, 0.005), abs=1e-15)
        assert s.radius == pytest.approx(0.003, abs=1e-15)


def test_inch_drawings_are_converted_and_unitless_ones_need_units(tmp_path):
    doc, msp = new_doc(units=1)
    msp.add_circle((1, 1), 0.5)
    (cut,) = read(doc, tmp_path, lead_in=0.0).cuts
    assert cut.segments[0].center == pytest.approx((0.0254, 0.0254), abs=1e-15)
    doc, msp = new_doc(units=0)
    msp.add_circle((1, 1), 0.5)
    with pytest.raises(InputError, match=r"INSUNITS"):
        read(doc, tmp_path)
    p = read(doc, tmp_path, units="mm", lead_in=0.0)
    assert p.units == "mm"
    assert p.cuts[0].segments[0].radius == pytest.approx(0.0005, abs=1e-15)


# ----------------------------------------------------------------------------- chaining


def rounded_rectangle(w: float, h: float, r: float):
    """Entities of a rounded rectangle (mm): four LINEs and four ARCs."""
    lines = [((r, 0), (w - r, 0)), ((w, r), (w, h - r)), ((w - r, h), (r, h)), ((0, h - r), (0, r))]
    arcs = [((w - r, r), 270, 360), ((w - r, h - r), 0, 90), ((r, h - r), 90, 180),
            ((r, r), 180, 270)]
    return lines, arcs


def test_chaining_joins_shuffled_and_reversed_entities(tmp_path):
    w, h, r = 80.0, 50.0, 8.0
    lines, arcs = rounded_rectangle(w, h, r)
    rng = random.Random(7)
    items = [("line", ln) for ln in lines] + [("arc", a) for a in arcs]
    rng.shuffle(items)
    doc, msp = new_doc()
    for kind, geo in items:
        if kind == "line":
            a, b = geo
            msp.add_line(*((b, a) if rng.random() < 0.5 else (a, b)))
        else:
            msp.add_arc(geo[0], r, geo[1], geo[2])
    p = read(doc, tmp_path, lead_in=0.0)
    (cut,) = p.cuts
    path = contour(cut)
    expected = 2 * (w + h - 4 * r) + 2 * math.pi * r
    assert path.length == pytest.approx(expected * 1e-3, rel=1e-12)
    assert len(path.segments) == 9  # the longest line is split where the cut starts
    assert math.dist(path.start, path.end) < 1e-15
    assert signed_area(path) < 0  # an outer profile is cut clockwise
    for kind, geo in items:  # every entity is on the contour
        if kind == "line":
            q = np.array(geo, dtype=float) * 1e-3
        else:
            th = np.radians(np.linspace(geo[1], geo[2], 7))
            q = (np.array(geo[0]) + r * np.column_stack([np.cos(th), np.sin(th)])) * 1e-3
        assert path.distance(q).max() < 1e-15


def square_with_gap(gap: float):
    doc, msp = new_doc()
    msp.add_line((0, 0), (50, 0))
    msp.add_line((50, 0), (50, 50))
    msp.add_line((50, 50), (0, 50))
    msp.add_line((0, 50), (0, gap))
    return doc


def test_a_gap_above_the_tolerance_is_refused_with_its_location(tmp_path):
    with pytest.raises(InputError, match=r"open contour at \(0, 0\) mm") as err:
        read(square_with_gap(0.01), tmp_path)  # 10 um against the 1 um default
    assert "the nearest other end is 1e-05 m away at (0, 0.01) mm" in str(err.value)
    assert "LINE #" in str(err.value)


def test_a_gap_below_the_tolerance_is_closed_and_reported_as_deviation(tmp_path):
    p = read(square_with_gap(0.0005), tmp_path, lead_in=0.0)  # 0.5 um
    (cut,) = p.cuts
    assert math.dist(cut.start, cut.end) == 0.0
    assert p.max_deviation == pytest.approx(0.25e-6, rel=1e-6)  # each end moved half the gap


def test_a_tighter_gap_tolerance_refuses_the_same_gap(tmp_path):
    with pytest.raises(InputError, match="open contour"):
        read(square_with_gap(0.0005), tmp_path, gap_tolerance=1e-7)


def test_branching_geometry_is_refused(tmp_path):
    doc, msp = new_doc()
    msp.add_line((0, 0), (50, 0))
    msp.add_line((50, 0), (0, 40))
    msp.add_line((0, 40), (0, 0))
    msp.add_line((0, 0), (-20, -20))
    with pytest.raises(InputError, match=r"3 ends meet there"):
        read(doc, tmp_path)


def test_an_unsupported_entity_is_refused_unless_its_layer_is_left_out(tmp_path):
    doc, msp = new_doc()
    msp.add_circle((0, 0), 5, dxfattribs={"layer": "CUT"})
    msp.add_text("plate", dxfattribs={"layer": "NOTES"})
    with pytest.raises(InputError, match=r"TEXT #\w+ \(layer NOTES\)"):
        read(doc, tmp_path)
    p = read(doc, tmp_path, layers=["CUT"])
    assert len(p.cuts) == 1


# ----------------------------------------------------------------------------- fitted curves


def tangent_jumps(segs) -> list[float]:
    out = []
    for a, b in zip(segs[:-1], segs[1:], strict=True):
        ta, tb = a.tangent(at_end=True), b.tangent()
        out.append(abs(math.atan2(ta[0] * tb[1] - ta[1] * tb[0], ta[0] * tb[0] + ta[1] * tb[1])))
    return out


def test_a_spline_is_replaced_by_tangent_arcs_within_the_stated_tolerance(tmp_path):
    doc, msp = new_doc()
    spline = msp.add_spline([(0, 0), (20, 30), (50, 10), (80, 40), (100, 0)])
    msp.add_line((100, 0), (0, 0))
    tol = 1e-6
    p = read(doc, tmp_path, lead_in=0.0, approx_tolerance=tol)
    assert 0.0 < p.max_deviation <= tol
    (cut,) = p.cuts
    path = contour(cut)
    ts = np.linspace(0.0, spline.construction_tool().max_t, 4001)
    exact = np.array([(v[0], v[1]) for v in spline.construction_tool().points(ts)]) * 1e-3
    assert path.distance(exact).max() <= 1.05 * tol
    arcs = [s for s in cut.segments if isinstance(s, ArcSegment)]
    assert len(arcs) > 4
    assert any("SPLINE" in n and "arcs" in n for n in p.notes)
    spline_part = list(cut.segments[1:-1])  # the cut starts and ends on the closing line
    assert max(tangent_jumps(spline_part)) < 1e-6


def test_an_ellipse_is_approximated_and_closes_on_itself(tmp_path):
    doc, msp = new_doc()
    msp.add_ellipse((30, 20), major_axis=(25, 10, 0), ratio=0.4)
    tol = 2e-6
    p = read(doc, tmp_path, lead_in=0.0, approx_tolerance=tol)
    (cut,) = p.cuts
    path = contour(cut)
    a = math.hypot(25, 10)
    b = 0.4 * a
    t = np.linspace(0, 2 * math.pi, 3001)
    u = np.array([25, 10]) / a
    v = np.array([-u[1], u[0]])
    q = (np.array([30, 20]) + np.outer(a * np.cos(t), u) + np.outer(b * np.sin(t), v)) * 1e-3
    assert path.distance(q).max() <= 1.05 * tol
    assert p.max_deviation <= tol
    assert abs(signed_area(path)) == pytest.approx(math.pi * a * b * 1e-6, rel=1e-4)
    segs = list(cut.segments)
    assert max(tangent_jumps([*segs, segs[0]])) < 1e-6  # smooth all round, closure included


# ----------------------------------------------------------------------------- order, lead-ins


def test_holes_are_cut_before_the_profile_that_contains_them(tmp_path):
    doc, msp = new_doc()
    msp.add_lwpolyline([(0, 0), (100, 0), (100, 100), (0, 100)], close=True)  # outer
    msp.add_lwpolyline([(20, 20), (80, 20), (80, 80), (20, 80)], close=True)  # hole
    msp.add_circle((50, 50), 10)  # a part inside the hole
    msp.add_circle((50, 50), 3)  # and its hole
    msp.add_circle((90, 90), 4)  # a hole of the outer part
    p = read(doc, tmp_path, lead_in=0.001)
    kinds = [m.origin.split(":")[0].split()[0] for m in p.cuts]
    sizes = [contour(m).length for m in p.cuts]
    order = [round(s * 1e3) for s in sizes]
    # the small hole before its island, the island before the square hole, the outer last
    assert order.index(round(2 * math.pi * 3)) < order.index(round(2 * math.pi * 10))
    assert order.index(round(2 * math.pi * 10)) < order.index(240)
    assert order[-1] == 400
    assert kinds[-1] == "profile"
    assert kinds.count("hole") == 3  # the 3 mm circle, the square hole, the 4 mm circle


def test_every_contour_gets_a_perpendicular_lead_in_from_the_scrap_side():
    p = read_dxf(PARTS / "sample_plate.dxf", feed=FEED, lead_in=0.002)
    for m in p.cuts:
        assert m.lead_in == 1
        lead, first = m.segments[0], m.segments[1]
        assert isinstance(lead, LineSegment)
        assert lead.length == pytest.approx(0.002, rel=1e-12)
        assert lead.end == first.start
        t, d = first.tangent(), lead.tangent()
        assert abs(t[0] * d[0] + t[1] * d[1]) < 1e-12  # perpendicular
        assert t[0] * d[1] - t[1] * d[0] < 0  # arriving from the left of the travel
        path = contour(m)
        inside = path.distance(np.array(lead.start))[0]
        assert inside == pytest.approx(0.002, rel=1e-9)
        ccw = signed_area(path) > 0
        assert ccw == m.origin.startswith("hole")


def test_a_lead_in_too_long_for_a_small_hole_is_shortened_with_a_note(tmp_path):
    doc, msp = new_doc()
    msp.add_circle((0, 0), 1.0)
    msp.add_lwpolyline([(-10, -10), (10, -10), (10, 10), (-10, 10)], close=True)
    p = read(doc, tmp_path, lead_in=0.002)
    hole = p.cuts[0]
    assert hole.origin.startswith("hole")
    assert hole.segments[0].length == pytest.approx(0.001)  # from the centre
    assert p.cuts[1].segments[0].length == pytest.approx(0.002)
    assert any("lead-in halved" in n for n in p.notes)


# ----------------------------------------------------------------------------- the sample plate


def test_the_sample_plate_matches_its_design():
    mod = load_script()
    p = read_dxf(PARTS / "sample_plate.dxf", feed=mod.FEED, lead_in=mod.LEAD_IN)
    cuts = p.cuts
    assert len(cuts) == len(mod.HOLES) + len(mod.SLOTS) + 1
    assert all(m.origin.startswith("hole") for m in cuts[:-1])
    assert cuts[-1].origin.startswith("profile")
    for x, y, r in mod.HOLES:
        dists = [
            abs(contour(m).distance(np.array([[x, y]]) * 1e-3)[0] - r * 1e-3) for m in cuts
        ]
        assert min(dists) < 1e-15
    lo, hi = contour(cuts[-1]).bounding_box()
    assert lo == pytest.approx((0.0, 0.0), abs=1e-15)
    assert hi == pytest.approx((mod.WIDTH * 1e-3, mod.HEIGHT * 1e-3), abs=1e-15)


def test_the_same_part_as_dxf_and_as_gcode_gives_the_same_path():
    d = read_dxf(PARTS / "sample_plate.dxf", feed=0.025, lead_in=0.002)
    g = read_gcode(PARTS / "sample_plate.nc")
    assert len(d.moves) == len(g.moves)
    worst = 0.0
    for a, b in zip(d.moves, g.moves, strict=True):
        assert (a.cut, len(a.segments)) == (b.cut, len(b.segments))
        assert a.feed == b.feed or a.feed == pytest.approx(b.feed, rel=1e-12)
        pa, pb = a.to_toolpath(), b.to_toolpath()
        for p, q in ((pa, pb), (pb, pa)):
            worst = max(worst, float(q.distance(p.point(np.linspace(0, p.length, 500))).max()))
    assert worst < 1e-6
    whole_d, whole_g = d.to_toolpath(), g.to_toolpath()
    assert whole_d.length == pytest.approx(whole_g.length, abs=1e-6)


def test_the_committed_gcode_is_what_the_script_writes_from_the_committed_dxf(tmp_path):
    mod = load_script()
    program = read_dxf(PARTS / "sample_plate.dxf", feed=mod.FEED, lead_in=mod.LEAD_IN)
    mod.write_gcode(program, tmp_path / "plate.nc")
    committed = (PARTS / "sample_plate.nc").read_text(encoding="utf-8")
    assert (tmp_path / "plate.nc").read_text(encoding="utf-8") == committed


def test_the_program_is_one_continuous_toolpath_and_can_be_placed_on_the_bed():
    p = read_dxf(PARTS / "sample_plate.dxf", feed=FEED)
    path = p.to_toolpath(offset=(0.3, -0.1))
    lo, hi = path.bounding_box()
    lo0, hi0 = p.bounding_box()
    np.testing.assert_allclose(lo - lo0, [0.3, -0.1], atol=1e-15)
    np.testing.assert_allclose(hi - hi0, [0.3, -0.1], atol=1e-15)
    assert all(m.feed == FEED for m in p.cuts)
    assert all(m.feed is None for m in p.moves if not m.cut)
    assert p.cut_length == pytest.approx(sum(m.length for m in p.cuts))
