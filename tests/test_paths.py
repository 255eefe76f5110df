"""Paths: geometry, continuity checks, builders, and the exact contour error (distance)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpc_gantry.errors import InputError
from mpc_gantry.motion.paths import (
    Arc,
    Line,
    ToolPath,
    garcia_ballbar,
    garcia_diagonal,
    garcia_point_to_point,
    yuan_circle,
)

coord = st.floats(-1.0, 1.0, allow_nan=False)
pos_len = st.floats(1e-3, 1.0)


def _brute_distance(seg, q: np.ndarray, n: int = 20_001) -> tuple[np.ndarray, float]:
    """Distances to n evenly spaced samples of the segment, and half the sample spacing [m]."""
    pts = seg.point(np.linspace(0.0, seg.length, n))
    d = np.hypot(q[:, None, 0] - pts[None, :, 0], q[:, None, 1] - pts[None, :, 1]).min(axis=1)
    return d, seg.length / (n - 1) / 2.0


# ------------------------------------------------------------------------------ segments


@settings(max_examples=60, deadline=None)
@given(coord, coord, coord, coord, st.floats(0.0, 1.0), st.floats(-0.5, 0.5))
def test_line_distance_along_normal_is_exact(x0, y0, x1, y1, lam, off):
    if math.hypot(x1 - x0, y1 - y0) < 1e-3:
        return
    ln = Line((x0, y0), (x1, y1))
    t = ln.tangent(0.0)[0]
    n = np.array([-t[1], t[0]])
    q = ln.point(lam * ln.length)[0] + off * n
    assert ln.distance(q[None, :])[0] == pytest.approx(abs(off), abs=1e-14)


@settings(max_examples=60, deadline=None)
@given(coord, coord, coord, coord, st.floats(0.0, 0.5), st.floats(-math.pi / 2, math.pi / 2))
def test_line_distance_beyond_end_is_distance_to_end(x0, y0, x1, y1, r, ang):
    if math.hypot(x1 - x0, y1 - y0) < 1e-3:
        return
    ln = Line((x0, y0), (x1, y1))
    t = ln.tangent(0.0)[0]
    c, s = math.cos(ang), math.sin(ang)
    u = np.array([c * t[0] - s * t[1], s * t[0] + c * t[1]])  # within 90 degrees of +t
    q = ln.end + r * u
    assert ln.distance(q[None, :])[0] == pytest.approx(r, abs=1e-14)
    q2 = ln.start - r * u
    assert ln.distance(q2[None, :])[0] == pytest.approx(r, abs=1e-14)


@settings(max_examples=60, deadline=None)
@given(
    coord, coord, st.floats(0.01, 1.0), st.floats(-7.0, 7.0),
    st.floats(-7.0, 7.0).filter(lambda x: abs(x) > 1e-2), st.floats(0.0, 1.0),
    st.floats(-1.0, 3.0),
)
def test_arc_distance_radial_inside_sweep_is_exact(cx, cy, rho, th0, sweep, frac, rel):
    arc = Arc((cx, cy), rho, th0, sweep)
    phi = th0 + sweep * frac
    r = rho * (1.0 + rel)  # rel >= -1: from the centre outwards
    q = np.array([[cx + r * math.cos(phi), cy + r * math.sin(phi)]])
    assert arc.distance(q)[0] == pytest.approx(abs(r - rho), abs=1e-13)


@pytest.mark.parametrize("sweep", [1.0, -1.0, 2.5, -4.0, 6.0, 2 * math.pi, -9.0])
def test_arc_distance_at_centre_is_radius(sweep):
    arc = Arc((0.3, -0.2), 0.07, 0.4, sweep)
    assert arc.distance(np.array([[0.3, -0.2]]))[0] == pytest.approx(0.07, abs=1e-15)


@settings(max_examples=25, deadline=None)
@given(
    st.floats(-3.0, 3.0), st.floats(0.2, 5.5), st.booleans(),
    st.lists(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)), min_size=1, max_size=8),
)
def test_arc_distance_matches_dense_sampling(th0, sw, cw, pts):
    """Points anywhere, including near the arc ends and outside the swept span."""
    arc = Arc((0.0, 0.0), 0.1, th0, -sw if cw else sw)
    q = np.array(pts, dtype=float)
    d = arc.distance(q)
    brute, half_h = _brute_distance(arc, q)
    assert np.all(d <= brute + 1e-15)
    assert np.all(d >= brute - half_h)


def test_arc_distance_just_past_the_ends():
    arc = Arc((0.0, 0.0), 1.0, 0.0, math.pi / 2)
    # Past the start (angle slightly negative) at radius 2: the nearest point is the start.
    eps = 1e-3
    q = np.array([[2 * math.cos(-eps), 2 * math.sin(-eps)]])
    expected = math.hypot(q[0, 0] - 1.0, q[0, 1])
    assert arc.distance(q)[0] == pytest.approx(expected, abs=1e-15)
    assert expected > 1.0  # genuinely not the radial distance
    # Just inside the end: radial.
    q = np.array([[2 * math.cos(math.pi / 2 - eps), 2 * math.sin(math.pi / 2 - eps)]])
    assert arc.distance(q)[0] == pytest.approx(1.0, abs=1e-14)


def test_arc_geometry_and_bounding_box():
    arc = Arc((1.0, 2.0), 0.5, math.pi / 4, -math.pi)  # clockwise half turn
    assert arc.length == pytest.approx(0.5 * math.pi)
    assert arc.curvature(0.3)[0] == pytest.approx(-2.0)
    s = np.linspace(0.0, arc.length, 100_001)
    pts = arc.point(s)
    lo, hi = arc.bounding_box()
    assert np.allclose(lo, pts.min(axis=0), atol=1e-10)
    assert np.allclose(hi, pts.max(axis=0), atol=1e-10)
    # Tangent is the derivative of the point with respect to arc length.
    h = 1e-6
    fd = (arc.point(0.2 + h) - arc.point(0.2 - h)) / (2 * h)
    assert np.allclose(fd, arc.tangent(0.2), atol=1e-8)


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: Line((0.0, float("nan")), (1.0, 0.0)), "Line.p0"),
        (lambda: Line((0.0, 0.0), (0.0, 0.0)), "Line.p1"),
        (lambda: Arc((0.0, 0.0), 0.0, 0.0, 1.0), "Arc.radius"),
        (lambda: Arc((0.0, 0.0), -1.0, 0.0, 1.0), "Arc.radius"),
        (lambda: Arc((0.0, 0.0), 1.0, 0.0, 0.0), "Arc.sweep"),
        (lambda: Arc((float("inf"), 0.0), 1.0, 0.0, 1.0), "Arc.center"),
        (lambda: Arc((0.0, 0.0), 1.0, float("nan"), 1.0), "Arc.theta0"),
        (lambda: ToolPath([]), "path.segments"),
        (lambda: ToolPath([Line((0, 0), (1, 0)), "G1 X2"]), "path.segments[1]"),
        (lambda: ToolPath([Line((0, 0), (1, 0)), Line((1, 1e-9), (2, 0))]), "path.segments[1]"),
    ],
)
def test_bad_geometry_raises_input_error(make, field):
    with pytest.raises(InputError) as exc:
        make()
    assert exc.value.field == field


# ---------------------------------------------------------------------------------- paths


def test_path_continuity_corners_and_curvature_breaks():
    # Square corner, then a tangent arc, then a tangent line.
    p = ToolPath(
        [
            Line((0.0, 0.0), (1.0, 0.0)),
            Line((1.0, 0.0), (1.0, 1.0)),
            Arc((0.0, 1.0), 1.0, 0.0, math.pi / 2),
            Line((0.0, 2.0), (-1.0, 2.0)),
        ]
    )
    assert p.corners == (1,)
    assert p.curvature_breaks == (1, 2, 3)
    assert p.length == pytest.approx(3.0 + math.pi / 2)
    # Joins within 1e-12 m are accepted.
    ToolPath([Line((0, 0), (1, 0)), Line((1 + 5e-13, 0), (2, 0))])


def test_path_point_tangent_curvature_vectorised_and_consistent():
    p = yuan_circle()
    s = np.linspace(0.0, p.length, 1001)
    pts = p.point(s)
    assert pts.shape == (1001, 2)
    assert np.allclose(p.point(0.0), [[0.05, -0.05]])
    assert np.allclose(p.point(p.length), [[0.05, 0.05]])
    assert np.all(p.distance(pts) < 1e-15)
    k = p.curvature(s)
    on_arc = (s > p.breaks[1]) & (s < p.breaks[2])
    assert np.allclose(k[on_arc], 20.0) and np.allclose(k[~on_arc & (s < p.breaks[1])], 0.0)
    h = 1e-7
    si = s[1:-1]
    fd = (p.point(si + h) - p.point(si - h)) / (2 * h)
    away = np.min(np.abs(si[:, None] - p.breaks[None, :]), axis=1) > 2 * h
    assert np.allclose(fd[away], p.tangent(si)[away], atol=1e-6)
    assert np.allclose(np.hypot(*p.tangent(s).T), 1.0)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)), min_size=1, max_size=10))
def test_path_distance_is_min_over_segments(pts):
    p = ToolPath(
        [Line((0.0, 0.0), (0.1, 0.0)), Arc((0.1, 0.1), 0.1, -math.pi / 2, math.pi),
         Line((0.1, 0.2), (-0.2, 0.2))]
    )
    q = np.array(pts)
    d = p.distance(q)
    per_seg = [_brute_distance(g, q) for g in p.segments]
    brute = np.min([b[0] for b in per_seg], axis=0)
    half_h = max(b[1] for b in per_seg)
    assert np.all(d <= brute + 1e-15)
    assert np.all(d >= brute - half_h)


def test_path_distance_rejects_bad_points():
    p = garcia_diagonal()
    with pytest.raises(InputError) as exc:
        p.distance(np.array([[0.0, float("nan")]]))
    assert exc.value.field == "points"
    with pytest.raises(InputError):
        p.distance(np.zeros((3, 3)))


def test_workspace_check_names_the_segment():
    p = yuan_circle()
    p.check_workspace((-0.055, 0.055), (-1.5, 1.5))
    with pytest.raises(InputError) as exc:
        p.check_workspace((-0.049, 0.06), (-1.5, 1.5))  # the circle reaches x = -0.05
    assert exc.value.field == "path.segments[1]"
    with pytest.raises(InputError) as exc:
        p.check_workspace((-0.06, 0.06), (-0.04, 1.5))  # the lead-in starts at y = -0.05
    assert exc.value.field == "path.segments[0]"


def test_builders():
    yc = yuan_circle()
    assert [type(g).__name__ for g in yc.segments] == ["Line", "Arc", "Line"]
    assert yc.corners == ()  # tangent lead-in/out: no stop needed
    assert yc.segments[1].length == pytest.approx(2 * math.pi * 0.05)
    lo, hi = yc.bounding_box()
    assert np.allclose(lo, [-0.05, -0.05]) and np.allclose(hi, [0.05, 0.05])
    # Lead-in direction is +y (the beam axis accelerates), tangent to the circle at (0.05, 0).
    assert np.allclose(yc.segments[0].tangent(0.0), [[0.0, 1.0]])
    assert np.allclose(yc.segments[0].end, [0.05, 0.0])

    p2p = garcia_point_to_point()
    assert np.allclose(p2p.start, [0.2, -0.2]) and np.allclose(p2p.end, [0.2, 0.2])
    dg = garcia_diagonal()
    assert np.allclose(dg.start, [-0.2, -0.2]) and np.allclose(dg.end, [0.2, 0.2])

    bb = garcia_ballbar()
    assert len(bb.segments) == 3 and bb.corners == () and bb.curvature_breaks == ()
    assert all(g.sweep == pytest.approx(-2 * math.pi) for g in bb.segments)  # clockwise
    assert bb.length == pytest.approx(3 * 2 * math.pi * 0.1)
    for bad in [dict(laps=0), dict(radius=-0.1)]:
        with pytest.raises(InputError):
            garcia_ballbar(**bad)
    with pytest.raises(InputError) as exc:
        yuan_circle(lead_in=0.0)
    assert exc.value.field == "lead_in"


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)), min_size=1, max_size=10))
def test_closest_point_realises_the_distance(pts):
    p = ToolPath(
        [Line((0.0, 0.0), (0.1, 0.0)), Arc((0.1, 0.1), 0.1, -math.pi / 2, math.pi),
         Line((0.1, 0.2), (-0.2, 0.2)), Arc((-0.2, 0.1), 0.1, math.pi / 2, -7.0)]
    )
    q = np.array(pts)
    s, foot, dist = p.closest(q)
    assert np.allclose(dist, p.distance(q), rtol=0, atol=0)
    assert np.all((s >= 0) & (s <= p.length))
    assert np.allclose(foot, p.point(s), atol=1e-15)
    assert np.allclose(np.hypot(*(q - foot).T), dist, rtol=0, atol=1e-14)


def test_closest_point_at_arc_centre_and_on_path():
    p = yuan_circle()
    s, foot, dist = p.closest(np.array([[0.0, 0.0], [0.05, -0.02], [-0.05, 0.0]]))
    assert dist[0] == pytest.approx(0.05) and np.hypot(*foot[0]) == pytest.approx(0.05)
    assert s[1] == pytest.approx(0.03) and dist[1] == pytest.approx(0.0, abs=1e-17)
    assert s[2] == pytest.approx(0.05 + math.pi * 0.05) and dist[2] < 1e-16
