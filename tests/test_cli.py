"""The command line: exit codes a script can rely on, one clear message for bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from mpc_gantry.cli.main import main

DATA = Path(__file__).parent / "data"
CIRCLE7 = DATA / "yuan2019_circle_7seg.toml"


def _variant(tmp_path: Path, old: str, new: str, name: str = "bad.toml") -> Path:
    text = CIRCLE7.read_text()
    assert old in text
    p = tmp_path / name
    p.write_text(text.replace(old, new, 1))
    return p


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    lines = [ln for ln in err if ln.startswith("mpc-gantry:")]
    assert len(lines) == 1, err
    assert "Traceback" not in "\n".join(err)
    return lines[0]


def test_unknown_key_is_exit_2_naming_the_field(tmp_path, capsys):
    bad = _variant(tmp_path, "[mpc]\n", "[mpc]\nhorizn = 12\n")
    assert main(["certify", str(bad), "--out", str(tmp_path / "o")]) == 2
    line = _one_error_line(capsys)
    assert "mpc.horizn" in line and "no such field" in line
    assert not (tmp_path / "o").exists()  # nothing that looks like a report


def test_negative_value_is_exit_2_with_allowed_range(tmp_path, capsys):
    bad = _variant(tmp_path, "eps_y = 0.5e-3", "eps_y = -0.5e-3")
    assert main(["sets", "build", str(bad), "--out", str(tmp_path / "b")]) == 2
    line = _one_error_line(capsys)
    assert "tolerance.eps_y" in line and "-0.0005" in line and "allowed" in line


def test_path_outside_the_workspace_is_exit_2(tmp_path, capsys):
    bad = _variant(tmp_path, "center = [0.0, 0.0]", "center = [0.0, 1.48]")
    assert main(["simulate", str(bad), "--controller", "independent"]) == 2
    line = _one_error_line(capsys)
    assert "path.segments" in line and "inside" in line


def test_unknown_scenario_lists_the_shipped_ones(capsys):
    assert main(["sets", "build", "no_such_scenario", "--out", "/tmp/x"]) == 2
    line = _one_error_line(capsys)
    assert "yuan2019_circle" in line


def test_a_machine_bank_range_outside_the_travel_is_exit_2_naming_the_range(capsys):
    assert main(["sets", "build", "--machine", "yuan2019_laser", "--range", "0.6", "0.8"]) == 2
    line = _one_error_line(capsys)
    assert "--range" in line and "[-0.7, 0.7] m" in line


def test_sets_build_takes_either_a_scenario_or_a_machine_not_both(tmp_path, capsys):
    assert main(["sets", "build", "yuan2019_circle", "--machine", "yuan2019_laser"]) == 2
    assert "--machine" in _one_error_line(capsys)
    assert main(["sets", "build", "--out", str(tmp_path / "b")]) == 2
    assert "--machine NAME" in _one_error_line(capsys)
    assert not (tmp_path / "b").exists()


def test_an_unknown_machine_bank_lists_the_shipped_ones(capsys):
    assert main(["sets", "build", "--machine", "no_such_bank"]) == 2
    assert "yuan2019_laser" in _one_error_line(capsys)


def test_sets_build_then_verify_then_corrupted_bank(tmp_path, capsys):
    bank = tmp_path / "bank"
    assert main(["--quiet", "sets", "build", str(CIRCLE7), "--out", str(bank)]) == 0
    out = capsys.readouterr().out
    assert "verified=True" in out
    manifest = json.loads((bank / "manifest.json").read_text())
    files = sorted(p.name for p in bank.glob("*.npz"))
    assert len(files) == 1 + 7  # head + one file per beam segment model
    assert manifest["bank_metadata"]["switching"]["verified"] is True
    # verification from the files alone
    assert main(["sets", "verify", str(bank)]) == 0
    assert "all sets verified" in capsys.readouterr().out
    # a flipped byte in one certificate: refused with exit 2 and a message naming the file
    broken = tmp_path / "broken"
    shutil.copytree(bank, broken)
    f = broken / files[3]
    data = bytearray(f.read_bytes())
    data[len(data) // 2] ^= 0x5A
    f.write_bytes(bytes(data))
    assert main(["sets", "verify", str(broken)]) == 2
    line = _one_error_line(capsys)
    assert files[3] in line and "rebuild" in line


def test_tolerance_below_certifiable_is_exit_2_with_smallest(tmp_path, capsys):
    bad = _variant(tmp_path, "eps_c = 1.5e-3", "eps_c = 1.5e-5")
    bad.write_text(
        bad.read_text().replace("eps_x = 1.0e-3", "eps_x = 1.0e-5").replace(
            "eps_y = 0.5e-3", "eps_y = 0.5e-5"
        )
    )
    code = main(["--quiet", "certify", str(bad), "--out", str(tmp_path / "o"),
                 "--cache", str(tmp_path / "c"), "--no-compare"])
    assert code == 2
    line = _one_error_line(capsys)
    assert "not certifiable" in line and "smallest certifiable nearby" in line
    assert not (tmp_path / "o").exists()
