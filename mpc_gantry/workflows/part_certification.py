"""Certification of a part program: the scenario's machine, sets and controller on the reference
of a whole program (docs/part_programs.md, "Certifying a part").

The set guarantee is judged on every sample (the states in their sets, the realised disturbance
inside W, the head inside the bank's segment range), because a rapid that left a set would leave
the next cut without a guarantee. The contour tolerance is judged only where the beam is on, per
contour, against the **programmed** path: a contour's certified bound is the controller's bound
plus the largest corner deviation of its blends, and the drawing's bound adds the reader's share
``PartProgram.max_deviation``. Rapids only have to stay in the travel and within the limits (the
reference is checked against them).
"""

from __future__ import annotations

import dataclasses
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mpc_gantry.errors import InputError
from mpc_gantry.motion.corners import CORNER_ANGLE, Corner, CornerPolicy
from mpc_gantry.motion.dxf import DEFAULT_LEAD_IN
from mpc_gantry.motion.part import PartProgram
from mpc_gantry.motion.part_files import head_range, part_kind, read_part
from mpc_gantry.motion.part_reference import PartReference, build_part_reference
from mpc_gantry.validation import check_number
from mpc_gantry.workflows.certification import (
    Certification,
    contour_bound_for_path,
    judge,
    replace_tolerance,
)
from mpc_gantry.workflows.circular_test import circular_metrics, full_circles
from mpc_gantry.workflows.runs import (
    build_limits,
    build_plant,
    load_scenario_machine,
    make_controller,
)
from mpc_gantry.workflows.scenario import SCENARIO_DIR, PathSpec, Scenario, load_scenario
from mpc_gantry.workflows.simulation import simulate

if TYPE_CHECKING:
    from mpc_gantry.machine.parameters import Machine
    from mpc_gantry.sets import SetPair

__all__ = ["ContourResult", "PartCertification", "certify_part", "certify_part_scenario",
           "check_part_placement", "part_base_scenario", "part_of_scenario", "part_scenario"]


@dataclass(frozen=True)
class ContourResult:
    """What the certificate says about one contour (one cut move).

    Attributes
    ----------
    move : int
        Index of the move in the program.
    origin : str
        Where it comes from (source lines, DXF contour).
    feed : float
        Feed it was cut at [m/s].
    length : float
        Programmed length [m].
    corners : tuple of Corner
        Its corners and what the reference did there.
    corner_deviation : float
        Largest corner deviation [m] (0 without blends).
    certified_bound : float
        Controller bound plus ``corner_deviation`` [m]: the distance from the programmed path.
    drawing_bound : float
        ``certified_bound`` plus the reader's ``max_deviation`` [m]: the distance from the
        drawing.
    achieved : float
        Largest distance of a beam-on tool point of the run to the programmed path [m].
    samples : int
        Beam-on samples judged.
    max_speed : float
        Largest speed of the contour's reference [m/s]: below ``feed`` where the path is too
        short or too curved for it, or the per-axis limits cap it.
    """

    move: int
    origin: str
    feed: float
    length: float
    corners: tuple[Corner, ...]
    corner_deviation: float
    certified_bound: float
    drawing_bound: float
    achieved: float
    samples: int
    max_speed: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The contour's entry of ``summary.json``'s ``part.contours``."""
        return {
            "move": self.move, "origin": self.origin, "feed_m_s": self.feed,
            "length_m": self.length, "corner_deviation_m": self.corner_deviation,
            "certified_bound_m": self.certified_bound, "drawing_bound_m": self.drawing_bound,
            "achieved_m": self.achieved, "samples": self.samples,
            "max_speed_m_s": self.max_speed,
            "corners": [{"point_m": list(c.point), "turn_rad": c.turn, "action": c.action,
                         "reason": c.reason, "allowance_m": c.allowance,
                         "deviation_m": c.deviation} for c in self.corners],
        }


@dataclass
class PartCertification:
    """Outcome of :func:`certify_part`.

    Attributes
    ----------
    certification : Certification
        The run's certificate (its trajectory is the part's reference).
    reference : PartReference
    contours : list of ContourResult
    policy : CornerPolicy
    fastest_feed : list of dict
        The fastest certified feeds found for the part and its contours
        (:func:`mpc_gantry.workflows.part_feed.fastest_feed`), when searched.
    """

    certification: Certification
    reference: PartReference
    contours: list[ContourResult] = field(default_factory=list)
    policy: CornerPolicy = field(default_factory=CornerPolicy)
    fastest_feed: list[dict[str, Any]] = field(default_factory=list)

    @property
    def verdict(self) -> str:
        """``"PASS"`` or ``"FAIL"``."""
        return self.certification.verdict

    def summary(self) -> dict[str, Any]:
        """``summary.json``: the certificate's keys and ``part`` (per contour)."""
        s = self.certification.summary()
        prog = self.reference.program
        s["part"] = {
            "source": prog.source,
            "offset_m": list(self.reference.offset),
            "reader_max_deviation_m": prog.max_deviation,
            "corner_policy": {"mode": self.policy.mode, "tolerance_m": self.policy.tolerance,
                              "angle_rad": self.policy.angle},
            "beam_on_samples": int(np.sum(self.reference.beam_on)),
            "contours": [c.to_dict() for c in self.contours],
            "fastest_feed": list(self.fastest_feed),
            "circles": self.circles(),
        }
        return s

    def circles(self) -> list[dict[str, Any]]:
        """ISO 230-4 metrics of every full circle of the part (docs/part_programs.md)."""
        ref = self.reference
        tool = np.asarray(self.certification.result.tool)
        p = np.asarray(ref.trajectory.p)
        out = []
        for c in full_circles(ref.program, ref.offset):
            m = (ref.move == c.move) & ref.beam_on
            out.append(circular_metrics(c, tool[m], p[m]))
        return out


def check_part_placement(ref: PartReference, machine: Machine,
                         head: tuple[float, float] | None) -> None:
    """Refuse a part outside the machine's travel or outside the head range the bank covers.

    Parameters
    ----------
    ref : PartReference
        The placed part's reference.
    machine : Machine
        Its travel ranges (the tool point's workspace).
    head : (float, float), optional
        The bank's head-position segment range [m] (the scenario's ``sets.segments``, or a given
        pair's grid): it must hold the part's head extent.

    Raises
    ------
    InputError
        ``part.offset`` naming the part's extent and the range it must lie in.
    """
    lo, hi = ref.trajectory.path.bounding_box()
    plo, phi = ref.program.bounding_box(ref.offset)
    lo, hi = np.minimum(lo, plo), np.maximum(hi, phi)
    (x0, x1), (y0, y1) = machine.travel()
    if lo[0] < x0 or hi[0] > x1 or lo[1] < y0 or hi[1] > y1:
        raise InputError(
            "part.offset", list(ref.offset),
            f"a placement inside the travel x in [{x0:g}, {x1:g}] m, y in [{y0:g}, {y1:g}] m "
            f"(the part spans x in [{lo[0]:.6g}, {hi[0]:.6g}] m, y in [{lo[1]:.6g}, "
            f"{hi[1]:.6g}] m)")
    if head is not None and (lo[0] < head[0] or hi[0] > head[1]):
        raise InputError(
            "part.offset", list(ref.offset),
            f"a part whose head range x in [{lo[0]:.6g}, {hi[0]:.6g}] m lies inside the head "
            f"range the set bank covers, [{head[0]:g}, {head[1]:g}] m (the "
            "scenario's sets.segments); place it there or bank the part's range")


def _contours(ref: PartReference, tool: Any, bound: float) -> list[ContourResult]:
    errs = ref.contour_errors(tool)
    prog = ref.program
    v = np.asarray(ref.trajectory.v)
    speed = np.hypot(v[:, 0], v[:, 1])
    out = []
    for i in ref.contours:
        plan = ref.plans[i]
        dev = plan.max_deviation
        e = errs[i]
        feed = ref.feeds[i]
        assert feed is not None  # a cut move has a feed
        out.append(ContourResult(
            move=i, origin=prog.moves[i].origin, feed=feed, length=plan.programmed.length,
            corners=plan.corners, corner_deviation=dev, certified_bound=bound + dev,
            drawing_bound=bound + dev + prog.max_deviation,
            achieved=float(np.max(e)) if e.size else 0.0, samples=int(e.size),
            max_speed=float(np.max(speed[ref.move == i]))))
    return out


def _judge_contours(contours: list[ContourResult], eps_c: float,
                    reasons_ok: list[str], reasons_fail: list[str]) -> None:
    worst_c = max(contours, key=lambda c: c.drawing_bound, default=None)
    if worst_c is None:
        reasons_fail.append("the program has no cut move: nothing to certify")
        return
    over = [c for c in contours if not c.drawing_bound <= eps_c]
    if over:
        reasons_fail.append(
            f"{len(over)} contour(s) with a certified bound (controller + corner blends + "
            f"reader) above eps_c {eps_c * 1e3:.4g} mm (worst {worst_c.drawing_bound * 1e3:.4g}"
            f" mm, {worst_c.origin})")
    else:
        reasons_ok.append(
            f"every contour's certified bound (controller + corner blends + reader) <= eps_c "
            f"{eps_c * 1e3:.4g} mm (worst {worst_c.drawing_bound * 1e3:.4g} mm)")
    bad = [c for c in contours if not c.achieved <= c.certified_bound]
    if bad:
        reasons_fail.append(
            f"{len(bad)} contour(s) whose achieved error from the programmed path EXCEEDS its "
            "certified bound (a toolbox defect: please report)")
    else:
        worst = max(c.achieved for c in contours)
        reasons_ok.append(f"every contour's achieved error from the programmed path (worst "
                          f"{worst * 1e3:.4g} mm) <= its certified bound")


def certify_part(
    scenario: Scenario | str,
    program: PartProgram,
    *,
    policy: CornerPolicy | None = None,
    offset: Sequence[float] = (0.0, 0.0),
    feed: float | None = None,
    feed_scale: float = 1.0,
    cache_dir: str | Path | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    pair: SetPair | None = None,
) -> PartCertification:
    """Certify a part program on a scenario's machine, sets and controller.

    Parameters
    ----------
    scenario : Scenario or str
        Machine, ``Ts`` [s], per-axis feed limits, tolerances, sets and MPC settings (its own
        path is not used).
    program : PartProgram
        The part (:func:`~mpc_gantry.motion.gcode.read_gcode`,
        :func:`~mpc_gantry.motion.dxf.read_dxf`).
    policy : CornerPolicy, optional
        What the reference does at corners (default: stop).
    offset : (float, float)
        Placement of the program's origin on the bed [m].
    feed : float, optional
        Feed of every cut [m/s] instead of the program's F.
    feed_scale : float
        Factor on every feed (dimensionless).
    cache_dir : path-like, optional
        Set-bank cache.
    progress : callable, optional
        ``progress(stage, k, K)``.
    pair : SetPair, optional
        The scenario's verified pair when the caller already holds it (the feed search certifies
        one part many times); it must be the scenario's (its design key is compared).

    Returns
    -------
    PartCertification

    Raises
    ------
    InputError
        Bad arguments, or a part outside the travel or the bank's head range.
    NotCertifiableError
        No verified set pair for the tolerances.
    """
    from mpc_gantry.sets import get_pair
    from mpc_gantry.sets.machine_cache import set_key

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    machine = load_scenario_machine(sc)
    say = progress or (lambda stage, k, K: None)
    pol = policy if policy is not None else CornerPolicy()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    ref = build_part_reference(program, build_limits(sc), sc.Ts, pol, offset=offset, feed=feed,
                               feed_scale=feed_scale)
    timings["trajectory"] = time.perf_counter() - t0
    # before any set is built: the bank will cover the scenario's segment range
    check_part_placement(ref, machine, (sc.sets.seg_lo, sc.sets.seg_hi))
    t0 = time.perf_counter()
    if pair is None:
        pair, origin = get_pair(sc, machine, cache_dir, progress=lambda m: say(m, 0, 0))
    else:
        key = set_key(sc, machine)
        if pair.key != key:
            raise InputError("pair", pair.key, f"the scenario's set pair (design key {key})")
        origin = "given by the caller"
    timings["sets"] = time.perf_counter() - t0
    check_part_placement(ref, machine, (pair.grid.lo, pair.grid.hi))
    traj = ref.trajectory
    bound, kind = contour_bound_for_path(pair.bounds, traj.path)
    t0 = time.perf_counter()
    plant = build_plant(sc, machine)
    res = simulate(plant, make_controller("mpc", sc, machine, pair), traj,
                   machine, progress=lambda k, K: say("closed loop", k, K))
    timings["closed_loop"] = time.perf_counter() - t0
    verdict, reasons = judge(pair, res, sc, bound, machine, beam_on=ref.beam_on,
                             plant_machine=plant.machine, plant_options=plant.options)
    contours = _contours(ref, res.tool, bound)
    ok = reasons if verdict == "PASS" else []
    fails = [] if verdict == "PASS" else reasons
    _judge_contours(contours, sc.tolerance.eps_c, ok, fails)
    cert = Certification(
        scenario=sc, machine=machine, verdict="FAIL" if fails else "PASS",
        reasons=fails if fails else ok, pair=pair, origin=origin, traj=traj, result=res,
        bound=bound, bound_kind=kind, comparison={"mpc": res.summary()}, timings=timings,
        runs={"mpc": res},
    )
    return PartCertification(certification=cert, reference=ref, contours=contours, policy=pol)


def part_of_scenario(sc: Scenario) -> tuple[PartProgram, CornerPolicy, tuple[float, float],
                                            float | None]:
    """(program, corner policy, offset [m], feed [m/s] or None) of a ``kind = "part"`` scenario.

    Parameters
    ----------
    sc : Scenario
        A scenario whose ``[path]`` names a part (docs/part_programs.md).

    Raises
    ------
    InputError
        ``path.kind`` other than ``"part"``.
    """
    if sc.path.kind != "part":
        raise InputError("path.kind", sc.path.kind, '"part" (a scenario that names a part file)',
                         sc.source_file or None)
    p = sc.path.params
    prog = read_part(p["file"], feed=p["feed"], lead_in=p["lead_in"], field="path.file")
    policy = CornerPolicy(p["corners"], p["corner_tolerance"], p["corner_angle"])
    return prog, policy, (float(p["offset"][0]), float(p["offset"][1])), p["feed"]


def part_scenario(
    base: Scenario,
    part: str | Path | None = None,
    *,
    eps_c: float | None = None,
    feed: float | None = None,
    offset: Sequence[float] | None = None,
    corners: str | None = None,
    corner_tolerance: float | None = None,
) -> Scenario:
    """A part scenario from ``base`` with the given fields replaced (the command line's
    ``certify --part``); for a new part or placement the bank's head range is chosen again from
    the placed part, otherwise ``base``'s range (chosen from its part, or fixed) is kept.

    Parameters
    ----------
    base : Scenario
        Machine, ``Ts`` [s], feed limits, tolerance split, sets and MPC settings (a part
        scenario, or any scenario whose path is replaced by ``part``).
    part : path-like, optional
        The part file (``.nc .gcode .ngc .dxf``); required unless ``base`` names one.
    eps_c : float, optional
        Contour tolerance [m] (the split ``eps_x : eps_y`` of ``base`` is kept).
    feed : float, optional
        Feed of every cut [m/s] instead of the program's F (required for a DXF).
    offset : (float, float), optional
        Placement of the part on the bed [m].
    corners : {"stop", "blend"}, optional
        Corner policy.
    corner_tolerance : float, optional
        Corner allowance [m] for ``"blend"``.

    Returns
    -------
    Scenario
    """
    if base.path.kind == "part":
        params = dict(base.path.params)
    elif part is None:
        raise InputError("part", None, "a part file (the scenario does not name one)")
    else:
        params = {"file": "", "offset": [0.0, 0.0], "feed": None, "corners": "stop",
                  "corner_tolerance": 0.0, "corner_angle": CORNER_ANGLE,
                  "lead_in": DEFAULT_LEAD_IN}
    if part is not None:
        part_kind(part, "--part")
        params["file"] = str(Path(part).resolve())
    if feed is not None:
        params["feed"] = check_number("--feed", feed, unit="m/s", low=0.0, low_open=True)
    if offset is not None:
        params["offset"] = [check_number("--offset x", offset[0], unit="m"),
                            check_number("--offset y", offset[1], unit="m")]
    if corners is not None:
        params["corners"] = corners
    if corner_tolerance is not None:
        params["corner_tolerance"] = corner_tolerance
    CornerPolicy(params["corners"], params["corner_tolerance"], params["corner_angle"])
    prog = read_part(params["file"], feed=params["feed"], lead_in=params["lead_in"],
                     field="--part")
    stem = Path(params["file"]).stem
    sets = base.sets
    if part is not None or offset is not None or base.path.kind != "part":
        # a new part or placement: its own head range, at the base bank's segment width (a part
        # scenario's own range, chosen or fixed in its file, is kept otherwise)
        lo, hi = head_range(prog, params["offset"])
        width = (base.sets.seg_hi - base.sets.seg_lo) / base.sets.seg_count
        sets = dataclasses.replace(base.sets, seg_lo=lo, seg_hi=hi,
                                   seg_count=max(1, math.ceil((hi - lo) / width - 1e-9)))
    sc = dataclasses.replace(base, path=PathSpec(kind="part", params=params), sets=sets,
                             name=f"{base.name}-{re.sub(r'[^A-Za-z0-9_.-]', '_', stem)}")
    if eps_c is not None:
        sc = replace_tolerance(sc, check_number("--eps-c", eps_c, unit="m", low=0.0,
                                                low_open=True))
    return sc


def certify_part_scenario(
    sc: Scenario,
    *,
    cache_dir: str | Path | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    pair: SetPair | None = None,
    feed_scale: float = 1.0,
) -> PartCertification:
    """:func:`certify_part` of a ``kind = "part"`` scenario (its part, placement, feed and
    corner policy).

    Parameters
    ----------
    sc : Scenario
    cache_dir : path-like, optional
        Set-bank cache.
    progress : callable, optional
        ``progress(stage, k, K)``.
    pair : SetPair, optional
        The scenario's verified pair, when already held.
    feed_scale : float
        Factor on every feed (dimensionless).
    """
    prog, policy, offset, feed = part_of_scenario(sc)
    return certify_part(sc, prog, policy=policy, offset=offset, feed=feed,
                        feed_scale=feed_scale, cache_dir=cache_dir, progress=progress, pair=pair)


def part_base_scenario(scenario: str | Path | None, machine: str | None,
                       eps_c: float | None) -> Scenario:
    """The scenario that gives a part's settings: the named one, or the machine's part template
    ``scenarios/parts/<machine>.toml`` (then ``eps_c`` is required).

    Parameters
    ----------
    scenario : path-like or None
        A scenario file or name.
    machine : str or None
        A machine name (must match the scenario's when both are given).
    eps_c : float or None
        The contour tolerance [m] the caller gives.

    Raises
    ------
    InputError
        Neither given, no template for the machine, a machine other than the scenario's, or no
        ``eps_c`` without a scenario.
    """
    if scenario is not None:
        sc = load_scenario(scenario)
        if machine is not None and machine != sc.machine:
            raise InputError("--machine", machine, f"the scenario's machine {sc.machine!r} "
                             "(or leave --machine out)")
        return sc
    if machine is None:
        raise InputError("--machine", None, "a machine name (or a scenario) for --part")
    template = SCENARIO_DIR / "parts" / f"{machine}.toml"
    if not template.is_file():
        known = sorted(p.stem for p in (SCENARIO_DIR / "parts").glob("*.toml"))
        raise InputError("--machine", machine, "a machine with a part template in "
                         f"scenarios/parts/: one of {', '.join(known)}")
    if eps_c is None:
        raise InputError("--eps-c", None, "a contour tolerance in m (required unless a "
                         "scenario gives it)")
    return load_scenario(template)
