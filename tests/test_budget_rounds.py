"""The force budget bounded over the computed sets' own extents (``sets.budget_rounds``): a
smaller W from the same declared causes, kept only when its sets pass the fixed-point check
(docs/theory.md §5.4)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from mpc_gantry.errors import CacheError, InputError
from mpc_gantry.sets import compute_pair
from mpc_gantry.sets.cache import load_pair, save_pair
from mpc_gantry.sets.consistency import BUDGET_ROUND_ROOM, budget_over_sets, check_consistency
from mpc_gantry.sets.envelope import encoder_error, speed_errors
from mpc_gantry.sets.problems import scenario_models
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import load_scenario


def _with_sets(src: Path, tmp: Path, line: str, name: str = "sets_line") -> Path:
    """A copy of a scenario named ``name`` with ``line`` added to its ``[sets]`` table."""
    text = re.sub(r'name = "[^"]+"', f'name = "{name}"', src.read_text(), count=1)
    out = tmp / f"{name}.toml"
    out.write_text(text.replace("[sets]\n", f"[sets]\n{line}\n", 1))
    return out


@pytest.fixture(scope="module")
def pairs(data_dir, tmp_path_factory):
    """The 7-segment declared circle without and with one budget round."""
    tmp = tmp_path_factory.mktemp("rounds")
    out = {}
    for r in (0, 1):
        sc = load_scenario(_with_sets(data_dir / "yuan2019_circle_7seg_declared.toml", tmp,
                                      f"budget_rounds = {r}", f"rounds{r}"))
        m = load_scenario_machine(sc)
        out[r] = (sc, m, compute_pair(sc, m))
    return out


def test_a_budget_round_shrinks_the_beam_w_and_its_sets_pass_the_fixed_point_check(pairs):
    """The budget over the constraints charges viscous friction and Coriolis at the speed and
    rate caps (1 m/s, 200 mrad/s); over the sets' extents they are about 0.53 m/s and
    38 mrad/s, so the beam's F_d1 falls by about 40 %. The kept sets are checked against the
    budget they were computed for, recomputed from their own extents."""
    sc, m, before = pairs[0]
    _, _, after = pairs[1]
    b0, b1 = before.budget, after.budget
    assert b0 is not None and b1 is not None
    assert b0.envelope.source == "the sets' state constraints"
    assert b1.envelope.source == "the computed sets' extents"
    assert b1.total("y.F_d1") < 0.7 * b0.total("y.F_d1")
    assert b1.total("y.F_d2") < b0.total("y.F_d2") and b1.total("x") <= b0.total("x")
    # every term that depends on the envelope got no larger, and the rest did not change
    t0 = {(t.axis, t.term): t.value for t in b0.terms}
    for t in b1.terms:
        assert t.value <= t0[(t.axis, t.term)] * (1 + 1e-12), t.term
    assert after.consistency.ok and after.head.verification["passed"]
    assert after.beam.verification["passed"]
    # the check is the independent one, recomputed here from the sets' arrays
    sm = scenario_models(sc, m)
    again = check_consistency(m, b1, after.head, after.beam,
                              speed_errors(sm, b1, encoder_error(m)))
    assert again.ok
    # the envelope the round used is the previous sets' extents with the stated room
    exact = budget_over_sets(m, sm, b0, before.head, before.beam)
    assert b1.envelope.x_dot == pytest.approx(
        min(b0.envelope.x_dot, (1 + BUDGET_ROUND_ROOM) * exact.envelope.x_dot))
    # the beam W itself (its velocity half-widths) is smaller
    w0 = before.beam.problem.residuals[3].W_b
    w1 = after.beam.problem.residuals[3].W_b
    assert np.all(w1 <= w0 * (1 + 1e-9)) and np.any(w1 < 0.9 * w0)


def test_a_stored_pair_of_a_budget_round_reloads_with_its_budget_and_without_it_is_refused(
    pairs, tmp_path
):
    sc, m, pair = pairs[1]
    d = tmp_path / "bank"
    save_pair(pair, d, sc, m)
    loaded = load_pair(d, sc, m)
    assert loaded.budget is not None and pair.budget is not None
    assert loaded.budget.total("y.F_d1") == pytest.approx(pair.budget.total("y.F_d1"),
                                                          rel=1e-12)
    assert loaded.consistency.ok
    assert loaded.bounds.euclidean == pytest.approx(pair.bounds.euclidean, rel=1e-9)
    # a bank that does not carry the envelope cannot say which W its sets were computed for
    bare = tmp_path / "bare"
    save_pair(dataclasses.replace(pair, budget=None), bare, sc, m)
    with pytest.raises(CacheError, match="envelope its budget rounds used"):
        load_pair(bare, sc, m)


@pytest.mark.parametrize(("line", "field"), [
    ("budget_rounds = -1", "sets.budget_rounds"),
    ("budget_rounds = 11", "sets.budget_rounds"),
    ("budget_rounds = 1.5", "sets.budget_rounds"),
    ("merge_loss = 0.0", "sets.merge_loss"),
    ("merge_loss = -0.5", "sets.merge_loss"),
    ('merge_loss = "half"', "sets.merge_loss"),
])
def test_bad_budget_rounds_or_merge_loss_are_refused_naming_the_field(data_dir, tmp_path, line,
                                                                      field):
    path = _with_sets(data_dir / "yuan2019_circle_7seg_declared.toml", tmp_path, line)
    with pytest.raises(InputError) as e:
        load_scenario(path)
    assert e.value.field == field


def test_the_merge_cap_reaches_the_beam_problem_and_only_it(data_dir, tmp_path):
    from mpc_gantry.sets.delayed import beam_problem_for, head_problem_for
    from mpc_gantry.sets.envelope import scenario_allocation
    sc = load_scenario(_with_sets(data_dir / "yuan2019_circle_7seg_declared.toml", tmp_path,
                                  "merge_loss = 0.5"))
    m = load_scenario_machine(sc)
    sm = scenario_models(sc, m)
    e_meas, budget, alloc = scenario_allocation(sc, m, sm)
    assert beam_problem_for(sc, sm, alloc, 100.0, budget, e_meas, 1).merge_loss == 0.5
    # the head has one model: nothing to merge
    assert head_problem_for(sc, sm, alloc, budget, e_meas, 1).merge_loss is None


def test_an_envelope_hint_is_kept_only_when_the_sets_it_gives_stay_inside_it(pairs, tmp_path):
    """The margin search starts each trial from the extents of a nearby certified pair. A hint
    the sets stay inside gives a smaller W in one computation and passes the same check as a
    budget round; a hint they leave is dropped, and the pair is the one without it."""
    sc, m, before = pairs[0]
    assert before.budget is not None
    sm = scenario_models(sc, m)
    near = budget_over_sets(m, sm, before.budget, before.head, before.beam, 0.05).envelope
    hinted = compute_pair(sc, m, envelope_hint=near)
    assert hinted.budget is not None and hinted.consistency.ok
    assert hinted.budget.envelope.source == "a guess checked against the computed sets"
    assert hinted.budget.total("y.F_d1") < 0.7 * before.budget.total("y.F_d1")
    assert hinted.beam.verification["passed"] and hinted.head.verification["passed"]
    # a guess far below what the sets reach: they leave it, so it is dropped
    low = dataclasses.replace(near, x_dot=0.1 * near.x_dot, y_dot=0.1 * near.y_dot,
                              theta_dot=0.1 * near.theta_dot)
    dropped = compute_pair(sc, m, envelope_hint=low)
    assert dropped.budget is not None
    assert dropped.budget.envelope.source == before.budget.envelope.source
    assert dropped.bounds.euclidean == pytest.approx(before.bounds.euclidean, rel=1e-12)
    # stored and loaded, the hinted pair keeps the W it was computed for, checked again
    d = tmp_path / "hinted"
    save_pair(hinted, d, sc, m)
    loaded = load_pair(d, sc, m)
    assert loaded.budget is not None and loaded.consistency.ok
    assert loaded.budget.total("y.F_d1") == pytest.approx(hinted.budget.total("y.F_d1"),
                                                          rel=1e-12)
