"""ISO 230-4 circular-test metrics of the full circles of a part (docs/part_programs.md,
"Circles: ISO 230-4 metrics").

ISO 230-4 (circular tests for numerically controlled machine tools) judges a machine by the path
its tool point traces on a programmed circle. The metrics computed here, in this project's words:

* **radial deviation F** (``F_max``, ``F_min``): the largest and smallest ``r_i - R`` [m], with
  ``r_i`` the distance of a traced point from the **nominal** centre and ``R`` the nominal radius
  (outward positive);
* **circular deviation G** [m]: ``max r_i - min r_i`` with ``r_i`` measured from the centre of
  the **least-squares circle** of the traced points (the algebraic fit of Kasa: the centre and
  radius minimising ``sum (x^2 + y^2 - 2 a x - 2 b y - c)^2``, linear in (a, b, c));
* the least-squares centre's offset from the nominal one and its radius.

Circular hysteresis H needs the circle cut in both directions; a part cuts each circle once, so H
is not computed. A full circle is a run of consecutive arcs of one cut move with the same centre and
radius whose sweeps add up to a full turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mpc_gantry.errors import InputError
from mpc_gantry.motion.part import ArcSegment, PartProgram

__all__ = ["FullCircle", "full_circles", "circular_metrics", "least_squares_circle"]

#: Relative tolerance [-] on centres and radii of the arcs of one circle, and on its full turn.
SAME_CIRCLE_RTOL = 1e-9


@dataclass(frozen=True)
class FullCircle:
    """A full circle of a part.

    Attributes
    ----------
    move : int
        The cut move it belongs to.
    center : (float, float)
        Nominal centre [m] (placed on the bed).
    radius : float
        Nominal radius R [m].
    direction : float
        +1 counter-clockwise, -1 clockwise.
    """

    move: int
    center: tuple[float, float]
    radius: float
    direction: float


def full_circles(program: PartProgram, offset: tuple[float, float] = (0.0, 0.0)
                 ) -> list[FullCircle]:
    """Every full circle of the cut moves, placed at ``offset`` [m].

    Parameters
    ----------
    program : PartProgram
    offset : (float, float)
        Placement of the program on the bed [m].
    """
    out: list[FullCircle] = []
    for i, m in enumerate(program.moves):
        if not m.cut:
            continue
        run: list[ArcSegment] = []
        for seg in [*m.segments, None]:
            same = (isinstance(seg, ArcSegment) and run
                    and math.dist(seg.center, run[0].center) <= SAME_CIRCLE_RTOL * seg.radius
                    and abs(seg.radius - run[0].radius) <= SAME_CIRCLE_RTOL * seg.radius
                    and seg.sweep * run[0].sweep > 0)
            if same:
                assert isinstance(seg, ArcSegment)
                run.append(seg)
                continue
            if run and abs(sum(a.sweep for a in run)) >= 2 * math.pi * (1 - SAME_CIRCLE_RTOL):
                c = run[0].center
                out.append(FullCircle(i, (c[0] + offset[0], c[1] + offset[1]), run[0].radius,
                                      1.0 if run[0].sweep > 0 else -1.0))
            run = [seg] if isinstance(seg, ArcSegment) else []
    return out


def least_squares_circle(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """(centre [m], radius [m]) of the least-squares circle (Kasa's algebraic fit).

    Parameters
    ----------
    points : ndarray, shape (n, 2)
        At least 3 points [m], not on one line.
    """
    q = np.asarray(points, dtype=float)
    if q.ndim != 2 or q.shape[0] < 3 or q.shape[1] != 2:
        raise InputError("points", q.shape, "at least 3 points (n, 2) in m")
    # centred first: the fit is then well conditioned for a small circle far from the origin
    m = q.mean(axis=0)
    d = q - m
    A = np.column_stack([2.0 * d, np.ones(d.shape[0])])
    rhs = np.sum(d * d, axis=1)
    sol, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    centre = m + sol[:2]
    return centre, float(math.sqrt(sol[2] + sol[0] ** 2 + sol[1] ** 2))


def circular_metrics(circle: FullCircle, tool: NDArray[np.float64],
                     ref: NDArray[np.float64]) -> dict[str, Any]:
    """ISO 230-4 metrics of one circle from the tool points traced while the reference was on it.

    Parameters
    ----------
    circle : FullCircle
    tool : ndarray, shape (n, 2)
        Tool points of a run [m].
    ref : ndarray, shape (n, 2)
        The reference points of the same samples [m]; the samples whose reference lies on the
        circle (within 1e-9 R of its radius) are used.

    Returns
    -------
    dict
        ``center_m``, ``radius_m``, ``samples``, ``F_max_m``, ``F_min_m`` (radial deviation from
        the nominal circle), ``G_m`` (circular deviation about the least-squares centre),
        ``lsc_center_offset_m`` and ``lsc_radius_m``.
    """
    c = np.asarray(circle.center)
    on = np.abs(np.hypot(*(ref - c).T) - circle.radius) <= 1e-9 * max(circle.radius, 1e-3)
    pts = tool[on]
    out: dict[str, Any] = {"move": circle.move, "center_m": list(circle.center),
                           "radius_m": circle.radius, "samples": int(pts.shape[0])}
    if pts.shape[0] < 3:
        return {**out, "F_max_m": None, "F_min_m": None, "G_m": None,
                "lsc_center_offset_m": None, "lsc_radius_m": None}
    r_nom = np.hypot(*(pts - c).T) - circle.radius
    lc, lr = least_squares_circle(pts)
    r_lsc = np.hypot(*(pts - lc).T)
    return {**out, "F_max_m": float(r_nom.max()), "F_min_m": float(r_nom.min()),
            "G_m": float(r_lsc.max() - r_lsc.min()),
            "lsc_center_offset_m": float(np.hypot(*(lc - c))), "lsc_radius_m": lr}
