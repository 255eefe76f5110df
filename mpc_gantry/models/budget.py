"""The error budget: from the contour tolerance to per-axis set constraints, and back to
certified bounds.

Lemma 1 of Yuan et al. bounds the contour error by ``|e_x| + |e_y|``; Remark 1 tightens the head
axis by ``d theta_max``. This module adds what the paper leaves out (docs/theory.md §4):

- the exact kinematics ``x_e = x_m cos(theta) + d sin(theta)``,
  ``y_e = y_N + x_m sin(theta) - d cos(theta)`` differ from the linear output by
  ``|x_m| theta^2 / 2`` (head) and ``d theta^2 / 2 + |x_m| |theta|^3 / 6`` (beam);
- the sets hold the *measured* state; encoders round to the step ``q``, so positions are known to
  ``q / 2`` and ``theta = asin((y_2 - y_1) / 2L)`` to ``q / (2L)``;
- the beam set bounds ``|y^d + d - y_N - x theta|`` at both ends ``x in {x_lo, x_hi}`` of the head
  range, which bounds it for every head position in between (the expression is affine in ``x``), so
  no per-segment ``|x_m - x_bar_m| theta`` term is needed for a set shared by all segments.

Forward (:func:`allocate`) turns ``eps_x, eps_y`` and a design angle ``theta_level`` into the set
constraints; backward (:func:`certified_bounds`) turns the extents of the *computed* sets into the
bounds that are certified, which are never looser than the requested ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mpc_gantry.errors import NotCertifiableError
from mpc_gantry.validation import check_number

__all__ = ["ROUNDING_ROOM", "Allocation", "allocate", "CertifiedBounds", "certified_bounds"]

#: Room (relative to the tolerance) between the sets' tolerance rows and what the budget leaves:
#: far below any physical size (5e-14 m on 50 um), far above the rounding of summing the terms.
ROUNDING_ROOM = 1e-9


@dataclass(frozen=True)
class Allocation:
    """Per-axis set constraints derived from the tolerances.

    Attributes
    ----------
    eps_x, eps_y : float
        Requested tracking-error bounds of the tool point [m].
    theta_level : float
        Bound on the beam angle imposed in the beam set [rad].
    x_abs_max : float
        Largest head position magnitude in the operating range [m].
    eps_x_set : float
        Bound on ``|x^d - x_m|`` (measured) imposed in the head set [m].
    eps_y_set : float
        Bound on ``|y^d + d - y_N - x theta|`` (measured) imposed in the beam set [m].
    terms : dict of str to dict of str to float
        Every budget term [m] by axis (``"x"``, ``"y"``) and name, for the report.
    """

    eps_x: float
    eps_y: float
    theta_level: float
    x_abs_max: float
    eps_x_set: float
    eps_y_set: float
    terms: dict[str, dict[str, float]]


def _theta_meas_err(q: float, L: float) -> float:
    return q / (2.0 * L)


def allocate(
    eps_x: float, eps_y: float, theta_level: float, d: float, L: float, q: float, x_abs_max: float,
    intra_sample: tuple[float, float] = (0.0, 0.0),
) -> Allocation:
    """Set constraints for the requested tolerances.

    Parameters
    ----------
    eps_x, eps_y : float
        Tracking-error bounds of the tool point [m].
    theta_level : float
        Beam-angle bound to impose in the beam set [rad].
    d : float
        Head offset [m].
    L : float
        Half distance between the drives [m].
    q : float
        Encoder step [m].
    x_abs_max : float
        Largest ``|x_m|`` over the head operating range [m].
    intra_sample : (float, float)
        Room kept for the errors' excursion between samples [m] (head axis, beam axis), the
        same terms :func:`certified_bounds` adds back.

    Returns
    -------
    Allocation

    Raises
    ------
    NotCertifiableError
        When the budget leaves nothing for a set.
    """
    for name, v, unit in (("eps_x", eps_x, "m"), ("eps_y", eps_y, "m"),
                          ("theta_level", theta_level, "rad")):
        check_number(name, v, unit=unit, low=0.0, low_open=True)
    th = theta_level + _theta_meas_err(q, L)
    terms_x = {
        "encoder x_m (q/2)": q / 2,
        "rotation d*theta": d * th,
        "kinematics |x_m| theta^2/2": x_abs_max * th**2 / 2,
        "between samples Ts^2/8 max|e''|": float(intra_sample[0]),
    }
    terms_y = {
        "encoder y_N (q/2)": q / 2,
        "encoder theta x |x_m|": x_abs_max * _theta_meas_err(q, L),
        "kinematics d theta^2/2": d * th**2 / 2,
        "kinematics |x_m| theta^3/6": x_abs_max * th**3 / 6,
        "between samples Ts^2/8 max|e''|": float(intra_sample[1]),
    }
    # the rows sit ROUNDING_ROOM (relative) inside what is left, so that the bound summed back
    # from a set that fills its rows (certified_bounds, another order of the same terms) is not
    # above the tolerance by a rounding: a set filling eps_y exactly certified 50.000000000000001
    # um against 50 um and failed
    ex = eps_x - sum(terms_x.values()) - ROUNDING_ROOM * eps_x
    ey = eps_y - sum(terms_y.values()) - ROUNDING_ROOM * eps_y
    if ex <= 0 or ey <= 0:
        raise NotCertifiableError(
            f"the error budget leaves no room for the sets (eps_x_set = {ex:.3g} m, "
            f"eps_y_set = {ey:.3g} m); reduce theta_level or raise the tolerances"
        )
    return Allocation(
        eps_x=eps_x,
        eps_y=eps_y,
        theta_level=theta_level,
        x_abs_max=x_abs_max,
        eps_x_set=ex,
        eps_y_set=ey,
        terms={"x": terms_x, "y": terms_y},
    )


@dataclass(frozen=True)
class CertifiedBounds:
    """Bounds certified by a verified set pair.

    Attributes
    ----------
    ex, ey : float
        Certified bounds on ``|e_x|`` and ``|e_y|`` of the tool point [m].
    theta : float
        Certified bound on ``|theta|`` (true, including encoder error) [rad].
    lemma1 : float
        ``ex + ey`` (Yuan's Lemma 1) [m].
    euclidean : float
        ``sqrt(ex^2 + ey^2)`` [m]: the distance to the reference point, hence to the path.
    intra_x, intra_y : float
        The intra-sample excursions included in ``ex`` and ``ey`` [m]: the bounds hold at every
        instant, not only at the samples (docs/theory.md §4.4).
    """

    ex: float
    ey: float
    theta: float
    lemma1: float
    euclidean: float
    intra_x: float = 0.0
    intra_y: float = 0.0


def certified_bounds(
    e_head_max: float,
    theta_set_max: float,
    ey_set_max: float,
    d: float,
    L: float,
    q: float,
    x_abs_max: float,
    intra_sample: tuple[float, float] = (0.0, 0.0),
) -> CertifiedBounds:
    """Bounds on the true tool-point errors from the extents of the computed sets.

    Parameters
    ----------
    e_head_max : float
        ``max |x^d - x_m|`` over the head set (measured coordinates) [m].
    theta_set_max : float
        ``max |theta|`` over the beam set [rad].
    ey_set_max : float
        ``max |y^d + d - y_N - x theta|`` over the beam set and both range ends [m].
    d, L, q, x_abs_max : float
        As in :func:`allocate` [m].
    intra_sample : (float, float)
        How far the head-axis and beam-axis errors can move past their sampled values between
        samples [m] (:func:`mpc_gantry.sets.envelope.intra_sample_excursion`); (0, 0) states
        the bounds at the sampling instants only.
    """
    th = theta_set_max + _theta_meas_err(q, L)
    ix, iy = (float(v) for v in intra_sample)
    ex = e_head_max + q / 2 + d * th + x_abs_max * th**2 / 2 + ix
    ey = (
        ey_set_max
        + q / 2
        + x_abs_max * _theta_meas_err(q, L)
        + d * th**2 / 2
        + x_abs_max * th**3 / 6
        + iy
    )
    return CertifiedBounds(ex=ex, ey=ey, theta=th, lemma1=ex + ey, euclidean=math.hypot(ex, ey),
                           intra_x=ix, intra_y=iy)
