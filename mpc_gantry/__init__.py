"""Certified contour tolerance for dual-drive gantries.

Models (high-fidelity and switched LTI), reference trajectories, disturbance sets, bounded-error
MPC on OSQP, closed-loop simulation and certification reports. The generic set machinery lives in
the sibling package :mod:`invariant_sets`, which knows nothing about this one.

The names below are the curated public API, re-exported lazily (``import mpc_gantry`` loads no
solver): scripts use ``mpc_gantry.certify(...)`` instead of deep imports. The layers and what each
module holds are in ``docs/architecture.md``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Public name -> module that defines it.
_EXPORTS: dict[str, str] = {
    # errors
    "InputError": "mpc_gantry.errors",
    "NotCertifiableError": "mpc_gantry.errors",
    "CacheError": "mpc_gantry.errors",
    # machine and plant
    "Machine": "mpc_gantry.machine.parameters",
    "ControlParams": "mpc_gantry.machine.parameters",
    "load_machine": "mpc_gantry.machine.parameters",
    "GantryPlant": "mpc_gantry.machine.plant",
    "PlantOptions": "mpc_gantry.machine.plant",
    "Uncertainty": "mpc_gantry.machine.uncertainty",
    "parse_uncertainty": "mpc_gantry.machine.uncertainty",
    # models and the disturbance budget
    "AxisModel": "mpc_gantry.models.lti",
    "SwitchedBank": "mpc_gantry.models.lti",
    "residual_set": "mpc_gantry.models.disturbance",
    "force_budget": "mpc_gantry.models.force_budget",
    # motion
    "ToolPath": "mpc_gantry.motion.paths",
    "Line": "mpc_gantry.motion.paths",
    "Arc": "mpc_gantry.motion.paths",
    "FeedLimits": "mpc_gantry.motion.limits",
    "Trajectory": "mpc_gantry.motion.reference",
    "time_parameterise": "mpc_gantry.motion.reference",
    # sets
    "SetPair": "mpc_gantry.sets.compute",
    "compute_pair": "mpc_gantry.sets.compute",
    "get_pair": "mpc_gantry.sets.machine_cache",
    "save_pair": "mpc_gantry.sets.cache",
    "load_pair": "mpc_gantry.sets.cache",
    # control
    "Feedback": "mpc_gantry.control.interface",
    "Controller": "mpc_gantry.control.interface",
    "AxisMPC": "mpc_gantry.control.mpc",
    "MPCSettings": "mpc_gantry.control.settings",
    "OSQPSettings": "mpc_gantry.control.settings",
    "SafetyFilter": "mpc_gantry.control.safety",
    "BoundedErrorMPC": "mpc_gantry.control.controller",
    "IndependentAxisControl": "mpc_gantry.control.baselines",
    "DecouplingControl": "mpc_gantry.control.baselines",
    # workflows
    "Scenario": "mpc_gantry.workflows.scenario",
    "load_scenario": "mpc_gantry.workflows.scenario",
    "build_plant": "mpc_gantry.workflows.runs",
    "build_trajectory": "mpc_gantry.workflows.runs",
    "make_controller": "mpc_gantry.workflows.runs",
    "simulate": "mpc_gantry.workflows.simulation",
    "SimulationResult": "mpc_gantry.workflows.simulation",
    "certify": "mpc_gantry.workflows.certification",
    "Certification": "mpc_gantry.workflows.certification",
    "smallest_tolerance": "mpc_gantry.workflows.certification",
    "robustness_margin": "mpc_gantry.workflows.margin",
    "run_campaign": "mpc_gantry.workflows.campaign",
    "CampaignSettings": "mpc_gantry.workflows.campaign",
    # commissioning
    "identify": "mpc_gantry.commissioning.identification",
    # reports
    "write_report": "mpc_gantry.reports.certification",
}

__all__ = ["__version__", *sorted(_EXPORTS)]


def __getattr__(name: str) -> Any:
    """Import a public name on first use (PEP 562)."""
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'mpc_gantry' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from mpc_gantry.commissioning.identification import identify
    from mpc_gantry.control.baselines import DecouplingControl, IndependentAxisControl
    from mpc_gantry.control.controller import BoundedErrorMPC
    from mpc_gantry.control.interface import Controller, Feedback
    from mpc_gantry.control.mpc import AxisMPC
    from mpc_gantry.control.safety import SafetyFilter
    from mpc_gantry.control.settings import MPCSettings, OSQPSettings
    from mpc_gantry.errors import CacheError, InputError, NotCertifiableError
    from mpc_gantry.machine.parameters import ControlParams, Machine, load_machine
    from mpc_gantry.machine.plant import GantryPlant, PlantOptions
    from mpc_gantry.machine.uncertainty import Uncertainty, parse_uncertainty
    from mpc_gantry.models.disturbance import residual_set
    from mpc_gantry.models.force_budget import force_budget
    from mpc_gantry.models.lti import AxisModel, SwitchedBank
    from mpc_gantry.motion.limits import FeedLimits
    from mpc_gantry.motion.paths import Arc, Line, ToolPath
    from mpc_gantry.motion.reference import Trajectory, time_parameterise
    from mpc_gantry.reports.certification import write_report
    from mpc_gantry.sets.cache import load_pair, save_pair
    from mpc_gantry.sets.compute import SetPair, compute_pair
    from mpc_gantry.sets.machine_cache import get_pair
    from mpc_gantry.workflows.campaign import CampaignSettings, run_campaign
    from mpc_gantry.workflows.certification import Certification, certify, smallest_tolerance
    from mpc_gantry.workflows.margin import robustness_margin
    from mpc_gantry.workflows.runs import build_plant, build_trajectory, make_controller
    from mpc_gantry.workflows.scenario import Scenario, load_scenario
    from mpc_gantry.workflows.simulation import SimulationResult, simulate
