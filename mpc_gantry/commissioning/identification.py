"""Commissioning: identify a machine's parameters from its own measured logs.

Input: measured logs (CSV or ``.npz``, see :func:`~mpc_gantry.commissioning.logs.load_log`) of
the runs that :mod:`mpc_gantry.commissioning.experiments` generates, and a *base* machine file
(the builder's nominal file: it supplies the geometry ``L, d, w_N, L_b, L_h``, the force
constants from the data sheet, limits, encoder and travel, and the starting point of the chirp
fit). Output: an :class:`IdentificationResult` whose machine document has the schema of the
shipped machine files, and in which every identified number carries, in its ``source``, its
standard error and the experiment (and file) it came from. :func:`write_machine_toml` writes it;
the fit report is :func:`mpc_gantry.reports.identification.write_fit_report` on the result.

The steps, in the order :func:`identify` runs them (each uses the estimates of the ones before):

=================== ======================================== =====================================
run                 gives                                    module
=================== ======================================== =====================================
``head_motion``     ``Me, bx, coulomb_x``                    :mod:`.regressions` (``fit_head``)
``beam_motion``     ``Mt, by1, by2, coulomb_y1, y2, Md``     :mod:`.regressions` (``fit_beam``)
``rotation_hold``   ``kr``                                   :mod:`.regressions`
``rotation_motion`` ``J0, c_theta`` (and ``kr``)             :mod:`.regressions`
``chirp``           ``J0, kr, c_theta`` (``Mt, by`` if no    :mod:`.frequency` (``fit_chirp``)
                    beam run)
=================== ======================================== =====================================

then the lumped estimates are split into the machine kind's native parameters
(:mod:`.machine_file`). Bad data is refused with :class:`~mpc_gantry.errors.InputError` saying
what is wrong and what to record instead: missing channels, non-uniform or too short logs,
saturated inputs, too few plateau speeds or hold angles, a chirp whose band misses the
anti-resonance, key parameters the runs do not determine to 5 %, non-physical values.
``docs/identification.md`` has the equations and the measured round-trip accuracy.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mpc_gantry.commissioning.estimates import Estimate, IdentifySettings
from mpc_gantry.commissioning.frequency import (
    ChirpData,
    anti_resonance,
    chirp_data,
    discrete_position_frf,
    fit_chirp,
    head_gains,
    linear_model,
)
from mpc_gantry.commissioning.logs import MeasuredLog
from mpc_gantry.commissioning.machine_file import (
    machine_document,
    machine_toml_text,
    native_estimates,
)
from mpc_gantry.commissioning.regressions import (
    MotionSamples,
    RegressionFit,
    fit_beam,
    fit_head,
    fit_rotation_hold,
    fit_rotation_motion,
    motion_samples,
)
from mpc_gantry.errors import InputError
from mpc_gantry.fileio import write_atomic
from mpc_gantry.machine.parameters import ControlParams, Machine, machine_from_dict
from mpc_gantry.machine.uncertainty import FRICTION_PARAMETERS

__all__ = ["IdentificationResult", "identify", "uncertainty_table", "write_machine_toml"]

#: the lumped parameters of the identified model (ControlParams names), in report order
_LUMPED = ("Me", "Mt", "Md", "J0", "bx", "by1", "by2", "c_theta", "kr", "coulomb_x", "coulomb_y1",
           "coulomb_y2")

#: what to record when a key parameter is not determined to 5 %
_ADVICE = {"Me": "head_motion runs with longer constant-acceleration ramps",
           "Mt": "beam_motion runs with longer constant-acceleration ramps",
           "J0": "chirps through the anti-resonance (or rotation_motion with larger angular "
                 "accelerations)",
           "kr": "rotation_hold over a wider angle range, or chirps through the resonance"}


@dataclass
class IdentificationResult:
    """Everything the identification produced.

    Attributes
    ----------
    base : Machine
        The base machine file.
    estimates : dict of str to Estimate
        Lumped estimates (``ControlParams`` names) [SI].
    native : dict of str to Estimate
        Native parameters of the machine kind derived from them [SI].
    document : dict
        The machine TOML document (loadable by ``machine_from_dict``).
    regressions : list of RegressionFit
        The time-domain fits.
    chirps : list of ChirpData
        The measured chirp responses.
    lumped : dict of str to float
        The full lumped parameter set of the identified model [SI].
    warnings : list of str
        Cross-checks that disagree and what the machine schema cannot hold.
    validation : list of dict
        Held-out logs: measured vs predicted forces [N] (motion runs) or the median absolute log
        error of the response (chirps).
    """

    base: Machine
    estimates: dict[str, Estimate]
    native: dict[str, Estimate]
    document: dict[str, Any]
    regressions: list[RegressionFit]
    chirps: list[ChirpData]
    lumped: dict[str, float]
    warnings: list[str]
    validation: list[dict[str, Any]] = field(default_factory=list)

    def machine(self) -> Machine:
        """The identified machine."""
        return machine_from_dict(self.document, source="<identified>")

    def summary(self) -> dict[str, Any]:
        """JSON-able summary: every estimate with its standard error and experiment."""
        def e(x: Estimate) -> dict[str, Any]:
            return dict(value=x.value, se=x.se, unit=x.unit, experiment=x.experiment,
                        files=list(x.files))

        return {
            "schema_version": 1,
            "base_machine": self.base.name,
            "kind": self.base.kind,
            "lumped": {k: e(v) for k, v in self.estimates.items()},
            "native": {k: e(v) for k, v in self.native.items()},
            "anti_resonance_hz": [
                dict(x_bar_m=dd.log.x_bar_m, drive=dd.drive,
                     fitted=anti_resonance(self.lumped, dd.log.x_bar_m, dd.drive)[0],
                     band_hz=list(dd.band_hz), file=dd.log.source)
                for dd in self.chirps],
            "regressions": [dict(name=r.name, experiment=r.experiment, rms=r.rms, coef=r.coef,
                                 se=r.se) for r in self.regressions],
            "validation": self.validation,
            "warnings": list(self.warnings),
        }


def write_machine_toml(result: IdentificationResult, path: str | os.PathLike[str]) -> Path:
    """Write the identified machine file atomically, after checking it loads.

    Parameters
    ----------
    result : IdentificationResult
        What :func:`identify` returned.
    path : path-like
        Output ``.toml`` file.

    Returns
    -------
    Path
    """
    text = machine_toml_text(result.document)
    machine_from_dict(tomllib.loads(text), source=str(path))  # refuse to write an unloadable file
    return write_atomic(Path(path), text)


def _logs_of(logs: list[MeasuredLog], kind: str) -> list[MeasuredLog]:
    return [lg for lg in logs if lg.experiment == kind]


def _value(est: dict[str, Estimate], cp: ControlParams, k: str) -> float:
    """The identified value of lumped parameter ``k``, else the base file's [SI]."""
    return est[k].value if k in est else float(getattr(cp, k))


def _fit_time_domain(logs: list[MeasuredLog], kinds: set[str], cp: ControlParams,
                     s: IdentifySettings) -> tuple[dict[str, Estimate], list[RegressionFit]]:
    """Head, beam, hold and rotation runs, in that order (each uses the estimates before it)."""
    est: dict[str, Estimate] = {}
    regs: list[RegressionFit] = []
    if "head_motion" in kinds:
        e, f = fit_head(_logs_of(logs, "head_motion"), cp, s)
        est.update(e)
        regs.append(f)
    if "beam_motion" in kinds:
        e, fs = fit_beam(_logs_of(logs, "beam_motion"), cp, _value(est, cp, "Me"), s)
        est.update(e)
        regs += fs
    if "rotation_hold" in kinds:
        e, f = fit_rotation_hold(_logs_of(logs, "rotation_hold"), cp, _value(est, cp, "Me"),
                                 _value(est, cp, "Md"), s)
        est.update(e)
        regs.append(f)
    if "rotation_motion" in kinds:
        known = {k: _value(est, cp, k)
                 for k in ("Me", "Md", "by1", "by2", "coulomb_y1", "coulomb_y2")}
        e, f = fit_rotation_motion(_logs_of(logs, "rotation_motion"), cp, known, s)
        regs.append(f)
        if "kr" in est:  # holds measure kr directly; keep them
            e.pop("kr")
        est.update(e)
    return est, regs


def _fit_chirps(logs: list[MeasuredLog], kinds: set[str], cp: ControlParams,
                est: dict[str, Estimate], lumped: dict[str, float],
                s: IdentifySettings) -> tuple[list[ChirpData], list[str]]:
    """The chirp fit; updates ``est`` and ``lumped`` in place, returns the data and warnings.

    The chirp's values replace earlier ones (they are what the anti-resonance depends on); an
    earlier value more than 3 standard errors away is reported.
    """
    warnings: list[str] = []
    known = {k: lumped[k] for k in ("Me", "Md", "bx", "by1", "by2", "Mt")}
    start = dict(J0=lumped["J0"], kr=lumped["kr"], c_theta=lumped["c_theta"],
                 Mt=lumped["Mt"], b_sum=lumped["by1"] + lumped["by2"])
    e, chirps, p = fit_chirp(_logs_of(logs, "chirp"), cp, known, start,
                             fit_translation="beam_motion" not in kinds, s=s)
    for k, x in e.items():
        if k in est:
            old = est[k]
            if abs(old.value - x.value) > 3 * math.hypot(old.se, x.se):
                warnings.append(
                    f"{k}: chirp gives {x.value:.5g} +- {x.se:.2g}, "
                    f"{old.experiment.split(' (')[0]} gives {old.value:.5g} +- "
                    f"{old.se:.2g} {x.unit}; the chirp value is kept")
    est.update(e)
    lumped.update({k: p[k] for k in ("J0", "kr", "c_theta", "Mt", "by1", "by2")})
    if "beam_motion" not in kinds:
        warnings.append("Mt and by come from the chirps alone: the fit band (above ~2.6 Hz) "
                        "barely sees the rigid-body response (in a laser round trip Mt came "
                        "out 3.5 % and by 30 % off); record beam_motion runs for them")
    if "head_motion" not in kinds:
        warnings.append("Me is the base file's value (no head_motion run); the chirp fit "
                        "depends on it through the head coupling M_e x_bar, M_e d")
    return chirps, warnings


def _schema_warnings(base: Machine, est: dict[str, Estimate]) -> list[str]:
    """What the 'yuan' machine schema cannot hold: Coulomb friction and two different b_y."""
    warnings = []
    for k in ("coulomb_x", "coulomb_y1", "coulomb_y2"):
        if base.kind == "yuan" and k in est and abs(est[k].value) > max(3 * est[k].se, 1.0):
            warnings.append(f"{k} = {est[k].value:.3g} +- {est[k].se:.2g} N is significant but the "
                            "'yuan' machine schema has no Coulomb friction: it is not in the file")
    if base.kind == "yuan" and "by1" in est:
        a, b = est["by1"], est["by2"]
        if abs(a.value - b.value) > 3 * math.hypot(a.se, b.se):
            warnings.append(f"by1 = {a.value:.4g}, by2 = {b.value:.4g} N s/m differ, but the 'yuan'"
                            " schema has one b_y: their mean is written")
    return warnings


def _require_determined(est: dict[str, Estimate]) -> None:
    """Refuse a key parameter known to worse than 5 % (1 sigma), or not positive."""
    for k in ("Me", "Mt", "J0", "kr"):
        if k in est and not est[k].se <= 0.05 * abs(est[k].value):
            raise InputError(k, f"{est[k].value:.4g} +- {est[k].se:.2g} {est[k].unit}",
                             f"a value these runs determine to 5 % (1 sigma); record {_ADVICE[k]}",
                             est[k].files[0] if est[k].files else None)
        if k in est and est[k].value <= 0:
            raise InputError(k, est[k].value, "a positive identified value: the logs do not "
                             "determine it (check the channel order and the sign of the currents)",
                             est[k].files[0] if est[k].files else None)


def _predict_forces(p: dict[str, float], m: MotionSamples) -> np.ndarray:
    """Inverse dynamics of the identified linear model plus Coulomb friction along a run [N]."""
    x_bar = m.log.x_bar_m
    M, C, K, B = linear_model(p, x_bar)
    dq = m.q - np.array([x_bar, 0.0, 0.0])
    gen = m.a @ M.T + m.v @ C.T + dq @ K.T
    L = p["L"]
    v1 = m.v[:, 1] - L * m.v[:, 2]
    v2 = m.v[:, 1] + L * m.v[:, 2]
    gen[:, 0] += p["coulomb_x"] * np.sign(m.v[:, 0])
    gen[:, 1] += p["coulomb_y1"] * np.sign(v1) + p["coulomb_y2"] * np.sign(v2)
    gen[:, 2] += L * (-p["coulomb_y1"] * np.sign(v1) + p["coulomb_y2"] * np.sign(v2))
    u = np.linalg.solve(B, gen.T).T
    out: np.ndarray = u * np.array([p["kx"], p["ky"], p["ky"]])
    return out


def _validate(lg: MeasuredLog, cp: ControlParams, lumped: dict[str, float],
              s: IdentifySettings) -> dict[str, Any]:
    """How well the identified model predicts one held-out log."""
    if lg.experiment == "chirp":
        dd = chirp_data(lg, cp, s)
        G = discrete_position_frf(lumped, lg.x_bar_m, dd.drive, dd.freqs_hz, lg.Ts,
                                  *head_gains(lg))
        err = np.abs(np.log(G / dd.frf_pos))
        return dict(file=lg.source, experiment=lg.experiment,
                    median_abs_log_error=float(np.median(err)))
    m = motion_samples([lg], cp, s)[0]
    pred = _predict_forces(lumped, m)
    # compare while moving: at rest the sign of the Coulomb term is undefined (stiction)
    # (on the axis the run moves: the others only carry noise)
    j_ax = int(np.argmax(np.ptp(m.q, axis=0) * np.array([1.0, 1.0, cp.L])))
    vj = np.abs(m.v[:, j_ax])
    moving = vj > 0.1 * vj.max()
    if moving.sum() < 100:
        raise InputError("validate", lg.source, "a held-out motion log with >= 100 samples "
                         "in motion", lg.source)
    err = pred[moving] - m.F[moving]
    ref_rms = np.sqrt(np.mean(m.F[moving] ** 2, axis=0))
    nrmse = {name: (float(np.sqrt(np.mean(err[:, j] ** 2)) / ref_rms[j])
                    if ref_rms[j] > 0.01 * ref_rms.max() else None)
             for j, name in enumerate(("F_x", "F_1", "F_2"))}
    return dict(file=lg.source, experiment=lg.experiment, nrmse=nrmse, t=m.t, measured=m.F,
                predicted=pred)


#: Lumped parameters whose identified range is declared, and which floor applies to each.
_RIGID = ("Me", "Mt", "J0", "kr")
_FRICTION = FRICTION_PARAMETERS


def uncertainty_table(est: dict[str, Estimate], s: IdentifySettings,
                      nominal: ControlParams) -> dict[str, Any]:
    """The ``[uncertainty]`` table of the identified machine: ``k`` standard errors of each
    identified lumped parameter, with a floor (docs/identification.md).

    Parameters
    ----------
    est : dict of str to Estimate
        The lumped estimates.
    s : IdentifySettings
        ``uncertainty_k`` and the two floors.
    nominal : ControlParams
        The identified machine's lumped parameters (what the ranges are around). A friction
        the machine kind does not carry (nominal 0, e.g. Coulomb friction on a Yuan-kind file)
        gets the one-sided range ``[0, |estimate| + range]``.

    Returns
    -------
    dict
        Entries ``{abs, unit, source}`` in the parameters' units (loadable by
        :func:`mpc_gantry.machine.uncertainty.parse_uncertainty`). Force constants are not
        identifiable from current-driven data (only their ratio to the masses is): declare the
        data sheet's tolerance by hand.
    """
    table: dict[str, Any] = {}
    for k in (*_RIGID, *_FRICTION):
        if k not in est:
            continue
        e = est[k]
        floor = s.uncertainty_floor_rigid if k in _RIGID else s.uncertainty_floor_friction
        half = max(s.uncertainty_k * e.se, floor * abs(e.value))
        if half <= 0:
            continue
        which = "k se" if s.uncertainty_k * e.se >= floor * abs(e.value) else "floor"
        nom = float(getattr(nominal, k))
        # the file's nominal may differ from the estimate (a native parameter shared by two
        # lumped ones, e.g. one b_y for both drives): the range must still reach the estimate
        half += abs(e.value - nom) if nom != 0.0 else 0.0
        rng: float | list[float] = float(half)
        if nom == 0.0:
            rng = [0.0, float(abs(e.value) + half)]
        elif k in _FRICTION and nom - half < 0:
            rng = [-nom, float(half)]  # a friction reaches zero, not below
        elif nom - half <= 0:
            continue  # not determined well enough to bound: refused elsewhere (5 % rule)
        table[k] = {"abs": rng, "unit": e.unit, "source": (
            f"identified: {s.uncertainty_k:g} standard errors ({e.se:.3g} {e.unit}) with a "
            f"floor of {floor:.0%} of the value; {which} used; from {e.experiment}")}
    return table


def identify(logs: list[MeasuredLog], base: Machine, name: str | None = None,
             validation_logs: list[MeasuredLog] | None = None,
             settings: IdentifySettings | None = None) -> IdentificationResult:
    """Run every identification step the logs allow and assemble the machine document.

    Order: head runs (``Me``), beam runs (``Mt, by, Coulomb, Md``), holds (``kr``), rotation runs
    (``J0, c_theta``), chirps (``J0, kr, c_theta``; also ``Mt, by`` if no beam run). A later step
    uses the earlier steps' estimates; values not identified come from the base file (and the
    TOML says so). When both rotation runs/holds and chirps are given, the chirp estimates of
    ``J0, kr`` are kept (they are what the anti-resonance depends on) and the others are reported
    as cross-checks in the warnings if they disagree beyond 3 standard errors.

    Parameters
    ----------
    logs : list of MeasuredLog
        The identification runs.
    base : Machine
        Nominal machine file (geometry, force constants, limits; start of the chirp fit).
    name : str, optional
        Name of the identified machine (``<base>_identified`` by default).
    validation_logs : list of MeasuredLog, optional
        Held-out logs: the identified model's inverse dynamics predicts the forces of motion
        logs; for chirps, its response is compared with the measured one.
    settings : IdentifySettings, optional
        Filter, refusal and Welch settings.

    Returns
    -------
    IdentificationResult
        Pass it to :func:`mpc_gantry.reports.identification.write_fit_report` for the report.

    Raises
    ------
    InputError
        For bad data (see the module docstring) and for a result the machine loader refuses.
    """
    s = settings or IdentifySettings()
    if not logs:
        raise InputError("logs", [], "at least one measured log")
    cp = base.control_params()
    kinds = {lg.experiment for lg in logs}
    est, regs = _fit_time_domain(logs, kinds, cp, s)
    lumped = {k: _value(est, cp, k) for k in _LUMPED}
    lumped.update(L=cp.L, d=cp.d, kx=cp.kx, ky=cp.ky)
    chirps: list[ChirpData] = []
    warnings: list[str] = []
    if "chirp" in kinds:
        chirps, warnings = _fit_chirps(logs, kinds, cp, est, lumped, s)
    warnings += _schema_warnings(base, est)
    _require_determined(est)
    native = native_estimates(base, est)
    doc = machine_document(base, native, name or f"{base.name}_identified")
    try:
        nominal = machine_from_dict(doc, source="<identified>").control_params()
    except InputError:
        nominal = None  # refused below, with the advice
    if nominal is not None:
        doc["uncertainty"] = uncertainty_table(est, s, nominal)
    # nonsense guard: the document must pass the loader's plausibility checks
    try:
        machine_from_dict(doc, source="<identified>")
    except InputError as exc:
        raise InputError(exc.field, exc.value, f"{exc.allowed}; the identified value is not "
                         "physical: check the logs (channels, units, experiment labels)") from exc
    res = IdentificationResult(base, est, native, doc, regs, chirps, lumped, warnings)
    res.validation.extend(_validate(lg, cp, lumped, s) for lg in validation_logs or [])
    return res
