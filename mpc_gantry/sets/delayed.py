"""The set problems with the declared computation delay: one whole sample, or a computation that
ends inside the sample (docs/theory.md §8.5, §8.6).

The undelayed problems of :mod:`mpc_gantry.sets.problems` gain the pending inputs (and the known
inputs fixed one sample before they act) as states, exactly; with a fraction ``f`` each sample
is split where the new input takes over, and the beam's contract holds at the four instants of
the split sample. ``head_problem_for`` and ``beam_problem_for`` build a scenario's problems with
its declared delay.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from invariant_sets import LinearSystem
from invariant_sets.delay import delayed_witness, pending_rows, with_input_delay
from mpc_gantry.errors import NotCertifiableError
from mpc_gantry.machine.parameters import ControlParams, Machine
from mpc_gantry.models.budget import Allocation
from mpc_gantry.models.force_budget import ForceBudget
from mpc_gantry.models.lti import AxisModel, rediscretised

from .problems import (
    AxisProblem,
    ScenarioModels,
    SetScenario,
    beam_problem,
    head_problem,
    theta_ddot_parts,
)

__all__ = [
    "beam_problem_for",
    "delay_fraction",
    "delay_samples",
    "delayed_problem",
    "fractional_contract_rows",
    "head_problem_for",
    "one_sample_more",
]


def delayed_problem(problem: AxisProblem, delayed_known: tuple[int, ...] | None = None,
                    fraction: float = 0.0) -> AxisProblem:
    """The problem with one sample of computation delay, or a fraction of one: pending inputs
    and the known inputs acting now as states, exactly (docs/theory.md §8.5, §8.6).

    Parameters
    ----------
    problem : AxisProblem
        The undelayed problem.
    delayed_known : tuple of int, optional
        Known-input columns fixed one sample before they act. Default: every column. The
        gantry's known inputs all are: the reference acceleration is on the previewed path and
        the beam's head force is fixed by the head's input one sample ahead; a column left out
        would act unanswered for a sample, since the input chosen now acts from the next one.
    fraction : float
        0: the input chosen at ``k`` acts from ``k + 1``. In ``(0, 1)``: it acts from
        ``k + f``; the pending input (and the pending known inputs: the reference's acceleration
        steps at the switches, theory §8.6) acts until then, the new one after it, each with
        its exact part of the ZOH integral, from the models rediscretised at ``f Ts`` and
        ``(1 - f) Ts``. Mixed rows then hold at the start only; the caller adds the others
        (:func:`fractional_contract_rows`).

    Raises
    ------
    ValueError
        For a problem already delayed or a fraction outside ``[0, 1)``.
    """
    if problem.delay:
        raise ValueError("problem: already delayed; allowed: an undelayed problem")
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"fraction: got {fraction!r}; allowed: a number in [0, 1)")
    base = problem.systems
    if delayed_known is None:
        delayed_known = tuple(range(base[0].E_a.shape[1]))
    dl = list(delayed_known)
    switch: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...] = ()
    if fraction > 0:
        Ts = problem.models[0].Ts
        late = [rediscretised(m, (1.0 - fraction) * Ts) for m in problem.models]
        early = [rediscretised(m, fraction * Ts) for m in problem.models]
        systems = tuple(with_input_delay(s, delayed_known, after_switch=(m.G, m.E_a[:, dl]))
                        for s, m in zip(base, late, strict=True))
        switch = tuple((m.F, m.G, m.E_a) for m in early)
    else:
        systems = tuple(with_input_delay(s, delayed_known) for s in base)
    K, K_a = delayed_witness(base[0], problem.K, problem.K_a, delayed_known,
                             to_switch=switch[0] if switch else None)
    info = problem.info | {"delay_samples": 1 if fraction == 0 else 0}
    if fraction:
        info["delay_fraction"] = fraction
    return _with_layer(problem, systems, tuple(delayed_known), "pending", tuple(delayed_known),
                       delay_fraction=float(fraction), switch_systems=switch, K=K, K_a=K_a,
                       delay=1, info=info)


def _with_layer(problem: AxisProblem, systems: tuple[LinearSystem, ...], delayed: tuple[int, ...],
                tag: str, known: tuple[int, ...], **changes: Any) -> AxisProblem:
    """``problem`` on ``systems``, which carry one more layer of pending inputs (and of the
    known inputs ``delayed`` of ``problem.systems``, named after the models' ``known``
    columns) as states: its constraints padded for the new states, the new states' boxes
    (:func:`~invariant_sets.delay.pending_rows`) added, their names tagged ``tag``."""
    base = problem.systems
    extra = systems[0].F.shape[0] - base[0].F.shape[0]

    def padded(A: np.ndarray) -> np.ndarray:
        return np.hstack([A, np.zeros((A.shape[0], extra))])

    P_A, P_b = pending_rows(base[0], delayed)
    m0 = problem.models[0]
    names = tuple(f"{u} {tag}" for u in m0.input_names) + tuple(
        f"{m0.known_names[i]} {tag}" for i in known)
    units = tuple(m0.input_units) + tuple(m0.known_units[i] for i in known)
    return dataclasses.replace(
        problem, systems=systems, base_systems=base, delayed_known=delayed,
        S_A=np.vstack([padded(problem.S_A), P_A]), S_b=np.concatenate([problem.S_b, P_b]),
        C_A=padded(problem.C_A),
        segment_S=tuple((np.vstack([padded(A), P_A]), np.concatenate([b, P_b]))
                        for A, b in problem.segment_S),
        extra_names=problem.extra_names + names, extra_units=problem.extra_units + units,
        **changes,
    )


def one_sample_more(problem: AxisProblem) -> AxisProblem:
    """A delayed problem delayed by one more whole sample: a second layer of pending inputs
    (the inputs chosen last sample, queued) as states (a whole sample plus a fraction, theory
    §8.6).

    The input chosen at ``k`` is the inner problem's input at ``k + 1``: the inner systems are
    delayed by a whole sample (:func:`invariant_sets.delay.with_input_delay` with every known
    input fixed a sample ahead, so their mixed rows, the contract at the four instants, move onto
    the state), and the inner witness is applied to the one-step prediction.

    Parameters
    ----------
    problem : AxisProblem
        A problem with one layer of pending inputs (:func:`delayed_problem`).

    Raises
    ------
    ValueError
        For a problem without exactly one layer.
    """
    if problem.delay != 1 or problem.inner is not None:
        raise ValueError(f"problem: {problem.delay} layers of pending inputs; allowed: one")
    base = problem.systems
    dl = tuple(range(base[0].E_a.shape[1]))
    systems = tuple(with_input_delay(s, dl) for s in base)
    K, K_a = delayed_witness(base[0], problem.K, problem.K_a, dl)
    return _with_layer(problem, systems, dl, "queued", problem.delayed_known, inner=problem,
                       K=K, K_a=K_a, delay=2, info=problem.info | {"delay_samples": 1})


def fractional_contract_rows(model: AxisModel, d: float, fraction: float
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``d * theta_ddot`` at the four instants of a sample split by a fractional delay (nominal,
    no disturbance), on the delayed state ``(z, u_pending, (a_y, f_x) pending)``, the new input
    and the new known inputs (scaled units; result in [m/s^2]).

    The pending input and head force act from the start to the switch at ``f Ts``, the new ones
    from there to the end, so ``theta_ddot`` jumps at the switch: the rows hold at the start,
    just before and just after the switch, and at the end (docs/theory.md §8.6).

    Parameters
    ----------
    model : AxisModel
        A beam model.
    d : float
        Head offset from the beam centre line [m].
    fraction : float
        The switch ``f`` in ``(0, 1)`` [samples].

    Returns
    -------
    Yz, Yu, Ya : ndarray, shapes (4, 9), (4, 2), (4, 2)
    """
    row, bu, bf, Pz = theta_ddot_parts(model)
    early = rediscretised(model, fraction * model.Ts)
    late = rediscretised(model, (1.0 - fraction) * model.Ts)
    # the state at the switch, xi_s = A_e z + B_e u_p + k_e f_p (scaled plant coordinates)
    A_e, B_e, k_e = early.Ad @ Pz, early.Bd, early.Bd_known[:, 0]
    zero2 = np.zeros(2)

    def on_state(Az: np.ndarray, Bp: np.ndarray, kp: float) -> np.ndarray:
        return np.concatenate([row @ Az, Bp, [0.0, kp]])

    Yz = np.vstack([
        on_state(Pz, bu, bf),  # start: the pending input
        on_state(A_e, row @ B_e + bu, float(row @ k_e) + bf),  # switch, pending input
        on_state(A_e, row @ B_e, float(row @ k_e)),  # switch, new input
        on_state(late.Ad @ A_e, row @ late.Ad @ B_e, float(row @ late.Ad @ k_e)),  # end
    ])
    Yu = np.vstack([zero2, zero2, bu, row @ late.Bd + bu])
    Ya = np.vstack([zero2, zero2, [0.0, bf], [0.0, float(row @ late.Bd_known[:, 0]) + bf]])
    return d * Yz, d * Yu, d * Ya


def delay_samples(machine: Machine) -> int:
    """The whole samples of computation delay the sets are computed for (0 or 1).

    Raises
    ------
    NotCertifiableError
        For a delay of more than one whole sample (not modelled; one sample plus a fraction
        is, with :func:`delay_fraction`).
    """
    n = int(machine.uncertainty.delay.samples)
    if n > 1:
        raise NotCertifiableError(f"uncertainty.delay.samples = {n}: delays of more than one "
                                  "sample are not modelled (allowed: 0 or 1, each with an "
                                  "optional fraction in [0, 1))")
    return n


def delay_fraction(machine: Machine) -> float:
    """The fraction of a sample of computation delay the sets are computed for (0 or in
    ``(0, 1)``, on top of :func:`delay_samples`; docs/theory.md §8.6).

    Raises
    ------
    NotCertifiableError
        For more than one whole sample (see :func:`delay_samples`).
    """
    delay_samples(machine)
    return float(machine.uncertainty.delay.fraction)


def _fractional_contract(pb: AxisProblem, cp: ControlParams) -> AxisProblem:
    """The delayed beam problem with the contract at the four instants of a split sample."""
    lim = float(pb.info["theta_ddot_limit_m_s2"])
    systems = []
    for mdl, sys in zip(pb.models, pb.systems, strict=True):
        Yz, Yu, Ya = fractional_contract_rows(mdl, cp.d, pb.delay_fraction)
        systems.append(LinearSystem(
            F=sys.F, G=sys.G, E_a=sys.E_a, a_max=sys.a_max, E_w=sys.E_w, W_A=sys.W_A,
            W_b=sys.W_b, U_A=sys.U_A, U_b=sys.U_b, Y_z=np.vstack([Yz, -Yz]),
            Y_u=np.vstack([Yu, -Yu]), Y_a=np.vstack([Ya, -Ya]), Y_b=np.full(2 * len(Yz), lim)))
    return dataclasses.replace(pb, systems=tuple(systems))


def head_problem_for(
    scenario: SetScenario, sm: ScenarioModels, alloc: Allocation, budget: ForceBudget,
    e_meas: float, delay: int = 0, fraction: float = 0.0,
) -> AxisProblem:
    """:func:`head_problem` with the scenario's head-axis reference limits and budget; with
    ``delay`` 1 (or a ``fraction`` of a sample on top of ``delay`` 0 or 1) the pending input
    and the reference acceleration acting now are states (one layer more for ``1 + f``)."""
    pb = head_problem(sm.cp, sm.bank.head, alloc, scenario.feed.v_max[0],
                      scenario.feed.a_max[0], budget.head_box, e_meas)
    if fraction:
        pf = delayed_problem(pb, fraction=fraction)
        return one_sample_more(pf) if delay else pf
    return delayed_problem(pb) if delay else pb


def beam_problem_for(
    scenario: SetScenario, sm: ScenarioModels, alloc: Allocation, f_bar: float,
    budget: ForceBudget, e_meas: float, delay: int = 0, previous: str = "all",
    fraction: float = 0.0,
) -> AxisProblem:
    """:func:`beam_problem` with the scenario's beam-axis limits, contract and budget; with
    ``delay`` 1 the pending inputs, the reference acceleration and the head force acting now
    (the head force fixed by the head's pending input) are states; ``previous`` as in
    :func:`beam_problem`. With a ``fraction`` (on top of ``delay`` 0 or 1) the same states
    (one layer more for ``1 + f``), the contract at the four instants of the split sample
    (:func:`fractional_contract_rows`)."""
    st = scenario.sets
    pb = beam_problem(sm.cp, sm.bank, alloc, scenario.feed.v_max[1], scenario.feed.a_max[1],
                      f_bar, st.w_contract, budget.beam_box, e_meas, previous, fraction)
    pb = dataclasses.replace(pb, merge_loss=st.merge_loss)
    if fraction:
        pf = _fractional_contract(delayed_problem(pb, fraction=fraction), sm.cp)
        return one_sample_more(pf) if delay else pf
    return delayed_problem(pb) if delay else pb
