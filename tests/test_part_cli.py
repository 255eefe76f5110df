"""Part scenarios and ``mpc-gantry certify --part``: the fields validated, the bank's head range
chosen from the placed part, refusals as one line with exit code 2, and a tiny part certified end
to end through the command line (docs/part_programs.md)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from mpc_gantry.cli.main import main
from mpc_gantry.errors import InputError
from mpc_gantry.reports.certification import validate_summary
from mpc_gantry.workflows.part_certification import part_base_scenario, part_scenario
from mpc_gantry.workflows.scenario import load_scenario

DATA = Path(__file__).parent / "data"
TINY = DATA / "part_tiny.toml"
WIDTH = 0.11 / 23  # the default bank's segment width [m]


def _scenario(tmp_path: Path, path_table: str) -> Path:
    text = TINY.read_text()
    start = text.index("[path]")
    end = text.index("[feed]")
    (tmp_path / "part_tiny.nc").write_text((DATA / "part_tiny.nc").read_text())
    f = tmp_path / "s.toml"
    f.write_text(text[:start] + path_table + "\n" + text[end:])
    return f


def test_a_part_scenario_reads_its_file_relative_to_the_toml_and_banks_the_parts_head_range():
    sc = load_scenario(TINY)
    p = sc.path.params
    assert p["file"] == str((DATA / "part_tiny.nc").resolve())
    assert p["corners"] == "blend" and p["corner_tolerance"] == 2e-5
    # the L spans x in [0, 5] mm, placed at +10 mm, plus 1 mm each side
    assert (sc.sets.seg_lo, sc.sets.seg_hi) == pytest.approx((0.009, 0.016), abs=1e-15)
    assert sc.sets.seg_count == math.ceil(0.007 / WIDTH) == 2
    moved = part_scenario(sc, offset=(-0.03, 0.0), eps_c=1e-3)
    assert (moved.sets.seg_lo, moved.sets.seg_hi) == pytest.approx((-0.031, -0.024), abs=1e-15)
    assert moved.tolerance.eps_c == 1e-3
    assert moved.tolerance.eps_x / moved.tolerance.eps_y == pytest.approx(2.0)  # split kept


@pytest.mark.parametrize(("table", "field"), [
    ('[path]\nkind = "part"\nfile = "part_tiny.txt"', "path.file"),
    ('[path]\nkind = "part"\nfile = "missing.nc"', "path.file"),
    ('[path]\nkind = "part"\nfile = "part_tiny.nc"\ncorners = "blend"', "path.corner_tolerance"),
    ('[path]\nkind = "part"\nfile = "part_tiny.nc"\ncorners = "round"', "path.corners"),
    ('[path]\nkind = "part"\nfile = "part_tiny.nc"\ncorner_angle = 2.0', "path.corner_angle"),
    ('[path]\nkind = "part"\nfile = "part_tiny.nc"\noffset = [1.0]', "path.offset"),
    ('[path]\nkind = "part"\nfile = "part_tiny.nc"\nspeed = 1.0', "path.speed"),
])
def test_bad_part_fields_are_refused_naming_the_field(tmp_path, table, field):
    with pytest.raises(InputError) as exc:
        load_scenario(_scenario(tmp_path, table))
    assert exc.value.field == field


def test_without_a_scenario_the_machine_template_needs_a_tolerance():
    with pytest.raises(InputError) as exc:
        part_base_scenario(None, "yuan2019_laser", None)
    assert exc.value.field == "--eps-c"
    with pytest.raises(InputError) as exc:
        part_base_scenario(None, "no_such_machine", 1e-3)
    assert exc.value.field == "--machine" and "yuan2019_laser" in exc.value.allowed


@pytest.mark.parametrize(("args", "word"), [
    (["--part", "x.txt", "--machine", "yuan2019_laser", "--eps-c", "1e-3"], "--part"),
    (["--part", str(DATA / "part_tiny.nc"), "--machine", "yuan2019_laser"], "--eps-c"),
    (["--part", str(DATA / "part_tiny.nc"), "--machine", "yuan2019_laser", "--eps-c", "1e-3",
      "--offset", "0.699", "0"], "inside the travel"),
    ([str(TINY), "--machine", "etel_hgantry"], "--machine"),
])
def test_the_command_line_refuses_bad_part_input_in_one_line_with_exit_code_2(
        tmp_path, capsys, args, word):
    rc = main(["certify", *args, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2
    assert word in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_the_command_line_certifies_a_part_scenario_and_writes_its_contours(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["certify", str(TINY), "--out", str(out), "--cache", str(tmp_path / "cache"),
               "--feed", "0.05"])
    text = capsys.readouterr().out
    assert rc == 0, text
    s = json.loads((out / "summary.json").read_text())
    validate_summary(s)
    assert s["verdict"] == "PASS"
    (c,) = s["part"]["contours"]
    assert c["feed_m_s"] == 0.05  # --feed replaces the program's F1500 (0.025 m/s)
    (corner,) = c["corners"]
    # a right angle blended at 20 um: the deviation is the allowance, counted in the bound
    assert corner["action"] == "blend"
    assert corner["deviation_m"] == pytest.approx(2e-5, rel=1e-12)
    bound = s["bounds"]["certified_contour_bound_m"]
    assert c["certified_bound_m"] == pytest.approx(bound + 2e-5, rel=1e-12)
    assert 0.0 < c["achieved_m"] <= c["certified_bound_m"]
    assert "certified bound" in text and "lines 4-5" in text
    html = (out / "report.html").read_text()
    assert 'id="part"' in html and "bound vs drawing" in html


def test_a_scenario_that_fixes_its_bank_range_keeps_it_and_refuses_a_part_outside_it(
        tmp_path, capsys):
    text = TINY.read_text().replace("[sets]\n", "[sets]\nsegments = { lo = 0.02, hi = 0.03 }\n")
    (tmp_path / "part_tiny.nc").write_text((DATA / "part_tiny.nc").read_text())
    f = tmp_path / "fixed.toml"
    f.write_text(text)
    sc = part_scenario(load_scenario(f), eps_c=1e-3)
    assert (sc.sets.seg_lo, sc.sets.seg_hi) == (0.02, 0.03)
    # the L at x in [10, 15] mm is refused before any set is built
    rc = main(["certify", str(f), "--out", str(tmp_path / "out"), "--cache",
               str(tmp_path / "cache")])
    err = capsys.readouterr().err
    assert rc == 2 and "head range" in err and "[0.02, 0.03] m" in err
    assert not (tmp_path / "cache").exists()
