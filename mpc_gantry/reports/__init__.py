"""Reports: what a run leaves behind for a person (HTML) and for a script (JSON).

- :mod:`~mpc_gantry.reports.certification` — the certificate of one cut (``report.html`` and
  ``summary.json``), with its plots in :mod:`~mpc_gantry.reports.certification_plots`;
- :mod:`~mpc_gantry.reports.campaign` — the Monte-Carlo robustness campaign;
- :mod:`~mpc_gantry.reports.identification` — the fit report of the commissioning identification;
- :mod:`~mpc_gantry.reports.html`, :mod:`~mpc_gantry.reports.plots` and
  :mod:`~mpc_gantry.reports.outdir` — what the three share: escaping, tables and the page shell;
  figures and their embedding; the check of an output directory before it is replaced.

Reports only render: every number they show was computed by the layers below.
"""

__all__: list[str] = []
