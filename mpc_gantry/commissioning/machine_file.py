"""From lumped estimates to a machine file: the mass split and the TOML text.

The fits identify the *lumped* parameters the controller uses (``ControlParams``: ``Me, Mt, Md,
J0, kr, ...``). A machine file holds the machine kind's *native* parameters, so
:func:`native_estimates` maps them back: the mass split (``M1, M2, M_n`` or ``m_1, m_2, m_b``)
follows from ``Mt, Md, J0`` and the bar-inertia assumption of G(21) (Yuan: Y(2)) with the base
file's lengths. It is only as good as that assumption, which is why the report lists the lumped
numbers; whatever the split assumes, the written file reproduces the identified lumped numbers.
:func:`machine_document` fills in what no run measures from the base file and says so in every
``source``; :func:`machine_toml_text` renders the document as TOML.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mpc_gantry.commissioning.estimates import Estimate
from mpc_gantry.machine.parameters import GarciaParams, Machine, YuanParams

__all__ = ["machine_document", "machine_toml_text", "native_estimates"]


def _lin_se(f: Callable[[np.ndarray], float], x: np.ndarray,
            se: np.ndarray) -> tuple[float, float]:
    """Value and first-order standard error of f(x) for independent x."""
    v = f(x)
    g = np.zeros_like(x)
    for i in range(x.size):
        h = 1e-6 * max(abs(x[i]), 1e-6)
        xp = x.copy()
        xp[i] += h
        g[i] = (f(xp) - v) / h
    return float(v), float(math.sqrt(np.sum((g * se) ** 2)))


def _yuan_split(p: YuanParams, d: float) -> tuple[dict[str, Callable[[np.ndarray], float]], str]:
    """Native masses of a Yuan machine as functions of ``(Me, Mt, Md, J0)``, by Y(2)."""
    cc = (p.L**2 + p.w_N**2) / 3

    def S(v: np.ndarray) -> float:
        out: float = (v[3] - v[0] * d**2 - (v[1] - v[0]) * cc) / (p.L**2 - cc)
        return out

    fns: dict[str, Callable[[np.ndarray], float]] = {
        "M1": lambda v: 0.5 * (S(v) + v[2]), "M2": lambda v: 0.5 * (S(v) - v[2]),
        "Mn": lambda v: v[1] - v[0] - S(v)}
    return fns, "mass split from Mt, Md, J0 with Y(2) (I_N of a bar) and the file's L, w_N, d"


def _garcia_split(p: GarciaParams,
                  d: float) -> tuple[dict[str, Callable[[np.ndarray], float]], str]:
    """Native masses and inertias of a Garcia machine as functions of ``(Me, Mt, Md, J0)``, by
    G(21)."""
    Lb, Lh = p.L_b, p.L_h

    def S(v: np.ndarray) -> float:
        out: float = (v[3] - v[0] * Lh**2 / 12 - v[0] * d**2 - (v[1] - v[0]) * Lb**2 / 12) / (
            Lb**2 / 6)
        return out

    fns: dict[str, Callable[[np.ndarray], float]] = {
        "m_1": lambda v: 0.5 * (S(v) + v[2]), "m_2": lambda v: 0.5 * (S(v) - v[2]),
        "m_b": lambda v: v[1] - v[0] - S(v),
        "J_b": lambda v: (v[1] - v[0] - S(v)) * Lb**2 / 12,
        "J_h": lambda v: v[0] * Lh**2 / 12}
    return fns, "mass split from Mt, Md, J0 with G(21) (bar inertias) and the file's L_b, L_h, d"


def _mass_split(base: Machine, est: dict[str, Estimate]) -> dict[str, Estimate]:
    """The native masses (and Garcia's bar inertias) from ``Me, Mt, Md, J0``."""
    names = ("Me", "Mt", "Md", "J0")
    x = np.array([est[k].value for k in names])
    se = np.array([est[k].se for k in names])
    exps = "; ".join(sorted({est[k].experiment.split(" (")[0] for k in names}))
    files = tuple(sorted({f for k in names for f in est[k].files}))
    d = base.control_params().d
    p = base.params
    fns, how = _yuan_split(p, d) if isinstance(p, YuanParams) else _garcia_split(p, d)
    out: dict[str, Estimate] = {}
    for name, fn in fns.items():
        val, s_ = _lin_se(fn, x, se)
        unit = "kg m^2" if name.startswith("J") else "kg"
        out[name] = Estimate(name, val, s_, unit, f"{exps}; {how}", files)
    return out


#: native name of a Garcia machine -> (lumped name, unit, scale); c_theta is shared by the two
#: joint dampers, kr is each joint's stiffness
_GARCIA_COPIES = (("m_h", "Me", "kg", 1.0), ("c_y", "bx", "N s/m", 1.0),
                  ("c_cy", "coulomb_x", "N", 1.0), ("c_g1", "by1", "N s/m", 1.0),
                  ("c_g2", "by2", "N s/m", 1.0), ("c_c1", "coulomb_y1", "N", 1.0),
                  ("c_c2", "coulomb_y2", "N", 1.0), ("c_b1", "c_theta", "N m s/rad", 0.5),
                  ("c_b2", "c_theta", "N m s/rad", 0.5), ("k_b1", "kr", "N m/rad", 1.0),
                  ("k_b2", "kr", "N m/rad", 1.0))
_YUAN_COPIES = (("Me", "Me", "kg", 1.0), ("b_x", "bx", "N s/m", 1.0))


def native_estimates(base: Machine, est: dict[str, Estimate]) -> dict[str, Estimate]:
    """Native parameters from the lumped estimates (mass split by Y(2) / G(21)).

    Parameters
    ----------
    base : Machine
        The base machine file (kind and the lengths the split uses).
    est : dict of str to Estimate
        Lumped estimates (``ControlParams`` names) [SI].

    Returns
    -------
    dict of str to Estimate
        Native parameters of ``base.kind`` that the estimates determine [SI]; the masses only
        when all of ``Me, Mt, Md, J0`` were identified.
    """
    out: dict[str, Estimate] = {}

    def copy(name: str, key: str, unit: str, scale: float = 1.0) -> None:
        if key in est:
            x = est[key]
            out[name] = Estimate(name, x.value * scale, x.se * abs(scale), unit, x.experiment,
                                 x.files)

    if all(k in est for k in ("Me", "Mt", "Md", "J0")):
        out.update(_mass_split(base, est))
    if base.kind == "yuan":
        for name, key, unit, scale in _YUAN_COPIES:
            copy(name, key, unit, scale)
        if "by1" in est and "by2" in est:
            a, b = est["by1"], est["by2"]
            out["b_y"] = Estimate("b_y", 0.5 * (a.value + b.value), 0.5 * math.hypot(a.se, b.se),
                                  "N s/m", a.experiment + " (mean of the two drives)", a.files)
        copy("k_r", "kr", "N m/rad")
    else:
        for name, key, unit, scale in _GARCIA_COPIES:
            copy(name, key, unit, scale)
    return out


def _spec_units(kind: str) -> dict[str, str]:
    """Unit of every parameter of a machine kind, in the machine file's order."""
    from mpc_gantry.machine.parameters import parameter_units

    return parameter_units(kind)


def machine_document(base: Machine, native: dict[str, Estimate], name: str) -> dict[str, Any]:
    """The identified machine as a document of the machine-file schema.

    Parameters
    ----------
    base : Machine
        Supplies every parameter that was not identified (its ``source`` says so).
    native : dict of str to Estimate
        Identified native parameters (:func:`native_estimates`) [SI].
    name : str
        Name of the identified machine.

    Returns
    -------
    dict
        ``name, kind, description, params`` (loadable by ``machine_from_dict``).
    """
    units = _spec_units(base.kind)
    params = {}
    for key, unit in units.items():
        if key in native:
            params[key] = dict(value=float(native[key].value), unit=unit,
                               source=native[key].describe())
        else:
            params[key] = dict(value=float(getattr(base.params, key)), unit=unit,
                               source=f"not identified: from base file "
                               f"{Path(base.source_file).name} ({base.sources.get(key, '')})")
    return dict(name=name, kind=base.kind,
                description=f"identified from measured logs; base file {base.name}",
                params=params)


def _toml_string(s: str) -> str:
    return json.dumps(s, ensure_ascii=False)


def machine_toml_text(document: dict[str, Any]) -> str:
    """The machine document as TOML text (one inline table per parameter).

    Parameters
    ----------
    document : dict
        As :func:`machine_document` returns it.

    Returns
    -------
    str
    """
    lines = ["# Machine file written by `mpc-gantry identify`: every identified number states its",
             "# standard error (1 sigma) and the experiment and log it came from.",
             f"name = {_toml_string(document['name'])}", f"kind = {_toml_string(document['kind'])}",
             f"description = {_toml_string(document.get('description', ''))}", "", "[params]"]
    for k, e in document["params"].items():
        lines.append(f"{k} = {{ value = {e['value']!r}, unit = {_toml_string(e['unit'])}, "
                     f"source = {_toml_string(e['source'])} }}")
    unc = document.get("uncertainty") or {}
    if unc:
        lines += ["", "# Declared uncertainty of the lumped parameters (k standard errors with a "
                  "floor; see", "# docs/identification.md). Force constants are not identifiable "
                  "from current-driven data:", "# add the data sheet's tolerance (kx, ky) by hand.",
                  "[uncertainty]"]
        for k, e in unc.items():
            rng = e["abs"]
            rng_text = repr(rng) if not isinstance(rng, list) else f"[{rng[0]!r}, {rng[1]!r}]"
            lines.append(f"{k} = {{ abs = {rng_text}, unit = {_toml_string(e['unit'])}, "
                         f"source = {_toml_string(e['source'])} }}")
    return "\n".join(lines) + "\n"
