"""G-code interpreter: every supported word against hand-computed geometry, and every refusal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc_gantry.errors import InputError
from mpc_gantry.motion.gcode import CENTER_ARC_RADIUS_TOLERANCE, read_gcode
from mpc_gantry.motion.part import ArcSegment, LineSegment, PartProgram
from mpc_gantry.motion.paths import ToolPath


def run(*lines: str) -> PartProgram:
    return read_gcode("\n".join(lines) + "\n")


def segments(p: PartProgram) -> list:
    return [s for m in p.moves for s in m.segments]


def refused(match: str, *lines: str) -> InputError:
    with pytest.raises(InputError, match=match) as err:
        run(*lines)
    return err.value


HEAD = ("G21 G90 G17", "G0 X0 Y0", "M3", "F600")


# ----------------------------------------------------------------------------- lines and modes


def test_absolute_lines_are_in_metres_with_the_feed_in_metres_per_second():
    p = run(*HEAD, "G1 X10 Y0", "G1 X10 Y20")
    segs = segments(p)
    assert segs == [LineSegment((0.0, 0.0), (0.01, 0.0)), LineSegment((0.01, 0.0), (0.01, 0.02))]
    (cut,) = p.moves
    assert cut.cut and cut.feed == pytest.approx(0.01)  # 600 mm/min
    assert p.units == "mm"


def test_incremental_moves_give_the_same_path_as_absolute_ones():
    a = run(*HEAD, "G1 X10 Y5", "X15 Y-5", "X0 Y0")
    b = run(*HEAD, "G91", "G1 X10 Y5", "X5 Y-10", "X-15 Y5")
    for sa, sb in zip(segments(a), segments(b), strict=True):
        assert sa.start == pytest.approx(sb.start, abs=1e-15)
        assert sa.end == pytest.approx(sb.end, abs=1e-15)


def test_inch_words_and_inch_per_minute_feeds_are_converted():
    p = run("G20 G90", "G0 X0 Y0", "M3", "G1 X1 Y2 F60")
    (seg,) = segments(p)
    assert seg.end == pytest.approx((0.0254, 0.0508), abs=1e-15)
    assert p.moves[0].feed == pytest.approx(0.0254)  # 60 in/min = 1 in/s
    assert p.units == "inch"


def test_a_unit_change_applies_to_later_words_and_feeds():
    p = run("G21", "G0 X10 Y0", "M3", "G1 X20 F600", "G20", "G1 X1")
    first, second = p.moves
    assert first.feed == pytest.approx(0.01)
    assert second.feed == pytest.approx(600 * 0.0254 / 60)  # the F number is in current units
    assert second.end == pytest.approx((0.0254, 0.0), abs=1e-15)


def test_a_modal_line_without_a_g_word_continues_the_motion_mode():
    p = run(*HEAD, "G1 X10", "Y10", "X0")
    ends = np.array([s.end for s in segments(p)])
    np.testing.assert_allclose(ends, [(0.01, 0), (0.01, 0.01), (0, 0.01)], atol=1e-15)


def test_comments_line_numbers_and_percent_lines_are_read():
    p = run(
        "%", "(plate) G21", "N10 G90 ( absolute ) G17 ; the only plane", "N20 G0 X0 Y0",
        "N30 M3 F600", "n40 g1 x1.5 y-.5 ; lower case and short numbers", "%",
    )
    (seg,) = segments(p)
    assert seg.end == pytest.approx((0.0015, -0.0005), abs=1e-15)


def test_beam_off_feed_moves_and_rapids_are_not_cuts():
    p = run("G21 G0 X0 Y0", "F600", "G1 X10", "M3", "G1 X20", "M5", "G1 X30", "G0 X0 Y0")
    assert [(m.cut, m.feed) for m in p.moves] == [
        (False, pytest.approx(0.01)),
        (True, pytest.approx(0.01)),
        (False, pytest.approx(0.01)),
        (False, None),
    ]
    assert [m.rapid for m in p.moves] == [False, False, False, True]


def test_m5_on_a_motion_line_turns_the_beam_off_before_the_motion():
    p = run(*HEAD, "G1 X10", "G1 X20 M5")
    assert [m.cut for m in p.moves] == [True, False]


def test_a_feed_change_starts_a_new_move_with_its_own_feed():
    p = run(*HEAD, "G1 X10", "G1 X20 F1200")
    assert [m.feed for m in p.moves] == pytest.approx([0.01, 0.02])
    assert [m.origin for m in p.moves] == ["line 5", "line 6"]


def test_the_first_rapid_sets_the_start_and_zero_length_moves_are_dropped_with_a_note():
    p = run(*HEAD, "G1 X0 Y0", "G1 X10")
    assert p.start == (0.0, 0.0)
    assert len(segments(p)) == 1
    assert any("first G0 sets the start" in n for n in p.notes)
    assert any("line 5: zero-length G1 dropped" in n for n in p.notes)


def test_accepted_default_codes_change_nothing():
    a = run(*HEAD, "G1 X10 Y10")
    b = run("G40 G49 G54 G80 G94", *HEAD, "G1 X10 Y10")
    assert segments(a) == segments(b)


def test_program_end_stops_interpretation_with_a_note():
    p = run(*HEAD, "G1 X10", "M2", "G1 X20", "G18")
    assert len(segments(p)) == 1
    assert any("2 later lines not run" in n for n in p.notes)


def test_a_file_is_read_like_text(tmp_path):
    f = tmp_path / "part.nc"
    f.write_text("G21\nG0 X0 Y0\nM3 G1 X5 F600\n")
    p = read_gcode(f)
    assert p.source == str(f)
    assert segments(p) == [LineSegment((0.0, 0.0), (0.005, 0.0))]


# ----------------------------------------------------------------------------- arcs


def test_a_g2_quarter_arc_with_ij_has_the_hand_computed_centre_radius_and_sweep():
    p = run(*HEAD, "G1 X10 Y0", "G2 X20 Y-10 I0 J-10")
    arc = segments(p)[1]
    assert isinstance(arc, ArcSegment)
    assert arc.center == pytest.approx((0.01, -0.01), abs=1e-15)
    assert arc.radius == pytest.approx(0.01, abs=1e-15)
    assert arc.sweep == pytest.approx(-math.pi / 2)
    assert arc.length == pytest.approx(0.01 * math.pi / 2)


def test_a_g3_half_circle_with_only_i_defaults_j_to_zero():
    arc = segments(run(*HEAD, "G3 X20 I10"))[0]
    assert arc.center == pytest.approx((0.01, 0.0), abs=1e-15)
    assert arc.sweep == pytest.approx(math.pi)


def test_positive_r_gives_the_short_arc_and_negative_r_the_long_one():
    # from (0, 0) to (10, 10) with radius 10: clockwise, the quarter turns about (10, 0)
    # (polar angle 180 -> 90 degrees), three quarters about (0, 10) (-90 -> -360 degrees)
    short = segments(run(*HEAD, "G2 X10 Y10 R10"))[0]
    long_ = segments(run(*HEAD, "G2 X10 Y10 R-10"))[0]
    ij_short = segments(run(*HEAD, "G2 X10 Y10 I10 J0"))[0]
    ij_long = segments(run(*HEAD, "G2 X10 Y10 I0 J10"))[0]
    assert short.center == pytest.approx((0.01, 0.0), abs=1e-15)
    assert short.sweep == pytest.approx(-math.pi / 2)
    assert long_.center == pytest.approx((0.0, 0.01), abs=1e-15)
    assert long_.sweep == pytest.approx(-3 * math.pi / 2)
    assert short.center == pytest.approx(ij_short.center, abs=1e-15)
    assert long_.center == pytest.approx(ij_long.center, abs=1e-15)
    assert long_.sweep == pytest.approx(ij_long.sweep)


def test_a_g3_r_arc_turns_counter_clockwise_about_the_left_centre():
    arc = segments(run(*HEAD, "G3 X10 Y10 R10"))[0]
    assert arc.center == pytest.approx((0.0, 0.01), abs=1e-15)
    assert arc.sweep == pytest.approx(math.pi / 2)


def test_a_full_circle_is_an_ij_arc_ending_where_it_starts():
    p = run(*HEAD, "G1 X10", "G2 X10 Y0 I-10 J0", "G91 G3 X0 Y0 J5")
    cw, ccw = segments(p)[1:]
    assert cw.start == cw.end == (0.01, 0.0)
    assert cw.sweep == pytest.approx(-2 * math.pi)
    assert cw.length == pytest.approx(2 * math.pi * 0.01)
    assert ccw.center == pytest.approx((0.01, 0.005), abs=1e-15)
    assert ccw.sweep == pytest.approx(2 * math.pi)


def test_absolute_ij_g90_1_gives_the_same_arc_as_incremental_ij():
    a = segments(run(*HEAD, "G1 X10 Y0", "G2 X20 Y-10 I0 J-10"))
    b = segments(run(*HEAD, "G90.1", "G1 X10 Y0", "G2 X20 Y-10 I10 J-10"))
    c = segments(run(*HEAD, "G90.1", "G91.1", "G1 X10 Y0", "G2 X20 Y-10 I0 J-10"))
    assert a == b == c


def test_modal_arcs_repeat_the_arc_mode():
    p = run(*HEAD, "G3 X20 I10", "X0 I-10")
    assert [s.sweep for s in segments(p)] == pytest.approx([math.pi, math.pi])


def test_arcs_join_the_following_segment_exactly_enough_for_a_toolpath():
    p = run(*HEAD, "G1 X10", "G2 X20 Y-10 I0 J-10", "G3 X30 Y0 R10", "G1 X40", "G2 X40 Y0 I5")
    path = p.to_toolpath(offset=(0.5, 0.25))
    assert len(path.segments) == 5
    assert path.start == pytest.approx((0.5, 0.25), abs=1e-15)
    assert path.end == pytest.approx((0.54, 0.25), abs=1e-15)
    q = path.point(np.linspace(0.0, path.length, 50))
    assert path.distance(q).max() < 1e-15


def test_a_small_radius_mismatch_is_accepted_and_its_deviation_reported():
    # end radius 10.01 mm against start radius 10 mm: 0.01 mm < 0.0283 mm
    p = run(*HEAD, "G1 X10", "G2 X20.01 Y-10 I0 J-10")
    arc = segments(p)[1]
    assert arc.end == pytest.approx((0.02001, -0.01), abs=1e-15)
    assert math.dist(arc.end, arc.center) == pytest.approx(arc.radius, abs=1e-15)
    assert 0.0 < p.max_deviation <= CENTER_ARC_RADIUS_TOLERANCE["mm"]


def test_a_long_arc_with_a_short_chord_follows_the_controller_s_spiral():
    # 350 degrees clockwise from radius 10 mm to 10.02 mm: one arc through both ends would
    # need its centre 0.11 mm off; four arcs along the spiral stay within the limit
    end = (10.02 * math.cos(math.radians(10)), 10.02 * math.sin(math.radians(10)))
    p = run(*HEAD, "G1 X10", f"G2 X{end[0]:.6f} Y{end[1]:.6f} I-10 J0")
    arcs = segments(p)[1:]
    assert len(arcs) == 4
    assert any("4 arcs along the controller's spiral" in n for n in p.notes)
    assert 0.0 < p.max_deviation <= CENTER_ARC_RADIUS_TOLERANCE["mm"]
    tau = np.linspace(0.0, 1.0, 2001)
    rho = (10.0 + 0.02 * tau) * 1e-3
    th = -tau * math.radians(350)
    spiral = np.column_stack([rho * np.cos(th), rho * np.sin(th)])
    path = ToolPath([a.to_path() for a in arcs])
    assert path.distance(spiral).max() <= p.max_deviation
    programmed = (float(f"{end[0]:.6f}") * 1e-3, float(f"{end[1]:.6f}") * 1e-3)
    assert path.end == pytest.approx(programmed, abs=1e-15)


def test_the_radius_mismatch_limit_is_linuxcnc_s_default_in_each_unit():
    assert CENTER_ARC_RADIUS_TOLERANCE["mm"] == pytest.approx(0.02828427e-3)
    assert CENTER_ARC_RADIUS_TOLERANCE["inch"] == pytest.approx(0.002828427 * 0.0254)


# ----------------------------------------------------------------------------- refusals


def test_an_arc_whose_end_is_off_the_start_circle_is_refused_with_its_line():
    err = refused(
        r"line 6.*0\.05 mm, over the limit 0\.02828 mm",
        *HEAD, "G1 X10", "G2 X20.05 Y-10 I0 J-10",
    )
    assert err.field == "line 6"
    assert "X20.05" in str(err.value)


def test_the_arc_tolerance_can_be_tightened():
    text = "\n".join([*HEAD, "G1 X10", "G2 X20.01 Y-10 I0 J-10"]) + "\n"
    read_gcode(text)
    with pytest.raises(InputError, match="line 6"):
        read_gcode(text, arc_tolerance=1e-6)


def test_an_r_too_short_for_the_chord_is_refused_and_r_with_equal_ends_too():
    refused(r"line 5.*shorter than half the chord", *HEAD, "G2 X30 Y0 R10")
    refused(r"line 5.*full circle", *HEAD, "G2 X0 Y0 R10")


def test_a_second_plane_is_refused_with_its_line():
    err = refused(r"line 5.*G17", *HEAD, "G18", "G1 X10")
    assert (err.field, err.value) == ("line 5", "G18")
    refused(r"line 2.*YZ plane", "G21", "G19")


def test_unknown_words_are_refused_with_line_word_and_reason():
    assert refused(r"line 5.*one of G0 G1", *HEAD, "G1 X1 G7").value == "G7"
    assert refused(r"line 5", *HEAD, "G1 X1 Q5").value == "Q5"
    assert refused(r"line 5.*third axis", *HEAD, "G1 X1 Z5").value == "Z5"
    assert refused(r"line 5.*not interpreted", *HEAD, "M8").value == "M8"
    assert refused(r"line 5.*power", *HEAD, "M3 S1000").value == "S1000"
    refused(r"line 5.*cutter compensation", *HEAD, "G41")
    refused(r"line 5.*inverse-time", *HEAD, "G93")
    refused(r"line 5.*dwell", *HEAD, "G4 P1")
    refused(r"line 5.*parameters", *HEAD, "#1=5")
    refused(r"line 5.*a number after the letter X", *HEAD, "G1 X")
    refused(r"line 5.*nested", *HEAD, "G1 X1 (a (b) c)")
    refused(r"line 5.*closed with", *HEAD, "G1 X1 (open")


def test_the_n_number_is_named_in_a_refusal():
    err = refused(r"line 5 \(N50\)", *HEAD, "N50 G1 X1 Z1")
    assert err.field == "line 5 (N50)"


def test_missing_coordinates_are_refused():
    refused(r"line 2.*both X and Y on the first move", "G21", "G0 X10")
    refused(r"line 2.*start point is unknown", "G21", "G1 X10 Y10 F100")
    refused(r"line 2.*absolute X", "G21 G91", "G0 X10 Y10")
    refused(r"line 5.*I and/or J, or a radius R", *HEAD, "G2 X10 Y10")
    refused(r"line 5.*all axes missing", *HEAD, "G2 I5")
    refused(r"line 5.*both I and J", *HEAD, "G90.1 G2 X10 Y0 I5")
    refused(r"line 5.*I, J and R only with G2 or G3", *HEAD, "G1 X10 I5")
    refused(r"line 2.*motion mode", "G21", "X10 Y10")


def test_lengths_before_the_units_are_refused_unless_a_default_is_given():
    refused(r"line 1.*G21 \(mm\) or G20 \(inch\)", "G0 X0 Y0")
    p = read_gcode("G0 X0 Y0\nM3 G1 X1 F600\n", default_units="mm")
    assert segments(p)[0].end == (0.001, 0.0)


def test_feed_moves_need_a_positive_feed():
    refused(r"line 3.*feed F", "G21", "G0 X0 Y0", "G1 X10")
    refused(r"line 3.*F > 0", "G21", "G0 X0 Y0", "G1 X10 F0")


def test_two_words_of_one_modal_group_or_letter_are_refused():
    refused(r"line 5.*one motion word", *HEAD, "G0 G1 X1")
    refused(r"line 5.*one X word", *HEAD, "G1 X1 X2")
    refused(r"line 5.*one of M3/M4/M5", *HEAD, "M3 M5")
    refused(r"line 5.*either R or I/J", *HEAD, "G2 X10 Y10 R10 I5")


def test_a_missing_file_and_an_empty_program_are_refused(tmp_path):
    with pytest.raises(InputError, match="existing file"):
        read_gcode(tmp_path / "nope.nc")
    with pytest.raises(InputError, match="at least one move"):
        read_gcode("G21\nG0 X0 Y0\n")


# ----------------------------------------------------------------------------- size


def test_a_5000_segment_program_gives_5000_segments():
    # (its parsing time is measured in benchmarks/bench_parts.py, not asserted here)
    body = []
    for k in range(1250):
        x = 10.0 * k
        body += [f"G1 X{x + 5:.4f} Y0", f"G2 X{x + 10:.4f} Y0 I2.5 J0", f"G3 X{x + 5:.4f} Y0 R2.5",
                 f"G1 X{x + 10:.4f}"]
    text = "\n".join([*HEAD, *body]) + "\n"
    p = read_gcode(text)
    assert len(segments(p)) == 5000
