"""The holding test of a scenario: a scale no controller can certify (mpc_gantry/sets/ceiling.py,
docs/theory.md §10.2)."""

from __future__ import annotations

import numpy as np
import pytest

from invariant_sets import Polytope, verify_not_held
from mpc_gantry.sets.ceiling import contract_cover, holding_test, smallest_budget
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
    lp = r.lp(p.systems[v.model], S, Polytope(p.C_A, p.C_b))
    assert verify_not_held(lp.A_ub, lp.b_ub, lp.A_eq, lp.b_eq, lp.X, r.y, r.mu) > 0.0
    assert v.to_dict()["proven"] is True and v.to_dict()["depth"] == 1


def test_below_twice_the_goal_box_a_switching_disturbance_proves_the_beam_out_of_reach(circle):
    """At 1.8 x the goal box every constant pair of both axes is held (the constant test
    alone proves nothing below 2.18), but a disturbance that may jump between opposite
    vertices of the beam's W every 2 samples leaves no causal tree inside its constraints: no
    controller reaches the issue's lambda* >= 2 with this design. The certificate re-verifies
    from the LP rebuilt from the result."""
    sc, _, goal = circle
    v = holding_test(sc, _scaled(goal, 1.8))
    # the trees are tried only once every constant pair of the axis (and the head's, trees
    # too) is held, so a beam tree's proof says the constant test alone proves nothing here
    assert v.proven and v.axis == "y" and v.result is not None and v.problem is not None
    r, p = v.result, v.problem
    assert r.depth == 9 and r.dwell == 2 and r.branches.shape == (2, 2)
    assert v.tested > 100  # the head's and the beam's constant pairs came first
    assert "switching between two vertices of W every 2 samples" in v.reason
    # the branches are points of the beam's W, on opposite sides of it
    s = p.systems[v.model]
    assert np.all(s.W_A @ r.branches.T <= s.W_b[:, None] * (1 + 1e-9))
    assert float(r.branches[0] @ r.branches[1]) < 0.0
    S = Polytope(*p.segment_S[v.model]) if p.segment_S else Polytope(p.S_A, p.S_b)
    lp = r.lp(s, S, Polytope(p.C_A, p.C_b))
    assert verify_not_held(lp.A_ub, lp.b_ub, lp.A_eq, lp.b_eq, lp.X, r.y, r.mu) > 0.0


def test_where_the_toolbox_certifies_the_holding_test_proves_nothing(circle):
    """The scenario's own declared box certifies (test_declared_uncertainty); a proof there
    would contradict a verified set."""
    sc, machine, _ = circle
    v = holding_test(sc, machine)
    assert not v.proven and v.tested > 50
    assert v.result is not None and v.result.held


def test_the_ceiling_search_brackets_the_smallest_proven_scale(circle):
    sc, _, goal = circle
    out = search_ceiling(sc, goal, certified=0.369, start=1.2, rel_tol=0.5, lambda_max=64.0,
                         say=lambda m: None)
    lo, hi = out["bracket"]
    # 1.2 has no proof (the search tested it), 2.4 has one, and nothing between was asked for
    assert out["lambda"] == hi and lo == 1.2 and hi == 2.4 and out["tests"] == 2
    assert out["proof"]["proven"] and out["proof"]["horizon"] >= 1
    assert np.isfinite(out["proof"]["margin"]) and out["proof"]["margin"] > 0


def test_on_etels_goal_box_every_contract_between_the_axes_is_proven_out_of_reach(data_dir):
    """The contract is a design variable; the head's proofs hold for every larger contract
    and the beam's intervals (each on a relaxation of all its contracts) chain down to 0, so
    no contract and no controller certifies ETEL's point-to-point move at its goal box."""
    sc = load_scenario("garcia_point_to_point")
    goal = load_scenario_machine(sc).with_uncertainty_overrides(load_uncertainty_file(
        data_dir.parent.parent / "scenarios" / "uncertainty" / "etel_hgantry_goal.toml"))
    v = contract_cover(sc, goal)
    assert v.proven and v.contract is not None and v.below is not None
    assert v.head is not None and v.head.proven and v.head.axis == "x"
    # the head is not proven just below where its proof starts (the bracket is honest) ...
    assert v.below < v.contract <= v.below * 1.05 + 1e-12
    # ... and the beam's intervals are contiguous from that contract down to 0, each proven
    tops = [hi for _, hi, _ in v.beam]
    lows = [lo for lo, _, _ in v.beam]
    assert tops[0] == v.contract and lows[-1] == 0.0 and tops[1:] == lows[:-1]
    assert all(b.proven and b.axis == "y" for _, _, b in v.beam)
    # at least one interval needs a trajectory proof; the lowest ones cannot even be posed
    assert any(b.result is not None for _, _, b in v.beam)
    assert v.beam[-1][2].result is None and "cannot be posed" in v.beam[-1][2].reason
    assert v.to_dict()["proven"] is True


def test_a_bad_scale_for_the_contract_question_is_refused_naming_the_field(data_dir, capsys):
    from mpc_gantry import cli

    box = data_dir.parent.parent / "scenarios" / "uncertainty" / "etel_hgantry_goal.toml"
    assert cli.main(["--quiet", "margin", "garcia_point_to_point", "--uncertainty", str(box),
                     "--any-contract-at", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "any_contract_at" in err[0] and "-1" in err[0]
