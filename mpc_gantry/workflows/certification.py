"""Certification of a cut: build (or load) the verified set pair, run the closed loop on the
high-fidelity plant, and decide PASS or FAIL with reasons.

The verdict is PASS only when every link of the argument holds and was checked: both sets passed
the independent verifier (for every segment model), the axes' assumptions about each other hold,
the certified contour bound is within the tolerance, and in the simulated run the states stayed in
their sets, no recovery law was needed, and the realised one-step disturbance stayed inside the
sets ``W`` the guarantee was computed for. The achieved errors are reported beside the bound; an
achieved error above the certified bound would be a failure of the toolbox, and is reported so.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mpc_gantry import __version__
from mpc_gantry.errors import InputError, NotCertifiableError
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.machine.plant import PlantOptions
from mpc_gantry.models.budget import CertifiedBounds
from mpc_gantry.motion.paths import ToolPath
from mpc_gantry.motion.reference import Trajectory
from mpc_gantry.workflows.runs import (
    build_plant,
    build_trajectory,
    load_scenario_machine,
    make_controller,
)
from mpc_gantry.workflows.scenario import Scenario, load_scenario
from mpc_gantry.workflows.simulation import SimulationResult, simulate

if TYPE_CHECKING:
    from mpc_gantry.sets import SetPair

__all__ = [
    "SUMMARY_SCHEMA_VERSION",
    "Certification",
    "certify",
    "contour_bound_for_path",
    "judge",
    "replace_tolerance",
    "smallest_tolerance",
]

#: Version of the summary.json layout (docs/theory.md §9).
SUMMARY_SCHEMA_VERSION = 1


def _worst(values: Any) -> float:
    """Largest value, NaN if any entry is not finite (so that it can never pass a check)."""
    x = np.asarray(values, float)
    return float(np.max(x)) if x.size and np.all(np.isfinite(x)) else float("nan")


def _stats(values: Any) -> dict[str, float | None]:
    x = np.asarray(values, float)
    if x.size == 0:
        return {"median": None, "p99": None, "max": None}
    return {
        "median": float(np.median(x)),
        "p99": float(np.percentile(x, 99)),
        "max": float(np.max(x)),
    }


def contour_bound_for_path(bounds: CertifiedBounds, path: ToolPath) -> tuple[float, str]:
    """The tightest sound contour bound this toolbox can state for ``path``.

    The tool point ``p`` lies within the error box ``|e_x| <= ex, |e_y| <= ey`` of a reference
    point ``p_d`` on the path, so its distance to the path is at most ``|e| <= sqrt(ex^2 + ey^2)``
    (Euclidean; tighter than Lemma 1's ``ex + ey``; docs/theory.md §4).

    Parameters
    ----------
    bounds : CertifiedBounds
        The per-axis bounds ``ex``, ``ey`` [m] a verified set pair certifies.
    path : ToolPath
        The path cut (the bound does not depend on it yet: a path-specific bound would).

    Returns
    -------
    bound : float
        Certified contour bound [m].
    kind : str
        How the bound was obtained.
    """
    return bounds.euclidean, "euclidean: sqrt(eps_x_cert^2 + eps_y_cert^2)"


@dataclass
class Certification:
    """Outcome of :func:`certify` (everything the report and the JSON summary show).

    Attributes
    ----------
    scenario : Scenario
    machine : Machine
    verdict : str
        ``"PASS"`` or ``"FAIL"``.
    reasons : list of str
        Every failed link of the argument (FAIL), or what was checked (PASS).
    pair : SetPair
        The verified set pair.
    origin : str
        Where the pair came from (``"cache"``, ``"built"`` and why).
    traj : Trajectory
        The reference trajectory.
    result : SimulationResult
        The closed-loop run of the bounded-error MPC.
    bound : float
        Certified contour bound [m].
    bound_kind : str
        How the bound was obtained.
    comparison : dict of str to dict
        Summary of each controller's run (the MPC and the baselines) on the same plant and path.
    timings : dict of str to float
        Wall time per stage [s].
    runs : dict of str to SimulationResult
        The logged run of each controller in ``comparison`` (for the report's plots).
    margin : dict or None
        The robustness-margin search (:func:`mpc_gantry.workflows.margin.robustness_margin`)
        when it was asked for; None otherwise.
    """

    scenario: Scenario
    machine: Machine
    verdict: str
    reasons: list[str]
    pair: SetPair
    origin: str
    traj: Trajectory
    result: SimulationResult
    bound: float
    bound_kind: str
    comparison: dict[str, dict[str, Any]] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    runs: dict[str, SimulationResult] = field(default_factory=dict)
    margin: dict[str, Any] | None = None

    def summary(self) -> dict[str, Any]:
        """The JSON summary (the keys of docs/theory.md §9 and more)."""
        pair, res, sc = self.pair, self.result, self.scenario
        log = res.log
        ach = res.summary()
        b = pair.bounds
        return {
            "schema_version": SUMMARY_SCHEMA_VERSION,
            "toolbox_version": __version__,
            "scenario": sc.name,
            "machine": self.machine.name,
            "verdict": self.verdict,
            "reasons": list(self.reasons),
            "bounds": {
                "eps_c_m": sc.tolerance.eps_c,
                "eps_x_m": sc.tolerance.eps_x,
                "eps_y_m": sc.tolerance.eps_y,
                "certified_contour_bound_m": self.bound,
                "bound_kind": self.bound_kind,
                "lemma1_bound_m": b.lemma1,
                "euclidean_bound_m": b.euclidean,
                "certified_ex_m": b.ex,
                "certified_ey_m": b.ey,
                "certified_theta_rad": b.theta,
                "paper_theta_max_rad": sc.tolerance.theta_max,
            },
            "achieved": {
                "max_abs_ex_m": ach["max_abs_ex_m"],
                "max_abs_ey_m": ach["max_abs_ey_m"],
                "max_contour_error_m": ach["max_contour_error_m"],
                "max_abs_theta_rad": ach["max_abs_theta_rad"],
                "max_abs_current_A": ach["max_abs_current_A"],
            },
            "paper": sc.paper_result,
            "disturbance": {
                "max_utilisation": _worst(np.concatenate([log["util_x"], log["util_y"]])),
                "max_utilisation_x": _worst(log["util_x"]),
                "max_utilisation_y": _worst(log["util_y"]),
                "w_head_m_s2": pair.head.problem.info["w_head_m_s2"],
                "w_beam_N_Nm": pair.beam.problem.info["w_box_N_Nm"],
            },
            "solve_time_s": {
                "x": _stats(log["solve_time_x"]),
                "y": _stats(log["solve_time_y"]),
            },
            "safety_filter": {
                "corrected_x": int(np.sum(log["corrected_x"])),
                "corrected_y": int(np.sum(log["corrected_y"])),
                "recovery_x": int(np.sum(log["recovery_x"])),
                "recovery_y": int(np.sum(log["recovery_y"])),
                "steps": int(len(log["corrected_x"])),
            },
            "sets": {
                "count": 1 + len(pair.beam.problem.models),
                "all_verified": bool(
                    pair.head.verification["passed"] and pair.beam.verification["passed"]
                ),
                "switching_verified": bool(pair.beam.verification["passed"]),
                "origin": self.origin,
                "head_facets": pair.head.n_facets,
                "beam_facets": pair.beam.n_facets,
                "consistency_ok": pair.consistency.ok,
                "design_key": pair.key,
            },
            "run": {
                "steps": int(res.u_cmd.shape[0]),
                "duration_s": float(res.t[-1] - res.t[0]),
                "left_set_x": int(np.sum(~np.asarray(log["in_set_x"], bool))),
                "left_set_y": int(np.sum(~np.asarray(log["in_set_y"], bool))),
                "events": res.events[:50],
                "n_events": len(res.events),
            },
            "comparison": self.comparison,
            "timings_s": self.timings,
            "uncertainty": self.uncertainty_summary(),
            "w_budget": pair.budget.to_list() if pair.budget is not None else [],
            "robustness_margin": (None if self.margin is None
                                  or self.margin.get("lambda_star") is None
                                  else float(self.margin["lambda_star"])),
            "robustness_margin_search": self.margin,
            "assumptions": self.assumptions(),
        }

    def uncertainty_summary(self) -> dict[str, Any]:
        """The declared uncertainty as used (``summary.json``'s ``uncertainty``)."""
        return self.machine.uncertainty.to_dict(dataclasses.asdict(self.machine.control_params()))

    def assumptions(self) -> dict[str, list[str]]:
        """What the certificate assumes, and what it does not cover (the report's first box)."""
        unc = self.machine.uncertainty
        cp = self.machine.control_params()
        assumes = [
            "the machine's parameters lie in the declared box"
            + ("" if unc.parameters else " (none declared: the nominal machine file is exact)"),
            f"every encoder reading is within q/2 + n_bar = {cp.encoder_m / 2:.3g} m + "
            f"{unc.noise_bound_m:.3g} m of the true position",
            "the forces the models leave out stay within the force budget (w_budget) over the "
            "envelope of the sets' state constraints",
            "the controller reads encoder positions only and rebuilds velocities from two "
            "readings and the inputs it sent; the machine is at rest when the run starts",
            f"the input computed from sample k acts from sample k + {unc.delay.total:g} (the "
            "declared computation delay, modelled exactly: pending inputs are states)"
            + ("; the reference is tracked f Ts late, on the path's chords (within "
               "a Ts^2/8 of the path, included in the bounds below)"
               if unc.delay.fraction > 0 else ""),
            "between samples the errors move by at most Ts^2/8 times their largest "
            f"acceleration ({self.pair.bounds.intra_x * 1e6:.3g} um head axis, "
            f"{self.pair.bounds.intra_y * 1e6:.3g} um beam axis; included in the bounds)",
        ]
        not_covered = [
            "forces or parameter errors beyond the declared uncertainty",
            f"a computation delay other than the declared {unc.delay.total:g} samples (a "
            "computation that sometimes ends later voids the certificate for that step)",
        ]
        return {"assumes": assumes, "does_not_cover": not_covered}


def judge(
    pair: SetPair, res: SimulationResult, scenario: Scenario, bound: float,
    machine: Machine | None = None, plant_delay: int | None = None,
    plant_machine: Machine | None = None, plant_options: PlantOptions | None = None,
    beam_on: Any = None,
) -> tuple[str, list[str]]:
    """PASS/FAIL and the reasons (every failed link is listed; PASS lists what was checked).

    Parameters
    ----------
    pair : SetPair
        The verified sets the run used.
    res : SimulationResult
        The closed-loop run of the bounded-error MPC.
    scenario : Scenario
        Source of the tolerances ``eps_c``, ``eps_x``, ``eps_y`` [m].
    bound : float
        Certified contour bound for the run's path [m].
    machine : Machine, optional
        The machine with its declared uncertainty: the run's encoder readings are judged
        against the declared error bound, and its delay against the declared one.
    plant_delay : int, optional
        The input delay of the plant the run simulated [samples]; the scenario's by default.
    plant_machine : Machine, optional
        The machine the plant simulated (a campaign's drawn plant): its parameters must lie in
        the declared box of ``machine``, or the run is a FAIL with the parameter named.
    plant_options : PlantOptions, optional
        The plant's options: its drive forces must be covered by the declared detents and named
        forces (the readings are judged sample by sample in any case).
    beam_on : array of bool, optional
        Per sample, whether the beam is on (a part program): the achieved contour error is then
        judged on those samples only; the sets, W and the head range on every sample.

    Returns
    -------
    verdict : str
        ``"PASS"`` or ``"FAIL"``.
    reasons : list of str
    """
    tol = scenario.tolerance
    log = res.log
    ach = res.summary()
    fails: list[str] = []
    ok: list[str] = []

    def check(cond: bool, good: str, bad: str) -> None:
        (ok if cond else fails).append(good if cond else bad)

    check(pair.head.verification["passed"] and pair.beam.verification["passed"],
          "both sets passed the independent verifier (every segment model)",
          "a set failed the independent verifier")
    check(pair.consistency.ok, "the axes' assumptions about each other hold",
          "the axes' assumptions about each other do not hold")
    check(bound <= tol.eps_c, f"certified bound {bound * 1e3:.4g} mm <= eps_c "
          f"{tol.eps_c * 1e3:.4g} mm", f"certified bound {bound * 1e3:.4g} mm > eps_c "
          f"{tol.eps_c * 1e3:.4g} mm")
    check(pair.bounds.ex <= tol.eps_x and pair.bounds.ey <= tol.eps_y,
          "certified per-axis bounds within eps_x, eps_y",
          "certified per-axis bounds exceed eps_x or eps_y")
    ux, uy = _worst(log["util_x"]), _worst(log["util_y"])
    # NaN (a diverged or non-finite run) must fail: NaN compares False, and max() would hide it
    inside = bool(np.isfinite(ux) and np.isfinite(uy) and ux <= 1.0 and uy <= 1.0)
    check(inside, f"realised disturbance inside W (worst {max(ux, uy):.1%})",
          f"realised disturbance left W (head {ux:.1%}, beam {uy:.1%} of W): the guarantee "
          "does not cover this run")
    nx = int(np.sum(~np.asarray(log["in_set_x"], bool)))
    ny = int(np.sum(~np.asarray(log["in_set_y"], bool)))
    check(nx == 0 and ny == 0, "states stayed in their sets at every step",
          f"states left their sets (head {nx}, beam {ny} steps)")
    nrec = int(np.sum(log["recovery_x"]) + np.sum(log["recovery_y"]))
    check(nrec == 0, "no recovery law was needed", f"recovery law applied {nrec} times")
    x_range = (pair.grid.lo, pair.grid.hi)
    xm = res.q[:, 0]
    check(bool(np.all((xm >= x_range[0]) & (xm <= x_range[1]))),
          "head stayed inside the segment range the beam set covers",
          f"head left the segment range [{x_range[0]}, {x_range[1]}] m")
    where = ""
    contour_max = ach["max_contour_error_m"]
    if beam_on is not None:
        on = np.asarray(beam_on, bool)
        where = " on the beam-on samples"
        contour_max = _worst(res.contour[on]) if np.any(on) else 0.0
    check(contour_max <= bound,
          f"achieved contour error{where} {contour_max * 1e3:.4g} mm <= certified bound",
          f"achieved contour error{where} {contour_max * 1e3:.4g} mm EXCEEDS the "
          "certified bound (a toolbox defect: please report)")
    check(ach["max_abs_ex_m"] <= pair.bounds.ex and ach["max_abs_ey_m"] <= pair.bounds.ey,
          "achieved per-axis errors within the certified per-axis bounds",
          "achieved per-axis errors exceed the certified per-axis bounds")
    if machine is not None:
        _judge_declarations(machine, res, check)
        frac = (plant_options.input_delay_fraction if plant_options is not None
                else scenario.plant.input_delay_fraction)
        _judge_delay(machine, pair, scenario.plant.input_delay_steps
                     if plant_delay is None else plant_delay, frac, check)
        _judge_plant(machine, plant_machine, plant_options, check)
    return ("PASS" if not fails else "FAIL"), (fails if fails else ok)


def _judge_plant(machine: Machine, plant_machine: Machine | None,
                 plant_options: PlantOptions | None,
                 check: Callable[[bool, str, str], None]) -> None:
    """The simulated plant against the declared box: a plant outside it is never a PASS."""
    unc = machine.uncertainty
    if plant_machine is not None:
        bad = unc.violations(dataclasses.asdict(plant_machine.control_params()),
                             dataclasses.asdict(machine.control_params()))
        check(not bad, "the plant's parameters lie in the declared box",
              "the plant lies outside the declared box: " + "; ".join(bad[:4])
              + (f" (and {len(bad) - 4} more)" if len(bad) > 4 else ""))
    if plant_options is not None and plant_options.drive_forces:
        bad = unc.force_violations(plant_options.drive_forces)
        check(not bad, "the plant's drive forces are covered by the declared ones",
              "the plant's drive forces exceed the declared ones: " + "; ".join(bad[:4]))


def _judge_declarations(machine: Machine, res: SimulationResult,
                        check: Callable[[bool, str, str], None]) -> None:
    """The run against what the certificate assumes about the machine (docs/theory.md §10):
    every reading within the declared error bound, and no declared effect the model omits."""
    unc = machine.uncertainty
    bound = 0.5 * machine.control_params().encoder_m + unc.noise_bound_m
    err = np.asarray(res.log.get("reading_error_m", []), float)
    if err.size:
        n_out = int(np.sum(~(err <= bound * (1 + 1e-9) + 1e-15)))
        check(n_out == 0,
              f"every encoder reading within the declared bound q/2 + n_bar = {bound:.3g} m "
              f"(worst {np.nanmax(err):.3g} m)",
              f"{n_out} of {err.size} encoder readings outside the declared bound q/2 + n_bar = "
              f"{bound:.3g} m (worst {np.nanmax(err) if np.any(np.isfinite(err)) else err[0]:.3g}"
              " m): the certificate does not cover this noise")


def _judge_delay(machine: Machine, pair: SetPair, plant: int, plant_fraction: float,
                 check: Callable[[bool, str, str], None]) -> None:
    """The declared computation delay must be what the sets model and what the plant has."""
    delay = machine.uncertainty.delay
    modelled = {pair.head.problem.modelled_delay, pair.beam.problem.modelled_delay}
    check(modelled == {delay.total},
          f"the sets model the declared computation delay of {delay.total:g} samples"
          if delay.total else "no computation delay declared",
          f"the sets model a delay of {sorted(modelled)} samples, the machine declares "
          f"{delay.total:g}")
    simulated = plant + plant_fraction
    check(simulated == delay.total,
          f"the simulated plant's input delay ({simulated:g} samples) is the declared one",
          f"the simulated plant's input delay ({simulated:g} samples) is not the declared delay "
          f"({delay.total:g} samples): the run does not test the certificate's machine")


def certify(
    scenario: Scenario | str,
    cache_dir: str | Path | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    compare: bool = True,
    rebuild: bool = False,
    margin: bool = False,
) -> Certification:
    """Certify the cut of a scenario.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario or its name/path.
    cache_dir : path-like, optional
        Where set banks are cached (see :func:`mpc_gantry.sets.default_cache_dir`).
    progress : callable, optional
        ``progress(stage: str, k: int, K: int)``.
    compare : bool
        Also run the baselines on the same plant and path for the comparison table.
    rebuild : bool
        Recompute the set bank even when a valid cached one exists.
    margin : bool
        Also search the robustness margin lambda* of the declared uncertainty (several set
        computations) and state it in the summary and the report.

    Raises
    ------
    InputError
        Bad scenario, machine or path.
    NotCertifiableError
        No verified set pair exists for the tolerances.
    """
    from mpc_gantry.sets import get_pair

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    machine = load_scenario_machine(sc)
    say = progress or _silent_stage
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    traj = build_trajectory(sc)
    timings["trajectory"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        pair, origin = get_pair(sc, machine, cache_dir, progress=lambda m: say(m, 0, 0),
                                rebuild=rebuild)
    except NotCertifiableError as exc:
        say("searching the smallest certifiable tolerance", 0, 0)
        try:
            best = smallest_tolerance(sc, rel_tol=0.1)["eps_c_m"]
        except NotCertifiableError:
            best = None
        raise NotCertifiableError(
            f"{sc.name}: eps_c = {sc.tolerance.eps_c * 1e3:.4g} mm is not certifiable ({exc})",
            smallest_certifiable=best,
        ) from None
    timings["sets"] = time.perf_counter() - t0
    bound, kind = contour_bound_for_path(pair.bounds, traj.path)
    t0 = time.perf_counter()
    ctrl = make_controller("mpc", sc, machine, pair)
    plant = build_plant(sc, machine)
    res = simulate(plant, ctrl, traj, machine, progress=_stage_progress(say, "closed loop"))
    timings["closed_loop"] = time.perf_counter() - t0
    verdict, reasons = judge(pair, res, sc, bound, machine, plant_machine=plant.machine,
                             plant_options=plant.options)
    comparison = {"mpc": res.summary()}
    runs: dict[str, SimulationResult] = {"mpc": res}
    if compare:
        for name in ("mpc-nosets", "independent", "decoupling"):
            t0 = time.perf_counter()
            try:
                c = make_controller(name, sc, machine, pair)
            except ImportError:
                continue
            r = simulate(build_plant(sc, machine), c, traj, machine,
                         progress=_stage_progress(say, name))
            comparison[name] = r.summary()
            runs[name] = r
            timings[name] = time.perf_counter() - t0
    cert = Certification(
        scenario=sc,
        machine=machine,
        verdict=verdict,
        reasons=reasons,
        pair=pair,
        origin=origin,
        traj=traj,
        result=res,
        bound=bound,
        bound_kind=kind,
        comparison=comparison,
        timings=timings,
        runs=runs,
    )
    if margin:
        from mpc_gantry.workflows.margin import robustness_margin

        t0 = time.perf_counter()
        say("robustness margin", 0, 0)
        try:
            cert = dataclasses.replace(cert, margin=robustness_margin(sc))
        except (InputError, NotCertifiableError) as exc:
            cert = dataclasses.replace(cert, margin={"lambda_star": None, "note": str(exc)})
        timings["margin"] = time.perf_counter() - t0
    return cert


def _silent_stage(stage: str, k: int = 0, K: int = 0) -> None:
    """The default progress callback of :func:`certify`: says nothing."""


def _stage_progress(
    say: Callable[[str, int, int], None], stage: str
) -> Callable[[int, int], None]:
    """The closed loop's ``progress(k, K)`` reported as ``say(stage, k, K)``."""
    return lambda k, K: say(stage, k, K)


def smallest_tolerance(
    scenario: Scenario | str,
    rel_tol: float = 0.02,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Smallest certifiable contour tolerance, by bisection on a common scale of (eps_x, eps_y).

    The split ``eps_x : eps_y`` of the scenario is kept. Each trial computes and verifies a set
    pair; the result is the smallest scale that produced one (with the bracket it lies in).

    Parameters
    ----------
    scenario : Scenario or str
        A scenario or its name/path.
    rel_tol : float
        Relative width of the final bracket (dimensionless).
    progress : callable, optional
        ``progress(message)`` before each bisection trial.

    Returns
    -------
    dict
        ``eps_c_m`` (certifiable, with the certified Euclidean and Lemma-1 bounds there),
        ``bracket`` [m] and the number of trials.

    Raises
    ------
    NotCertifiableError
        No certifiable tolerance up to 1000 times the scenario's, or none that verifies.
    """
    from mpc_gantry.sets import compute_pair

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    machine = load_scenario_machine(sc)
    say = progress or (lambda msg: None)
    ex0, ey0 = sc.tolerance.eps_x, sc.tolerance.eps_y

    def trial(s: float, verify_sets: bool = False) -> SetPair | None:
        try:
            return compute_pair(sc, machine, eps_x=ex0 * s, eps_y=ey0 * s,
                                verify_sets=verify_sets)
        except NotCertifiableError:
            return None

    hi = 1.0
    pair_hi = trial(hi)
    n = 1
    while pair_hi is None and hi < 1e3:
        hi *= 2.0
        pair_hi = trial(hi)
        n += 1
    if pair_hi is None:
        raise NotCertifiableError(f"{sc.name}: no certifiable tolerance up to 1000x the scenario's")
    lo = hi / 2.0
    while trial(lo) is not None and lo > 1e-4:
        hi, lo = lo, lo / 2.0
        n += 1
    while (hi - lo) / hi > rel_tol:
        mid = math.sqrt(lo * hi)
        say(f"trial scale {mid:.4g}")
        p = trial(mid)
        n += 1
        if p is None:
            lo = mid
        else:
            hi = mid
    # the trials are existence checks; the answer is verified (and moved up until it verifies)
    pair_hi = trial(hi, verify_sets=True)
    while pair_hi is None and hi < 1e3:
        hi *= 1.0 + rel_tol
        pair_hi = trial(hi, verify_sets=True)
        n += 1
    if pair_hi is None:
        raise NotCertifiableError(f"{sc.name}: the tolerance search found no verified set pair")
    return {
        "scenario": sc.name,
        "eps_c_m": (ex0 + ey0) * hi,
        "eps_x_m": ex0 * hi,
        "eps_y_m": ey0 * hi,
        "bracket_eps_c_m": [(ex0 + ey0) * lo, (ex0 + ey0) * hi],
        "certified_lemma1_m": pair_hi.bounds.lemma1,
        "certified_euclidean_m": pair_hi.bounds.euclidean,
        "trials": n,
    }


def replace_tolerance(sc: Scenario, eps_c: float) -> Scenario:
    """The scenario with its tolerances scaled to ``eps_c`` (split kept).

    Parameters
    ----------
    sc : Scenario
    eps_c : float
        New contour tolerance [m]; ``eps_x`` and ``eps_y`` are scaled by ``eps_c / sc.eps_c``.

    Returns
    -------
    Scenario
    """
    s = eps_c / sc.tolerance.eps_c
    tol = dataclasses.replace(
        sc.tolerance, eps_c=eps_c, eps_x=sc.tolerance.eps_x * s, eps_y=sc.tolerance.eps_y * s
    )
    return dataclasses.replace(sc, tolerance=tol)
