"""Machine and plant: the layer right above the foundation (``errors``, ``fileio``, ``validation``).

What a machine *is*: its parameter file (:mod:`~mpc_gantry.machine.parameters`: units, plausible
ranges, sources, the lumped :class:`~mpc_gantry.machine.parameters.ControlParams` in Yuan's
coordinates), its declared uncertainty (:mod:`~mpc_gantry.machine.uncertainty`), and the
high-fidelity nonlinear plant the closed loop runs against (:mod:`~mpc_gantry.machine.plant`),
whose equations are derived symbolically in :mod:`~mpc_gantry.machine.derivation` and compiled
into :mod:`~mpc_gantry.machine.generated` (generated code, never edited by hand).

May import: the standard library, numpy/scipy/sympy, ``mpc_gantry.errors``, ``mpc_gantry.fileio``
and ``mpc_gantry.validation``; nothing of the layers above (models, motion, sets, control,
workflows, commissioning, reports, cli). Import names from their modules; this package re-exports
nothing.
"""

__all__: list[str] = []
