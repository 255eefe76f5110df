"""The part-program section of a certification report: per contour the feed, the certified
bound, the achieved error, and every corner's deviation beside its allowance
(docs/part_programs.md, "Certifying a part"). Rendering only: the numbers come from
``summary.json``'s ``part`` (:class:`mpc_gantry.workflows.part_certification.PartCertification`).
"""

from __future__ import annotations

import math
from typing import Any

from mpc_gantry.reports.html import escape, fmt_num, ok_cell, table

__all__ = ["part_section"]


def _contour_rows(part: dict[str, Any]) -> list[list[str]]:
    rows = []
    for k, c in enumerate(part["contours"]):
        n_blend = sum(1 for x in c["corners"] if x["action"] == "blend")
        n_stop = len(c["corners"]) - n_blend
        rows.append([
            str(k + 1), escape(c["origin"]),
            f"{fmt_num(c['feed_m_s'] * 6e4, fmt='.5g')} ({fmt_num(c['feed_m_s'], fmt='.4g')})",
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
        ["#", "contour", "feed [mm/min] ([m/s])", "length [mm]", "corners stop / blend",
         "corner deviation [µm]", "certified bound [µm]", "bound vs drawing [µm]",
         "achieved [µm]", "achieved ≤ bound"],
        _contour_rows(part), (2, 3, 5, 6, 7, 8))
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
    return (
        '<h2 id="part">Part program</h2>' + head + feeds
        + "<h3>Contours (the tolerance is judged while the beam is on, against the programmed "
          "path)</h3>" + contours
        + "<h3>Corners (deviation: distance between the reference's corner and the programmed "
          "one)</h3>" + corners
    )
