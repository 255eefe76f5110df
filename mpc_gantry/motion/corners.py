"""Corners of a tool path: the reference either stops at a corner or blends it with an arc
within a declared corner tolerance (docs/part_programs.md, "Corners").

A joint is a corner when the tangent direction turns by more than a stated angle
(:data:`CORNER_ANGLE`); smaller turns are the rounding kinks of a program's words and are passed
at speed (the reference samples still lie on the programmed path; the sampled limits are checked
as everywhere). At a corner:

* ``stop``: the reference comes to rest exactly at the corner (``v = 0`` on the samples);
* ``blend``: between two lines, the corner is replaced by the arc tangent to both whose distance
  from the corner point is the allowance ``P`` (LinuxCNC's ``G64 P``, grbl's junction
  deviation), or less where the lines are too short for it. Its deviation
  ``R (1 / cos(|theta| / 2) - 1)`` (radius ``R``, turn ``theta``) is the Hausdorff distance
  between the blended and the programmed corner: the programmed corner point is that far from
  the blend, and every point of the blend is at most that far (in fact
  ``R (1 - cos(|theta| / 2))``) from the programmed path. It counts against the tolerance and is
  reported per corner beside its allowance. A corner with an arc on either side, or a reversal
  (:data:`REVERSAL_ANGLE`), stops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from mpc_gantry.errors import InputError
from mpc_gantry.motion.paths import Arc, Line, Segment, ToolPath
from mpc_gantry.validation import check_number

__all__ = [
    "CORNER_ANGLE",
    "REVERSAL_ANGLE",
    "BLEND_SHARE",
    "CornerPolicy",
    "Corner",
    "CornerPlan",
    "plan_corners",
]

#: Tangent turn [rad] above which a joint is a corner. Passing a kink of angle a at speed v
#: changes the sampled velocity by about v a within one sample, an acceleration of v a / Ts:
#: at 0.5 m/s and Ts = 1 ms, 1e-4 rad gives 0.05 m/s^2 (1 % of a 5 m/s^2 limit), and the
#: rounding kinks of words written to 0.0001 mm (5e-7 rad on the sample plate) stay far below.
CORNER_ANGLE = 1e-4
#: Turn [rad] above which a corner is a reversal and always stops (the blend radius tends to 0).
REVERSAL_ANGLE = math.pi - 1e-3
#: Largest share of a line's length one blend may take (two blends on one line leave 2 % of it).
BLEND_SHARE = 0.49

Mode = Literal["stop", "blend"]


@dataclass(frozen=True)
class CornerPolicy:
    """What the reference does at a corner.

    Parameters
    ----------
    mode : {"stop", "blend"}
        Stop at every corner, or blend the corners between two lines.
    tolerance : float
        Corner allowance P [m]: the largest distance between a blend and its programmed corner;
        required > 0 for ``"blend"``, ignored for ``"stop"``.
    angle : float
        Tangent turn [rad] above which a joint is a corner, in (0, pi); default
        :data:`CORNER_ANGLE`.
    """

    mode: Mode = "stop"
    tolerance: float = 0.0
    angle: float = CORNER_ANGLE

    def __post_init__(self) -> None:
        if self.mode not in ("stop", "blend"):
            raise InputError("corners.mode", self.mode, "'stop' or 'blend'")
        low_open = self.mode == "blend"
        check_number("corners.tolerance", self.tolerance, unit="m", low=0.0, low_open=low_open,
                     high=1.0)
        check_number("corners.angle", self.angle, unit="rad", low=0.0, low_open=True,
                     high=math.pi, high_open=True)


@dataclass(frozen=True)
class Corner:
    """One corner of a programmed path and what the reference does there.

    Attributes
    ----------
    joint : int
        Joint of the programmed path (between its segments ``joint - 1`` and ``joint``).
    point : (float, float)
        The programmed corner point [m].
    turn : float
        Signed tangent turn [rad] (positive turning left).
    action : {"stop", "blend"}
    reason : str
        Why it stops (the policy, an arc beside it, a reversal), or ``"blended"``.
    allowance : float
        Declared corner tolerance P [m] (0 for a stop).
    deviation : float
        Hausdorff distance [m] between the reference's corner and the programmed one (0 for a
        stop).
    radius : float or None
        Blend radius [m].
    """

    joint: int
    point: tuple[float, float]
    turn: float
    action: Mode
    reason: str
    allowance: float
    deviation: float
    radius: float | None = None


@dataclass(frozen=True)
class CornerPlan:
    """A programmed path with its corners decided.

    Attributes
    ----------
    programmed : ToolPath
        The path as programmed [m].
    runs : tuple of tuple of Line or Arc
        The path the reference follows (blends inserted), cut at the stops: the reference is at
        rest at the end of every run.
    corners : tuple of Corner
        Every corner of ``programmed`` (turn above the policy's angle), in order.
    policy : CornerPolicy
    """

    programmed: ToolPath
    runs: tuple[tuple[Segment, ...], ...]
    corners: tuple[Corner, ...]
    policy: CornerPolicy

    @property
    def max_deviation(self) -> float:
        """Largest corner deviation [m] (0 without blends)."""
        return max((c.deviation for c in self.corners), default=0.0)

    def run_paths(self) -> list[ToolPath]:
        """One :class:`ToolPath` per run, with the policy's corner angle."""
        return [ToolPath(r, corner_tol=self.policy.angle) for r in self.runs]


def _decide(prev: Segment, cur: Segment, turn: float, policy: CornerPolicy) -> str:
    """Why the corner stops, or "blended"."""
    if policy.mode == "stop":
        return "stop (policy)"
    if not (isinstance(prev, Line) and isinstance(cur, Line)):
        return "stop (an arc beside the corner: blends are built between two lines)"
    if abs(turn) > REVERSAL_ANGLE:
        return "stop (a reversal)"
    return "blended"


def _blend(prev: Line, cur: Line, turn: float, allowance: float,
           trimmed_start: np.ndarray) -> tuple[Line, Arc, float, float]:
    """(prev trimmed, the blend arc, its radius [m], its deviation [m]) at the joint prev | cur.

    The tangent length d = R tan(|turn| / 2) of an arc with deviation P from the corner is
    P cot(|turn| / 4); it is capped at :data:`BLEND_SHARE` of either line.
    """
    half = abs(turn) / 2.0
    d = min(allowance / math.tan(half / 2.0), BLEND_SHARE * prev.length,
            BLEND_SHARE * cur.length)
    radius = d / math.tan(half)
    t1 = prev.tangent(prev.length)[0]
    corner = prev.end
    p1 = corner - d * t1
    sign = 1.0 if turn > 0 else -1.0
    centre = p1 + sign * radius * np.array([-t1[1], t1[0]])
    theta0 = math.atan2(p1[1] - centre[1], p1[0] - centre[0])
    arc = Arc(centre, radius, theta0, turn)
    return Line(trimmed_start, p1), arc, radius, radius * (1.0 / math.cos(half) - 1.0)


def plan_corners(programmed: ToolPath, policy: CornerPolicy) -> CornerPlan:
    """Decide every corner of ``programmed``: stop there, or blend it within the allowance.

    Parameters
    ----------
    programmed : ToolPath
        The path as programmed [m] (its own ``corner_tol`` is not used: ``policy.angle`` is).
    policy : CornerPolicy

    Returns
    -------
    CornerPlan
    """
    segs = programmed.segments
    corners: list[Corner] = []
    runs: list[tuple[Segment, ...]] = []
    run: list[Segment] = []
    start = segs[0].start
    for k, seg in enumerate(segs):
        nxt = segs[k + 1] if k + 1 < len(segs) else None
        turn = programmed.turns[k] if nxt is not None else 0.0
        if nxt is None or abs(turn) <= policy.angle:
            run.append(Line(start, seg.end) if isinstance(seg, Line) else seg)
            start = seg.end
            continue
        reason = _decide(seg, nxt, turn, policy)
        point = (float(seg.end[0]), float(seg.end[1]))
        if reason != "blended":
            run.append(Line(start, seg.end) if isinstance(seg, Line) else seg)
            start = seg.end
            runs.append(tuple(run))
            run = []
            corners.append(Corner(k + 1, point, turn, "stop", reason, 0.0, 0.0))
            continue
        assert isinstance(seg, Line) and isinstance(nxt, Line)
        line, arc, radius, dev = _blend(seg, nxt, turn, policy.tolerance, start)
        run += [line, arc]
        start = arc.end
        corners.append(Corner(k + 1, point, turn, "blend", "blended", policy.tolerance, dev,
                              radius))
    runs.append(tuple(run))
    return CornerPlan(programmed=programmed, runs=tuple(runs), corners=tuple(corners),
                      policy=policy)
