"""A set bank per machine: per-segment beam sets on one grid over the machine's head travel.

A scenario's own bank (:func:`~mpc_gantry.sets.cache.get_scenario_pair`) covers its head range
with its own segments. A machine bank fixes the design once for the machine
(:class:`BankDesign`: sampling period, feed limits, tolerance split, angle level, contract,
safety factor, the declared uncertainty and a grid of constant pitch over the head travel),
builds the head set and per-segment beam sets with verified hand-overs (docs/theory.md §7.2)
over any contiguous run of the grid's segments, and lets every compatible scenario use the
segments its head range needs
(docs/theory.md §7.3, docs/design-decisions.md §11).

What is machine-wide, so that a segment's set does not depend on the scenario that asked for it:
the force budget and the allocation are bounded over the whole travel (largest ``|x_m|`` and the
pitch), the head set and the head force bound are one for the bank, and a segment's W takes its
own and its neighbours' models as the model of the step before (the head crosses less than one
segment per step, checked). A scenario's certified bound is computed from the segments it uses
(their extents, their ends and their largest ``|x_m|``), never from the others.

Storage: one directory per built run of segments, ``<cache>/machine-<bank>-<key16>/seg<i>-<j>``,
one certificate per segment named by its index on the machine grid and carrying its own key
(:func:`segment_key`: the design key, the run it was built in, its index), the head set, and a
manifest listing every ordered hand-over with its check (the format of :mod:`.cache`). A run is
reused by every scenario whose head range lies inside it. The construction couples neighbours
(rows are pulled back across hand-overs), so a segment's set depends on the run it was built in:
runs are not stitched together; a missing, corrupted or stale segment is rebuilt alone against
the others of its run (:func:`~mpc_gantry.sets.switching.rebuild_segments`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import asdict, dataclass
from typing import Any

from mpc_gantry import __version__
from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.models.lti import SegmentGrid

from .problems import SCHEMA_VERSION

__all__ = [
    "BANK_SCHEMA",
    "BankDesign",
    "BankFeed",
    "BankSets",
    "BankTolerance",
    "bank_key",
    "bank_scenario",
    "check_compatible",
    "segment_key",
    "segments_for",
    "uncertainty_difference",
]

#: Version of a machine bank's design key (bump when its meaning changes).
BANK_SCHEMA = 1
#: Relative slack when comparing positions with the grid's edges (rounding of linspace).
_GRID_TOL = 1e-9


@dataclass(frozen=True)
class BankFeed:
    """Reference limits the bank is built for, per axis ``(x, y)``.

    Attributes
    ----------
    v_max : (float, float)
        Speeds [m/s].
    a_max : (float, float)
        Accelerations [m/s^2].
    """

    v_max: tuple[float, float]
    a_max: tuple[float, float]


@dataclass(frozen=True)
class BankTolerance:
    """The tolerance split the bank's state constraints are allocated from [m].

    Attributes
    ----------
    eps_c : float
        Contour tolerance [m].
    eps_x, eps_y : float
        Per-axis tolerances [m].
    """

    eps_c: float
    eps_x: float
    eps_y: float


@dataclass(frozen=True)
class BankSets:
    """The ``sets`` settings of a bank run, in the form the set layer reads
    (:class:`~mpc_gantry.sets.problems.SetSettings`).

    Attributes
    ----------
    seg_lo, seg_hi : float
        Head range of the grid [m].
    seg_count : int
        Segments of the grid.
    theta_level : float
        Beam-angle bound of the beam sets [rad].
    w_contract : float
        Contract ``|d theta_ddot| <= w_contract`` [m/s^2].
    safety_factor : float
        Factor on the force budget (dimensionless, >= 1).
    algorithm : str
        Always ``"rpi"`` (per-segment sets are inner sets of their witnesses).
    grow_iterations : int
        Always 0.
    budget_rounds : int
        Always 0 (a bank's budget is bounded over its sets' constraints).
    merge_loss : float or None
        Always None (a bank's sets are per segment: one model each, nothing merged).
    """

    seg_lo: float
    seg_hi: float
    seg_count: int
    theta_level: float
    w_contract: float
    safety_factor: float
    algorithm: str = "rpi"
    grow_iterations: int = 0
    budget_rounds: int = 0
    merge_loss: float | None = None


@dataclass(frozen=True)
class BankDesign:
    """The machine-wide set design of a bank (``scenarios/banks/NAME.toml``).

    Attributes
    ----------
    name : str
        Bank name.
    machine : str
        Machine name (``scenarios/machines/NAME.toml``).
    Ts : float
        Sampling period [s].
    feed : BankFeed
        Largest reference limits a scenario may use.
    tolerance : BankTolerance
        The tolerance split the sets are allocated from; a scenario's may be looser.
    theta_level : float
        Beam-angle bound [rad].
    w_contract : float
        Contract between the axes [m/s^2].
    safety_factor : float
        Factor on the force budget (dimensionless).
    lo, hi : float
        Head travel the grid covers [m].
    pitch : float
        Segment width [m]; ``(hi - lo) / pitch`` is a whole number.
    uncertainty : dict
        Entries that override the machine's ``[uncertainty]`` table (as a scenario's do).
    source : str
        The file it was read from (not part of its key).
    """

    name: str
    machine: str
    Ts: float
    feed: BankFeed
    tolerance: BankTolerance
    theta_level: float
    w_contract: float
    safety_factor: float
    lo: float
    hi: float
    pitch: float
    uncertainty: dict[str, Any] = dataclasses.field(default_factory=dict)
    source: str = ""

    @property
    def count(self) -> int:
        """Segments of the machine grid."""
        return int(round((self.hi - self.lo) / self.pitch))

    @property
    def grid(self) -> SegmentGrid:
        """The machine grid (every segment of the travel)."""
        return SegmentGrid(self.lo, self.hi, self.count)

    def edge(self, i: int) -> float:
        """Position of edge ``i`` of the machine grid [m] (as :attr:`grid` computes it).

        Parameters
        ----------
        i : int
            Edge index, 0..count.
        """
        return float(self.grid.edges[i])


@dataclass(frozen=True)
class _BankScenario:
    """A bank run seen as the scenario the set layer computes for (same fields)."""

    name: str
    Ts: float
    feed: BankFeed
    tolerance: BankTolerance
    sets: BankSets


def bank_scenario(design: BankDesign) -> _BankScenario:
    """The bank's design over the whole machine grid, as a
    :class:`~mpc_gantry.sets.problems.SetScenario` (what the budget, the allocation and every
    segment's problem are computed for).

    Parameters
    ----------
    design : BankDesign
        The bank.
    """
    g = design.grid
    return _BankScenario(
        name=f"bank-{design.name}", Ts=design.Ts, feed=design.feed, tolerance=design.tolerance,
        sets=BankSets(g.lo, g.hi, g.count, design.theta_level, design.w_contract,
                      design.safety_factor))


def bank_key(design: BankDesign, machine: Machine) -> str:
    """SHA-256 (hex) of everything a bank's sets depend on: the design (not its name or file),
    the machine's control parameters and declared uncertainty (not the provenance texts), the
    schemas and the toolbox version.

    Parameters
    ----------
    design : BankDesign
        The bank.
    machine : Machine
        The machine with the bank's uncertainty applied.
    """
    d = asdict(design)
    for k in ("source", "name", "uncertainty"):  # the resolved uncertainty is hashed below
        d.pop(k)
    blob = {"bank_schema": BANK_SCHEMA, "schema": SCHEMA_VERSION, "toolbox": __version__,
            "design": d, "machine": asdict(machine.control_params()),
            "uncertainty": _values(machine.uncertainty.to_dict())}
    return hashlib.sha256(json.dumps(blob, sort_keys=True, default=float).encode()).hexdigest()


def segment_key(key: str, run: tuple[int, int], index: int) -> str:
    """The key of one segment's set: the bank key, the run of segments it was built in (the
    construction couples neighbours) and its index on the machine grid.

    Parameters
    ----------
    key : str
        :func:`bank_key`.
    run : (int, int)
        First and one-past-last segment of the run.
    index : int
        The segment's index on the machine grid.
    """
    blob = json.dumps([key, list(run), index]).encode()
    return hashlib.sha256(blob).hexdigest()


def segments_for(design: BankDesign, lo: float, hi: float, field: str = "range"
                 ) -> tuple[int, int]:
    """The run of machine-grid segments ``[i, j)`` that covers the head range ``[lo, hi]``.

    Parameters
    ----------
    design : BankDesign
        The bank.
    lo, hi : float
        Head range [m].
    field : str
        The input field named in an error.

    Raises
    ------
    InputError
        For a range not inside the bank's travel, or empty.
    """
    slack = _GRID_TOL * max(1.0, abs(design.hi - design.lo))
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise InputError(field, (lo, hi), "lo < hi, finite, in m")
    if lo < design.lo - slack or hi > design.hi + slack:
        raise InputError(field, (lo, hi),
                         f"a head range inside bank {design.name}'s travel "
                         f"[{design.lo:g}, {design.hi:g}] m")
    i = int(math.floor((lo - design.lo) / design.pitch + _GRID_TOL))
    j = int(math.ceil((hi - design.lo) / design.pitch - _GRID_TOL))
    return max(0, i), min(design.count, max(j, i + 1))


def check_compatible(design: BankDesign, scenario: Any, machine: Machine,
                     bank_machine: Machine) -> None:
    """Refuse a scenario for which the bank's sets are not sound: every difference is an
    :class:`~mpc_gantry.errors.InputError` naming the scenario's field, its value and what the
    bank allows (docs/design-decisions.md §11).

    The bank's sets are robust over its feed box and its budget, so a scenario with feed limits
    and a safety factor no larger, and a tolerance no tighter, is covered; the sampling period,
    the angle level, the contract, the machine's parameters and its declared uncertainty (delay
    included) define the sets and must be the same; the head range must lie in the bank's travel.

    Parameters
    ----------
    design : BankDesign
        The bank.
    scenario : SetScenario
        The scenario (``Ts``, ``feed``, ``tolerance``, ``sets``).
    machine : Machine
        The scenario's machine, its uncertainty overrides applied.
    bank_machine : Machine
        The bank's machine, the bank's uncertainty overrides applied.

    Raises
    ------
    InputError
        Naming the first field that differs.
    """
    nm = design.name
    feed, tol, st = scenario.feed, scenario.tolerance, scenario.sets
    if machine.name != design.machine:
        raise InputError("scenario.machine", machine.name, f"{design.machine} (bank {nm})")
    if asdict(machine.control_params()) != asdict(bank_machine.control_params()):
        raise InputError("scenario.machine", machine.name,
                         f"the parameters of machine {design.machine} as bank {nm} reads them")
    diff = uncertainty_difference(machine.uncertainty.to_dict(),
                                  bank_machine.uncertainty.to_dict())
    if diff is not None:
        raise InputError(f"uncertainty.{diff}", machine.uncertainty.to_dict().get(diff),
                         f"{bank_machine.uncertainty.to_dict().get(diff)} (bank {nm})")
    if not math.isclose(scenario.Ts, design.Ts, rel_tol=1e-12):
        raise InputError("scenario.Ts", scenario.Ts, f"{design.Ts:g} s (bank {nm})")
    for k, axis in enumerate(("x", "y")):
        if feed.v_max[k] > design.feed.v_max[k] * (1 + 1e-12):
            raise InputError(f"feed.v_max[{axis}]", feed.v_max[k],
                             f"at most {design.feed.v_max[k]:g} m/s (bank {nm})")
        if feed.a_max[k] > design.feed.a_max[k] * (1 + 1e-12):
            raise InputError(f"feed.a_max[{axis}]", feed.a_max[k],
                             f"at most {design.feed.a_max[k]:g} m/s^2 (bank {nm})")
    for f in ("eps_c", "eps_x", "eps_y"):
        if getattr(tol, f) < getattr(design.tolerance, f) * (1 - 1e-12):
            raise InputError(f"tolerance.{f}", getattr(tol, f),
                             f"at least {getattr(design.tolerance, f):g} m (bank {nm})")
    for f, unit in (("theta_level", "rad"), ("w_contract", "m/s^2")):
        if not math.isclose(getattr(st, f), getattr(design, f), rel_tol=1e-12):
            raise InputError(f"sets.{f}", getattr(st, f),
                             f"{getattr(design, f):g} {unit} (bank {nm})")
    if st.safety_factor > design.safety_factor * (1 + 1e-12):
        raise InputError("sets.safety_factor", st.safety_factor,
                         f"at most {design.safety_factor:g} (bank {nm})")
    segments_for(design, st.seg_lo, st.seg_hi, "sets.segments")


def _values(d: Any) -> Any:
    """Plain data without its provenance texts (``source``, ``*_source``): what the sets
    depend on."""
    if isinstance(d, dict):
        return {k: _values(v) for k, v in d.items()
                if not (k == "source" or str(k).endswith("_source"))}
    if isinstance(d, list | tuple):
        return [_values(v) for v in d]
    return d


def uncertainty_difference(ours: dict[str, Any], bank: dict[str, Any]) -> str | None:
    """The first declared-uncertainty entry whose value differs, provenance texts aside
    (``None`` if none).

    Parameters
    ----------
    ours, bank : dict
        ``Uncertainty.to_dict()`` of the scenario's machine and of the bank's.
    """
    ours, bank = _values(ours), _values(bank)
    for k in sorted(set(ours) | set(bank)):
        if json.dumps(ours.get(k), sort_keys=True, default=float) != json.dumps(
                bank.get(k), sort_keys=True, default=float):
            return k
    return None

