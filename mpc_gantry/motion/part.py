"""Part programs: what the G-code and DXF readers produce, in metres, before any planning.

A :class:`PartProgram` is the sequence of :class:`Move` objects a cutting machine is told to make:
each move is a chain of :class:`LineSegment` and :class:`ArcSegment` pieces cut with the beam on at
one feed [m/s], or a rapid (beam off, ``feed=None``: the machine's rapid rate). Coordinates are the
part's own (program or drawing) coordinates converted to metres; :meth:`PartProgram.to_toolpath`
places them on the bed with an offset and returns the :class:`~mpc_gantry.motion.paths.ToolPath`
the rest of the toolbox works on.

Consecutive segments share the very same end-point tuple, so the lines of a :class:`ToolPath`
join exactly; an arc's end is recomputed from its centre and angles by :class:`Arc`, which agrees
with the stored end to a few units in the last place (far inside ``JOIN_TOL`` = 1e-12 m).

``PartProgram.max_deviation`` [m] is the largest distance between the geometry the source
describes and the segments stored here (reconciled G-code arcs, snapped DXF joints, arcs fitted to
splines and ellipses). It belongs in the error budget (docs/theory.md §4) next to the tracking
bound: the certified contour error is measured against these segments, not the source.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mpc_gantry.errors import InputError
from mpc_gantry.motion.paths import Arc, Line, ToolPath
from mpc_gantry.validation import check_number

__all__ = [
    "LENGTH_UNITS",
    "Point",
    "LineSegment",
    "ArcSegment",
    "PartSegment",
    "Move",
    "PartProgram",
    "ARC_RADIUS_MAX",
    "arc_or_chord",
    "arc_through",
    "spiral_arcs",
    "tangent_arc",
]

#: Metres per unit of length for the units a part program may be written in.
LENGTH_UNITS: dict[str, float] = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "inch": 0.0254}

#: A point (x, y) [m].
Point = tuple[float, float]

#: Arcs of a larger radius [m] are stored as their chord. :class:`Arc` computes its points as
#: centre + radius * (cos, sin), which loses about radius * 2e-16 m, and an arc's end must meet
#: the next segment within ``JOIN_TOL`` = 1e-12 m: at 100 m the loss is ~1e-14 m. The chord's
#: distance from the arc (its sagitta) is returned as a deviation by :func:`arc_or_chord`.
ARC_RADIUS_MAX = 100.0

_TWO_PI = 2.0 * math.pi


def _sub(a: Point, b: Point) -> Point:
    return (a[0] - b[0], a[1] - b[1])


def _dist(a: Point, b: Point) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _shift(p: Point, off: Point) -> Point:
    return (p[0] + off[0], p[1] + off[1])


@dataclass(frozen=True, slots=True)
class LineSegment:
    """Straight piece from ``start`` to ``end`` (x, y) [m]."""

    start: Point
    end: Point

    @property
    def length(self) -> float:
        """Length [m]."""
        return _dist(self.start, self.end)

    def reversed(self) -> LineSegment:
        """The same line travelled the other way."""
        return LineSegment(self.end, self.start)

    def point_at(self, fraction: float) -> Point:
        """Point at ``fraction`` (0..1) of the length [m]."""
        return (
            self.start[0] + fraction * (self.end[0] - self.start[0]),
            self.start[1] + fraction * (self.end[1] - self.start[1]),
        )

    def split(self) -> tuple[LineSegment, LineSegment]:
        """The two halves, sharing the midpoint."""
        mid = self.point_at(0.5)
        return LineSegment(self.start, mid), LineSegment(mid, self.end)

    def tangent(self, at_end: bool = False) -> Point:
        """Unit direction of travel (the same at both ends)."""
        d = _sub(self.end, self.start)
        n = math.hypot(*d)
        return (d[0] / n, d[1] / n)

    def to_path(self, offset: Point = (0.0, 0.0)) -> Line:
        """The :class:`~mpc_gantry.motion.paths.Line`, shifted by ``offset`` [m]."""
        return Line(_shift(self.start, offset), _shift(self.end, offset))


@dataclass(frozen=True, slots=True)
class ArcSegment:
    """Circular piece from ``start`` to ``end`` about ``center`` (x, y) [m].

    ``sweep`` [rad] is signed (positive counter-clockwise), nonzero, at most 2*pi in magnitude;
    a full circle has ``start == end`` and ``|sweep| = 2*pi``. The radius is the distance from
    the centre to ``start``; the builders put ``end`` on the same circle.
    """

    start: Point
    end: Point
    center: Point
    sweep: float

    @property
    def radius(self) -> float:
        """Radius [m]."""
        return _dist(self.start, self.center)

    @property
    def length(self) -> float:
        """Length [m]."""
        return abs(self.sweep) * self.radius

    @property
    def theta0(self) -> float:
        """Polar angle of the start point about the centre [rad]."""
        return math.atan2(self.start[1] - self.center[1], self.start[0] - self.center[0])

    def reversed(self) -> ArcSegment:
        """The same arc travelled the other way."""
        return ArcSegment(self.end, self.start, self.center, -self.sweep)

    def point_at(self, fraction: float) -> Point:
        """Point at ``fraction`` (0..1) of the sweep [m]."""
        th = self.theta0 + fraction * self.sweep
        r = self.radius
        return (self.center[0] + r * math.cos(th), self.center[1] + r * math.sin(th))

    def split(self) -> tuple[ArcSegment, ArcSegment]:
        """The two halves, sharing the midpoint."""
        mid = self.point_at(0.5)
        half = 0.5 * self.sweep
        return (
            ArcSegment(self.start, mid, self.center, half),
            ArcSegment(mid, self.end, self.center, half),
        )

    def tangent(self, at_end: bool = False) -> Point:
        """Unit direction of travel at the start (or the end)."""
        p = self.end if at_end else self.start
        rx, ry = p[0] - self.center[0], p[1] - self.center[1]
        r = math.hypot(rx, ry)
        s = 1.0 if self.sweep > 0 else -1.0
        return (-s * ry / r, s * rx / r)

    def to_path(self, offset: Point = (0.0, 0.0)) -> Arc:
        """The :class:`~mpc_gantry.motion.paths.Arc`, shifted by ``offset`` [m]."""
        # Angle and radius from the unshifted numbers: a shift must not change the geometry.
        return Arc(_shift(self.center, offset), self.radius, self.theta0, self.sweep)


PartSegment = LineSegment | ArcSegment


def _sweep_between(start: Point, end: Point, center: Point, direction: float) -> float:
    """Signed sweep from ``start`` to ``end`` about ``center`` turning ``direction`` (+-1), in
    (0, 2*pi] in magnitude (a full turn when the angles coincide)."""
    th0 = math.atan2(start[1] - center[1], start[0] - center[0])
    th1 = math.atan2(end[1] - center[1], end[0] - center[0])
    delta = math.fmod(direction * (th1 - th0), _TWO_PI)
    if delta <= 0.0:
        delta += _TWO_PI
    return direction * delta


def arc_or_chord(
    start: Point, end: Point, center: Point, sweep: float
) -> tuple[PartSegment, float]:
    """An :class:`ArcSegment`, or its chord when the radius exceeds :data:`ARC_RADIUS_MAX`.

    Returns
    -------
    segment : ArcSegment or LineSegment
    deviation : float
        Distance [m] between the arc and the segment returned: 0, or the sagitta
        ``2 r sin^2(sweep / 4)`` of the chord.
    """
    r = _dist(start, center)
    if r <= ARC_RADIUS_MAX or start == end:
        return ArcSegment(start, end, center, sweep), 0.0
    return LineSegment(start, end), 2.0 * r * math.sin(0.25 * sweep) ** 2


def _radial_deviation(
    center: Point, shift: Point, r_new: float, theta_s: float, sweep: float, r1: float, r2: float
) -> float:
    """Largest radial distance [m] between the spiral about ``center`` (radius ``r1`` to ``r2``,
    linear in the angle, over the signed ``sweep`` from polar angle ``theta_s``) and the circle of
    radius ``r_new`` about ``center + shift``, measured along rays from ``center``.

    Along the ray at angle theta the circle is at ``r_new + shift . u(theta)`` from ``center`` up
    to ``|shift|^2 / r_new``, so the difference is a sinusoid minus a ramp, zero at both ends; its
    extremes are where the derivative vanishes (``sin(theta - phi) = k``), found in closed form.
    Each point of either curve has a point of the other on its ray, so this bounds the distance
    between them.
    """
    d = math.hypot(*shift)
    phi = math.atan2(shift[1], shift[0])
    direction = 1.0 if sweep > 0 else -1.0
    span = abs(sweep)

    def e(tau: float) -> float:
        th = theta_s + direction * tau
        return r_new - r1 + d * math.cos(th - phi) - (r2 - r1) * tau / span

    taus = [0.0, span]
    if d > 0.0:
        k = -direction * (r2 - r1) / (span * d)
        if abs(k) <= 1.0:
            for alpha in (math.asin(k), math.pi - math.asin(k)):
                tau = math.fmod(direction * (phi + alpha - theta_s), _TWO_PI) % _TWO_PI
                if tau <= span:
                    taus.append(tau)
    return max(abs(e(t)) for t in taus) + d * d / r_new


def arc_through(
    start: Point, end: Point, center: Point, direction: float, radius: float | None = None
) -> tuple[PartSegment, float]:
    """The circular arc from ``start`` to ``end`` whose centre is nearest to ``center``.

    A programmed arc rarely has its end exactly on the start circle (the words are rounded;
    LinuxCNC then cuts a spiral). The arc returned passes through both points exactly; its centre
    is ``center`` moved onto the perpendicular bisector of the chord (by
    ``|r1^2 - r2^2| / (2 |chord|)``, with ``r1``, ``r2`` the distances of ``start`` and ``end``
    from ``center``). ``start == end`` gives the full circle about ``center``.

    Parameters
    ----------
    start, end : (float, float)
        End points [m].
    center : (float, float)
        Programmed centre [m].
    direction : float
        Turning sense: > 0 counter-clockwise, < 0 clockwise.
    radius : float, optional
        Nominal radius [m] of the programmed arc (a DXF arc whose ends were snapped, an R-word).
        Without it the programmed curve is the controller's spiral from ``r1`` to ``r2``.

    Returns
    -------
    arc : ArcSegment or LineSegment
        The arc (its chord above :data:`ARC_RADIUS_MAX`, see :func:`arc_or_chord`).
    deviation : float
        Bound [m] on the distance between the programmed arc (or spiral) and the returned one:
        the radial bound of :func:`_radial_deviation` while the centre moved by less than half the
        radius, else ``|c' - c| + max |r' - r_programmed|``; plus the chord's sagitta if any.
    """
    sgn = 1.0 if direction > 0 else -1.0
    if start == end:
        return ArcSegment(start, end, center, sgn * _TWO_PI), 0.0
    mx, my = 0.5 * (start[0] + end[0]), 0.5 * (start[1] + end[1])
    dx, dy = end[0] - start[0], end[1] - start[1]
    lam = ((center[0] - mx) * dx + (center[1] - my) * dy) / (dx * dx + dy * dy)
    c2 = (center[0] - lam * dx, center[1] - lam * dy)
    r_new = _dist(start, c2)
    if radius is None:
        r1, r2 = _dist(start, center), _dist(end, center)
    else:
        r1 = r2 = radius
    shift = _sub(c2, center)
    deviation = math.hypot(*shift) + max(abs(r_new - r1), abs(r_new - r2))
    if math.hypot(*shift) < 0.5 * r_new:
        theta_s = math.atan2(start[1] - center[1], start[0] - center[0])
        sweep_c = _sweep_between(start, end, center, sgn)
        deviation = min(
            deviation, _radial_deviation(center, shift, r_new, theta_s, sweep_c, r1, r2)
        )
    seg, sagitta = arc_or_chord(start, end, c2, _sweep_between(start, end, c2, sgn))
    return seg, deviation + sagitta


def spiral_arcs(
    start: Point, end: Point, center: Point, direction: float
) -> tuple[list[PartSegment], float]:
    """The controller's spiral from ``start`` to ``end`` about ``center`` as several arcs.

    The spiral (radius linear in the angle, as LinuxCNC cuts a centre-format arc whose end is off
    the start circle) is split into equal angles of at most 90 degrees; each piece is replaced by
    :func:`arc_through` between its two spiral points, which the pieces share.

    Returns
    -------
    segments : list of ArcSegment or LineSegment
    deviation : float
        Largest bound [m] of the pieces.
    """
    sgn = 1.0 if direction > 0 else -1.0
    sweep = _sweep_between(start, end, center, sgn)
    n = max(2, math.ceil(abs(sweep) / (0.5 * math.pi) - 1e-12))
    r1, r2 = _dist(start, center), _dist(end, center)
    th0 = math.atan2(start[1] - center[1], start[0] - center[0])
    pts = [start]
    for k in range(1, n):
        rho, th = r1 + (r2 - r1) * k / n, th0 + sweep * k / n
        pts.append((center[0] + rho * math.cos(th), center[1] + rho * math.sin(th)))
    pts.append(end)
    pieces = [arc_through(a, b, center, sgn) for a, b in zip(pts[:-1], pts[1:], strict=True)]
    return [p[0] for p in pieces], max(p[1] for p in pieces)


def tangent_arc(start: Point, tangent: Point, end: Point) -> PartSegment:
    """The arc leaving ``start`` along the unit ``tangent`` and ending at ``end``.

    By the tangent-chord angle theorem the sweep is twice the angle between the tangent and the
    chord; a chord along the tangent (to 1e-12 rad) or a radius above :data:`ARC_RADIUS_MAX`
    gives the line (the caller measures the deviation of what it gets).
    """
    cx, cy = end[0] - start[0], end[1] - start[1]
    alpha = math.atan2(tangent[0] * cy - tangent[1] * cx, tangent[0] * cx + tangent[1] * cy)
    if abs(alpha) < 1e-12:
        return LineSegment(start, end)
    chord2 = cx * cx + cy * cy
    # centre on the left normal at distance k (signed): |start + k n - end| = |k|
    k = chord2 / (2.0 * (-tangent[1] * cx + tangent[0] * cy))
    center = (start[0] - k * tangent[1], start[1] + k * tangent[0])
    return arc_or_chord(start, end, center, 2.0 * alpha)[0]


def _check_offset(offset: Sequence[float]) -> Point:
    if not isinstance(offset, Sequence | np.ndarray) or len(offset) != 2:
        raise InputError("offset", offset, "a placement (x, y) on the bed in m")
    return (
        check_number("offset[0]", offset[0], unit="m"),
        check_number("offset[1]", offset[1], unit="m"),
    )


@dataclass(frozen=True)
class Move:
    """One move of a part program: a chain of segments cut at one feed, or a rapid.

    Parameters
    ----------
    segments : tuple of LineSegment or ArcSegment
        At least one; each starts where the previous one ends.
    cut : bool
        True with the beam on; False for a rapid or a beam-off feed move.
    feed : float or None
        Feed [m/s] along the path; None for a rapid (the machine's rapid rate).
    origin : str
        Where the move comes from ("lines 12-40", "hole 2: CIRCLE #2F").
    lead_in : int
        How many leading segments are a lead-in (cut in scrap: outside the tolerance).
    """

    segments: tuple[PartSegment, ...]
    cut: bool
    feed: float | None
    origin: str
    lead_in: int = 0

    def __post_init__(self) -> None:
        if len(self.segments) == 0:
            raise InputError("move.segments", self.segments, "at least one segment")
        if self.feed is not None:
            check_number("move.feed", self.feed, unit="m/s", low=0.0, low_open=True)
        elif self.cut:
            raise InputError("move.feed", self.feed, "a feed > 0 in m/s for a cut move")
        if not 0 <= self.lead_in <= len(self.segments):
            raise InputError("move.lead_in", self.lead_in, "0..number of segments")

    @property
    def rapid(self) -> bool:
        """True for a rapid (beam off, machine's rapid rate)."""
        return self.feed is None

    @property
    def start(self) -> Point:
        """Start point [m]."""
        return self.segments[0].start

    @property
    def end(self) -> Point:
        """End point [m]."""
        return self.segments[-1].end

    @property
    def length(self) -> float:
        """Path length [m]."""
        return math.fsum(s.length for s in self.segments)

    def to_toolpath(self, offset: Sequence[float] = (0.0, 0.0)) -> ToolPath:
        """This move as a :class:`ToolPath` [m], shifted by ``offset`` (x, y) [m]."""
        off = _check_offset(offset)
        return ToolPath([s.to_path(off) for s in self.segments])


@dataclass(frozen=True)
class PartProgram:
    """A part program read from G-code or DXF, in metres.

    Parameters
    ----------
    moves : tuple of Move
        In execution order; each starts where the previous one ends.
    units : str
        Length unit of the source (a key of :data:`LENGTH_UNITS`; the first one a G-code
        program declared).
    source : str
        File name, or a description of the text.
    max_deviation : float
        Largest distance [m] between the source geometry and these segments (see the module
        docstring): the share of the error budget the reading itself uses.
    notes : tuple of str
        What the reader did that changes nothing cut but should be known (a zero-length move
        dropped, a lead-in shortened, the start point taken from the first rapid).
    """

    moves: tuple[Move, ...]
    units: str
    source: str
    max_deviation: float = 0.0
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if len(self.moves) == 0:
            raise InputError("program.moves", self.source, "a program with at least one move")
        if self.units not in LENGTH_UNITS:
            raise InputError("program.units", self.units, f"one of {sorted(LENGTH_UNITS)}")
        check_number("program.max_deviation", self.max_deviation, unit="m", low=0.0)

    @property
    def cuts(self) -> tuple[Move, ...]:
        """The moves with the beam on."""
        return tuple(m for m in self.moves if m.cut)

    @property
    def start(self) -> Point:
        """Start point [m]."""
        return self.moves[0].start

    @property
    def end(self) -> Point:
        """End point [m]."""
        return self.moves[-1].end

    @property
    def cut_length(self) -> float:
        """Length cut with the beam on [m]."""
        return math.fsum(m.length for m in self.cuts)

    def to_toolpath(self, offset: Sequence[float] = (0.0, 0.0)) -> ToolPath:
        """The whole program (cuts and rapids, in order) as one :class:`ToolPath` [m].

        Parameters
        ----------
        offset : (float, float)
            Placement of the program's origin on the bed (x, y) [m].
        """
        off = _check_offset(offset)
        return ToolPath([s.to_path(off) for m in self.moves for s in m.segments])

    def cut_toolpaths(self, offset: Sequence[float] = (0.0, 0.0)) -> list[ToolPath]:
        """One :class:`ToolPath` per cut move, shifted by ``offset`` (x, y) [m]."""
        return [m.to_toolpath(offset) for m in self.cuts]

    def bounding_box(
        self, offset: Sequence[float] = (0.0, 0.0)
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Exact axis-aligned box (lower corner, upper corner) [m] of every move."""
        return self.to_toolpath(offset).bounding_box()
