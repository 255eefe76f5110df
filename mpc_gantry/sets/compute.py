"""Computing and verifying the set pair of a scenario, and checking that the two axes agree.

:func:`compute_pair` computes the head set first (its largest speed bounds the known head force
the beam sees), then the beam set shared by every segment model, runs the independent verifier of
:mod:`invariant_sets.verify` on every model (the verifier is the arbiter: a model that fails it is
added to the computation before recomputing), re-derives the force budget from the extents of
the computed sets and checks that the budget the sets were computed for covers it
(:func:`~mpc_gantry.sets.consistency.check_consistency`, docs/theory.md §5; with
``sets.budget_rounds``, recomputes the sets for the budget over their extents), and returns the
certified bounds of the budget (docs/theory.md §4). Nothing unverified is returned, except by the
existence trials of the tolerance search (``verify_sets=False``), which never store a set.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from invariant_sets import (
    LinearSystem,
    Polytope,
    RCIResult,
    grow_rci,
    max_rci,
    rpi_inner,
    verify_rci,
    verify_rci_witness,
)
from mpc_gantry.errors import InputError, NotCertifiableError
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.models.budget import Allocation, CertifiedBounds, certified_bounds
from mpc_gantry.models.force_budget import CHANNELS, Envelope, ForceBudget, force_budget
from mpc_gantry.models.lti import MM_S, UM, SegmentGrid

from .consistency import (
    BUDGET_ROUND_GAIN,
    BUDGET_ROUND_ROOM,
    Consistency,
    budget_over_sets,
    check_consistency,
    extent_fields,
)
from .delayed import (
    beam_problem_for,
    delay_fraction,
    delay_samples,
    head_problem_for,
)
from .envelope import encoder_error, intra_sample_excursion, scenario_allocation, speed_errors
from .problems import (
    AxisProblem,
    ScenarioModels,
    SetScenario,
    design_key,
    head_force_bound,
    scenario_models,
    tracking_gain,
)
from .switching import check_crossing, segmented_sets

__all__ = [
    "AxisSet",
    "SetPair",
    "axis_extents",
    "pair_evidence",
    "compute_axis",
    "compute_pair",
    "compute_segmented_axis",
    "set_extent",
    "verify_axis",
]

#: Cap on the rows of an inside-out growth iterate: past it the growth stops and returns its last
#: certified iterate. Counted, not timed (docs/theory.md §6.3): on the 7-segment circle the head
#: grows 8 -> 10 -> 12 rows, the beam's first iterate has 216 rows and fails its check, and its
#: second ran into the former 120 s wall-time cap, so the outcome (the seed) depended on the
#: machine's speed; with this cap it is the same seed, after 17 s.
GROW_FACET_CAP = 100
#: Scalings of the LQR input weight tried when the nominal witness gives no inner set.
R_SCALES = (1.0, 10.0, 100.0, 1000.0, 0.1)
#: Largest set dimension whose verification starts with the vertex check (the shipped 3- and 5-D
#: sets); above it the witness check runs first (a 7-D delayed beam set's vertex enumeration ran
#: for more than ten minutes).
VERTEX_CHECK_MAX_DIM = 5


@dataclass(frozen=True)
class AxisSet:
    """One axis' verified set ``C ∩ P`` with the problem it solves.

    Attributes
    ----------
    problem : AxisProblem
        The problem the set solves.
    A, b : ndarray
        Facets of ``P`` (scaled units, normalised rows).
    algorithm : str
        The algorithm that produced the set (``"rpi_inner"``, ``"grow_rci"``, ``"max_rci"``).
    status : str
        Its status (see :class:`invariant_sets.RCIResult`).
    iterations : int
        Iterations of the algorithm.
    facets : tuple of int
        Facet count after each iteration.
    wall_time_s : float
        Computation time [s].
    verification : dict
        The independent verifier's result (``passed``, ``worst_margin``, ``n_lps``...).
    extents : dict
        ``max |z_i|`` over ``C ∩ P`` per coordinate name (scaled units).
    witness : tuple of (K, K_a) pairs, or None
        The linear feedback that holds the set, one pair per model (scaled units): an inner set
        comes with it, and the verifier checks it facet by facet (docs/theory.md §6.7). ``None``
        for grown or maximal sets (no linear witness: the vertex check decides).
    segments : tuple of (A, b), or None
        Per-segment sets (docs/theory.md §7.2), one per model; ``None`` for one set shared by
        every model. With them, ``A, b`` are the centre segment's set (for plots and counts
        only): whatever depends on the segment uses :meth:`set_of`.
    successors : tuple of tuple of int
        With ``segments``: the segments each one hands over into (itself first).
    """

    problem: AxisProblem
    A: np.ndarray
    b: np.ndarray
    algorithm: str
    status: str
    iterations: int
    facets: tuple[int, ...]
    wall_time_s: float
    verification: dict[str, Any]
    extents: dict[str, float]
    witness: tuple[tuple[np.ndarray, np.ndarray], ...] | None = None
    segments: tuple[tuple[np.ndarray, np.ndarray], ...] | None = None
    successors: tuple[tuple[int, ...], ...] = ()

    @property
    def n_facets(self) -> int:
        """Facets of ``P`` (with per-segment sets: the most of any segment)."""
        if self.segments is not None:
            return max(int(b.size) for _, b in self.segments)
        return int(self.b.size)

    def set_of(self, segment: int) -> tuple[np.ndarray, np.ndarray]:
        """Facets ``(A, b)`` of the set that holds while model ``segment`` is active.

        Parameters
        ----------
        segment : int
            Model (head-position segment) index.
        """
        return self.segments[segment] if self.segments is not None else (self.A, self.b)

    def contains(self, z: np.ndarray, tol: float = 1e-9, segment: int | None = None) -> bool:
        """Whether a reduced state lies in ``C ∩ P`` (scaled units).

        ``tol`` is relative to ``max(1, |b_i|)`` row by row (unlike the absolute tolerance of
        :meth:`invariant_sets.Polytope.contains`): the online checks compare logged states.
        ``segment`` selects the segment's set (required with per-segment sets).
        """
        z = np.asarray(z, float)
        if self.segments is not None and segment is None:
            raise ValueError("segment: got None; allowed: a segment index (per-segment sets)")
        A, b = self.set_of(0 if segment is None else segment)
        ok = np.all(A @ z <= b + tol * np.maximum(1.0, np.abs(b)))
        pc = self.problem
        return bool(ok and np.all(pc.C_A @ z <= pc.C_b + tol * np.maximum(1.0, np.abs(pc.C_b))))


def set_extent(
    A: np.ndarray, b: np.ndarray, C_A: np.ndarray, C_b: np.ndarray, c: np.ndarray
) -> float:
    """``max |c' z|`` over ``{A z <= b} ∩ {C_A z <= C_b}``.

    Raises
    ------
    NotCertifiableError
        When the set is empty or unbounded along ``c``.
    """
    X = Polytope(np.vstack([A, C_A]), np.concatenate([b, C_b]))
    h = X.support(np.vstack([c, -c]))
    if not np.all(np.isfinite(h)):
        raise NotCertifiableError(
            f"extent LP failed: the set is {'unbounded' if np.any(h > 0) else 'empty'} along {c}"
        )
    return float(np.max(h))


def verify_axis(
    problem: AxisProblem, A: np.ndarray, b: np.ndarray,
    witness: tuple[tuple[np.ndarray, np.ndarray], ...] | None = None, witness_first: bool = False,
    vertex_check: bool = True,
) -> dict[str, Any]:
    """Run the independent verifier on every model of the axis (result as plain data).

    Two independent checks (docs/theory.md §6.6, §6.7): the vertex check, and with a witness the
    facet-by-facet check of the witness feedback (no vertex enumeration; it can fail for a set
    that is RCI under another input law). Either passing is a proof. The vertex check runs first
    unless ``witness_first`` (a stored bank whose witness verified when it was built); the other
    runs only when the first does not pass, and its result is kept beside. ``vertex_check``
    False skips the vertex check whenever there is a witness (a set of too many dimensions for
    vertex enumeration).
    """
    args = (list(problem.systems), problem.C_A, problem.C_b, problem.S_A, problem.S_b)

    def vertices() -> dict[str, Any]:
        v = verify_rci(A, b, *args)
        return v.to_dict() | {"wall_time_s": float(v.wall_time_s), "method": "vertices"}

    def facets() -> dict[str, Any]:
        assert witness is not None
        w = verify_rci_witness(A, b, args[0], list(witness), *args[1:])
        margins = w.details.get("model_margins", [])
        viols = w.details.get("model_input_violations", [0.0] * len(margins))
        return w.to_dict() | {"wall_time_s": float(w.wall_time_s), "method": "witness",
                              "failing_models": [i for i, (mg, vi) in enumerate(
                                  zip(margins, viols, strict=True)) if mg < -w.tol or vi > w.tol]}

    if witness is None:
        return vertices()
    if not vertex_check:
        return facets()
    first, second = (facets, vertices) if witness_first else (vertices, facets)
    out = first()
    if out["passed"]:
        return out
    other = second()
    if other["passed"]:
        return other | {"other_check": out}
    out = out | {"other_check": other}
    if out["worst_model"] is None:
        # no result points at a model (vertex enumeration failed): take the witness's worst
        out["worst_model"] = other["worst_model"]
    return out


def _designed_gains(problem: AxisProblem, indices: Sequence[int], per_model: bool, scale: float
                    ) -> list[tuple[np.ndarray, np.ndarray]]:
    """The witness of each model ``indices``: the tracking gain (one common gain, or one per model,
    with ``R`` scaled by ``scale``) as a witness of the model's system (with delay: applied to the
    one-step prediction)."""
    gd = problem.gain_design
    assert gd is not None
    common = None if per_model else tracking_gain(
        problem.models[gd.model_index], gd.vel_idx, gd.ref_idx, gd.Q, gd.R * scale)
    out = []
    for i in indices:
        K, K_a = common if common is not None else tracking_gain(
            problem.models[i], gd.vel_idx, gd.ref_idx, gd.Q, gd.R * scale)
        out.append(problem.witness_of(i, K, K_a))
    return out


def _weightings(first: tuple[bool, float] | None) -> list[tuple[bool, float]]:
    """The witness weightings in the order they are tried: one common gain, then one per model,
    each over :data:`R_SCALES`; ``first`` (the one that held the previous round's models) leads."""
    order = [(pm, sc) for pm in (False, True) for sc in R_SCALES]
    if first is not None and first in order:
        order.remove(first)
        order.insert(0, first)
    return order


def _inner_seed(
    problem: AxisProblem, active: list[int], S: Polytope, C: Polytope,
    first: tuple[bool, float] | None = None,
) -> RCIResult:
    """The closed-loop invariant set of the LQR witness on the models ``active``.

    The feedback is only a witness for the inner set: if the nominal LQR is too aggressive for
    the input limits (or too soft for the disturbance), try softer and stiffer weightings; if one
    gain for all models cannot hold them (a wide head range changes the coupling), give each
    model its own gain and feedforward (the set stays one set, RCI for every model). ``first``
    is tried first: when models join the computation after a failed verification, the weighting
    that held the others usually holds them too, and a weighting that fails costs a long
    iteration before its set empties (12 s of the delayed beam's 39 s on the shipped circle).
    """
    systems = [problem.systems[i] for i in active]
    gd = problem.gain_design
    if gd is None:
        return rpi_inner(systems, S, C, K=problem.K, K_a=problem.K_a,
                         merge_loss=problem.merge_loss)
    seed: RCIResult | None = None
    for per_model, scale in _weightings(first):
        gains = _designed_gains(problem, active, per_model, scale)
        K = [g[0] for g in gains]
        K_a = [g[1] for g in gains]
        seed = rpi_inner(systems, S, C, K=K, K_a=K_a, merge_loss=problem.merge_loss)
        if seed.status == "converged":
            seed.info["R_scale"] = scale
            seed.info["per_model_gains"] = per_model
            return seed
    assert seed is not None  # R_SCALES is not empty
    return seed


def witness_gains(problem: AxisProblem, seed: RCIResult
                  ) -> tuple[tuple[np.ndarray, np.ndarray], ...] | None:
    """The inner set's feedback for every model of the axis (``None`` without a gain design).

    A common gain serves every model; per-model gains are designed for every model with the
    weights that made the seed converge (those of models outside the computation are what the
    verifier then checks, like the models themselves).
    """
    if problem.gain_design is None or "R_scale" not in seed.info:
        return None
    return tuple(_designed_gains(problem, range(len(problem.models)),
                                 bool(seed.info.get("per_model_gains")),
                                 float(seed.info["R_scale"])))


def _compute_once(
    problem: AxisProblem, active: list[int], S: Polytope, C: Polytope, algorithm: str,
    grow_iterations: int, first: tuple[bool, float] | None = None,
) -> tuple[RCIResult, RCIResult]:
    """One computation of the axis set on the models ``active`` (not yet verified): the result
    and the inner seed it started from (the same object when the inner set is the result);
    ``first`` as for :func:`_inner_seed`."""
    systems: list[LinearSystem] = [problem.systems[i] for i in active]
    seed = _inner_seed(problem, active, S, C, first)
    res = seed
    if seed.status != "converged" and algorithm != "max":
        # no weighting converged: say so, since the message (and its iteration count) is only
        # the last weighting's
        tried = "" if problem.gain_design is None else (
            f"none of the {len(_weightings(first))} witness weightings converged; the last: ")
        raise NotCertifiableError(
            f"{problem.axis}-axis: no inner invariant set for these tolerances "
            f"({tried}{seed.status}: {seed.message})"
        )
    if algorithm == "grow" and grow_iterations > 0:
        grown = grow_rci(systems, S, seed, C=C, max_iter=grow_iterations,
                         facet_cap=GROW_FACET_CAP)
        if grown.rci and grown.status in ("converged", "stopped"):
            res = grown
    elif algorithm == "max":
        res = max_rci(systems, S, C=C)
        if not res.rci:
            raise NotCertifiableError(f"{problem.axis}-axis: maximal RCI iteration: {res.message}")
    return res, seed


def compute_axis(
    problem: AxisProblem, algorithm: str, grow_iterations: int, verify_set: bool = True
) -> AxisSet:
    """Compute and independently verify one axis' set.

    Parameters
    ----------
    problem : AxisProblem
        The axis problem.
    algorithm : str
        ``"rpi"``, ``"grow"`` (RPI seed, then inside-out growth) or ``"max"``.
    grow_iterations : int
        Growth iterations for ``"grow"``.
    verify_set : bool
        Run the verifier (False only for the existence trials of the tolerance search).

    Raises
    ------
    NotCertifiableError
        When no verified set results.
    """
    S = Polytope(problem.S_A, problem.S_b)
    C = Polytope(problem.C_A, problem.C_b)
    # Compute with a few models (the ends and the middle of the head range), verify with all:
    # the verifier is the arbiter, and a model that fails it is added before recomputing.
    n_mod = len(problem.systems)
    active = sorted({0, n_mod // 2, n_mod - 1})
    t0 = time.perf_counter()
    rounds = 0
    first: tuple[bool, float] | None = None
    while True:
        rounds += 1
        res, seed = _compute_once(problem, active, S, C, algorithm, grow_iterations, first)
        if "R_scale" in seed.info:
            first = (bool(seed.info["per_model_gains"]), float(seed.info["R_scale"]))
        P = res.P.minimal(C)
        A, b = np.array(P.A), np.array(P.b)
        # only the inner set itself is held by its seed's feedback
        witness = witness_gains(problem, seed) if res is seed else None
        if not verify_set:
            # existence trials of the tolerance search only: nothing unverified is ever stored
            ver: dict[str, Any] = {
                "passed": True, "worst_margin": float("nan"), "message": "not verified",
            }
            break
        # vertex counts explode with the dimension: a set with delay states is checked by its
        # witness first (docs/theory.md §6.7)
        low_dim = problem.n <= VERTEX_CHECK_MAX_DIM
        ver = verify_axis(problem, A, b, witness, witness_first=not low_dim, vertex_check=low_dim)
        if ver["passed"] or len(active) == n_mod:
            break
        # the models some check failed on join the computation
        bad = set()
        for r in (ver, ver.get("other_check", {})):
            bad |= {int(i) for i in r.get("failing_models", [])}
        if ver.get("worst_model") is not None:
            bad.add(int(ver["worst_model"]))
        if not bad - set(active):
            break
        active = sorted(set(active) | bad)
    if ver.get("method") != "witness":
        witness = None  # a witness is stored only when it verifies
    wall = time.perf_counter() - t0
    if not ver["passed"]:
        raise NotCertifiableError(
            f"{problem.axis}-axis set failed independent verification: {ver['message']} "
            f"(worst margin {ver['worst_margin']})"
        )
    ver = ver | {"models_in_computation": active, "computation_rounds": rounds}
    extents = axis_extents(problem, A, b)
    return AxisSet(
        problem=problem,
        A=A,
        b=b,
        algorithm=res.algorithm,
        status=res.status,
        iterations=res.iterations,
        facets=tuple(res.facets),
        wall_time_s=wall,
        verification=ver,
        extents=extents,
        witness=witness,
    )


def compute_segmented_axis(problem: AxisProblem, verify_set: bool = True,
                           common_failure: str = "", n_jobs: int = 1) -> AxisSet:
    """Per-segment sets with verified hand-overs (docs/theory.md §7.2), as an :class:`AxisSet`.

    Parameters
    ----------
    problem : AxisProblem
        The beam problem (one model and one ``segment_S`` per segment).
    verify_set : bool
        Run the verifier (False only for the existence trials of the tolerance search).
    common_failure : str
        Why the common set was not used (kept in the verification record).
    n_jobs : int
        Worker processes over the segments (the sets do not depend on it).

    Raises
    ------
    NotCertifiableError
        When no verified per-segment sets result.
    """
    seg = segmented_sets(problem, verify_set, n_jobs)
    centre = len(seg.sets) // 2
    A, b = seg.sets[centre]
    ver = seg.verification | {"common_set": common_failure or "not tried"}
    return AxisSet(
        problem=problem, A=A, b=b, algorithm="rpi_switched", status="converged",
        iterations=int(seg.info["rounds"]), facets=tuple(seg.info["facets"]),
        wall_time_s=float(seg.info["wall_time_s"]), verification=ver,
        extents=axis_extents(problem, A, b, seg.sets), witness=seg.witness,
        segments=seg.sets, successors=seg.successors,
    )


# ---- the pair ------------------------------------------------------------------------------


@dataclass(frozen=True)
class SetPair:
    """The verified head and beam sets of a scenario, and what they certify.

    Attributes
    ----------
    head, beam : AxisSet
        The verified sets of the head axis and of the beam axes.
    allocation : Allocation
        How the tolerances were split into set constraints.
    bounds : CertifiedBounds
        The error bounds the sets certify.
    consistency : Consistency
        The cross-checks between the axes.
    key : str
        Hash of everything that went into the computation (cache key).
    grid : SegmentGrid
        The head-position segments of the beam models.
    budget : ForceBudget or None
        The force budget the sets' W was computed from (None only for a pair built by hand).
    """

    head: AxisSet
    beam: AxisSet
    allocation: Allocation
    bounds: CertifiedBounds
    consistency: Consistency
    key: str
    grid: SegmentGrid
    budget: ForceBudget | None = None


def compute_pair(
    scenario: SetScenario,
    machine: Machine,
    eps_x: float | None = None,
    eps_y: float | None = None,
    progress: Callable[[str], object] | None = None,
    verify_sets: bool = True,
    n_jobs: int = 1,
    envelope_hint: Envelope | None = None,
) -> SetPair:
    """Compute, verify and cross-check the head and beam sets of a scenario.

    Parameters
    ----------
    scenario : Scenario
        The scenario (any object with the fields of :class:`~mpc_gantry.sets.problems.SetScenario`).
    machine : Machine
        The machine.
    eps_x, eps_y : float, optional
        Override the scenario's tracking tolerances [m] (used by the tolerance search).
    progress : callable, optional
        ``progress(message)`` for long steps.
    verify_sets : bool
        Run the verifier (False only for the existence trials of the tolerance search; such a
        pair must not be stored).
    n_jobs : int
        Worker processes over the segments of per-segment beam sets (joblib); the pair does not
        depend on it.
    envelope_hint : Envelope, optional
        A guess of the sets' speeds, angle and rate (the extents of a nearby pair: the margin
        search passes the last certified trial's). The budget is bounded over it (never beyond
        the constraints' envelope) and the sets computed for that W are kept only when they pass
        the fixed-point check; otherwise the pair is computed without the hint.

    Raises
    ------
    InputError
        For ``n_jobs`` below 1.
    NotCertifiableError
        When a set does not exist for the tolerances, fails verification, or the axes'
        assumptions about each other do not hold.
    """
    if not isinstance(n_jobs, int) or n_jobs < 1:
        raise InputError("n_jobs", n_jobs, "an integer >= 1")
    say = progress or (lambda msg: None)
    sm = scenario_models(scenario, machine)
    grid = sm.grid
    e_meas, budget, alloc = scenario_allocation(scenario, machine, sm, eps_x, eps_y)
    run = _PairRun(scenario, machine, sm, alloc, e_meas, verify_sets, n_jobs, say)
    hinted = None
    if envelope_hint is not None:
        # the budget over a guess (never beyond the constraints' envelope), kept only when its
        # sets stay inside the guess: the check decides, the guess is only a starting point
        used = budget.envelope
        guess = dataclasses.replace(used, source="a guess checked against the computed sets",
                                    **extent_fields(used, envelope_hint))
        guessed = force_budget(sm.cp, machine.uncertainty, guess, budget.safety_factor)
        hinted = run.checked(guessed, "envelope hint", "computed without it")
        if hinted is not None:
            budget = guessed
    if hinted is not None:
        head, beam, consistency, bounds = hinted
    else:
        head, beam = run.sets(budget)
        consistency, bounds = pair_evidence(machine, sm, budget, head, beam)
    if not consistency.ok:
        bad = [k for k, c in consistency.checks.items() if not c["ok"]]
        raise NotCertifiableError(
            "the axes' sets make assumptions about each other that do not hold: " + ", ".join(bad)
        )
    for r in range(scenario.sets.budget_rounds):
        # the budget bounded over the sets' own extents instead of their constraints; the sets
        # are recomputed for its smaller W with the same constraints (a round is kept only if
        # its sets exist and pass the fixed-point check themselves; docs/theory.md §5.4)
        smaller = budget_over_sets(machine, sm, budget, head, beam, BUDGET_ROUND_ROOM)
        if all(smaller.total(a) > (1.0 - BUDGET_ROUND_GAIN) * budget.total(a) for a in CHANNELS):
            say(f"budget round {r + 1}: W shrinks by less than {BUDGET_ROUND_GAIN:.0%}; done")
            break
        say(f"budget round {r + 1}: the sets recomputed for the budget over their extents")
        kept = run.checked(smaller, f"budget round {r + 1}", "the previous round's are kept")
        if kept is None:
            break
        (head, beam, consistency, bounds), budget = kept, smaller
    return SetPair(
        head=head,
        beam=beam,
        allocation=alloc,
        bounds=bounds,
        consistency=consistency,
        key=design_key(scenario, machine),
        grid=grid,
        budget=budget,
    )


@dataclass(frozen=True)
class _PairRun:
    """What every set computation of one ``compute_pair`` call shares: only the budget (and so
    W) differs between the first computation, an envelope hint and the budget rounds."""

    scenario: SetScenario
    machine: Machine
    sm: ScenarioModels
    alloc: Allocation
    e_meas: float
    verify_sets: bool
    n_jobs: int
    say: Callable[[str], object]

    def sets(self, budget: ForceBudget) -> tuple[AxisSet, AxisSet]:
        """The head set, then the beam set (common, or per segment when no common one
        exists), for the W of ``budget``."""
        sc, st, sm, say = self.scenario, self.scenario.sets, self.sm, self.say
        cp, grid = sm.cp, sm.grid
        say("head-axis set")
        delay, frac = delay_samples(self.machine), delay_fraction(self.machine)
        head = compute_axis(
            head_problem_for(sc, sm, self.alloc, budget, self.e_meas, delay, frac),
            st.algorithm, st.grow_iterations, self.verify_sets)
        f_bar = head_force_bound(cp, head.extents["x_dot_m"] * MM_S)
        say(f"beam-axes set ({grid.count} segment models)")
        bp = beam_problem_for(sc, sm, self.alloc, f_bar, budget, self.e_meas, delay,
                              fraction=frac)
        try:
            beam = compute_axis(bp, st.algorithm, st.grow_iterations, self.verify_sets)
        except NotCertifiableError as exc:
            # one set for every segment model is empty over this head range: per-segment sets
            # whose hand-over between neighbours is verified (docs/theory.md §7.2)
            check_crossing(grid, head.extents["x_dot_m"] * MM_S, sc.Ts, self.e_meas)
            say(f"no common beam set ({exc}); per-segment sets with verified hand-overs")
            beam = compute_segmented_axis(bp, self.verify_sets, common_failure=str(exc),
                                          n_jobs=self.n_jobs)
        return head, beam

    def checked(self, budget: ForceBudget, what: str, instead: str
                ) -> tuple[AxisSet, AxisSet, Consistency, CertifiedBounds] | None:
        """The sets for ``budget`` with their evidence, or None (said as ``what``: ...;
        ``instead``) when they do not exist or fail the fixed-point check against it."""
        try:
            head, beam = self.sets(budget)
        except NotCertifiableError as exc:
            self.say(f"{what}: {exc}; {instead}")
            return None
        consistency, bounds = pair_evidence(self.machine, self.sm, budget, head, beam)
        if not consistency.ok:
            self.say(f"{what}: its sets fail the fixed-point check; {instead}")
            return None
        return head, beam, consistency, bounds


def pair_evidence(machine: Machine, sm: ScenarioModels, budget: ForceBudget, head: AxisSet,
                  beam: AxisSet) -> tuple[Consistency, CertifiedBounds]:
    """The consistency check and the certified bounds of a pair, from the sets' arrays.

    Used when a pair is computed and again when a stored one is loaded, so that a cached bank's
    evidence is recomputed from its arrays, never read from a stored boolean.

    Parameters
    ----------
    machine : Machine
        The machine with its declared uncertainty.
    sm : ScenarioModels
        Models and segment grid.
    budget : ForceBudget
        The budget the sets' W was computed from.
    head, beam : AxisSet
        The sets (their extents computed from their arrays).
    """
    cp = sm.cp
    consistency = check_consistency(machine, budget, head, beam,
                                    speed_errors(sm, budget, encoder_error(machine)))
    bounds = certified_bounds(
        e_head_max=head.extents["e_x"] * UM,
        theta_set_max=beam.extents["theta"] * UM,
        ey_set_max=_ey_extent(beam, sm.grid) * UM,
        d=cp.d,
        L=cp.L,
        q=2.0 * encoder_error(machine),
        x_abs_max=sm.x_abs,
        intra_sample=intra_sample_excursion(
            sm, budget, (float(head.problem.info["a_max"]), float(beam.problem.info["a_max"])),
            delay_fraction(machine),
        ),
    )
    return consistency, bounds


def axis_extents(problem: AxisProblem, A: np.ndarray, b: np.ndarray,
                 segments: Sequence[tuple[np.ndarray, np.ndarray]] | None = None
                 ) -> dict[str, float]:
    """``max |z_i|`` over ``C ∩ P`` for every reduced coordinate (scaled units).

    Parameters
    ----------
    problem : AxisProblem
        The axis problem (its reference domain and state names).
    A, b : ndarray
        The facets of ``P``.
    segments : sequence of (A, b), optional
        Per-segment sets: the extent is the largest over them (``A, b`` are then unused).
    """
    names = problem.state_names
    sets = list(segments) if segments is not None else [(A, b)]
    return {nm: max(set_extent(Ai, bi, problem.C_A, problem.C_b, np.eye(len(names))[i])
                    for Ai, bi in sets)
            for i, nm in enumerate(names)}


def _ey_extent(beam: AxisSet, grid: SegmentGrid) -> float:
    """``max |z0 - x theta|`` over the beam set at both ends of the head range (scaled); with
    per-segment sets, each set at the ends of its own segment (the head is in it while it is
    active, and the expression is linear in ``x``)."""
    ey_max = 0.0
    for s in range(grid.count if beam.segments is not None else 1):
        A, b = beam.set_of(s)
        ends = ((grid.edges[s], grid.edges[s + 1]) if beam.segments is not None
                else (grid.lo, grid.hi))
        for x in ends:
            c = np.zeros(beam.problem.n)
            c[0], c[1] = 1.0, -float(x)
            ey_max = max(ey_max, set_extent(A, b, beam.problem.C_A, beam.problem.C_b, c))
    return ey_max
