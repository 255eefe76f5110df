"""The part-program section of a certification report: the part drawn with its contours (rapids
dashed) and the achieved error as a colour along the cut, per contour the feed, the certified
bound and the achieved error, every corner's deviation beside its allowance, and the ISO 230-4
metrics of every full circle (docs/part_programs.md, "Certifying a part"). Rendering only: the
numbers come from ``summary.json``'s ``part``
(:class:`mpc_gantry.workflows.part_certification.PartCertification`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mpc_gantry.reports.html import escape, fmt_num, ok_cell, table
from mpc_gantry.reports.plots import Plot, figure_png, new_figure

__all__ = ["part_plots", "part_section"]

UM = 1e-6


def part_plots(pc: Any) -> list[Plot]:
    """The drawing of the part (a list with one :class:`Plot`; empty for a non-part
    certificate).

    Parameters
    ----------
    pc : PartCertification or Certification
        The certificate; only a part's has a drawing.
    """
    ref = getattr(pc, "reference", None)
    if ref is None:
        return []
    from matplotlib.collections import LineCollection

    tool = np.asarray(pc.certification.result.tool)
    errs = ref.contour_errors(tool)
    fig = new_figure(7.5, 5.0)
    ax = fig.add_subplot()
    for i, plan in enumerate(ref.plans):
        path = plan.programmed
        pts = path.point(np.linspace(0.0, path.length, max(50, 20 * len(path.segments))))
        cut = ref.program.moves[i].cut
        ax.plot(pts[:, 0] * 1e3, pts[:, 1] * 1e3, color="0.55" if cut else "0.7",
                lw=0.8, ls="-" if cut else "--", label=None)
    vmax = max((float(e.max()) for e in errs.values() if e.size), default=0.0) / UM
    lc = None
    for i, e in errs.items():
        q = tool[(ref.move == i)] * 1e3
        if q.shape[0] < 2:
            continue
        segs = np.stack([q[:-1], q[1:]], axis=1)
        lc = LineCollection(list(segs), cmap="viridis", linewidths=1.6)
        lc.set_array(0.5 * (e[:-1] + e[1:]) / UM)
        lc.set_clim(0.0, max(vmax, 1e-3))
        ax.add_collection(lc)
    if lc is not None:
        fig.colorbar(lc, ax=ax, label="distance from the programmed contour [µm]")
    ax.plot([], [], color="0.7", ls="--", lw=0.8, label="rapid (beam off)")
    ax.plot([], [], color="0.55", lw=0.8, label="programmed contour")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (head axis) [mm]")
    ax.set_ylabel("y (beam axis) [mm]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    cap = ("The part as programmed (grey; rapids dashed) and the tool point of the run while the "
           "beam was on, coloured by its distance from the programmed contour (the achieved "
           f"error; worst {vmax:.4g} µm).")
    return [Plot(id="part", title="The part and the achieved error along the cut", caption=cap,
                 png=figure_png(fig))]


def _circle_rows(part: dict[str, Any]) -> list[list[str]]:
    rows = []
    for c in part.get("circles", []):
        rows.append([
            f"({fmt_num(c['center_m'][0], 1e3)}, {fmt_num(c['center_m'][1], 1e3)})",
            fmt_num(2e3 * c["radius_m"]), str(c["samples"]),
            fmt_num(c["F_max_m"], 1 / UM), fmt_num(c["F_min_m"], 1 / UM),
            fmt_num(c["G_m"], 1 / UM), fmt_num(c["lsc_center_offset_m"], 1 / UM),
        ])
    return rows


def _contour_rows(part: dict[str, Any]) -> list[list[str]]:
    rows = []
    for k, c in enumerate(part["contours"]):
        n_blend = sum(1 for x in c["corners"] if x["action"] == "blend")
        n_stop = len(c["corners"]) - n_blend
        rows.append([
            str(k + 1), escape(c["origin"]),
            f"{fmt_num(c['feed_m_s'] * 6e4, fmt='.5g')} ({fmt_num(c['feed_m_s'], fmt='.4g')})",
            fmt_num(c.get("max_speed_m_s", math.nan) * 6e4, fmt=".5g"),
            fmt_num(c["length_m"], 1e3), f"{n_stop} / {n_blend}",
            fmt_num(c["corner_deviation_m"], 1e6),
            fmt_num(c["certified_bound_m"], 1e6), fmt_num(c["drawing_bound_m"], 1e6),
            fmt_num(c["achieved_m"], 1e6), ok_cell(c["achieved_m"] <= c["certified_bound_m"]),
        ])
    return rows


def _corner_rows(part: dict[str, Any]) -> list[list[str]]:
    rows = []
    for k, c in enumerate(part["contours"]):
        for x in c["corners"]:
            dev_ok = x["action"] == "stop" or x["deviation_m"] <= x["allowance_m"]
            rows.append([
                str(k + 1),
                f"({fmt_num(x['point_m'][0], 1e3)}, {fmt_num(x['point_m'][1], 1e3)})",
                fmt_num(math.degrees(x["turn_rad"]), fmt=".4g"), escape(x["reason"]),
                fmt_num(x["allowance_m"], 1e6), fmt_num(x["deviation_m"], 1e6), ok_cell(dev_ok),
            ])
    return rows


def part_section(summary: dict[str, Any]) -> str:
    """The HTML section of ``summary["part"]`` ("" for a scenario's own path).

    Parameters
    ----------
    summary : dict
        The certificate's ``summary.json`` data.

    Returns
    -------
    str
    """
    part = summary.get("part")
    if not part:
        return ""
    pol = part["corner_policy"]
    head = table(None, [
        ["program", f"<code>{escape(part['source'])}</code>"],
        ["placed at", f"({fmt_num(part['offset_m'][0], 1e3)}, "
                      f"{fmt_num(part['offset_m'][1], 1e3)}) mm"],
        ["corners", f"{escape(pol['mode'])}"
                    + (f", allowance {fmt_num(pol['tolerance_m'], 1e6)} µm"
                       if pol["mode"] == "blend" else "")
                    + f"; a joint turning more than {fmt_num(pol['angle_rad'])} rad is a corner"],
        ["reader's deviation from the drawing", f"{fmt_num(part['reader_max_deviation_m'], 1e6)}"
                                                " µm"],
        ["beam-on samples judged", str(part["beam_on_samples"])],
    ])
    contours = table(
        ["#", "contour", "feed [mm/min] ([m/s])", "fastest reference [mm/min]", "length [mm]",
         "corners stop / blend", "corner deviation [µm]", "certified bound [µm]",
         "bound vs drawing [µm]", "achieved [µm]", "achieved ≤ bound"],
        _contour_rows(part), (2, 3, 4, 6, 7, 8, 9))
    corners = table(
        ["contour", "corner [mm]", "turn [°]", "action", "allowance [µm]", "deviation [µm]",
         "within"], _corner_rows(part), (2, 4, 5))
    feeds = ""
    if part.get("fastest_feed"):
        rows = [[escape(f["label"]), fmt_num(f["feed_m_s"] * 6e4 if f["feed_m_s"] else None,
                                             fmt=".5g"),
                 fmt_num(f["above_feed_m_s"] * 6e4 if f["above_feed_m_s"] else None, fmt=".5g"),
                 escape(f["limited_by"]), str(len(f["trials"]))]
                for f in part["fastest_feed"]]
        feeds = ("<h3 id=\"fastest-feed\">Fastest certified feed (each trial designs its set "
                 "bank for its feed and certifies the part; the answer passed, the trial 10 % "
                 "above failed unless the speed limit was reached)</h3>"
                 + table(["", "fastest certified [mm/min]", "failed above [mm/min]",
                          "limited by", "trials"], rows, (1, 2, 4)))
    circles = ""
    if part.get("circles"):
        circles = (
            "<h3 id=\"circles\">Circles: ISO 230-4 metrics</h3><p class='key'>Radial "
            "deviation F: largest and smallest r − R of the traced points, r measured from the "
            "nominal centre. Circular deviation G: max r − min r, r measured from the centre of "
            "the least-squares circle of the traced points (Kasa's fit). Hysteresis H is not "
            "given: each circle is cut in one direction.</p>"
            + table(["centre [mm]", "diameter [mm]", "samples", "F max [µm]", "F min [µm]",
                     "G [µm]", "LSC centre offset [µm]"], _circle_rows(part),
                    (1, 2, 3, 4, 5, 6)))
    return (
        '<h2 id="part">Part program</h2>' + head + feeds + circles
        + "<h3>Contours (the tolerance is judged while the beam is on, against the programmed "
          "path)</h3>" + contours
        + "<h3>Corners (deviation: distance between the reference's corner and the programmed "
          "one)</h3>" + corners
    )
