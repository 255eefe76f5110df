"""What a robustness campaign found: the outcomes of its runs and their aggregate (pass rate,
outcome and cause counts, the distribution of worst error / bound, the broken and failed runs).

The figures are computed here, from the run records alone; :mod:`mpc_gantry.reports.campaign`
only renders them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["CAMPAIGN_SCHEMA_VERSION", "COUNTED", "OUTCOMES", "summarise"]

#: Version of the layout of ``campaign.json``, the run records and ``summary.json``.
CAMPAIGN_SCHEMA_VERSION = 1
#: Outcomes of a run (``record["outcome"]``).
OUTCOMES = ("certified", "held_uncovered", "broke_bound", "outside_envelope", "error")
#: The outcomes counted in the pass rate (a run outside the envelope or in error is not).
COUNTED = ("certified", "held_uncovered", "broke_bound")


def summarise(manifest: dict[str, Any], records: list[dict[str, Any]],
              log: list[str]) -> dict[str, Any]:
    """Pass rate, outcome counts, the distribution of worst error / bound, broken runs.

    Parameters
    ----------
    manifest : dict
        The campaign's manifest (``scenario``, ``machine``, ``settings["runs"]``, ``bound_m``).
    records : list of dict
        The run records (:func:`mpc_gantry.workflows.campaign_run.run_one`).
    log : list of str
        Campaign-level events.

    Returns
    -------
    dict
        The campaign summary (``pass_rate`` is the share of counted runs whose bound held,
        ``certified_rate`` the share the guarantee covered; both None without counted runs).
    """
    counted = [r for r in records if r.get("outcome") in COUNTED]
    held = [r for r in counted if r.get("bound_held")]
    ratios = np.array([r["ratio_to_bound"] for r in counted
                       if r.get("ratio_to_bound") is not None
                       and math.isfinite(r["ratio_to_bound"])])
    counts = {o: sum(1 for r in records if r.get("outcome") == o) for o in OUTCOMES}
    cause_counts: dict[str, int] = {}
    for r in records:
        if r.get("outcome") in ("broke_bound", "held_uncovered", "error"):
            for c in r.get("causes") or {}:
                cause_counts[c] = cause_counts.get(c, 0) + 1

    def pct(q: float) -> float | None:
        return float(np.percentile(ratios, q)) if ratios.size else None

    return {
        "schema_version": CAMPAIGN_SCHEMA_VERSION,
        "scenario": manifest["scenario"],
        "machine": manifest["machine"],
        "runs": manifest["settings"]["runs"],
        "finished": len(records),
        "counted": len(counted),
        "pass_rate": len(held) / len(counted) if counted else None,
        "certified_rate": counts["certified"] / len(counted) if counted else None,
        "outcomes": counts,
        "causes": cause_counts,
        "ratio_to_bound": {"median": pct(50), "p90": pct(90), "p99": pct(99),
                           "max": float(ratios.max()) if ratios.size else None},
        "bound_m": manifest.get("bound_m"),
        "broken_runs": [
            {"index": r["index"], "max_contour_error_m": r.get("max_contour_error_m"),
             "bound_m": r.get("bound_m"), "causes": r.get("causes"),
             "first_violation_step": r.get("first_violation_step")}
            for r in records if r.get("outcome") == "broke_bound"
        ],
        "error_runs": [{"index": r["index"], "error": r.get("error")}
                       for r in records if r.get("outcome") == "error"],
        "log": list(log),
    }
