"""DXF drawings as part programs: ``read_dxf -> PartProgram``, through ezdxf.

What is read (model space, optionally only some layers):

* ``LINE``, ``ARC``, ``CIRCLE``, ``LWPOLYLINE`` and 2D/3D ``POLYLINE`` (bulges become exact
  arcs: sweep ``4 atan(bulge)``), all kept exactly;
* ``SPLINE`` and ``ELLIPSE``, replaced by tangent-continuous biarcs within
  ``approx_tolerance`` (default 1 um); the deviation measured is reported in
  ``PartProgram.max_deviation`` so that it enters the error budget (docs/theory.md §4).

Every other entity type is refused with its handle and layer (select the cutting layers with
``layers=``). The pieces are chained into closed contours: two ends join when they lie within
``gap_tolerance`` (default 1 um) of each other and of no third end; an end with no partner is an
open contour and is refused with its location and the nearest other end, three ends at one place
are refused as branching. Joints inside the tolerance are snapped to their midpoint (arcs keep
the nearest circle through the new ends; the change is part of ``max_deviation``).

Contours nested inside an odd number of others are holes; they are cut counter-clockwise and the
outer profiles clockwise, so the part is always on the right of the beam and the scrap on the
left. A contour is cut only after every contour inside it (holes before the outer profile),
choosing the nearest available one; it starts at the middle of its longest segment with a
straight lead-in of ``lead_in`` (default 2 mm) from the scrap side, perpendicular to the contour
and shortened (halved, with a note) until it keeps clear of its own contour.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mpc_gantry.errors import InputError
from mpc_gantry.motion.part import (
    ARC_RADIUS_MAX,
    LENGTH_UNITS,
    ArcSegment,
    LineSegment,
    Move,
    PartProgram,
    PartSegment,
    Point,
    arc_or_chord,
    arc_through,
    tangent_arc,
)
from mpc_gantry.motion.paths import ToolPath
from mpc_gantry.validation import check_number

__all__ = [
    "DEFAULT_APPROX_TOLERANCE",
    "DEFAULT_GAP_TOLERANCE",
    "DEFAULT_LEAD_IN",
    "SUPPORTED_ENTITIES",
    "read_dxf",
]

#: Largest distance [m] between a SPLINE/ELLIPSE and the arcs that replace it.
DEFAULT_APPROX_TOLERANCE = 1e-6
#: Largest gap [m] closed between the ends of two entities.
DEFAULT_GAP_TOLERANCE = 1e-6
#: Length of the straight lead-in [m].
DEFAULT_LEAD_IN = 2e-3
#: Entity types read from the drawing.
SUPPORTED_ENTITIES = ("LINE", "ARC", "CIRCLE", "LWPOLYLINE", "POLYLINE", "SPLINE", "ELLIPSE")

_INSUNITS = {1: "inch", 4: "mm", 5: "cm", 6: "m"}
_TWO_PI = 2.0 * math.pi
_CURVE_SAMPLES = 65  # points per fitted piece at which the curve is compared with its arcs
_ARC_SAMPLES = 17  # points per fitted arc compared with the curve
_MAX_PIECES = 100_000

FloatArray = NDArray[np.float64]


@dataclass
class _Chain:
    """Consecutive segments from one entity (exact joints), and where they came from."""

    segments: list[PartSegment]
    label: str


@dataclass
class _Contour:
    segments: list[PartSegment]
    labels: list[str]
    inside: set[int] = field(default_factory=set)  # contours containing this one
    depth: int = 0


@dataclass
class _Reader:
    scale: float
    unit: str
    approx_tol: float
    notes: list[str] = field(default_factory=list)
    deviation: float = 0.0

    def pt(self, v: Any) -> Point:
        return (float(v[0]) * self.scale, float(v[1]) * self.scale)

    def where(self, p: Point) -> str:
        return f"({p[0] / self.scale:.6g}, {p[1] / self.scale:.6g}) {self.unit}"


def _label(e: Any) -> str:
    return f"{e.dxftype()} #{e.dxf.handle} (layer {e.dxf.layer})"


def _refuse(e: Any, value: Any, allowed: str) -> InputError:
    return InputError(_label(e), value, allowed)


def _check_normal(e: Any) -> float:
    """+1 or -1: the entity's normal along +Z or -Z; anything else is refused."""
    ext = e.dxf.get("extrusion", (0.0, 0.0, 1.0))
    if abs(ext[0]) > 1e-9 or abs(ext[1]) > 1e-9 or ext[2] == 0.0:
        raise _refuse(e, f"extrusion {tuple(ext)}", "an entity in the XY plane (normal +-Z)")
    return 1.0 if ext[2] > 0 else -1.0


# ----------------------------------------------------------------------------- exact entities


def _line(r: _Reader, e: Any) -> list[PartSegment]:
    a, b = e.dxf.start, e.dxf.end
    if abs(a[2] - b[2]) > 1e-9 * max(1.0, abs(a[2]), abs(b[2])):
        raise _refuse(e, f"z from {a[2]:g} to {b[2]:g}", "a line in one XY plane")
    p, q = r.pt(a), r.pt(b)
    if p == q:
        r.notes.append(f"{_label(e)}: zero-length line skipped")
        return []
    return [LineSegment(p, q)]


def _arc(r: _Reader, e: Any) -> list[PartSegment]:
    sgn = _check_normal(e)
    center = r.pt(e.ocs().to_wcs(e.dxf.center))
    sweep_deg = math.fmod(e.dxf.end_angle - e.dxf.start_angle, 360.0)
    if sweep_deg <= 0.0:
        sweep_deg += 360.0
    start, end = r.pt(e.start_point), r.pt(e.end_point)
    if sweep_deg == 360.0:
        return _circle(r, e)
    seg, sagitta = arc_or_chord(start, end, center, sgn * math.radians(sweep_deg))
    r.deviation = max(r.deviation, sagitta)
    return [seg]


def _circle(r: _Reader, e: Any) -> list[PartSegment]:
    sgn = _check_normal(e)
    ocs = e.ocs()
    c = e.dxf.center
    center = r.pt(ocs.to_wcs(c))
    start = r.pt(ocs.to_wcs((c[0] + e.dxf.radius, c[1], c[2])))
    if math.dist(start, center) > ARC_RADIUS_MAX:
        raise _refuse(e, f"radius {e.dxf.radius:g}", f"a radius up to {ARC_RADIUS_MAX:g} m")
    return [ArcSegment(start, start, center, sgn * _TWO_PI)]


def _bulge_segment(r: _Reader, p: Point, q: Point, bulge: float, sgn: float) -> PartSegment:
    """The exact arc (or line) of a polyline vertex pair; ``sgn`` -1 for a mirrored OCS."""
    if bulge == 0.0:
        return LineSegment(p, q)
    sweep = 4.0 * math.atan(bulge) * sgn
    dx, dy = q[0] - p[0], q[1] - p[1]
    # centre = chord midpoint + left normal * (|chord| / 2) / tan(sweep / 2)
    k = 0.5 / math.tan(0.5 * sweep)
    center = (0.5 * (p[0] + q[0]) - k * dy, 0.5 * (p[1] + q[1]) + k * dx)
    seg, sagitta = arc_or_chord(p, q, center, sweep)
    r.deviation = max(r.deviation, sagitta)
    return seg


def _vertices_to_segments(
    r: _Reader, e: Any, pts: list[Point], bulges: list[float], closed: bool, sgn: float
) -> list[PartSegment]:
    n = len(pts)
    segs: list[PartSegment] = []
    skipped = 0
    for i in range(n if closed else n - 1):
        p, q = pts[i], pts[(i + 1) % n]
        if p == q:
            skipped += 1
            continue
        segs.append(_bulge_segment(r, p, q, bulges[i], sgn))
    if skipped:
        r.notes.append(f"{_label(e)}: {skipped} zero-length vertex pair(s) skipped")
    return segs


def _lwpolyline(r: _Reader, e: Any) -> list[PartSegment]:
    sgn = _check_normal(e)
    ocs, z = e.ocs(), e.dxf.elevation
    raw = list(e.get_points("xyb"))
    pts = [r.pt(ocs.to_wcs((x, y, z))) for x, y, _ in raw]
    return _vertices_to_segments(r, e, pts, [float(b) for _, _, b in raw], e.closed, sgn)


def _polyline(r: _Reader, e: Any) -> list[PartSegment]:
    if e.is_poly_face_mesh or e.is_polygon_mesh:
        raise _refuse(e, "a mesh", "a 2D or 3D polyline (meshes are not contours)")
    if e.dxf.flags & 6:
        raise _refuse(e, "a curve- or spline-fit polyline", "a polyline of lines and bulges")
    verts = list(e.vertices)
    if e.is_2d_polyline:
        sgn = _check_normal(e)
        ocs = e.ocs()
        pts = [r.pt(ocs.to_wcs(v.dxf.location)) for v in verts]
        bulges = [float(v.dxf.get("bulge", 0.0)) for v in verts]
    else:
        sgn = 1.0
        zs = [v.dxf.location[2] for v in verts]
        if zs and max(zs) - min(zs) > 1e-9 * max(1.0, max(abs(z) for z in zs)):
            raise _refuse(e, f"z in [{min(zs):g}, {max(zs):g}]", "a polyline in one XY plane")
        pts = [r.pt(v.dxf.location) for v in verts]
        bulges = [0.0] * len(verts)
    return _vertices_to_segments(r, e, pts, bulges, e.is_closed, sgn)


# ----------------------------------------------------------------------------- fitted curves


def _unit(v: FloatArray) -> Point | None:
    n = float(np.hypot(v[0], v[1]))
    return (float(v[0]) / n, float(v[1]) / n) if n > 0.0 else None


def _biarc(p0: Point, t0: Point, p1: Point, t1: Point) -> list[PartSegment] | None:
    """Two tangent arcs from (p0, t0) to (p1, t1), equal tangent lengths; None if degenerate."""
    vx, vy = p1[0] - p0[0], p1[1] - p0[1]
    vv = vx * vx + vy * vy
    tx, ty = t0[0] + t1[0], t0[1] + t1[1]
    vt = vx * tx + vy * ty
    a = 2.0 * (t0[0] * t1[0] + t0[1] * t1[1] - 1.0)
    if vv == 0.0:
        return None
    if abs(a) < 1e-12:
        if vt <= 0.0:
            return None
        d = vv / (2.0 * vt)
    else:
        # a d^2 - 2 vt d + vv = 0 with a < 0: the positive root
        d = (vt - math.sqrt(vt * vt - a * vv)) / a
    if not d > 0.0:
        return None
    q0 = (p0[0] + d * t0[0], p0[1] + d * t0[1])
    q1 = (p1[0] - d * t1[0], p1[1] - d * t1[1])
    pm = (0.5 * (q0[0] + q1[0]), 0.5 * (q0[1] + q1[1]))
    tm = _unit(np.array([q1[0] - q0[0], q1[1] - q0[1]])) or t0
    pieces = [tangent_arc(p0, t0, pm), tangent_arc(pm, tm, p1)]
    return [s for s in pieces if s.start != s.end]


def _polyline_distance(q: FloatArray, poly: FloatArray) -> FloatArray:
    """Distance [m] from points q (m, 2) to the polyline through poly (n, 2)."""
    a, b = poly[:-1], poly[1:]
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    w = q[:, None, :] - a[None, :, :]
    lam = np.clip(np.einsum("mij,ij->mi", w, d) / dd, 0.0, 1.0)
    foot = a[None, :, :] + lam[..., None] * d[None, :, :]
    return np.asarray(np.min(np.hypot(*(q[:, None, :] - foot).transpose(2, 0, 1)), axis=1))


def _fit_deviation(segs: list[PartSegment], curve: FloatArray) -> float:
    """Curve samples to the arcs (exact), and arc samples to the curve's sample polyline."""
    path = ToolPath([s.to_path() for s in segs])
    dev = float(np.max(path.distance(curve)))
    s = np.linspace(0.0, path.length, _ARC_SAMPLES * len(segs))
    return max(dev, float(np.max(_polyline_distance(path.point(s), curve))))


def _fit_curve(
    r: _Reader,
    e: Any,
    point: Callable[[FloatArray], FloatArray],
    deriv: Callable[[float], FloatArray],
    breaks: list[float],
    closed: bool,
) -> list[PartSegment]:
    """Biarcs within ``r.approx_tol`` of the curve point(t) [m] over the parameter breaks."""
    pts: list[Point] = [(float(p[0]), float(p[1])) for p in point(np.asarray(breaks))]
    if closed:
        pts[-1] = pts[0]
    out: list[PartSegment] = []
    worst = 0.0
    span = breaks[-1] - breaks[0]
    stack = [(breaks[i], breaks[i + 1], pts[i], pts[i + 1]) for i in range(len(pts) - 1)][::-1]
    while stack:
        ta, tb, pa, pb = stack.pop()
        if pa == pb:
            continue
        h = 1e-9 * (tb - ta)
        t0, t1 = _unit(deriv(ta + h)), _unit(deriv(tb - h))
        segs = _biarc(pa, t0, pb, t1) if t0 is not None and t1 is not None else None
        if segs:
            dev = _fit_deviation(segs, point(np.linspace(ta, tb, _CURVE_SAMPLES)))
            if dev <= r.approx_tol:
                out.extend(segs)
                worst = max(worst, dev)
                continue
        if tb - ta < 1e-9 * span or len(out) + len(stack) > _MAX_PIECES:
            raise _refuse(
                e, f"no arcs within {r.approx_tol:g} m near parameter {ta:g}",
                "a smooth curve (a cusp or a zero-length span cannot be fitted)",
            )
        tm = 0.5 * (ta + tb)
        pm_arr = point(np.array([tm]))[0]
        pm = (float(pm_arr[0]), float(pm_arr[1]))
        stack.append((tm, tb, pm, pb))
        stack.append((ta, tm, pa, pm))
    r.deviation = max(r.deviation, worst)
    r.notes.append(
        f"{_label(e)}: {len(out)} arcs, largest measured deviation {worst:.3g} m "
        f"(limit {r.approx_tol:g} m)"
    )
    return out


def _spline(r: _Reader, e: Any) -> list[PartSegment]:
    bs = e.construction_tool()
    zs = [float(p[2]) for p in bs.control_points]
    if max(zs) - min(zs) > 1e-9 * max(1.0, max(abs(z) for z in zs)):
        raise _refuse(e, f"z in [{min(zs):g}, {max(zs):g}]", "a spline in one XY plane")
    knots = sorted({float(k) for k in bs.knots() if 0.0 <= k <= bs.max_t})
    s = r.scale

    def point(t: FloatArray) -> FloatArray:
        return np.array([(p[0] * s, p[1] * s) for p in bs.points(t)], dtype=float)

    def deriv(t: float) -> FloatArray:
        d1 = bs.derivative(t, n=1)[1]
        return np.array([d1[0], d1[1]], dtype=float)

    pts = point(np.array([knots[0], knots[-1]]))
    closed = bool(np.all(pts[0] == pts[-1]))
    return _fit_curve(r, e, point, deriv, knots, closed)


def _ellipse(r: _Reader, e: Any) -> list[PartSegment]:
    _check_normal(e)
    ct = e.construction_tool()
    c = np.array([ct.center[0], ct.center[1]], dtype=float) * r.scale
    major = np.array([ct.major_axis[0], ct.major_axis[1]], dtype=float) * r.scale
    minor = np.array([ct.minor_axis[0], ct.minor_axis[1]], dtype=float) * r.scale
    t0, t1 = float(ct.start_param), float(ct.end_param)
    if t1 <= t0:
        t1 += _TWO_PI
    closed = math.isclose(t1 - t0, _TWO_PI, rel_tol=0.0, abs_tol=1e-12)
    n = max(1, math.ceil((t1 - t0) / (0.5 * math.pi) - 1e-9))

    def point(t: FloatArray) -> FloatArray:
        t = np.asarray(t, dtype=float)
        return np.asarray(c + np.outer(np.cos(t), major) + np.outer(np.sin(t), minor))

    def deriv(t: float) -> FloatArray:
        return np.asarray(-math.sin(t) * major + math.cos(t) * minor)

    return _fit_curve(r, e, point, deriv, list(np.linspace(t0, t1, n + 1)), closed)


_HANDLERS: dict[str, Callable[[_Reader, Any], list[PartSegment]]] = {
    "LINE": _line,
    "ARC": _arc,
    "CIRCLE": _circle,
    "LWPOLYLINE": _lwpolyline,
    "POLYLINE": _polyline,
    "SPLINE": _spline,
    "ELLIPSE": _ellipse,
}


# ----------------------------------------------------------------------------- chaining


def _reversed(segs: list[PartSegment]) -> list[PartSegment]:
    return [s.reversed() for s in reversed(segs)]


def _endpoint_partners(ends: list[Point], gap: float) -> list[list[int]]:
    """For each end, the other ends within ``gap`` [m] (a grid of cell ``gap``: linear time)."""
    cell = gap if gap > 0.0 else 1.0
    grid: dict[tuple[int, int], list[int]] = {}
    keys = [(math.floor(p[0] / cell), math.floor(p[1] / cell)) for p in ends]
    for k, key in enumerate(keys):
        grid.setdefault(key, []).append(k)
    out: list[list[int]] = []
    for k, (p, (i, j)) in enumerate(zip(ends, keys, strict=True)):
        near = [
            m
            for di in (-1, 0, 1)
            for dj in (-1, 0, 1)
            for m in grid.get((i + di, j + dj), ())
            if m != k and math.dist(p, ends[m]) <= gap
        ]
        out.append(near)
    return out


def _match_ends(r: _Reader, chains: list[_Chain], gap: float) -> list[int]:
    ends = [p for ch in chains for p in (ch.segments[0].start, ch.segments[-1].end)]
    partners = _endpoint_partners(ends, gap)
    out: list[int] = []
    for k, near in enumerate(partners):
        label = chains[k // 2].label
        side = "end" if k % 2 else "start"
        if len(near) > 1:
            who = ", ".join(chains[m // 2].label for m in [k, *near])
            raise InputError(
                f"contour at {r.where(ends[k])}",
                f"{len(near) + 1} ends meet there: {who}",
                "each end joined to exactly one other (duplicate or branching geometry)",
            )
        if not near:
            others = [m for m in range(len(ends)) if m != k]
            if others:
                m = min(others, key=lambda m: math.dist(ends[k], ends[m]))
                nearest = (
                    f"; the nearest other end is {math.dist(ends[k], ends[m]):.6g} m away at "
                    f"{r.where(ends[m])} ({chains[m // 2].label})"
                )
            else:
                nearest = ""
            raise InputError(
                f"open contour at {r.where(ends[k])}",
                f"the {side} of {label} has no other end within {gap:g} m{nearest}",
                f"closed contours: every end within gap_tolerance = {gap:g} m of another",
            )
        out.append(near[0])
    return out


def _snap_joints(r: _Reader, segs: list[PartSegment]) -> list[PartSegment]:
    """Make every joint of a closed chain exact: the midpoint of the two ends."""
    n = len(segs)
    joints = []
    for i in range(n):
        a, b = segs[i - 1].end, segs[i].start
        joints.append(a if a == b else (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])))
    out: list[PartSegment] = []
    for i, s in enumerate(segs):
        start, end = joints[i], joints[(i + 1) % n]
        if start == s.start and end == s.end:
            out.append(s)
            continue
        shift = max(math.dist(start, s.start), math.dist(end, s.end))
        new: PartSegment
        if isinstance(s, ArcSegment):
            new, dev = arc_through(start, end, s.center, s.sweep, radius=s.radius)
            if start == end and abs(s.sweep) < math.pi:
                raise InputError(
                    f"contour at {r.where(start)}", "an arc shorter than the gap tolerance",
                    "entities longer than gap_tolerance",
                )
            shift = max(shift, dev)
        else:
            if start == end:
                raise InputError(
                    f"contour at {r.where(start)}", "a line shorter than the gap tolerance",
                    "entities longer than gap_tolerance",
                )
            new = LineSegment(start, end)
        r.deviation = max(r.deviation, shift)
        out.append(new)
    return out


def _chain_contours(r: _Reader, chains: list[_Chain], gap: float) -> list[_Contour]:
    contours = [
        _Contour(ch.segments, [ch.label])
        for ch in chains
        if ch.segments[0].start == ch.segments[-1].end
    ]
    open_ = [ch for ch in chains if ch.segments[0].start != ch.segments[-1].end]
    partner = _match_ends(r, open_, gap)
    used = [False] * len(open_)
    for first in range(len(open_)):
        if used[first]:
            continue
        segs: list[PartSegment] = []
        labels: list[str] = []
        ci, forward = first, True
        while True:
            used[ci] = True
            segs.extend(open_[ci].segments if forward else _reversed(open_[ci].segments))
            labels.append(open_[ci].label)
            nxt = partner[2 * ci + (1 if forward else 0)]
            ci, forward = nxt // 2, nxt % 2 == 0
            if ci == first:
                break
        contours.append(_Contour(_snap_joints(r, segs), labels))
    return contours


# ----------------------------------------------------------------------------- nesting, order


def _signed_area(segs: list[PartSegment]) -> float:
    """Area [m^2] enclosed, positive for counter-clockwise (chords plus circular segments)."""
    total = 0.0
    for s in segs:
        total += 0.5 * (s.start[0] * s.end[1] - s.end[0] * s.start[1])
        if isinstance(s, ArcSegment):
            total += 0.5 * s.radius**2 * (s.sweep - math.sin(s.sweep))
    return total


def _winding(segs: list[PartSegment], p: Point) -> int:
    """Winding number of a closed chain about p (exact for arcs, p off the chain)."""
    total = 0.0
    for s in segs:
        ax, ay = s.start[0] - p[0], s.start[1] - p[1]
        bx, by = s.end[0] - p[0], s.end[1] - p[1]
        total += math.atan2(ax * by - ay * bx, ax * bx + ay * by)
        if isinstance(s, ArcSegment) and math.dist(p, s.center) < s.radius:
            # the arc minus its chord winds once around the points of its circular segment
            m = s.point_at(0.5)
            cx, cy = s.end[0] - s.start[0], s.end[1] - s.start[1]
            side_p = cx * (p[1] - s.start[1]) - cy * (p[0] - s.start[0])
            side_m = cx * (m[1] - s.start[1]) - cy * (m[0] - s.start[0])
            if s.start == s.end or side_p * side_m > 0.0:
                total += math.copysign(_TWO_PI, s.sweep)
    return round(total / _TWO_PI)


def _nest(contours: list[_Contour]) -> None:
    boxes = [ToolPath([s.to_path() for s in c.segments]).bounding_box() for c in contours]
    for i, ci in enumerate(contours):
        p = ci.segments[0].start
        for j, cj in enumerate(contours):
            lo, hi = boxes[j]
            if i == j or not (lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1]):
                continue
            if _winding(cj.segments, p) != 0:
                ci.inside.add(j)
        ci.depth = len(ci.inside)


def _orient_and_open(c: _Contour) -> None:
    """Holes counter-clockwise, outer profiles clockwise; start mid-way along the longest
    segment (a smooth point, where a perpendicular lead-in is well defined)."""
    want_ccw = c.depth % 2 == 1
    if (_signed_area(c.segments) > 0.0) != want_ccw:
        c.segments = _reversed(c.segments)
    k = max(range(len(c.segments)), key=lambda i: c.segments[i].length)
    first, second = c.segments[k].split()
    c.segments = [second, *c.segments[k + 1 :], *c.segments[:k], first]


def _lead_in(r: _Reader, c: _Contour, name: str, length: float) -> LineSegment | None:
    if length == 0.0:
        return None
    s = c.segments[0].start
    t = c.segments[0].tangent()
    path = ToolPath([g.to_path() for g in c.segments])
    for _ in range(12):
        p = (s[0] - length * t[1], s[1] + length * t[0])  # left of the travel: the scrap side
        if float(path.distance(np.array(p))[0]) >= length * (1.0 - 1e-9):
            return LineSegment(p, s)
        length *= 0.5
        r.notes.append(f"{name}: lead-in halved to {length:.4g} m to keep clear of the contour")
    raise InputError(f"{name} at {r.where(s)}", "no room for a lead-in", "a contour with room")


def _order(contours: list[_Contour]) -> list[int]:
    """Nearest available contour first; a contour is available once all inside it are cut."""
    pending = [0] * len(contours)
    for c in contours:
        for j in c.inside:
            pending[j] += 1
    avail = {i for i, n in enumerate(pending) if n == 0}
    pos: Point = (0.0, 0.0)
    order: list[int] = []
    while avail:
        i = min(avail, key=lambda k: (math.dist(pos, contours[k].segments[0].start), k))
        avail.remove(i)
        order.append(i)
        pos = contours[i].segments[0].start
        for j in contours[i].inside:
            pending[j] -= 1
            if pending[j] == 0:
                avail.add(j)
    return order


# ----------------------------------------------------------------------------- entry point


def _read_entities(r: _Reader, doc: Any, layers: Collection[str] | None) -> list[_Chain]:
    chains: list[_Chain] = []
    for e in doc.modelspace():
        if layers is not None and e.dxf.layer not in layers:
            continue
        handler = _HANDLERS.get(e.dxftype())
        if handler is None:
            raise _refuse(
                e, e.dxftype(), f"one of {', '.join(SUPPORTED_ENTITIES)} (choose the cutting "
                "layers with layers=...)",
            )
        segs = handler(r, e)
        if segs:
            chains.append(_Chain(segs, _label(e)))
    return chains


def _drawing_units(doc: Any, units: str | None, name: str) -> str:
    if units is not None:
        if units not in LENGTH_UNITS:
            raise InputError("units", units, f"one of {sorted(LENGTH_UNITS)}")
        return units
    code = doc.header.get("$INSUNITS", 0)
    if code not in _INSUNITS:
        raise InputError(
            "$INSUNITS", code, "1 (inch), 4 (mm), 5 (cm) or 6 (m) in the drawing, or units=",
            name,
        )
    return _INSUNITS[code]


def _open(path: str | os.PathLike[str]) -> Any:
    from ezdxf.filemanagement import readfile
    from ezdxf.lldxf.const import DXFStructureError

    try:
        return readfile(os.fspath(path))
    except OSError as exc:
        raise InputError("dxf", os.fspath(path), f"a readable DXF file ({exc})") from None
    except DXFStructureError as exc:
        raise InputError("dxf", os.fspath(path), f"a valid DXF file ({exc})") from None


def _contour_name(c: _Contour, k: int) -> str:
    kind = "hole" if c.depth % 2 else "profile"
    shown = " + ".join(c.labels[:3]) + (f" + {len(c.labels) - 3} more" if len(c.labels) > 3 else "")
    return f"{kind} {k}: {shown}"


def read_dxf(
    path: str | os.PathLike[str],
    *,
    feed: float,
    lead_in: float = DEFAULT_LEAD_IN,
    gap_tolerance: float = DEFAULT_GAP_TOLERANCE,
    approx_tolerance: float = DEFAULT_APPROX_TOLERANCE,
    units: str | None = None,
    layers: Iterable[str] | None = None,
) -> PartProgram:
    """Read the closed contours of a DXF drawing as a :class:`PartProgram`.

    Parameters
    ----------
    path : path-like
        The DXF file.
    feed : float
        Cutting feed [m/s] of every contour.
    lead_in : float
        Length [m] of the straight lead-in of each contour (0: none).
    gap_tolerance : float
        Largest gap [m] closed between two entity ends (>= 0).
    approx_tolerance : float
        Largest distance [m] between a SPLINE or ELLIPSE and its arcs (> 0).
    units : {"mm", "cm", "m", "inch"}, optional
        Drawing units; default from the header ``$INSUNITS`` (refused when unitless).
    layers : iterable of str, optional
        Only entities on these layers are read (default: all).

    Returns
    -------
    PartProgram
        A cut move per contour (lead-in first, ``lead_in=1``), rapids between them.

    Raises
    ------
    InputError
        An unsupported entity (its handle and layer), an open contour or a gap above the
        tolerance (its location), branching geometry, unknown units, an empty drawing.
    """
    f = check_number("feed", feed, unit="m/s", low=0.0, low_open=True)
    lead = check_number("lead_in", lead_in, unit="m", low=0.0)
    gap = check_number("gap_tolerance", gap_tolerance, unit="m", low=0.0)
    tol = check_number("approx_tolerance", approx_tolerance, unit="m", low=0.0, low_open=True)
    layer_set = None if layers is None else {layers} if isinstance(layers, str) else set(layers)
    name = os.fspath(path)
    doc = _open(path)
    unit = _drawing_units(doc, units, name)
    r = _Reader(scale=LENGTH_UNITS[unit], unit=unit, approx_tol=tol)
    chains = _read_entities(r, doc, layer_set)
    if not chains:
        raise InputError("dxf", name, "a drawing with at least one contour (check layers=)")
    contours = _chain_contours(r, chains, gap)
    _nest(contours)
    for c in contours:
        _orient_and_open(c)
    moves: list[Move] = []
    for k, i in enumerate(_order(contours), start=1):
        c = contours[i]
        cname = _contour_name(c, k)
        li = _lead_in(r, c, cname, lead)
        segs: list[PartSegment] = [li, *c.segments] if li is not None else list(c.segments)
        if moves and moves[-1].end != segs[0].start:
            rapid = LineSegment(moves[-1].end, segs[0].start)
            moves.append(Move((rapid,), cut=False, feed=None, origin=f"rapid to {cname}"))
        moves.append(Move(tuple(segs), cut=True, feed=f, origin=cname, lead_in=int(li is not None)))
    return PartProgram(
        moves=tuple(moves), units=unit, source=name, max_deviation=r.deviation,
        notes=tuple(r.notes),
    )
