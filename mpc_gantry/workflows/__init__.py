"""The workflows: a scenario file, the run builder, the closed loop, a certificate, a campaign.

Import from the modules (``mpc_gantry.workflows.certification`` ...); the package itself exports
nothing, so that importing one workflow does not load the others.
"""

__all__: list[str] = []
