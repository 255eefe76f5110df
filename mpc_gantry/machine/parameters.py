"""Machine parameter files and the lumped parameters the control-oriented models use.

A machine is one TOML file under ``scenarios/machines/`` (or any path). Every parameter is a
table ``{ value = ..., unit = "...", source = "..." }``: the unit string must be the one this
module expects, the value must be a finite number inside a plausible physical range, and the
source says where the number comes from (paper and equation/table, or "assumed" and why). The
loaded :class:`Machine` keeps the sources so that reports can cite them.

Two kinds exist:

``kind = "yuan"``
    The laser cutter of Yuan et al. 2019, parameterised in Yuan's own symbols (Y(1)-(9)).
``kind = "garcia"``
    The ETEL H-gantry of Garcia-Herreros et al. 2013, in the symbols of G Table I.

Both map onto :class:`ControlParams`, which is written in *Yuan's* coordinates
``q = (x_m, y_N, theta)``. The mapping of a Garcia machine (derived in ``docs/models.md``):
Garcia's actuators X1, X2 are Yuan's drives y1, y2 with X1 the drive at beam coordinate
``-L`` (because ``X1 = X + sin(Theta) L_b/2``); Garcia's payload axis Y is Yuan's x_m, and the
payload sits at ``-d`` along Yuan's Y' axis exactly like Yuan's head. Swapping the in-plane axes
reverses the orientation, hence ``theta = -Theta`` and ``y_N = X``.
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from mpc_gantry.errors import InputError
from mpc_gantry.machine.uncertainty import Uncertainty, parse_uncertainty
from mpc_gantry.validation import check_number

__all__ = [
    "MACHINE_DIR",
    "ControlParams",
    "YuanParams",
    "GarciaParams",
    "Machine",
    "resolve_machine_path",
    "available_machines",
    "load_machine",
    "machine_from_dict",
    "parameter_units",
]

MACHINE_DIR = Path(__file__).resolve().parents[2] / "scenarios" / "machines"


@dataclass(frozen=True)
class ControlParams:
    """Lumped parameters in Yuan's coordinates for the control-oriented models Y(10)-(12).

    Attributes
    ----------
    Me : float
        Head (X carriage, or Garcia payload) mass [kg].
    Mt : float
        Total translating mass of the beam assembly, M1 + M2 + Me + Mn [kg].
    Md : float
        Drive mass difference M1 - M2 [kg].
    J0 : float
        Rotary inertia about O' with the head at x_m = 0, including Me d^2 [kg m^2].
    L : float
        Half distance between the dual drives [m].
    d : float
        Head offset from the beam centre line along -Y' [m].
    bx : float
        Head viscous friction [N s/m].
    by1, by2 : float
        Viscous friction of beam drives 1 (at -L) and 2 (at +L) [N s/m].
    c_theta : float
        Extra rotational (joint) damping on theta [N m s/rad] (0 for Yuan).
    kr : float
        Torsional stiffness; the potential is ``kr * theta**2`` [N m/rad].
    kx, ky : float
        Force constants [N/A] (1.0 [N/N] for force-input machines).
    ix_max, iy_max : float
        Input limit of the head drive and of each beam drive [A] (or [N]).
    coulomb_x, coulomb_y1, coulomb_y2 : float
        Coulomb friction forces of the head and of drives 1, 2 [N] (0 for Yuan).
    encoder_m : float
        Encoder resolution [m].
    """

    Me: float
    Mt: float
    Md: float
    J0: float
    L: float
    d: float
    bx: float
    by1: float
    by2: float
    c_theta: float
    kr: float
    kx: float
    ky: float
    ix_max: float
    iy_max: float
    coulomb_x: float
    coulomb_y1: float
    coulomb_y2: float
    encoder_m: float

    def J(self, x_bar_m: float) -> float:
        """Rotary inertia J(x_bar_m) = J0 + Me x_bar_m^2 of Y(12) [kg m^2].

        Parameters
        ----------
        x_bar_m : float
            Head operating point [m].
        """
        return self.J0 + self.Me * x_bar_m**2


@dataclass(frozen=True)
class YuanParams:
    """Native parameters of a ``kind = "yuan"`` machine (symbols of Y section II).

    Attributes
    ----------
    L, l, w_N, d : float
        Beam half-length, Y-motor half-length, beam half-width, head offset [m].
    M1, M2, Me, Mn : float
        Masses of drive DY1, drive DY2, the X head and the beam [kg].
    b_x, b_y : float
        Viscous friction of the head and of each Y guide [N s/m].
    k_x, k_y : float
        Force constants [N/A].
    k_r : float
        Torsional stiffness (potential ``k_r theta^2``) [N m/rad].
    k_s : float
        Lateral joint spring constant (potential ``k_s L^2 (1 - cos theta)^2``) [N/m].
    i_x_max, i_y_max : float
        Current limits of the X drive and of each Y drive [A].
    encoder : float
        Encoder resolution [m].
    x_min, x_max, y_min, y_max : float
        Travel of the head (x_m) and of the beam (y_N) [m].
    """

    L: float
    l: float
    w_N: float
    d: float
    M1: float
    M2: float
    Me: float
    Mn: float
    b_x: float
    b_y: float
    k_x: float
    k_y: float
    k_r: float
    k_s: float
    i_x_max: float
    i_y_max: float
    encoder: float
    x_min: float
    x_max: float
    y_min: float
    y_max: float

    @property
    def I_N(self) -> float:
        """Beam inertia about O', Y(2): Mn ((2L)^2 + (2 w_N)^2) / 12 [kg m^2]."""
        return self.Mn * ((2 * self.L) ** 2 + (2 * self.w_N) ** 2) / 12.0


@dataclass(frozen=True)
class GarciaParams:
    """Native parameters of a ``kind = "garcia"`` machine (symbols of G Table I).

    Attributes
    ----------
    m_b, m_h, m_1, m_2 : float
        Masses of the cross-arm, the payload and actuators X1, X2 [kg].
    J_b, J_h : float
        Rotary inertias of the cross-arm and the payload about their centres [kg m^2].
    c_g1, c_g2, c_y : float
        Viscous friction of actuators X1, X2 and of the payload [N s/m].
    c_b1, c_b2 : float
        Viscous friction of the elastic joints [N m s/rad].
    c_c1, c_c2, c_cy : float
        Coulomb friction of X1, X2 and the payload [N].
    k_b1, k_b2 : float
        Joint stiffnesses (potential ``(k_b1 + k_b2) Theta^2 / 2``) [N m/rad].
    L_b, L_h, d : float
        Cross-arm length, payload length, payload offset [m].
    F_x_max, F_y_max : float
        Force limit of each X actuator and of the payload actuator [N].
    encoder : float
        Encoder resolution [m].
    x1_min, x1_max, y_min, y_max : float
        Travel of the X actuators and of the payload [m].
    """

    m_b: float
    m_h: float
    m_1: float
    m_2: float
    J_b: float
    J_h: float
    c_g1: float
    c_g2: float
    c_y: float
    c_b1: float
    c_b2: float
    c_c1: float
    c_c2: float
    c_cy: float
    k_b1: float
    k_b2: float
    L_b: float
    L_h: float
    d: float
    F_x_max: float
    F_y_max: float
    encoder: float
    x1_min: float
    x1_max: float
    y_min: float
    y_max: float


# Per field: (unit string, lower bound, upper bound, lower bound allowed?). The ranges reject
# typos (a mass in grams, a length in mm) rather than encode physics; they are deliberately wide.
_POS = "positive"
_SPEC: dict[str, dict[str, tuple[str, float, float, bool]]] = {
    "yuan": {
        "L": ("m", 0.0, 20.0, False),
        "l": ("m", 0.0, 5.0, True),
        "w_N": ("m", 0.0, 5.0, True),
        "d": ("m", -5.0, 5.0, True),
        "M1": ("kg", 0.0, 1e4, False),
        "M2": ("kg", 0.0, 1e4, False),
        "Me": ("kg", 0.0, 1e4, False),
        "Mn": ("kg", 0.0, 1e5, False),
        "b_x": ("N s/m", 0.0, 1e6, True),
        "b_y": ("N s/m", 0.0, 1e6, True),
        "k_x": ("N/A", 0.0, 1e5, False),
        "k_y": ("N/A", 0.0, 1e5, False),
        "k_r": ("N m/rad", 0.0, 1e11, False),
        "k_s": ("N/m", 0.0, 1e11, True),
        "i_x_max": ("A", 0.0, 1e4, False),
        "i_y_max": ("A", 0.0, 1e4, False),
        "encoder": ("m", 0.0, 1e-3, False),
        "x_min": ("m", -20.0, 20.0, True),
        "x_max": ("m", -20.0, 20.0, True),
        "y_min": ("m", -100.0, 100.0, True),
        "y_max": ("m", -100.0, 100.0, True),
    },
    "garcia": {
        "m_b": ("kg", 0.0, 1e5, False),
        "m_h": ("kg", 0.0, 1e4, False),
        "m_1": ("kg", 0.0, 1e4, False),
        "m_2": ("kg", 0.0, 1e4, False),
        "J_b": ("kg m^2", 0.0, 1e5, True),
        "J_h": ("kg m^2", 0.0, 1e4, True),
        "c_g1": ("N s/m", 0.0, 1e6, True),
        "c_g2": ("N s/m", 0.0, 1e6, True),
        "c_y": ("N s/m", 0.0, 1e6, True),
        "c_b1": ("N m s/rad", 0.0, 1e6, True),
        "c_b2": ("N m s/rad", 0.0, 1e6, True),
        "c_c1": ("N", 0.0, 1e5, True),
        "c_c2": ("N", 0.0, 1e5, True),
        "c_cy": ("N", 0.0, 1e5, True),
        "k_b1": ("N m/rad", 0.0, 1e11, False),
        "k_b2": ("N m/rad", 0.0, 1e11, False),
        "L_b": ("m", 0.0, 40.0, False),
        "L_h": ("m", 0.0, 10.0, True),
        "d": ("m", -5.0, 5.0, True),
        "F_x_max": ("N", 0.0, 1e6, False),
        "F_y_max": ("N", 0.0, 1e6, False),
        "encoder": ("m", 0.0, 1e-3, False),
        "x1_min": ("m", -100.0, 100.0, True),
        "x1_max": ("m", -100.0, 100.0, True),
        "y_min": ("m", -20.0, 20.0, True),
        "y_max": ("m", -20.0, 20.0, True),
    },
}
_NATIVE = {"yuan": YuanParams, "garcia": GarciaParams}
_TOP_KEYS = {"name", "kind", "description", "params", "uncertainty"}
_ENTRY_KEYS = {"value", "unit", "source"}


@dataclass(frozen=True)
class Machine:
    """A loaded, validated machine.

    Attributes
    ----------
    name : str
        Machine name from the file.
    kind : str
        ``"yuan"`` or ``"garcia"``.
    source_file : str
        Path of the TOML file it was loaded from.
    params : YuanParams or GarciaParams
        Native parameters in SI units.
    sources : dict of str to str
        Where each parameter comes from, keyed by the parameter's name.
    description : str
        Free text from the file.
    uncertainty : Uncertainty
        What the file declares about the machine's difference from these numbers (its
        ``[uncertainty]`` table; none declared: an exact machine). See
        :mod:`mpc_gantry.machine.uncertainty`.
    uncertainty_table : dict
        The ``[uncertainty]`` table as parsed, so that a scenario can override entries of it.
    """

    name: str
    kind: str
    source_file: str
    params: YuanParams | GarciaParams
    sources: dict[str, str]
    description: str = ""
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    uncertainty_table: dict[str, Any] = field(default_factory=dict)

    def with_uncertainty(self, unc: Uncertainty, table: dict[str, Any]) -> Machine:
        """The same machine with another declared uncertainty.

        Parameters
        ----------
        unc : Uncertainty
            The validated declaration.
        table : dict
            The table it was parsed from.
        """
        return replace(self, uncertainty=unc, uncertainty_table=dict(table))

    def with_uncertainty_overrides(self, overrides: dict[str, Any] | None,
                                   source: str | None = None) -> Machine:
        """The machine with entries of its ``[uncertainty]`` table replaced by ``overrides``.

        A scenario's ``[uncertainty]`` table overrides the machine's entry by entry (an entry
        replaces the machine's entry of the same key whole); the result is validated again.

        Parameters
        ----------
        overrides : dict or None
            The scenario's table (None or empty: the machine's own declaration).
        source : str, optional
            The scenario file, for messages.
        """
        if not overrides:
            return self
        table = {**self.uncertainty_table, **overrides}
        unc = parse_uncertainty(table, asdict(self.control_params()), source)
        return self.with_uncertainty(unc, table)

    def control_params(self) -> ControlParams:
        """Lumped parameters in Yuan's coordinates (see the module docstring for the mapping).

        Returns
        -------
        ControlParams
        """
        p = self.params
        if isinstance(p, YuanParams):
            return ControlParams(
                Me=p.Me,
                Mt=p.M1 + p.M2 + p.Me + p.Mn,
                Md=p.M1 - p.M2,
                J0=p.L**2 * (p.M1 + p.M2) + p.I_N + p.Me * p.d**2,
                L=p.L,
                d=p.d,
                bx=p.b_x,
                by1=p.b_y,
                by2=p.b_y,
                c_theta=0.0,
                kr=p.k_r,
                kx=p.k_x,
                ky=p.k_y,
                ix_max=p.i_x_max,
                iy_max=p.i_y_max,
                coulomb_x=0.0,
                coulomb_y1=0.0,
                coulomb_y2=0.0,
                encoder_m=p.encoder,
            )
        L = p.L_b / 2.0
        return ControlParams(
            Me=p.m_h,
            Mt=p.m_1 + p.m_2 + p.m_b + p.m_h,
            Md=p.m_1 - p.m_2,
            J0=p.J_b + p.J_h + (p.m_1 + p.m_2) * L**2 + p.m_h * p.d**2,
            L=L,
            d=p.d,
            bx=p.c_y,
            by1=p.c_g1,
            by2=p.c_g2,
            c_theta=p.c_b1 + p.c_b2,
            kr=(p.k_b1 + p.k_b2) / 2.0,
            kx=1.0,
            ky=1.0,
            ix_max=p.F_y_max,
            iy_max=p.F_x_max,
            coulomb_x=p.c_cy,
            coulomb_y1=p.c_c1,
            coulomb_y2=p.c_c2,
            encoder_m=p.encoder,
        )

    def travel(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Travel ranges in Yuan's coordinates: ((x_m min, max), (y_N min, max)) [m]."""
        p = self.params
        if isinstance(p, YuanParams):
            return (p.x_min, p.x_max), (p.y_min, p.y_max)
        return (p.y_min, p.y_max), (p.x1_min, p.x1_max)


def parameter_units(kind: str) -> dict[str, str]:
    """The unit string of every parameter of a machine kind, in the machine file's order.

    Parameters
    ----------
    kind : str
        ``"yuan"`` or ``"garcia"``.

    Returns
    -------
    dict of str to str
    """
    if kind not in _SPEC:
        raise InputError("kind", kind, f"one of {sorted(_SPEC)}")
    return {k: v[0] for k, v in _SPEC[kind].items()}


def resolve_machine_path(name_or_path: str | Path) -> Path:
    """Turn a bare machine name into ``scenarios/machines/<name>.toml``; keep paths as they are.

    Parameters
    ----------
    name_or_path : str or Path
        A bare name (no directory part, with or without ``.toml``) or a file path.

    Returns
    -------
    Path
    """
    s = str(name_or_path)
    if isinstance(name_or_path, str) and "/" not in s and "\\" not in s:
        stem = s[:-5] if s.endswith(".toml") else s
        candidate = MACHINE_DIR / f"{stem}.toml"
        if candidate.exists() or not Path(s).exists():
            return candidate
    return Path(name_or_path)


def available_machines() -> list[str]:
    """Names of the machine files shipped in ``scenarios/machines/``."""
    return sorted(p.stem for p in MACHINE_DIR.glob("*.toml"))


def load_machine(name_or_path: str | Path) -> Machine:
    """Load and validate a machine file.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped machine's name (e.g. ``"yuan2019_laser"``) or the path of a TOML file.

    Returns
    -------
    Machine

    Raises
    ------
    InputError
        For a missing file, bad TOML, a missing or unknown key, a non-numeric value, a wrong unit
        string, a value outside its plausible range, or inconsistent travel limits; the error
        names the field.
    """
    path = resolve_machine_path(name_or_path)
    src = str(path)
    if not path.is_file():
        raise InputError(
            "machine", str(name_or_path), f"a file path or one of {available_machines()}", src
        )
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InputError("machine", src, f"valid TOML ({exc})", src) from exc
    return machine_from_dict(data, source=src)


def _document(data: dict[str, Any], source: str) -> tuple[str, str, str, dict[str, Any]]:
    """(name, kind, description, params table) of a machine document, its top level checked."""
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        allowed = f"top-level keys {sorted(_TOP_KEYS)}"
        raise InputError(unknown[0], data[unknown[0]], allowed, source)
    for key in ("name", "kind", "params"):
        if key not in data:
            raise InputError(key, None, "a required top-level key", source)
    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        raise InputError("name", name, "a non-empty string", source)
    kind = data["kind"]
    if kind not in _SPEC:
        raise InputError("kind", kind, f"one of {sorted(_SPEC)}", source)
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InputError("description", description, "a string", source)
    raw = data["params"]
    if not isinstance(raw, dict):
        raise InputError("params", raw, "a table of parameters", source)
    spec = _SPEC[kind]
    unknown = sorted(set(raw) - set(spec))
    if unknown:
        raise InputError(
            f"params.{unknown[0]}", raw[unknown[0]], f"parameters of kind {kind!r}: {sorted(spec)}",
            source,
        )
    return name, kind, description, raw


def _parameter(
    key: str, spec: tuple[str, float, float, bool], raw: dict[str, Any], source: str
) -> tuple[float, str]:
    """(value [SI], source text) of one ``{value, unit, source}`` entry, checked against its
    expected unit and plausible range."""
    unit, lo, hi, lo_ok = spec
    field = f"params.{key}"
    if key not in raw:
        raise InputError(field, None, f"a required parameter [{unit}]", source)
    entry = raw[key]
    if not isinstance(entry, dict):
        raise InputError(field, entry, "a table {value, unit, source}", source)
    extra = sorted(set(entry) - _ENTRY_KEYS)
    if extra:
        raise InputError(f"{field}.{extra[0]}", entry[extra[0]], f"keys {sorted(_ENTRY_KEYS)}",
                         source)
    for sub in sorted(_ENTRY_KEYS):
        if sub not in entry:
            raise InputError(f"{field}.{sub}", None, "a required key", source)
    # A number first, then its unit and source, then its range: a value in the wrong unit is
    # reported as a wrong unit, not as out of range.
    check_number(f"{field}.value", entry["value"], unit=unit, source=source)
    if entry["unit"] != unit:
        raise InputError(f"{field}.unit", entry["unit"], repr(unit), source)
    if not isinstance(entry["source"], str) or not entry["source"].strip():
        raise InputError(f"{field}.source", entry["source"], "a non-empty string", source)
    v = check_number(f"{field}.value", entry["value"], unit=unit, low=lo, high=hi,
                     low_open=not lo_ok, source=source)
    return v, entry["source"].strip()


def machine_from_dict(data: dict[str, Any], source: str = "<dict>") -> Machine:
    """Validate a parsed machine document (the TOML's content) and build the :class:`Machine`.

    Parameters
    ----------
    data : dict
        Parsed TOML document.
    source : str
        Where it came from, for error messages.

    Returns
    -------
    Machine
    """
    name, kind, description, raw = _document(data, source)
    values: dict[str, float] = {}
    sources: dict[str, str] = {}
    for key, spec in _SPEC[kind].items():
        values[key], sources[key] = _parameter(key, spec, raw, source)
    pairs = (("x_min", "x_max"), ("y_min", "y_max"), ("x1_min", "x1_max"))
    for lo_key, hi_key in pairs:
        if lo_key in values and values[lo_key] >= values[hi_key]:
            raise InputError(f"params.{hi_key}.value", values[hi_key],
                             f"greater than params.{lo_key} = {values[lo_key]:g} m", source)
    native_cls = _NATIVE[kind]
    params = native_cls(**{f.name: values[f.name] for f in fields(native_cls)})
    if isinstance(params, YuanParams) and max(abs(params.x_min), abs(params.x_max)) > params.L:
        bad = "x_min" if abs(params.x_min) > params.L else "x_max"
        raise InputError(f"params.{bad}.value", values[bad],
                         f"inside the beam, |x| <= L = {params.L:g} m", source)
    machine = Machine(name=name, kind=kind, source_file=source, params=params, sources=sources,
                      description=description)
    unc = parse_uncertainty(data.get("uncertainty"), asdict(machine.control_params()), source)
    return machine.with_uncertainty(unc, data.get("uncertainty") or {})
