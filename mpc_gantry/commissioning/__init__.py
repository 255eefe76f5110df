"""Commissioning: identify a machine's parameters from its own measured runs.

Modules, in the order the data flows through them:

``experiments``
    The identification programs (chirp, beam and head motion, rotation holds and cycles) and
    their simulation on the high-fidelity plant.
``logs``
    Measured logs: reading, validating and writing them (CSV, ``.npz``).
``estimates``
    What every fit shares: :class:`~.estimates.IdentifySettings`, the identified number
    :class:`~.estimates.Estimate`, the refusal of saturated logs.
``regressions``
    The time-domain fits: friction, masses, inertia, joint stiffness.
``frequency``
    The chirp's measured response and its fit to the linearised 3-DOF model.
``machine_file``
    From lumped estimates to the machine kind's native parameters and the TOML text.
``identification``
    :func:`~.identification.identify`, which runs every step the logs allow and returns an
    :class:`~.identification.IdentificationResult`; its fit report is in
    :mod:`mpc_gantry.reports.identification`, its subcommands in :mod:`mpc_gantry.cli`.
"""

__all__: list[str] = []
