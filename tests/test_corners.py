"""Corners of a part program: stops at rest on the samples, blends within their allowance, and the
rounding kinks below the corner angle passed (docs/part_programs.md, "Corners")."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mpc_gantry.errors import InputError
from mpc_gantry.motion.corners import BLEND_SHARE, CORNER_ANGLE, CornerPolicy, plan_corners
from mpc_gantry.motion.dxf import read_dxf
from mpc_gantry.motion.gcode import read_gcode
from mpc_gantry.motion.limits import FeedLimits
from mpc_gantry.motion.part_reference import build_part_reference
from mpc_gantry.motion.paths import Arc, Line, ToolPath

PARTS = Path(__file__).resolve().parents[1] / "scenarios" / "parts"
LIMITS = FeedLimits(v_max=(0.5, 0.5), a_max=(5.0, 5.0))
TS = 1e-3
ALLOW = 50e-6

# A 10 mm square cut counter-clockwise (four 90-degree corners, the last where it closes), a
# half circle that meets a line at a right angle, and the rapids between them.
SQUARE = """G21 G90
G0 X0 Y0
M3 F1500
G1 X10 Y0
G1 X10 Y10
G1 X0 Y10
G1 X0 Y0
M5
G0 X20 Y0
M3
G2 X30 Y0 I5 J0
G1 X35 Y0
M5
G0 X0 Y0
"""


@pytest.fixture(scope="module")
def square():
    return read_gcode(SQUARE)


@pytest.fixture(scope="module")
def references(square):
    return {mode: build_part_reference(square, LIMITS, TS, CornerPolicy(mode, ALLOW))
            for mode in ("stop", "blend")}


def test_a_hand_computed_right_angle_blend_is_exactly_the_allowance_from_its_corner():
    path = ToolPath([Line((0.0, 0.0), (0.01, 0.0)), Line((0.01, 0.0), (0.01, 0.01))])
    plan = plan_corners(path, CornerPolicy("blend", ALLOW))
    (c,) = plan.corners
    assert c.action == "blend" and c.turn == pytest.approx(math.pi / 2, abs=1e-15)
    # R (sec 45 - 1) = P gives R = P / (sqrt 2 - 1); the tangent length is P cot(22.5 deg)
    assert c.radius == pytest.approx(ALLOW / (math.sqrt(2) - 1), rel=1e-12)
    assert c.deviation == pytest.approx(ALLOW, rel=1e-12)
    blended = ToolPath(plan.runs[0])
    arc = plan.runs[0][1]
    assert isinstance(arc, Arc)
    assert arc.start[0] == pytest.approx(0.01 - ALLOW * (1 + math.sqrt(2)), abs=1e-15)
    # the programmed corner point is P from the blend; every point of the blend is at most
    # R (1 - cos 45) = P / sqrt 2 from the programmed path
    assert blended.distance(np.array([[0.01, 0.0]]))[0] == pytest.approx(ALLOW, rel=1e-9)
    pts = blended.point(np.linspace(0.0, blended.length, 200001))
    assert path.distance(pts).max() == pytest.approx(ALLOW / math.sqrt(2), rel=1e-6)


def test_a_blend_on_short_lines_takes_at_most_its_share_and_deviates_less():
    # 0.1 mm lines: the full blend would need a tangent length of 0.12 mm
    path = ToolPath([Line((0.0, 0.0), (1e-4, 0.0)), Line((1e-4, 0.0), (1e-4, 1e-4))])
    (c,) = plan_corners(path, CornerPolicy("blend", ALLOW)).corners
    d = BLEND_SHARE * 1e-4
    assert c.radius == pytest.approx(d, rel=1e-12)  # tan 45 = 1
    assert c.deviation == pytest.approx(d * (math.sqrt(2) - 1), rel=1e-12)
    assert c.deviation < ALLOW


def test_rounding_kinks_below_the_corner_angle_are_not_corners_and_both_files_agree():
    nc = read_gcode(PARTS / "sample_plate.nc")
    dxf = read_dxf(PARTS / "sample_plate.dxf", feed=0.025, lead_in=0.002)
    pol = CornerPolicy("stop")
    for prog in (nc, dxf):
        for move in prog.moves:
            tp = move.to_toolpath()
            plan = plan_corners(tp, pol)
            turns = np.abs(np.array(tp.turns))
            assert [c.joint for c in plan.corners] == [i + 1 for i in
                                                       np.flatnonzero(turns > CORNER_ANGLE)]
            for rp in plan.run_paths():
                assert rp.corners == ()
    # the inclined slot: 5 joints above 1e-9 rad read from G-code, one real corner (its lead-in)
    slot = nc.moves[6].to_toolpath()
    assert len(slot.corners) == 5
    assert [round(math.degrees(abs(c.turn))) for c in plan_corners(slot, pol).corners] == [90]
    corners_nc = [[c.point for c in plan_corners(m.to_toolpath(), pol).corners] for m in nc.moves]
    corners_dxf = [[c.point for c in plan_corners(m.to_toolpath(), pol).corners]
                   for m in dxf.moves]
    assert [len(c) for c in corners_nc] == [len(c) for c in corners_dxf]
    for a, b in zip(corners_nc, corners_dxf, strict=True):
        assert np.allclose(np.array(a).reshape(-1, 2), np.array(b).reshape(-1, 2), atol=1e-6)


def test_at_every_stop_the_sampled_reference_is_at_rest_on_the_programmed_corner(references,
                                                                                square):
    ref = references["stop"]
    tr = ref.trajectory
    speed = np.hypot(tr.v[:, 0], tr.v[:, 1])
    assert np.all(speed[ref.stops] == 0.0)
    corner_points = [c.point for plan in ref.plans for c in plan.corners]
    # square: 3 corners inside the move (the 4th is the move's end); arc | line: 1
    assert len(corner_points) == 4
    for pt in corner_points:
        k = int(np.argmin(np.hypot(tr.p[:, 0] - pt[0], tr.p[:, 1] - pt[1])))
        assert np.hypot(*(tr.p[k] - pt)) <= 1e-15
        assert speed[k] == 0.0
    # and it moves in between: the feed 1500 mm/min is reached on the 10 mm sides
    assert speed[ref.beam_on].max() == pytest.approx(0.025, rel=1e-6)


def test_a_blended_corner_stays_within_its_allowance_on_the_samples(references):
    ref = references["blend"]
    plan = ref.plans[0]  # the square
    assert [c.action for c in plan.corners] == ["blend"] * 3
    assert all(c.deviation == pytest.approx(ALLOW, rel=1e-12) for c in plan.corners)
    # the half circle meets its line at a right angle: blends are built between lines only
    assert [c.action for c in ref.plans[2].corners] == ["stop"]
    err = ref.contour_errors(ref.trajectory.p)
    worst = max(float(e.max()) for e in err.values())
    # on the blend, never farther than R (1 - cos 45) = P / sqrt 2 from the programmed path (the
    # samples, ~25 um apart, need not hit the blend's middle), and the blend is really used
    assert worst <= ALLOW / math.sqrt(2) * (1 + 1e-9)
    assert worst > 0.5 * ALLOW
    speed = np.hypot(*ref.trajectory.v.T)
    for c in plan.corners:  # no stop at a blended corner
        k = int(np.argmin(np.hypot(*(ref.trajectory.p - np.array(c.point)).T)))
        assert speed[k] > 0.0


def test_the_beam_is_on_exactly_on_the_cut_moves_samples(references, square):
    ref = references["stop"]
    on = ref.beam_on
    prog_cut = np.array([m.cut for m in square.moves])
    assert np.all(on[prog_cut[ref.move]])
    # rapids' moving samples are beam off; every beam-on sample lies on a cut move's path
    moving = np.hypot(*ref.trajectory.v.T) > 0
    assert not np.any(on & moving & ~prog_cut[ref.move])
    assert ref.contours == [0, 2]


def test_a_blend_policy_without_a_tolerance_is_refused():
    with pytest.raises(InputError, match="corners.tolerance"):
        CornerPolicy("blend", 0.0)
    with pytest.raises(InputError, match="corners.mode"):
        CornerPolicy("round", ALLOW)  # type: ignore[arg-type]
