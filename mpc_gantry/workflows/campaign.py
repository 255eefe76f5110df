"""Robustness campaign: many closed-loop runs of one scenario with sampled variations.

Every run cuts a path of a family (the scenario's own path, circles of several radii and feeds,
rounded-corner rectangles, a figure-eight, random line/arc sequences) on the high-fidelity plant
built from a *perturbed* machine (masses, friction, stiffness, force constants off their nominal
values), with sampled measurement noise, quantisation and input delay, under the bounded-error
MPC whose sets were certified for the *nominal* machine and the scenario's feed limits. Each run
records whether the certified contour bound held, the worst contour error, the worst utilisation
of ``W``, recovery-law activations and solver failures, and the cause the logs show when the
guarantee lapsed or the bound broke.

The guarantee covers a run only when its path is inside the certified envelope (the scenario's
per-axis feed limits, which every generated trajectory obeys by construction, and the head
operating range ``[pair.grid.lo, pair.grid.hi]`` of the beam sets) and the realised one-step
disturbance stayed in ``W``. A run outside the envelope is reported as such, never counted as a
bound violation; a run whose disturbance left ``W`` is flagged by that evidence.

Execution is sequential by default; ``jobs > 1`` uses joblib (loky processes), and
``backend="dask"`` / ``"ray"`` run the same function through joblib's cluster backends. Each run
has its own seed from one :class:`numpy.random.SeedSequence`, is written to
``OUT/runs/run_NNNNN.json`` (atomically) as it finishes, and a restarted campaign skips the runs
already written.

Faults and their responses (each logged in the run's ``events`` or the campaign log):

* a solver that fails or runs out of iterations: the MPC's safe fallback input (existing logic of
  :class:`~mpc_gantry.control.mpc.AxisMPC`), counted as ``solver_failures``;
* a NaN or out-of-range measurement: rejected by :class:`MeasurementGuard`, the last valid reading
  is held, counted as ``measurement_faults`` (the guarantee does not cover such a run);
* a state outside its set: the recovery law of the controller, counted and attributed;
* a corrupted or stale set file: refused by :func:`~mpc_gantry.sets.bank.load_pair`; the parent
  rebuilds and verifies the bank (logged), a worker that cannot load it records an ``error`` run;
* a worker that dies: the finished runs are kept, the unfinished ones are re-submitted, and a run
  that kills its worker again is recorded as an ``error`` run ("worker died").
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mpc_gantry.errors import CacheError, InputError
from mpc_gantry.fileio import write_atomic

CAMPAIGN_SCHEMA_VERSION = 1
PATH_KINDS = ("scenario", "circle", "rounded_rect", "figure_eight", "random")
BACKENDS = ("loky", "dask", "ray")
#: Machine parameters each relative range perturbs (names of YuanParams / GarciaParams).
PARAM_GROUPS = {
    "yuan": {
        "mass": ("M1", "M2", "Me", "Mn"),
        "friction": ("b_x", "b_y"),
        "stiffness": ("k_r", "k_s"),
        "force_constant": ("k_x", "k_y"),
    },
    "garcia": {
        "mass": ("m_1", "m_2", "m_b", "m_h"),
        "friction": ("c_g1", "c_g2", "c_y", "c_c1", "c_c2", "c_cy"),
        "stiffness": ("k_b1", "k_b2"),
        "force_constant": (),
    },
}
#: Outcomes of a run (``RunRecord["outcome"]``).
OUTCOMES = ("certified", "held_uncovered", "broke_bound", "outside_envelope", "error")


# ----------------------------------------------------------------------------------- settings


def _range(value: Any, name: str, lo: float = 0.0, hi: float = math.inf) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(
            name, value, f"a pair (lo, hi) with {lo:g} <= lo <= hi <= {hi:g}"
        ) from None
    if not (math.isfinite(a) and math.isfinite(b) and lo <= a <= b <= hi):
        raise InputError(name, value, f"a pair (lo, hi) with {lo:g} <= lo <= hi <= {hi:g}")
    return a, b


@dataclass(frozen=True)
class Variation:
    """What a campaign varies, and by how much.

    Parameters
    ----------
    mass, friction, stiffness, force_constant : float
        Relative half-ranges: each parameter of the group is multiplied by an independent factor
        drawn uniformly from ``[1 - r, 1 + r]`` (dimensionless, ``0 <= r < 1``).
    noise_std_m : (float, float)
        Range of the encoder noise standard deviation [m] (uniform).
    quantise : bool or None
        Encoder quantisation; None keeps the scenario's setting.
    input_delay_steps : (int, int)
        Range of the input delay [samples] (uniform over the integers, both ends included).
    paths : tuple of str
        Path kinds to draw from (uniformly): ``"scenario"``, ``"circle"``, ``"rounded_rect"``,
        ``"figure_eight"``, ``"random"``.
    feed_fraction : (float, float)
        Range of the path feed as a fraction of the scenario's feed ``v_path`` (or of the smaller
        per-axis ``v_max`` when the scenario has none); in ``(0, 1]`` so that the feed limits hold.
    """

    mass: float = 0.0
    friction: float = 0.0
    stiffness: float = 0.0
    force_constant: float = 0.0
    noise_std_m: tuple[float, float] = (0.0, 0.0)
    quantise: bool | None = None
    input_delay_steps: tuple[int, int] = (0, 0)
    paths: tuple[str, ...] = ("scenario",)
    feed_fraction: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        for name in ("mass", "friction", "stiffness", "force_constant"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0.0 <= v < 1.0):
                raise InputError(f"variation.{name}", v, "a relative half-range in [0, 1)")
        object.__setattr__(self, "noise_std_m", _range(self.noise_std_m,
                                                       "variation.noise_std_m", 0.0, 1e-3))
        d = self.input_delay_steps
        if (not isinstance(d, Sequence) or len(d) != 2
                or not all(isinstance(x, int) and not isinstance(x, bool) for x in d)
                or not (0 <= d[0] <= d[1] <= 100)):
            raise InputError("variation.input_delay_steps", d,
                             "a pair of integers (lo, hi) with 0 <= lo <= hi <= 100")
        object.__setattr__(self, "input_delay_steps", (int(d[0]), int(d[1])))
        if self.quantise is not None and not isinstance(self.quantise, bool):
            raise InputError("variation.quantise", self.quantise, "True, False or None")
        p = tuple(self.paths) if not isinstance(self.paths, str) else (self.paths,)
        if not p or any(k not in PATH_KINDS for k in p):
            raise InputError("variation.paths", self.paths,
                             f"a non-empty list of {', '.join(PATH_KINDS)}")
        object.__setattr__(self, "paths", p)
        f = _range(self.feed_fraction, "variation.feed_fraction", 0.0, 1.0)
        if f[0] <= 0.0:
            raise InputError("variation.feed_fraction", self.feed_fraction, "a range in (0, 1]")
        object.__setattr__(self, "feed_fraction", f)


#: A modest default: +-10 % masses and friction, +-5 % force constants, a little noise.
DEFAULT_VARIATION = Variation(
    mass=0.1, friction=0.1, stiffness=0.1, force_constant=0.05,
    noise_std_m=(0.0, 2e-7), input_delay_steps=(0, 0),
    paths=("scenario", "circle", "rounded_rect", "figure_eight", "random"),
    feed_fraction=(0.5, 1.0),
)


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
    """

    index: int
    seed: int
    factors: dict
    noise_std_m: float
    quantise: bool
    input_delay_steps: int
    path_kind: str
    path_params: dict
    feed_mps: float
    fault: Fault = field(default_factory=Fault)

    def to_dict(self) -> dict:
        """Plain data (JSON)."""
        return _plain(dataclasses.asdict(self))

    def key(self) -> str:
        """Hash of the spec (a finished result is reused only for the same spec)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class CampaignSettings:
    """How a campaign runs.

    Parameters
    ----------
    runs : int
        Number of runs (>= 1).
    seed : int
        Root seed of the SeedSequence (>= 0).
    variation : Variation
    jobs : int
        Parallel workers (1 = sequential in this process).
    backend : str
        joblib backend for ``jobs > 1`` or a cluster: ``"loky"``, ``"dask"``, ``"ray"``.
    dask_address : str or None
        Scheduler address of an existing Dask cluster (``backend="dask"``); None starts a
        ``LocalCluster`` with ``jobs`` workers.
    retries : int
        How often unfinished runs are re-submitted after a worker died (>= 0).
    faults : dict of int to Fault
        Injected faults by run index.
    """

    runs: int = 20
    seed: int = 0
    variation: Variation = DEFAULT_VARIATION
    jobs: int = 1
    backend: str = "loky"
    dask_address: str | None = None
    retries: int = 1
    faults: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, lo in (("runs", 1), ("seed", 0), ("jobs", 1), ("retries", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise InputError(f"campaign.{name}", v, f"an integer >= {lo}")
        if self.backend not in BACKENDS:
            raise InputError("campaign.backend", self.backend, f"one of {', '.join(BACKENDS)}")
        if not isinstance(self.variation, Variation):
            raise InputError("campaign.variation", self.variation, "a Variation")
        for k, v in self.faults.items():
            if not isinstance(v, Fault) or not isinstance(k, int) or not 0 <= k < self.runs:
                raise InputError("campaign.faults", {k: v},
                                 f"run index in [0, {self.runs}) -> Fault")


# ----------------------------------------------------------------------------------- helpers


def _plain(x: Any) -> Any:
    from mpc_gantry.reports.certification import _jsonable

    return _jsonable(x)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as JSON to ``path`` atomically (temp file in the same dir, fsync, replace)."""
    write_atomic(path, json.dumps(_plain(data), indent=1, sort_keys=True, allow_nan=False))


def envelope(scenario, pair, margin_m: float = 2e-3) -> dict:
    """The certified envelope of a campaign: head range, beam travel and feed limits.

    Parameters
    ----------
    scenario : Scenario
    pair : SetPair
    margin_m : float
        Clearance kept from the head range when paths are generated [m].
    """
    from mpc_gantry.machine.parameters import load_machine

    (_, _), (y_lo, y_hi) = load_machine(scenario.machine).travel()
    f = scenario.feed
    v_feed = f.v_path if f.v_path else min(f.v_max)
    return {
        "x_range_m": [float(pair.grid.lo), float(pair.grid.hi)],
        "y_range_m": [float(y_lo), float(y_hi)],
        "v_max_mps": list(f.v_max),
        "a_max_mps2": list(f.a_max),
        "v_path_mps": v_feed,
        "margin_m": margin_m,
    }


# ----------------------------------------------------------------------------------- paths


def build_run_path(kind: str, params: dict, scenario):
    """The tool path of a run (lines and arcs, lengths in m).

    Parameters
    ----------
    kind : str
        One of :data:`PATH_KINDS`.
    params : dict
        As sampled by :func:`sample_runs` (``center`` [m], ``radius`` [m], ...).
    scenario : Scenario
        Source of the ``"scenario"`` path.
    """
    from mpc_gantry.motion import paths as P
    from mpc_gantry.workflows.certification import build_path

    if kind == "scenario":
        return build_path(scenario)
    c = np.asarray(params.get("center", (0.0, 0.0)), float)
    if kind == "circle":
        return P.yuan_circle(radius=params["radius"], center=tuple(c),
                             lead_in=params.get("lead_in", 0.03),
                             lead_out=params.get("lead_out", 0.03))
    if kind == "rounded_rect":
        w, h, r = params["width"], params["height"], params["corner_radius"]
        x0, x1 = c[0] - w / 2, c[0] + w / 2
        y0, y1 = c[1] - h / 2, c[1] + h / 2
        segs = [
            P.Line((x0 + r, y0), (x1 - r, y0)),
            P.Arc((x1 - r, y0 + r), r, -math.pi / 2, math.pi / 2),
            P.Line((x1, y0 + r), (x1, y1 - r)),
            P.Arc((x1 - r, y1 - r), r, 0.0, math.pi / 2),
            P.Line((x1 - r, y1), (x0 + r, y1)),
            P.Arc((x0 + r, y1 - r), r, math.pi / 2, math.pi / 2),
            P.Line((x0, y1 - r), (x0, y0 + r)),
            P.Arc((x0 + r, y0 + r), r, math.pi, math.pi / 2),
        ]
        return P.ToolPath(segs)
    if kind == "figure_eight":
        # two tangent circles, counter-clockwise then clockwise, joined at the centre
        r = params["radius"]
        return P.ToolPath([
            P.Arc(c + (r, 0.0), r, math.pi, 2 * math.pi),
            P.Arc(c - (r, 0.0), r, 0.0, -2 * math.pi),
        ])
    if kind == "random":
        pts = np.asarray(params["points"], float)
        segs: list = []
        for i, (a, b) in enumerate(zip(pts[:-1], pts[1:], strict=True)):
            bulge = params["bulges"][i]
            if abs(bulge) < 1e-9:
                segs.append(P.Line(a, b))
                continue
            # arc through a and b with sweep 4 atan(bulge) (the DXF bulge convention)
            sweep = 4.0 * math.atan(bulge)
            chord = b - a
            Lc = float(np.hypot(*chord))
            rad = Lc / (2.0 * abs(math.sin(sweep / 2)))
            mid = (a + b) / 2
            n = np.array([-chord[1], chord[0]]) / Lc
            off = rad * math.cos(sweep / 2) * math.copysign(1.0, sweep)
            ctr = mid + n * off
            th0 = math.atan2(a[1] - ctr[1], a[0] - ctr[0])
            segs.append(P.Arc(ctr, rad, th0, sweep))
            # the arc's computed end may differ from b by rounding: continue from its end
            pts[i + 1] = segs[-1].end
        return P.ToolPath(segs)
    raise InputError("path_kind", kind, f"one of {', '.join(PATH_KINDS)}")


def _sample_path(kind: str, rng: np.random.Generator, env: dict) -> dict:
    """Parameters of a path of ``kind`` inside the envelope (minus its margin)."""
    x_lo, x_hi = env["x_range_m"]
    m = env["margin_m"]
    half = (x_hi - x_lo) / 2 - m          # usable half width of the head range [m]
    xc = (x_lo + x_hi) / 2
    if kind == "scenario":
        return {}
    if kind == "circle":
        r = float(rng.uniform(0.3, 1.0) * half)
        # the lead-in runs on x = xc + r: keep it inside the head range
        return {"radius": r, "center": [xc, 0.0], "lead_in": 0.03, "lead_out": 0.03}
    if kind == "rounded_rect":
        w = float(rng.uniform(0.5, 1.0) * 2 * half)
        h = float(rng.uniform(0.02, 0.1))
        r = float(rng.uniform(0.1, 0.45) * min(w, h))
        return {"width": w, "height": h, "corner_radius": r, "center": [xc, 0.0]}
    if kind == "figure_eight":
        r = float(rng.uniform(0.3, 1.0) * half / 2)
        return {"radius": r, "center": [xc, 0.0]}
    if kind == "random":
        n = int(rng.integers(2, 6))
        xs = rng.uniform(xc - half * 0.8, xc + half * 0.8, size=n + 1)
        y_lo, y_hi = env["y_range_m"]
        ys = np.clip(np.cumsum(rng.uniform(-0.04, 0.04, size=n + 1)), y_lo + m, y_hi - m)
        bulges = [float(b) if rng.random() < 0.5 else 0.0 for b in rng.uniform(-0.4, 0.4, n)]
        # an arc bulges out by up to |chord| * bulge / 2: keep the head inside the range
        pts = np.column_stack([xs, ys])
        for i in range(n):
            chord = float(np.hypot(*(pts[i + 1] - pts[i])))
            bulge_out = abs(bulges[i]) * chord / 2
            lo, hi = min(pts[i, 0], pts[i + 1, 0]), max(pts[i, 0], pts[i + 1, 0])
            if lo - bulge_out < xc - half or hi + bulge_out > xc + half:
                bulges[i] = 0.0
        return {"points": pts.tolist(), "bulges": bulges}
    raise InputError("path_kind", kind, f"one of {', '.join(PATH_KINDS)}")


def sample_runs(scenario, machine, settings: CampaignSettings, env: dict) -> list[RunSpec]:
    """The campaign's run specifications, one seed per run from ``SeedSequence(settings.seed)``.

    The same settings give the same specs, whatever the backend or the number of workers.
    """
    var = settings.variation
    groups = PARAM_GROUPS[machine.kind]
    children = np.random.SeedSequence(settings.seed).spawn(settings.runs)
    quant = scenario.plant.quantise if var.quantise is None else var.quantise
    specs = []
    for i, child in enumerate(children):
        rng = np.random.default_rng(child)
        factors = {}
        for g in ("mass", "friction", "stiffness", "force_constant"):
            r = getattr(var, g)
            for name in groups[g]:
                factors[name] = float(rng.uniform(1.0 - r, 1.0 + r)) if r > 0 else 1.0
        noise = float(rng.uniform(*var.noise_std_m))
        delay = int(rng.integers(var.input_delay_steps[0], var.input_delay_steps[1] + 1))
        kind = var.paths[int(rng.integers(len(var.paths)))]
        params = _sample_path(kind, rng, env)
        feed = float(rng.uniform(*var.feed_fraction) * env["v_path_mps"])
        seed = int(child.generate_state(1, dtype=np.uint32)[0])
        specs.append(RunSpec(index=i, seed=seed, factors=factors, noise_std_m=noise,
                             quantise=quant, input_delay_steps=delay, path_kind=kind,
                             path_params=params, feed_mps=feed,
                             fault=settings.faults.get(i, Fault())))
    return specs


def perturbed_machine(machine, factors: dict):
    """``machine`` with each named native parameter multiplied by its factor."""
    p = machine.params
    kw = {}
    for name, f in factors.items():
        if not hasattr(p, name):
            raise InputError("factors", name, f"a parameter of a {machine.kind} machine")
        kw[name] = getattr(p, name) * float(f)
    return dataclasses.replace(machine, params=dataclasses.replace(p, **kw),
                               name=f"{machine.name} (perturbed)")


# ----------------------------------------------------------------------------------- faults


def measurement_ranges(machine, margin_m: float = 0.05):
    """Plausible encoder ranges ``(x_range, y_range)`` [m] for :class:`MeasurementGuard`.

    The head encoder reads ``x_m`` (the head travel); the drive encoders read
    ``y_N -/+ L sin(theta)`` with ``y_N = y_tool + d``, so their range is the beam travel widened
    by the head offset ``|d|`` (0.075 m on the Garcia machine: a range without it rejects valid
    readings at the end of the travel). ``margin_m`` [m] on top: the guard catches garbage and
    glitches, not small overtravel.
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

    def __init__(self, plant, x_range, y_range, inject: dict | None = None):
        self._plant = plant
        self.x_range = x_range
        self.y_range = y_range
        self.inject = dict(inject or {})
        self.rejected = 0
        self.events: list[str] = []
        self._last = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plant, name)

    def _ok(self, meas) -> bool:
        vals = (meas.x_m, meas.y_1, meas.y_2)
        if not all(math.isfinite(v) for v in vals):
            return False
        return (self.x_range[0] <= meas.x_m <= self.x_range[1]
                and all(self.y_range[0] <= v <= self.y_range[1] for v in vals[1:]))

    def _check(self, meas):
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

    def measure(self):
        return self._check(self._plant.measure())

    def step(self, u):
        return self._check(self._plant.step(u))


class _Kicker:
    """Plant wrapper that pushes the beam (a velocity jump) after one step."""

    def __init__(self, plant, step: int, dv: float):
        self._plant, self._step, self._dv = plant, step, dv

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plant, name)

    def step(self, u):
        meas = self._plant.step(u)
        if self._plant._k == self._step:
            self._plant._s[4] += self._dv  # the push acts between samples
            meas = self._plant.measure()
        return meas


def _limit_iterations(mpc, steps: set[int]) -> None:
    """Make the real OSQP solve run out of iterations at ``steps``.

    One iteration alone is not enough: warm-started from the shifted plan, OSQP often meets the
    default tolerances after one step. With tolerances far below what one iteration reaches it
    stops at ``max_iter`` with status "maximum iterations reached".
    """
    o = mpc.settings.osqp
    for runner in mpc._runners:
        orig = runner.solve
        counter = {"k": 0}

        def solve(orig=orig, runner=runner, counter=counter):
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


# ----------------------------------------------------------------------------------- one run

_PAIR_CACHE: dict = {}


def _load_pair_cached(bank_dir: str, scenario, machine):
    from mpc_gantry.sets.bank import load_pair

    key = (bank_dir, scenario.hash())
    if key not in _PAIR_CACHE:
        _PAIR_CACHE.clear()
        _PAIR_CACHE[key] = load_pair(bank_dir, scenario, machine)
    return _PAIR_CACHE[key]


def _first(mask) -> int | None:
    idx = np.flatnonzero(np.asarray(mask, bool))
    return int(idx[0]) if idx.size else None


def _path_in_envelope(path, env: dict) -> str | None:
    lo, hi = path.bounding_box()
    x_lo, x_hi = env["x_range_m"]
    y_lo, y_hi = env["y_range_m"]
    if lo[0] < x_lo or hi[0] > x_hi:
        return (f"path spans x in [{lo[0]:.4g}, {hi[0]:.4g}] m, outside the head range "
                f"[{x_lo:.4g}, {x_hi:.4g}] m of the beam sets")
    if lo[1] < y_lo or hi[1] > y_hi:
        return f"path spans y in [{lo[1]:.4g}, {hi[1]:.4g}] m, outside the travel"
    return None


def run_one(spec: RunSpec, scenario, bank_dir: str, env: dict) -> dict:
    """Execute one run and return its record (plain data; never raises for a run's failure).

    Parameters
    ----------
    spec : RunSpec
    scenario : Scenario
    bank_dir : str
        Directory of the verified set bank of the nominal machine.
    env : dict
        The certified envelope (:func:`envelope`).

    Returns
    -------
    dict
        Keys: ``index``, ``spec_key``, ``spec``, ``status`` ("ok" or "error"), ``outcome`` (one of
        :data:`OUTCOMES`), ``bound_m``, ``max_contour_error_m``, ``bound_held``,
        ``max_utilisation`` (and ``_x``, ``_y``), ``recovery``, ``solver_failures``,
        ``left_set_steps``, ``measurement_faults``, ``causes`` (cause -> first step),
        ``first_violation_step``, ``verdict``, ``reasons``, ``events``, ``wall_time_s``.
    """
    t0 = time.perf_counter()
    rec: dict = {"index": spec.index, "spec_key": spec.key(), "spec": spec.to_dict()}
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


def _run_one(spec: RunSpec, scenario, bank_dir: str, env: dict) -> dict:
    from mpc_gantry.machine.parameters import load_machine
    from mpc_gantry.machine.plant import GantryPlant, PlantOptions
    from mpc_gantry.motion.reference import FeedLimits, time_parameterise
    from mpc_gantry.workflows.certification import (
        build_limits,
        contour_bound_for_path,
        judge,
        make_controller,
    )
    from mpc_gantry.workflows.simulation import simulate

    machine = load_machine(scenario.machine)
    pair = _load_pair_cached(bank_dir, scenario, machine)
    path = build_run_path(spec.path_kind, spec.path_params, scenario)
    bound, _ = contour_bound_for_path(pair.bounds, path)
    out: dict = {"bound_m": bound, "path_length_m": path.length}
    outside = _path_in_envelope(path, env)
    base = build_limits(scenario)
    # per-axis limits are the scenario's (the certified ones); only the path feed varies, downwards
    limits = FeedLimits(v_max=base.v_max, a_max=base.a_max, j_max=base.j_max,
                        v_path=min(spec.feed_mps, env["v_path_mps"]), a_path=base.a_path)
    traj = time_parameterise(path, limits, scenario.Ts)
    traj.check()
    plant_machine = perturbed_machine(machine, spec.factors)
    opts = PlantOptions(saturate=scenario.plant.saturate, quantise=spec.quantise,
                        noise_std_m=spec.noise_std_m, input_delay_steps=spec.input_delay_steps,
                        seed=spec.seed, substeps=scenario.plant.substeps)
    plant = GantryPlant(plant_machine, scenario.Ts, opts)
    f = spec.fault
    inject = {k: ("nan" if i % 2 == 0 else "range")
              for i, k in enumerate(f.bad_measurement_steps)}
    guard = MeasurementGuard(plant, *measurement_ranges(machine), inject=inject)
    sim_plant: Any = guard
    if f.kick_step is not None:
        sim_plant = _Kicker(guard, f.kick_step, f.kick_mps)
    ctrl = make_controller("mpc", scenario, machine, pair)
    if f.solver_fail_steps:
        _limit_iterations(ctrl.mpc_x, set(f.solver_fail_steps))
    progress = None
    if f.die_step is not None:
        marker = f.die_once_marker

        def progress(k, K, _die=f.die_step):  # noqa: ARG001
            if k > _die and (marker is None or not os.path.exists(marker)):
                if marker is not None:
                    Path(marker).touch()
                os._exit(86)  # simulates a worker killed mid-run (no cleanup, no result)

    res = simulate(sim_plant, ctrl, traj, machine, progress=progress)
    log = res.log
    verdict, reasons = judge(pair, res, scenario, bound)
    ux = np.asarray(log["util_x"], float)
    uy = np.asarray(log["util_y"], float)
    in_x = np.asarray(log["in_set_x"], bool)
    in_y = np.asarray(log["in_set_y"], bool)
    rec_mask = np.asarray(log["recovery_x"], bool) | np.asarray(log["recovery_y"], bool)
    fail_steps = [e for e in res.events if "solver failed" in e]
    contour = np.asarray(res.contour, float)
    worst = float(np.max(contour)) if np.all(np.isfinite(contour)) else math.nan
    held = bool(math.isfinite(worst) and worst <= bound)
    # the contour sample k is the state after input k-1; util/in_set index k is step k
    over = _first(~np.isfinite(contour) | (contour > bound))
    causes: dict = {}
    util_bad = ~np.isfinite(ux) | ~np.isfinite(uy) | (ux > 1.0) | (uy > 1.0)
    if util_bad.any():
        causes["disturbance outside W"] = _first(util_bad)
    if (~in_x | ~in_y).any():
        causes["left the set"] = _first(~in_x | ~in_y)
    if rec_mask.any():
        causes["recovery law"] = _first(rec_mask)
    if fail_steps:
        causes["solver failure"] = int(fail_steps[0].split()[1].rstrip(":"))
    if guard.rejected:
        causes["measurement fault"] = int(guard.events[0].split()[1].rstrip(":"))
    if outside:
        outcome = "outside_envelope"
    elif not held:
        outcome = "broke_bound"
    elif verdict == "PASS" and not guard.rejected:
        outcome = "certified"
    else:
        outcome = "held_uncovered"
    if outcome == "broke_bound" and not causes:
        causes["none in the logs (a toolbox defect: please report)"] = over
    out.update(
        outcome=outcome,
        envelope="inside" if not outside else f"outside the certified envelope: {outside}",
        max_contour_error_m=worst,
        bound_held=held,
        ratio_to_bound=worst / bound if bound > 0 else math.nan,
        max_abs_ex_m=float(np.max(np.abs(res.e_x))),
        max_abs_ey_m=float(np.max(np.abs(res.e_y))),
        max_utilisation=float(max(np.max(ux), np.max(uy))) if ux.size else math.nan,
        max_utilisation_x=float(np.max(ux)) if ux.size else math.nan,
        max_utilisation_y=float(np.max(uy)) if uy.size else math.nan,
        recovery=int(rec_mask.sum()),
        solver_failures=len(fail_steps),
        left_set_steps=int((~in_x | ~in_y).sum()),
        measurement_faults=guard.rejected,
        causes=causes,
        first_violation_step=over,
        verdict=verdict,
        reasons=reasons,
        steps=int(res.u_cmd.shape[0]),
        events=(guard.events + res.events)[:40],
        n_events=len(guard.events) + len(res.events),
    )
    return out


# ----------------------------------------------------------------------------------- campaign


@dataclass
class CampaignResult:
    """Outcome of :func:`run_campaign`.

    Attributes
    ----------
    out_dir : Path
    manifest : dict
        Scenario, settings, envelope, bank origin, design key.
    records : list of dict
        One record per run (see :func:`run_one`), by index.
    log : list of str
        Campaign-level events (resumed runs, worker deaths, refused set banks).
    reused : int
        Runs taken from a previous (interrupted) invocation.
    """

    out_dir: Path
    manifest: dict
    records: list
    log: list
    reused: int = 0

    def summary(self) -> dict:
        """Aggregate figures (the campaign JSON)."""
        return summarise(self.manifest, self.records, self.log)


def summarise(manifest: dict, records: list, log: list) -> dict:
    """Pass rate, outcome counts, the distribution of worst error / bound, broken runs."""
    counted = [r for r in records if r.get("outcome") in ("certified", "held_uncovered",
                                                          "broke_bound")]
    held = [r for r in counted if r.get("bound_held")]
    ratios = np.array([r["ratio_to_bound"] for r in counted
                       if r.get("ratio_to_bound") is not None
                       and math.isfinite(r["ratio_to_bound"])])
    counts = {o: sum(1 for r in records if r.get("outcome") == o) for o in OUTCOMES}
    cause_counts: dict = {}
    for r in records:
        if r.get("outcome") in ("broke_bound", "held_uncovered", "error"):
            for c in r.get("causes") or {}:
                cause_counts[c] = cause_counts.get(c, 0) + 1

    def pct(q: float) -> float | None:
        return float(np.percentile(ratios, q)) if ratios.size else None

    return {
        "schema_version": CAMPAIGN_SCHEMA_VERSION,
        "scenario": manifest["scenario"],
        "machine": manifest["machine"],
        "runs": manifest["settings"]["runs"],
        "finished": len(records),
        "counted": len(counted),
        "pass_rate": len(held) / len(counted) if counted else None,
        "certified_rate": counts["certified"] / len(counted) if counted else None,
        "outcomes": counts,
        "causes": cause_counts,
        "ratio_to_bound": {"median": pct(50), "p90": pct(90), "p99": pct(99),
                           "max": float(ratios.max()) if ratios.size else None},
        "bound_m": manifest.get("bound_m"),
        "broken_runs": [
            {"index": r["index"], "max_contour_error_m": r.get("max_contour_error_m"),
             "bound_m": r.get("bound_m"), "causes": r.get("causes"),
             "first_violation_step": r.get("first_violation_step")}
            for r in records if r.get("outcome") == "broke_bound"
        ],
        "error_runs": [{"index": r["index"], "error": r.get("error")}
                       for r in records if r.get("outcome") == "error"],
        "log": list(log),
    }


def _load_existing(runs_dir: Path, specs: list[RunSpec], log: list) -> dict[int, dict]:
    done = {}
    keys = {s.index: s.key() for s in specs}
    for p in sorted(runs_dir.glob("run_*.json")):
        try:
            rec = json.loads(p.read_text("utf-8"))
            i = int(rec["index"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            log.append(f"{p.name}: unreadable result ({type(exc).__name__}); the run is redone")
            continue
        if keys.get(i) != rec.get("spec_key"):
            log.append(f"{p.name}: result of another run specification; the run is redone")
            continue
        if rec.get("error", "").startswith("worker died"):
            continue  # give a run that killed its worker another chance on resume
        done[i] = rec
    return done


def _manifest_check(path: Path, manifest: dict) -> None:
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text("utf-8"))
    except (OSError, ValueError):
        return  # a torn manifest is rewritten; the runs are checked one by one by spec key
    for key in ("scenario", "design_key", "scenario_hash", "settings_key"):
        if old.get(key) != manifest.get(key):
            raise InputError(
                "out_dir", str(path.parent),
                f"an empty directory or one of the same campaign ({key} differs: "
                f"{str(old.get(key))[:16]} here, {str(manifest.get(key))[:16]} requested)",
            )


def _settings_key(settings: CampaignSettings) -> str:
    d = dataclasses.asdict(settings)
    for k in ("jobs", "backend", "dask_address", "retries"):
        d.pop(k)  # how a campaign runs does not change its results
    return hashlib.sha256(json.dumps(_plain(d), sort_keys=True).encode()).hexdigest()


def _parallel(todo: list[RunSpec], n_jobs: int, scenario, bank_dir: str, env: dict,
              track: Callable[[dict], None]) -> None:
    """Run ``todo`` through joblib (current backend); ``track`` gets each record as it ends."""
    import joblib

    par = joblib.Parallel(n_jobs=n_jobs, return_as="generator_unordered")
    for rec in par(joblib.delayed(run_one)(s, scenario, bank_dir, env) for s in todo):
        track(rec)


def _execute(specs: list[RunSpec], scenario, bank_dir: str, env: dict,
             settings: CampaignSettings, on_result: Callable[[dict], None], log: list) -> None:
    """Run ``specs``; ``on_result`` is called in this process as each run finishes."""
    if settings.jobs == 1 and settings.backend == "loky":
        for s in specs:
            on_result(run_one(s, scenario, bank_dir, env))
        return
    finished: set[int] = set()

    def track(rec: dict) -> None:
        finished.add(rec["index"])
        on_result(rec)

    def pending() -> list[RunSpec]:
        return [s for s in specs if s.index not in finished]

    def attempt(todo: list[RunSpec], n_jobs: int) -> Exception | None:
        try:
            _parallel(todo, n_jobs, scenario, bank_dir, env, track)
        except Exception as exc:  # noqa: BLE001 - a dead worker must not lose results
            return exc
        return None

    with _backend_context(settings, log):
        exc = attempt(specs, settings.jobs)
        for k in range(settings.retries):
            if exc is None or not pending():
                return
            log.append(f"a worker died ({type(exc).__name__}: {str(exc)[:160]}); "
                       f"{len(pending())} unfinished runs re-submitted (retry {k + 1})")
            exc = attempt(pending(), settings.jobs)
        if exc is None or not pending():
            return
        log.append(f"a worker died again ({type(exc).__name__}); the remaining "
                   f"{len(pending())} runs are run one per submission")
        # one run per submission: a run that still kills its worker is recorded, not retried
        for s in pending():
            e = attempt([s], max(2, settings.jobs))
            if e is not None and s.index not in finished:
                log.append(f"run {s.index}: its worker died on every attempt; recorded as error")
                track({"index": s.index, "spec_key": s.key(), "spec": s.to_dict(),
                       "status": "error", "outcome": "error",
                       "error": f"worker died ({type(e).__name__})",
                       "causes": {"worker died": None}, "wall_time_s": None})


class _backend_context:
    """joblib backend for the campaign (loky, a Dask client, or Ray), entered and closed."""

    def __init__(self, settings: CampaignSettings, log: list):
        self.settings, self.log = settings, log
        self._stack: list = []

    def __enter__(self):
        import contextlib

        import joblib

        st = self.settings
        es = contextlib.ExitStack()
        self._stack.append(es)
        if st.backend == "dask":
            try:
                from dask.distributed import Client, LocalCluster
            except ImportError as exc:
                raise InputError("backend", "dask",
                                 "installed extras: pip install 'mpc-gantry[dask]'") from exc
            if st.dask_address:
                client = es.enter_context(Client(st.dask_address))
            else:
                cluster = es.enter_context(LocalCluster(n_workers=st.jobs, threads_per_worker=1,
                                                        processes=True, dashboard_address=None))
                client = es.enter_context(Client(cluster))
            self.log.append(f"dask backend: {len(client.scheduler_info()['workers'])} workers")
            es.enter_context(joblib.parallel_config(backend="dask"))
        elif st.backend == "ray":
            try:
                from ray.util.joblib import register_ray
            except ImportError as exc:
                raise InputError("backend", "ray",
                                 "installed extras: pip install 'mpc-gantry[ray]'") from exc
            register_ray()
            es.enter_context(joblib.parallel_config(backend="ray"))
        else:
            es.enter_context(joblib.parallel_config(backend="loky"))
        return self

    def __exit__(self, *exc):
        self._stack.pop().close()
        return False


def _check_backend(backend: str) -> None:
    import importlib

    module = {"dask": "dask.distributed", "ray": "ray.util.joblib"}.get(backend)
    if module is None:
        return
    try:
        importlib.import_module(module)
    except ImportError:
        raise InputError("backend", backend,
                         f"installed extras: pip install 'mpc-gantry[{backend}]'") from None


def run_campaign(
    scenario,
    out_dir: str | os.PathLike,
    settings: CampaignSettings | None = None,
    cache_dir: str | os.PathLike | None = None,
    progress: Callable[[int, int], None] | None = None,
    report: bool = True,
) -> CampaignResult:
    """Run (or resume) a robustness campaign of ``scenario`` and write its results.

    Parameters
    ----------
    scenario : Scenario or str
        The scenario (its nominal machine and feed limits define the certified sets).
    out_dir : path-like
        Campaign directory: ``campaign.json`` (manifest), ``runs/run_NNNNN.json`` (one per run,
        written as it finishes), ``summary.json`` and ``report.html``.
    settings : CampaignSettings, optional
    cache_dir : path-like, optional
        Set-bank cache (see :func:`mpc_gantry.sets.bank.get_pair`).
    progress : callable, optional
        ``progress(done, total)`` after each finished run.
    report : bool
        Write ``report.html`` (and ``summary.json``) at the end.

    Returns
    -------
    CampaignResult

    Raises
    ------
    InputError
        Bad settings, or ``out_dir`` holds another campaign.
    NotCertifiableError
        The scenario has no verified set pair.
    """
    from mpc_gantry.machine.parameters import load_machine
    from mpc_gantry.sets.bank import default_cache_dir, design_key, get_pair
    from mpc_gantry.workflows.certification import build_path, contour_bound_for_path
    from mpc_gantry.workflows.scenario import load_scenario

    sc = load_scenario(scenario) if isinstance(scenario, str | os.PathLike) else scenario
    st = settings or CampaignSettings()
    _check_backend(st.backend)  # before anything is computed or written
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("out_dir", str(out), "a directory (this path is a file)")
    machine = load_machine(sc.machine)
    log: list[str] = []
    pair, origin = get_pair(sc, machine, cache_dir)
    if origin != "cache":
        log.append(f"set bank {origin}")
    key = design_key(sc, machine)
    bank_dir = str((Path(cache_dir) if cache_dir else default_cache_dir())
                   / f"{sc.name}-{key[:16]}")
    # the parent's runs (sequential mode) use the pair it just loaded or built and verified
    _PAIR_CACHE.clear()
    _PAIR_CACHE[(bank_dir, sc.hash())] = pair
    env = envelope(sc, pair)
    specs = sample_runs(sc, machine, st, env)
    manifest = {
        "schema_version": CAMPAIGN_SCHEMA_VERSION,
        "scenario": sc.name,
        "scenario_hash": sc.hash(),
        "machine": machine.name,
        "design_key": key,
        "settings_key": _settings_key(st),
        "settings": _plain(dataclasses.asdict(st)),
        "envelope": env,
        "bank_origin": origin,
        "bank_dir": bank_dir,
        "bound_m": contour_bound_for_path(pair.bounds, build_path(sc))[0],
        "certified_ex_m": pair.bounds.ex,
        "certified_ey_m": pair.bounds.ey,
        "w_head_m_s2": pair.head.problem.info["w_head_m_s2"],
        "w_beam_N_Nm": pair.beam.problem.info["w_box_N_Nm"],
    }
    _manifest_check(out / "campaign.json", manifest)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "campaign.json", manifest)
    done = _load_existing(runs_dir, specs, log)
    if done:
        log.append(f"resumed: {len(done)} finished runs kept, {st.runs - len(done)} to run")
    records = dict(done)
    todo = [s for s in specs if s.index not in done]

    def on_result(rec: dict) -> None:
        write_json_atomic(runs_dir / f"run_{rec['index']:05d}.json", rec)
        records[rec["index"]] = rec
        if progress is not None:
            progress(len(records), st.runs)

    _execute(todo, sc, bank_dir, env, st, on_result, log)
    res = CampaignResult(out_dir=out, manifest=manifest,
                         records=[records[i] for i in sorted(records)], log=log,
                         reused=len(done))
    if report:
        from mpc_gantry.reports.campaign import write_campaign_report

        write_campaign_report(res)
    return res


# ----------------------------------------------------------------------------------- CLI


def _cmd_campaign(args) -> int:
    var = DEFAULT_VARIATION
    kw: dict = {}
    for name in ("mass", "friction", "stiffness", "force_constant"):
        v = getattr(args, name)
        if v is not None:
            kw[name] = v
    if args.noise is not None:
        kw["noise_std_m"] = tuple(args.noise)
    if args.delay is not None:
        kw["input_delay_steps"] = tuple(args.delay)
    if args.paths is not None:
        kw["paths"] = tuple(args.paths.split(","))
    if args.feed is not None:
        kw["feed_fraction"] = tuple(args.feed)
    if args.nominal:
        # the nominal plant: no mismatch, and no noise or delay unless asked for explicitly
        kw.update(mass=0.0, friction=0.0, stiffness=0.0, force_constant=0.0)
        kw.setdefault("noise_std_m", (0.0, 0.0))
        kw.setdefault("input_delay_steps", (0, 0))
    var = dataclasses.replace(var, **kw) if kw else var
    backend = args.backend or "loky"
    st = CampaignSettings(runs=args.runs, seed=args.seed, variation=var, jobs=args.jobs,
                          backend=backend, dask_address=args.dask_address)
    out = args.out or f"campaign-{Path(str(args.scenario)).stem}"

    def progress(k: int, n: int) -> None:
        if not args.quiet:
            print(f"\r  runs {k}/{n}", end="", flush=True)

    res = run_campaign(args.scenario, out, st, cache_dir=args.cache, progress=progress)
    s = res.summary()
    if not args.quiet:
        print()
        for line in res.log:
            print(f"  {line}")
        rate = s["pass_rate"]
        print(f"{s['scenario']}: {s['counted']} runs counted, pass rate "
              f"{'n/a' if rate is None else f'{rate:.1%}'}; outcomes {s['outcomes']}")
        print(f"  wrote {res.out_dir / 'report.html'} and {res.out_dir / 'summary.json'}")
    return 0 if s["outcomes"]["broke_bound"] == 0 and s["outcomes"]["error"] == 0 else 1


def register_cli(subparsers) -> None:
    """Add ``campaign SCENARIO --runs N [--jobs N] [--backend loky|dask|ray] ...``."""
    p = subparsers.add_parser(
        "campaign", help="Monte-Carlo robustness campaign of a scenario",
        description="Many closed-loop runs with sampled plant mismatch, noise, delay and paths; "
        "writes OUT/summary.json, OUT/report.html and one JSON per run (resumable). Exit 0 when "
        "no counted run broke the certified bound and none failed, 1 otherwise, 2 on bad input.",
    )
    p.add_argument("scenario", help="scenario name or TOML file")
    p.add_argument("--runs", type=int, default=20, help="number of runs (default 20)")
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.add_argument("--jobs", type=int, default=1, help="parallel workers (default 1)")
    p.add_argument("--backend", choices=BACKENDS, default=None,
                   help="joblib backend (default loky; dask/ray need the extras)")
    p.add_argument("--dask-address", default=None, help="scheduler of an existing Dask cluster")
    p.add_argument("--out", default=None, help="campaign directory (default campaign-NAME)")
    p.add_argument("--cache", default=None, help="set-bank cache directory")
    for name in ("mass", "friction", "stiffness", "force_constant"):
        p.add_argument(f"--{name.replace('_', '-')}", dest=name, type=float, default=None,
                       help=f"relative half-range of the {name.replace('_', ' ')} parameters")
    p.add_argument("--nominal", action="store_true",
                   help="nominal plant: no parameter mismatch (and no noise/delay unless given)")
    p.add_argument("--noise", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="range of the encoder noise std [m]")
    p.add_argument("--delay", type=int, nargs=2, metavar=("LO", "HI"), default=None,
                   help="range of the input delay [samples]")
    p.add_argument("--paths", default=None, help=f"comma list of {', '.join(PATH_KINDS)}")
    p.add_argument("--feed", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="range of the feed as a fraction of the scenario's")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_campaign)
