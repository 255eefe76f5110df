"""The path families of a robustness campaign: the scenario's own path, circles of several radii,
rounded-corner rectangles, a figure-eight and random line/arc sequences.

:func:`sample_path_params` draws the parameters of a path inside the campaign's certified envelope
(the head operating range of the beam sets minus a margin, and the beam travel);
:func:`build_run_path` turns them into a :class:`~mpc_gantry.motion.paths.ToolPath`. The
parameters are plain data, so that a run's specification can be stored, hashed and rebuilt.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mpc_gantry.errors import InputError
from mpc_gantry.motion import paths as P
from mpc_gantry.workflows.runs import build_path
from mpc_gantry.workflows.scenario import Scenario

__all__ = ["PATH_KINDS", "build_run_path", "sample_path_params"]

#: The path families, by name.
PATH_KINDS = ("scenario", "circle", "rounded_rect", "figure_eight", "random")


def _rounded_rect(c: np.ndarray, params: dict[str, Any]) -> P.ToolPath:
    """A rectangle of ``width`` x ``height`` [m] with quarter-circle corners, counter-clockwise."""
    w, h, r = params["width"], params["height"], params["corner_radius"]
    x0, x1 = c[0] - w / 2, c[0] + w / 2
    y0, y1 = c[1] - h / 2, c[1] + h / 2
    segs: list[P.Segment] = [
        P.Line((x0 + r, y0), (x1 - r, y0)),
        P.Arc((x1 - r, y0 + r), r, -math.pi / 2, math.pi / 2),
        P.Line((x1, y0 + r), (x1, y1 - r)),
        P.Arc((x1 - r, y1 - r), r, 0.0, math.pi / 2),
        P.Line((x1 - r, y1), (x0 + r, y1)),
        P.Arc((x0 + r, y1 - r), r, math.pi / 2, math.pi / 2),
        P.Line((x0, y1 - r), (x0, y0 + r)),
        P.Arc((x0 + r, y0 + r), r, math.pi, math.pi / 2),
    ]
    return P.ToolPath(segs)


def _figure_eight(c: np.ndarray, r: float) -> P.ToolPath:
    """Two tangent circles of radius ``r`` [m], counter-clockwise then clockwise, joined at
    ``c``."""
    return P.ToolPath([
        P.Arc(c + (r, 0.0), r, math.pi, 2 * math.pi),
        P.Arc(c - (r, 0.0), r, 0.0, -2 * math.pi),
    ])


def _bulge_arc(a: np.ndarray, b: np.ndarray, bulge: float) -> P.Arc:
    """The arc from ``a`` to ``b`` [m] with sweep ``4 atan(bulge)`` (the DXF bulge convention)."""
    sweep = 4.0 * math.atan(bulge)
    chord = b - a
    Lc = float(np.hypot(*chord))
    rad = Lc / (2.0 * abs(math.sin(sweep / 2)))
    mid = (a + b) / 2
    n = np.array([-chord[1], chord[0]]) / Lc
    off = rad * math.cos(sweep / 2) * math.copysign(1.0, sweep)
    ctr = mid + n * off
    th0 = math.atan2(a[1] - ctr[1], a[0] - ctr[0])
    return P.Arc(ctr, rad, th0, sweep)


def _polyline(params: dict[str, Any]) -> P.ToolPath:
    """Lines and arcs through ``points`` [m], segment ``i`` bulging by ``bulges[i]`` (0: a line)."""
    pts = np.asarray(params["points"], float)
    segs: list[P.Segment] = []
    for i, (a, b) in enumerate(zip(pts[:-1], pts[1:], strict=True)):
        bulge = params["bulges"][i]
        if abs(bulge) < 1e-9:
            segs.append(P.Line(a, b))
            continue
        arc = _bulge_arc(a, b, bulge)
        segs.append(arc)
        # the arc's computed end may differ from b by rounding: continue from its end
        pts[i + 1] = arc.end
    return P.ToolPath(segs)


def build_run_path(kind: str, params: dict[str, Any], scenario: Scenario) -> P.ToolPath:
    """The tool path of a run (lines and arcs, lengths in m).

    Parameters
    ----------
    kind : str
        One of :data:`PATH_KINDS`.
    params : dict
        As sampled by :func:`sample_path_params` (``center`` [m], ``radius`` [m], ...).
    scenario : Scenario
        Source of the ``"scenario"`` path.

    Returns
    -------
    ToolPath

    Raises
    ------
    InputError
        An unknown ``kind``.
    """
    if kind == "scenario":
        return build_path(scenario)
    c = np.asarray(params.get("center", (0.0, 0.0)), float)
    if kind == "circle":
        return P.yuan_circle(radius=params["radius"], center=(float(c[0]), float(c[1])),
                             lead_in=params.get("lead_in", 0.03),
                             lead_out=params.get("lead_out", 0.03))
    if kind == "rounded_rect":
        return _rounded_rect(c, params)
    if kind == "figure_eight":
        return _figure_eight(c, params["radius"])
    if kind == "random":
        return _polyline(params)
    raise InputError("path_kind", kind, f"one of {', '.join(PATH_KINDS)}")


def _random_polyline(rng: np.random.Generator, xc: float, half: float, m: float,
                     y_range: tuple[float, float]) -> dict[str, Any]:
    """2-5 segments across the head range, each an arc with probability 1/2, none leaving
    ``[xc - half, xc + half]`` [m]; ``y`` is a random walk clipped to the travel minus ``m``."""
    n = int(rng.integers(2, 6))
    xs = rng.uniform(xc - half * 0.8, xc + half * 0.8, size=n + 1)
    y_lo, y_hi = y_range
    ys = np.clip(np.cumsum(rng.uniform(-0.04, 0.04, size=n + 1)), y_lo + m, y_hi - m)
    bulges = [float(b) if rng.random() < 0.5 else 0.0 for b in rng.uniform(-0.4, 0.4, n)]
    # an arc bulges out by up to |chord| * bulge / 2: keep the head inside the range
    pts = np.column_stack([xs, ys])
    for i in range(n):
        chord = float(np.hypot(*(pts[i + 1] - pts[i])))
        bulge_out = abs(bulges[i]) * chord / 2
        lo, hi = min(pts[i, 0], pts[i + 1, 0]), max(pts[i, 0], pts[i + 1, 0])
        if lo - bulge_out < xc - half or hi + bulge_out > xc + half:
            bulges[i] = 0.0
    return {"points": pts.tolist(), "bulges": bulges}


def sample_path_params(kind: str, rng: np.random.Generator, env: dict[str, Any]) -> dict[str, Any]:
    """Parameters of a path of ``kind`` inside the envelope (minus its margin).

    Parameters
    ----------
    kind : str
        One of :data:`PATH_KINDS`.
    rng : numpy.random.Generator
        The run's generator (the draws are part of the run's reproducible specification).
    env : dict
        The certified envelope (:func:`mpc_gantry.workflows.campaign.envelope`): ``x_range_m``,
        ``y_range_m`` [m] and ``margin_m`` [m].

    Returns
    -------
    dict
        Plain data for :func:`build_run_path` (lengths in m).

    Raises
    ------
    InputError
        An unknown ``kind``.
    """
    x_lo, x_hi = env["x_range_m"]
    m = env["margin_m"]
    half = (x_hi - x_lo) / 2 - m          # usable half width of the head range [m]
    xc = (x_lo + x_hi) / 2
    if kind == "scenario":
        return {}
    if kind == "circle":
        r = float(rng.uniform(0.3, 1.0) * half)
        # the lead-in runs on x = xc + r: keep it inside the head range
        return {"radius": r, "center": [xc, 0.0], "lead_in": 0.03, "lead_out": 0.03}
    if kind == "rounded_rect":
        w = float(rng.uniform(0.5, 1.0) * 2 * half)
        h = float(rng.uniform(0.02, 0.1))
        r = float(rng.uniform(0.1, 0.45) * min(w, h))
        return {"width": w, "height": h, "corner_radius": r, "center": [xc, 0.0]}
    if kind == "figure_eight":
        r = float(rng.uniform(0.3, 1.0) * half / 2)
        return {"radius": r, "center": [xc, 0.0]}
    if kind == "random":
        return _random_polyline(rng, xc, half, m, env["y_range_m"])
    raise InputError("path_kind", kind, f"one of {', '.join(PATH_KINDS)}")
