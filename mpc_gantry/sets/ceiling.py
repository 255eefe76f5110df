"""The holding test: a scale of the declared uncertainty that no controller can certify.

The margin search finds the largest scale ``lambda*`` at which *this toolbox's* sets exist. Above
it, the question is whether a better controller could do more or whether the scenario's design
(tolerance rows, angle level, contract, feed, drive limits) cannot hold the budget's ``W`` at all.
:func:`holding_test` answers the second half with a proof: at the scale tested, a constant
disturbance of ``W`` (and a constant known input) held for a few hundred samples leaves no
trajectory inside an axis' constraints, so no controller of any kind has an RCI set there
(:mod:`invariant_sets.viability`; docs/theory.md §10.2).

The test is made sound for every pair the toolbox could compute at that scale. Its budget is
bounded over the smallest envelope (the speeds at their feed limits; angle, rate and
speed-rebuild errors 0), which no set's extents go below (:func:`smallest_budget`), so its
``W`` is inside every trial's. Its tolerance rows keep only the intra-sample room that smallest
budget needs, so they are looser than every trial's. A harder problem than one without a
trajectory has none either.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from invariant_sets.polytope import Polytope
from invariant_sets.viability import HoldingResult
from invariant_sets.viability import holding_test as _hold
from mpc_gantry.errors import NotCertifiableError
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.models.force_budget import ForceBudget, force_budget

from .delayed import beam_problem_for, delay_fraction, delay_samples, head_problem_for
from .envelope import apriori_envelope, encoder_error, scenario_allocation
from .problems import AxisProblem, SetScenario, head_force_bound, scenario_models

__all__ = ["HoldingVerdict", "holding_test", "smallest_budget"]

#: Samples a constant pair is held for when the reference does not move (the known input 0).
HOLD_SAMPLES = 200
#: Share of the time the reference needs to cross its speed range at full acceleration for which
#: a constant reference acceleration is held (the pair must keep the reference inside ``C``).
ACCEL_HOLD_SHARE = 0.9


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
        Pairs tested.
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
            "margin": None if r is None else r.margin,
            "leans_on": None if r is None else r.row_weight,
        }


def smallest_budget(scenario: SetScenario, machine: Machine) -> ForceBudget:
    """The force budget over the smallest envelope any set pair can have: each axis' speed at
    its feed limit, the angle, the rate and the speed-rebuild errors 0.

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


def _test_axis(problem: AxisProblem, Ts: float) -> tuple[HoldingResult | None, int, int]:
    """The first proof on the axis' ends-and-middle models (each model's set, common or its
    segment's own, must be RCI for it), else the pair closest to one."""
    n = len(problem.systems)
    C = Polytope(problem.C_A, problem.C_b) if problem.C_A.size else None
    tested = 0
    best: tuple[HoldingResult | None, int] = (None, 0)
    for i in sorted({0, n // 2, n - 1}):
        # a per-segment set (theory §7.2) has the looser rows of its own interval: the proof
        # must hold for those, and then holds for the common set's tighter rows too
        S = Polytope(*problem.segment_S[i]) if problem.segment_S else Polytope(problem.S_A,
                                                                               problem.S_b)
        for w, a, horizon in _pairs(problem, i, Ts):
            tested += 1
            r = _hold(problem.systems[i], S, C, w, a, horizon)
            if r.proven:
                return r, i, tested
            if best[0] is None or r.slack > best[0].slack:
                best = (r, i)
    return best[0], best[1], tested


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


def holding_test(scenario: SetScenario, machine: Machine) -> HoldingVerdict:
    """Whether no controller can hold the scenario's constraints at this machine's uncertainty.

    Parameters
    ----------
    scenario : SetScenario
        The scenario (its design: tolerances, angle level, contract, feed, segments).
    machine : Machine
        The machine with the declared uncertainty to test (scaled by the caller).

    Returns
    -------
    HoldingVerdict
        ``proven`` with the proof, or not (the test is only a necessary condition: not proven
        says nothing about whether sets exist).
    """
    sm = scenario_models(scenario, machine)
    budget = smallest_budget(scenario, machine)
    e_meas = encoder_error(machine)
    delay, frac = delay_samples(machine), delay_fraction(machine)
    try:
        _, _, alloc = scenario_allocation(scenario, machine, sm, budget=budget)
    except NotCertifiableError as exc:
        return HoldingVerdict(True, None, f"the tolerances leave no room for any set: {exc}",
                              None, 0, budget, 0)

    def head() -> AxisProblem:
        return head_problem_for(scenario, sm, alloc, budget, e_meas, delay, frac)

    def beam() -> AxisProblem:
        f_bar = head_force_bound(sm.cp, scenario.feed.v_max[0])
        return beam_problem_for(scenario, sm, alloc, f_bar, budget, e_meas, delay,
                                fraction=frac)

    tested = 0
    verdict: HoldingVerdict | None = None
    for axis, name, build in (("x", "head", head), ("y", "beam", beam)):
        try:
            problem = build()
        except NotCertifiableError as exc:
            return HoldingVerdict(True, axis, f"the {name}'s problem cannot be posed: {exc}", None,
                                  0, budget, tested)
        r, i, k = _test_axis(problem, scenario.Ts)
        tested += k
        if r is not None and r.proven:
            return HoldingVerdict(True, axis, f"no {name} trajectory holds a constant disturbance "
                                  "of W: " + _leans(r, problem), r, i, budget, tested, problem)
        verdict = HoldingVerdict(False, None, "every pair tried has a trajectory (the test is "
                                 "only a necessary condition)", r, i, budget, tested, problem)
    assert verdict is not None  # the beam's, with every pair of both axes counted
    return verdict
