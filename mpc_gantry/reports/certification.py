"""The certification report: a self-contained HTML certificate and its JSON summary.

:func:`write_report` turns a :class:`mpc_gantry.workflows.certification.Certification` into
``report.html`` (what a machine builder hands to a customer: machine, cut, tolerances, the
certified bound and the evidence behind it, the achieved errors, the plots) and ``summary.json``
(the dict of ``cert.summary()``, the machine-readable part that CI pipelines script against; its
schema is ``mpc_gantry/schemas/summary.schema.json``, checked by :func:`validate_summary`; the
format is that of docs/theory.md §9).

Both files are written atomically as a pair: they are built in a temporary directory next to the
output directory and moved into place only when both are complete, so a crash or an error never
leaves a report that looks valid (a previous report in ``out_dir`` is replaced as a whole, or
left untouched when writing fails).

The HTML opens offline: CSS inline, plots as base64 PNG, no external script or font. One tiny
inline script marks ``<body>`` with the number of plots the browser decoded (``data-plots-loaded``)
so that a headless browser can check that every plot rendered.

This module renders the page section by section (``_section_*``); the plots and the
computations behind them are in :mod:`mpc_gantry.reports.certification_plots`, the HTML and
figure helpers shared with the other reports in :mod:`mpc_gantry.reports.html` and
:mod:`mpc_gantry.reports.plots`.

Public API: :func:`write_report`, :func:`validate_summary`, :func:`load_schema`,
:func:`render_html`.
"""

from __future__ import annotations

import json
import math
import os
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from mpc_gantry.errors import InputError
from mpc_gantry.fileio import jsonable, replace_dir_atomic
from mpc_gantry.reports.certification_plots import make_plots
from mpc_gantry.reports.html import escape, fmt_num, ok_cell, page, table
from mpc_gantry.reports.outdir import check_out_dir
from mpc_gantry.reports.part import part_plots, part_section
from mpc_gantry.reports.plots import Plot, figure_html

if TYPE_CHECKING:
    from mpc_gantry.motion.paths import ToolPath

__all__ = ["REPORT_FILES", "SCHEMA_FILE", "load_schema", "render_html", "validate_summary",
           "write_report"]

#: The files of a report directory (nothing else may be in it: it is replaced as a whole).
REPORT_FILES = ("report.html", "summary.json")
#: The schema of ``summary.json``, a resource of :mod:`mpc_gantry.schemas`.
SCHEMA_FILE = "summary.schema.json"


# ---- summary.json and its schema ---------------------------------------------------------------


def load_schema() -> dict[str, Any]:
    """The JSON schema (draft 2020-12) of ``summary.json``.

    Returns
    -------
    dict
        The parsed ``mpc_gantry/schemas/summary.schema.json``.
    """
    text = resources.files("mpc_gantry.schemas").joinpath(SCHEMA_FILE).read_text("utf-8")
    return cast("dict[str, Any]", json.loads(text))


def validate_summary(d: dict[str, Any]) -> None:
    """Check a summary dict against the schema and the cross-field rules a schema cannot state.

    The cross-field rules: the certified bound is at most the Lemma-1 bound (when present); a
    PASS has the achieved contour error within the certified bound and the certified bound
    within ``eps_c``.

    Parameters
    ----------
    d : dict
        The parsed ``summary.json``.

    Raises
    ------
    InputError
        Naming the offending key path, its value and what the schema allows.
    """
    import jsonschema

    schema = load_schema()
    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(d), key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        where = ".".join(str(p) for p in e.absolute_path) or "(top level)"
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise InputError(f"summary.{where}", e.instance, f"{e.message}{more}")
    b, a = d["bounds"], d["achieved"]
    bound = b["certified_contour_bound_m"]
    # Lemma 1 is the loosest bound the toolbox states; the Euclidean and any path-specific bound
    # are tighter, so a certified bound above it is an error in the summary
    lemma1 = b.get("lemma1_bound_m")
    if lemma1 is not None and bound > lemma1 * (1 + 1e-12):
        raise InputError("summary.bounds.certified_contour_bound_m", bound,
                         f"<= the Lemma-1 bound lemma1_bound_m = {lemma1}")
    if d["verdict"] == "PASS":
        if bound > b["eps_c_m"]:
            raise InputError("summary.bounds.certified_contour_bound_m", bound,
                             f"<= eps_c_m = {b['eps_c_m']} for a PASS")
        if a["max_contour_error_m"] > bound:
            raise InputError("summary.achieved.max_contour_error_m", a["max_contour_error_m"],
                             f"<= the certified bound {bound} for a PASS")


# ---- HTML ---------------------------------------------------------------------------------------

_CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:0 auto;max-width:1100px;
padding:16px 28px 60px;color:#1d232b;line-height:1.45;font-size:14px}
h1{font-size:22px;margin:8px 0 2px}h2{font-size:17px;border-bottom:1px solid #ccd3db;
padding-bottom:3px;margin-top:30px}h3{font-size:14px;margin:16px 0 6px}
.sub{color:#56606b;margin:0 0 12px}
.verdict{border-radius:6px;padding:12px 18px;margin:12px 0 18px;border:2px solid}
.verdict.pass{background:#e9f7ee;border-color:#2e8b57}.verdict.fail{background:#fdecec;
border-color:#c62828}.verdict .word{font-size:26px;font-weight:700;letter-spacing:1px}
.verdict.pass .word{color:#1e6b40}.verdict.fail .word{color:#b71c1c}
.verdict ul{margin:6px 0 0 0;padding-left:20px}.verdict table{background:#fff;font-size:14px}
table{border-collapse:collapse;margin:6px 0 10px;font-size:13px}
th,td{border:1px solid #d5dbe1;padding:3px 8px;text-align:left;vertical-align:top}
th{background:#f1f4f7;font-weight:600}td.num{text-align:right;font-variant-numeric:tabular-nums}
.ok{color:#1e6b40;font-weight:600}.bad{color:#b71c1c;font-weight:700}
.grid{display:flex;flex-wrap:wrap;gap:18px}.grid>div{flex:1 1 420px}
figure{margin:14px 0 22px;page-break-inside:avoid}figure img{max-width:100%;height:auto;
border:1px solid #e3e7eb}figcaption{font-size:12.5px;color:#3e4852;max-width:820px}
.key{font-size:12.5px;color:#56606b}code{font-size:12px;background:#f4f6f8;padding:0 3px}
.events{max-height:220px;overflow:auto;font-family:monospace;font-size:12px;background:#f8f9fa;
border:1px solid #e3e7eb;padding:6px 10px}
@media print{.events{max-height:none}}
"""

# marks <body> once every plot image has decoded, so a headless browser can check the plots
_SCRIPT = """
window.addEventListener('load', function () {
  var imgs = document.querySelectorAll('img[data-plot]');
  var ok = 0;
  imgs.forEach(function (im) { if (im.complete && im.naturalWidth > 0) { ok += 1; } });
  document.body.setAttribute('data-plots-total', String(imgs.length));
  document.body.setAttribute('data-plots-loaded', String(ok));
});
"""


def _path_rows(path: ToolPath) -> list[list[str]]:
    from mpc_gantry.motion.paths import Arc

    rows = []
    for i, s in enumerate(path.segments):
        if isinstance(s, Arc):
            c = np.asarray(s.center) * 1e3
            what = (f"arc, centre ({c[0]:.4g}, {c[1]:.4g}) mm, radius {s.radius * 1e3:.4g} mm, "
                    f"sweep {math.degrees(s.sweep):.4g}°")
        else:
            a, b = np.asarray(s.start) * 1e3, np.asarray(s.end) * 1e3
            what = f"line ({a[0]:.4g}, {a[1]:.4g}) → ({b[0]:.4g}, {b[1]:.4g}) mm"
        rows.append([str(i), escape(what), fmt_num(s.length, 1e3)])
    return rows


def _section_header(cert: Any, s: dict[str, Any]) -> str:
    sc = cert.scenario
    word = s["verdict"]
    cls = "pass" if word == "PASS" else "fail"
    if word == "PASS":
        bnd = s["bounds"]["certified_contour_bound_m"]
        head = (f"The cut is certified to keep the contour error within <b>{fmt_num(bnd, 1e3)} mm"
                f"</b> (tolerance {fmt_num(sc.tolerance.eps_c, 1e3)} mm) for every disturbance in "
                "the sets W below. Every link of the argument was checked:")
    else:
        head = ("<b>This cut is NOT certified.</b> The following links of the argument failed "
                "(any one of them voids the guarantee):")
    reasons = "".join(f"<li>{escape(r)}</li>" for r in s["reasons"])
    b, a = s["bounds"], s["achieved"]
    util = s["disturbance"].get("max_utilisation")
    strip = table(
        ["tolerance eps_c", "certified contour bound", "achieved max contour error",
         "worst use of W"],
        [[f"{fmt_num(b['eps_c_m'], 1e3)} mm", f"{fmt_num(b['certified_contour_bound_m'], 1e3)} mm",
          f"{fmt_num(a['max_contour_error_m'], 1e3)} mm",
          f"{fmt_num(util, 100, '.3g')} %" if util is not None else "n/a"]],
        (0, 1, 2, 3),
    )
    h1 = ("Contour-tolerance certificate" if word == "PASS"
          else "Contour-tolerance check: NOT CERTIFIED")
    return (
        f'<h1>{h1}: {escape(sc.name)}</h1>'
        f'<p class="sub">Machine <b>{escape(cert.machine.name)}</b> · scenario '
        f"<b>{escape(sc.name)}</b>"
        f" · mpc-gantry {escape(s.get('toolbox_version', ''))} · summary schema "
        f"{escape(s['schema_version'])}</p>"
        f'<div class="verdict {cls}" id="verdict" data-verdict="{escape(word)}">'
        f'<div class="word">{escape(word)}</div>{strip}<div>{head}</div><ul>{reasons}</ul>'
        f"{_assumptions_box(s)}</div>"
    )


def _assumptions_box(s: dict[str, Any]) -> str:
    """What the certificate assumes and what it does not cover (first box of the report)."""
    a = s.get("assumptions") or {}
    if not a:
        return ""
    yes = "".join(f"<li>{escape(x)}</li>" for x in a.get("assumes", []))
    no = "".join(f"<li>{escape(x)}</li>" for x in a.get("does_not_cover", []))
    lam = s.get("robustness_margin")
    lam_txt = ("not computed (run <code>mpc-gantry margin</code>)" if lam is None
               else f"certified for {fmt_num(lam, 1.0, '.3g')} &times; the declared uncertainty")
    search = s.get("robustness_margin_search") or {}
    ceiling = search.get("ceiling") or {}
    if lam is not None and ceiling.get("lambda") is not None:
        # docs/theory.md §10.3: a proof that no controller holds the design's constraints there
        proof = ceiling.get("proof") or {}
        top = fmt_num(ceiling["lambda"], 1.0, ".3g")
        lam_txt += (f"; no controller of any kind can certify {top} &times; it with this design"
                    f" ({escape(str(proof.get('reason', '')))})")
    anyc = search.get("any_contract") or {}
    if lam is not None and anyc.get("proven"):
        # ceiling.contract_cover: the same, whatever the contract between the axes
        lam_txt += (f"; nor {fmt_num(anyc['lambda'], 1.0, '.3g')} &times; it with any contract "
                    "between the axes")
    return (f'<div class="assumptions" id="assumptions"><b>This certificate assumes:</b>'
            f"<ul>{yes}</ul><b>It does not cover:</b><ul>{no}</ul>"
            f"<p>Robustness margin: {lam_txt}.</p></div>")


def _section_cut(cert: Any, s: dict[str, Any]) -> str:
    sc, m = cert.scenario, cert.machine
    cp = m.control_params()
    f = sc.feed
    traj = cert.traj
    mrows = [
        ["machine", escape(m.name)],
        ["description", escape(m.description or "")],
        ["head offset d", f"{fmt_num(cp.d, 1e3)} mm"],
        ["half drive distance L", f"{fmt_num(cp.L, 1e3)} mm"],
        ["current limits", f"head {fmt_num(cp.ix_max)} A, drives {fmt_num(cp.iy_max)} A"],
        ["encoder step", f"{fmt_num(cp.encoder_m, 1e6)} µm"],
        ["parameter file", f"<code>{escape(m.source_file)}</code>"],
    ]
    srows = [
        ["scenario", escape(sc.name)],
        ["description", escape(sc.description)],
        ["sampling period Ts", f"{fmt_num(sc.Ts, 1e3)} ms"],
        ["feed limits", f"v ≤ ({fmt_num(f.v_max[0])}, {fmt_num(f.v_max[1])}) m/s, "
                        f"a ≤ ({fmt_num(f.a_max[0])}, {fmt_num(f.a_max[1])}) m/s²"
                        + (f", path speed {fmt_num(f.v_path)} m/s" if f.v_path else "")
                        + (f", jerk time {fmt_num(f.jerk_time, 1e3)} ms" if f.jerk_time else "")],
        ["cut duration", f"{fmt_num(traj.t[-1])} s ({len(traj.t) - 1} samples)"],
        ["MPC", f"horizon {sc.mpc.horizon}, "
                f"Q = ({fmt_num(sc.mpc.Q_x)}, {fmt_num(sc.mpc.Q_y)}) 1/m², "
                f"R = ({fmt_num(sc.mpc.R_x)}, {fmt_num(sc.mpc.R_y)}) 1/A²"],
        ["plant options", escape(", ".join(f"{k} = {v}" for k, v in vars(sc.plant).items()))],
    ]
    return (
        '<h2 id="cut">Machine, scenario and path</h2><div class="grid">'
        f"<div><h3>Machine</h3>{table(None, mrows)}</div>"
        f"<div><h3>Scenario</h3>{table(None, srows)}</div></div>"
        f"<h3>Path ({fmt_num(traj.path.length, 1e3)} mm)</h3>"
        + table(["#", "segment", "length [mm]"], _path_rows(traj.path), (2,))
    )


def _section_bounds(cert: Any, s: dict[str, Any]) -> str:
    b = cert.pair.bounds
    tol = cert.scenario.tolerance
    sb = s["bounds"]
    used = cert.bound_kind
    is_euc = math.isclose(cert.bound, b.euclidean, rel_tol=1e-12)
    is_l1 = not is_euc and math.isclose(cert.bound, b.lemma1, rel_tol=1e-12)
    rows = [
        ["requested: tolerance eps_c", fmt_num(tol.eps_c, 1e3), "", "scenario"],
        ["requested: eps_x, eps_y", f"{fmt_num(tol.eps_x, 1e3)}, {fmt_num(tol.eps_y, 1e3)}", "",
         "scenario (Lemma 1 split)"],
        ["certified |e_x|, |e_y|", f"{fmt_num(b.ex, 1e3)}, {fmt_num(b.ey, 1e3)}", "",
         "extents of the computed sets + budget terms"],
        ["certified |theta|", f"{fmt_num(b.theta, 1e6)} µrad", "", "max |theta| over the beam set"
         " + encoder error"],
        ["Lemma 1: |e_x| + |e_y|", fmt_num(b.lemma1, 1e3), "<b>used</b>" if is_l1 else "",
         "Yuan et al. Lemma 1"],
        ["Euclidean: √(e_x² + e_y²)", fmt_num(b.euclidean, 1e3), "<b>used</b>" if is_euc else "",
         "distance to the reference point bounds the distance to the path"],
    ]
    if not (is_euc or is_l1):
        rows.append([escape(f"path-specific: {used}"), fmt_num(cert.bound, 1e3), "<b>used</b>",
                     "tighter bound for this path"])
    paper = cert.scenario.paper_result or {}
    ach = s["achieved"]
    prow = [
        ["max contour error [mm]", fmt_num(paper.get("max_contour_error_m"), 1e3),
         fmt_num(ach["max_contour_error_m"], 1e3)],
        ["contour bound [mm]", fmt_num(paper.get("bound_m"), 1e3), fmt_num(sb[
            "certified_contour_bound_m"], 1e3)],
        ["theta bound [µrad]", fmt_num(tol.theta_max, 1e6) + " (hand-picked)",
         fmt_num(b.theta, 1e6) + " (certified)"],
    ]
    return (
        '<h2 id="bounds">Tolerances and the certified bound</h2>'
        f"<p>Certified contour bound: <b>{fmt_num(cert.bound, 1e3)} mm</b> ({escape(used)}), "
        "against "
        f"the tolerance {fmt_num(tol.eps_c, 1e3)} mm. Lemma 1 of Yuan et al. would give "
        f"{fmt_num(b.lemma1, 1e3)} mm; the Euclidean bound {fmt_num(b.euclidean, 1e3)} mm is the "
        "tighter sound one (the tool point lies in the certified error box around a point of "
        "the path).</p>"
        + table(["quantity", "value [mm]", "", "from"], rows, (1,))
        + "<h3>The paper's figure beside ours</h3>"
        + table(["", "paper", "this run"], prow, (1, 2))
    )


def _section_budget(cert: Any) -> str:
    al = cert.pair.allocation
    parts = []
    for axis, total, setv, lab in (("x", al.eps_x, al.eps_x_set, "|x^d - x_m| (head set)"),
                                   ("y", al.eps_y, al.eps_y_set,
                                    "|y^d + d - y_N - x theta| (beam set)")):
        rows = [[escape(k), fmt_num(v, 1e6)] for k, v in al.terms.get(axis, {}).items()]
        rows.append([f"<b>left for the set: {escape(lab)}</b>", f"<b>{fmt_num(setv, 1e6)}</b>"])
        parts.append(f"<div><h3>eps_{axis} = {fmt_num(total, 1e6)} µm</h3>"
                     + table(["term", "µm"], rows, (1,)) + "</div>")
    return (
        '<h2 id="budget">Error budget</h2>'
        f"<p>Each tolerance is split into the constraint the invariant set enforces and the "
        f"terms the linear model leaves out (design angle theta_level = "
        f"{fmt_num(al.theta_level, 1e6)} µrad, head range |x_m| ≤ "
        f"{fmt_num(al.x_abs_max, 1e3)} mm).</p>"
        f'<div class="grid">{"".join(parts)}</div>'
    )


def _verification_row(name: str, v: dict[str, Any]) -> list[str]:
    used = v.get("models_in_computation")
    return [
        escape(name),
        ok_cell(bool(v.get("passed"))),
        fmt_num(v.get("worst_margin")),
        escape(v.get("n_lps", "n/a")),
        escape(v.get("n_vertices", "n/a")),
        escape(v.get("worst_model", "n/a")),
        fmt_num(v.get("S_margin")),
        escape(used if used is not None else "all"),
        fmt_num(v.get("wall_time_s"), 1.0, ".3g"),
        escape(v.get("message", "")),
    ]


def _section_sets(cert: Any, s: dict[str, Any]) -> str:
    pair = cert.pair
    rows, vrows = [], []
    for name, ax in (("head (x)", pair.head), ("beam (y)", pair.beam)):
        pb = ax.problem
        rows.append([
            escape(name), str(len(pb.models)), str(pb.models[0].n), str(ax.n_facets),
            escape(ax.algorithm), escape(ax.status), str(ax.iterations),
            escape(" → ".join(str(f) for f in ax.facets)), fmt_num(ax.wall_time_s, 1.0, ".3g"),
        ])
        vrows.append(_verification_row(name, ax.verification))
    set_table = table(
        ["axis", "models", "states", "facets", "algorithm", "status", "iterations",
         "facets per iteration", "time [s]"], rows, (1, 2, 3, 6, 8))
    vtable = table(
        ["axis", "verified", "worst margin", "LPs", "vertices", "worst model", "margin to S",
         "models used to compute", "time [s]", "message"], vrows, (2, 3, 4, 6, 8))
    ext_rows = []
    for name, ax in (("head", pair.head), ("beam", pair.beam)):
        m0 = ax.problem.models[0]
        units = dict(zip(m0.state_names, m0.state_units, strict=True))
        for k, v in ax.extents.items():
            ext_rows.append([name, escape(k), fmt_num(v), escape(units.get(k, ""))])
    g = pair.grid
    sw_ok = ok_cell(s["sets"]["switching_verified"])
    if pair.beam.segments is None:
        sw = (f"One beam set shared by all {g.count} segment models over x_m ∈ "
              f"[{fmt_num(g.lo, 1e3)}, {fmt_num(g.hi, 1e3)}] mm, verified for every model, so "
              f"every switch between adjacent segments ({g.count - 1} pairs) hands over into a "
              f"set that is invariant for the next model: switching verified {sw_ok}.")
    else:
        n_pairs = len(pair.beam.verification.get("pairs", []))
        sw = (f"One beam set per segment ({g.count} over x_m ∈ [{fmt_num(g.lo, 1e3)}, "
              f"{fmt_num(g.hi, 1e3)}] mm; no common set exists), each with the tolerance rows "
              "of its own interval; from every state of a segment's set the successor lies in "
              f"its neighbours' sets, checked for each of the {n_pairs} ordered adjacent pairs "
              f"(theory §7.2): switching verified {sw_ok}.")
    crow = []
    for k, c in pair.consistency.checks.items():
        crow.append([escape(k), fmt_num(c["assumed"]), fmt_num(c["implied"]),
                     escape(c.get("unit", "")), ok_cell(bool(c["ok"]))])
    return (
        '<h2 id="sets">Set bank</h2>'
        f"<p>Origin: {escape(cert.origin)} · design key <code>{escape(pair.key[:16])}</code> · "
        f"{s['sets']['count']} set files. Each set is C ∩ P (reference domain C, plant facets P)"
        " and was checked by the independent verifier (one LP per vertex of the set and vertex "
        "of the known-input box; it shares no code with the algorithms that built the set).</p>"
        + set_table
        + "<h3>Independent verification</h3><p>Worst margin: the smallest slack over all the "
        "verifier's LPs (positive: every vertex has an admissible input that keeps the next "
        "state inside the set for every disturbance in W and every vertex of the known-input "
        "box), in the set's scaled units; margin to S: how far inside the required constraints "
        "the set lies.</p>"
        + vtable
        + f"<h3>Switching</h3><p>{sw}</p>"
        + "<h3>Consistency between the axes</h3><p>What each axis' set assumes about the other"
        " (the margins it was computed for) against what the other axis' computed set and "
        "inputs imply.</p>"
        + table(["assumption", "assumed", "implied", "unit", "holds"], crow, (1, 2))
        + "<h3>Extents of the sets (max |z_i| over C ∩ P)</h3>"
        + table(["set", "coordinate", "max |z_i|", "unit"], ext_rows, (2,))
    )


def _section_disturbance(cert: Any, s: dict[str, Any]) -> str:
    dist = s["disturbance"]
    info_x, info_y = cert.pair.head.problem.info, cert.pair.beam.problem.info
    wy = info_y.get("w_box_N_Nm", [None, None])
    ux, uy = dist.get("max_utilisation_x"), dist.get("max_utilisation_y")
    rows = [
        ["head W_x", f"|F_dx| ≤ {fmt_num(info_x.get('w_head_m_s2'))} m/s²", fmt_num(ux, 100, ".3g"),
         ok_cell(ux is not None and ux <= 1.0)],
        ["beam W_y", f"|F_d1| ≤ {fmt_num(wy[0])} N, |F_d2| ≤ {fmt_num(wy[1])} N·m; contract "
         f"|d theta_ddot| ≤ {fmt_num(info_y.get('theta_ddot_limit_m_s2'))} m/s²",
         fmt_num(uy, 100, ".3g"), ok_cell(uy is not None and uy <= 1.0)],
    ]
    res_rows = []
    for name, ax in (("head", cert.pair.head), ("beam", cert.pair.beam)):
        rs = ax.problem.residuals
        facets = sorted({int(r.W_b.size) for r in rs})
        r0 = rs[0]
        coords = ", ".join(f"{n} [{u}]" for n, u in zip(r0.names, r0.units, strict=True))
        res_rows.append([escape(name), str(len(rs)), escape("/".join(str(f) for f in facets)),
                         escape(coords), escape(", ".join(fmt_num(v) for v in np.ravel(r0.extra)))])
    return (
        '<h2 id="disturbance">Disturbance: W as used and as realised</h2>'
        "<p>The continuous disturbance bounds below are mapped through one sample into "
        "polytopic outer approximations W of the one-step residual of each discrete model, plus "
        "the per-sample terms (encoder quantisation). The realised residual is measured at every "
        "step on the high-fidelity plant; its utilisation is max(W_A r / W_b), above 100 % "
        "outside W.</p>"
        + table(["set", "as used in the set computation", "worst realised [% of W]",
                  "inside W"], rows, (2,))
        + _budget_table(s)
        + "<h3>Residual sets W (discrete, scaled units)</h3>"
        + table(["axis", "models", "facets", "coordinates", "per-sample terms added"],
                 res_rows, (1,))
    )


def _section_achieved(cert: Any, s: dict[str, Any]) -> str:
    a, b = s["achieved"], cert.pair.bounds
    cp = cert.machine.control_params()
    # force-input machines (force constant 1 N per unit) command newtons, not amperes
    force_input = cp.kx == 1.0 and cp.ky == 1.0
    rows = [
        ["|e_x|", fmt_num(a["max_abs_ex_m"], 1e3), fmt_num(b.ex, 1e3), "mm"],
        ["|e_y|", fmt_num(a["max_abs_ey_m"], 1e3), fmt_num(b.ey, 1e3), "mm"],
        ["contour error", fmt_num(a["max_contour_error_m"], 1e3), fmt_num(cert.bound, 1e3), "mm"],
        ["|theta|", fmt_num(a["max_abs_theta_rad"], 1e6), fmt_num(b.theta, 1e6), "µrad"],
        ["|force|" if force_input else "|current|", fmt_num(a.get("max_abs_current_A")),
         fmt_num(max(cp.ix_max, cp.iy_max)), "N (limit)" if force_input else "A (limit)"],
    ]
    st = s["solve_time_s"]
    Ts = cert.scenario.Ts
    log = cert.result.log
    both = (np.asarray(log.get("solve_time_x", []), float)
            + np.asarray(log.get("solve_time_y", []), float))
    trows = []
    for ax in ("x", "y"):
        ts = np.asarray(log.get(f"solve_time_{ax}", []), float)
        trows.append([ax, fmt_num(st[ax]["median"], 1e6, ".1f"), fmt_num(st[ax]["p99"], 1e6, ".1f"),
                      fmt_num(st[ax]["max"], 1e6, ".1f"), str(int(np.sum(ts > Ts)))])
    trows.append(["x + y", fmt_num(np.median(both), 1e6, ".1f") if both.size else "n/a",
                  fmt_num(np.percentile(both, 99), 1e6, ".1f") if both.size else "n/a",
                  fmt_num(np.max(both), 1e6, ".1f") if both.size else "n/a",
                  str(int(np.sum(both > Ts)))])
    sf = s.get("safety_filter", {})
    run = s.get("run", {})
    filt = ""
    if sf:
        filt = (f"<p>Safety filter: {sf.get('corrected_x', 0)} head and "
                f"{sf.get('corrected_y', 0)} beam inputs corrected to the exact step-1 safe set;"
                f" recovery law {sf.get('recovery_x', 0)} + {sf.get('recovery_y', 0)} times; "
                f"states outside their sets: head {run.get('left_set_x', 0)}, beam "
                f"{run.get('left_set_y', 0)} of {sf.get('steps', 0)} steps.</p>")
    return (
        '<h2 id="achieved">Achieved in closed loop (high-fidelity plant)</h2>'
        + table(["worst", "achieved", "certified", "unit"], rows, (1, 2)) + filt
        + f"<h3>Solve time per step [µs] (Ts = {fmt_num(Ts, 1e6, '.0f')} µs)</h3>"
        + "<p class='key'>Measured in the simulation process on the machine that ran it (wall "
        "clock, includes Python overhead and any load from other processes).</p>"
        + table(["axis", "median", "p99", "max", f"steps > Ts (of {both.size})"], trows,
                 (1, 2, 3, 4))
    )


def _section_comparison(cert: Any) -> str:
    comp = cert.comparison or {}
    if not comp:
        return ""
    names = {"mpc": "bounded-error MPC (certified)", "mpc-nosets": "MPC without sets",
             "independent": "independent-axis (P/PI + feedforward)",
             "decoupling": "model-based decoupling (García-Herreros)"}
    rows = []
    for k, r in comp.items():
        rows.append([escape(names.get(k, k)), fmt_num(r.get("max_contour_error_m"), 1e3),
                     fmt_num(r.get("max_abs_ex_m"), 1e3), fmt_num(r.get("max_abs_ey_m"), 1e3),
                     fmt_num(r.get("max_abs_theta_rad"), 1e6), fmt_num(r.get("max_abs_current_A"))])
    return ('<h2 id="comparison">Controllers compared on the same plant and path</h2>'
            + table(["controller", "max contour [mm]", "max |e_x| [mm]", "max |e_y| [mm]",
                      "max |theta| [µrad]", "max |i| [A]"], rows, (1, 2, 3, 4, 5)))


def _section_events(cert: Any, s: dict[str, Any]) -> str:
    ev = list(cert.result.events)
    if not ev:
        return ('<h2 id="events">Events</h2><p>None: no recovery, no solver failure, no set exit,'
                " no disturbance outside W.</p>")
    shown = ev[:500]
    more = f"<p class='key'>… and {len(ev) - len(shown)} more.</p>" if len(ev) > len(shown) else ""
    lines = "<br>".join(escape(x) for x in shown)
    return (f'<h2 id="events">Events ({len(ev)})</h2><div class="events">{lines}</div>{more}')


def _section_plots(plots: list[Plot]) -> str:
    return '<h2 id="plots">Plots</h2>' + "".join(figure_html(p) for p in plots)


def _budget_table(s: dict[str, Any]) -> str:
    """The force budget W was derived from: one row per term, then the totals."""
    rows = s.get("w_budget") or []
    if not rows:
        return ""
    body = [[escape(r["axis"]), escape(r["term"]), fmt_num(r["value"]), escape(r["unit"]),
             escape(r["source"])] for r in rows]
    return ("<h3>Force budget (where W comes from)</h3><p>Every effect the control-oriented "
            "models leave out, bounded over the declared uncertainty, the input limits and the "
            "envelope of the sets' state constraints (docs/theory.md §5); the totals are the "
            "continuous disturbance bounds above. No hand-set margin enters.</p>"
            + table(["channel", "term", "bound", "unit", "from"], body, (2,)))


def render_html(cert: Any, summary: dict[str, Any], plots: list[Plot]) -> str:
    """The report as one self-contained HTML document.

    Parameters
    ----------
    cert : Certification
        The outcome of :func:`mpc_gantry.workflows.certification.certify`.
    summary : dict
        ``cert.summary()`` as plain JSON data (:func:`mpc_gantry.fileio.jsonable`), validated.
    plots : list of Plot
        The rendered figures (:func:`mpc_gantry.reports.certification_plots.make_plots`).

    Returns
    -------
    str
    """
    body = "".join([
        _section_header(cert, summary),
        _section_cut(cert, summary),
        part_section(summary),
        _section_bounds(cert, summary),
        _section_achieved(cert, summary),
        _section_budget(cert),
        _section_sets(cert, summary),
        _section_disturbance(cert, summary),
        _section_comparison(cert),
        _section_events(cert, summary),
        _section_plots(plots),
        "<p class='key'>Machine-readable summary: <code>summary.json</code> (schema "
        "<code>mpc_gantry/schemas/summary.schema.json</code>). How to read this certificate: "
        "<code>docs/certification.md</code>.</p>",
    ])
    title = f"{summary['verdict']}: {cert.scenario.name} on {cert.machine.name}"
    return page(title, body, _CSS, script=_SCRIPT, body_attrs={"data-verdict": summary["verdict"]})


# ---- writing ------------------------------------------------------------------------------------


def write_report(cert: Any, out_dir: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Write ``out_dir/report.html`` and ``out_dir/summary.json`` atomically, as a pair.

    Everything is computed and validated in memory first; both files are then written (and
    fsynced) into a fresh temporary directory beside ``out_dir`` and moved into place by two
    renames: an existing report directory is moved aside, the new one takes its name, and the old
    one is deleted. A failure at any point before that leaves a previous report untouched and
    removes the temporary files; a crash between the two renames leaves no report at ``out_dir``
    at all (never a half-written one, never a mix of old and new). A FAIL verdict is written too.

    Parameters
    ----------
    cert : Certification or PartCertification
        The outcome of :func:`mpc_gantry.workflows.certification.certify` or of
        :func:`mpc_gantry.workflows.part_certification.certify_part` (its ``summary()`` adds
        the part's contours; the rest of the page is its ``certification``'s).
    out_dir : path-like
        Output directory; created (with its parents) if missing. If it exists it may hold only a
        previous report's files, since it is replaced as a whole.

    Returns
    -------
    html_path, json_path : Path

    Raises
    ------
    InputError
        ``out_dir`` is a file or holds other files; or the summary does not satisfy its schema.
    """
    out = Path(out_dir).absolute()
    # the directory is replaced as a whole: refuse to delete anything we did not write
    check_out_dir(out, REPORT_FILES, "report")
    summary = jsonable(cert.summary())
    validate_summary(summary)
    text_json = json.dumps(summary, indent=2, allow_nan=False) + "\n"
    base = getattr(cert, "certification", cert)
    # a part's drawing and ISO 230-4 table replace the path and ballbar plots of a test path
    part = part_plots(cert)
    plots = (make_plots(base, skip=("path", "ballbar")) if part else make_plots(base)) + part
    text_html = render_html(base, summary, plots)

    replace_dir_atomic(
        out,
        {"summary.json": text_json.encode("utf-8"), "report.html": text_html.encode("utf-8")},
    )
    return out / "report.html", out / "summary.json"
