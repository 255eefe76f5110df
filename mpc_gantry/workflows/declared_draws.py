"""Plants drawn inside the declared uncertainty: what the default campaign simulates.

A certificate covers a machine whose lumped parameters lie in the declared box, whose drive
forces are covered by the declared detents and named forces, whose encoder noise stays within the
declared bound and whose delay is the declared one (docs/theory.md §10). A campaign that checks
the certificate must draw its plants from exactly that set (scaled by ``lambda`` to probe the
margin), not from ranges of its own. The plant is built from the machine's *native* parameters
(masses, frictions, force constants of the machine file), while the box is declared on the
*lumped* ones the models use (``Mt``, ``J0``, ``kx``, ...); this module maps one to the other:

* each native parameter is perturbed only if every lumped parameter it moves is declared (found
  numerically, by perturbing it alone; two natives that only together keep an undeclared one,
  like the two drive masses and their difference, are tied to one factor), with a relative
  half-range equal to the narrowest declared range among those it moves;
* a draw whose lumped parameters leave the box (two natives pushing one lumped value the same way)
  is rejected and drawn again, so every accepted plant lies in the box by construction and is
  re-checked by :meth:`mpc_gantry.machine.uncertainty.Uncertainty.violations` when judged.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.machine.plant import DriveForce
from mpc_gantry.machine.uncertainty import UNCERTAIN_PARAMETERS, Uncertainty

__all__ = [
    "MAX_TRIES",
    "declared_factors",
    "declared_forces",
    "forces_to_data",
    "native_dependence",
    "with_factors",
]

#: Draws tried before giving up on a box that the natives cannot reach without leaving it.
MAX_TRIES = 5000

#: Native fields that are geometry, limits or travel, never perturbed.
_FIXED = {"L", "l", "w_N", "d", "L_b", "L_h", "i_x_max", "i_y_max", "encoder", "x_min", "x_max",
          "y_min", "y_max"}


def _lumped(machine: Machine) -> dict[str, float]:
    return {k: float(v) for k, v in dataclasses.asdict(machine.control_params()).items()}


def with_factors(machine: Machine, factors: dict[str, float]) -> Machine:
    """``machine`` with each named native parameter multiplied by its factor (dimensionless)."""
    p = machine.params
    kw = {k: getattr(p, k) * f for k, f in factors.items()}
    return dataclasses.replace(machine, params=dataclasses.replace(p, **kw))


def _moved(machine: Machine, base: dict[str, float], names: tuple[str, ...]) -> set[str]:
    moved = _lumped(with_factors(machine, dict.fromkeys(names, 1.0 + 1e-3)))
    return {k for k in base if not math.isclose(moved[k], base[k], rel_tol=1e-12, abs_tol=0.0)}


def native_dependence(machine: Machine) -> dict[tuple[str, ...], set[str]]:
    """Which lumped parameters each perturbable native parameter (or tied pair) moves.

    A native that alone moves a lumped parameter that is never uncertain (the drive-mass
    difference ``M1 - M2`` of two equal drives) may still be perturbed together with a partner
    by one common factor, which keeps that parameter; such pairs are returned as one key.

    Parameters
    ----------
    machine : Machine
        The nominal machine.

    Returns
    -------
    dict of tuple of str to set of str
        Native names (one, or a tied pair) -> the lumped names (of ``UNCERTAIN_PARAMETERS``)
        they change; natives that change anything else (a limit, a geometry term) or nothing
        are left out.
    """
    base = _lumped(machine)
    allowed = set(UNCERTAIN_PARAMETERS)
    out: dict[tuple[str, ...], set[str]] = {}
    rejected: list[str] = []
    for f in dataclasses.fields(machine.params):
        name = f.name
        value = getattr(machine.params, name)
        if name in _FIXED or not isinstance(value, float) or value == 0.0:
            continue
        changed = _moved(machine, base, (name,))
        if changed and changed <= allowed:
            out[(name,)] = changed
        elif changed:
            rejected.append(name)
    used: set[str] = set()
    for i, a in enumerate(rejected):
        for b in rejected[i + 1:]:
            if a in used or b in used:
                continue
            changed = _moved(machine, base, (a, b))
            if changed and changed <= allowed:
                out[(a, b)] = changed
                used |= {a, b}
    return out


def declared_factors(machine: Machine, unc: Uncertainty, rng: np.random.Generator,
                     max_tries: int = MAX_TRIES) -> dict[str, float]:
    """Native-parameter factors of one plant whose lumped parameters lie in ``unc``'s box.

    Parameters
    ----------
    machine : Machine
        The nominal machine (the one the sets were computed for).
    unc : Uncertainty
        The box to draw from (the declared one, possibly scaled).
    rng : numpy.random.Generator
        The run's generator.
    max_tries : int
        Rejections allowed before the box is declared unreachable.

    Returns
    -------
    dict of str to float
        Native name -> multiplicative factor (dimensionless); empty when nothing is declared.

    Raises
    ------
    InputError
        When no draw inside the box was found in ``max_tries`` tries.
    """
    nominal = _lumped(machine)
    box = unc.box(nominal)
    if not box:
        return {}
    half: dict[tuple[str, ...], float] = {}
    for natives, moved in native_dependence(machine).items():
        if not moved <= set(box):
            continue  # it would move an undeclared (exact) parameter
        rel = min(min(nominal[k] - lo, hi - nominal[k]) / abs(nominal[k])
                  if nominal[k] != 0 else 0.0 for k, (lo, hi) in box.items() if k in moved)
        if rel > 0:
            half[natives] = rel
    if not half:
        return {}
    for _ in range(max_tries):
        factors: dict[str, float] = {}
        for natives, r in half.items():
            factors.update(dict.fromkeys(natives, float(rng.uniform(1.0 - r, 1.0 + r))))
        drawn = _lumped(with_factors(machine, factors))
        if not unc.violations(drawn, nominal):
            return factors
    raise InputError("campaign.variation", "declared box",
                     f"a box the native parameters can reach ({max_tries} draws all left it)")


def declared_forces(unc: Uncertainty, rng: np.random.Generator) -> tuple[DriveForce, ...]:
    """Drive forces of one plant inside the declared detents and named forces.

    Each declared detent acts with an amplitude drawn from ``[0, declared]`` and a random phase;
    each named force is a constant force drawn from ``[-declared, declared]`` on its drive.

    Parameters
    ----------
    unc : Uncertainty
        The declaration to draw from (possibly scaled).
    rng : numpy.random.Generator
        The run's generator.

    Returns
    -------
    tuple of DriveForce
    """
    out: list[DriveForce] = []
    for d in unc.detents:
        out.append(DriveForce(drive=d.drive, amplitude=float(rng.uniform(0.0, d.amplitude)),
                              pitch=d.pitch, phase=float(rng.uniform(0.0, 2.0 * math.pi))))
    for f in unc.forces:
        out.append(DriveForce(drive=f.drive, amplitude=float(rng.uniform(-f.amplitude,
                                                                         f.amplitude))))
    return tuple(out)


def forces_to_data(forces: tuple[DriveForce, ...]) -> list[dict[str, Any]]:
    """Plain data of drive forces (for a run's JSON spec)."""
    return [dataclasses.asdict(f) for f in forces]
