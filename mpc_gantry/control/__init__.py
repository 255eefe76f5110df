"""Control: the per-axis bounded-error MPC, its exact safety filter, and the industrial baselines.

:mod:`~mpc_gantry.control.settings` holds the MPC and OSQP settings (they validate themselves);
:mod:`~mpc_gantry.control.qp` assembles the sparse or condensed QP; :mod:`~mpc_gantry.control.mpc`
runs it on OSQP every step (:class:`~mpc_gantry.control.mpc.AxisMPC`); the solver's input then
passes the exact step-1 check of :mod:`~mpc_gantry.control.safety`, built on the closed-form
geometry of :mod:`~mpc_gantry.control.geometry` (docs/theory.md §8).
:mod:`~mpc_gantry.control.controller` runs one MPC per axis on a verified set pair;
:mod:`~mpc_gantry.control.baselines` has the independent-axis and decoupling controllers;
:mod:`~mpc_gantry.control.interface` says what every controller reads and provides.
:mod:`~mpc_gantry.control.qp_comparison` solves the same QP with Clarabel and cvxpy, for tests and
benchmarks only.

May import: the foundation (``errors``, ``fileio``, ``validation``), ``machine``, ``models``,
``motion`` and ``sets``; nothing of workflows, commissioning, reports or cli. Import names from
their modules; this package re-exports nothing.
"""

__all__: list[str] = []
