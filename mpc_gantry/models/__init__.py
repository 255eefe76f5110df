"""Control-oriented models and the disturbance budget: the layer above ``machine``.

:mod:`~mpc_gantry.models.lti` linearises the machine into per-axis LTI models in reduced error
coordinates, discretised by exact ZOH, with one beam model per head-position segment
(docs/theory.md §1); :mod:`~mpc_gantry.models.disturbance` turns a bounded continuous force into
the exact intra-sample residual set W (§5); :mod:`~mpc_gantry.models.force_budget` bounds what the
models leave out as such a force; :mod:`~mpc_gantry.models.budget` splits the contour tolerance
into per-axis set constraints and turns computed sets back into certified bounds (§4).

May import: the foundation (``errors``, ``fileio``, ``validation``) and ``mpc_gantry.machine``;
nothing of motion, sets, control, workflows, commissioning, reports or cli. Import names from
their modules; this package re-exports nothing.
"""

__all__: list[str] = []
