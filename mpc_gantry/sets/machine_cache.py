"""Building, storing, loading and using a machine bank's runs of segments (docs/theory.md §7.3).

See :mod:`.machine_bank` for the design and what is machine-wide. A *run* is a contiguous range
``[i, j)`` of the machine grid's segments built in one construction; :func:`build_run` computes
and verifies it, :func:`save_run` writes it atomically, :func:`load_run` re-verifies it from its
arrays (refusing a stale or corrupted one, or rebuilding only the stale segments with
``repair``), and :func:`machine_pair` gives a scenario the pair of the segments its head range
needs, with the bounds those segments certify.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from invariant_sets import Certificate, CertificateError, chain_successors, read_bank, write_bank
from mpc_gantry.errors import CacheError, NotCertifiableError
from mpc_gantry.machine.parameters import Machine, load_machine
from mpc_gantry.models.budget import Allocation
from mpc_gantry.models.lti import MM_S, SegmentGrid, SwitchedBank

from .cache import (
    PRODUCER,
    _axis_entries,
    _loadable_certificates,
    _pair_metadata,
    _repaired_segments,
    _stored_axis,
    default_cache_dir,
    get_scenario_pair,
)
from .compute import (
    AxisSet,
    SetPair,
    axis_extents,
    compute_axis,
    compute_segmented_axis,
    pair_evidence,
)
from .delayed import (
    beam_problem_for,
    delay_fraction,
    delay_samples,
    head_problem_for,
)
from .envelope import scenario_allocation
from .machine_bank import (
    BankDesign,
    bank_key,
    bank_scenario,
    check_compatible,
    segment_key,
    segments_for,
)
from .problems import (
    AxisProblem,
    ScenarioModels,
    design_key,
    head_force_bound,
    scenario_models,
)
from .switching import check_crossing

__all__ = [
    "bank_machine",
    "build_run",
    "clear_design_cache",
    "get_pair",
    "load_run",
    "machine_pair",
    "run_dir",
    "save_run",
    "segment_bounds",
    "set_key",
    "stored_runs",
]

Run = tuple[int, int]

#: What a refused machine-bank file's message tells the user to run.
MACHINE_REBUILD_HINT = "mpc-gantry sets build --machine ..."
Say = Callable[[str], object]


def bank_machine(design: BankDesign) -> Machine:
    """The bank's machine with the bank's uncertainty overrides applied.

    Parameters
    ----------
    design : BankDesign
        The bank.
    """
    m = load_machine(design.machine)
    return m.with_uncertainty_overrides(design.uncertainty or None, design.source or None)


def run_dir(design: BankDesign, machine: Machine, run: Run, cache_dir: str | Path | None = None
            ) -> Path:
    """Where a run of the bank is stored: ``<cache>/machine-<bank>-<key16>/seg<i>-<j>``.

    Parameters
    ----------
    design : BankDesign
        The bank.
    machine : Machine
        Its machine (:func:`bank_machine`).
    run : (int, int)
        First and one-past-last segment on the machine grid.
    cache_dir : str or Path, optional
        The cache root (default :func:`~mpc_gantry.sets.cache.default_cache_dir`).
    """
    root = Path(cache_dir) if cache_dir else default_cache_dir()
    return (root / f"machine-{design.name}-{bank_key(design, machine)[:16]}"
            / f"seg{run[0]:03d}-{run[1]:03d}")


def stored_runs(design: BankDesign, machine: Machine, cache_dir: str | Path | None = None
                ) -> list[Run]:
    """The runs of the bank present in the cache (longest first).

    Parameters
    ----------
    design : BankDesign
        The bank.
    machine : Machine
        Its machine.
    cache_dir : str or Path, optional
        The cache root.
    """
    base = run_dir(design, machine, (0, 0), cache_dir).parent
    runs = []
    if base.is_dir():
        for d in base.iterdir():
            m = re.fullmatch(r"seg(\d{3})-(\d{3})", d.name)
            if m and d.is_dir():
                runs.append((int(m.group(1)), int(m.group(2))))
    return sorted(runs, key=lambda r: (r[0] - r[1], r[0]))


def _slice_problem(pb: AxisProblem, run: Run) -> AxisProblem:
    """The beam problem of the segments ``run`` (their models, W and constraints unchanged)."""
    i, j = run
    gd = pb.gain_design
    return dataclasses.replace(
        pb, models=pb.models[i:j], systems=pb.systems[i:j], residuals=pb.residuals[i:j],
        segment_S=pb.segment_S[i:j],
        base_systems=pb.base_systems[i:j] if pb.base_systems else (),
        switch_systems=pb.switch_systems[i:j] if pb.switch_systems else (),
        # a second layer's witness is its inner problem's, model by model: slice it the same way
        inner=None if pb.inner is None else _slice_problem(pb.inner, run),
        gain_design=None if gd is None else dataclasses.replace(
            gd, model_index=min(max(gd.model_index - i, 0), j - i - 1)),
        info=pb.info | {"machine_segments": [i, j]})


class _Design:
    """The machine-wide problems of a bank (everything but the sets)."""

    def __init__(self, design: BankDesign, machine: Machine):
        self.design, self.machine = design, machine
        self.vs = bank_scenario(design)
        self.sm = scenario_models(self.vs, machine)
        self.e_meas, self.budget, self.alloc = scenario_allocation(self.vs, machine, self.sm)
        self.delay = delay_samples(machine)
        self.fraction = delay_fraction(machine)
        self.key = bank_key(design, machine)
        self._beam: dict[tuple[float, str], AxisProblem] = {}

    def head_problem(self, alloc: Allocation | None = None) -> AxisProblem:
        return head_problem_for(self.vs, self.sm, alloc or self.alloc, self.budget, self.e_meas,
                                self.delay, self.fraction)

    def beam_problem(self, f_bar: float, run: Run, alloc: Allocation | None = None
                     ) -> AxisProblem:
        al = alloc or self.alloc
        key = (float(f_bar), repr(al))
        if key not in self._beam:
            self._beam = {key: beam_problem_for(self.vs, self.sm, al, f_bar, self.budget,
                                                self.e_meas, self.delay, previous="neighbours",
                                                fraction=self.fraction)}
        return _slice_problem(self._beam[key], run)

    def models_of(self, run: Run) -> ScenarioModels:
        """Models and grid of the segments ``run`` (the bound is computed for them alone)."""
        i, j = run
        g = self.design.grid
        sub = SegmentGrid(float(g.edges[i]), float(g.edges[j]), j - i)
        return ScenarioModels(cp=self.sm.cp, grid=sub,
                              bank=SwitchedBank(head=self.sm.bank.head,
                                                beams=self.sm.bank.beams[i:j], grid=sub))

    def pair(self, head: AxisSet, beam: AxisSet, run: Run, alloc: Allocation) -> SetPair:
        sm = self.models_of(run)
        consistency, bounds = pair_evidence(self.machine, sm, self.budget, head, beam)
        if not consistency.ok:
            bad = [k for k, c in consistency.checks.items() if not c["ok"]]
            raise NotCertifiableError("machine bank: the axes' sets make assumptions about each "
                                      "other that do not hold: " + ", ".join(bad))
        return SetPair(head=head, beam=beam, allocation=alloc, bounds=bounds,
                       consistency=consistency, key=self.key, grid=sm.grid, budget=self.budget)


class _DesignCache:
    """The last few banks' machine-wide problems: a scenario's load and a run's per-segment
    bounds need the same ones (their budget is a fixed-point iteration over every model)."""

    def __init__(self) -> None:
        self._d: dict[str, _Design] = {}

    def get(self, design: BankDesign, machine: Machine) -> _Design:
        key = bank_key(design, machine)
        if key not in self._d:
            if len(self._d) >= 4:
                self._d.pop(next(iter(self._d)))
            self._d[key] = _Design(design, machine)
        return self._d[key]


_DESIGNS = _DesignCache()


def clear_design_cache() -> None:
    """Forget the machine-wide problems kept between calls (a benchmark's runs then each pay
    them)."""
    _DESIGNS._d.clear()


def build_run(design: BankDesign, machine: Machine, run: Run, n_jobs: int = 1,
              progress: Say | None = None) -> SetPair:
    """Compute and verify the head set and the per-segment beam sets of segments ``run``.

    Parameters
    ----------
    design : BankDesign
        The bank.
    machine : Machine
        Its machine (:func:`bank_machine`).
    run : (int, int)
        First and one-past-last segment on the machine grid.
    n_jobs : int
        Worker processes over the segments (the sets do not depend on it).
    progress : callable, optional
        ``progress(message)`` for long steps.

    Raises
    ------
    NotCertifiableError
        When a set does not exist for the bank's design or fails verification.
    """
    say = progress or (lambda msg: None)
    d = _DESIGNS.get(design, machine)
    say("head-axis set (machine-wide)")
    head = compute_axis(d.head_problem(), "rpi", 0)
    v_head = head.extents["x_dot_m"] * MM_S
    check_crossing(design.grid, v_head, design.Ts, d.e_meas)
    f_bar = head_force_bound(d.sm.cp, v_head)
    bp = d.beam_problem(f_bar, run)
    say(f"beam-axes sets, segments {run[0]}..{run[1] - 1} of {design.count}")
    beam = compute_segmented_axis(bp, True, common_failure="machine bank: per-segment sets",
                                  n_jobs=n_jobs)
    return d.pair(head, beam, run, d.alloc)


def save_run(pair: SetPair, design: BankDesign, machine: Machine, run: Run,
             directory: str | Path) -> dict[str, Any]:
    """Write a run atomically: the head set, one certificate per segment (named by its index on
    the machine grid, carrying its :func:`~mpc_gantry.sets.machine_bank.segment_key`) and the
    manifest with every ordered hand-over and its check.

    Parameters
    ----------
    pair : SetPair
        The run's verified pair (:func:`build_run`).
    design : BankDesign
        The bank.
    machine : Machine
        Its machine.
    run : (int, int)
        The run's segments on the machine grid.
    directory : str or Path
        The run's directory (replaced as a whole).

    Returns
    -------
    dict
        The manifest written.
    """
    vs = bank_scenario(design)
    entries = []
    for ax in (pair.head, pair.beam):
        for e in _axis_entries(pair, ax, vs, machine):
            local = e["metadata"]["segment"]
            if local is not None:
                e["name"] = f"beam_seg{run[0] + local:03d}"
                e["metadata"]["machine_segment"] = run[0] + local
                e["metadata"]["segment_key"] = segment_key(pair.key, run, run[0] + local)
            entries.append(e)
    meta = _pair_metadata(pair, vs, machine) | {"machine_bank": {
        "bank": design.name, "machine": design.machine, "bank_key": pair.key,
        "run": list(run), "pitch_m": design.pitch, "travel_m": [design.lo, design.hi],
        "segments": design.count}}
    return write_bank(directory, entries, bank_metadata=meta, producer=PRODUCER)


def _certificates(directory: Path, key: str, run: Run) -> tuple[dict[str, Any],
                                                                dict[str, Certificate]]:
    """A run's manifest metadata and its certificates that load and carry their own key (a
    segment whose key differs counts as missing: it is rebuilt, never used)."""
    try:
        bank = read_bank(directory, rebuild_hint=MACHINE_REBUILD_HINT)
        meta = bank.manifest.get("bank_metadata") or {}
        certs = list(bank.certificates)
    except CertificateError:
        # some file fails its hash: read the manifest alone and keep the files that still load
        meta, certs = _loadable_certificates(directory, MACHINE_REBUILD_HINT)
    out = {}
    for c in certs:
        cm = c.metadata["caller"]
        seg = cm.get("segment")
        if seg is not None and cm.get("segment_key") != segment_key(key, run, run[0] + seg):
            continue
        out[cm["axis"] + str(seg)] = c
    return meta, out


def load_run(design: BankDesign, machine: Machine, run: Run, directory: str | Path,
             repair: bool = False, used: Run | None = None) -> tuple[SetPair, list[int]]:
    """A stored run (or the segments ``used`` of it), every piece of evidence recomputed from
    its arrays.

    Parameters
    ----------
    design : BankDesign
        The bank.
    machine : Machine
        Its machine.
    run : (int, int)
        The run's segments on the machine grid.
    directory : str or Path
        The run's directory.
    repair : bool
        Rebuild the missing, corrupted or stale segments alone against the others (and write the
        run back); without it such a run is refused.
    used : (int, int), optional
        Machine-grid segments inside ``run`` to load (default: all): only they and the hand-overs
        between them are re-checked, and the pair's bounds are theirs. Not with ``repair``
        (which re-checks the whole run).

    Returns
    -------
    pair : SetPair
        The verified pair of the run.
    rebuilt : list of int
        The segments rebuilt (machine-grid indices).

    Raises
    ------
    CacheError
        A run that is stale, corrupted, or (with ``repair``) whose rebuilt segments do not hand
        over.
    """
    d = Path(directory)
    des = _DESIGNS.get(design, machine)
    meta, certs = _certificates(d, des.key, run)
    if meta.get("design_key") != des.key:
        raise CacheError(f"{d}: stale machine bank (built for design "
                         f"{str(meta.get('design_key'))[:12]}, bank {design.name} now needs "
                         f"{des.key[:12]}); rebuild it with `mpc-gantry sets build --machine`")
    alloc = Allocation(**meta["allocation"])
    f_bar = float(meta["beam"]["info"]["f_bar_N"])
    hp = des.head_problem(alloc)
    head = _stored_axis(d, hp, meta["head"], certs)
    # every W takes only the neighbours as the previous model: that needs the stored head set's
    # speed to cross less than a segment per step, checked again rather than trusted
    check_crossing(design.grid, head.extents["x_dot_m"] * MM_S, design.Ts, des.e_meas)
    part = run if used is None or repair else used
    if not (run[0] <= part[0] < part[1] <= run[1]):
        raise ValueError(f"used: got {part}; allowed: segments inside the run {run}")
    missing = [s for s in range(*part) if f"y{s - run[0]}" not in certs]
    if missing and not repair:
        raise CacheError(f"{d}: segments {missing} are missing, corrupted or stale")
    bp = des.beam_problem(f_bar, part, alloc)
    if repair:
        beam = _repaired_segments(d, bp, meta["beam"], certs)
    else:
        # the used segments alone, indexed from 0, with the hand-over graph among them
        mine = {f"y{s - part[0]}": certs[f"y{s - run[0]}"] for s in range(*part)}
        bmeta = meta["beam"] | {"successors": [list(t) for t in
                                               chain_successors(part[1] - part[0])]}
        beam = _stored_axis(d, bp, bmeta, mine)
        beam = dataclasses.replace(beam, verification=beam.verification | {
            "machine_bank_run": list(run), "machine_segments_used": list(part)})
    if not np.isclose(head_force_bound(des.sm.cp, head.extents["x_dot_m"] * MM_S), f_bar,
                      rtol=1e-9, atol=0.0):
        raise CacheError(f"{d}: the beam sets were computed for another head force bound")
    pair = des.pair(head, beam, part, alloc)
    rebuilt = [run[0] + s for s in beam.verification.get("rebuilt_segments", [])]
    if repair:
        save_run(pair, design, machine, run, d)
    return pair, rebuilt


def _slice_pair(pair: SetPair, des: _Design, run: Run, used: Run) -> SetPair:
    """The pair of the segments ``used`` of a loaded run, with the bounds they certify alone."""
    a, b = used[0] - run[0], used[1] - run[0]
    beam = pair.beam
    assert beam.segments is not None and beam.witness is not None
    bp = _slice_problem(beam.problem, (a, b))
    segs = beam.segments[a:b]
    keep = set(range(a, b))
    ver = dict(beam.verification)
    # the used segments and hand-overs are a subset of the run's, each checked on load
    ver["segments"] = [r | {"segment": r["segment"] - a} for r in ver.get("segments", [])
                       if r["segment"] in keep]
    ver["pairs"] = [r | {"pair": [r["pair"][0] - a, r["pair"][1] - a]}
                    for r in ver.get("pairs", []) if set(r["pair"]) <= keep]
    ver["machine_bank_run"] = list(run)
    ver["machine_segments_used"] = list(used)
    centre = (b - a) // 2
    A, bb = segs[centre]
    sub = AxisSet(problem=bp, A=A, b=bb, algorithm=beam.algorithm, status=beam.status,
                  iterations=beam.iterations, facets=beam.facets, wall_time_s=beam.wall_time_s,
                  verification=ver, extents=axis_extents(bp, A, bb, segs),
                  witness=beam.witness[a:b], segments=segs, successors=chain_successors(b - a))
    return des.pair(pair.head, sub, used, pair.allocation)


def machine_pair(scenario: Any, machine: Machine, design: BankDesign,
                 cache_dir: str | Path | None = None, progress: Say | None = None,
                 n_jobs: int = 1) -> tuple[SetPair, str]:
    """The verified pair of the machine-bank segments a scenario's head range needs.

    The scenario must be compatible with the bank
    (:func:`~mpc_gantry.sets.machine_bank.check_compatible`; refused otherwise, never silently
    used). A stored run covering the segments is used (the longest; one with stale segments gets
    them rebuilt alone, and is rebuilt whole if that fails); without one, the run of exactly
    those segments is built and stored. The bounds are those of the used segments.

    Parameters
    ----------
    scenario : SetScenario
        The scenario (its head range is ``sets.seg_lo .. sets.seg_hi``).
    machine : Machine
        The scenario's machine with its uncertainty applied.
    design : BankDesign
        The bank.
    cache_dir : str or Path, optional
        The cache root.
    progress : callable, optional
        ``progress(message)`` for long steps.
    n_jobs : int
        Worker processes when a run is built.

    Returns
    -------
    pair : SetPair
        The pair of the used segments.
    origin : str
        Where it came from (the run, and the segments rebuilt).

    Raises
    ------
    InputError
        When the scenario's design differs from the bank's (names the field).
    NotCertifiableError
        When the needed run does not exist for the bank's design.
    """
    bm = bank_machine(design)
    check_compatible(design, scenario, machine, bm)
    used = segments_for(design, scenario.sets.seg_lo, scenario.sets.seg_hi, "sets.segments")
    des = _DESIGNS.get(design, bm)
    notes = []
    for run in stored_runs(design, bm, cache_dir):
        if not (run[0] <= used[0] and used[1] <= run[1]):
            continue
        d = run_dir(design, bm, run, cache_dir)
        try:
            pair, _ = load_run(design, bm, run, d, used=used)
            return pair, f"machine bank {design.name} run {run}"
        except CacheError as exc:
            notes.append(str(exc))
        try:
            pair, redone = load_run(design, bm, run, d, repair=True)
            return (_slice_pair(pair, des, run, used),
                    f"machine bank {design.name} run {run} with segments {redone} rebuilt alone")
        except CacheError as exc:
            notes.append(str(exc))
        # the stored run cannot be repaired segment by segment: it is rebuilt whole
        pair = build_run(design, bm, run, n_jobs, progress)
        save_run(pair, design, bm, run, d)
        return (_slice_pair(pair, des, run, used),
                f"machine bank {design.name} run {run} rebuilt ({'; '.join(notes)})")
    pair = build_run(design, bm, used, n_jobs, progress)
    save_run(pair, design, bm, used, run_dir(design, bm, used, cache_dir))
    return pair, f"machine bank {design.name} run {used} built"


def segment_bounds(pair: SetPair, design: BankDesign, machine: Machine, run: Run
                   ) -> list[dict[str, Any]]:
    """The bound each segment of a run certifies alone: what a path whose head stays in that
    segment is certified to (the certified bound as a function of head position).

    Parameters
    ----------
    pair : SetPair
        The run's verified pair.
    design : BankDesign
        The bank.
    machine : Machine
        Its machine.
    run : (int, int)
        The run's segments on the machine grid.

    Returns
    -------
    list of dict
        Per segment: ``segment`` (machine-grid index), ``interval_m``, ``euclidean_m``,
        ``lemma1_m``, ``ex_m``, ``ey_m`` (certified bounds [m]).
    """
    des = _DESIGNS.get(design, machine)
    out = []
    for s in range(run[0], run[1]):
        p = _slice_pair(pair, des, run, (s, s + 1))
        b = p.bounds
        out.append({"segment": s, "interval_m": [float(p.grid.lo), float(p.grid.hi)],
                    "euclidean_m": b.euclidean, "lemma1_m": b.lemma1, "ex_m": b.ex,
                    "ey_m": b.ey})
    return out


def get_pair(
    scenario: Any,
    machine: Machine,
    cache_dir: str | Path | None = None,
    progress: Say | None = None,
    rebuild: bool = False,
) -> tuple[SetPair, str]:
    """The verified set pair of a scenario: from the machine bank it names (``[sets] bank``,
    :func:`machine_pair`), else from its own bank
    (:func:`~mpc_gantry.sets.cache.get_scenario_pair`).

    Parameters
    ----------
    scenario : SetScenario
        The scenario; a ``set_bank`` attribute holding a
        :class:`~mpc_gantry.sets.machine_bank.BankDesign` selects the machine bank.
    machine : Machine
        The machine.
    cache_dir : str or Path, optional
        The cache root (default :func:`~mpc_gantry.sets.cache.default_cache_dir`).
    progress : callable, optional
        ``progress(message)`` for long steps of a computation.
    rebuild : bool
        Compute even when a valid cached bank exists (a scenario's own bank only: a machine
        bank's runs are rebuilt with ``mpc-gantry sets build --machine``).

    Returns
    -------
    pair : SetPair
        The verified pair.
    origin : str
        Where it came from.
    """
    design = getattr(scenario, "set_bank", None)
    if isinstance(design, BankDesign):
        return machine_pair(scenario, machine, design, cache_dir, progress)
    return get_scenario_pair(scenario, machine, cache_dir, progress, rebuild)


def set_key(scenario: Any, machine: Machine) -> str:
    """The key a scenario's pair carries: the bank key of the machine bank it names, else its
    own design key (:func:`~mpc_gantry.sets.problems.design_key`).

    Parameters
    ----------
    scenario : SetScenario
        The scenario (``set_bank`` as in :func:`get_pair`).
    machine : Machine
        Its machine.
    """
    design = getattr(scenario, "set_bank", None)
    if isinstance(design, BankDesign):
        return bank_key(design, bank_machine(design))
    return design_key(scenario, machine)
