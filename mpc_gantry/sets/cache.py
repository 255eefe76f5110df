"""The certificate bank of a set pair on disk: writing, loading with stale refusal, the cache.

A pair is stored as a bank of :mod:`invariant_sets.certificate` files (one per model: the head,
and the shared beam set once per segment model) with a manifest that carries the design key, the
allocation, the bounds and the consistency checks (docs/theory.md §9). :func:`load_pair` refuses
(:class:`~mpc_gantry.errors.CacheError`) a corrupted bank, one built for other design inputs, and
one whose stored models differ from the models this toolbox builds for the scenario today;
:func:`get_pair` then rebuilds.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from invariant_sets import (
    Certificate,
    CertificateError,
    Polytope,
    chain_successors,
    load_certificate,
    read_bank,
    write_bank,
)
from mpc_gantry import __version__
from mpc_gantry.errors import CacheError, InputError, NotCertifiableError
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.models.budget import Allocation
from mpc_gantry.models.force_budget import Envelope, force_budget
from mpc_gantry.models.lti import MM_S

from .compute import (
    VERTEX_CHECK_MAX_DIM,
    AxisSet,
    SetPair,
    axis_extents,
    compute_pair,
    pair_evidence,
    verify_axis,
)
from .delayed import (
    beam_problem_for,
    delay_fraction,
    delay_samples,
    head_problem_for,
)
from .envelope import encoder_error, scenario_budget
from .problems import (
    AxisProblem,
    SetScenario,
    design_inputs,
    design_key,
    head_force_bound,
    scenario_models,
)
from .switching import rebuild_segments, verify_segments

__all__ = [
    "PRODUCER",
    "REBUILD_COMMAND",
    "default_cache_dir",
    "get_scenario_pair",
    "load_pair",
    "repair_pair",
    "save_pair",
]

#: Who wrote a bank, stored in every certificate and manifest.
PRODUCER = f"mpc-gantry {__version__}"
#: What a refused bank's message tells the user to run.
REBUILD_COMMAND = "mpc-gantry sets build ..."

#: Arrays of a stored model that must match the model built for the scenario today.
_MODEL_ARRAYS = ("F", "G", "E_a", "E_w", "W_A", "W_b", "U_A", "U_b", "a_max")


def _axis_meta(ax: AxisSet) -> dict[str, Any]:
    return {
        "algorithm": ax.algorithm,
        "status": ax.status,
        "iterations": ax.iterations,
        "facets_per_iteration": list(ax.facets),
        "n_facets": ax.n_facets,
        "wall_time_s": ax.wall_time_s,
        "extents": ax.extents,
        "verification": ax.verification,
        "info": ax.problem.info,
        "segmented": ax.segments is not None,
        "successors": [list(t) for t in ax.successors],
    }


def _switching_record(pair: SetPair) -> dict[str, Any]:
    """How every adjacent segment pair is switching-safe, with each pair's check."""
    b = pair.beam
    if b.segments is None:
        # One beam set shared by every segment model: the set each segment hands over to is the
        # same set, verified for each model, so every adjacent pair is switching-safe
        # (docs/theory.md §7.1).
        return {
            "method": "one beam set verified for every segment model",
            "adjacency_pairs_checked": [[s, s + 1] for s in range(pair.grid.count - 1)],
            "verified": bool(b.verification["passed"]),
        }
    # per-segment sets: each ordered adjacent pair has its own hand-over check (§7.2)
    return {
        "method": "per-segment sets, the witness's successor verified into each neighbour's set",
        "adjacency_pairs_checked": [r["pair"] for r in b.verification.get("pairs", [])],
        "pair_checks": b.verification.get("pairs", []),
        "segment_checks": b.verification.get("segments", []),
        "verified": bool(b.verification["passed"]),
    }


def _pair_metadata(pair: SetPair, scenario: SetScenario, machine: Machine) -> dict[str, Any]:
    g = pair.grid
    return {
        "design_key": pair.key,
        "design_inputs": design_inputs(scenario, machine),
        "scenario": scenario.name,
        "machine": machine.name,
        "grid": {"lo": g.lo, "hi": g.hi, "count": g.count, "edges": g.edges.tolist()},
        "allocation": asdict(pair.allocation),
        # the envelope the sets' force budget was bounded over: with budget rounds it is the
        # previous round's sets' extents, which the stored pair alone cannot give back
        "budget_envelope": asdict(pair.budget.envelope) if pair.budget is not None else None,
        "bounds": asdict(pair.bounds),
        "consistency": pair.consistency.checks,
        "head": _axis_meta(pair.head),
        "beam": _axis_meta(pair.beam),
        "switching": _switching_record(pair),
    }


def _axis_entries(
    pair: SetPair, ax: AxisSet, scenario: SetScenario, machine: Machine
) -> list[dict[str, Any]]:
    """One bank entry (arguments of :func:`invariant_sets.save_certificate`) per model."""
    pb = ax.problem
    C = Polytope(pb.C_A, pb.C_b)
    entries = []
    for i, (mdl, sys_i) in enumerate(zip(pb.models, pb.systems, strict=True)):
        P = Polytope(*ax.set_of(i))
        # a per-segment set certifies the state constraints of its own interval
        S = Polytope(*(pb.segment_S[i] if ax.segments is not None else (pb.S_A, pb.S_b)))
        name = "head" if pb.axis == "x" else f"beam_seg{i:02d}"
        seg = None
        if pb.axis == "y":
            e = pair.grid.edges
            seg = [float(e[i]), float(e[i + 1])]
        entries.append(
            {
                "name": name,
                "P": P,
                "system": sys_i,
                "S": S,
                "C": C,
                "coordinates": list(pb.state_names),
                "units": list(pb.state_units),
                "metadata": {
                    "axis": pb.axis,
                    "segment": i if pb.axis == "y" else None,
                    "segment_interval_m": seg,
                    "x_bar_m": mdl.x_bar_m,
                    "inputs": list(mdl.input_names),
                    "input_units": list(mdl.input_units),
                    "known_inputs": list(mdl.known_names),
                    "known_units": list(mdl.known_units),
                    "disturbance": list(pb.residuals[i].names),
                    "disturbance_units": list(pb.residuals[i].units),
                    "design_key": pair.key,
                    "scenario": scenario.name,
                    "machine": machine.name,
                    "Ts_s": mdl.Ts,
                },
                "algorithm": ax.algorithm,
                "verification": ax.verification,
                "witness": None if ax.witness is None else ax.witness[i],
            }
        )
    return entries


def save_pair(
    pair: SetPair, directory: str | Path, scenario: SetScenario, machine: Machine
) -> dict[str, Any]:
    """Write the pair as a certificate bank (one file per model) with a manifest, atomically.

    Parameters
    ----------
    pair : SetPair
        The verified pair.
    directory : str or Path
        The bank directory (replaced as a whole).
    scenario : Scenario
        The scenario the pair was computed for.
    machine : Machine
        The machine the pair was computed for.

    Returns
    -------
    dict
        The manifest written.
    """
    entries = [e for ax in (pair.head, pair.beam)
               for e in _axis_entries(pair, ax, scenario, machine)]
    return write_bank(directory, entries, bank_metadata=_pair_metadata(pair, scenario, machine),
                      producer=PRODUCER)


def _stale(where: object, what: str) -> CacheError:
    return CacheError(f"{where}: {what}; rebuild it with `mpc-gantry sets build`")


def _stored_axis(
    directory: str | Path, pb: AxisProblem, meta: dict[str, Any], certs: dict[str, Certificate]
) -> AxisSet:
    """The axis set stored in the bank, after checking its models against ``pb``'s."""
    idx: list[int | None] = [None] if pb.axis == "x" else list(range(len(pb.systems)))
    first: Certificate | None = None
    gains: list[tuple[np.ndarray, np.ndarray]] = []
    segmented = bool(meta.get("segmented"))
    sets: list[tuple[np.ndarray, np.ndarray]] = []
    for i, sys_i in zip(idx, pb.systems, strict=True):
        c = certs.get(pb.axis + str(i))
        if c is None:
            raise CacheError(f"{directory}: the bank lacks the {pb.axis}-axis set {i}")
        for name in _MODEL_ARRAYS:
            if not np.allclose(c.arrays[name], getattr(sys_i, name), rtol=1e-10, atol=1e-12):
                raise _stale(c.path, f"stored {name} differs from the model this toolbox builds "
                                     "(stale or edited bank)")
        if c.witness is not None:
            gains.append(c.witness)
        sets.append((c.arrays["A"], c.arrays["b"]))
        if first is None:
            first = c
        elif not segmented and not (np.array_equal(c.arrays["A"], first.arrays["A"])
                  and np.array_equal(c.arrays["b"], first.arrays["b"])):
            raise CacheError(f"{c.path}: the shared beam set differs between segments")
    assert first is not None  # every axis has at least one model
    if segmented:
        return _stored_segments(directory, pb, meta, sets, gains)
    A, b = first.arrays["A"], first.arrays["b"]
    # The evidence is recomputed from the arrays, never read from the stored metadata: a hash
    # catches accidents, not a bank whose facets were edited and re-hashed.
    witness = tuple(gains) if len(gains) == len(pb.systems) else None
    ver = verify_axis(pb, A, b, witness, witness_first=True,
                      vertex_check=pb.n <= VERTEX_CHECK_MAX_DIM) | {"recomputed_on_load": True}
    if not ver["passed"]:
        raise CacheError(f"{directory}: the stored {pb.axis}-axis set fails the independent "
                         f"verifier when re-checked from its arrays (worst margin "
                         f"{ver['worst_margin']:.3g}); rebuild it ({REBUILD_COMMAND})")
    return AxisSet(
        problem=pb,
        A=A,
        b=b,
        algorithm=meta["algorithm"],
        status=meta["status"],
        iterations=meta["iterations"],
        facets=tuple(meta["facets_per_iteration"]),
        wall_time_s=meta["wall_time_s"],
        verification=ver,
        extents=axis_extents(pb, A, b),
        witness=witness,
    )


def _stored_segments(
    directory: str | Path, pb: AxisProblem, meta: dict[str, Any],
    sets: list[tuple[np.ndarray, np.ndarray]], gains: list[tuple[np.ndarray, np.ndarray]],
) -> AxisSet:
    """Per-segment sets read from the bank, with every segment and every adjacent pair's
    hand-over re-verified from the arrays (a failing pair refuses the bank)."""
    successors = chain_successors(len(pb.systems))
    if [list(t) for t in successors] != meta.get("successors"):
        raise CacheError(f"{directory}: the stored hand-over graph differs from the adjacent "
                         f"segments of this grid; rebuild it ({REBUILD_COMMAND})")
    if len(gains) != len(pb.systems):
        raise CacheError(f"{directory}: per-segment sets without a witness for every segment; "
                         f"rebuild them ({REBUILD_COMMAND})")
    ver = verify_segments(pb, tuple(sets), tuple(gains), successors)
    if not ver["passed"]:
        raise CacheError(f"{directory}: the stored per-segment {pb.axis}-axis sets fail the "
                         f"independent check when re-checked from their arrays: {ver['message']};"
                         f" rebuild them ({REBUILD_COMMAND})")
    centre = len(sets) // 2
    A, b = sets[centre]
    return AxisSet(
        problem=pb, A=A, b=b, algorithm=meta["algorithm"], status=meta["status"],
        iterations=meta["iterations"], facets=tuple(meta["facets_per_iteration"]),
        wall_time_s=meta["wall_time_s"],
        verification=ver | {"recomputed_on_load": True,
                            "R_scale": meta["verification"].get("R_scale")},
        extents=axis_extents(pb, A, b, sets), witness=tuple(gains), segments=tuple(sets),
        successors=successors,
    )


def _repaired_segments(
    directory: str | Path, pb: AxisProblem, meta: dict[str, Any], certs: dict[str, Certificate]
) -> AxisSet:
    """The per-segment sets of a bank with the missing, corrupted or stale segments rebuilt
    alone against the stored ones (docs/theory.md §7.3), everything re-verified."""
    sets: list[tuple[np.ndarray, np.ndarray] | None] = []
    gains: list[tuple[np.ndarray, np.ndarray] | None] = []
    for i, sys_i in enumerate(pb.systems):
        c = certs.get(f"y{i}")
        ok = c is not None and c.witness is not None and all(
            np.allclose(c.arrays[n], getattr(sys_i, n), rtol=1e-10, atol=1e-12)
            for n in _MODEL_ARRAYS)
        sets.append((c.arrays["A"], c.arrays["b"]) if ok and c is not None else None)
        gains.append(c.witness if ok and c is not None else None)
    stale = [i for i, st in enumerate(sets) if st is None]
    scale = meta.get("verification", {}).get("R_scale")
    if not stale or len(stale) == len(sets) or scale is None:
        raise CacheError(f"{directory}: no per-segment bank to repair (stale segments {stale})")
    try:
        seg = rebuild_segments(pb, sets, gains, float(scale))
    except NotCertifiableError as exc:
        raise CacheError(f"{directory}: {exc}") from None
    centre = len(seg.sets) // 2
    A, b = seg.sets[centre]
    return AxisSet(
        problem=pb, A=A, b=b, algorithm=meta["algorithm"], status=meta["status"],
        iterations=meta["iterations"], facets=tuple(seg.info["facets"]),
        wall_time_s=float(seg.info["wall_time_s"]), verification=seg.verification,
        extents=axis_extents(pb, A, b, seg.sets), witness=seg.witness, segments=seg.sets,
        successors=seg.successors,
    )


def load_pair(directory: str | Path, scenario: SetScenario, machine: Machine) -> SetPair:
    """Load a bank written by :func:`save_pair` for this scenario and machine.

    The axis problems are rebuilt from the scenario (with the stored allocation, the force
    budget the scenario and machine imply, and the stored bound on the head force) and
    compared with what the bank holds.

    Parameters
    ----------
    directory : str or Path
        The bank directory.
    scenario : Scenario
        The scenario the pair is wanted for.
    machine : Machine
        The machine the pair is wanted for.

    Raises
    ------
    CacheError
        The bank is corrupted, of another schema, or stale (computed for other inputs).
    """
    try:
        bank = read_bank(directory, rebuild_hint=REBUILD_COMMAND)
    except CertificateError as exc:
        raise CacheError(str(exc)) from None
    meta = bank.manifest.get("bank_metadata") or bank.manifest.get("metadata") or {}
    certs = {c.metadata["caller"]["axis"] + str(c.metadata["caller"]["segment"]): c
             for c in bank.certificates}
    return _pair_from(directory, scenario, machine, meta, certs, repair=False)


def _pair_from(directory: str | Path, scenario: SetScenario, machine: Machine,
               meta: dict[str, Any], certs: dict[str, Certificate], repair: bool) -> SetPair:
    """The pair of a bank's certificates for this scenario, every piece of evidence recomputed;
    with ``repair``, per-segment beam sets that are missing or stale are rebuilt alone."""
    key = design_key(scenario, machine)
    if meta.get("design_key") != key:
        raise _stale(directory, f"stale set bank (built for design "
                                f"{str(meta.get('design_key'))[:12]}, this scenario needs "
                                f"{key[:12]})")
    sm = scenario_models(scenario, machine)
    alloc = Allocation(**meta["allocation"])
    budget = scenario_budget(scenario, machine, sm)
    stored = meta.get("budget_envelope")
    if scenario.sets.budget_rounds > 0 or (
            isinstance(stored, dict) and stored.get("source") != budget.envelope.source):
        # budget rounds (or an envelope hint) bound the budget over an envelope the scenario
        # alone does not give back. The stored envelope is only an input: the sets are verified
        # for the W it gives and the fixed-point check below recomputes, from the sets' arrays,
        # that it covers them
        if not isinstance(stored, dict):
            raise _stale(directory, "set bank without the envelope its budget rounds used")
        try:
            env = Envelope(**stored)
        except (TypeError, InputError) as exc:
            raise _stale(directory, f"set bank with a bad budget envelope ({exc})") from exc
        budget = force_budget(sm.cp, machine.uncertainty, env, scenario.sets.safety_factor)
    e_meas = encoder_error(machine)
    delay, frac = delay_samples(machine), delay_fraction(machine)
    hp = head_problem_for(scenario, sm, alloc, budget, e_meas, delay, frac)
    bp = beam_problem_for(scenario, sm, alloc, meta["beam"]["info"]["f_bar_N"], budget, e_meas,
                          delay, fraction=frac)
    head = _stored_axis(directory, hp, meta["head"], certs)
    beam = (_repaired_segments(directory, bp, meta["beam"], certs) if repair
            else _stored_axis(directory, bp, meta["beam"], certs))
    f_bar = head_force_bound(sm.cp, head.extents["x_dot_m"] * MM_S)
    if not np.isclose(f_bar, meta["beam"]["info"]["f_bar_N"], rtol=1e-9, atol=0.0):
        raise CacheError(f"{directory}: the beam set was computed for a head force bound "
                         f"{meta['beam']['info']['f_bar_N']:.6g} N, the stored head set implies "
                         f"{f_bar:.6g} N (inconsistent bank); rebuild it ({REBUILD_COMMAND})")
    consistency, bounds = pair_evidence(machine, sm, budget, head, beam)
    if not consistency.ok:
        raise CacheError(f"{directory}: the stored sets fail the consistency check when "
                         f"re-checked; rebuild them ({REBUILD_COMMAND})")
    return SetPair(
        head=head,
        beam=beam,
        allocation=alloc,
        bounds=bounds,
        consistency=consistency,
        key=key,
        grid=sm.grid,
        budget=budget,
    )


def _loadable_certificates(d: Path, rebuild_hint: str
                           ) -> tuple[dict[str, Any], list[Certificate]]:
    """The manifest's ``bank_metadata`` and every certificate it lists that still loads (one
    that is missing or fails its hash is left out, for the caller to rebuild).

    Raises
    ------
    CacheError
        When the manifest itself cannot be read.
    """
    try:
        manifest = json.loads((d / "manifest.json").read_text(encoding="utf-8"))
        meta = manifest["bank_metadata"]
        listed = [str(e["file"]) for e in manifest["sets"]]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CacheError(f"{d}: unreadable manifest ({exc})") from None
    certs = []
    for f in listed:
        try:
            certs.append(load_certificate(d / f, rebuild_hint=rebuild_hint))
        except CertificateError:
            continue
    return meta, certs


def repair_pair(directory: str | Path, scenario: SetScenario, machine: Machine
                ) -> tuple[SetPair, list[int]]:
    """A per-segment bank with some beam segments missing, corrupted or stale: those segments
    are rebuilt alone against the stored ones, the whole pair is re-verified and written back.

    Parameters
    ----------
    directory : str or Path
        The bank directory.
    scenario : Scenario
        The scenario the pair is wanted for.
    machine : Machine
        The machine the pair is wanted for.

    Returns
    -------
    pair : SetPair
        The verified pair.
    rebuilt : list of int
        The segments rebuilt.

    Raises
    ------
    CacheError
        When the manifest, the head set or the design is unusable, the bank is not per-segment,
        or the rebuilt segments do not hand over (then the whole bank is rebuilt).
    """
    d = Path(directory)
    meta, loaded = _loadable_certificates(d, REBUILD_COMMAND)
    if not meta.get("beam", {}).get("segmented"):
        raise CacheError(f"{d}: not a per-segment bank")
    # a segment that is missing or corrupted is rebuilt; the head is required
    certs = {c.metadata["caller"]["axis"] + str(c.metadata["caller"]["segment"]): c
             for c in loaded}
    pair = _pair_from(d, scenario, machine, meta, certs, repair=True)
    save_pair(pair, d, scenario, machine)
    return pair, list(pair.beam.verification.get("rebuilt_segments", []))


def default_cache_dir() -> Path:
    """Where set banks are cached: ``$MPC_GANTRY_CACHE`` or ``~/.cache/mpc-gantry/sets``."""
    root = os.environ.get("MPC_GANTRY_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "mpc-gantry" / "sets"


def get_scenario_pair(
    scenario: SetScenario,
    machine: Machine,
    cache_dir: str | Path | None = None,
    progress: Callable[[str], object] | None = None,
    rebuild: bool = False,
) -> tuple[SetPair, str]:
    """The verified set pair of a scenario's own bank, from the cache when nothing changed
    (:func:`~mpc_gantry.sets.machine_cache.get_pair` also serves scenarios that use a machine
    bank).

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    machine : Machine
        The machine.
    cache_dir : str or Path, optional
        The cache root (default :func:`default_cache_dir`); one bank per scenario and design key.
    progress : callable, optional
        ``progress(message)`` for long steps of a computation.
    rebuild : bool
        Compute even when a valid cached bank exists.

    Returns
    -------
    pair : SetPair
        The verified pair.
    origin : str
        ``"cache"`` or ``"built"`` (and why a cached bank was refused, if it was).
    """
    cache = Path(cache_dir) if cache_dir else default_cache_dir()
    key = design_key(scenario, machine)
    d = cache / f"{scenario.name}-{key[:16]}"
    note = ""
    if d.exists() and not rebuild:
        try:
            return load_pair(d, scenario, machine), "cache"
        except CacheError as exc:
            note = f" (cached bank refused: {exc})"
        try:
            # per-segment sets: only what is missing or stale is rebuilt (docs/theory.md §7.3)
            pair, redone = repair_pair(d, scenario, machine)
            return pair, f"cache with segments {redone} rebuilt alone{note}"
        except CacheError:
            pass
    pair = compute_pair(scenario, machine, progress=progress)
    d.parent.mkdir(parents=True, exist_ok=True)
    save_pair(pair, d, scenario, machine)
    return pair, "built" + note
