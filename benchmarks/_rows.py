"""What the certification benchmarks report of one certified design (shared by
``bench_real_machine.py`` and ``bench_fractional_delay.py``; not a benchmark itself)."""

from __future__ import annotations

from typing import Any

__all__ = ["certificate_row"]


def certificate_row(name: str, cert: Any, cold_s: float) -> dict[str, Any]:
    """The sets, timings, solve times, bounds and W use of one certification.

    Parameters
    ----------
    name : str
        The design's label in the table.
    cert : Certification
        What :func:`mpc_gantry.workflows.certification.certify` returned.
    cold_s : float
        Its wall time with an empty set cache [s].

    Returns
    -------
    dict
        JSON-ready fields (µs, µm, s).
    """
    s = cert.summary()
    st = s["solve_time_s"]
    return {
        "design": name,
        "verdict": cert.verdict,
        "states": [cert.pair.head.problem.n, cert.pair.beam.problem.n],
        "facets": [cert.pair.head.n_facets, cert.pair.beam.n_facets],
        "set_computation_s": [cert.pair.head.wall_time_s, cert.pair.beam.wall_time_s],
        "certify_cold_s": cold_s,
        "solve_median_us": [st["x"]["median"] * 1e6, st["y"]["median"] * 1e6],
        "solve_p99_us": [st["x"]["p99"] * 1e6, st["y"]["p99"] * 1e6],
        "certified_um": s["bounds"]["certified_contour_bound_m"] * 1e6,
        "achieved_um": s["achieved"]["max_contour_error_m"] * 1e6,
        "w_use": s["disturbance"]["max_utilisation"],
    }
