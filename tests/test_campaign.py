"""Robustness campaign: nominal runs keep the bound, mismatch is flagged and attributed, seeds
reproduce, results survive interruption and dead workers, faults get their logged responses, and
a Dask LocalCluster gives the sequential results."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mpc_gantry.cli.campaign import register
from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import load_machine
from mpc_gantry.reports.campaign import write_campaign_report
from mpc_gantry.sets import design_key, get_pair
from mpc_gantry.workflows.campaign import (
    CampaignSettings,
    Fault,
    RunSpec,
    Variation,
    envelope,
    run_campaign,
    sample_runs,
)
from mpc_gantry.workflows.campaign_paths import build_run_path
from mpc_gantry.workflows.campaign_run import perturbed_machine, run_one
from mpc_gantry.workflows.campaign_summary import summarise
from mpc_gantry.workflows.scenario import load_scenario

SCEN = str(Path(__file__).parent / "data" / "yuan2019_circle_7seg.toml")
ALL_PATHS = ("scenario", "circle", "rounded_rect", "figure_eight", "random")
NOMINAL = Variation(paths=("scenario",))


@pytest.fixture(scope="module")
def bank(tmp_path_factory):
    cache = tmp_path_factory.mktemp("sets")
    sc = load_scenario(SCEN)
    m = load_machine(sc.machine)
    pair, _ = get_pair(sc, m, cache)
    bank_dir = str(cache / f"{sc.name}-{design_key(sc, m)[:16]}")
    return {"cache": cache, "sc": sc, "machine": m, "pair": pair, "dir": bank_dir,
            "env": envelope(sc, pair)}


METRICS = ("outcome", "max_contour_error_m", "max_utilisation", "bound_held", "recovery",
           "solver_failures", "left_set_steps", "spec_key")


def _metrics(records):
    return [tuple(r.get(k) for k in METRICS) for r in records]


@pytest.fixture(scope="module")
def noisy_seq(bank, tmp_path_factory):
    """A small noisy campaign run sequentially (reference for reproducibility and Dask)."""
    var = Variation(noise_std_m=(1e-7, 3e-7), paths=("scenario", "circle"))
    st = CampaignSettings(runs=3, seed=11, variation=var)
    out = tmp_path_factory.mktemp("seq")
    return st, run_campaign(SCEN, out, st, cache_dir=bank["cache"])


def test_nominal_laser_cutter_never_breaks_the_bound(bank, tmp_path):
    st = CampaignSettings(runs=5, seed=3, variation=Variation(paths=ALL_PATHS,
                                                              feed_fraction=(0.5, 1.0)))
    res = run_campaign(SCEN, tmp_path, st, cache_dir=bank["cache"], report=write_campaign_report)
    kinds = {r["spec"]["path_kind"] for r in res.records}
    assert len(kinds) >= 3  # the family is actually sampled
    for r in res.records:
        assert r["status"] == "ok", r.get("error")
        assert r["outcome"] == "certified", (r["index"], r["causes"], r["reasons"])
        # independent of the classification: the numbers themselves
        assert r["max_contour_error_m"] <= r["bound_m"]
        assert r["max_utilisation"] <= 1.0
        assert r["recovery"] == 0 and r["left_set_steps"] == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["pass_rate"] == 1.0 and s["outcomes"]["broke_bound"] == 0
    html = (tmp_path / "report.html").read_text()
    assert "What the guarantee covers" in html and "data:image/png;base64," in html


def test_mismatch_beyond_w_is_flagged_and_attributed(bank, tmp_path):
    var = Variation(mass=0.6, force_constant=0.5, paths=("scenario",))
    res = run_campaign(SCEN, tmp_path, CampaignSettings(runs=2, seed=5, variation=var),
                       cache_dir=bank["cache"], report=write_campaign_report)
    s = res.summary()
    for r in res.records:
        assert r["max_utilisation"] > 1.0
        assert r["outcome"] in ("held_uncovered", "broke_bound")
        assert r["causes"]["disturbance outside W"] is not None
        if r["outcome"] == "broke_bound":
            assert r["causes"]["disturbance outside W"] < r["first_violation_step"]
    assert s["certified_rate"] == 0.0
    assert s["causes"]["disturbance outside W"] == 2
    html = (tmp_path / "report.html").read_text()
    assert "disturbance outside W" in html


def test_an_undeclared_delay_is_flagged_and_a_long_one_breaks_the_bound_as_the_logs_say(
    bank, tmp_path
):
    # one sample of delay the sets do not model: the feedforward MPC keeps the bound (it did
    # not before it had the feedforward target), but W is left and the run is not certified
    var = Variation(input_delay_steps=(1, 1), paths=("scenario",))
    one = run_campaign(SCEN, tmp_path / "one", CampaignSettings(runs=1, seed=1, variation=var),
                       cache_dir=bank["cache"]).records[0]
    assert one["outcome"] in ("held_uncovered", "broke_bound")
    assert any("is not the declared delay" in x for x in one["reasons"]), one["reasons"]
    assert one["causes"]["disturbance outside W"] is not None
    # three samples: the loop loses the bound, and W was left before it did
    var = Variation(input_delay_steps=(3, 3), paths=("scenario",))
    res = run_campaign(SCEN, tmp_path, CampaignSettings(runs=1, seed=1, variation=var),
                       cache_dir=bank["cache"], report=write_campaign_report)
    r = res.records[0]
    assert r["outcome"] == "broke_bound"
    assert r["max_contour_error_m"] > r["bound_m"]
    first_w = r["causes"]["disturbance outside W"]
    assert first_w < r["first_violation_step"]  # W was left before the bound broke
    assert min(r["causes"].values()) == first_w  # and that is the earliest evidence
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["pass_rate"] == 0.0 and [b["index"] for b in s["broken_runs"]] == [0]
    assert "Runs that broke the bound" in (tmp_path / "report.html").read_text()


def test_seeds_reproduce_and_differ(bank, noisy_seq):
    st, res = noisy_seq
    sc, m, env = bank["sc"], bank["machine"], bank["env"]
    a = sample_runs(sc, m, st, env)
    assert a == sample_runs(sc, m, st, env)
    b = sample_runs(sc, m, dataclasses.replace(st, seed=12), env)
    assert [x.seed for x in a] != [x.seed for x in b]
    assert len({x.seed for x in a}) == len(a)
    # re-running one spec gives the identical record (noise seeded per run)
    again = run_one(a[1], sc, bank["dir"], env)
    assert _metrics([again]) == _metrics([res.records[1]])


def test_dask_local_cluster_matches_sequential(bank, noisy_seq, tmp_path):
    import dask.distributed  # noqa: F401 - in the dev extra: CI must run this, never skip it
    st, seq = noisy_seq
    par = run_campaign(SCEN, tmp_path, dataclasses.replace(st, jobs=2, backend="dask"),
                       cache_dir=bank["cache"], report=False)
    assert any("dask backend" in x for x in par.log)
    assert _metrics(par.records) == _metrics(seq.records)


def test_resume_skips_finished_and_redoes_damaged(bank, noisy_seq, tmp_path):
    st, seq = noisy_seq
    out = tmp_path / "c"
    shutil.copytree(seq.out_dir, out)
    (out / "runs" / "run_00001.json").unlink()
    (out / "runs" / "run_00002.json").write_text("{ torn")
    res = run_campaign(SCEN, out, st, cache_dir=bank["cache"])
    assert res.reused == 1
    assert any("unreadable" in x for x in res.log)
    assert _metrics(res.records) == _metrics(seq.records)
    # another campaign's settings in the same directory are refused, not mixed
    with pytest.raises(InputError, match="same campaign"):
        run_campaign(SCEN, out, dataclasses.replace(st, seed=99), cache_dir=bank["cache"])


def test_interrupted_process_resumes(bank, tmp_path):
    marker = tmp_path / "died"
    out = tmp_path / "c"
    code = (
        "import sys; from mpc_gantry.workflows.campaign import *\n"
        f"st = CampaignSettings(runs=2, seed=4, variation=Variation(paths=('scenario',)),"
        f" faults={{1: Fault(die_step=50, die_once_marker={str(marker)!r})}})\n"
        f"run_campaign({SCEN!r}, {str(out)!r}, st, cache_dir={str(bank['cache'])!r})\n"
    )
    # the timeout guards against a hang only: the child loads and re-verifies the bank and runs a
    # circle, which takes minutes on a loaded 2-core machine
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=1200)
    assert p.returncode == 86, p.stderr[-2000:]
    assert marker.exists()
    assert [f.name for f in sorted((out / "runs").glob("run_*.json"))] == ["run_00000.json"]
    st = CampaignSettings(runs=2, seed=4, variation=Variation(paths=("scenario",)),
                          faults={1: Fault(die_step=50, die_once_marker=str(marker))})
    res = run_campaign(SCEN, out, st, cache_dir=bank["cache"])
    assert res.reused == 1
    assert [r["status"] for r in res.records] == ["ok", "ok"]


def test_dead_workers_lose_no_results(bank, tmp_path):
    marker = tmp_path / "died"
    faults = {1: Fault(die_step=5, die_once_marker=str(marker)), 2: Fault(die_step=5)}
    st = CampaignSettings(runs=3, seed=6, variation=NOMINAL, jobs=2, faults=faults)
    res = run_campaign(SCEN, tmp_path / "c", st, cache_dir=bank["cache"], report=False)
    assert [r["index"] for r in res.records] == [0, 1, 2]
    assert res.records[0]["outcome"] == "certified"
    assert res.records[1]["outcome"] == "certified"  # re-submitted after its worker died once
    assert res.records[2]["outcome"] == "error"
    assert "worker died" in res.records[2]["causes"]
    assert any("worker died" in x for x in res.log)
    assert len(list((tmp_path / "c" / "runs").glob("run_*.json"))) == 3


def test_fault_responses_are_logged(bank):
    sc, env = bank["sc"], bank["env"]
    base = sample_runs(sc, bank["machine"], CampaignSettings(runs=1, variation=NOMINAL), env)[0]
    spec = dataclasses.replace(base, fault=Fault(solver_fail_steps=(100, 101, 102),
                                                 bad_measurement_steps=(200, 201)))
    r = run_one(spec, sc, bank["dir"], env)
    assert r["status"] == "ok"
    assert r["solver_failures"] >= 1 and r["causes"]["solver failure"] >= 100
    assert r["measurement_faults"] == 2
    assert sum("rejected" in e for e in r["events"]) == 2
    assert r["causes"]["measurement fault"] == 200
    assert r["outcome"] != "certified"  # the feedback was not the encoders': not covered
    kicked = run_one(dataclasses.replace(base, fault=Fault(kick_step=300, kick_mps=0.1)), sc,
                     bank["dir"], env)
    assert kicked["status"] == "ok"
    assert kicked["causes"]["left the set"] >= 300
    assert kicked["outcome"] != "certified"


@pytest.mark.parametrize("name", ["yuan2019_laser", "etel_hgantry"])
def test_measurement_guard_ranges_hold_valid_readings(name):
    from mpc_gantry.machine.plant import GantryPlant, PlantOptions
    from mpc_gantry.workflows.campaign_run import MeasurementGuard, measurement_ranges

    m = load_machine(name)
    cp = m.control_params()
    (x_lo, x_hi), (y_lo, y_hi) = m.travel()
    plant = GantryPlant(m, 1e-3, PlantOptions(quantise=True))
    guard = MeasurementGuard(plant, *measurement_ranges(m), inject={2: "nan", 3: "range"})
    # the tool at the end of both travels: the drive encoders read y_N = y + d
    for x, y in ((x_hi, y_hi), (x_lo, y_lo)):
        plant.reset([x, y + cp.d, 0.0])
        meas = guard.measure()
        assert guard.rejected == 0 and meas.x_m == pytest.approx(x, abs=1e-6)
    held = guard.step([0.0, 0.0, 0.0])  # k = 1: valid
    assert guard.rejected == 0
    for _ in range(2):  # k = 2 (NaN), k = 3 (out of range): both rejected, last valid held
        assert guard.step([0.0, 0.0, 0.0]) is held
    assert guard.rejected == 2 and len(guard.events) == 2
    assert guard.step([0.0, 0.0, 0.0]) is not held and guard.rejected == 2


def test_corrupted_bank(bank, tmp_path):
    sc, env = bank["sc"], bank["env"]
    bad = tmp_path / "bank"
    shutil.copytree(bank["dir"], bad)
    npz = sorted(bad.glob("*.npz"))[0]
    npz.write_bytes(b"not a certificate")
    spec = sample_runs(sc, bank["machine"], CampaignSettings(runs=1, variation=NOMINAL), env)[0]
    r = run_one(spec, sc, str(bad), env)
    assert r["status"] == "error" and "set bank refused" in r["causes"]
    # a stale bank (built for another design) is refused the same way, and says so
    stale = tmp_path / "stale"
    shutil.copytree(bank["dir"], stale)
    man = json.loads((stale / "manifest.json").read_text())
    man["bank_metadata"]["design_key"] = "0" * 64
    (stale / "manifest.json").write_text(json.dumps(man))
    r = run_one(spec, sc, str(stale), env)
    assert r["status"] == "error" and "set bank refused" in r["causes"]
    assert "stale" in r["error"]
    # the campaign itself refuses the corrupted cached bank and rebuilds a verified one
    cache = tmp_path / "cache"
    shutil.copytree(Path(bank["dir"]).parent, cache)
    name = Path(bank["dir"]).name
    (sorted((cache / name).glob("*.npz"))[0]).write_bytes(b"garbage")
    res = run_campaign(SCEN, tmp_path / "c", CampaignSettings(runs=1, variation=NOMINAL),
                       cache_dir=cache, report=False)
    assert res.manifest["bank_origin"].startswith("built (cached bank refused")
    assert res.records[0]["outcome"] == "certified"


def test_outside_envelope_is_not_a_violation(bank):
    sc, env = bank["sc"], bank["env"]
    spec = RunSpec(index=0, seed=1, factors={}, noise_std_m=0.0, quantise=True,
                   input_delay_steps=0, path_kind="rounded_rect",
                   path_params={"width": 0.13, "height": 0.02, "corner_radius": 0.005,
                                "center": [0.0, 0.0]}, feed_mps=0.3)
    lo, hi = build_run_path("rounded_rect", spec.path_params, sc).bounding_box()
    assert lo[0] < env["x_range_m"][0]
    r = run_one(spec, sc, bank["dir"], env)
    assert r["outcome"] == "outside_envelope" and "outside the certified envelope" in r["envelope"]
    s = summarise({"scenario": "s", "machine": "m", "settings": {"runs": 1}}, [r], [])
    assert s["counted"] == 0 and s["outcomes"]["broke_bound"] == 0


def test_perturbed_machine_and_bad_input(bank):
    m = bank["machine"]
    p = perturbed_machine(m, {"M1": 1.5, "k_y": 0.5})
    assert p.params.M1 == pytest.approx(1.5 * m.params.M1)
    assert p.params.k_y == pytest.approx(0.5 * m.params.k_y)
    assert p.params.Me == m.params.Me
    with pytest.raises(InputError, match="factors"):
        perturbed_machine(m, {"nope": 1.0})
    with pytest.raises(InputError, match="variation.mass"):
        Variation(mass=1.5)
    with pytest.raises(InputError, match="variation.paths"):
        Variation(paths=("spiral",))
    with pytest.raises(InputError, match="campaign.backend"):
        CampaignSettings(backend="spark")
    with pytest.raises(InputError, match="campaign.runs"):
        CampaignSettings(runs=0)


def test_missing_backend_is_refused_before_anything_is_written(bank, tmp_path):
    import importlib.util

    out = tmp_path / "c"
    st = CampaignSettings(runs=1, variation=NOMINAL, backend="ray")
    if importlib.util.find_spec("ray") is None:
        with pytest.raises(InputError, match="mpc-gantry\\[ray\\]"):
            run_campaign(SCEN, out, st, cache_dir=bank["cache"])
        assert not out.exists()
    else:  # ray installed (the extra): the same campaign must then run
        assert run_campaign(SCEN, out, st, cache_dir=bank["cache"]).records[0]["status"] == "ok"


def test_cli(bank, tmp_path):
    import argparse

    from mpc_gantry import cli
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    out = tmp_path / "c"
    args = parser.parse_args(["campaign", SCEN, "--runs", "1", "--nominal", "--paths", "scenario",
                              "--out", str(out), "--cache", str(bank["cache"]), "--quiet"])
    assert args.func(args) == 0
    assert (out / "report.html").exists() and (out / "summary.json").exists()
    assert cli.main(["campaign", SCEN, "--runs", "0", "--quiet"]) == 2
    assert cli.main(["campaign", SCEN, "--runs", "1", "--paths", "spiral", "--quiet"]) == 2
    code = cli.main(["campaign", SCEN, "--runs", "1", "--nominal", "--paths", "scenario",
                     "--out", str(tmp_path / "d"), "--cache", str(bank["cache"]), "--quiet"])
    assert code == 0
    np.testing.assert_equal(
        json.loads((tmp_path / "d" / "summary.json").read_text())["outcomes"]["certified"], 1)
