"""Tests of the certification report (HTML + JSON) on a real, reduced certification.

One real ``certify()`` run (a reduced Yuan circle, tests/data/report_circle_small.toml, private set
cache, with the baselines for the comparison)
is shared by the module; the report is written from it and checked: the JSON against its schema and
against numbers recomputed from the simulation, the HTML in a real headless Chromium (every plot
decoded), the atomic replacement of an older report, and a real FAIL verdict.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from mpc_gantry.errors import InputError
from mpc_gantry.reports import certification as report
from mpc_gantry.reports import certification_plots
from mpc_gantry.workflows.certification import (
    SUMMARY_SCHEMA_VERSION,
    certify,
    judge,
    replace_tolerance,
)
from mpc_gantry.workflows.runs import build_plant
from mpc_gantry.workflows.scenario import load_scenario

DATA = Path(__file__).parent / "data"
SCENARIO = DATA / "report_circle_small.toml"

# the keys every summary.json has (docs/theory.md §9)
REQUIRED_KEYS = {
    "schema_version": None,
    "scenario": None,
    "machine": None,
    "verdict": None,
    "reasons": None,
    "bounds": ("eps_c_m", "eps_x_m", "eps_y_m", "certified_contour_bound_m", "bound_kind"),
    "achieved": ("max_abs_ex_m", "max_abs_ey_m", "max_contour_error_m", "max_abs_theta_rad"),
    "disturbance": ("max_utilisation",),
    "solve_time_s": ("x", "y"),
    "sets": ("count", "all_verified", "switching_verified"),
}


@pytest.fixture(scope="module")
def cert(tmp_path_factory):
    sc = load_scenario(SCENARIO)
    return certify(sc, cache_dir=tmp_path_factory.mktemp("sets"), compare=True)


@pytest.fixture(scope="module")
def written(cert, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "out"
    html_path, json_path = report.write_report(cert, out)
    return out, html_path, json_path


@pytest.fixture(scope="module")
def plots(cert):
    return certification_plots.make_plots(cert)


def _use_cached_plots(mp, cert, plots) -> None:
    """Let ``write_report`` reuse the real plots of ``cert`` rendered once: the file-handling tests
    write the report several times, and what they test does not depend on the drawing."""

    def cached(c):
        assert c is cert
        return plots

    mp.setattr(report, "make_plots", cached)


# ---- summary.json ------------------------------------------------------------------------------


def test_summary_validates_and_has_the_required_keys(cert, written):
    out, html_path, json_path = written
    assert html_path == out / "report.html" and json_path == out / "summary.json"
    d = json.loads(json_path.read_text())
    report.validate_summary(d)
    assert d["schema_version"] == SUMMARY_SCHEMA_VERSION
    for key, sub in REQUIRED_KEYS.items():
        assert key in d, key
        for s in sub or ():
            assert s in d[key], f"{key}.{s}"
    for ax in ("x", "y"):
        assert set(d["solve_time_s"][ax]) >= {"median", "p99", "max"}
    assert d["scenario"] == "report_circle_small"
    assert d["machine"] == "yuan2019_laser"


def test_summary_numbers_match_the_run(cert, written):
    """The JSON reports what the simulation logged, recomputed here from the raw arrays."""
    d = json.loads(written[2].read_text())
    res = cert.result
    a = d["achieved"]
    assert a["max_abs_ex_m"] == pytest.approx(np.max(np.abs(res.e_x)), rel=1e-12)
    assert a["max_abs_ey_m"] == pytest.approx(np.max(np.abs(res.e_y)), rel=1e-12)
    assert a["max_contour_error_m"] == pytest.approx(np.max(res.contour), rel=1e-12)
    assert a["max_abs_theta_rad"] == pytest.approx(np.max(np.abs(res.q[:, 2])), rel=1e-12)
    # the exact contour error never exceeds the distance to the reference point
    dist_ref = np.hypot(res.e_x, res.e_y)
    assert np.all(res.contour <= dist_ref + 1e-12)
    ux, uy = np.max(res.log["util_x"]), np.max(res.log["util_y"])
    assert d["disturbance"]["max_utilisation"] == pytest.approx(max(ux, uy), rel=1e-12)
    ts = np.asarray(res.log["solve_time_x"], float)
    assert d["solve_time_s"]["x"]["median"] == pytest.approx(np.median(ts), rel=1e-12)
    b = d["bounds"]
    assert b["euclidean_bound_m"] == pytest.approx(
        math.hypot(b["certified_ex_m"], b["certified_ey_m"]), rel=1e-12)
    assert b["lemma1_bound_m"] == pytest.approx(b["certified_ex_m"] + b["certified_ey_m"],
                                                rel=1e-12)
    assert b["euclidean_bound_m"] <= b["lemma1_bound_m"]


def test_verdict_consistent_with_reasons(cert, written):
    d = json.loads(written[2].read_text())
    plant = build_plant(cert.scenario, cert.machine)  # the plant certify simulated
    verdict, reasons = judge(cert.pair, cert.result, cert.scenario, cert.bound, cert.machine,
                             plant_machine=plant.machine, plant_options=plant.options)
    assert d["verdict"] == verdict
    assert d["reasons"] == reasons
    if d["verdict"] == "PASS":
        a, b = d["achieved"], d["bounds"]
        assert a["max_contour_error_m"] <= b["certified_contour_bound_m"] <= b["eps_c_m"]
        assert a["max_abs_ex_m"] <= b["certified_ex_m"] and a["max_abs_ey_m"] <= b["certified_ey_m"]
        assert a["max_abs_theta_rad"] <= b["certified_theta_rad"]
        assert d["sets"]["all_verified"] and d["sets"]["switching_verified"]
        assert d["disturbance"]["max_utilisation"] <= 1.0
        assert not any("EXCEEDS" in r or "NOT" in r for r in d["reasons"])


def _mutated(d: dict, path: tuple, value) -> dict:
    m = copy.deepcopy(d)
    node = m
    for k in path[:-1]:
        node = node[k]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return m


@pytest.mark.parametrize(
    ("path", "value", "needle"),
    [
        (("bounds", "eps_c_m"), KeyError, "bounds"),
        (("verdict",), "MAYBE", "verdict"),
        (("reasons",), [], "reasons"),
        (("sets", "count"), 2.5, "sets.count"),
        (("achieved", "max_contour_error_m"), "0.1 mm", "achieved.max_contour_error_m"),
        (("solve_time_s", "y"), KeyError, "solve_time_s"),
        (("schema_version",), 99, "schema_version"),
    ],
)
def test_schema_rejects_bad_summaries(written, path, value, needle):
    d = json.loads(written[2].read_text())
    with pytest.raises(InputError) as ei:
        report.validate_summary(_mutated(d, path, value))
    assert needle in ei.value.field


@pytest.mark.parametrize(
    ("path", "value"),
    [
        (("sets", "all_verified"), False),
        (("sets", "switching_verified"), False),
        (("disturbance", "max_utilisation"), 1.2),
        (("achieved", "max_abs_ex_m"), None),
    ],
)
def test_schema_rejects_a_pass_without_its_evidence(written, path, value):
    d = json.loads(written[2].read_text())
    d = _mutated(d, ("verdict",), "PASS")
    d["sets"] |= {"all_verified": True, "switching_verified": True}
    d["disturbance"]["max_utilisation"] = 0.5
    report.validate_summary(d)  # the base is a legal PASS
    with pytest.raises(InputError):
        report.validate_summary(_mutated(d, path, value))
    # the same values are legal in a FAIL
    report.validate_summary(_mutated(_mutated(d, ("verdict",), "FAIL"), path, value))


def test_cross_field_rules(written):
    d = _mutated(json.loads(written[2].read_text()), ("verdict",), "PASS")
    bound = d["bounds"]["certified_contour_bound_m"]
    with pytest.raises(InputError, match="max_contour_error_m"):
        report.validate_summary(_mutated(d, ("achieved", "max_contour_error_m"), 1.01 * bound))
    lemma1 = d["bounds"]["lemma1_bound_m"]
    with pytest.raises(InputError, match="certified_contour_bound_m"):
        report.validate_summary(_mutated(d, ("bounds", "certified_contour_bound_m"),
                                         1.01 * lemma1))
    # a tighter (e.g. path-specific) certified bound is legal
    report.validate_summary(_mutated(d, ("bounds", "certified_contour_bound_m"), 0.9 * bound))


# ---- HTML ---------------------------------------------------------------------------------------


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)


def _parse(html_text: str) -> _Collect:
    p = _Collect()
    p.feed(html_text)
    return p


EXPECTED_PLOTS = {"path", "ballbar", "errors", "theta", "inputs", "utilisation", "solve_time",
                  "set_head", "set_beam", "comparison"}


def test_html_is_self_contained(written):
    text = written[1].read_text()
    p = _parse(text)
    for tag, attrs in p.tags:
        for k in ("src", "href"):
            v = attrs.get(k)
            if v is not None:
                assert v.startswith("data:") or v.startswith("#"), (tag, k, v[:60])
        if tag == "link":
            pytest.fail("external stylesheet or font link")
        if tag == "script":
            assert "src" not in attrs
    imgs = [a for t, a in p.tags if t == "img"]
    assert all(a["src"].startswith("data:image/png;base64,") for a in imgs)
    ids = {a["data-plot"] for a in imgs}
    assert EXPECTED_PLOTS <= ids
    assert len(ids) == len(imgs)  # unique ids
    assert "@import" not in text and "url(" not in text.split("<body")[0]


def test_html_states_the_certificate(cert, written):
    text = written[1].read_text()
    plain = " ".join(_parse(text).text)
    # the verdict comes first, before any other section
    m = re.search(r'id="verdict" data-verdict="(PASS|FAIL)"', text)
    assert m and m.group(1) == cert.verdict
    assert text.index('id="verdict"') < text.index('id="cut"')
    for r in cert.reasons:
        assert r in plain
    b = cert.pair.bounds
    for v in (b.lemma1, b.euclidean, cert.bound):
        assert f"{v * 1e3:.4g}" in plain
    assert cert.bound_kind in plain
    for term in cert.pair.allocation.terms["x"]:
        assert term in plain
    for check in cert.pair.consistency.checks:
        assert check in plain
    assert str(cert.pair.head.n_facets) in plain and str(cert.pair.beam.n_facets) in plain
    paper = cert.scenario.paper_result["max_contour_error_m"]
    assert f"{paper * 1e3:.4g}" in plain


def _chromium() -> str:
    exe = shutil.which("chromium")
    if exe is None:
        pytest.fail("chromium not found on PATH: the report's browser test needs Debian's "
                    "`chromium` (`.ci/run` installs it: apt-get install chromium)")
    return exe


def _chromium_run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, HOME=str(cwd))  # chromium writes its profile under HOME
    return subprocess.run(
        [_chromium(), "--headless", "--disable-gpu", "--no-sandbox", "--disable-dev-shm-usage",
         "--no-first-run",
         "--disable-extensions", f"--user-data-dir={cwd / 'profile'}", *args],
        capture_output=True, text=True, timeout=600, cwd=cwd, env=env, check=False,
    )


def test_every_plot_renders_in_chromium(written, tmp_path):
    html_path = written[1]
    n_img = _parse(html_path.read_text()).tags
    n_img = sum(1 for t, a in n_img if t == "img" and "data-plot" in a)
    r = _chromium_run(["--dump-dom", html_path.as_uri()], tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    m_tot = re.search(r'<body[^>]*data-plots-total="(\d+)"', r.stdout)
    m_ok = re.search(r'<body[^>]*data-plots-loaded="(\d+)"', r.stdout)
    assert m_tot and m_ok, "the on-load script did not run: " + r.stdout[:300]
    assert int(m_tot.group(1)) == n_img >= len(EXPECTED_PLOTS)
    assert int(m_ok.group(1)) == n_img
    shot = tmp_path / "report.png"
    r = _chromium_run([f"--screenshot={shot}", "--window-size=1200,2400", html_path.as_uri()],
                      tmp_path)
    assert r.returncode == 0 and shot.stat().st_size > 10_000
    keep = os.environ.get("MPC_GANTRY_REPORT_SCREENSHOT")
    if keep:  # for a person to look at the layout
        shutil.copy(shot, keep)


def test_broken_plot_is_detected_by_the_browser_check(written, tmp_path):
    """The browser check can fail: a corrupted image is counted as not rendered."""
    text = written[1].read_text()
    bad = re.sub(r'(data-plot="theta"[^>]*src="data:image/png;base64,)[A-Za-z0-9+/=]{200}',
                 r"\1AAAA", text, count=1)
    assert bad != text
    f = tmp_path / "bad.html"
    f.write_text(bad)
    r = _chromium_run(["--dump-dom", f.as_uri()], tmp_path)
    tot = int(re.search(r'data-plots-total="(\d+)"', r.stdout).group(1))
    ok = int(re.search(r'data-plots-loaded="(\d+)"', r.stdout).group(1))
    assert ok == tot - 1


# ---- atomic writing ----------------------------------------------------------------------------


def _snapshot(d: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


def test_failed_write_leaves_previous_report_untouched(cert, plots, tmp_path, monkeypatch):
    out = tmp_path / "out"
    with monkeypatch.context() as mp:
        _use_cached_plots(mp, cert, plots)
        report.write_report(cert, out)
    before = _snapshot(out)
    siblings = sorted(p.name for p in tmp_path.iterdir())

    def boom(c):
        raise RuntimeError("plot failed")

    monkeypatch.setattr(certification_plots, "_plot_theta", boom)
    with pytest.raises(RuntimeError, match="plot failed"):
        report.write_report(cert, out)
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == siblings  # no temp dirs left


def test_failure_after_files_are_written_leaves_no_trace(cert, plots, tmp_path, monkeypatch):
    """A failure at the last step (moving the new report in) restores the old one."""
    _use_cached_plots(monkeypatch, cert, plots)
    out = tmp_path / "out"
    report.write_report(cert, out)
    before = _snapshot(out)
    real_replace = os.replace
    calls = []

    def failing_replace(src, dst):
        calls.append((Path(src).name, Path(dst).name))
        if Path(dst) == out and ".tmp-" in Path(src).name:
            raise OSError("disk full")
        return real_replace(src, dst)

    monkeypatch.setattr(report.os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        report.write_report(cert, out)
    assert len(calls) == 3  # old moved aside, new refused, old moved back
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_rewrite_replaces_the_report_as_a_whole(cert, plots, tmp_path, monkeypatch):
    _use_cached_plots(monkeypatch, cert, plots)
    out = tmp_path / "deep" / "out"
    report.write_report(cert, out)
    first = _snapshot(out)
    (out / "summary.json").write_text("{}")  # an older, different report
    report.write_report(cert, out)
    assert sorted(p.name for p in out.iterdir()) == ["report.html", "summary.json"]
    assert _snapshot(out) == first
    report.validate_summary(json.loads((out / "summary.json").read_text()))
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]


def test_refuses_a_directory_with_other_files(cert, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(InputError) as ei:
        report.write_report(cert, out)
    assert ei.value.field == "out_dir" and "notes.txt" in str(ei.value)
    assert (out / "notes.txt").read_text() == "mine"
    f = tmp_path / "afile"
    f.write_text("x")
    with pytest.raises(InputError):
        report.write_report(cert, f)


# ---- a real FAIL --------------------------------------------------------------------------------


def test_fail_verdict_is_written_unmistakably(cert, tmp_path):
    """The same verified sets and run, judged against a tolerance below the certified bound."""
    tight = replace_tolerance(cert.scenario, 0.9 * cert.bound)
    verdict, reasons = judge(cert.pair, cert.result, tight, cert.bound)
    assert verdict == "FAIL"
    assert any("> eps_c" in r for r in reasons)
    failed = dataclasses.replace(cert, scenario=tight, verdict=verdict, reasons=reasons)
    failed.runs = getattr(cert, "runs", {})
    html_path, json_path = report.write_report(failed, tmp_path / "out")
    d = json.loads(json_path.read_text())
    report.validate_summary(d)
    assert d["verdict"] == "FAIL" and d["reasons"] == reasons
    text = html_path.read_text()
    assert "<title>FAIL" in text and "NOT CERTIFIED" in text[: text.index('id="verdict"')]
    assert 'class="verdict fail"' in text and 'class="verdict pass"' not in text
    top = text[: text.index('id="cut"')]
    assert "NOT certified" in top
    for r in reasons:
        assert r.replace(">", "&gt;") in top


# ---- computation helpers against independent references -----------------------------------------


def test_support_points_of_a_cube_projection():
    """A unit cube rotated in 3-D projects onto a known hexagon; the support points must be its
    vertices (checked against the projected cube vertices)."""
    from itertools import product

    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    A = np.vstack([Q.T, -Q.T])  # cube {Q' z in [-1, 1]^3}
    b = np.ones(6)
    M = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    pts = certification_plots.support_points(A, b, M, n_dir=180)
    verts = np.array([M @ Q @ np.array(s) for s in product((-1, 1), repeat=3)])
    hull = verts[ConvexHull(verts).vertices]
    for p in pts:  # every support point is a hull vertex
        assert np.min(np.linalg.norm(hull - p, axis=1)) < 1e-7
    for v in hull:  # every hull vertex is found
        assert np.min(np.linalg.norm(pts - v, axis=1)) < 1e-7


def test_signed_deviation_on_a_circle():
    from mpc_gantry.motion.paths import Arc
    from mpc_gantry.motion.paths import ToolPath as GPath

    rho = 0.05
    path = GPath([Arc((0.0, 0.0), rho, 0.0, 2 * np.pi)])
    phi = np.linspace(0.1, 6.0, 4500)  # more than one chunk of the foot search
    dr = 1e-4 * np.sin(3 * phi)  # known radial offsets
    tool = np.column_stack([(rho + dr) * np.cos(phi), (rho + dr) * np.sin(phi)])
    s_ref = rho * phi + 2e-4  # reference slightly ahead of the foot point
    foot, dev, nrm = certification_plots.signed_deviation(path, tool, s_ref)
    # counter-clockwise travel: the left normal points inwards, so outward offsets are negative
    np.testing.assert_allclose(dev, -dr, atol=1e-12)
    np.testing.assert_allclose(np.hypot(foot[:, 0], foot[:, 1]), rho, atol=1e-9)
    np.testing.assert_allclose(foot, tool - dev[:, None] * nrm, atol=1e-8)


def test_events_are_listed_and_escaped(cert):
    """The renderer lists a run's events (set exits, recoveries) verbatim and HTML-escaped."""
    res = dataclasses.replace(cert.result, events=["step 3: beam state outside its set",
                                                   "step 4: <x> & y"])
    text = report._section_events(dataclasses.replace(cert, result=res), {})
    assert "Events (2)" in text and "step 3: beam state outside its set" in text
    assert "&lt;x&gt; &amp; y" in text and "<x>" not in text
    assert "None: no recovery" in report._section_events(cert, {}) or cert.result.events


def test_plotted_states_are_the_sets_coordinates(cert):
    """The closed-loop points drawn over the sets are in the sets' own coordinates: every true
    state lies in C ∩ P up to the encoder error of the measured state the controller kept in the
    set (an independent check of the coordinate mapping the plots use)."""
    cp = cert.machine.control_params()
    q_um = cp.encoder_m / 1e-6
    zx, zy = certification_plots.reduced_trajectories(cert)
    # measured minus true: positions round to q (y_N averages two encoders), theta to q / 2L
    delta_x = np.array([q_um / 2, 0.0, 0.0])
    delta_y = np.array([q_um / 2, q_um / (2 * cp.L), 0.0, 0.0, 0.0])
    log = cert.result.log
    for ax, z, delta, key in ((cert.pair.head, zx, delta_x, "in_set_x"),
                              (cert.pair.beam, zy, delta_y, "in_set_y")):
        A, b = certification_plots.axis_polytope(ax)
        slack = np.abs(A) @ delta + 1e-9 * np.maximum(1.0, np.abs(b))
        # the steps at which the controller found the measured state in its set
        inside = np.asarray(log[key], bool)
        assert inside.sum() > 0.9 * inside.size
        viol = z[:-1][inside] @ A.T - b - slack
        assert np.max(viol) <= 0.0, (ax.problem.axis, float(np.max(viol)))
        # and the check is not vacuous: the run uses a real part of the set
        assert np.max(z[:-1] @ A.T - b) > -0.9 * np.max(np.abs(b))


def test_a_diverged_run_still_gets_its_fail_report(cert, tmp_path):
    """Non-finite samples (a run that blew up half-way) must not stop the FAIL report: the JSON
    carries null where a number is undefined, and the plots draw the finite part."""
    r = cert.result
    k0 = len(r.t) // 2

    def blow(a):
        a = np.array(a, float, copy=True)
        a[k0:] = np.nan
        return a

    res = dataclasses.replace(r, q=blow(r.q), qd=blow(r.qd), tool=blow(r.tool), e_x=blow(r.e_x),
                              e_y=blow(r.e_y), contour=blow(r.contour),
                              u_applied=blow(r.u_applied))
    verdict, reasons = judge(cert.pair, res, cert.scenario, cert.bound)
    assert verdict == "FAIL"
    bad = dataclasses.replace(cert, result=res, verdict=verdict, reasons=reasons)
    bad.runs = {"mpc": res}
    html_path, json_path = report.write_report(bad, tmp_path / "out")
    def no_nan(tok):
        raise AssertionError(f"non-JSON literal {tok} in summary.json")

    d = json.loads(json_path.read_text(), parse_constant=no_nan)
    report.validate_summary(d)
    assert d["verdict"] == "FAIL" and d["achieved"]["max_contour_error_m"] is None
    assert 'data-verdict="FAIL"' in html_path.read_text()


def test_the_first_box_states_the_margin_and_the_scale_no_controller_can_certify(cert, plots,
                                                                               tmp_path,
                                                                               monkeypatch):
    """The margin search's result (its shape as ``robustness_margin`` returns it) reaches the
    first box: lambda* and, when the holding test proved one, the ceiling with its reason."""
    monkeypatch.setattr(report, "make_plots", lambda c: plots)  # the same run's real plots
    margin = {"lambda_star": 0.354, "bracket": [0.354, 0.386], "capped": False, "trials": 7,
              "certified": None, "dominant_terms_at_declared_box": {},
              "ceiling": {"lambda": 2.38, "bracket": [2.18, 2.38], "tests": 7,
                          "proof": {"proven": True, "axis": "y", "reason":
                                    "no beam trajectory holds a constant disturbance of W: "
                                    "the contract on d theta_ddot (99%)"}},
              "any_contract": {"lambda": 2.0, "proven": True, "contract": 6.17}}
    with_margin = dataclasses.replace(cert, margin=margin)
    with_margin.runs = getattr(cert, "runs", {})
    html_path, json_path = report.write_report(with_margin, tmp_path / "out")
    d = json.loads(json_path.read_text())
    report.validate_summary(d)
    assert d["robustness_margin"] == pytest.approx(0.354)
    box = html_path.read_text()
    box = box[box.index('id="assumptions"'): box.index('id="cut"')]
    assert "certified for 0.354 &times; the declared uncertainty" in box
    assert "no controller of any kind can certify 2.38 &times; it with this design" in box
    assert "the contract on d theta_ddot (99%)" in box
    assert "nor 2 &times; it with any contract between the axes" in box
