"""JSON schemas of the files the toolbox writes, shipped as package data.

``summary.schema.json`` (draft 2020-12) describes the ``summary.json`` of a certification
(docs/theory.md §9); :func:`mpc_gantry.reports.certification.load_schema` reads it and
:func:`mpc_gantry.reports.certification.validate_summary` checks a summary against it.
"""

__all__: list[str] = []
