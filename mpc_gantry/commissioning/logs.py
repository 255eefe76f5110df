"""Measured identification logs: reading, validating and writing them.

A log is what a machine records during one run of :mod:`mpc_gantry.commissioning.experiments`:
time, the three encoder readings and the three applied inputs, in Yuan's coordinates and order
(columns :data:`~mpc_gantry.commissioning.experiments.LOG_COLUMNS`). Row k holds the readings at
``t_k`` and the input applied (held) from ``t_k`` to ``t_{k+1}``, which is what
:func:`mpc_gantry.commissioning.experiments.simulate` writes.

Two file formats are read and written, chosen by the suffix: CSV with ``#`` header lines
``key = value`` (at least ``experiment = <kind>``), and ``.npz`` with one array per column. Every
log is validated on the way in (:func:`log_from_dict`): a bad log is refused with an
:class:`~mpc_gantry.errors.InputError` that says what to record instead, before any fit sees it.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mpc_gantry.commissioning.experiments import EXPERIMENT_KINDS, LOG_COLUMNS, write_csv_atomic
from mpc_gantry.errors import InputError
from mpc_gantry.fileio import write_atomic

__all__ = ["MeasuredLog", "load_log", "log_from_dict", "save_log"]

@dataclass(frozen=True)
class MeasuredLog:
    """One measured identification run.

    Attributes
    ----------
    experiment : str
        One of ``experiments.EXPERIMENT_KINDS``.
    t : numpy.ndarray
        Sample times (uniform), shape (n,) [s].
    y : numpy.ndarray
        Encoder readings ``(x_m, y_1, y_2)``, shape (n, 3) [m].
    u : numpy.ndarray
        Applied inputs ``(u_x, u_1, u_2)``, shape (n, 3) [A] (or [N] for force-input machines).
    x_bar_m : float
        Head position of the run [m] (the median head reading).
    source : str
        File it was read from.
    settings : dict
        Header entries (amplitude, band, ...).
    """

    experiment: str
    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    x_bar_m: float
    source: str = "<memory>"
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def Ts(self) -> float:
        """Sampling period [s]."""
        return float(self.t[1] - self.t[0])


def _parse_value(s: str) -> Any:
    s = s.strip()
    try:
        return json.loads(s.replace("'", '"'))
    except ValueError:
        return s


def log_from_dict(d: dict[str, Any], source: str = "<memory>") -> MeasuredLog:
    """Build and validate a :class:`MeasuredLog` from arrays (as :func:`experiments.simulate`
    returns them).

    Parameters
    ----------
    d : dict
        ``t, x_m, y_1, y_2, u_x, u_1, u_2`` arrays [s, m, A or N] and ``experiment``; optional
        ``x_bar_m`` [m] and ``settings``.
    source : str
        For messages.

    Returns
    -------
    MeasuredLog

    Raises
    ------
    InputError
        For an unknown experiment, missing or non-numeric channels, columns of different lengths,
        non-finite samples, fewer than 200 samples or non-uniform time.
    """
    exp = d.get("experiment")
    if exp not in EXPERIMENT_KINDS:
        raise InputError("experiment", exp, f"one of {list(EXPERIMENT_KINDS)} (say in the log "
                         "header which run it is, e.g. '# experiment = chirp')", source)
    missing = [c for c in LOG_COLUMNS if c not in d]
    if missing:
        raise InputError("columns", missing, f"all of {list(LOG_COLUMNS)}: record time, the three "
                         "encoder positions and the three applied currents (forces)", source)
    try:
        arr = {c: np.asarray(d[c], dtype=float).reshape(-1) for c in LOG_COLUMNS}
    except (TypeError, ValueError) as exc:
        raise InputError("columns", "non-numeric data", "numbers in every column", source) from exc
    n = arr["t"].size
    if any(a.size != n for a in arr.values()):
        raise InputError("columns", {c: a.size for c, a in arr.items()},
                         "the same number of samples in every column", source)
    for c, a in arr.items():
        if not np.all(np.isfinite(a)):
            raise InputError(c, "NaN/inf", "finite samples (re-record without dropouts)", source)
    if n < 200:
        raise InputError("samples", n, "at least 200 samples (record the whole program)", source)
    dt = np.diff(arr["t"])
    Ts = float(np.median(dt))
    if Ts <= 0 or np.max(np.abs(dt - Ts)) > 1e-3 * Ts:
        raise InputError("t", f"steps from {dt.min():.3g} to {dt.max():.3g} s",
                         "uniformly sampled time (one fixed servo period, no gaps)", source)
    y = np.column_stack([arr["x_m"], arr["y_1"], arr["y_2"]])
    u = np.column_stack([arr["u_x"], arr["u_1"], arr["u_2"]])
    x_bar_given = d.get("x_bar_m")
    x_bar = float(np.median(y[:, 0])) if x_bar_given is None else float(x_bar_given)
    settings = dict(d.get("settings") or {})
    return MeasuredLog(str(exp), arr["t"], y, u, x_bar, source, settings)


def _read_npz(p: Path, src: str) -> dict[str, Any]:
    """The arrays of a ``.npz`` log, ``experiment`` as str and ``x_bar_m`` as float."""
    d: dict[str, Any] = {}
    try:
        with np.load(p, allow_pickle=False) as z:
            for k in z.files:
                d[k] = z[k]
    except (OSError, ValueError) as exc:
        raise InputError("log", src, f"a readable .npz file ({exc})", src) from exc
    if "experiment" in d:
        d["experiment"] = str(d["experiment"])
    if "x_bar_m" in d:
        d["x_bar_m"] = float(d["x_bar_m"])
    return d


def _parse_csv_lines(lines: Iterable[str], src: str) -> tuple[dict[str, Any], list[str] | None,
                                                                list[list[float]]]:
    """Header entries, column names and numeric rows of a CSV log's lines.

    The column names come from the first ``#`` comment with commas and no ``=``, or from the
    first line that does not start like a number.
    """
    header: dict[str, Any] = {}
    names: list[str] | None = None
    rows: list[list[float]] = []
    for i, line in enumerate(lines):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            body = s.lstrip("#").strip()
            if "=" in body:
                k, v = body.split("=", 1)
                header[k.strip()] = _parse_value(v)
            elif "," in body and names is None:
                names = [c.strip() for c in body.split(",")]
            continue
        if names is None and not s[0].isdigit() and s[0] not in "+-.":
            names = [c.strip() for c in s.split(",")]
            continue
        try:
            rows.append([float(c) for c in s.split(",")])
        except ValueError as exc:
            raise InputError(f"line {i + 1}", s[:60], "comma-separated numbers", src) from exc
    return header, names, rows


def _read_csv(p: Path, src: str) -> dict[str, Any]:
    """The columns of a CSV log, ``experiment``, ``x_bar_m`` and the other header entries."""
    with open(p) as fh:
        header, names, rows = _parse_csv_lines(fh, src)
    if names is None:
        raise InputError("columns", None, f"a header line naming the columns {list(LOG_COLUMNS)}",
                         src)
    if not rows or any(len(r) != len(names) for r in rows):
        raise InputError("rows", len(rows), f"rows of {len(names)} numbers", src)
    data = np.array(rows)
    d: dict[str, Any] = {c: data[:, j] for j, c in enumerate(names)}
    d["experiment"] = header.pop("experiment", None)
    if "x_bar_m" in header:
        d["x_bar_m"] = float(header.pop("x_bar_m"))
    header.pop("Ts", None)
    d["settings"] = header
    return d


def load_log(path: str | os.PathLike[str]) -> MeasuredLog:
    """Read a measured log.

    CSV: ``#`` header lines ``key = value`` (at least ``experiment = <kind>``; optional
    ``x_bar_m``, settings), then a line with the column names ``t,x_m,y_1,y_2,u_x,u_1,u_2`` (any
    order, extra columns ignored), then the samples. ``.npz``: one array per column plus a string
    array ``experiment`` (optional ``x_bar_m``).

    Parameters
    ----------
    path : path-like
        A ``.csv`` or ``.npz`` file; time in [s], positions in [m], inputs in [A] (or [N]).

    Returns
    -------
    MeasuredLog

    Raises
    ------
    InputError
        For an unreadable file, an unknown experiment, missing channels, non-uniform time,
        non-finite samples or fewer than 200 samples.
    """
    p = Path(path)
    src = str(p)
    if not p.is_file():
        raise InputError("log", src, "an existing .csv or .npz file", src)
    if p.suffix == ".npz":
        return log_from_dict(_read_npz(p, src), src)
    if p.suffix != ".csv":
        raise InputError("log", src, "a .csv or .npz file", src)
    return log_from_dict(_read_csv(p, src), src)


def save_log(log: dict[str, Any] | MeasuredLog, path: str | os.PathLike[str]) -> Path:
    """Write a log as CSV or ``.npz`` (by suffix), atomically; readable by :func:`load_log`.

    Parameters
    ----------
    log : dict or MeasuredLog
        As returned by :func:`mpc_gantry.commissioning.experiments.simulate`.
    path : path-like
        Output file, ending in ``.csv`` or ``.npz``.

    Returns
    -------
    Path
    """
    lg = log if isinstance(log, MeasuredLog) else log_from_dict(log)
    out = Path(path)
    cols = [lg.t, *lg.y.T, *lg.u.T]
    if out.suffix == ".npz":
        buf = io.BytesIO()
        arrays: dict[str, Any] = dict(zip(LOG_COLUMNS, cols, strict=True))
        np.savez(buf, **arrays, experiment=np.array(lg.experiment), x_bar_m=np.array(lg.x_bar_m))
        return write_atomic(out, buf.getvalue())
    if out.suffix != ".csv":
        raise InputError("path", str(out), "a file name ending in .csv or .npz")
    header = [f"experiment = {lg.experiment}", f"x_bar_m = {lg.x_bar_m!r}"]
    header += [f"{k} = {json.dumps(v)}" for k, v in lg.settings.items()]
    header.append(",".join(LOG_COLUMNS))
    return write_csv_atomic(out, np.column_stack(cols), header)
