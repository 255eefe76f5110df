"""Scenario files: one TOML file names the machine, the path, the feed limits, the tolerances, the
sampling period, the set design, the MPC settings and the plant options of one experiment.

Every field is validated; unknown keys are errors. Errors are :class:`~mpc_gantry.errors.InputError`
naming the dotted field, the value and what is allowed, plus the file.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mpc_gantry.errors import InputError
from mpc_gantry.machine.plant import PlantOptions
from mpc_gantry.motion.corners import CORNER_ANGLE
from mpc_gantry.motion.dxf import DEFAULT_LEAD_IN
from mpc_gantry.motion.part_files import head_range, part_kind, read_part
from mpc_gantry.sets.machine_bank import BankDesign, BankFeed, BankTolerance
from mpc_gantry.validation import check_int, check_number

__all__ = [
    "ALGORITHMS",
    "BANK_DIR",
    "PATH_KINDS",
    "SCENARIO_DIR",
    "FeedSpec",
    "MPCSpec",
    "PathSpec",
    "PlantSpec",
    "Scenario",
    "SetSpec",
    "ToleranceSpec",
    "load_bank_design",
    "load_scenario",
    "resolve_bank_path",
    "resolve_scenario_path",
]

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scenarios"

PATH_KINDS = ("yuan_circle", "garcia_point_to_point", "garcia_diagonal", "garcia_ballbar", "lines",
              "part")
ALGORITHMS = ("grow", "rpi", "max")


@dataclass(frozen=True)
class PathSpec:
    """Which path to cut.

    Attributes
    ----------
    kind : str
        One of :data:`PATH_KINDS`.
    params : dict
        Keyword arguments of the path builder of :mod:`mpc_gantry.motion.paths` (lengths in m),
        ``points`` (a list of ``[x, y]`` in m) for ``lines``, or for ``part``
        (docs/part_programs.md): ``file`` (absolute), ``offset`` [m], ``feed`` [m/s] or None,
        ``corners`` ("stop"/"blend"), ``corner_tolerance`` [m], ``corner_angle`` [rad] and
        ``lead_in`` [m].
    """

    kind: str
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FeedSpec:
    """Feed limits of the reference.

    Attributes
    ----------
    v_max : (float, float)
        Per-axis velocity limits (head x, beam y) [m/s].
    a_max : (float, float)
        Per-axis acceleration limits [m/s^2].
    jerk_time : float or None
        Time for the beam acceleration to rise from 0 to ``a_max`` [s]; None: no jerk limit.
    v_path : float or None
        Limit on the speed along the path [m/s].
    a_path : float or None
        Limit on the tangential acceleration [m/s^2].
    """

    v_max: tuple[float, float]
    a_max: tuple[float, float]
    jerk_time: float | None = None
    v_path: float | None = None
    a_path: float | None = None


@dataclass(frozen=True)
class ToleranceSpec:
    """Contour tolerance ``eps_c`` and its split ``eps_x + eps_y <= eps_c`` (docs/theory.md §4).

    Attributes
    ----------
    eps_c : float
        Contour tolerance [m].
    eps_x, eps_y : float
        Per-axis tolerances [m].
    theta_max : float or None
        The paper's hand-picked Remark-1 angle [rad], kept for comparison; the toolbox certifies
        the angle bound of its own beam set.
    """

    eps_c: float
    eps_x: float
    eps_y: float
    theta_max: float | None = None


@dataclass(frozen=True)
class SetSpec:
    """Design of the invariant-set pair.

    Attributes
    ----------
    seg_lo, seg_hi : float
        Head operating range covered by the beam models [m].
    seg_count : int
        Number of head-position segments (one beam model each).
    theta_level : float
        Beam-angle bound imposed in the beam set [rad].
    w_contract : float
        Contract between the axes: the beam guarantees ``|d theta_ddot| <= w_contract`` [m/s^2],
        the head axis assumes it.
    safety_factor : float
        The one named factor (>= 1) that scales the whole force budget of
        :mod:`mpc_gantry.models.force_budget`; W is derived from the declared causes, there is
        no hand-set margin (docs/theory.md §5).
    algorithm : str
        ``"grow"`` (inside-out from the RPI set), ``"rpi"`` (feedback RPI only) or ``"max"``.
    grow_iterations : int
        Iteration cap of the inside-out growth.
    budget_rounds : int
        Rounds in which the force budget is bounded again over the computed sets' own extents
        (instead of their state constraints) and the sets are recomputed for the smaller W,
        each round kept only when its sets exist and pass the fixed-point check (0: the
        budget over the constraints only; docs/theory.md §5.4).
    merge_loss : float or None
        The cap on merging the segment models' rows of a common inner set
        (:func:`invariant_sets.rpi_inner`'s ``merge_loss``): a row is merged only when its
        tightening is at most this times what the row pays per step of the known inputs and W.
        None: merged on the set's width alone (docs/design-decisions.md §12).
    """

    seg_lo: float = -0.055
    seg_hi: float = 0.055
    seg_count: int = 23
    theta_level: float = 5e-5
    w_contract: float = 4.0
    safety_factor: float = 1.0
    algorithm: str = "grow"
    grow_iterations: int = 3
    budget_rounds: int = 0
    merge_loss: float | None = None


@dataclass(frozen=True)
class MPCSpec:
    """MPC settings: horizon and the weights of Y(22)/Y(24) in SI units.

    Attributes
    ----------
    horizon : int
        Prediction horizon [samples].
    Q_x, Q_y : float
        Weights on the tracking errors of the head and beam axes [1/m^2].
    R_x, R_y : float
        Weights on the input currents [1/A^2].
    constrained : bool
        Constrain the first step to the invariant sets (False: the comparison MPC).
    input_reference : str
        What R penalises: "feedforward" (default) the deviation from the input that makes the
        nominal model follow the reference exactly, or "zero" the current itself as in Y(22)
        (docs/mpc.md: the absolute penalty leaves an offset under a sustained acceleration).
    """

    horizon: int = 10
    Q_x: float = 1e5
    R_x: float = 0.02
    Q_y: float = 1e5
    R_y: float = 0.02
    constrained: bool = True
    input_reference: str = "feedforward"


@dataclass(frozen=True)
class PlantSpec:
    """Plant options of a scenario (see :class:`mpc_gantry.machine.plant.PlantOptions`).

    Attributes
    ----------
    saturate : bool
        Clip each input current to the machine's limit.
    quantise : bool
        Round encoder readings to the encoder resolution.
    noise_std_m : float
        Encoder noise standard deviation [m] (Gaussian, unbounded).
    input_delay_steps : int
        Input delay [samples].
    input_delay_fraction : float
        A further fraction of a sample of input delay, in ``[0, 1)`` [samples].
    substeps : int or None
        RK4 steps per sample; None lets the plant choose.
    seed : int
        Seed of the encoder noise.
    noise_bound_m : float
        Half-width of uniform (bounded) encoder noise [m].
    mismatch : str
        "none": the plant is the declared machine's nominal model; "drawn": a plant drawn
        inside the declared uncertainty with ``seed`` (parameters in the box, detents and named
        forces within their amplitudes), the same for every controller of a comparison.
    """

    saturate: bool = True
    quantise: bool = True
    noise_std_m: float = 0.0
    input_delay_steps: int = 0
    substeps: int | None = None
    seed: int = 0
    noise_bound_m: float = 0.0
    mismatch: str = "none"
    input_delay_fraction: float = 0.0

    def to_options(self, **overrides: Any) -> PlantOptions:
        """The :class:`~mpc_gantry.machine.plant.PlantOptions` this spec describes.

        Parameters
        ----------
        **overrides
            Fields of ``PlantOptions`` that replace the spec's (a campaign run samples its own
            ``quantise``, ``noise_std_m`` [m], ``input_delay_steps`` and ``seed``); the fields the
            spec does not set keep the ``PlantOptions`` defaults.

        Returns
        -------
        PlantOptions

        Raises
        ------
        TypeError
            An override that is not a field of ``PlantOptions``.
        """
        fields = {k: v for k, v in asdict(self).items() if k != "mismatch"}
        return PlantOptions(**{**fields, **overrides})


@dataclass(frozen=True)
class Scenario:
    """A validated experiment description.

    Attributes
    ----------
    name : str
    description : str
    machine : str
        Machine name or file (:func:`mpc_gantry.machine.parameters.load_machine`).
    Ts : float
        Sampling period [s].
    path : PathSpec
    feed : FeedSpec
    tolerance : ToleranceSpec
    sets : SetSpec
    mpc : MPCSpec
    plant : PlantSpec
    source_file : str
        The file it was read from (not part of its hash).
    paper_result : dict
        The published figures, for comparison in the report.
    uncertainty : dict
        Entries that override the machine's ``[uncertainty]`` table (validated when applied to
        the machine: :meth:`mpc_gantry.machine.parameters.Machine.with_uncertainty_overrides`).
    set_bank : BankDesign or None
        The machine bank the scenario takes its sets from (``[sets] bank = "NAME"``,
        ``scenarios/banks/NAME.toml``; docs/theory.md §7.3); None: its own bank.
    """

    name: str
    description: str
    machine: str
    Ts: float
    path: PathSpec
    feed: FeedSpec
    tolerance: ToleranceSpec
    sets: SetSpec
    mpc: MPCSpec
    plant: PlantSpec
    source_file: str = ""
    paper_result: dict = field(default_factory=dict)
    uncertainty: dict = field(default_factory=dict)
    set_bank: BankDesign | None = None

    def to_dict(self) -> dict:
        """Plain-data form (for hashing and reports)."""
        d = asdict(self)
        d.pop("source_file")
        if d["set_bank"] is None:
            d.pop("set_bank")  # the hash of a scenario with its own bank is unchanged
        else:
            d["set_bank"].pop("source")
        return d

    def hash(self, *parts: Any) -> str:
        """SHA-256 of the scenario content and any extra parts.

        Parameters
        ----------
        *parts
            Further JSON-able data hashed with it (e.g. machine data).

        Returns
        -------
        str
            Hex digest.
        """
        blob = json.dumps([self.to_dict(), *parts], sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()


# ---- validation helpers ------------------------------------------------------------------


class _Reader:
    def __init__(self, data: dict, prefix: str, source: str):
        if not isinstance(data, dict):
            raise InputError(prefix, data, "a table", source)
        self.data = dict(data)
        self.prefix = prefix
        self.source = source
        self.used: set[str] = set()

    def _f(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def get(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise InputError(self._f(key), None, "this field is required", self.source)
            return default
        return self.data[key]

    def number(self, key: str, default: Any = ..., lo: float | None = None,
               hi: float | None = None, lo_open: bool = False, unit: str = "",
               hi_open: bool = False) -> Any:
        """A finite number in ``[lo, hi]`` (open at ``lo`` if ``lo_open``, at ``hi`` if
        ``hi_open``), as a float; None when the field is absent and the default is None."""
        v = self.get(key, default)
        if v is None and default is None:
            return None
        return check_number(self._f(key), v, unit=unit,
                            low=-math.inf if lo is None else lo,
                            high=math.inf if hi is None else hi,
                            low_open=lo_open, high_open=hi_open, source=self.source)

    def integer(self, key: str, default: Any = ..., lo: int | None = None,
                hi: int | None = None) -> int:
        """An integer in ``[lo, hi]`` (a TOML integer: ``2.0`` is not one)."""
        v = self.get(key, default)
        if isinstance(v, int):  # check_int refuses a bool
            return check_int(self._f(key), v, low=lo, high=hi, source=self.source)
        # a float (inf and nan included) is refused here, before check_int converts it
        raise InputError(self._f(key), v, f"an integer in [{lo}, {hi}]", self.source)

    def boolean(self, key, default=...):
        v = self.get(key, default)
        if not isinstance(v, bool):
            raise InputError(self._f(key), v, "true or false", self.source)
        return v

    def string(self, key, default=..., choices=None):
        v = self.get(key, default)
        if not isinstance(v, str) or (choices and v not in choices):
            allowed = f"one of {', '.join(choices)}" if choices else "a string"
            raise InputError(self._f(key), v, allowed, self.source)
        return v

    def pair(self, key, default=..., lo=None, unit=""):
        v = self.get(key, default)
        allowed = f"two numbers [x, y]{' in ' + unit if unit else ''}"
        if lo is not None:
            allowed += f", each > {lo}"
        if (
            not isinstance(v, (list, tuple))
            or len(v) != 2
            or any(isinstance(a, bool) or not isinstance(a, (int, float)) for a in v)
            or any(not math.isfinite(a) for a in v)
            or (lo is not None and any(a <= lo for a in v))
        ):
            raise InputError(self._f(key), v, allowed, self.source)
        return (float(v[0]), float(v[1]))

    def table(self, key, default=...):
        v = self.get(key, default)
        return _Reader(v, self._f(key), self.source)

    def done(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise InputError(
                self._f(extra[0]),
                self.data[extra[0]],
                f"no such field; known fields: {', '.join(sorted(self.used))}",
                self.source,
            )


def _part_params(pt: _Reader, base: Path) -> dict[str, Any]:
    """The ``[path]`` fields of ``kind = "part"``: the file relative to the scenario file."""
    f = pt.string("file")
    file = (base / f).resolve()
    try:
        part_kind(file, "path.file")
    except InputError as exc:
        raise InputError("path.file", f, exc.allowed, pt.source) from None
    offset = pt.pair("offset", [0.0, 0.0], unit="m")
    feed = pt.number("feed", None, lo=0.0, hi=100.0, lo_open=True, unit="m/s")
    corners = pt.string("corners", "stop", choices=("stop", "blend"))
    tol = pt.number("corner_tolerance", None, lo=0.0, hi=0.01, lo_open=True, unit="m")
    if corners == "blend" and tol is None:
        raise InputError("path.corner_tolerance", None, "a corner allowance > 0 in m (required "
                         'with corners = "blend")', pt.source)
    angle = pt.number("corner_angle", CORNER_ANGLE, lo=0.0, hi=math.pi / 2, lo_open=True,
                      unit="rad")
    lead_in = pt.number("lead_in", DEFAULT_LEAD_IN, lo=0.0, hi=0.1, unit="m")
    return {"file": str(file), "offset": list(offset), "feed": feed, "corners": corners,
            "corner_tolerance": 0.0 if tol is None else tol, "corner_angle": angle,
            "lead_in": lead_in}


def _part_segments(params: dict[str, Any], d0: SetSpec) -> tuple[float, float, int]:
    """(lo, hi, count) of a part's bank: the part's head extent plus ``HEAD_MARGIN``, at the
    default bank's segment width (or finer)."""
    prog = read_part(params["file"], feed=params["feed"], lead_in=params["lead_in"],
                     field="path.file")
    lo, hi = head_range(prog, params["offset"])
    width = (d0.seg_hi - d0.seg_lo) / d0.seg_count
    return lo, hi, max(1, math.ceil((hi - lo) / width - 1e-9))


def _resolve_toml(name_or_path: str | Path, folder: Path, field: str) -> Path:
    """An existing ``.toml`` path, or ``folder/NAME.toml`` for a bare name; else an
    :class:`InputError` on ``field`` that lists the files shipped in ``folder``."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.exists():
        return p
    cand = folder / f"{name_or_path}.toml"
    if cand.exists():
        return cand
    known = sorted(x.stem for x in folder.glob("*.toml"))
    raise InputError(field, str(name_or_path), f"a .toml file or one of: {', '.join(known)}")


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A scenario by file path or by bare name in ``scenarios/``.

    Parameters
    ----------
    name_or_path : str or Path
        A ``.toml`` file, or the name of a shipped scenario.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        Neither; the message lists the shipped scenarios.
    """
    return _resolve_toml(name_or_path, SCENARIO_DIR, "scenario")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario file.

    Parameters
    ----------
    name_or_path : str or Path
        A path to a ``.toml`` file or the bare name of a shipped scenario.

    Returns
    -------
    Scenario

    Raises
    ------
    InputError
        On any missing, unknown or out-of-range field.
    """
    path = resolve_scenario_path(name_or_path)
    src = str(path)
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError("file", src, f"valid TOML ({exc})", src) from None
    top = _Reader(raw, "", src)
    sc = top.table("scenario")
    name = sc.string("name")
    description = sc.string("description", "")
    machine = sc.string("machine")
    Ts = sc.number("Ts", 1e-3, lo=1e-5, hi=0.1, unit="s")
    paper = sc.get("paper_result", {})
    if not isinstance(paper, dict):
        raise InputError("scenario.paper_result", paper, "a table", src)
    sc.done()

    pt = top.table("path")
    kind = pt.string("kind", choices=PATH_KINDS)
    if kind == "part":
        params = _part_params(pt, path.parent)
    else:
        params = {k: v for k, v in pt.data.items() if k != "kind"}
        pt.used |= set(params)
    pt.done()

    fd = top.table("feed")
    feed = FeedSpec(
        v_max=fd.pair("v_max", lo=0.0, unit="m/s"),
        a_max=fd.pair("a_max", lo=0.0, unit="m/s^2"),
        jerk_time=fd.number("jerk_time", None, lo=0.0, hi=1.0, lo_open=True, unit="s"),
        v_path=fd.number("v_path", None, lo=0.0, hi=100.0, lo_open=True, unit="m/s"),
        a_path=fd.number("a_path", None, lo=0.0, hi=1e4, lo_open=True, unit="m/s^2"),
    )
    fd.done()

    tl = top.table("tolerance")
    tol = ToleranceSpec(
        eps_c=tl.number("eps_c", lo=0.0, hi=0.1, lo_open=True, unit="m"),
        eps_x=tl.number("eps_x", lo=0.0, hi=0.1, lo_open=True, unit="m"),
        eps_y=tl.number("eps_y", lo=0.0, hi=0.1, lo_open=True, unit="m"),
        theta_max=tl.number("theta_max", None, lo=0.0, hi=0.1, lo_open=True, unit="rad"),
    )
    tl.done()
    if tol.eps_x + tol.eps_y > tol.eps_c * (1 + 1e-12):
        raise InputError(
            "tolerance.eps_x + tolerance.eps_y",
            tol.eps_x + tol.eps_y,
            f"at most eps_c = {tol.eps_c} m (Lemma 1)",
            src,
        )

    st = top.table("sets", {})
    seg = st.table("segments", {})
    d0 = SetSpec()
    if kind == "part" and "lo" not in seg.data and "hi" not in seg.data:
        seg_lo, seg_hi, count0 = _part_segments(params, d0)
    else:
        seg_lo, seg_hi, count0 = d0.seg_lo, d0.seg_hi, d0.seg_count
    seg_lo = seg.number("lo", seg_lo, lo=-10, hi=10, unit="m")
    seg_hi = seg.number("hi", seg_hi, lo=-10, hi=10, unit="m")
    seg_count = seg.integer("count", count0, lo=1, hi=200)
    seg.done()
    if seg_hi <= seg_lo:
        raise InputError(
            "sets.segments.hi", seg_hi, f"greater than sets.segments.lo = {seg_lo}", src
        )
    for gone in ("head_margin", "beam_margin"):
        if gone in st.data:
            raise InputError(
                f"sets.{gone}", st.data[gone],
                "no longer a field: W is derived from the force budget of the declared "
                "[uncertainty] (machine file, overridable in the scenario); a named "
                "sets.safety_factor >= 1 may scale the whole budget", src)
    sets = SetSpec(
        seg_lo=seg_lo,
        seg_hi=seg_hi,
        seg_count=seg_count,
        theta_level=st.number("theta_level", d0.theta_level, lo=0.0, hi=0.1, lo_open=True,
                              unit="rad"),
        w_contract=st.number("w_contract", d0.w_contract, lo=0.0, hi=1e3, lo_open=True,
                             unit="m/s^2"),
        safety_factor=st.number("safety_factor", d0.safety_factor, lo=1.0, hi=100.0),
        algorithm=st.string("algorithm", d0.algorithm, choices=ALGORITHMS),
        grow_iterations=st.integer("grow_iterations", d0.grow_iterations, lo=0, hi=100),
        budget_rounds=st.integer("budget_rounds", d0.budget_rounds, lo=0, hi=10),
        merge_loss=(st.number("merge_loss", 1.0, lo=0.0, hi=1e3, lo_open=True)
                    if "merge_loss" in st.data else None),
    )
    set_bank = None
    if "bank" in st.data:
        set_bank = load_bank_design(st.string("bank"))
    st.done()

    mp = top.table("mpc", {})
    m0 = MPCSpec()
    mpc = MPCSpec(
        horizon=mp.integer("horizon", m0.horizon, lo=1, hi=200),
        Q_x=mp.number("Q_x", m0.Q_x, lo=0.0, unit="1/m^2"),
        R_x=mp.number("R_x", m0.R_x, lo=0.0, lo_open=True, unit="1/A^2"),
        Q_y=mp.number("Q_y", m0.Q_y, lo=0.0, unit="1/m^2"),
        R_y=mp.number("R_y", m0.R_y, lo=0.0, lo_open=True, unit="1/A^2"),
        constrained=mp.boolean("constrained", m0.constrained),
        input_reference=mp.string(
            "input_reference", m0.input_reference, choices=("feedforward", "zero")
        ),
    )
    mp.done()

    unc = top.get("uncertainty", {})
    if not isinstance(unc, dict):
        raise InputError("uncertainty", unc, "a table overriding entries of the machine's "
                         "[uncertainty]", src)

    pl = top.table("plant", {})
    p0 = PlantSpec()
    sub = pl.get("substeps", None)
    bad_sub = isinstance(sub, bool) or not isinstance(sub, int) or not 1 <= sub <= 1000
    if sub is not None and bad_sub:
        raise InputError("plant.substeps", sub, "an integer in [1, 1000]", src)
    plant = PlantSpec(
        saturate=pl.boolean("saturate", p0.saturate),
        quantise=pl.boolean("quantise", p0.quantise),
        noise_std_m=pl.number("noise_std_m", p0.noise_std_m, lo=0.0, hi=1e-3, unit="m"),
        input_delay_steps=pl.integer("input_delay_steps", p0.input_delay_steps, lo=0, hi=100),
        input_delay_fraction=pl.number("input_delay_fraction", p0.input_delay_fraction, lo=0.0,
                                       hi=1.0, unit="samples", hi_open=True),
        substeps=sub,
        seed=pl.integer("seed", p0.seed, lo=0, hi=2**63 - 1),
        noise_bound_m=pl.number("noise_bound_m", p0.noise_bound_m, lo=0.0, hi=1e-3, unit="m"),
        mismatch=pl.string("mismatch", p0.mismatch, choices=("none", "drawn")),
    )
    pl.done()
    top.done()
    return Scenario(
        name=name,
        description=description,
        machine=machine,
        Ts=Ts,
        path=PathSpec(kind=kind, params=params),
        feed=feed,
        tolerance=tol,
        sets=sets,
        mpc=mpc,
        plant=plant,
        source_file=src,
        paper_result=dict(paper),
        uncertainty=dict(unc),
        set_bank=set_bank,
    )


# ---- machine bank designs (docs/design-decisions.md §11) ------------------------------


#: Where shipped bank designs live.
BANK_DIR = SCENARIO_DIR / "banks"


def resolve_bank_path(name_or_path: str | Path) -> Path:
    """A bank design by file path or by bare name in ``scenarios/banks/``.

    Parameters
    ----------
    name_or_path : str or Path
        A ``.toml`` file, or the name of a shipped bank (by convention the machine's name).

    Raises
    ------
    InputError
        Neither; the message lists the shipped banks.
    """
    return _resolve_toml(name_or_path, BANK_DIR, "bank")


def load_bank_design(name_or_path: str | Path) -> BankDesign:
    """Load and validate a bank design.

    Parameters
    ----------
    name_or_path : str or Path
        A path to a ``.toml`` file or the name of a shipped bank design.

    Returns
    -------
    BankDesign

    Raises
    ------
    InputError
        On any missing, unknown or out-of-range field (naming it, its value and what is allowed).
    """
    path = resolve_bank_path(name_or_path)
    src = str(path)
    try:
        raw = tomllib.loads(path.read_text("utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError("file", src, f"valid TOML ({exc})", src) from None
    top = _Reader(raw, "", src)
    bk = top.table("bank")
    name = bk.string("name")
    machine = bk.string("machine")
    bk.string("description", "")
    Ts = bk.number("Ts", lo=1e-5, hi=0.1, unit="s")
    lo = bk.number("lo", lo=-10, hi=10, unit="m")
    hi = bk.number("hi", lo=-10, hi=10, unit="m")
    pitch = bk.number("pitch", lo=0.0, hi=20.0, lo_open=True, unit="m")
    if hi <= lo:
        raise InputError("bank.hi", hi, f"greater than bank.lo = {lo}", src)
    count = (hi - lo) / pitch
    if abs(count - round(count)) > 1e-9 * max(1.0, count) or not 1 <= round(count) <= 1000:
        raise InputError("bank.pitch", pitch, f"a width that divides hi - lo = {hi - lo:g} m "
                         "into 1 to 1000 segments", src)
    fd = bk.table("feed")
    feed = BankFeed(v_max=fd.pair("v_max", lo=0.0, unit="m/s"),
                    a_max=fd.pair("a_max", lo=0.0, unit="m/s^2"))
    fd.done()
    tl = bk.table("tolerance")
    tol = BankTolerance(eps_c=tl.number("eps_c", lo=0.0, hi=0.1, lo_open=True, unit="m"),
                        eps_x=tl.number("eps_x", lo=0.0, hi=0.1, lo_open=True, unit="m"),
                        eps_y=tl.number("eps_y", lo=0.0, hi=0.1, lo_open=True, unit="m"))
    tl.done()
    if tol.eps_x + tol.eps_y > tol.eps_c * (1 + 1e-12):
        raise InputError("bank.tolerance.eps_x + bank.tolerance.eps_y", tol.eps_x + tol.eps_y,
                         f"at most eps_c = {tol.eps_c} m (Lemma 1)", src)
    design = BankDesign(
        name=name, machine=machine, Ts=Ts, feed=feed, tolerance=tol,
        theta_level=bk.number("theta_level", lo=0.0, hi=0.1, lo_open=True, unit="rad"),
        w_contract=bk.number("w_contract", lo=0.0, hi=1e3, lo_open=True, unit="m/s^2"),
        safety_factor=bk.number("safety_factor", 1.0, lo=1.0, hi=100.0),
        lo=lo, hi=hi, pitch=pitch, source=src,
        uncertainty=_uncertainty(top, src))
    bk.done()
    top.done()
    return design


def _uncertainty(top: _Reader, src: str) -> dict[str, Any]:
    unc = top.get("uncertainty", {})
    if not isinstance(unc, dict):
        raise InputError("uncertainty", unc, "a table overriding entries of the machine's "
                         "[uncertainty]", src)
    return dict(unc)
