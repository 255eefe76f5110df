"""The holding test: a scale of the declared uncertainty that no controller can certify.

The margin search finds the largest scale ``lambda*`` at which *this toolbox's* sets exist. Above
it, the question is whether a better controller could do more or whether the scenario's design
(tolerance rows, angle level, contract, feed, drive limits) cannot hold the budget's ``W`` at all.
:func:`holding_test` answers the second half with a proof: at the scale tested, a constant
disturbance of ``W`` (and a constant known input) held for a few hundred samples leaves no
trajectory inside an axis' constraints, or a disturbance that may jump between two opposite
vertices of ``W`` every few samples leaves no causal tree of trajectories inside them, so no
controller of any kind has an RCI set there (:mod:`invariant_sets.viability`; docs/theory.md
§10.3).

The test is made sound for every pair the toolbox could compute at that scale. Its budget is
bounded over the smallest envelope (the speeds at their feed limits; angle, rate and
speed-rebuild errors 0), which no set's extents go below (:func:`smallest_budget`), so its
``W`` is inside every trial's. Its tolerance rows keep only the intra-sample room that smallest
budget needs, so they are looser than every trial's. A harder problem than one without a
trajectory has none either.

:func:`contract_cover` asks the same for *every* contract ``w_contract`` between the axes (a
design variable): the head's proofs hold for every larger contract, the beam's on intervals of
contracts, each through one relaxation of all of them (docs/theory.md §10.3).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import numpy as np

from invariant_sets.polytope import Polytope
from invariant_sets.viability import HoldingResult
from invariant_sets.viability import holding_test as _hold
from invariant_sets.viability import switching_test as _switch
from mpc_gantry.errors import NotCertifiableError
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.models.budget import Allocation
from mpc_gantry.models.force_budget import ForceBudget, force_budget

from .delayed import beam_problem_for, delay_fraction, delay_samples, head_problem_for
from .envelope import apriori_envelope, encoder_error, scenario_allocation
from .problems import AxisProblem, SetScenario, head_force_bound, scenario_models


class _Verdict(Protocol):
    @property
    def proven(self) -> bool: ...


_V = TypeVar("_V", bound=_Verdict)
_S = TypeVar("_S", bound=SetScenario)

__all__ = ["ContractVerdict", "HoldingVerdict", "bisect_proven", "contract_cover",
           "holding_test", "smallest_budget", "with_contract"]

#: Samples a constant pair is held for when the reference does not move (the known input 0).
HOLD_SAMPLES = 200
#: Share of the time the reference needs to cross its speed range at full acceleration for which
#: a constant reference acceleration is held (the pair must keep the reference inside ``C``).
ACCEL_HOLD_SHARE = 0.9
#: The switching tree tried when every constant pair is held: a jump every SWITCH_DWELL samples,
#: SWITCH_DEPTH times (2**9 = 512 leaves, about 8 s for the beam). Measured on the laser's goal
#: box (docs/design-decisions.md §14): of the trees tried at the same cost, fast switching
#: proves the lowest scale (2 samples x 9 at 1.6, where 3 x 8, 3 x 9 and 10 x 6 prove nothing).
SWITCH_DWELL = 2
SWITCH_DEPTH = 9
#: Smallest and largest contract :func:`contract_cover` tries [m/s^2] (the scenario files allow
#: (0, 1000]).
CONTRACT_MIN = 1e-3
CONTRACT_MAX = 1e3
#: First ratio of the contract intervals the beam is proven on (each on one relaxed problem);
#: it is squared after a proof (up to CONTRACT_STEP_MAX) and its root taken after a failure
#: (down to CONTRACT_STEP_MIN, then the cover fails). A smaller ratio relaxes less: on the
#: laser at twice its goal box the beam's relaxation of [5.6, 6.17] m/s^2 is proven and that
#: of [5.14, 6.17] is not (its torque box falls from 430 to 400 N m).
CONTRACT_STEP = 1.2
CONTRACT_STEP_MIN = 1.01
CONTRACT_STEP_MAX = 4.0


@dataclass(frozen=True)
class HoldingVerdict:
    """The holding test of a scenario at one machine (one scale of its uncertainty).

    Attributes
    ----------
    proven : bool
        True when no controller can hold some axis' constraints against its ``W``.
    axis : str or None
        The axis the proof is about (``"x"`` or ``"y"``); None when nothing was proven, or
        when the proof is the tolerance allocation's (no room for either axis' set).
    reason : str
        What the proof shows, in words (with the constraint rows it leans on).
    result : HoldingResult or None
        The proof (its pair, horizon, slack and verified margin); None when the axis' problem
        itself cannot be posed (then ``reason`` says why no controller can meet it).
    model : int
        The segment model the proof is for (any model without a trajectory suffices).
    budget : ForceBudget
        The budget over the smallest envelope the test used.
    tested : int
        Constant pairs and switching trees tested.
    problem : AxisProblem or None
        The axis problem the proof is about (to rebuild its LP and re-check the certificate).
    """

    proven: bool
    axis: str | None
    reason: str
    result: HoldingResult | None
    model: int
    budget: ForceBudget
    tested: int
    problem: AxisProblem | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (SI where the problem's units allow; the pair in the axis'
        scaled units, as its problem states them)."""
        r = self.result
        return {
            "proven": self.proven, "axis": self.axis, "reason": self.reason, "model": self.model,
            "tested": self.tested,
            "w": None if r is None else r.w.tolist(), "a": None if r is None else r.a.tolist(),
            "horizon": None if r is None else r.horizon,
            "branches": None if r is None else r.branches.tolist(),
            "dwell": None if r is None else r.dwell,
            "depth": None if r is None else r.depth,
            "margin": None if r is None else r.margin,
            "leans_on": None if r is None else r.row_weight,
        }


def smallest_budget(scenario: SetScenario, machine: Machine, contract: float | None = None
                    ) -> ForceBudget:
    """The force budget over the smallest envelope any set pair can have: each axis' speed at
    its feed limit, the angle, the rate and the speed-rebuild errors 0.

    ``contract`` [m/s^2] replaces the scenario's ``w_contract`` as the bound on
    ``|d theta_ddot|`` the envelope carries (None: the scenario's); every term grows with it.

    The speeds: from any state of an RCI set the reference may accelerate to its speed limit
    and stay there; the tracking error stays bounded, so the plant's mean speed over that run
    tends to the limit, and the set (closed) holds a state at least that fast. Every term is a
    product of non-negative factors that grow with the envelope, so this budget is inside that
    of every set pair of the machine.
    """
    sm = scenario_models(scenario, machine)
    v_max = scenario.feed.v_max
    # the a-priori envelope without speed-rebuild errors (its positions then include the least
    # travel), its extents brought down to the smallest: no fixed point to iterate
    hold = 1.0 + delay_fraction(machine)
    env = dataclasses.replace(
        apriori_envelope(scenario, sm, encoder_error(machine), hold_samples=hold),
        x_dot=float(v_max[0]), y_dot=float(v_max[1]), theta=0.0, theta_dot=0.0,
        source="the smallest envelope (the holding test)")
    if contract is not None:
        env = dataclasses.replace(env, d_theta_ddot=float(contract))
    return force_budget(sm.cp, machine.uncertainty, env, scenario.sets.safety_factor)


def _pairs(problem: AxisProblem, i: int, Ts: float) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """The constant pairs tried on model ``i``: every vertex of W with the known input 0, and
    with the reference acceleration (the first known input) at either end of its box, held for
    :data:`ACCEL_HOLD_SHARE` of the time the reference takes to cross its speed range."""
    s = problem.systems[i]
    Wv = np.array(Polytope(s.W_A, s.W_b).vertices())
    scale = np.max(np.abs(Wv), axis=0)
    scale = np.where(scale > 0.0, scale, 1.0)
    _, keep = np.unique(np.round(Wv / scale, 6), axis=0, return_index=True)
    Wv = Wv[np.sort(keep)]
    out = [(w, np.zeros(s.p), HOLD_SAMPLES) for w in Wv]
    a_ref = float(s.a_max[0])
    v_span = float(2.0 * problem.C_b[0]) if problem.C_b.size else 0.0
    if a_ref > 0.0 and v_span > 0.0:
        # the reference speed is in mm/s and its acceleration in m/s^2 (problems' scaled units)
        n_acc = int(ACCEL_HOLD_SHARE * v_span * 1e-3 / (a_ref * Ts))
        if n_acc >= 1:
            for sign in (1.0, -1.0):
                a = np.zeros(s.p)
                a[0] = sign * a_ref
                out += [(w, a, n_acc) for w in Wv]
    return out


def _farthest(Wv: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The vertex of ``W`` farthest from ``v`` (in the scaled units): the branch a switch to
    hurts most, for a symmetric ``W`` the opposite vertex."""
    return Wv[int(np.argmax(np.linalg.norm(Wv - v, axis=1)))]


def _test_axis(problem: AxisProblem, Ts: float, switching: bool
               ) -> tuple[HoldingResult | None, int, int]:
    """The first proof on the axis' ends-and-middle models (each model's set, common or its
    segment's own, must be RCI for it), else the pair closest to one.

    The constant pairs come first (cheap); then, per model, the switching tree between the
    vertex whose constant test came closest to a proof and the vertex farthest from it.
    """
    n = len(problem.systems)
    C = Polytope(problem.C_A, problem.C_b) if problem.C_A.size else None
    tested = 0
    closest: dict[int, HoldingResult] = {}  # per model, the constant pair closest to a proof
    models = sorted({0, n // 2, n - 1})

    def S_of(i: int) -> Polytope:
        # a per-segment set (theory §7.2) has the looser rows of its own interval: the proof
        # must hold for those, and then holds for the common set's tighter rows too
        return (Polytope(*problem.segment_S[i]) if problem.segment_S
                else Polytope(problem.S_A, problem.S_b))

    for i in models:
        S = S_of(i)
        for w, a, horizon in _pairs(problem, i, Ts):
            tested += 1
            r = _hold(problem.systems[i], S, C, w, a, horizon)
            if r.proven:
                return r, i, tested
            if i not in closest or r.slack > closest[i].slack:
                closest[i] = r
    tried = [(closest[i], i) for i in models]
    if switching:
        for i in models:
            s = problem.systems[i]
            Wv = np.array(Polytope(s.W_A, s.W_b).vertices())
            v = closest[i].w
            branches = np.vstack([v, _farthest(Wv, v)])
            tested += 1
            r = _switch(s, S_of(i), C, branches, np.zeros(s.p), SWITCH_DWELL, SWITCH_DEPTH)
            if r.proven:
                return r, i, tested
            tried.append((r, i))
    # the first of the largest slack, in the order tried
    r, i = max(tried, key=lambda ri: ri[0].slack)
    return r, i, tested


def _leans(r: HoldingResult, problem: AxisProblem) -> str:
    """The constraints the proof leans on, in words: the rows of one name (a box's two sides)
    summed, the three heaviest."""
    names = problem.state_names
    shares: dict[str, float] = {}
    for key, share in r.row_weight.items():
        fam, idx = key[0], int(key[1:])
        if fam == "S":
            j = int(np.argmax(np.abs(problem.S_A[idx])))
            what = f"the {names[j]} row"
        elif fam == "U":
            what = "the input limits"
        elif fam == "Y":
            what = "the contract on d theta_ddot" if problem.axis == "y" else "a mixed row"
        else:
            what = "the reference domain"
        shares[what] = shares.get(what, 0.0) + share
    top = sorted(shares.items(), key=lambda kv: -kv[1])[:3]
    return ", ".join(f"{what} ({share:.0%})" for what, share in top)


def _problems(scenario: SetScenario, machine: Machine, budget: ForceBudget, alloc: Allocation
              ) -> tuple[Callable[[], AxisProblem], Callable[[], AxisProblem]]:
    """The head and the beam problem builders at this budget and allocation."""
    sm = scenario_models(scenario, machine)
    e_meas = encoder_error(machine)
    delay, frac = delay_samples(machine), delay_fraction(machine)

    def head() -> AxisProblem:
        return head_problem_for(scenario, sm, alloc, budget, e_meas, delay, frac)

    def beam() -> AxisProblem:
        f_bar = head_force_bound(sm.cp, scenario.feed.v_max[0])
        return beam_problem_for(scenario, sm, alloc, f_bar, budget, e_meas, delay,
                                fraction=frac)

    return head, beam


def _axis_verdict(axis: str, build: Callable[[], AxisProblem], Ts: float, switching: bool,
                  budget: ForceBudget, tested: int) -> HoldingVerdict:
    """The holding test of one axis' problem (a problem that cannot be posed is a proof)."""
    name = "head" if axis == "x" else "beam"
    try:
        problem = build()
    except NotCertifiableError as exc:
        return HoldingVerdict(True, axis, f"the {name}'s problem cannot be posed: {exc}", None,
                              0, budget, tested)
    r, i, k = _test_axis(problem, Ts, switching)
    tested += k
    if r is not None and r.proven:
        what = ("a constant disturbance of W" if r.depth == 1 else
                f"a disturbance switching between two vertices of W every {r.dwell} samples "
                f"({r.depth} switches, inputs chosen before each switch is known)")
        return HoldingVerdict(True, axis, f"no {name} trajectory holds {what}: "
                              + _leans(r, problem), r, i, budget, tested, problem)
    return HoldingVerdict(False, None, "every pair tried has a trajectory (the test is only a "
                          "necessary condition)", r, i, budget, tested, problem)


def holding_test(scenario: SetScenario, machine: Machine, switching: bool = True
                 ) -> HoldingVerdict:
    """Whether no controller can hold the scenario's constraints at this machine's uncertainty.

    Parameters
    ----------
    scenario : SetScenario
        The scenario (its design: tolerances, angle level, contract, feed, segments).
    machine : Machine
        The machine with the declared uncertainty to test (scaled by the caller).
    switching : bool
        Also try the switching tree (:data:`SWITCH_DWELL`, :data:`SWITCH_DEPTH`) where every
        constant pair is held: a stronger test, about 8 s per beam model.

    Returns
    -------
    HoldingVerdict
        ``proven`` with the proof, or not (the test is only a necessary condition: not proven
        says nothing about whether sets exist).
    """
    sm = scenario_models(scenario, machine)
    budget = smallest_budget(scenario, machine)
    try:
        _, _, alloc = scenario_allocation(scenario, machine, sm, budget=budget)
    except NotCertifiableError as exc:
        return HoldingVerdict(True, None, f"the tolerances leave no room for any set: {exc}",
                              None, 0, budget, 0)
    head, beam = _problems(scenario, machine, budget, alloc)
    v = _axis_verdict("x", head, scenario.Ts, switching, budget, 0)
    if v.proven:
        return v
    return _axis_verdict("y", beam, scenario.Ts, switching, budget, v.tested)


def _head_edge(head_at: Callable[[float], HoldingVerdict], start: float, rel_tol: float
               ) -> tuple[float, float | None, HoldingVerdict] | HoldingVerdict:
    """The smallest contract with a head proof, bracketed to ``rel_tol`` by doubling or halving
    from ``start`` then bisection: (proven contract, the largest one tried without a proof or
    None, the proof); or the last verdict when nothing is proven up to :data:`CONTRACT_MAX`."""
    hi = start
    top = head_at(hi)
    lo: float | None = None
    while not top.proven:
        if hi >= CONTRACT_MAX:
            return top
        lo, hi = hi, min(2.0 * hi, CONTRACT_MAX)
        top = head_at(hi)
    if lo is None:  # proven at the start: look below it
        while hi > CONTRACT_MIN:
            cand = max(hi / 2.0, CONTRACT_MIN)
            v = head_at(cand)
            if not v.proven:
                lo = cand
                break
            hi, top = cand, v
    if lo is not None:
        lo, hi, top = bisect_proven(head_at, lo, hi, top, rel_tol)
    return hi, lo, top


def bisect_proven(test: Callable[[float], _V], lo: float, hi: float, proof: _V, rel_tol: float
                  ) -> tuple[float, float, _V]:
    """Narrow the bracket (``lo`` not proven, ``hi`` proven by ``proof``; both > 0) by
    geometric bisection until its relative width is at most ``rel_tol``.

    ``test(x)`` returns a verdict with ``proven``; the result is ``(lo, hi, proof of hi)``.
    """
    while (hi - lo) / hi > rel_tol:
        mid = math.sqrt(lo * hi)
        v = test(mid)
        if v.proven:
            hi, proof = mid, v
        else:
            lo = mid
    return lo, hi, proof


def with_contract(scenario: _S, contract: float) -> _S:
    """The scenario with another contract ``w_contract`` [m/s^2] between the axes (the rest of
    its design unchanged)."""
    return dataclasses.replace(scenario,  # type: ignore[type-var]
                               sets=dataclasses.replace(scenario.sets, w_contract=contract))


@dataclass(frozen=True)
class ContractVerdict:
    """Whether *every* contract between the axes is out of reach (:func:`contract_cover`).

    Attributes
    ----------
    proven : bool
        True when no controller can hold the constraints for any ``w_contract``.
    contract : float or None
        The contract [m/s^2] where the head's proof starts: it holds for every larger one;
        the beam's intervals cover the ones below. None when no head proof was found up to
        :data:`CONTRACT_MAX`.
    below : float or None
        The largest contract tried without a head proof [m/s^2] (None when even
        :data:`CONTRACT_MIN` has one).
    head : HoldingVerdict
        The head's proof at ``contract`` (or its last verdict when there is none).
    beam : tuple of (float, float, HoldingVerdict)
        The beam's proof on each contract interval ``[lo, hi]``, from the top down and
        contiguous (then, when ``proven`` is False, the interval that failed at the smallest
        ratio).
    reason : str
        What was shown, in words.
    tested : int
        Holding tests run.
    """

    proven: bool
    contract: float | None
    below: float | None
    head: HoldingVerdict
    beam: tuple[tuple[float, float, HoldingVerdict], ...]
    reason: str
    tested: int

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (contracts in m/s^2)."""
        return {"proven": self.proven, "contract": self.contract, "below": self.below,
                "reason": self.reason, "tested": self.tested,
                "head": self.head.to_dict(),
                "beam": [{"contracts": [lo, hi], "proven": v.proven, "reason": v.reason,
                          "depth": None if v.result is None else v.result.depth}
                         for lo, hi, v in self.beam]}


def contract_cover(scenario: SetScenario, machine: Machine, rel_tol: float = 0.05,
                   switching: bool = True) -> ContractVerdict:
    """Whether no controller can hold the scenario's constraints *whatever* the contract
    ``w_contract`` between the axes (a design variable: docs/theory.md §10.3).

    The head's problem only gets harder as the contract grows (its ``W`` carries the contract,
    its rows the room that needs), so a head proof at ``c`` holds for every contract above;
    the smallest contract with one is found by bisection (cheap: the head is a 3-state
    problem). The beam's contract rows get looser as the contract grows, but its ``W`` grows
    too (the head-mass coupling over ``theta_ddot``), so the contracts below are covered by
    contiguous intervals ``[c / ratio, c]`` from the top down, each proven on one relaxation of
    all its contracts: the ``W`` and tolerance rows of its lower end with the contract rows of
    its upper end (the ratio adapts: :data:`CONTRACT_STEP`). Where an interval's problem cannot
    even be posed (the disturbance alone breaks the contract), the rest down to 0 is tried as
    one interval. When the intervals reach 0, every contract is out of reach.

    Parameters
    ----------
    scenario : SetScenario
        The scenario (its contract is replaced).
    machine : Machine
        The machine with the declared uncertainty to test.
    rel_tol : float
        Relative width of the bracket on the head's smallest proven contract.
    switching : bool
        Also try the switching trees (as for :func:`holding_test`).

    Returns
    -------
    ContractVerdict
    """
    sm = scenario_models(scenario, machine)
    tested = 0

    def axis_at(axis: str, c_budget: float, c_rows: float) -> HoldingVerdict:
        """One axis' test with the budget and tolerance rows of contract ``c_budget`` and the
        contract rows of ``c_rows``."""
        nonlocal tested
        tested += 1
        budget = smallest_budget(scenario, machine, contract=c_budget)
        try:
            _, _, alloc = scenario_allocation(scenario, machine, sm, budget=budget)
        except NotCertifiableError as exc:
            return HoldingVerdict(True, axis, f"the tolerances leave no room: {exc}", None, 0,
                                  budget, 0)
        head, beam = _problems(with_contract(scenario, c_rows), machine, budget, alloc)
        return _axis_verdict(axis, head if axis == "x" else beam, scenario.Ts, switching,
                             budget, 0)

    def head_at(c: float) -> HoldingVerdict:
        return axis_at("x", c, c)

    edge = _head_edge(head_at, float(scenario.sets.w_contract), rel_tol)
    if isinstance(edge, HoldingVerdict):
        return ContractVerdict(False, None, CONTRACT_MAX, edge, (), "the head holds every "
                               f"contract up to {CONTRACT_MAX:g} m/s^2 (nothing proven)", tested)
    hi, lo, top = edge
    beam: list[tuple[float, float, HoldingVerdict]] = []
    c_top, ratio, jump = hi, CONTRACT_STEP, False
    while c_top > 0.0:
        # after an interval whose problem cannot be posed, try everything below at once
        c_low = 0.0 if jump or c_top / ratio <= CONTRACT_MIN else c_top / ratio
        bv = axis_at("y", c_low, c_top)
        if bv.proven:
            beam.append((c_low, c_top, bv))
            c_top, jump = c_low, bv.result is None
            if bv.result is not None:
                ratio = min(ratio * ratio, CONTRACT_STEP_MAX)
        elif jump:
            jump = False  # the rest at once was posable: go on interval by interval
        elif ratio > CONTRACT_STEP_MIN:
            ratio = max(math.sqrt(ratio), CONTRACT_STEP_MIN)
        else:
            beam.append((c_low, c_top, bv))
            return ContractVerdict(False, hi, lo, top, tuple(beam), "the head is proven out of "
                                   f"reach from {hi:.3g} m/s^2 up, the beam not for contracts "
                                   f"in [{c_low:.3g}, {c_top:.3g}] m/s^2 (nothing proven for "
                                   "every contract)", tested)
    posed = [(a, b, v) for a, b, v in beam if v.result is not None]
    what = (f"up to it the beam ({posed[0][2].reason}, and so on in {len(posed)} intervals "
            f"down to {posed[-1][0]:.3g} m/s^2; below, its problem cannot be posed)") if posed \
        else "up to it the beam's problem cannot be posed"
    return ContractVerdict(True, hi, lo, top, tuple(beam), f"every contract is out of reach: "
                           f"from {hi:.3g} m/s^2 up the head ({top.reason}), {what}", tested)
