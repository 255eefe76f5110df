"""Geometric tool paths made of lines and circular arcs, and the exact contour error.

Coordinates are the machine frame of Yuan et al. (2019): ``x`` is the head axis (``x_m``) and ``y``
is the beam axis (``y_N``); every length is in metres. A :class:`ToolPath` is a sequence of
:class:`Line` and :class:`Arc` segments joined end to end, parameterised by arc length ``s`` [m].

The contour error of a point is its Euclidean distance to the path (the nearest point of the whole
path, not the time-stamped reference point), computed exactly segment by segment in
:meth:`ToolPath.distance`.

Builders reproduce the papers' test paths (see ``docs/references.md``):

* :func:`yuan_circle` -- Y section V: circle of radius 0.05 m at the origin with a tangent lead-in,
* :func:`garcia_point_to_point`, :func:`garcia_diagonal`, :func:`garcia_ballbar` -- G section 4.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_gantry.errors import InputError
from mpc_gantry.validation import check_int, check_number

__all__ = [
    "JOIN_TOL",
    "CORNER_TOL",
    "Line",
    "Arc",
    "Segment",
    "ToolPath",
    "yuan_circle",
    "garcia_point_to_point",
    "garcia_diagonal",
    "garcia_ballbar",
]

#: Largest gap [m] allowed between the end of one segment and the start of the next.
JOIN_TOL = 1e-12
#: Tangent-direction change [rad] above which a joint counts as a corner (the feed must stop).
CORNER_TOL = 1e-9
#: Relative signed-curvature jump above which a joint is a curvature discontinuity.
CURVATURE_TOL = 1e-9

FloatArray = NDArray[np.float64]


def _finite_point(value: Any, field_name: str) -> FloatArray:
    """A point (x, y) [m] of two finite coordinates, as a float array of shape (2,)."""
    try:
        p = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field_name, value, "a pair of finite numbers (x, y) in m") from None
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise InputError(field_name, value, "a pair of finite numbers (x, y) in m")
    return p


def _as_s(s: ArrayLike) -> tuple[FloatArray, bool]:
    arr = np.asarray(s, dtype=float)
    return np.atleast_1d(arr), arr.ndim == 0


@dataclass(frozen=True)
class Line:
    """Straight segment from ``p0`` to ``p1``.

    Parameters
    ----------
    p0, p1 : array_like of shape (2,)
        Start and end point (x, y) [m]; they must differ.
    """

    p0: FloatArray
    p1: FloatArray
    _dir: FloatArray = field(init=False, repr=False, compare=False)
    _len: float = field(init=False, repr=False, compare=False)

    def __init__(self, p0: ArrayLike, p1: ArrayLike):
        a = _finite_point(p0, "Line.p0")
        b = _finite_point(p1, "Line.p1")
        length = float(np.hypot(*(b - a)))
        if not length > 0.0:
            raise InputError("Line.p1", p1, "a point different from p0 (zero-length line)")
        object.__setattr__(self, "p0", a)
        object.__setattr__(self, "p1", b)
        object.__setattr__(self, "_len", length)
        object.__setattr__(self, "_dir", (b - a) / length)

    @property
    def length(self) -> float:
        """Length [m]."""
        return self._len

    @property
    def start(self) -> FloatArray:
        """Start point [m]."""
        return self.p0

    @property
    def end(self) -> FloatArray:
        """End point [m]."""
        return self.p1

    def point(self, s: ArrayLike) -> FloatArray:
        """Point(s) at local arc length ``s`` [m] (clipped to the segment), shape (n, 2) [m].

        Parameters
        ----------
        s : array_like
            Local arc length along the segment [m]; scalar or 1-D.
        """
        s_arr, _ = _as_s(s)
        s_arr = np.clip(s_arr, 0.0, self._len)
        # Interpolate from the nearer end so the end points are reproduced exactly.
        # (an axis that does not move keeps its coordinate bit for bit).
        lam = (s_arr / self._len)[:, None]
        d = (self.p1 - self.p0)[None, :]
        return np.where(lam <= 0.5, self.p0[None, :] + lam * d, self.p1[None, :] - (1.0 - lam) * d)

    def tangent(self, s: ArrayLike) -> FloatArray:
        """Unit tangent(s) at local arc length ``s``, shape (n, 2) [-].

        Parameters
        ----------
        s : array_like
            Local arc length [m]; scalar or 1-D.
        """
        s_arr, _ = _as_s(s)
        return np.broadcast_to(self._dir, (s_arr.size, 2)).copy()

    def curvature(self, s: ArrayLike) -> FloatArray:
        """Signed curvature [1/m] (zero on a line), shape (n,).

        Parameters
        ----------
        s : array_like
            Local arc length [m]; scalar or 1-D.
        """
        s_arr, _ = _as_s(s)
        return np.zeros(s_arr.size)

    def distance(self, points: FloatArray) -> FloatArray:
        """Exact Euclidean distance [m] from ``points`` (n, 2) [m] to the closed segment.

        Parameters
        ----------
        points : ndarray, shape (n, 2)
            Points in the machine frame [m].
        """
        d = points - self.p0[None, :]
        lam = np.clip(d @ self._dir, 0.0, self._len)
        foot = self.p0[None, :] + lam[:, None] * self._dir[None, :]
        return np.hypot(points[:, 0] - foot[:, 0], points[:, 1] - foot[:, 1])

    def closest(self, points: FloatArray) -> FloatArray:
        """Local arc length [m] of the nearest point of the segment to each of ``points``.

        Parameters
        ----------
        points : ndarray, shape (n, 2)
            Points in the machine frame [m].
        """
        return np.clip((points - self.p0[None, :]) @ self._dir, 0.0, self._len)

    def bounding_box(self) -> tuple[FloatArray, FloatArray]:
        """Axis-aligned box (lower corner, upper corner) [m]."""
        return np.minimum(self.p0, self.p1), np.maximum(self.p0, self.p1)


@dataclass(frozen=True)
class Arc:
    """Circular arc.

    Parameters
    ----------
    center : array_like of shape (2,)
        Centre (x, y) [m].
    radius : float
        Radius rho [m], > 0.
    theta0 : float
        Polar angle of the start point about the centre [rad].
    sweep : float
        Signed swept angle [rad]: positive counter-clockwise, negative clockwise, nonzero. It may
        exceed 2*pi in magnitude (several laps of the same circle).
    """

    center: FloatArray
    radius: float
    theta0: float
    sweep: float

    def __init__(self, center: ArrayLike, radius: float, theta0: float, sweep: float):
        c = _finite_point(center, "Arc.center")
        rho = check_number("Arc.radius", radius, unit="m", low=0.0, low_open=True)
        th0 = check_number("Arc.theta0", theta0, unit="rad")
        sw = check_number("Arc.sweep", sweep, unit="rad")
        if sw == 0.0:
            raise InputError("Arc.sweep", sweep, "a finite nonzero signed angle in rad")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "radius", rho)
        object.__setattr__(self, "theta0", th0)
        object.__setattr__(self, "sweep", sw)

    @property
    def direction(self) -> float:
        """+1 for counter-clockwise, -1 for clockwise."""
        return 1.0 if self.sweep > 0 else -1.0

    @property
    def length(self) -> float:
        """Length [m]."""
        return abs(self.sweep) * self.radius

    def _angle(self, s: FloatArray) -> FloatArray:
        return self.theta0 + self.direction * np.clip(s, 0.0, self.length) / self.radius

    @property
    def start(self) -> FloatArray:
        """Start point [m]."""
        p: FloatArray = self.point(0.0)[0]
        return p

    @property
    def end(self) -> FloatArray:
        """End point [m]."""
        p: FloatArray = self.point(self.length)[0]
        return p

    def point(self, s: ArrayLike) -> FloatArray:
        """Point(s) at local arc length ``s`` [m] (clipped to the arc), shape (n, 2) [m].

        Parameters
        ----------
        s : array_like
            Local arc length along the arc [m]; scalar or 1-D.
        """
        s_arr, _ = _as_s(s)
        th = self._angle(s_arr)
        pts: FloatArray = self.center[None, :] + self.radius * np.column_stack(
            [np.cos(th), np.sin(th)]
        )
        return pts

    def tangent(self, s: ArrayLike) -> FloatArray:
        """Unit tangent(s) in the direction of travel, shape (n, 2) [-].

        Parameters
        ----------
        s : array_like
            Local arc length [m]; scalar or 1-D.
        """
        s_arr, _ = _as_s(s)
        th = self._angle(s_arr)
        tang: FloatArray = self.direction * np.column_stack([-np.sin(th), np.cos(th)])
        return tang

    def curvature(self, s: ArrayLike) -> FloatArray:
        """Signed curvature [1/m]: +1/rho turning left (CCW), -1/rho turning right (CW).

        Parameters
        ----------
        s : array_like
            Local arc length [m]; scalar or 1-D.
        """
        s_arr, _ = _as_s(s)
        return np.full(s_arr.size, self.direction / self.radius)

    def _in_sweep(self, phi: FloatArray) -> NDArray[np.bool_]:
        if abs(self.sweep) >= 2.0 * math.pi:
            return np.ones(phi.shape, dtype=bool)
        delta = np.mod(self.direction * (phi - self.theta0), 2.0 * math.pi)
        inside: NDArray[np.bool_] = delta <= abs(self.sweep)
        return inside

    def distance(self, points: FloatArray) -> FloatArray:
        """Exact Euclidean distance [m] from ``points`` (n, 2) [m] to the arc.

        Inside the angular span the nearest point is the radial foot, ``| |q - c| - rho |``;
        outside it the nearest point is one of the two end points. At the centre every point of
        the arc is at distance ``rho``, which both branches return.

        Parameters
        ----------
        points : ndarray, shape (n, 2)
            Points in the machine frame [m].
        """
        d = points - self.center[None, :]
        r = np.hypot(d[:, 0], d[:, 1])
        phi = np.arctan2(d[:, 1], d[:, 0])
        radial = np.abs(r - self.radius)
        p_a, p_b = self.start, self.end
        to_ends = np.minimum(
            np.hypot(points[:, 0] - p_a[0], points[:, 1] - p_a[1]),
            np.hypot(points[:, 0] - p_b[0], points[:, 1] - p_b[1]),
        )
        return np.where(self._in_sweep(phi), radial, to_ends)

    def closest(self, points: FloatArray) -> FloatArray:
        """Local arc length [m] of the nearest point of the arc to each of ``points`` (the first

        lap's foot on a multi-lap arc; the start point for the centre).

        Parameters
        ----------
        points : ndarray, shape (n, 2)
            Points in the machine frame [m].
        """
        d = points - self.center[None, :]
        phi = np.arctan2(d[:, 1], d[:, 0])
        s_in = np.mod(self.direction * (phi - self.theta0), 2.0 * math.pi) * self.radius
        p_a, p_b = self.start, self.end
        da = np.hypot(points[:, 0] - p_a[0], points[:, 1] - p_a[1])
        db = np.hypot(points[:, 0] - p_b[0], points[:, 1] - p_b[1])
        s_end = np.where(db < da, self.length, 0.0)
        at_centre = (d[:, 0] == 0.0) & (d[:, 1] == 0.0)
        return np.where(self._in_sweep(phi) & ~at_centre, np.minimum(s_in, self.length), s_end)

    def bounding_box(self) -> tuple[FloatArray, FloatArray]:
        """Exact axis-aligned box (lower corner, upper corner) [m]: end points plus the
        cardinal points (polar angles k*pi/2) that lie inside the swept span."""
        pts = [self.start, self.end]
        for k in range(4):
            phi = k * math.pi / 2.0
            if self._in_sweep(np.array([phi]))[0]:
                pts.append(self.center + self.radius * np.array([math.cos(phi), math.sin(phi)]))
        arr = np.array(pts)
        return arr.min(axis=0), arr.max(axis=0)


Segment = Line | Arc


def _left_normal(t: FloatArray) -> FloatArray:
    return np.column_stack([-t[:, 1], t[:, 0]])


class ToolPath:
    """A continuous sequence of lines and arcs, parameterised by arc length.

    Parameters
    ----------
    segments : sequence of Line or Arc
        At least one segment; each must start within :data:`JOIN_TOL` (1e-12 m) of where the
        previous one ends.
    corner_tol : float
        Tangent-direction change [rad] above which a joint is a corner; default
        :data:`CORNER_TOL` (1e-9 rad). A part program passes its stated corner angle
        (:data:`mpc_gantry.motion.corners.CORNER_ANGLE`, docs/part_programs.md): the rounding kinks
        of its words are not corners there.

    Attributes
    ----------
    segments : tuple of Line or Arc
    breaks : ndarray, shape (n_segments + 1,)
        Cumulative arc length [m] at the segment boundaries (``breaks[0] = 0``).
    corners : tuple of int
        Indices ``i`` of joints (between segment ``i-1`` and ``i``) where the tangent direction
        jumps by more than ``corner_tol``: the feed must stop there.
    turns : tuple of float
        Signed tangent-direction change [rad] at every joint ``i = 1 .. n_segments - 1``
        (entry ``i - 1``; positive turning left).
    curvature_breaks : tuple of int
        Joints where the signed curvature jumps (includes every corner); a jerk-limited profile
        must stop there too, since the acceleration would jump otherwise.

    Raises
    ------
    InputError
        ``path.segments`` empty, a non-segment entry, or a gap ``path.segments[i]`` between
        consecutive segments.
    """

    def __init__(self, segments: Sequence[Segment], corner_tol: float = CORNER_TOL):
        tol = check_number("corner_tol", corner_tol, unit="rad", low=0.0)
        segs = tuple(segments)
        if len(segs) == 0:
            raise InputError("path.segments", segments, "at least one Line or Arc")
        for i, seg in enumerate(segs):
            if not isinstance(seg, Line | Arc):
                raise InputError(f"path.segments[{i}]", seg, "a Line or an Arc")
        corners: list[int] = []
        kbreaks: list[int] = []
        turns: list[float] = []
        for i in range(1, len(segs)):
            prev, cur = segs[i - 1], segs[i]
            gap = float(np.hypot(*(cur.start - prev.end)))
            if gap > JOIN_TOL:
                raise InputError(
                    f"path.segments[{i}]",
                    f"starts at {cur.start.tolist()} but segment {i - 1} ends at "
                    f"{prev.end.tolist()} (gap {gap:.3g} m)",
                    f"a segment starting within {JOIN_TOL:g} m of the previous end",
                )
            t_prev = prev.tangent(prev.length)[0]
            t_cur = cur.tangent(0.0)[0]
            turn = math.atan2(
                t_prev[0] * t_cur[1] - t_prev[1] * t_cur[0], float(t_prev @ t_cur)
            )
            turns.append(turn)
            if abs(turn) > tol:
                corners.append(i)
                kbreaks.append(i)
                continue
            k_prev = float(prev.curvature(prev.length)[0])
            k_cur = float(cur.curvature(0.0)[0])
            if abs(k_prev - k_cur) > CURVATURE_TOL * max(1.0, abs(k_prev), abs(k_cur)):
                kbreaks.append(i)
        self.segments: tuple[Segment, ...] = segs
        self.breaks: FloatArray = np.concatenate([[0.0], np.cumsum([g.length for g in segs])])
        self.corners: tuple[int, ...] = tuple(corners)
        self.curvature_breaks: tuple[int, ...] = tuple(kbreaks)
        self.turns: tuple[float, ...] = tuple(turns)
        self.corner_tol: float = tol

    def __repr__(self) -> str:
        return f"ToolPath({len(self.segments)} segments, length={self.length:.6g} m)"

    @property
    def length(self) -> float:
        """Total length [m]."""
        return float(self.breaks[-1])

    @property
    def start(self) -> FloatArray:
        """Start point [m]."""
        return self.segments[0].start

    @property
    def end(self) -> FloatArray:
        """End point [m]."""
        return self.segments[-1].end

    def locate(self, s: ArrayLike) -> tuple[FloatArray, NDArray[np.int64], FloatArray]:
        """Segment index and local arc length for global arc length ``s`` [m].

        Parameters
        ----------
        s : array_like
            Arc length along the whole path [m]; scalar or 1-D.

        Returns
        -------
        s : ndarray
            ``s`` clipped to ``[0, length]`` [m].
        idx : ndarray of int
            Segment holding each ``s`` (a boundary belongs to the following segment, the end of
            the path to the last one).
        s_local : ndarray
            Arc length inside that segment [m].
        """
        s_arr, _ = _as_s(s)
        if not np.all(np.isfinite(s_arr)):
            raise InputError("s", s, "finite arc lengths in m")
        s_arr = np.clip(s_arr, 0.0, self.length)
        idx = np.searchsorted(self.breaks, s_arr, side="right") - 1
        idx = np.clip(idx, 0, len(self.segments) - 1)
        return s_arr, idx, s_arr - self.breaks[idx]

    def _groups(self, idx: NDArray[np.int64]) -> list[tuple[int, NDArray[np.int64]]]:
        """(segment, positions) of every segment in ``idx``: one stable sort, so that the cost is
        linear in the number of points and segments (not their product)."""
        order = np.argsort(idx, kind="stable")
        uniq, first = np.unique(idx[order], return_index=True)
        last = np.append(first[1:], order.size)
        return [(int(u), order[a:b]) for u, a, b in zip(uniq, first, last, strict=True)]

    def _eval(self, s: ArrayLike, what: str, width: int) -> FloatArray:
        s_arr, idx, s_loc = self.locate(s)
        out = np.empty((s_arr.size, width)) if width else np.empty(s_arr.size)
        for i, sel in self._groups(idx):
            out[sel] = getattr(self.segments[i], what)(s_loc[sel])
        return out

    def segment_distance(self, points: ArrayLike, s: ArrayLike) -> FloatArray:
        """Exact distance [m] of each point to the segment holding its arc length ``s``: an
        upper bound on :meth:`distance`, in time linear in the points and segments.

        Parameters
        ----------
        points : array_like, shape (n, 2)
            Positions (x, y) [m].
        s : array_like, shape (n,)
            Arc length [m] along the path of the point each position should be.
        """
        q = np.atleast_2d(np.asarray(points, dtype=float))
        _, idx, _ = self.locate(s)
        if q.shape != (idx.size, 2):
            raise InputError("points", q.shape, f"an array of shape ({idx.size}, 2) in m")
        out = np.empty(idx.size)
        for i, sel in self._groups(idx):
            out[sel] = self.segments[i].distance(q[sel])
        return out

    def point(self, s: ArrayLike) -> FloatArray:
        """Point(s) on the path at arc length ``s`` [m], shape (n, 2) [m].

        Parameters
        ----------
        s : array_like
            Arc length along the path [m]; scalar or 1-D.
        """
        return self._eval(s, "point", 2)

    def tangent(self, s: ArrayLike) -> FloatArray:
        """Unit tangent(s) at ``s`` (one-sided from the following segment at a joint), (n, 2).

        Parameters
        ----------
        s : array_like
            Arc length along the path [m]; scalar or 1-D.
        """
        return self._eval(s, "tangent", 2)

    def normal(self, s: ArrayLike) -> FloatArray:
        """Unit left normal(s) (tangent turned +90 degrees), shape (n, 2).

        Parameters
        ----------
        s : array_like
            Arc length along the path [m]; scalar or 1-D.
        """
        return _left_normal(self.tangent(s))

    def curvature(self, s: ArrayLike) -> FloatArray:
        """Signed curvature [1/m] at ``s`` (positive turning left), shape (n,).

        Parameters
        ----------
        s : array_like
            Arc length along the path [m]; scalar or 1-D.
        """
        return self._eval(s, "curvature", 0)

    def distance(self, points: ArrayLike) -> FloatArray:
        """Exact Euclidean distance [m] from each point to the path: the contour error.

        Parameters
        ----------
        points : array_like, shape (n, 2) or (2,)
            Positions (x, y) [m].

        Returns
        -------
        ndarray, shape (n,)
            ``min`` over segments of the exact point-to-segment distance [m].
        """
        q = np.asarray(points, dtype=float)
        q2 = np.atleast_2d(q)
        if q2.ndim != 2 or q2.shape[1] != 2:
            raise InputError("points", q.shape, "an array of shape (n, 2) in m")
        if not np.all(np.isfinite(q2)):
            raise InputError("points", "non-finite coordinates", "finite coordinates in m")
        best = np.full(q2.shape[0], np.inf)
        for seg in self.segments:
            np.minimum(best, seg.distance(q2), out=best)
        return best

    def closest(self, points: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Nearest point of the path to each point.

        Parameters
        ----------
        points : array_like, shape (n, 2) or (2,)
            Positions (x, y) [m].

        Returns
        -------
        s : ndarray, shape (n,)
            Arc length of the nearest path point [m] (the first one on ties).
        foot : ndarray, shape (n, 2)
            The nearest path point [m].
        dist : ndarray, shape (n,)
            Its distance [m], equal to :meth:`distance`.
        """
        q = np.atleast_2d(np.asarray(points, dtype=float))
        dist = self.distance(q)  # validates
        s_best = np.zeros(q.shape[0])
        d_best = np.full(q.shape[0], np.inf)
        for k, seg in enumerate(self.segments):
            sl = seg.closest(q)
            foot = seg.point(sl)
            dk = np.hypot(q[:, 0] - foot[:, 0], q[:, 1] - foot[:, 1])
            better = dk < d_best
            d_best = np.where(better, dk, d_best)
            s_best = np.where(better, self.breaks[k] + sl, s_best)
        return s_best, self.point(s_best), dist

    def bounding_box(self) -> tuple[FloatArray, FloatArray]:
        """Exact axis-aligned bounding box (lower corner, upper corner) [m]."""
        boxes = [seg.bounding_box() for seg in self.segments]
        lo = np.min([b[0] for b in boxes], axis=0)
        hi = np.max([b[1] for b in boxes], axis=0)
        return lo, hi

    def check_workspace(
        self, x_range: tuple[float, float], y_range: tuple[float, float]
    ) -> None:
        """Raise :class:`InputError` naming the first segment that leaves the workspace.

        Parameters
        ----------
        x_range, y_range : (float, float)
            Allowed closed intervals of the head axis x and the beam axis y [m].
        """
        lo_w = np.array([x_range[0], y_range[0]], dtype=float)
        hi_w = np.array([x_range[1], y_range[1]], dtype=float)
        if not (np.all(np.isfinite(lo_w)) and np.all(np.isfinite(hi_w)) and np.all(lo_w < hi_w)):
            raise InputError(
                "workspace", (tuple(x_range), tuple(y_range)), "finite ranges (lo < hi) in m"
            )
        for i, seg in enumerate(self.segments):
            lo, hi = seg.bounding_box()
            if np.any(lo < lo_w) or np.any(hi > hi_w):
                raise InputError(
                    f"path.segments[{i}]",
                    f"{type(seg).__name__} spanning x in [{lo[0]:.6g}, {hi[0]:.6g}] m, "
                    f"y in [{lo[1]:.6g}, {hi[1]:.6g}] m",
                    f"a segment inside x in [{lo_w[0]:g}, {hi_w[0]:g}] m, "
                    f"y in [{lo_w[1]:g}, {hi_w[1]:g}] m",
                )


# ----------------------------------------------------------------------------- papers' paths


def yuan_circle(
    radius: float = 0.05,
    center: tuple[float, float] = (0.0, 0.0),
    lead_in: float = 0.05,
    lead_out: float = 0.05,
    laps: int = 1,
) -> ToolPath:
    """Y section V: a circle with a straight tangent lead-in and lead-out.

    The lead-in runs along +y (the beam axis, which has to reach full speed) on the line
    ``x = cx + radius``, ending tangentially at the circle's rightmost point
    ``(cx + radius, cy)``; the circle is then cut counter-clockwise (``laps`` full turns, start
    and end at that point) and a lead-out continues along +y to a stop. Accelerating to
    v = 0.5 m/s at 5 m/s^2 needs v^2 / (2 a) = 0.025 m, so the default 0.05 m lead-in leaves
    0.025 m (50 ms) at full speed before the circle; on the circle v^2 / rho = 5 m/s^2 is exactly
    the axis limit, which is why the speed must already be 0.5 m/s on entry. The head axis stays
    within ``cx +- radius`` (+-0.05 m, inside Yuan's +-0.055 m operating range of x_m).

    Parameters
    ----------
    radius : float
        Circle radius rho [m].
    center : (float, float)
        Circle centre [m].
    lead_in, lead_out : float
        Lengths of the straight lead-in and lead-out [m], > 0.
    laps : int
        Number of full turns (>= 1).
    """
    rho = check_number("radius", radius, unit="m", low=0.0, low_open=True)
    c = _finite_point(center, "center")
    for name, val in (("lead_in", lead_in), ("lead_out", lead_out)):
        check_number(name, val, unit="m", low=0.0, low_open=True)
    n_laps = check_int("laps", laps, low=1)
    entry = c + np.array([rho, 0.0])
    return ToolPath(
        [
            Line(entry - np.array([0.0, lead_in]), entry),
            Arc(c, rho, 0.0, 2.0 * math.pi * n_laps),
            Line(entry, entry + np.array([0.0, lead_out])),
        ]
    )


def garcia_point_to_point(
    start: float = -0.2, stop: float = 0.2, head_position: float = 0.2
) -> ToolPath:
    """G section 4.1, first test: the beam axis moves ``start`` -> ``stop`` with the head fixed.

    García's X axis (X1, X2) is Yuan's beam axis y; the payload axis Y is Yuan's head axis x, held
    at ``head_position`` (0.2 m: the largest unbalance between the two drives).

    Parameters
    ----------
    start, stop : float
        Beam-axis start and end position [m].
    head_position : float
        Head-axis position [m].
    """
    return ToolPath([Line((head_position, start), (head_position, stop))])


def garcia_diagonal(start: float = -0.2, stop: float = 0.2) -> ToolPath:
    """G section 4.1, second test: both axes move ``start`` -> ``stop`` simultaneously [m]."""
    return ToolPath([Line((start, start), (stop, stop))])


def garcia_ballbar(
    radius: float = 0.1,
    center: tuple[float, float] = (0.0, 0.0),
    laps: int = 3,
    theta0: float = 0.0,
) -> ToolPath:
    """G section 4.2: ``laps`` clockwise laps of one circle (the ballbar test), as ``laps`` arcs.

    The radius is the ballbar's 100 mm (stated twice in G); G also quotes 1.3 m/s at a 16 m/s^2
    peak, which would need rho = 1.3^2 / 16 = 0.106 m. We keep the instrument's 0.1 m and let the
    speed follow from the limits (``limits.garcia_ballbar_limits``: sqrt(16 * 0.1) = 1.265 m/s
    on the constant-speed lap, i.e. the quoted 1.3 m/s rounded). The laps are separate arcs of the
    same circle so that lap boundaries are visible in the path (they are not corners).

    Parameters
    ----------
    radius : float
        Circle radius [m].
    center : (float, float)
        Circle centre [m].
    laps : int
        Number of clockwise laps (>= 1).
    theta0 : float
        Polar angle of the start point [rad].
    """
    rho = check_number("radius", radius, unit="m", low=0.0, low_open=True)
    n_laps = check_int("laps", laps, low=1)
    th0 = check_number("theta0", theta0, unit="rad")
    return ToolPath(
        [Arc(center, rho, th0 - 2.0 * math.pi * k, -2.0 * math.pi) for k in range(n_laps)]
    )
