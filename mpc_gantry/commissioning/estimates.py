"""What every identification step shares: its settings, the identified number, and the refusal of
saturated logs.

The time-domain regressions (:mod:`mpc_gantry.commissioning.regressions`) and the chirp fit
(:mod:`mpc_gantry.commissioning.frequency`) both return :class:`Estimate` objects and both refuse
a log whose input sat at its limit (:func:`check_saturation`): a saturated current is not the
force the model sees.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mpc_gantry.commissioning.experiments import LOG_COLUMNS
from mpc_gantry.commissioning.logs import MeasuredLog
from mpc_gantry.errors import InputError
from mpc_gantry.machine.parameters import ControlParams

__all__ = ["Estimate", "IdentifySettings", "check_saturation"]


@dataclass(frozen=True)
class IdentifySettings:
    """Settings of the identification.

    Attributes
    ----------
    sg_window_s : float
        Savitzky-Golay window for velocities and accelerations [s].
    sg_order : int
        Polynomial order of the Savitzky-Golay filter.
    v_min_frac : float
        Samples slower than this fraction of the slowest plateau speed are left out of the
        friction regressions (the sign of the Coulomb term is undefined near rest) [-].
    saturation_frac : float
        A log whose input sits at its limit for more than this fraction of the samples is
        refused [-].
    welch_segment_s : float
        Welch segment length of the chirp's H1 estimate [s] (frequency resolution 1/segment).
    min_coherence : float
        Chirp bins below this coherence are left out of the fit [-].
    uncertainty_k : float
        The declared range of an identified parameter is this many standard errors [-], but
        at least the floor below.
    uncertainty_floor_rigid : float
        Floor of that range as a fraction of the value for masses, inertia and stiffness [-]:
        a standard error covers the noise only, not the bias of the fit (the round trips of
        ``docs/identification.md`` recover these to 2 %).
    uncertainty_floor_friction : float
        The same floor for viscous and Coulomb friction and joint damping [-] (recovered to
        10 % in the round trips).
    """

    sg_window_s: float = 0.041
    sg_order: int = 3
    v_min_frac: float = 0.3
    saturation_frac: float = 1e-3
    welch_segment_s: float = 4.096
    min_coherence: float = 0.8
    uncertainty_k: float = 3.0
    uncertainty_floor_rigid: float = 0.02
    uncertainty_floor_friction: float = 0.10


@dataclass(frozen=True)
class Estimate:
    """One identified number.

    Attributes
    ----------
    name : str
        Lumped parameter name (``ControlParams`` field) or native parameter name.
    value : float
        Estimate [unit].
    se : float
        Standard error (1 sigma) [unit].
    unit : str
        Unit of ``value`` and ``se``.
    experiment : str
        Which run(s) it came from.
    files : tuple of str
        The log files.
    """

    name: str
    value: float
    se: float
    unit: str
    experiment: str
    files: tuple[str, ...] = ()

    def describe(self) -> str:
        """``"identified: v +- se unit (1 sigma) from <experiment> [files]"``."""
        files = ", ".join(Path(f).name for f in self.files)
        return (f"identified: {self.value:.6g} +- {self.se:.2g} {self.unit} (1 sigma) from "
                f"{self.experiment}" + (f" [{files}]" if files else ""))


def check_saturation(log: MeasuredLog, cp: ControlParams, s: IdentifySettings) -> None:
    """Refuse a log whose input sits at its limit for more than ``s.saturation_frac`` of it.

    Parameters
    ----------
    log : MeasuredLog
        The run.
    cp : ControlParams
        Base machine's lumped parameters (the limits ``ix_max``, ``iy_max`` [A] or [N]).
    s : IdentifySettings
        Holds the allowed fraction.

    Raises
    ------
    InputError
        Naming the saturated channel.
    """
    lim = np.array([cp.ix_max, cp.iy_max, cp.iy_max])
    at = np.abs(log.u) >= 0.999 * lim
    frac = at.mean(axis=0)
    if np.any(frac > s.saturation_frac):
        j = int(np.argmax(frac))
        ch = LOG_COLUMNS[4 + j]
        raise InputError(ch, f"at its limit +-{lim[j]:g} for {100 * frac[j]:.2g} % of the samples",
                         "an unsaturated run: lower the amplitude, speed or acceleration and "
                         "record again (a saturated input is not the force the model sees)",
                         log.source)
