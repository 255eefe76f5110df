"""Motion: tool paths, feed limits and the sampled reference; the layer above ``models``.

:mod:`~mpc_gantry.motion.paths` holds the geometry (a :class:`~mpc_gantry.motion.paths.ToolPath`
of lines and arcs, the exact contour error); :mod:`~mpc_gantry.motion.limits` the per-axis box,
jerk and feed limits (:class:`~mpc_gantry.motion.limits.FeedLimits`);
:mod:`~mpc_gantry.motion.timing` the time parameterisation (time-optimal phase-plane profile,
jerk-limited S-curves, the discrete-time ZOH design); :mod:`~mpc_gantry.motion.reference` the
sampled :class:`~mpc_gantry.motion.reference.Trajectory` built from the reference model and that
model's control-invariant set (docs/theory.md §2). Part programs (G-code, DXF drawings) become
tool paths in their own modules of this package.

May import: the foundation (``errors``, ``fileio``, ``validation``), ``mpc_gantry.machine`` and
``mpc_gantry.models``; nothing of sets, control, workflows, commissioning, reports or cli. Import
names from their modules; this package re-exports nothing.
"""

__all__: list[str] = []
