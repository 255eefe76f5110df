"""The robustness margin: how much of the declared uncertainty the certificate can carry.

``lambda*`` is the largest factor by which every declared range and bound can be multiplied
(:meth:`mpc_gantry.machine.uncertainty.Uncertainty.scaled`) while a set pair still exists within
the scenario's tolerances (docs/theory.md §10). It is the gantry's analogue of a gain margin:
``lambda* >= 1`` means the declared machine is certifiable, ``lambda* < 1`` that it is not, and
then the budget term that dominates says what to improve (identify it better, or buy margin).

The search is a bisection on ``lambda`` with existence trials (no verification, nothing stored),
and the answer is verified: the pair at the reported ``lambda*`` passed the independent
verifier, like every pair the toolbox certifies with.

Above ``lambda*`` the ceiling search (:func:`search_ceiling`) looks for the smallest scale at
which the holding test proves that no controller of any kind can certify the scenario's design
(docs/theory.md §10.3): ``lambda*`` is what this toolbox's sets reach, the ceiling what no set
can.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mpc_gantry.errors import InputError, NotCertifiableError
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.validation import check_number
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import Scenario, load_scenario

__all__ = ["contract_search", "load_uncertainty_file", "robustness_margin", "search_ceiling"]

#: Smallest scale the search goes down to before it reports lambda* = 0.
LAMBDA_FLOOR = 1.0 / 64.0

#: Room the envelope hint of a trial leaves above the extents of the largest certified trial's
#: sets (a larger box gives somewhat larger sets; a hint they leave is dropped for that trial).
HINT_ROOM = 0.05


def load_uncertainty_file(path: str | Path) -> dict[str, Any]:
    """Read a TOML file holding an ``[uncertainty]`` table (a declared box to evaluate).

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    dict
        The table (validated when it is applied to a machine).
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text("utf-8"))
    except FileNotFoundError:
        raise InputError("uncertainty file", str(p), "an existing TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError("uncertainty file", str(p), f"valid TOML ({exc})") from None
    table = data.get("uncertainty")
    if not isinstance(table, dict) or set(data) - {"uncertainty", "description"}:
        raise InputError("uncertainty file", str(p),
                         "a TOML file with one [uncertainty] table (and optional description)")
    return table


def _scaled(machine: Machine, lam: float) -> Machine:
    return machine.with_uncertainty(machine.uncertainty.scaled(lam), machine.uncertainty_table)


class _Trials:
    """The margin search's trials: ``trials(lam)`` is the pair at ``lam`` times the declared
    uncertainty, or None. Each trial after the first certified one starts from the extents of
    the largest certified trial's sets (with :data:`HINT_ROOM`), checked by its own fixed-point
    check (theory §5.4)."""

    def __init__(self, sc: Scenario, machine: Machine, sm: Any,
                 say: Callable[[str], None]) -> None:
        self.sc, self.machine, self.sm, self.say = sc, machine, sm, say
        self.n = 0
        self.best: tuple[float, Any, Machine] | None = None

    def __call__(self, lam: float, verify: bool = False) -> Any:
        from mpc_gantry.sets import compute_pair
        from mpc_gantry.sets.consistency import sets_envelope

        self.n += 1
        self.say(f"trial lambda = {lam:.4g}")
        scaled = _scaled(self.machine, lam)
        hint = None
        if self.best is not None:
            _, p, m = self.best
            hint = sets_envelope(m, self.sm, p.budget, p.head, p.beam, HINT_ROOM)
        try:
            pair = compute_pair(self.sc, scaled, verify_sets=verify, envelope_hint=hint)
        except NotCertifiableError:
            return None
        if self.best is None or lam >= self.best[0]:
            self.best = (lam, pair, scaled)
        return pair


def robustness_margin(
    scenario: Scenario | str,
    uncertainty: dict[str, Any] | None = None,
    rel_tol: float = 0.05,
    lambda_max: float = 64.0,
    progress: Callable[[str], None] | None = None,
    ceiling: bool = True,
    any_contract_at: float | None = None,
) -> dict[str, Any]:
    """The largest scale ``lambda*`` of the declared uncertainty with a verified pair.

    Parameters
    ----------
    scenario : Scenario or str
        The scenario (its machine's ``[uncertainty]`` with the scenario's overrides).
    uncertainty : dict, optional
        An ``[uncertainty]`` table whose entries override the declared ones (e.g. from
        :func:`load_uncertainty_file`), to evaluate another box on the same scenario.
    rel_tol : float
        Relative width of the final bracket on ``lambda`` (dimensionless, in (0, 1)).
    lambda_max : float
        Largest scale tried; a margin at least this large is reported as ``>= lambda_max``.
    progress : callable, optional
        ``progress(message)`` before each trial.
    ceiling : bool
        Also search the smallest scale at which the holding test proves that no controller of
        any kind holds the scenario's constraints (:func:`search_ceiling`).
    any_contract_at : float, optional
        A scale (dimensionless, > 0) at which to ask whether *every* contract ``w_contract``
        between the axes is out of reach for every controller
        (:func:`mpc_gantry.sets.ceiling.contract_cover`; a few minutes more).

    Returns
    -------
    dict
        ``lambda_star`` (verified), ``bracket``, ``capped`` (True when ``lambda_max`` was
        reached), ``trials``, the certified bounds at ``lambda_star`` (with the envelope its
        budget was bounded over: each trial after the first certified one starts from the
        extents of the largest certified trial's sets, with :data:`HINT_ROOM`, and keeps that
        budget only when its sets pass the fixed-point check), and the dominant budget term of
        each channel at the declared box (``lambda = 1``); with ``ceiling`` (and ``lambda*``
        below ``lambda_max``), ``ceiling``: the scale proven out of reach for every controller
        (or None) with its bracket and proof; with ``any_contract_at``, ``any_contract``: the
        scale and :meth:`ContractVerdict.to_dict`.

    Raises
    ------
    InputError
        Nothing declared to scale, or a bad ``rel_tol``/``lambda_max``.
    NotCertifiableError
        A declared delay the sets do not model (more than one whole sample). The declared
        delay, whole or fractional, is modelled in every trial and is not scaled (it is
        structural).
    """
    from mpc_gantry.sets.envelope import scenario_budget
    from mpc_gantry.sets.problems import scenario_models

    rel_tol = check_number("rel_tol", rel_tol, low=0.0, high=1.0, low_open=True, high_open=True)
    lambda_max = check_number("lambda_max", lambda_max, low=1.0, high=1e6)
    if any_contract_at is not None:
        any_contract_at = check_number("any_contract_at", any_contract_at, low=0.0, high=1e6,
                                       low_open=True)
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    machine = load_scenario_machine(sc).with_uncertainty_overrides(uncertainty)
    unc = machine.uncertainty
    if not (unc.parameters or unc.detents or unc.forces or unc.noise_bound_m > 0):
        raise InputError("uncertainty", {}, "a declared uncertainty to scale (the machine "
                         "declares none: its margin is unbounded)", sc.source_file or None)
    from mpc_gantry.sets.delayed import delay_fraction

    delay_fraction(machine)  # refuses an unmodelled delay before any trial
    say = progress or (lambda msg: None)
    sm = scenario_models(sc, machine)
    ok = _Trials(sc, machine, sm, say)

    lo, hi = 0.0, 1.0
    if ok(1.0) is not None:
        lo = 1.0
        while lo < lambda_max:
            hi = min(2.0 * lo, lambda_max)
            if ok(hi) is None:
                break
            lo = hi
    else:
        hi = 1.0
        while hi > LAMBDA_FLOOR:
            cand = hi / 2.0
            if ok(cand) is not None:
                lo = cand
                break
            hi = cand
    capped = lo >= lambda_max
    while lo > 0 and not capped and (hi - lo) / hi > rel_tol:
        mid = math.sqrt(lo * hi)
        if ok(mid) is not None:
            lo = mid
        else:
            hi = mid
    pair = None
    while lo > 0 and pair is None:  # the answer must pass the verifier
        pair = ok(lo, verify=True)
        if pair is None:
            hi, lo = lo, lo * (1.0 - rel_tol)
            lo = 0.0 if lo < LAMBDA_FLOOR else lo
    declared = scenario_budget(sc, machine, sm)
    dominant = {
        axis: {"term": t.term, "value": t.value, "unit": t.unit, "source": t.source}
        for axis, t in declared.dominant().items()
    }
    out: dict[str, Any] = {
        "scenario": sc.name,
        "lambda_star": lo,
        "bracket": [lo, hi if not capped else None],
        "capped": capped,
        "trials": ok.n,
        "dominant_terms_at_declared_box": dominant,
        "certified": None,
    }
    if pair is not None:
        out["certified"] = {"euclidean_m": pair.bounds.euclidean, "ex_m": pair.bounds.ex,
                            "ey_m": pair.bounds.ey,
                            "budget_envelope": pair.budget.envelope.source}
    if ceiling and not capped:
        out["ceiling"] = search_ceiling(sc, machine, lo, hi, rel_tol, lambda_max, say)
    if any_contract_at is not None:
        out["any_contract"] = _any_contract(sc, machine, any_contract_at,
                                            lo if pair is not None else 0.0, say)
    return out


def _any_contract(sc: Scenario, machine: Machine, lam: float, certified: float,
                  say: Callable[[str], None]) -> dict[str, Any]:
    """:func:`mpc_gantry.sets.ceiling.contract_cover` at the scale ``lam``; a proof at or below
    a certified scale would contradict a verified set pair (the scenario's contract is one of
    every contract) and raises."""
    from mpc_gantry.sets.ceiling import contract_cover

    say(f"every contract at lambda = {lam:.4g}")
    cover = contract_cover(sc, _scaled(machine, lam))
    if cover.proven and lam <= certified:
        raise RuntimeError(f"every contract is proven out of reach at lambda = {lam:.4g}, "
                           "where sets were certified: a defect")
    return {"lambda": lam, **cover.to_dict()}


def contract_search(
    scenario: Scenario | str,
    contracts: Sequence[float],
    uncertainty: dict[str, Any] | None = None,
    rel_tol: float = 0.05,
    lambda_max: float = 64.0,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """``lambda*`` for each of several contracts ``w_contract`` between the axes, and the best.

    The contract is a design variable (docs/theory.md §5.3): a larger one loads the head's W, a
    smaller one tightens the beam's rows, so ``lambda*`` has a best contract (measured in
    docs/design-decisions.md §14). Each contract gets its own margin search (verified answer,
    no ceiling).

    Parameters
    ----------
    scenario : Scenario or str
        The scenario (its contract is replaced by each of ``contracts``).
    contracts : sequence of float
        The contracts to try [m/s^2], each in (0, 1000] as in the scenario files.
    uncertainty, rel_tol, lambda_max, progress
        As for :func:`robustness_margin`.

    Returns
    -------
    dict
        ``contracts``: per contract (in the order given) ``w_contract`` [m/s^2],
        ``lambda_star``, ``bracket``, ``trials`` and ``certified`` (the bounds at
        ``lambda_star``, or None); ``best``: the contract with the largest ``lambda_star``
        (ties: the smaller certified Euclidean bound, then the earlier one), with its
        ``lambda_star``.

    Raises
    ------
    InputError
        An empty list or a contract outside (0, 1000] m/s^2 (before any search).
    """
    from mpc_gantry.sets.ceiling import with_contract

    values = list(contracts)
    if not values:
        raise InputError("contracts", values, "at least one contract in (0, 1000] m/s^2")
    values = [check_number(f"contracts[{i}]", c, unit="m/s^2", low=0.0, high=1e3,
                           low_open=True) for i, c in enumerate(values)]
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    say = progress or (lambda msg: None)
    rows: list[dict[str, Any]] = []
    for c in values:
        say(f"contract w_contract = {c:.4g} m/s^2")
        r = robustness_margin(with_contract(sc, c), uncertainty, rel_tol, lambda_max, progress,
                              ceiling=False)
        rows.append({"w_contract": c, "lambda_star": r["lambda_star"], "bracket": r["bracket"],
                     "trials": r["trials"], "certified": r["certified"]})

    def rank(i: int) -> tuple[float, float, int]:
        cert = rows[i]["certified"]
        bound = cert["euclidean_m"] if cert is not None else math.inf
        return (-rows[i]["lambda_star"], bound, i)

    best = rows[min(range(len(rows)), key=rank)]
    return {"scenario": sc.name, "contracts": rows,
            "best": {"w_contract": best["w_contract"], "lambda_star": best["lambda_star"]}}


def search_ceiling(sc: Scenario, machine: Machine, certified: float, start: float,
                   rel_tol: float, lambda_max: float, say: Callable[[str], None]
                   ) -> dict[str, Any]:
    """The smallest scale (within ``rel_tol``) at which the holding test proves that no
    controller holds the scenario's constraints against the budget's W.

    The test's budget and rows only grow harder with the scale, so a proof at ``lambda`` holds
    above it: the search doubles from ``start`` until a proof, then bisects.

    Parameters
    ----------
    sc : Scenario
        The scenario.
    machine : Machine
        The machine with the declared uncertainty (scale 1).
    certified : float
        A scale at which sets were certified (no proof can exist there; one would be a
        defect), or 0 when none was: then the search goes down to :data:`LAMBDA_FLOOR` and
        finally asks about the exact machine (``lambda`` 0: not even it can be certified).
    start : float
        The first scale tested (the margin search's smallest failing one).
    rel_tol : float
        Relative width of the final bracket.
    lambda_max : float
        Largest scale tested.
    say : callable
        Progress messages.

    Returns
    -------
    dict
        ``lambda`` (the smallest proven scale, or None up to ``lambda_max``), ``bracket``
        (not proven, proven), ``tests`` and ``proof`` (:meth:`HoldingVerdict.to_dict` plus
        ``reason``).
    """
    from mpc_gantry.sets.ceiling import bisect_proven, holding_test

    tests = 0

    def proven(lam: float) -> Any:
        nonlocal tests
        tests += 1
        say(f"holding test lambda = {lam:.4g}")
        return holding_test(sc, _scaled(machine, lam))

    lo, hi = certified, max(start, certified, LAMBDA_FLOOR)
    proof = proven(hi)
    while not proof.proven and hi < lambda_max:
        lo, hi = hi, min(2.0 * hi, lambda_max)
        proof = proven(hi)
    if not proof.proven:
        return {"lambda": None, "bracket": [hi, None], "tests": tests, "proof": None}
    if certified > 0.0 and hi <= certified:
        raise RuntimeError(f"the holding test proves lambda = {hi:.4g} out of reach, where sets "
                           "were certified: a defect")
    if lo == 0.0:
        # nothing certified: halve down to the floor, then ask about the exact machine
        while hi > LAMBDA_FLOOR:
            v = proven(hi / 2.0)
            if not v.proven:
                lo = hi / 2.0
                break
            hi, proof = hi / 2.0, v
        else:
            exact = proven(0.0)
            if exact.proven:
                hi, proof = 0.0, exact
    if lo > 0.0:
        lo, hi, proof = bisect_proven(proven, lo, hi, proof, rel_tol)
    return {"lambda": hi, "bracket": [lo, hi], "tests": tests,
            "proof": proof.to_dict()}
