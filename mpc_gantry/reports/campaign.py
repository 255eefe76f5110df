"""Campaign report: ``summary.json`` and a self-contained ``report.html`` (base64 PNG plots).

Computation lives in :mod:`mpc_gantry.workflows.campaign`
(:func:`~mpc_gantry.workflows.campaign.summarise`); this module only renders. Both files are
written atomically, each on its own (:func:`mpc_gantry.fileio.write_atomic`: temp file in the same
directory, fsync, ``os.replace``); a campaign directory also holds the run logs, so it is not
replaced as a whole.

Public API: :data:`COVERAGE`, :func:`render_campaign_html`, :func:`write_campaign_report`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mpc_gantry.fileio import write_atomic, write_json_atomic
from mpc_gantry.reports.html import escape, fmt_num, page, table
from mpc_gantry.reports.plots import figure_png, new_figure, png_data_uri

if TYPE_CHECKING:
    from mpc_gantry.workflows.campaign import CampaignResult

__all__ = ["COVERAGE", "render_campaign_html", "write_campaign_report"]

#: What the campaign's guarantee covers, stated in the report and in ``summary.json``.
COVERAGE = (
    "The guarantee covers a run when (a) its path lies inside the certified envelope (the "
    "scenario's per-axis feed limits, which every generated trajectory obeys by construction, and "
    "the head operating range of the beam sets), (b) the realised one-step disturbance of both "
    "axes stayed inside the sets W the invariant sets were computed for (utilisation <= 1 at "
    "every step), and (c) the feedback was the encoders' (no rejected measurement). It then "
    "states that the states stay in their sets and the contour error stays within the certified "
    "bound. It does not cover runs with a disturbance outside W (plant mismatch, delay or noise "
    "beyond the budget), runs outside the envelope (reported, not counted), or faults the MPC "
    "answers with a fallback or the recovery law; for those the report shows what happened. "
    "A Monte-Carlo pass rate is evidence about the sampled variations, not a proof for others."
)

_CSS = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;padding:3px 7px}
td.num{text-align:right;font-family:monospace}.ok{color:#070}.bad{color:#b00;font-weight:bold}
.box{border:2px solid #888;padding:.6em 1em;margin:1em 0}img{max-width:100%}"""


def _counted(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in records if r.get("outcome") in ("certified", "held_uncovered",
                                                       "broke_bound")]


def _plot_ratio(records: list[dict[str, Any]]) -> bytes | None:
    rs = [r for r in _counted(records) if r.get("ratio_to_bound") is not None
          and math.isfinite(r["ratio_to_bound"])]
    if not rs:
        return None
    fig = new_figure(7.5, 3.4)
    ax = fig.add_subplot(1, 2, 1)
    from matplotlib.ticker import MaxNLocator

    ratio = np.array([r["ratio_to_bound"] for r in rs])
    nb = min(30, max(5, len(ratio) // 2))
    if ratio.max() > 10 and ratio.min() > 0 and ratio.max() > 1.01 * ratio.min():
        # broken runs can be orders of magnitude over the bound: log bins keep both visible
        ax.hist(ratio, bins=np.geomspace(ratio.min(), ratio.max(), nb + 1).tolist(),
                color="#4878a8")
        ax.set_xscale("log")
    else:
        ax.hist(ratio, bins=nb, color="#4878a8")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.axvline(1.0, color="#b00", ls="--", label="certified bound")
    ax.set_xlabel("worst contour error / certified bound [-]")
    ax.set_ylabel("runs")
    ax.legend(fontsize=8)
    ax2 = fig.add_subplot(1, 2, 2)
    util = np.array([r.get("max_utilisation") if r.get("max_utilisation") is not None
                     else np.nan for r in rs])
    col = ["#b00" if not r["bound_held"] else "#4878a8" for r in rs]
    ax2.scatter(util, ratio, c=col, s=14)
    ax2.axhline(1.0, color="#b00", ls="--")
    ax2.axvline(1.0, color="#888", ls=":")
    ax2.set_xlabel("worst utilisation of W [-]")
    ax2.set_ylabel("error / bound [-]")
    if np.nanmax(util) > 10:
        ax2.set_xscale("log")
    if ratio.max() > 10 and ratio.min() > 0:
        ax2.set_yscale("log")
    return figure_png(fig)


def render_campaign_html(manifest: dict[str, Any], summary: dict[str, Any],
                         records: list[dict[str, Any]]) -> str:
    """The report page, self-contained.

    Parameters
    ----------
    manifest : dict
        The campaign's ``manifest.json`` (machine, set bank, envelope, settings).
    summary : dict
        :meth:`CampaignResult.summary() <mpc_gantry.workflows.campaign.CampaignResult.summary>`.
    records : list of dict
        One record per run.

    Returns
    -------
    str
    """
    s = summary
    broke = s["outcomes"]["broke_bound"]
    verdict = ("no counted run broke the certified bound" if broke == 0
               else f"{broke} run(s) broke the certified bound")
    rate = s["pass_rate"]
    parts = [f"<h1>Robustness campaign: {escape(s['scenario'])}</h1>",
             f'<div class="box"><b>{escape(verdict)}</b>; pass rate '
             f"{'n/a' if rate is None else f'{rate:.1%}'} of {s['counted']} counted runs "
             f"({s['finished']}/{s['runs']} finished). Certified bound of the scenario path "
             f"{fmt_num(manifest.get('bound_m'), 1e3)} mm.</div>"]
    env = manifest["envelope"]
    parts.append("<h2>Setup</h2>" + table(None, [
        ["machine (nominal, sets)", escape(manifest["machine"])],
        ["design key", escape(manifest["design_key"][:16])],
        ["set bank", escape(manifest["bank_origin"])],
        ["head range of the beam sets [m]", escape(env["x_range_m"])],
        ["feed limits v_max [m/s], a_max [m/s^2]",
         escape(f"{env['v_max_mps']}, {env['a_max_mps2']}")],
        ["W head [m/s^2]", escape(manifest["w_head_m_s2"])],
        ["W beam [N, N m]", escape(manifest["w_beam_N_Nm"])],
        ["variation", escape(manifest["settings"]["variation"])],
        ["root seed", escape(manifest["settings"]["seed"])],
    ]))
    parts.append("<h2>Outcomes</h2>" + table(
        ["outcome", "runs"], [[escape(k), str(v)] for k, v in s["outcomes"].items()], (1,)))
    if s["causes"]:
        parts.append("<h3>Causes the logs show (uncovered, broken and error runs)</h3>" + table(
            ["cause", "runs"], [[escape(k), str(v)] for k, v in s["causes"].items()], (1,)))
    rb = s["ratio_to_bound"]
    parts.append("<h2>Worst contour error against the bound</h2>" + table(
        ["median", "p90", "p99", "max"],
        [[fmt_num(rb[k]) for k in ("median", "p90", "p99", "max")]],
        (0, 1, 2, 3)))
    png = _plot_ratio(records)
    if png:
        parts.append(f'<img alt="error/bound distribution" src="{png_data_uri(png)}">')
    if s["broken_runs"]:
        parts.append("<h2>Runs that broke the bound</h2>" + table(
            ["run", "worst error [mm]", "bound [mm]", "first step over", "causes (first step)"],
            [[str(b["index"]), fmt_num(b["max_contour_error_m"], 1e3), fmt_num(b["bound_m"], 1e3),
              escape(b["first_violation_step"]), escape(b["causes"])] for b in s["broken_runs"]],
            (0, 1, 2, 3)))
    rows = []
    for r in records:
        sp = r.get("spec", {})
        rows.append([str(r["index"]), escape(r.get("outcome")), escape(sp.get("path_kind")),
                     fmt_num(sp.get("feed_mps")), fmt_num(r.get("max_contour_error_m"), 1e3),
                     fmt_num(r.get("bound_m"), 1e3), fmt_num(r.get("max_utilisation")),
                     str(r.get("recovery", "")), str(r.get("solver_failures", "")),
                     str(r.get("measurement_faults", "")),
                     escape(r.get("error") or r.get("envelope", ""))])
    parts.append("<h2>All runs</h2>" + table(
        ["run", "outcome", "path", "feed [m/s]", "worst [mm]", "bound [mm]", "max util W",
         "recovery", "solver fail", "meas. faults", "note"], rows, (0, 3, 4, 5, 6, 7, 8, 9)))
    if s["log"]:
        parts.append("<h2>Campaign log</h2><ul>"
                     + "".join(f"<li>{escape(x)}</li>" for x in s["log"]) + "</ul>")
    parts.append(f"<h2>What the guarantee covers</h2><p>{escape(COVERAGE)}</p>")
    return page(f"campaign {s['scenario']}", "\n".join(parts), _CSS)


def write_campaign_report(res: CampaignResult) -> tuple[Path, Path]:
    """Write ``summary.json`` and ``report.html`` of a campaign into its directory.

    Parameters
    ----------
    res : CampaignResult
        A finished :func:`mpc_gantry.workflows.campaign.run_campaign`; ``res.out_dir`` is created
        if missing.

    Returns
    -------
    html_path, json_path : Path
    """
    out = Path(res.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = res.summary()
    summary["coverage"] = COVERAGE
    js = write_json_atomic(out / "summary.json", summary, indent=1, sort_keys=False)
    html_path = write_atomic(out / "report.html",
                             render_campaign_html(res.manifest, summary, res.records))
    return html_path, js
