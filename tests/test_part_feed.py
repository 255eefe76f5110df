"""The fastest certified feed of a part (``mpc-gantry feed``): each trial designs its bank for its
feed; the answer certifies and the feed 10 % above it does not (docs/part_programs.md)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mpc_gantry.cli.main import main
from mpc_gantry.reports.certification import validate_summary
from mpc_gantry.sets import get_pair
from mpc_gantry.workflows.part_certification import certify_part, part_of_scenario, part_scenario
from mpc_gantry.workflows.part_feed import ABOVE, feed_trial_scenario
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import load_scenario

TINY = Path(__file__).parent / "data" / "part_tiny.toml"
EPS_C = 0.15e-3
# The blend's 74 um plus a controller bound that grows from 75.0 um (0.2 m/s) to 77.6 um
# (0.5 m/s; both with the 4.5 / 2.2 um intra-sample terms) crosses the 150 um tolerance between
# those feeds.
ALLOW = 74e-6


@pytest.fixture(scope="module")
def searched(tmp_path_factory):
    out = tmp_path_factory.mktemp("feed")
    rc = main(["--quiet", "feed", str(TINY), "--eps-c", str(EPS_C), "--feed", "0.2",
               "--corner-tol", str(ALLOW), "--no-contours", "--out", str(out / "rep"),
               "--cache", str(out / "cache")])
    return rc, out


def test_the_fastest_certified_feed_certifies_and_ten_percent_above_does_not(searched):
    rc, out = searched
    assert rc == 0
    s = json.loads((out / "rep" / "summary.json").read_text())
    validate_summary(s)
    (ff,) = s["part"]["fastest_feed"]
    assert ff["limited_by"] == "tolerance"
    feed, above = ff["feed_m_s"], ff["above_feed_m_s"]
    assert 0.2 <= feed < 0.5 and above == pytest.approx(ABOVE * feed, rel=1e-12)
    # the report is the certificate at that feed: PASS, its cut at that feed
    assert s["verdict"] == "PASS"
    assert s["part"]["contours"][0]["feed_m_s"] == pytest.approx(feed, rel=1e-12)
    assert s["part"]["contours"][0]["drawing_bound_m"] <= EPS_C
    # independently: the feed 10 % above, on the bank designed for it, does not certify
    sc = load_scenario(TINY)

    sc = part_scenario(sc, eps_c=EPS_C, feed=0.2, corner_tolerance=ALLOW)
    prog, policy, offset, _ = part_of_scenario(sc)
    s_up, f_up = feed_trial_scenario(sc, prog, above / 0.2, 0.2)
    assert f_up == pytest.approx(above, rel=1e-12) and s_up.feed.v_max == (f_up, f_up)
    pair, _ = get_pair(s_up, load_scenario_machine(s_up), out / "cache")
    pc = certify_part(s_up, prog, policy=policy, offset=offset, feed=f_up, pair=pair)
    assert pc.verdict == "FAIL"
    assert any("above eps_c" in r for r in pc.certification.reasons)
    assert pc.contours[0].drawing_bound > EPS_C


def test_the_report_shows_the_fastest_feed(searched):
    _, out = searched
    html = (out / "rep" / "report.html").read_text()
    assert 'id="fastest-feed"' in html and "tolerance" in html


def test_a_contour_is_searched_as_a_program_of_its_own():
    from mpc_gantry.errors import InputError
    from mpc_gantry.motion.gcode import read_gcode
    from mpc_gantry.workflows.part_feed import contour_program

    prog = read_gcode(Path(__file__).parent.parent / "scenarios" / "parts" / "sample_plate.nc")
    one = contour_program(prog, 6)
    assert one.moves == (prog.moves[6],) and one.start == prog.moves[6].start
    assert one.max_deviation == prog.max_deviation  # the reader's share stays in its bound
    with pytest.raises(InputError, match="cut move"):
        contour_program(prog, 1)  # a rapid
    with pytest.raises(InputError, match="move index"):
        contour_program(prog, 17)
