"""Robustness campaign: many closed-loop runs of one scenario with sampled variations.

Every run cuts a path of a family (the scenario's own path, circles of several radii and feeds,
rounded-corner rectangles, a figure-eight, random line/arc sequences;
:mod:`~mpc_gantry.workflows.campaign_paths`) on the high-fidelity plant built from a *perturbed*
machine (masses, friction, stiffness, force constants off their nominal values), with sampled
measurement noise, quantisation and input delay, under the bounded-error MPC whose sets were
certified for the *nominal* machine and the scenario's feed limits. Each run
(:mod:`~mpc_gantry.workflows.campaign_run`) records whether the certified contour bound held, the
worst contour error, the worst utilisation of ``W``, recovery-law activations and solver
failures, and the cause the logs show when the guarantee lapsed or the bound broke;
:mod:`~mpc_gantry.workflows.campaign_summary` aggregates the records.

The guarantee covers a run only when its path is inside the certified envelope (the scenario's
per-axis feed limits, which every generated trajectory obeys by construction, and the head
operating range ``[pair.grid.lo, pair.grid.hi]`` of the beam sets) and the realised one-step
disturbance stayed in ``W``. A run outside the envelope is reported as such, never counted as a
bound violation; a run whose disturbance left ``W`` is flagged by that evidence.

This module holds the settings, the sampling of the runs, their execution and the resume.
Execution is sequential by default; ``jobs > 1`` uses joblib (loky processes), and
``backend="dask"`` / ``"ray"`` run the same function through joblib's cluster backends. Each run
has its own seed from one :class:`numpy.random.SeedSequence`, is written to
``OUT/runs/run_NNNNN.json`` (atomically) as it finishes, and a restarted campaign skips the runs
already written.

Faults of the campaign itself and their responses (logged in the campaign log); the faults of a
run are listed in :mod:`~mpc_gantry.workflows.campaign_run`:

* a corrupted or stale set file: refused by :func:`~mpc_gantry.sets.load_pair`; the parent
  rebuilds and verifies the bank (logged), a worker that cannot load it records an ``error`` run;
* a worker that dies: the finished runs are kept, the unfinished ones are re-submitted, and a run
  that kills its worker again is recorded as an ``error`` run ("worker died").
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mpc_gantry.errors import InputError
from mpc_gantry.fileio import jsonable, write_json_atomic
from mpc_gantry.machine.parameters import Machine, load_machine
from mpc_gantry.validation import check_number
from mpc_gantry.workflows.campaign_paths import PATH_KINDS, sample_path_params
from mpc_gantry.workflows.campaign_run import Fault, RunSpec, remember_pair, run_one
from mpc_gantry.workflows.campaign_summary import CAMPAIGN_SCHEMA_VERSION, summarise
from mpc_gantry.workflows.certification import contour_bound_for_path
from mpc_gantry.workflows.declared_draws import (
    declared_factors,
    declared_forces,
    forces_to_data,
)
from mpc_gantry.workflows.runs import build_path, load_scenario_machine
from mpc_gantry.workflows.scenario import Scenario, load_scenario

if TYPE_CHECKING:
    from mpc_gantry.sets import SetPair

__all__ = [
    "BACKENDS",
    "DEFAULT_VARIATION",
    "PARAM_GROUPS",
    "RANGES_VARIATION",
    "CampaignResult",
    "CampaignSettings",
    "Fault",
    "RunSpec",
    "Variation",
    "envelope",
    "run_campaign",
    "sample_runs",
]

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
    mode : "declared" or "ranges"
        "declared" (the default campaign): every plant is drawn inside the machine's declared
        uncertainty scaled by ``scale`` (parameters in the box, detents and named forces within
        their amplitudes, bounded noise within the noise bound, the declared delay;
        :mod:`~mpc_gantry.workflows.declared_draws`); the group ranges, ``noise_std_m`` and
        ``input_delay_steps`` must then be left at zero. "ranges": the campaign's own ranges
        below, for stress tests beyond the declaration (its runs are judged against the
        declaration all the same, so a plant outside it is flagged).
    scale : float
        Scale of the declared uncertainty the "declared" mode draws from (``lambda``, >= 0;
        above 1 the draws leave the certified box and are flagged).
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

    mode: str = "ranges"
    scale: float = 1.0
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
        if self.mode not in ("declared", "ranges"):
            raise InputError("variation.mode", self.mode, '"declared" or "ranges"')
        check_number("variation.scale", self.scale, low=0.0, high=1e3)
        if self.mode == "declared":
            own = {g: getattr(self, g) for g in ("mass", "friction", "stiffness",
                                                 "force_constant") if getattr(self, g)}
            if own or tuple(self.noise_std_m) != (0.0, 0.0) or tuple(
                    self.input_delay_steps) != (0, 0):
                raise InputError("variation.mode", "declared with own ranges",
                                 'mode="ranges" for own ranges, or no ranges with "declared"')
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


#: The default campaign: plants drawn inside the declared uncertainty, every path kind.
DEFAULT_VARIATION = Variation(
    mode="declared", paths=("scenario", "circle", "rounded_rect", "figure_eight", "random"),
    feed_fraction=(0.5, 1.0),
)

#: A stress campaign of its own ranges (beyond a declaration; such runs are flagged when they
#: leave the declared box): +-10 % masses and friction, +-5 % force constants, a little noise.
RANGES_VARIATION = Variation(
    mode="ranges", mass=0.1, friction=0.1, stiffness=0.1, force_constant=0.05,
    noise_std_m=(0.0, 2e-7), input_delay_steps=(0, 0),
    paths=("scenario", "circle", "rounded_rect", "figure_eight", "random"),
    feed_fraction=(0.5, 1.0),
)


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
    faults: dict[int, Fault] = field(default_factory=dict)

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


# ----------------------------------------------------------------------------------- sampling


def envelope(scenario: Scenario, pair: SetPair, margin_m: float = 2e-3) -> dict[str, Any]:
    """The certified envelope of a campaign: head range, beam travel and feed limits.

    Parameters
    ----------
    scenario : Scenario
    pair : SetPair
        The verified sets (their head operating range ``[pair.grid.lo, pair.grid.hi]`` [m]).
    margin_m : float
        Clearance kept from the head range when paths are generated [m].

    Returns
    -------
    dict
        ``x_range_m``, ``y_range_m`` [m], ``v_max_mps`` [m/s], ``a_max_mps2`` [m/s^2],
        ``v_path_mps`` [m/s] (the scenario's feed, or the smaller per-axis ``v_max``),
        ``margin_m`` [m].
    """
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


def sample_runs(scenario: Scenario, machine: Machine, settings: CampaignSettings,
                env: dict[str, Any]) -> list[RunSpec]:
    """The campaign's run specifications, one seed per run from ``SeedSequence(settings.seed)``.

    The same settings give the same specs, whatever the backend or the number of workers.

    Parameters
    ----------
    scenario : Scenario
    machine : Machine
        The nominal machine (its kind selects :data:`PARAM_GROUPS`).
    settings : CampaignSettings
    env : dict
        The certified envelope (:func:`envelope`).

    Returns
    -------
    list of RunSpec
    """
    var = settings.variation
    groups = PARAM_GROUPS[machine.kind]
    children = np.random.SeedSequence(settings.seed).spawn(settings.runs)
    quant = scenario.plant.quantise if var.quantise is None else var.quantise
    specs = []
    declared = machine.uncertainty.scaled(var.scale)
    for i, child in enumerate(children):
        rng = np.random.default_rng(child)
        factors: dict[str, float] = {}
        forces: tuple[dict[str, Any], ...] = ()
        noise_bound = 0.0
        if var.mode == "declared":
            factors = declared_factors(machine, declared, rng)
            forces = tuple(forces_to_data(declared_forces(declared, rng)))
            noise_bound = declared.noise_bound_m
            noise = 0.0
            delay = int(declared.delay.samples)
            fraction = float(declared.delay.fraction)
        else:
            for g in ("mass", "friction", "stiffness", "force_constant"):
                r = getattr(var, g)
                for name in groups[g]:
                    factors[name] = float(rng.uniform(1.0 - r, 1.0 + r)) if r > 0 else 1.0
            noise = float(rng.uniform(*var.noise_std_m))
            delay = int(rng.integers(var.input_delay_steps[0], var.input_delay_steps[1] + 1))
            fraction = 0.0
        kind = var.paths[int(rng.integers(len(var.paths)))]
        params = sample_path_params(kind, rng, env)
        feed = float(rng.uniform(*var.feed_fraction) * env["v_path_mps"])
        seed = int(child.generate_state(1, dtype=np.uint32)[0])
        specs.append(RunSpec(index=i, seed=seed, factors=factors, noise_std_m=noise,
                             quantise=quant, input_delay_steps=delay, path_kind=kind,
                             path_params=params, feed_mps=feed,
                             fault=settings.faults.get(i, Fault()), noise_bound_m=noise_bound,
                             drive_forces=forces, input_delay_fraction=fraction))
    return specs


# ----------------------------------------------------------------------------------- result


@dataclass
class CampaignResult:
    """Outcome of :func:`run_campaign`.

    Attributes
    ----------
    out_dir : Path
    manifest : dict
        Scenario, settings, envelope, bank origin, design key.
    records : list of dict
        One record per run (see :func:`~mpc_gantry.workflows.campaign_run.run_one`), by index.
    log : list of str
        Campaign-level events (resumed runs, worker deaths, refused set banks).
    reused : int
        Runs taken from a previous (interrupted) invocation.
    """

    out_dir: Path
    manifest: dict[str, Any]
    records: list[dict[str, Any]]
    log: list[str]
    reused: int = 0

    def summary(self) -> dict[str, Any]:
        """Aggregate figures (the campaign JSON; see
        :func:`~mpc_gantry.workflows.campaign_summary.summarise`)."""
        return summarise(self.manifest, self.records, self.log)


# ----------------------------------------------------------------------------------- resume


def _load_existing(runs_dir: Path, specs: list[RunSpec],
                   log: list[str]) -> dict[int, dict[str, Any]]:
    """The finished runs in ``runs_dir`` whose spec is still one of ``specs``, by index."""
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


def _manifest_check(path: Path, manifest: dict[str, Any]) -> None:
    """Refuse a directory that holds another campaign (a torn manifest is rewritten)."""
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
    return hashlib.sha256(json.dumps(jsonable(d), sort_keys=True).encode()).hexdigest()


# ----------------------------------------------------------------------------------- execution


def _parallel(todo: list[RunSpec], n_jobs: int, scenario: Scenario, bank_dir: str,
              env: dict[str, Any], track: Callable[[dict[str, Any]], None]) -> None:
    """Run ``todo`` through joblib (current backend); ``track`` gets each record as it ends."""
    import joblib

    par = joblib.Parallel(n_jobs=n_jobs, return_as="generator_unordered")
    for rec in par(joblib.delayed(run_one)(s, scenario, bank_dir, env) for s in todo):
        track(rec)


def _execute(specs: list[RunSpec], scenario: Scenario, bank_dir: str, env: dict[str, Any],
             settings: CampaignSettings, on_result: Callable[[dict[str, Any]], None],
             log: list[str]) -> None:
    """Run ``specs``; ``on_result`` is called in this process as each run finishes."""
    if settings.jobs == 1 and settings.backend == "loky":
        for s in specs:
            on_result(run_one(s, scenario, bank_dir, env))
        return
    finished: set[int] = set()

    def track(rec: dict[str, Any]) -> None:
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

    with _backend(settings, log):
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


def _missing_extra(backend: str) -> InputError:
    """The refusal of a cluster backend whose optional dependencies are not installed."""
    return InputError("backend", backend, f"installed extras: pip install 'mpc-gantry[{backend}]'")


@contextlib.contextmanager
def _backend(settings: CampaignSettings, log: list[str]) -> Iterator[None]:
    """The joblib backend of the campaign (loky, a Dask client, or Ray), entered and closed."""
    import joblib

    with contextlib.ExitStack() as es:
        if settings.backend == "dask":
            try:
                from dask.distributed import Client, LocalCluster
            except ImportError as exc:
                raise _missing_extra("dask") from exc
            if settings.dask_address:
                client = es.enter_context(Client(settings.dask_address))
            else:
                cluster = es.enter_context(LocalCluster(n_workers=settings.jobs,
                                                        threads_per_worker=1, processes=True,
                                                        dashboard_address=None))
                client = es.enter_context(Client(cluster))
            log.append(f"dask backend: {len(client.scheduler_info()['workers'])} workers")
            es.enter_context(joblib.parallel_config(backend="dask"))
        elif settings.backend == "ray":
            try:
                from ray.util.joblib import register_ray
            except ImportError as exc:
                raise _missing_extra("ray") from exc
            register_ray()
            es.enter_context(joblib.parallel_config(backend="ray"))
        else:
            es.enter_context(joblib.parallel_config(backend="loky"))
        yield


def _check_backend(backend: str) -> None:
    """Refuse a cluster backend whose extra is not installed, before anything is computed."""
    import importlib

    module = {"dask": "dask.distributed", "ray": "ray.util.joblib"}.get(backend)
    if module is None:
        return
    try:
        importlib.import_module(module)
    except ImportError:
        raise _missing_extra(backend) from None


# ----------------------------------------------------------------------------------- campaign


def run_campaign(
    scenario: Scenario | str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    settings: CampaignSettings | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
    progress: Callable[[int, int], None] | None = None,
    report: Callable[[CampaignResult], object] | None = None,
) -> CampaignResult:
    """Run (or resume) a robustness campaign of ``scenario`` and write its results.

    Parameters
    ----------
    scenario : Scenario or str
        The scenario (its nominal machine and feed limits define the certified sets).
    out_dir : path-like
        Campaign directory: ``campaign.json`` (manifest) and ``runs/run_NNNNN.json`` (one per
        run, written as it finishes); the report (``summary.json``, ``report.html``) if asked.
    settings : CampaignSettings, optional
    cache_dir : path-like, optional
        Set-bank cache (see :func:`mpc_gantry.sets.get_pair`).
    progress : callable, optional
        ``progress(done, total)`` after each finished run.
    report : callable, optional
        Called with the result at the end to write the report, e.g.
        :func:`mpc_gantry.reports.campaign.write_campaign_report` (``summary.json`` and
        ``report.html``; the ``campaign`` subcommand passes it). None: no report. The workflow
        does not import the report layer itself: it sits above this one.

    Returns
    -------
    CampaignResult

    Raises
    ------
    InputError
        Bad settings, ``out_dir`` holds another campaign, or the scenario takes its sets from a
        machine bank (not supported by campaigns yet).
    NotCertifiableError
        The scenario has no verified set pair.
    """
    from mpc_gantry.sets import default_cache_dir, design_key, get_pair

    sc = load_scenario(os.fspath(scenario)) if isinstance(scenario, str | os.PathLike) \
        else scenario
    st = settings or CampaignSettings()
    _check_backend(st.backend)  # before anything is computed or written
    if sc.set_bank is not None:
        # the workers re-load the pair from the scenario's own bank directory; a machine bank's
        # runs live elsewhere (docs/theory.md §7.3): refused rather than served from another bank
        raise InputError("sets.bank", sc.set_bank.name,
                         "no machine bank in a campaign yet: a scenario with its own bank")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("out_dir", str(out), "a directory (this path is a file)")
    machine = load_scenario_machine(sc)
    log: list[str] = []
    cache = Path(cache_dir) if cache_dir else None
    pair, origin = get_pair(sc, machine, cache)
    if origin != "cache":
        log.append(f"set bank {origin}")
    key = design_key(sc, machine)
    bank_dir = str((cache or default_cache_dir()) / f"{sc.name}-{key[:16]}")
    # the parent's runs (sequential mode) use the pair it just loaded or built and verified
    remember_pair(bank_dir, sc, pair)
    env = envelope(sc, pair)
    specs = sample_runs(sc, machine, st, env)
    manifest = {
        "schema_version": CAMPAIGN_SCHEMA_VERSION,
        "scenario": sc.name,
        "scenario_hash": sc.hash(),
        "machine": machine.name,
        "design_key": key,
        "settings_key": _settings_key(st),
        "settings": jsonable(dataclasses.asdict(st)),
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

    def on_result(rec: dict[str, Any]) -> None:
        write_json_atomic(runs_dir / f"run_{rec['index']:05d}.json", rec)
        records[rec["index"]] = rec
        if progress is not None:
            progress(len(records), st.runs)

    _execute(todo, sc, bank_dir, env, st, on_result, log)
    res = CampaignResult(out_dir=out, manifest=manifest,
                         records=[records[i] for i in sorted(records)], log=log,
                         reused=len(done))
    if report:
        report(res)
    return res
