"""Computing and verifying the set pair of a scenario, and checking that the two axes agree.

:func:`compute_pair` computes the head set first (its largest speed bounds the known head force
the beam sees), then the beam set shared by every segment model, runs the independent verifier of
:mod:`invariant_sets.verify` on every model (the verifier is the arbiter: a model that fails it is
added to the computation before recomputing), re-derives the force budget from the extents of
the computed sets and checks that the budget the sets were computed for covers it
(:func:`check_consistency`, docs/theory.md §5), and returns the
certified bounds of the budget (docs/theory.md §4). Nothing unverified is returned, except by the
existence trials of the tolerance search (``verify_sets=False``), which never store a set.
"""

from __future__ import annotations

import time
from collections.abc import Callable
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
)
from mpc_gantry.errors import NotCertifiableError
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.models.budget import Allocation, CertifiedBounds, allocate, certified_bounds
from mpc_gantry.models.force_budget import CHANNELS, Envelope, ForceBudget, force_budget
from mpc_gantry.models.lti import MM_S, UM, SegmentGrid

from .problems import (
    AxisProblem,
    ScenarioModels,
    SetScenario,
    beam_problem_for,
    design_key,
    encoder_error,
    head_force_bound,
    head_problem_for,
    scenario_budget,
    scenario_models,
    tracking_gain,
)

__all__ = [
    "AxisSet",
    "Consistency",
    "SetPair",
    "axis_extents",
    "check_consistency",
    "pair_evidence",
    "set_envelope",
    "compute_axis",
    "compute_pair",
    "set_extent",
    "verify_axis",
]

#: Wall-time cap of the inside-out growth per axis [s].
GROW_TIME_BUDGET_S = 120.0
#: Scalings of the LQR input weight tried when the nominal witness gives no inner set.
R_SCALES = (1.0, 10.0, 100.0, 1000.0, 0.1)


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

    @property
    def n_facets(self) -> int:
        """Facets of ``P``."""
        return int(self.b.size)

    def contains(self, z: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether a reduced state lies in ``C ∩ P`` (scaled units).

        ``tol`` is relative to ``max(1, |b_i|)`` row by row (unlike the absolute tolerance of
        :meth:`invariant_sets.Polytope.contains`): the online checks compare logged states.
        """
        z = np.asarray(z, float)
        A, b = self.A, self.b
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


def verify_axis(problem: AxisProblem, A: np.ndarray, b: np.ndarray) -> dict[str, Any]:
    """Run the independent verifier on every model of the axis (result as plain data)."""
    out = verify_rci(
        A, b, list(problem.systems), problem.C_A, problem.C_b, problem.S_A, problem.S_b
    )
    return out.to_dict() | {"wall_time_s": float(out.wall_time_s)}


def _inner_seed(
    problem: AxisProblem, active: list[int], S: Polytope, C: Polytope
) -> RCIResult:
    """The closed-loop invariant set of the LQR witness on the models ``active``.

    The feedback is only a witness for the inner set: if the nominal LQR is too aggressive for
    the input limits (or too soft for the disturbance), try softer and stiffer weightings; if one
    gain for all models cannot hold them (a wide head range changes the coupling), give each
    model its own gain and feedforward (the set stays one set, RCI for every model).
    """
    systems = [problem.systems[i] for i in active]
    gd = problem.gain_design
    if gd is None:
        return rpi_inner(systems, S, C, K=problem.K, K_a=problem.K_a)
    seed: RCIResult | None = None
    for per_model in (False, True):
        for scale in R_SCALES:
            K: np.ndarray | list[np.ndarray]
            K_a: np.ndarray | list[np.ndarray]
            if per_model:
                gains = [tracking_gain(problem.models[i], gd.vel_idx, gd.ref_idx, gd.Q,
                                       gd.R * scale) for i in active]
                K, K_a = [g[0] for g in gains], [g[1] for g in gains]
            else:
                K, K_a = tracking_gain(problem.models[gd.model_index], gd.vel_idx, gd.ref_idx,
                                       gd.Q, gd.R * scale)
            seed = rpi_inner(systems, S, C, K=K, K_a=K_a)
            if seed.status == "converged":
                seed.info["R_scale"] = scale
                seed.info["per_model_gains"] = per_model
                return seed
    assert seed is not None  # R_SCALES is not empty
    return seed


def _compute_once(
    problem: AxisProblem, active: list[int], S: Polytope, C: Polytope, algorithm: str,
    grow_iterations: int,
) -> RCIResult:
    """One computation of the axis set on the models ``active`` (not yet verified)."""
    systems: list[LinearSystem] = [problem.systems[i] for i in active]
    seed = _inner_seed(problem, active, S, C)
    res = seed
    if seed.status != "converged" and algorithm != "max":
        raise NotCertifiableError(
            f"{problem.axis}-axis: no inner invariant set for these tolerances "
            f"({seed.status}: {seed.message})"
        )
    if algorithm == "grow" and grow_iterations > 0:
        grown = grow_rci(systems, S, seed, C=C, max_iter=grow_iterations,
                         time_budget_s=GROW_TIME_BUDGET_S)
        if grown.rci and grown.status in ("converged", "stopped"):
            res = grown
    elif algorithm == "max":
        res = max_rci(systems, S, C=C)
        if not res.rci:
            raise NotCertifiableError(f"{problem.axis}-axis: maximal RCI iteration: {res.message}")
    return res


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
    while True:
        rounds += 1
        res = _compute_once(problem, active, S, C, algorithm, grow_iterations)
        P = res.P.minimal(C)
        A, b = np.array(P.A), np.array(P.b)
        if not verify_set:
            # existence trials of the tolerance search only: nothing unverified is ever stored
            ver: dict[str, Any] = {
                "passed": True, "worst_margin": float("nan"), "message": "not verified",
            }
            break
        ver = verify_axis(problem, A, b)
        if ver["passed"] or len(active) == n_mod:
            break
        bad = ver.get("worst_model")
        if bad is None or bad in active:
            break
        active = sorted(set(active) | {int(bad)})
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
    )


# ---- the pair ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Consistency:
    """Whether each assumption one axis' set makes about the other holds, with the numbers.

    Attributes
    ----------
    checks : dict
        ``name -> {"assumed": x, "implied": y, "ok": bool, "unit": str}``.
    """

    checks: dict[str, dict[str, Any]]

    @property
    def ok(self) -> bool:
        """All assumptions hold."""
        return all(c["ok"] for c in self.checks.values())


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

    Raises
    ------
    NotCertifiableError
        When a set does not exist for the tolerances, fails verification, or the axes'
        assumptions about each other do not hold.
    """
    say = progress or (lambda msg: None)
    st = scenario.sets
    tol = scenario.tolerance
    ex = tol.eps_x if eps_x is None else eps_x
    ey = tol.eps_y if eps_y is None else eps_y
    sm = scenario_models(scenario, machine)
    cp, grid = sm.cp, sm.grid
    e_meas = encoder_error(machine)
    # The budget's quantisation argument q/2 becomes the whole reading error q/2 + n_bar.
    q_eff = 2.0 * e_meas
    alloc = allocate(ex, ey, st.theta_level, cp.d, cp.L, q_eff, sm.x_abs)
    budget = scenario_budget(scenario, machine, sm)
    say("head-axis set")
    head = compute_axis(head_problem_for(scenario, sm, alloc, budget, e_meas),
                        st.algorithm, st.grow_iterations, verify_sets)
    f_bar = head_force_bound(cp, head.extents["x_dot_m"] * MM_S)
    say(f"beam-axes set ({grid.count} segment models)")
    beam = compute_axis(beam_problem_for(scenario, sm, alloc, f_bar, budget, e_meas),
                        st.algorithm, st.grow_iterations, verify_sets)
    consistency, bounds = pair_evidence(machine, sm, budget, head, beam)
    if not consistency.ok:
        bad = [k for k, c in consistency.checks.items() if not c["ok"]]
        raise NotCertifiableError(
            "the axes' sets make assumptions about each other that do not hold: " + ", ".join(bad)
        )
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
    consistency = check_consistency(machine, budget, head, beam)
    bounds = certified_bounds(
        e_head_max=head.extents["e_x"] * UM,
        theta_set_max=beam.extents["theta"] * UM,
        ey_set_max=_ey_extent(beam, sm.grid) * UM,
        d=cp.d,
        L=cp.L,
        q=2.0 * encoder_error(machine),
        x_abs_max=sm.x_abs,
    )
    return consistency, bounds


def axis_extents(problem: AxisProblem, A: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """``max |z_i|`` over ``C ∩ P`` for every reduced coordinate (scaled units).

    Parameters
    ----------
    problem : AxisProblem
        The axis problem (its reference domain and state names).
    A, b : ndarray
        The facets of ``P``.
    """
    names = problem.models[0].state_names
    return {nm: set_extent(A, b, problem.C_A, problem.C_b, np.eye(len(names))[i])
            for i, nm in enumerate(names)}


def _ey_extent(beam: AxisSet, grid: SegmentGrid) -> float:
    """``max |z0 - x theta|`` over the beam set at both ends of the head range (scaled)."""
    ey_max = 0.0
    for x in (grid.lo, grid.hi):
        c = np.zeros(5)
        c[0], c[1] = 1.0, -x
        ey_max = max(ey_max, set_extent(beam.A, beam.b, beam.problem.C_A, beam.problem.C_b, c))
    return ey_max


def set_envelope(used: Envelope, head: AxisSet, beam: AxisSet, e_theta: float) -> Envelope:
    """The operating envelope the computed sets imply (their extents; contract and geometry as
    in the envelope the budget used).

    Parameters
    ----------
    used : Envelope
        The envelope the budget was bounded over.
    head, beam : AxisSet
        The computed sets.
    e_theta : float
        Error bound of the measured angle the sets hold [rad].
    """
    return Envelope(
        x_abs=used.x_abs,
        half_segment=used.half_segment,
        x_dot=head.extents["x_dot_m"] * MM_S,
        y_dot=beam.extents["y_dot_N"] * MM_S,
        theta=beam.extents["theta"] * UM + e_theta,
        theta_dot=beam.extents["theta_dot"] * MM_S,
        d_theta_ddot=used.d_theta_ddot,
        Ts=used.Ts,
        source="the computed sets' extents",
    )


def check_consistency(
    machine: Machine, budget: ForceBudget, head: AxisSet, beam: AxisSet
) -> Consistency:
    """The fixed-point check: the budget the sets were computed for covers the budget their
    own extents imply (docs/theory.md §5).

    The head set's W depends on the beam's angle and rate, the beam's on the head's speed, and
    both on the speeds the sets allow. The budget was bounded over an envelope; re-bounded over
    the extents of the computed sets, no channel may come out larger.

    Parameters
    ----------
    machine : Machine
        The machine with its declared uncertainty.
    budget : ForceBudget
        The budget the sets' W was computed from.
    head, beam : AxisSet
        The computed sets.
    """
    cp = machine.control_params()
    env = set_envelope(budget.envelope, head, beam, encoder_error(machine) / cp.L)
    implied = force_budget(cp, machine.uncertainty, env,
                           budget.safety_factor)
    checks = {}
    for axis, unit in CHANNELS.items():
        used, need = budget.total(axis), implied.total(axis)
        checks[f"budget {axis} covers the sets' own envelope"] = {
            "assumed": used, "implied": need, "unit": unit, "ok": need <= used * (1 + 1e-12),
        }
    return Consistency(checks=checks)
