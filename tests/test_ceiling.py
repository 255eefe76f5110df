"""The holding test of a scenario: a scale no controller can certify (mpc_gantry/sets/ceiling.py,
docs/theory.md §10.2)."""

from __future__ import annotations

import numpy as np
import pytest

from invariant_sets import Polytope, verify_not_held
from invariant_sets.viability import holding_lp
from mpc_gantry.sets.ceiling import holding_test, smallest_budget
from mpc_gantry.sets.envelope import scenario_budget
from mpc_gantry.sets.problems import scenario_models
from mpc_gantry.workflows.margin import load_uncertainty_file, search_ceiling
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import load_scenario


@pytest.fixture(scope="module")
def circle(data_dir):
    sc = load_scenario(data_dir / "yuan2019_circle_7seg_declared.toml")
    machine = load_scenario_machine(sc)
    goal = machine.with_uncertainty_overrides(load_uncertainty_file(
        data_dir.parent.parent / "scenarios" / "uncertainty" / "yuan2019_laser_goal.toml"))
    return sc, machine, goal


def _scaled(machine, lam):
    return machine.with_uncertainty(machine.uncertainty.scaled(lam), machine.uncertainty_table)


def test_the_smallest_budget_is_inside_the_a_priori_budget_term_by_term(circle):
    sc, _, goal = circle
    lo = smallest_budget(sc, goal)
    hi = scenario_budget(sc, goal, scenario_models(sc, goal))
    assert [t.term for t in lo.terms] == [t.term for t in hi.terms]
    assert all(a.value <= b.value * (1 + 1e-12) for a, b in zip(lo.terms, hi.terms, strict=True))
    # and strictly smaller where the envelope matters (the viscous friction over the speeds)
    assert lo.beam_box[0] < hi.beam_box[0] and lo.beam_box[1] < hi.beam_box[1]


def test_three_times_the_goal_box_is_proven_out_of_reach_and_the_proof_reverifies(circle):
    """At 3 x the goal box the head's W (its parametric terms at the drive limit, the contract)
    needs more than its 10 A: no trajectory holds a constant disturbance of it, whatever the
    controller. The certificate is re-checked from the rebuilt LP, without a solver."""
    sc, _, goal = circle
    v = holding_test(sc, _scaled(goal, 3.0))
    assert v.proven and v.axis == "x" and v.result is not None and v.problem is not None
    assert "i_x pending" in v.reason
    r, p = v.result, v.problem
    S = Polytope(*p.segment_S[v.model]) if p.segment_S else Polytope(p.S_A, p.S_b)
    lp = holding_lp(p.systems[v.model], S, Polytope(p.C_A, p.C_b), r.w, r.a, r.horizon)
    assert verify_not_held(lp.A_ub, lp.b_ub, lp.A_eq, lp.b_eq, lp.X, r.y, r.mu) > 0.0
    assert v.to_dict()["proven"] is True


def test_where_the_toolbox_certifies_the_holding_test_proves_nothing(circle):
    """The scenario's own declared box certifies (test_declared_uncertainty); a proof there
    would contradict a verified set."""
    sc, machine, _ = circle
    v = holding_test(sc, machine)
    assert not v.proven and v.tested > 50
    assert v.result is not None and v.result.held


def test_the_ceiling_search_brackets_the_smallest_proven_scale(circle):
    sc, _, goal = circle
    out = search_ceiling(sc, goal, certified=0.369, start=2.0, rel_tol=0.5, lambda_max=64.0,
                         say=lambda m: None)
    lo, hi = out["bracket"]
    assert out["lambda"] == hi and 2.0 <= lo < hi <= 4.0 and (hi - lo) / hi <= 0.5
    assert out["proof"]["proven"] and out["proof"]["horizon"] >= 1
    assert not holding_test(sc, _scaled(goal, lo)).proven
    assert np.isfinite(out["proof"]["margin"]) and out["proof"]["margin"] > 0
