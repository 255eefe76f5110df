"""The identification fit report: ``fit_report.html``, ``fit.json`` and ``machine.toml``.

Same conventions as the certification report (:mod:`mpc_gantry.reports.certification`):
self-contained HTML (inline CSS, base64 PNG plots), JSON without non-finite numbers, all files
written into a temporary directory beside ``out_dir`` and moved into place together
(:func:`mpc_gantry.fileio.replace_dir_atomic`). Plots: measured vs fitted Bode magnitude and phase
of every chirp (Yuan Figs. 2-3) with the fitted anti-resonance marked, the friction curves of the
motion runs (force at constant speed vs speed), the regression residuals, and the validation on
held-out logs (measured vs predicted forces, as Garcia Fig. 3).

Public API: :data:`FIT_FILES`, :func:`make_fit_plots`, :func:`render_fit_html`,
:func:`write_fit_report`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mpc_gantry.fileio import jsonable, replace_dir_atomic
from mpc_gantry.reports.html import escape, page, table
from mpc_gantry.reports.outdir import check_out_dir
from mpc_gantry.reports.plots import Plot, figure_html, figure_png, new_figure

if TYPE_CHECKING:
    from mpc_gantry.commissioning.frequency import ChirpData
    from mpc_gantry.commissioning.identification import IdentificationResult
    from mpc_gantry.commissioning.regressions import RegressionFit

__all__ = ["FIT_FILES", "make_fit_plots", "render_fit_html", "write_fit_report"]

#: The files of a fit report directory (nothing else may be in it: it is replaced as a whole).
FIT_FILES = ("fit_report.html", "fit.json", "machine.toml")

_CSS = ("body{font-family:sans-serif;max-width:60em;margin:auto}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 6px}td.num{text-align:right}"
        "img{max-width:100%}")


def _plot_bode(res: IdentificationResult, dd: ChirpData) -> Plot:
    from mpc_gantry.commissioning.frequency import (
        anti_resonance,
        discrete_position_frf,
        head_gains,
    )

    f = dd.freqs_hz
    w = 2j * np.pi * f
    G = discrete_position_frf(res.lumped, dd.log.x_bar_m, dd.drive, f, dd.log.Ts,
                               *head_gains(dd.log))
    fig = new_figure(7.5, 5.0)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.semilogx(f, 20 * np.log10(np.abs(w * dd.frf_pos)), ".", ms=2, label="measured (H1)")
    ax1.semilogx(f, 20 * np.log10(np.abs(w * G)), "-", label="fitted full model (ZOH)")
    ar, res_hz = anti_resonance(res.lumped, dd.log.x_bar_m, dd.drive)
    for ax in (ax1, ax2):
        ax.axvline(ar, ls=":", c="k")
    ax1.text(ar, ax1.get_ylim()[0], f" anti-resonance {ar:.2f} Hz", va="bottom")
    ax1.set_ylabel("|velocity / input| [dB]")
    ax1.legend(loc="upper right")
    ax2.semilogx(f, np.degrees(np.angle(w * dd.frf_pos)), ".", ms=2)
    ax2.semilogx(f, np.degrees(np.angle(w * G)), "-")
    ax2.set_ylabel("phase [deg]")
    ax2.set_xlabel("frequency [Hz]")
    title = f"Chirp, drive {dd.drive}, x_bar_m = {dd.log.x_bar_m:g} m"
    cap = (f"Drive {dd.drive} input to drive {dd.drive} velocity, measured (H1 estimate of the "
           f"position response times j omega) and fitted; excited band {dd.band_hz[0]:.3g}-"
           f"{dd.band_hz[1]:.3g} Hz; anti-resonance of the identified model with the head free "
           f"(as GantryPlant.frequency_response) {ar:.3f} Hz (dotted), resonance {res_hz:.3f} Hz"
           + ("; the measured response has the head servo-held (modelled in the fit)"
              if head_gains(dd.log)[0] > 0 else "")
           + f". File {Path(dd.log.source).name}.")
    return Plot(f"bode-{dd.drive}-{dd.log.x_bar_m:g}", title, cap, figure_png(fig))


def _plot_friction(fit: RegressionFit, i: int) -> Plot:
    fig = new_figure()
    ax = fig.subplots()
    coefs = ", ".join(f"{k} = {c:.4g} +- {fit.se[k]:.2g}" for k, c in fit.coef.items())
    if fit.friction is not None and fit.steady is not None and fit.steady.any():
        st = fit.steady
        v = fit.velocity[st]
        ax.plot(v, fit.measured[st], ".", ms=1, alpha=0.4, label="measured at constant speed")
        order = np.argsort(fit.velocity)
        ax.plot(fit.velocity[order], fit.friction[order], "-", c="C1",
                label="fitted friction b v + f_c sgn(v)")
        ax.set_xlabel("velocity [m/s]")
        ax.set_ylabel("force [N]")
        title, kind = f"Friction curve: {fit.name}", "friction"
        cap = (f"{fit.experiment}: force on the constant-velocity samples (acceleration below 5 % "
               f"of its peak) against speed, and the identified friction law; {coefs}")
    else:
        ax.plot(fit.fitted, fit.measured, ".", ms=2, alpha=0.5)
        lim = [float(np.min(fit.fitted)), float(np.max(fit.fitted))]
        ax.plot(lim, lim, "k-", lw=0.8)
        ax.set_xlabel("fitted [N or N m]")
        ax.set_ylabel("measured [N or N m]")
        title, kind = f"Fit: {fit.name}", "fit"
        cap = f"{fit.experiment}: measured against fitted left-hand side; {coefs}"
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    return Plot(f"{kind}-{i}-{fit.experiment}", title, cap, figure_png(fig))


def _plot_residuals(fit: RegressionFit, i: int) -> Plot:
    fig = new_figure(7.5, 2.8)
    ax = fig.subplots()
    ax.plot(fit.t, fit.measured - fit.fitted, ".", ms=1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("residual [N or N m]")
    return Plot(f"residual-{i}-{fit.experiment}",
                f"Residuals: {fit.name}", f"RMS {fit.rms:.3g}", figure_png(fig))


def _plot_validation(v: dict[str, Any]) -> Plot:
    fig = new_figure(7.5, 4.5)
    axes = fig.subplots(3, 1, sharex=True)
    for j, (ax, name) in enumerate(zip(axes, ("F_x", "F_1", "F_2"), strict=True)):
        ax.plot(v["t"], v["measured"][:, j], lw=0.8, label="measured")
        ax.plot(v["t"], v["predicted"][:, j], lw=0.8, ls="--", label="identified model")
        ax.set_ylabel(f"{name} [N]")
    axes[0].legend()
    axes[-1].set_xlabel("time [s]")
    nr = ", ".join(f"{k}: {x:.3g}" for k, x in v["nrmse"].items() if x is not None)
    return Plot(f"validation-{Path(v['file']).name}", f"Validation on {Path(v['file']).name}",
                f"Held-out {v['experiment']} log: measured forces vs the identified model's "
                f"inverse dynamics along the measured motion; normalised RMS error {nr}.",
                figure_png(fig))


def make_fit_plots(res: IdentificationResult) -> list[Plot]:
    """All plots of the fit report: Bode plots of the chirps, friction curve (or fit) and
    residuals of every regression, the validation on held-out logs.

    Parameters
    ----------
    res : IdentificationResult
        The outcome of :func:`mpc_gantry.commissioning.identification.identify`.

    Returns
    -------
    list of Plot
    """
    plots = [_plot_bode(res, dd) for dd in res.chirps]
    for i, fit in enumerate(res.regressions):
        plots.append(_plot_friction(fit, i))
        plots.append(_plot_residuals(fit, i))
    plots += [_plot_validation(v) for v in res.validation if "nrmse" in v]
    return plots


def _estimate_rows(estimates: dict[str, Any]) -> list[list[str]]:
    return [[escape(k), f"{e['value']:.6g}", f"{e['se']:.2g}", escape(e["unit"]),
             escape(e["experiment"])] for k, e in estimates.items()]


def render_fit_html(res: IdentificationResult, summary: dict[str, Any], plots: list[Plot]) -> str:
    """The fit report as one self-contained HTML document.

    Parameters
    ----------
    res : IdentificationResult
        The outcome of :func:`mpc_gantry.commissioning.identification.identify` (everything the
        page shows is in ``summary`` and ``plots``).
    summary : dict
        ``res.summary()`` as plain JSON data (:func:`mpc_gantry.fileio.jsonable`).
    plots : list of Plot
        From :func:`make_fit_plots`.

    Returns
    -------
    str
    """
    rows = _estimate_rows(summary["lumped"])
    nat = _estimate_rows(summary["native"])
    ar = [[f"{a['x_bar_m']:g}", str(a["drive"]), f"{a['fitted']:.3f}",
           f"{a['band_hz'][0]:.3g}-{a['band_hz'][1]:.3g}"] for a in summary["anti_resonance_hz"]]
    val = [[escape(Path(v["file"]).name), escape(v["experiment"]),
            escape(", ".join(f"{k} {x:.3g}" for k, x in v.get("nrmse", {}).items()
                         if x is not None)
               or f"median |log error| {v.get('median_abs_log_error', float('nan')):.3g}")]
           for v in summary["validation"]]
    figs = [figure_html(p) for p in plots]
    warn = "".join(f"<li>{escape(w)}</li>" for w in summary["warnings"]) or "<li>none</li>"
    body = (
        f"<h1>Identification of {escape(summary['base_machine'])} ({escape(summary['kind'])})</h1>"
        "<p>Standard errors are 1 sigma, statistical only (corrected for the filter's correlation);"
        " they do not cover model-structure errors. See <code>docs/identification.md</code>.</p>"
        "<h2>Lumped parameters (what the controller uses)</h2>"
        + table(["parameter", "value", "std. error", "unit", "experiment"], rows, (1, 2))
        + "<h2>Machine-file parameters</h2>"
        + table(["parameter", "value", "std. error", "unit", "experiment"], nat, (1, 2))
        + "<h2>Anti-resonance of the identified model</h2>"
        + table(["x_bar_m [m]", "drive", "anti-resonance [Hz]", "excited band [Hz]"], ar, (2,))
        + "<h2>Validation on held-out logs</h2>"
        + (table(["file", "experiment", "error"], val) if val else "<p>none given</p>")
        + f"<h2>Warnings</h2><ul>{warn}</ul><h2>Plots</h2>" + "".join(figs)
    )
    return page("Identification", body, _CSS)


def write_fit_report(res: IdentificationResult,
                     out_dir: str | os.PathLike[str]) -> tuple[Path, Path, Path]:
    """Write ``fit_report.html``, ``fit.json`` and ``machine.toml`` into ``out_dir`` atomically.

    Parameters
    ----------
    res : IdentificationResult
        The outcome of :func:`mpc_gantry.commissioning.identification.identify`.
    out_dir : path-like
        Created if missing; if it exists it may hold only a previous fit report's files.

    Returns
    -------
    html_path, json_path, toml_path : Path

    Raises
    ------
    InputError
        ``out_dir`` is a file or holds other files; or the identified machine file does not load.
    """
    import tomllib

    from mpc_gantry.commissioning.machine_file import machine_toml_text
    from mpc_gantry.machine.parameters import machine_from_dict

    out = Path(out_dir).absolute()
    check_out_dir(out, FIT_FILES, "fit report")
    summary = jsonable(res.summary())
    for v in summary["validation"]:  # the time series go into the plots, not the JSON
        for k in ("t", "measured", "predicted"):
            v.pop(k, None)
    text_json = json.dumps(summary, indent=2, allow_nan=False) + "\n"
    text_toml = machine_toml_text(res.document)
    machine_from_dict(tomllib.loads(text_toml), source=str(out / "machine.toml"))
    text_html = render_fit_html(res, summary, make_fit_plots(res))
    replace_dir_atomic(out, {
        "fit.json": text_json.encode("utf-8"),
        "fit_report.html": text_html.encode("utf-8"),
        "machine.toml": text_toml.encode("utf-8"),
    })
    return out / "fit_report.html", out / "fit.json", out / "machine.toml"
