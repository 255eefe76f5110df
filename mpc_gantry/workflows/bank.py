"""Machine banks: reading a bank design (``scenarios/banks/NAME.toml``) and building its runs.

The design is machine-wide and lives in its own file, not in the machine file (which describes
the machine, and which ``identify`` rewrites) nor in a scenario (which a bank must outlive):
docs/design-decisions.md §11. :func:`build_machine_bank` is what ``mpc-gantry sets build
--machine NAME [--range LO HI]`` runs.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mpc_gantry.sets.machine_bank import segments_for

from .scenario import load_bank_design

__all__ = ["build_machine_bank"]

def build_machine_bank(name_or_path: str | Path, lo: float | None = None,
                       hi: float | None = None, n_jobs: int = 1,
                       cache_dir: str | Path | None = None,
                       progress: Callable[[str], object] | None = None) -> dict[str, Any]:
    """Build, verify and store the run of a machine bank's segments that covers ``[lo, hi]``
    (default: the whole travel).

    Parameters
    ----------
    name_or_path : str or Path
        The bank design.
    lo, hi : float, optional
        Head range to cover [m] (default: the bank's travel).
    n_jobs : int
        Worker processes over the segments (the sets do not depend on it).
    cache_dir : str or Path, optional
        The cache root (default: ``$MPC_GANTRY_CACHE``).
    progress : callable, optional
        ``progress(message)`` for long steps.

    Returns
    -------
    dict
        ``directory``, ``run`` (machine-grid segments), ``segments``, ``ordered_pairs``,
        ``verified``, ``wall_time_s``, ``bounds`` (Euclidean and Lemma 1 over the run [m]) and
        ``per_segment`` (each segment's interval [m] and the bound it certifies alone [m]).

    Raises
    ------
    InputError
        Bad design or range.
    NotCertifiableError
        When the sets do not exist for the design.
    """
    from mpc_gantry.sets.machine_cache import (
        bank_machine,
        build_run,
        run_dir,
        save_run,
        segment_bounds,
    )

    design = load_bank_design(name_or_path)
    lo = design.lo if lo is None else lo
    hi = design.hi if hi is None else hi
    run = segments_for(design, lo, hi, "--range")
    machine = bank_machine(design)
    t0 = time.perf_counter()
    pair = build_run(design, machine, run, n_jobs, progress)
    wall = time.perf_counter() - t0
    d = run_dir(design, machine, run, cache_dir)
    save_run(pair, design, machine, run, d)
    return {
        "bank": design.name, "directory": str(d), "run": list(run), "segments": run[1] - run[0],
        "ordered_pairs": len(pair.beam.verification.get("pairs", [])),
        "verified": bool(pair.beam.verification["passed"] and pair.head.verification["passed"]),
        "wall_time_s": wall,
        "bounds": {"euclidean_m": pair.bounds.euclidean, "lemma1_m": pair.bounds.lemma1},
        "per_segment": segment_bounds(pair, design, machine, run),
    }
