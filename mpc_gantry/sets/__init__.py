"""The set layer: the verified invariant-set pair of a scenario and its certificate bank.

The modules, in the order a set pair is made:

* :mod:`~mpc_gantry.sets.problems` — the per-axis set problems assembled from the models and the
  error budget (input limits, the residual set ``W``, the known-input box, the contract between
  the axes, the state constraints ``S`` and the reference domain ``C``), and the design key that
  hashes everything they depend on;
* :mod:`~mpc_gantry.sets.delayed` — the same problems with the declared computation delay (a
  whole sample or a fraction of one) as states, and a scenario's problems with it;
* :mod:`~mpc_gantry.sets.envelope` — the operating envelope and the force budget over it, with the
  fixed point of the rebuilt speeds' errors (and, with delay, of the predicted head force);
* :mod:`~mpc_gantry.sets.consistency` — the fixed-point check between the sets and their budget,
  and the budget over the sets' own extents that a budget round uses;
* :mod:`~mpc_gantry.sets.compute` — computation with :mod:`invariant_sets`, independent
  verification of every model, and the certified bounds (:func:`compute_pair` returns a
  :class:`SetPair`);
* :mod:`~mpc_gantry.sets.cache` — the certificate bank on disk: :func:`save_pair`,
  :func:`load_pair` (refuses corrupted and stale banks) and :func:`get_pair` (the cache).

The names below are the ones the other layers use; the modules hold the rest.
"""

from .cache import (
    PRODUCER,
    REBUILD_COMMAND,
    default_cache_dir,
    get_scenario_pair,
    load_pair,
    save_pair,
)
from .compute import AxisSet, SetPair, compute_axis, compute_pair
from .consistency import Consistency
from .machine_cache import get_pair
from .problems import AxisProblem, design_key

__all__ = [
    "PRODUCER",
    "REBUILD_COMMAND",
    "AxisProblem",
    "AxisSet",
    "Consistency",
    "SetPair",
    "compute_axis",
    "compute_pair",
    "default_cache_dir",
    "design_key",
    "get_pair",
    "get_scenario_pair",
    "load_pair",
    "save_pair",
]
