"""Declared uncertainty of a machine: parameter ranges, bounded forces, encoder noise, delay.

A machine file states its nominal numbers in ``[params]``; its ``[uncertainty]`` table states how
far the real machine may be from them (docs/theory.md §10). Everything a certificate may assume
about the difference between the model and the machine must be declared here, with its source, so
that the disturbance budget can be derived from causes instead of hand-set margins.

The table (every entry is validated; unknown keys are errors)::

    [uncertainty]
    Me = { rel = 0.05, source = "..." }          # symmetric relative range: Me (1 +- 0.05)
    kr = { rel = [-0.10, 0.05], source = "..." } # asymmetric relative range
    bx = { abs = 20.0, unit = "N s/m", source = "..." }  # absolute range in the parameter's unit
    detent_y1 = { amplitude = 10.0, pitch = 0.024, source = "..." }  # N, m
    noise_bound = { value = 2e-7, unit = "m", source = "..." }       # |n| <= this, beyond q/2
    delay = { samples = 1, fraction = 0.0, source = "..." }          # computation delay
    [uncertainty.forces]
    cable_chain = { drive = "y1", amplitude = 5.0, source = "..." }  # N, any sign and shape

Parameters are the lumped ones of :class:`~mpc_gantry.machine.parameters.ControlParams` that the
control-oriented models use. A force constant's range is equivalently a range on the acceleration
per ampere at the nominal mass: current-driven data identify only their ratio, so a builder who
knows ``k/M`` to 5 % declares 5 % on ``kx`` (or ``ky``) and the masses separately.

:meth:`Uncertainty.scaled` multiplies every range and bound by a factor (the robustness margin
search of docs/theory.md §10); the delay is structural and is not scaled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from mpc_gantry.errors import InputError
from mpc_gantry.validation import check_int, check_number, is_number

__all__ = [
    "DRIVES",
    "FRICTION_PARAMETERS",
    "UNCERTAIN_PARAMETERS",
    "Delay",
    "Detent",
    "ExtraForce",
    "ParameterRange",
    "Uncertainty",
    "parse_uncertainty",
]

#: Parameters of ControlParams whose range may be declared, with their unit.
UNCERTAIN_PARAMETERS: dict[str, str] = {
    "Me": "kg",
    "Mt": "kg",
    "J0": "kg m^2",
    "kr": "N m/rad",
    "kx": "N/A",
    "ky": "N/A",
    "bx": "N s/m",
    "by1": "N s/m",
    "by2": "N s/m",
    "c_theta": "N m s/rad",
    "coulomb_x": "N",
    "coulomb_y1": "N",
    "coulomb_y2": "N",
}
#: Friction and damping: they may reach zero (a friction the nominal model leaves out may still
#: be present on the machine), the other parameters must stay positive over the whole box.
FRICTION_PARAMETERS = ("bx", "by1", "by2", "c_theta", "coulomb_x", "coulomb_y1", "coulomb_y2")
#: The drives, in Yuan's input order: the head drive and the two beam drives.
DRIVES = ("x", "y1", "y2")


@dataclass(frozen=True)
class ParameterRange:
    """The declared range of one lumped parameter, relative to its nominal value.

    Attributes
    ----------
    name : str
        Parameter name (a key of :data:`UNCERTAIN_PARAMETERS`).
    low, high : float
        Lowest and highest value as an offset from nominal, in the parameter's unit
        (``low <= 0 <= high``); the parameter lies in ``[nominal + low, nominal + high]``.
    source : str
        Where the range comes from ("identified: 3 se", "assumed: ...").
    """

    name: str
    low: float
    high: float
    source: str

    def bounds(self, nominal: float) -> tuple[float, float]:
        """The parameter's interval ``[nominal + low, nominal + high]`` in its unit.

        Parameters
        ----------
        nominal : float
            Nominal value, in the parameter's unit.
        """
        return nominal + self.low, nominal + self.high


@dataclass(frozen=True)
class Detent:
    """A position-periodic force of one drive (cogging, detent), bounded by its amplitude.

    Attributes
    ----------
    drive : str
        ``"x"``, ``"y1"`` or ``"y2"``.
    amplitude : float
        Peak force [N].
    pitch : float
        Spatial period [m] (the pole pitch of a linear motor).
    source : str
        Where the numbers come from.
    """

    drive: str
    amplitude: float
    pitch: float
    source: str


@dataclass(frozen=True)
class ExtraForce:
    """A named bounded force on one drive, of any sign and time shape (a cable chain, a hose).

    Attributes
    ----------
    name : str
        Its name in the machine file.
    drive : str
        ``"x"``, ``"y1"`` or ``"y2"``.
    amplitude : float
        Bound on its magnitude [N].
    source : str
        Where the number comes from.
    """

    name: str
    drive: str
    amplitude: float
    source: str


@dataclass(frozen=True)
class Delay:
    """The computation delay: the input computed from sample k acts from ``k + samples + fraction``.

    Attributes
    ----------
    samples : int
        Whole samples of delay (``>= 0``).
    fraction : float
        Extra fraction of a sample in ``[0, 1)``.
    source : str
        Where the number comes from.
    """

    samples: int = 0
    fraction: float = 0.0
    source: str = "none declared"

    @property
    def total(self) -> float:
        """The delay in samples, ``samples + fraction``."""
        return self.samples + self.fraction


@dataclass(frozen=True)
class Uncertainty:
    """What a machine declares about its difference from its nominal model.

    Attributes
    ----------
    parameters : dict of str to ParameterRange
        Declared parameter ranges; a parameter that is absent is taken as exact.
    detents : tuple of Detent
        Position-periodic forces per drive.
    forces : tuple of ExtraForce
        Other named bounded forces.
    noise_bound_m : float
        Bound on the encoder noise beyond the quantisation step's half [m] (a bound, not a sigma).
    noise_source : str
        Where the noise bound comes from.
    delay : Delay
        The computation delay.
    scale : float
        The factor every range and bound has been multiplied by (1 as declared).
    """

    parameters: dict[str, ParameterRange] = field(default_factory=dict)
    detents: tuple[Detent, ...] = ()
    forces: tuple[ExtraForce, ...] = ()
    noise_bound_m: float = 0.0
    noise_source: str = "none declared"
    delay: Delay = field(default_factory=Delay)
    scale: float = 1.0

    def scaled(self, lam: float) -> Uncertainty:
        """Every range and bound multiplied by ``lam``; the delay is structural and kept.

        Parameters
        ----------
        lam : float
            Scale factor, ``>= 0``.

        Returns
        -------
        Uncertainty
        """
        lam = check_number("uncertainty.scale", lam, low=0.0)
        return replace(
            self,
            parameters={k: replace(r, low=lam * r.low, high=lam * r.high)
                        for k, r in self.parameters.items()},
            detents=tuple(replace(d, amplitude=lam * d.amplitude) for d in self.detents),
            forces=tuple(replace(f, amplitude=lam * f.amplitude) for f in self.forces),
            noise_bound_m=lam * self.noise_bound_m,
            scale=self.scale * lam,
        )

    def box(self, nominal: dict[str, float]) -> dict[str, tuple[float, float]]:
        """The parameter box: ``{name: (lowest, highest)}`` for every declared parameter.

        Parameters
        ----------
        nominal : dict of str to float
            Nominal lumped values (``dataclasses.asdict(ControlParams)``), in their units.

        Returns
        -------
        dict of str to (float, float)
        """
        return {k: r.bounds(float(nominal[k])) for k, r in self.parameters.items()}

    def violations(self, plant: dict[str, float], nominal: dict[str, float],
                   rel_tol: float = 1e-9) -> list[str]:
        """What of a plant's lumped parameters lies outside the declared box.

        A declared parameter must lie in its range; an undeclared one is taken as exact and
        must equal the nominal value (both to ``rel_tol``, for the rounding of a derivation).

        Parameters
        ----------
        plant, nominal : dict of str to float
            Lumped values (``dataclasses.asdict(ControlParams)``) of the plant and of the
            machine the sets were computed for.
        rel_tol : float
            Relative slack for rounding (dimensionless).

        Returns
        -------
        list of str
            One message per parameter outside, naming it, its value and the allowed range.
        """
        out = []
        box = self.box(nominal)
        for k in UNCERTAIN_PARAMETERS:
            if k not in plant or k not in nominal:
                continue
            v, v0 = float(plant[k]), float(nominal[k])
            lo, hi = box.get(k, (v0, v0))
            slack = rel_tol * max(abs(v0), abs(lo), abs(hi), 1e-300)
            if not lo - slack <= v <= hi + slack:
                what = "declared range" if k in box else "exact (undeclared) value"
                out.append(f"{k} = {v:.6g} {UNCERTAIN_PARAMETERS[k]} outside its {what} "
                           f"[{lo:.6g}, {hi:.6g}]")
        return out

    def force_violations(self, drive_forces: Any) -> list[str]:
        """What of a plant's drive forces the declaration does not cover.

        A periodic force (``pitch > 0``) needs a declared detent on its drive with the same pitch
        and at least its amplitude; a constant force needs declared named forces on its drive
        whose amplitudes add up to at least its magnitude.

        Parameters
        ----------
        drive_forces : iterable
            Objects with ``drive``, ``amplitude`` [N] and ``pitch`` [m]
            (:class:`mpc_gantry.machine.plant.DriveForce`).

        Returns
        -------
        list of str
            One message per uncovered force.
        """
        out = []
        for f in drive_forces:
            amp = abs(float(f.amplitude))
            if f.pitch > 0:
                cover = max((d.amplitude for d in self.detents
                             if d.drive == f.drive and math.isclose(d.pitch, f.pitch)),
                            default=0.0)
                kind = f"detent of pitch {f.pitch:g} m"
            else:
                cover = sum(x.amplitude for x in self.forces if x.drive == f.drive)
                kind = "constant force"
            if amp > cover * (1 + 1e-12):
                out.append(f"{kind} of {amp:.4g} N on drive {f.drive} above the declared "
                           f"{cover:.4g} N")
        return out

    def check_physical(self, nominal: dict[str, float], source: str | None = None) -> None:
        """Refuse a range that leaves a physical parameter at or below zero.

        Masses, inertia, stiffness and force constants must stay positive over the whole box;
        friction and damping may reach zero but not below.

        Parameters
        ----------
        nominal : dict of str to float
            Nominal lumped values.
        source : str, optional
            The file the table came from (for the message).

        Raises
        ------
        InputError
            Naming ``uncertainty.<name>``, the range and what is allowed.
        """
        for k, r in self.parameters.items():
            lo, _ = r.bounds(float(nominal[k]))
            may_be_zero = k in FRICTION_PARAMETERS
            if lo < 0 or (lo == 0 and not may_be_zero):
                allowed = ("a range that keeps the parameter >= 0" if may_be_zero
                           else "a range that keeps the parameter > 0")
                raise InputError(f"uncertainty.{k}", (r.low, r.high),
                                 f"{allowed} (nominal {nominal[k]:g} {UNCERTAIN_PARAMETERS[k]}, "
                                 f"lowest {lo:g})", source)

    def to_dict(self, nominal: dict[str, float] | None = None) -> dict[str, Any]:
        """Plain data for ``summary.json`` (``uncertainty``): the box as used.

        Parameters
        ----------
        nominal : dict of str to float, optional
            Nominal lumped values; when given, each parameter also carries its interval.
        """
        params: dict[str, Any] = {}
        for k, r in self.parameters.items():
            entry: dict[str, Any] = {"low_offset": r.low, "high_offset": r.high,
                                     "unit": UNCERTAIN_PARAMETERS[k], "source": r.source}
            if nominal is not None:
                lo, hi = r.bounds(float(nominal[k]))
                entry.update(nominal=float(nominal[k]), low=lo, high=hi)
            params[k] = entry
        return {
            "scale": self.scale,
            "parameters": params,
            "detents": [{"drive": d.drive, "amplitude_N": d.amplitude, "pitch_m": d.pitch,
                         "source": d.source} for d in self.detents],
            "forces": [{"name": f.name, "drive": f.drive, "amplitude_N": f.amplitude,
                        "source": f.source} for f in self.forces],
            "noise_bound_m": self.noise_bound_m,
            "noise_source": self.noise_source,
            "delay_samples": self.delay.total,
            "delay_source": self.delay.source,
        }


def _source(entry: dict[str, Any], field_: str, src: str | None) -> str:
    s = entry.get("source")
    if not isinstance(s, str) or not s.strip():
        raise InputError(f"{field_}.source", s, "a non-empty string: where the number comes from "
                         "(a measurement, a data sheet, or 'assumed: why')", src)
    return s


def _keys(entry: Any, field_: str, allowed: set[str], src: str | None) -> dict[str, Any]:
    if not isinstance(entry, dict):
        raise InputError(field_, entry, "a table { ... }", src)
    extra = set(entry) - allowed
    if extra:
        raise InputError(f"{field_}.{sorted(extra)[0]}", entry[sorted(extra)[0]],
                         f"one of the keys {sorted(allowed)}", src)
    return entry


def _parameter(name: str, entry: Any, nominal: dict[str, float] | None,
               src: str | None) -> ParameterRange:
    f = f"uncertainty.{name}"
    e = _keys(entry, f, {"rel", "abs", "unit", "source"}, src)
    if ("rel" in e) == ("abs" in e):
        raise InputError(f, entry, "exactly one of rel (fraction of nominal) or abs (in "
                         f"{UNCERTAIN_PARAMETERS[name]})", src)
    kind = "rel" if "rel" in e else "abs"
    raw = e[kind]
    if is_number(raw):
        half = check_number(f"{f}.{kind}", raw, low=0.0, source=src)
        lo, hi = -half, half
    elif isinstance(raw, list) and len(raw) == 2:
        lo = check_number(f"{f}.{kind}[0]", raw[0], high=0.0, source=src)
        hi = check_number(f"{f}.{kind}[1]", raw[1], low=0.0, source=src)
    else:
        raise InputError(f"{f}.{kind}", raw, "a number >= 0 (symmetric range) or [low <= 0, "
                         "high >= 0] (an inverted or one-sided range is not allowed)", src)
    if kind == "abs":
        unit = e.get("unit", UNCERTAIN_PARAMETERS[name])
        if unit != UNCERTAIN_PARAMETERS[name]:
            raise InputError(f"{f}.unit", unit, f'"{UNCERTAIN_PARAMETERS[name]}"', src)
    else:
        if nominal is None:
            raise InputError(f, entry, "an absolute range (abs): no nominal value to scale", src)
        nom = float(nominal[name])
        if nom == 0.0:
            raise InputError(f"{f}.rel", raw, f"abs (in {UNCERTAIN_PARAMETERS[name]}): the "
                             "nominal value is 0, a relative range of it is empty", src)
        lo, hi = lo * abs(nom), hi * abs(nom)
    return ParameterRange(name, lo, hi, _source(e, f, src))


def _drive(value: Any, field_: str, src: str | None) -> str:
    if value not in DRIVES:
        raise InputError(field_, value, f"one of {list(DRIVES)}", src)
    return str(value)


def _noise(entry: Any, src: str | None) -> tuple[float, str]:
    e = _keys(entry, "uncertainty.noise_bound", {"value", "unit", "source"}, src)
    if e.get("unit", "m") != "m":
        raise InputError("uncertainty.noise_bound.unit", e.get("unit"), '"m"', src)
    v = check_number("uncertainty.noise_bound.value", e.get("value"), low=0.0, unit="m",
                     source=src)
    return v, _source(e, "uncertainty.noise_bound", src)


def _delay(entry: Any, src: str | None) -> Delay:
    e = _keys(entry, "uncertainty.delay", {"samples", "fraction", "source"}, src)
    n = check_int("uncertainty.delay.samples", e.get("samples", 0), low=0, high=100, source=src)
    frac = check_number("uncertainty.delay.fraction", e.get("fraction", 0.0), low=0.0, high=1.0,
                        high_open=True, source=src)
    return Delay(n, frac, _source(e, "uncertainty.delay", src))


def parse_uncertainty(table: Any, nominal: dict[str, float] | None = None,
                      source: str | None = None) -> Uncertainty:
    """Validate an ``[uncertainty]`` table and return the declared :class:`Uncertainty`.

    Parameters
    ----------
    table : dict
        The parsed TOML table (``{}`` or ``None`` declares an exact machine).
    nominal : dict of str to float, optional
        Nominal lumped values (``dataclasses.asdict(ControlParams)``): needed for relative ranges
        and for the check that no physical parameter reaches zero.
    source : str, optional
        The file the table came from (for messages).

    Returns
    -------
    Uncertainty

    Raises
    ------
    InputError
        An unknown key, a negative or inverted range, a range that leaves a physical parameter
        at or below zero, a negative or non-finite delay or bound, a missing source.
    """
    if table is None:
        return Uncertainty()
    if not isinstance(table, dict):
        raise InputError("uncertainty", table, "a table [uncertainty]", source)
    params: dict[str, ParameterRange] = {}
    detents: list[Detent] = []
    forces: list[ExtraForce] = []
    noise, noise_src = 0.0, "none declared"
    delay = Delay()
    for key, entry in table.items():
        if key in UNCERTAIN_PARAMETERS:
            params[key] = _parameter(key, entry, nominal, source)
        elif key.startswith("detent_") and key[len("detent_"):] in DRIVES:
            f = f"uncertainty.{key}"
            e = _keys(entry, f, {"amplitude", "pitch", "source"}, source)
            detents.append(Detent(
                key[len("detent_"):],
                check_number(f"{f}.amplitude", e.get("amplitude"), low=0.0, unit="N",
                             source=source),
                check_number(f"{f}.pitch", e.get("pitch"), low=0.0, low_open=True, unit="m",
                             source=source),
                _source(e, f, source)))
        elif key == "noise_bound":
            noise, noise_src = _noise(entry, source)
        elif key == "delay":
            delay = _delay(entry, source)
        elif key == "forces":
            forces = _forces(entry, source)
        else:
            allowed = (sorted(UNCERTAIN_PARAMETERS) + [f"detent_{d}" for d in DRIVES]
                       + ["noise_bound", "delay", "forces"])
            raise InputError(f"uncertainty.{key}", entry, f"one of {allowed}", source)
    unc = Uncertainty(params, tuple(detents), tuple(forces), noise, noise_src, delay)
    if nominal is not None:
        unc.check_physical(nominal, source)
    return unc


def _forces(entry: Any, source: str | None) -> list[ExtraForce]:
    if not isinstance(entry, dict):
        raise InputError("uncertainty.forces", entry, "a table of named forces", source)
    out = []
    for name, e in entry.items():
        f = f"uncertainty.forces.{name}"
        e = _keys(e, f, {"drive", "amplitude", "source"}, source)
        out.append(ExtraForce(
            str(name), _drive(e.get("drive"), f"{f}.drive", source),
            check_number(f"{f}.amplitude", e.get("amplitude"), low=0.0, unit="N", source=source),
            _source(e, f, source)))
    return out

