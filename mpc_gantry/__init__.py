"""Certified contour tolerance for dual-drive gantries.

Models (high-fidelity and switched LTI), reference trajectories, disturbance sets, bounded-error
MPC on OSQP, closed-loop simulation and certification reports. The generic set machinery lives in
the sibling package :mod:`invariant_sets`, which knows nothing about gantries.
"""

__version__ = "0.1.0"
