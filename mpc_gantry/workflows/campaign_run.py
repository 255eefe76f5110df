"""One run of a robustness campaign: its specification, the injected faults and the responses to
them, the closed loop, and the record of what happened.

A run cuts a path of a campaign family (:mod:`mpc_gantry.workflows.campaign_paths`) on the
high-fidelity plant of a *perturbed* machine, with its own noise, quantisation and input delay,
under the bounded-error MPC whose sets were certified for the *nominal* machine. The record says
whether the certified contour bound held, whether the guarantee covered the run (path inside the
envelope, disturbance inside ``W``, feedback from the encoders), and the first step at which each
cause of a lapse shows in the logs.

Faults and their responses:

* a solver that fails or runs out of iterations: the MPC's safe fallback input (existing logic of
  :class:`~mpc_gantry.control.mpc.AxisMPC`), counted as ``solver_failures``;
* a NaN or out-of-range measurement: rejected by :class:`MeasurementGuard`, the last valid reading
  is held, counted as ``measurement_faults`` (the guarantee does not cover such a run);
* a state outside its set: the recovery law of the controller, counted and attributed;
* a set bank a worker cannot load: an ``error`` run with the cause ``set bank refused``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mpc_gantry.errors import CacheError, InputError
from mpc_gantry.fileio import jsonable
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.machine.plant import DriveForce
from mpc_gantry.motion.paths import ToolPath
from mpc_gantry.workflows.campaign_paths import build_run_path
from mpc_gantry.workflows.certification import contour_bound_for_path, judge
from mpc_gantry.workflows.declared_draws import with_factors
from mpc_gantry.workflows.runs import (
    build_limits,
    build_plant,
    build_trajectory,
    load_scenario_machine,
    make_controller,
)
from mpc_gantry.workflows.scenario import Scenario
from mpc_gantry.workflows.simulation import SimulationResult, simulate

if TYPE_CHECKING:
    from mpc_gantry.sets import SetPair

__all__ = [
    "Fault",
    "MeasurementGuard",
    "RunSpec",
    "measurement_ranges",
    "perturbed_machine",
    "remember_pair",
    "run_one",
]

#: Exit status of a worker killed by the injected fault (``Fault.die_step``).
_DIE_STATUS = 86


@dataclass(frozen=True)
class Fault:
    """A fault injected into one run (for testing the responses; all empty by default).

    Parameters
    ----------
    solver_fail_steps : tuple of int
        Steps at which the head-axis OSQP solve is limited to one iteration (it runs out).
    bad_measurement_steps : tuple of int
        Steps after which the head encoder reads NaN (even entries) or an out-of-range value
        (odd entries of the tuple).
    kick_step : int or None
        Step after which the beam is pushed by ``kick_mps`` [m/s] (a state outside its set).
    kick_mps : float
        Velocity jump of the push [m/s].
    die_step : int or None
        Step at which the worker process exits abruptly (``os._exit``).
    die_once_marker : str or None
        With ``die_step``: die only if this file does not exist yet (it is created first), so
        that the re-submitted run succeeds.
    """

    solver_fail_steps: tuple[int, ...] = ()
    bad_measurement_steps: tuple[int, ...] = ()
    kick_step: int | None = None
    kick_mps: float = 0.05
    die_step: int | None = None
    die_once_marker: str | None = None


@dataclass(frozen=True)
class RunSpec:
    """Everything one run needs (sampled in the parent, so it is reproducible).

    Attributes
    ----------
    index : int
    seed : int
        The run's seed (from the campaign's SeedSequence); seeds the plant noise.
    factors : dict
        Parameter name -> multiplicative factor on the nominal value.
    noise_std_m : float
        Encoder noise [m].
    quantise : bool
    input_delay_steps : int
    path_kind : str
    path_params : dict
        Parameters of the path builder (lengths in m, angles in rad).
    feed_mps : float
        Path feed ``v_path`` [m/s].
    fault : Fault
    noise_bound_m : float
        Half-width of the run's uniform (bounded) encoder noise [m].
    drive_forces : tuple of dict
        The run's detents and constant drive forces (fields of
        :class:`~mpc_gantry.machine.plant.DriveForce`).
    input_delay_fraction : float
        A further fraction of a sample of input delay [samples] (the declared one in a
        declared campaign).
    """

    index: int
    seed: int
    factors: dict[str, float]
    noise_std_m: float
    quantise: bool
    input_delay_steps: int
    path_kind: str
    path_params: dict[str, Any]
    feed_mps: float
    fault: Fault = field(default_factory=Fault)
    noise_bound_m: float = 0.0
    drive_forces: tuple[dict[str, Any], ...] = ()
    input_delay_fraction: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON)."""
        d: dict[str, Any] = jsonable(dataclasses.asdict(self))
        return d

    def key(self) -> str:
        """Hash of the spec (a finished result is reused only for the same spec)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()


def perturbed_machine(machine: Machine, factors: dict[str, float]) -> Machine:
    """``machine`` with each named native parameter multiplied by its factor.

    Parameters
    ----------
    machine : Machine
        The nominal machine.
    factors : dict of str to float
        Parameter name (of ``machine.params``) -> multiplicative factor (dimensionless).

    Returns
    -------
    Machine
        A copy named ``"<name> (perturbed)"``.

    Raises
    ------
    InputError
        A name that is not a parameter of the machine.
    """
    for name in factors:
        if not hasattr(machine.params, name):
            raise InputError("factors", name, f"a parameter of a {machine.kind} machine")
    scaled = with_factors(machine, {k: float(f) for k, f in factors.items()})
    return dataclasses.replace(scaled, name=f"{machine.name} (perturbed)")


# ----------------------------------------------------------------------------------- faults


def measurement_ranges(
    machine: Machine, margin_m: float = 0.05
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Plausible encoder ranges ``(x_range, y_range)`` [m] for :class:`MeasurementGuard`.

    The head encoder reads ``x_m`` (the head travel); the drive encoders read
    ``y_N -/+ L sin(theta)`` with ``y_N = y_tool + d``, so their range is the beam travel widened
    by the head offset ``|d|`` (0.075 m on the Garcia machine: a range without it rejects valid
    readings at the end of the travel). ``margin_m`` [m] on top: the guard catches garbage and
    glitches, not small overtravel.

    Parameters
    ----------
    machine : Machine
    margin_m : float
        Extra range on each side [m].

    Returns
    -------
    x_range, y_range : (float, float)
        Head and drive encoder ranges [m].
    """
    (x_lo, x_hi), (y_lo, y_hi) = machine.travel()
    d = abs(machine.control_params().d)
    return ((x_lo - margin_m, x_hi + margin_m),
            (y_lo - d - margin_m, y_hi + d + margin_m))


class MeasurementGuard:
    """Plant wrapper that rejects NaN or out-of-range encoder readings.

    The response to a bad reading: the last valid reading is held (the controller sees a
    stale but plausible measurement), an event is logged, and the count grows. A run with any
    rejected reading is not covered by the guarantee (its feedback was not the encoders').

    Parameters
    ----------
    plant : GantryPlant
    x_range, y_range : (float, float)
        Plausible ranges of the head and drive encoders [m] (the travel plus a margin).
    inject : dict of int to str
        Test hook: ``step -> "nan" | "range"`` corrupts the head reading after that step.
    """

    def __init__(self, plant: Any, x_range: tuple[float, float], y_range: tuple[float, float],
                 inject: dict[int, str] | None = None):
        self._plant = plant
        self.x_range = x_range
        self.y_range = y_range
        self.inject = dict(inject or {})
        self.rejected = 0
        self.events: list[str] = []
        self._last: Any = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plant, name)

    def _ok(self, meas: Any) -> bool:
        vals = (meas.x_m, meas.y_1, meas.y_2)
        if not all(math.isfinite(v) for v in vals):
            return False
        return bool(self.x_range[0] <= meas.x_m <= self.x_range[1]
                    and all(self.y_range[0] <= v <= self.y_range[1] for v in vals[1:]))

    def _check(self, meas: Any) -> Any:
        # the plant's sample counter: GantryPlant exposes none, and the guard needs the step
        # only to inject faults and to label its events
        k = self._plant._k
        bad = self.inject.get(k)
        if bad is not None:
            val = math.nan if bad == "nan" else self.x_range[1] + 1.0
            meas = dataclasses.replace(meas, x_m=val)
        if self._ok(meas):
            self._last = meas
            return meas
        self.rejected += 1
        self.events.append(f"step {k}: measurement ({meas.x_m!r}, {meas.y_1!r}, {meas.y_2!r}) "
                           "rejected (NaN or out of range); last valid reading held")
        if self._last is None:
            raise RuntimeError("the first measurement is invalid: nothing to hold")
        return self._last

    def measure(self) -> Any:
        """The plant's measurement, checked."""
        return self._check(self._plant.measure())

    def step(self, u: Any) -> Any:
        """Step the plant; its measurement, checked.

        Parameters
        ----------
        u : array_like (3,)
            Input currents ``(i_x, i_1, i_2)`` [A].
        """
        return self._check(self._plant.step(u))


class _Kicker:
    """Plant wrapper that pushes the beam (a velocity jump) after one step."""

    def __init__(self, plant: Any, step: int, dv: float):
        self._plant, self._step, self._dv = plant, step, dv

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plant, name)

    def step(self, u: Any) -> Any:
        meas = self._plant.step(u)
        if self._plant._k == self._step:
            self._plant._s[4] += self._dv  # the push acts between samples
            meas = self._plant.measure()
        return meas


def _limit_iterations(mpc: Any, steps: set[int]) -> None:
    """Make the real OSQP solve run out of iterations at ``steps``.

    One iteration alone is not enough: warm-started from the shifted plan, OSQP often meets the
    default tolerances after one step. With tolerances far below what one iteration reaches it
    stops at ``max_iter`` with status "maximum iterations reached".
    """
    o = mpc.settings.osqp
    for runner in mpc._runners:
        orig = runner.solve
        counter = {"k": 0}

        def solve(orig: Any = orig, runner: Any = runner, counter: dict[str, int] = counter) -> Any:
            k = counter["k"]
            counter["k"] += 1
            if k not in steps:
                return orig()
            runner.solver.update_settings(max_iter=1, check_termination=1, eps_abs=1e-14,
                                          eps_rel=1e-14)
            try:
                return orig()
            finally:
                runner.solver.update_settings(max_iter=o.max_iter,
                                              check_termination=o.check_termination,
                                              eps_abs=o.eps_abs, eps_rel=o.eps_rel)

        runner.solve = solve


def _die_after(step: int, marker: str | None) -> Callable[[int, int], None]:
    """A progress callback that kills the worker process once the loop passes ``step``."""

    def progress(k: int, K: int) -> None:
        if k > step and (marker is None or not os.path.exists(marker)):
            if marker is not None:
                Path(marker).touch()
            os._exit(_DIE_STATUS)  # simulates a worker killed mid-run (no cleanup, no result)

    return progress


# ----------------------------------------------------------------------------------- one run

#: The verified set pair of this process, by (bank directory, scenario hash): a worker loads the
#: bank once, not once per run.
_PAIR_CACHE: dict[tuple[str, str], SetPair] = {}


def remember_pair(bank_dir: str, scenario: Scenario, pair: SetPair) -> None:
    """Make ``pair`` the set pair this process uses for ``bank_dir`` (the parent of a campaign
    passes the pair it just loaded or built and verified to its own, sequential runs).

    Parameters
    ----------
    bank_dir : str
        Directory of the verified set bank.
    scenario : Scenario
    pair : SetPair
    """
    _PAIR_CACHE.clear()
    _PAIR_CACHE[(bank_dir, scenario.hash())] = pair


def _load_pair_cached(bank_dir: str, scenario: Scenario, machine: Machine) -> SetPair:
    from mpc_gantry.sets import load_pair

    key = (bank_dir, scenario.hash())
    if key not in _PAIR_CACHE:
        _PAIR_CACHE.clear()
        _PAIR_CACHE[key] = load_pair(bank_dir, scenario, machine)
    return _PAIR_CACHE[key]


def _first(mask: Any) -> int | None:
    idx = np.flatnonzero(np.asarray(mask, bool))
    return int(idx[0]) if idx.size else None


def _path_in_envelope(path: ToolPath, env: dict[str, Any]) -> str | None:
    lo, hi = path.bounding_box()
    x_lo, x_hi = env["x_range_m"]
    y_lo, y_hi = env["y_range_m"]
    if lo[0] < x_lo or hi[0] > x_hi:
        return (f"path spans x in [{lo[0]:.4g}, {hi[0]:.4g}] m, outside the head range "
                f"[{x_lo:.4g}, {x_hi:.4g}] m of the beam sets")
    if lo[1] < y_lo or hi[1] > y_hi:
        return f"path spans y in [{lo[1]:.4g}, {hi[1]:.4g}] m, outside the travel"
    return None


def run_one(spec: RunSpec, scenario: Scenario, bank_dir: str,
            env: dict[str, Any]) -> dict[str, Any]:
    """Execute one run and return its record (plain data; never raises for a run's failure).

    Parameters
    ----------
    spec : RunSpec
    scenario : Scenario
    bank_dir : str
        Directory of the verified set bank of the nominal machine.
    env : dict
        The certified envelope (:func:`mpc_gantry.workflows.campaign.envelope`).

    Returns
    -------
    dict
        Keys: ``index``, ``spec_key``, ``spec``, ``status`` ("ok" or "error"), ``outcome`` (one of
        :data:`mpc_gantry.workflows.campaign_summary.OUTCOMES`), ``bound_m``,
        ``max_contour_error_m``, ``bound_held``, ``max_utilisation`` (and ``_x``, ``_y``),
        ``recovery``, ``solver_failures``, ``left_set_steps``, ``measurement_faults``, ``causes``
        (cause -> first step), ``first_violation_step``, ``verdict``, ``reasons``, ``events``,
        ``wall_time_s``.
    """
    t0 = time.perf_counter()
    rec: dict[str, Any] = {"index": spec.index, "spec_key": spec.key(), "spec": spec.to_dict()}
    try:
        rec.update(_run_one(spec, scenario, bank_dir, env))
        rec["status"] = "ok"
    except Exception as exc:  # noqa: BLE001 - a run's failure is a result, never lost
        rec.update(status="error", outcome="error", error=f"{type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc(limit=6), causes={})
        if isinstance(exc, CacheError):
            rec["causes"] = {"set bank refused": None}
    rec["wall_time_s"] = time.perf_counter() - t0
    return rec


def _run_one(spec: RunSpec, scenario: Scenario, bank_dir: str,
             env: dict[str, Any]) -> dict[str, Any]:
    machine = load_scenario_machine(scenario)
    pair = _load_pair_cached(bank_dir, scenario, machine)
    path = build_run_path(spec.path_kind, spec.path_params, scenario)
    bound, _ = contour_bound_for_path(pair.bounds, path)
    outside = _path_in_envelope(path, env)
    # per-axis limits are the scenario's (the certified ones); only the path feed varies, downwards
    limits = dataclasses.replace(build_limits(scenario),
                                 v_path=min(spec.feed_mps, env["v_path_mps"]))
    traj = build_trajectory(scenario, path, limits)
    plant_machine = perturbed_machine(machine, spec.factors)
    plant = build_plant(scenario, plant_machine, draw=False,
                        quantise=spec.quantise, noise_std_m=spec.noise_std_m,
                        input_delay_steps=spec.input_delay_steps,
                        input_delay_fraction=spec.input_delay_fraction, seed=spec.seed,
                        noise_bound_m=spec.noise_bound_m,
                        drive_forces=tuple(DriveForce(**d) for d in spec.drive_forces))
    f = spec.fault
    inject = {k: ("nan" if i % 2 == 0 else "range")
              for i, k in enumerate(f.bad_measurement_steps)}
    x_range, y_range = measurement_ranges(machine)
    guard = MeasurementGuard(plant, x_range, y_range, inject=inject)
    sim_plant: Any = guard
    if f.kick_step is not None:
        sim_plant = _Kicker(guard, f.kick_step, f.kick_mps)
    ctrl: Any = make_controller("mpc", scenario, machine, pair)
    if f.solver_fail_steps:
        _limit_iterations(ctrl.mpc_x, set(f.solver_fail_steps))
    progress = None if f.die_step is None else _die_after(f.die_step, f.die_once_marker)
    res = simulate(sim_plant, ctrl, traj, machine, progress=progress)
    # judged like a certificate: the readings against the declared bound, the run's delay
    # against the declared one (a run outside the declared machine is flagged, not passed)
    verdict, reasons = judge(pair, res, scenario, bound, machine,
                             plant_delay=spec.input_delay_steps, plant_machine=plant_machine,
                             plant_options=plant.options)
    out: dict[str, Any] = {"bound_m": bound, "path_length_m": path.length}
    out.update(_evaluate(res, guard, bound, outside, verdict))
    out["reasons"] = reasons
    out["steps"] = int(res.u_cmd.shape[0])
    out["events"] = (guard.events + res.events)[:40]
    out["n_events"] = len(guard.events) + len(res.events)
    return out


def _causes(ux: np.ndarray, uy: np.ndarray, left: np.ndarray, rec_mask: np.ndarray,
            fail_steps: list[str], guard: MeasurementGuard) -> dict[str, int | None]:
    """What the logs show, each with the first step it shows at."""
    causes: dict[str, int | None] = {}
    util_bad = ~np.isfinite(ux) | ~np.isfinite(uy) | (ux > 1.0) | (uy > 1.0)
    if util_bad.any():
        causes["disturbance outside W"] = _first(util_bad)
    if left.any():
        causes["left the set"] = _first(left)
    if rec_mask.any():
        causes["recovery law"] = _first(rec_mask)
    if fail_steps:
        causes["solver failure"] = int(fail_steps[0].split()[1].rstrip(":"))
    if guard.rejected:
        causes["measurement fault"] = int(guard.events[0].split()[1].rstrip(":"))
    return causes


def _outcome(outside: str | None, held: bool, verdict: str, rejected: int) -> str:
    """The run's outcome (one of :data:`mpc_gantry.workflows.campaign_summary.OUTCOMES`)."""
    if outside:
        return "outside_envelope"
    if not held:
        return "broke_bound"
    if verdict == "PASS" and not rejected:
        return "certified"
    return "held_uncovered"


def _evaluate(res: SimulationResult, guard: MeasurementGuard, bound: float, outside: str | None,
              verdict: str) -> dict[str, Any]:
    """The figures of a finished run: worst error against the bound, use of ``W``, counts and
    causes."""
    log = res.log
    ux = np.asarray(log["util_x"], float)
    uy = np.asarray(log["util_y"], float)
    left = ~np.asarray(log["in_set_x"], bool) | ~np.asarray(log["in_set_y"], bool)
    rec_mask = np.asarray(log["recovery_x"], bool) | np.asarray(log["recovery_y"], bool)
    fail_steps = [e for e in res.events if "solver failed" in e]
    contour = np.asarray(res.contour, float)
    worst = float(np.max(contour)) if np.all(np.isfinite(contour)) else math.nan
    held = bool(math.isfinite(worst) and worst <= bound)
    # the contour sample k is the state after input k-1; util/in_set index k is step k
    over = _first(~np.isfinite(contour) | (contour > bound))
    causes = _causes(ux, uy, left, rec_mask, fail_steps, guard)
    outcome = _outcome(outside, held, verdict, guard.rejected)
    if outcome == "broke_bound" and not causes:
        causes["none in the logs (a toolbox defect: please report)"] = over
    return {
        "outcome": outcome,
        "envelope": "inside" if not outside else f"outside the certified envelope: {outside}",
        "max_contour_error_m": worst,
        "bound_held": held,
        "ratio_to_bound": worst / bound if bound > 0 else math.nan,
        "max_abs_ex_m": float(np.max(np.abs(res.e_x))),
        "max_abs_ey_m": float(np.max(np.abs(res.e_y))),
        "max_utilisation": float(max(np.max(ux), np.max(uy))) if ux.size else math.nan,
        "max_utilisation_x": float(np.max(ux)) if ux.size else math.nan,
        "max_utilisation_y": float(np.max(uy)) if uy.size else math.nan,
        "recovery": int(rec_mask.sum()),
        "solver_failures": len(fail_steps),
        "left_set_steps": int(left.sum()),
        "measurement_faults": guard.rejected,
        "causes": causes,
        "first_violation_step": over,
        "verdict": verdict,
    }
