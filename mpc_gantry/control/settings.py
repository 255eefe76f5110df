"""Settings of the per-axis MPC and of its OSQP solver; both validate themselves on construction.

Every field is checked in ``__post_init__`` through :mod:`mpc_gantry.validation`, and a bad value
raises :class:`~mpc_gantry.errors.InputError` naming the field (``settings.N``,
``settings.osqp.eps_abs``), the value and what is allowed. What needs the model's dimensions (the
size of the weight matrices, the range of ``later_rows``) is checked by
:class:`~mpc_gantry.control.mpc.AxisMPC` with :func:`weight_matrix` and the same field names.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, TypeAlias

import numpy as np
from numpy.typing import NDArray

from mpc_gantry.errors import InputError
from mpc_gantry.validation import check_int, check_number

__all__ = ["MPCSettings", "OSQPSettings", "weight_matrix"]

FloatArray: TypeAlias = NDArray[np.float64]


def _check_bool(name: str, value: Any) -> None:
    if not isinstance(value, bool | np.bool_):
        raise InputError(name, value, "True or False")


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if not isinstance(value, str) or value not in choices:
        raise InputError(name, value, " or ".join(f'"{c}"' for c in choices))


def weight_matrix(x: Any, dim: int | None, name: str, definite: bool) -> FloatArray:
    """A cost weight as a symmetric matrix, checked.

    Parameters
    ----------
    x : float or array_like, shape (dim,) or (dim, dim)
        A scalar (times the identity), a diagonal, or the matrix itself (per scaled unit squared).
    dim : int or None
        Required size; None accepts the size that ``x`` has (a scalar counts as 1).
    name : str
        Field name for the error message (``"settings.Q"``).
    definite : bool
        Require positive definiteness (else positive semidefiniteness).

    Returns
    -------
    ndarray, shape (dim, dim)
        The symmetrised matrix.

    Raises
    ------
    InputError
        Wrong shape, non-finite, non-symmetric or not (semi)definite.
    """
    W = np.asarray(x, dtype=float)
    if dim is None:
        dim = 1 if W.ndim == 0 else int(W.shape[0])
    if W.ndim == 0:
        W = float(W) * np.eye(dim)
    elif W.ndim == 1 and W.size == dim:
        W = np.diag(W)
    if W.shape != (dim, dim) or not np.all(np.isfinite(W)):
        raise InputError(name, getattr(W, "shape", x), f"a scalar or a finite {dim}x{dim} matrix")
    if not np.allclose(W, W.T, rtol=1e-12, atol=0):
        raise InputError(name, "non-symmetric matrix", "a symmetric matrix")
    sym: FloatArray = 0.5 * (W + W.T)
    ev = np.linalg.eigvalsh(sym)
    if (definite and ev.min() <= 0) or (not definite and ev.min() < 0):
        kind = "positive definite" if definite else "positive semidefinite"
        raise InputError(name, f"min eigenvalue {ev.min():.3g}", f"a {kind} matrix")
    return sym


@dataclass(frozen=True)
class OSQPSettings:
    """OSQP settings passed at setup (osqp 1.x names).

    Defaults suit problems scaled to um / mm/s / A, where the step-1 rows are O(1..1e3): a
    tolerance of 1e-4 in those units is far below the encoder step, and the exact safety filter
    covers whatever the solver leaves.

    Parameters
    ----------
    eps_abs, eps_rel : float
        Termination tolerances (scaled units), >= 0.
    max_iter : int
        Iteration cap, >= 1.
    polishing : bool
        Active-set polish after ADMM (costs a factorisation).
    warm_starting : bool
        Let OSQP start from the previous (or the explicitly set) iterate.
    time_limit : float
        Per-solve limit [s], >= 0; 0 disables it.
    adaptive_rho : bool
        Adapt the ADMM step size.
    adaptive_rho_interval : int
        Iterations between rho updates (0 = automatic).
    rho, sigma : float
        ADMM parameters, > 0.
    alpha : float
        ADMM relaxation, in (0, 2).
    scaling : int
        Ruiz equilibration iterations, >= 0.
    check_termination : int
        Check termination every this many iterations (0 = only at ``max_iter``).

    Raises
    ------
    InputError
        For a value outside the stated range (field ``settings.osqp.<name>``).
    """

    eps_abs: float = 1e-4
    eps_rel: float = 1e-4
    max_iter: int = 4000
    polishing: bool = False
    warm_starting: bool = True
    time_limit: float = 0.0
    adaptive_rho: bool = True
    adaptive_rho_interval: int = 0
    rho: float = 0.1
    sigma: float = 1e-6
    alpha: float = 1.6
    scaling: int = 10
    check_termination: int = 10

    def __post_init__(self) -> None:
        f = "settings.osqp."
        for name in ("eps_abs", "eps_rel", "time_limit"):
            check_number(f + name, getattr(self, name), low=0.0)
        for name in ("rho", "sigma"):
            check_number(f + name, getattr(self, name), low=0.0, low_open=True)
        check_number(f + "alpha", self.alpha, low=0.0, high=2.0, low_open=True, high_open=True)
        check_int(f + "max_iter", self.max_iter, low=1)
        for name in ("adaptive_rho_interval", "scaling", "check_termination"):
            check_int(f + name, getattr(self, name), low=0)
        for name in ("polishing", "warm_starting", "adaptive_rho"):
            _check_bool(f + name, getattr(self, name))

    def as_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``osqp.OSQP.setup``."""
        kw: dict[str, Any] = {
            "eps_abs": float(self.eps_abs),
            "eps_rel": float(self.eps_rel),
            "max_iter": int(self.max_iter),
            "polishing": bool(self.polishing),
            "warm_starting": bool(self.warm_starting),
            "adaptive_rho": bool(self.adaptive_rho),
            "adaptive_rho_interval": int(self.adaptive_rho_interval),
            "rho": float(self.rho),
            "sigma": float(self.sigma),
            "alpha": float(self.alpha),
            "scaling": int(self.scaling),
            "check_termination": int(self.check_termination),
            "verbose": False,
        }
        if self.time_limit > 0:  # OSQP rejects 0; omitting the key keeps OSQP's "no limit"
            kw["time_limit"] = float(self.time_limit)
        return kw


@dataclass(frozen=True, eq=False)
class MPCSettings:
    """Settings of one axis MPC (all weights in the scaled units of the model).

    Parameters
    ----------
    N : int
        Horizon (steps), >= 1.
    Q : float or array, shape (r, r)
        Weight on ``e = H z`` (per scaled output unit squared, e.g. 1/um^2); positive
        semidefinite.
    R : float or array, shape (m, m)
        Weight on the input (1/A^2). Must be positive definite.
    Rd : float or array, shape (m, m), optional
        Weight on input increments (1/A^2), positive semidefinite; the increment of u_0 is taken
        from the previously applied input.
    soft_weight : float
        Weight rho of the exact L-infinity penalty on the later-step slacks (per normalised row
        unit), > 0. Heavy by default.
    soft_quadratic : float
        Optional quadratic weight on the same slacks (per normalised row unit squared), >= 0,
        added to the exact linear penalty; it makes the slack part strictly convex, which helps
        ADMM.
    later_rows : "all", "none" or tuple of int
        Which P rows (indices into the given ``P``) are carried, softened, at steps 2..N.
        Default "none": measured 3-15x more ADMM iterations when carried rows are active, for a
        guarantee that rests on step 1 alone (``docs/mpc.md``).
    later_mixed : bool
        Carry the mixed rows ``Y``, softened, at steps 1..N-1. Default False: on the real beam
        bank carrying them cost 3x the solve time (110 vs 40 median iterations).
    constrain_sets : bool
        False gives the comparison MPC without set constraints (same cost, only ``u in U``).
    warm_start : "shift", "previous" or "none"
        "shift": start from the previous solution shifted by one step (primal and dual);
        "previous": OSQP's own warm start from the unshifted previous solution; "none": cold.
    switching : "instances" or "update"
        One OSQP instance per model, or one instance whose matrices are replaced on a switch.
    qp_backoff : float
        Extra tightening of the step-1 rows inside the QP only (normalised row units), >= 0, so
        that an approximate solution usually passes the exact check without correction. The
        check itself always uses the exact rows. Keep it below the set's certified worst margin:
        otherwise the QP can be infeasible near the set's vertices and those steps fall back
        (safe, but slow).
    osqp_bindings : "direct" or "wrapper"
        "direct" calls the compiled solver object that ``osqp.OSQP`` wraps (osqp 1.x), skipping
        the wrapper's per-call bookkeeping (derivative cache, info namespace, constant look-ups:
        about 40 us per step on the benchmark machine); "wrapper" uses the public methods with
        ``raise_error=False``. Statuses are handled identically (nothing raises); "direct" falls
        back to "wrapper" if the osqp build has no such object.
    formulation : "sparse" or "condensed"
        "sparse": states and inputs are variables, dynamics are equality rows (the reference
        build). "condensed": the states are eliminated (``z = S_x z0 + S_u U + S_a A``), leaving
        the N*m inputs as variables, the input set as bounds and the step-1 and mixed rows on
        u_0; the same optimum, a smaller and better-conditioned QP. Needs ``later_rows="none"``
        and ``later_mixed=False`` (no row acts on a later state).
    check_tol : float
        Tolerance of the exact check (normalised row units), >= 0.
    proj_margin : float
        Projection target shrink (normalised row units), >= 0.
    osqp : OSQPSettings
        Solver settings.

    Raises
    ------
    InputError
        For a value outside the stated range (field ``settings.<name>``).
    """

    N: int = 15
    Q: Any = 1.0
    R: Any = 1e-3
    Rd: Any = None
    soft_weight: float = 1e3
    soft_quadratic: float = 100.0
    later_rows: Literal["all", "none"] | tuple[int, ...] = "none"
    later_mixed: bool = False
    constrain_sets: bool = True
    warm_start: Literal["shift", "previous", "none"] = "shift"
    switching: Literal["instances", "update"] = "instances"
    qp_backoff: float = 0.0
    osqp_bindings: Literal["direct", "wrapper"] = "direct"
    formulation: Literal["sparse", "condensed"] = "sparse"
    check_tol: float = 1e-9
    proj_margin: float = 1e-9
    osqp: OSQPSettings = field(default_factory=OSQPSettings)

    def __post_init__(self) -> None:
        if not isinstance(self.N, int | np.integer) or isinstance(self.N, bool) or self.N < 1:
            raise InputError("settings.N", self.N, "an integer >= 1")
        _check_choice("settings.warm_start", self.warm_start, ("shift", "previous", "none"))
        _check_choice("settings.formulation", self.formulation, ("sparse", "condensed"))
        _check_choice("settings.osqp_bindings", self.osqp_bindings, ("direct", "wrapper"))
        _check_choice("settings.switching", self.switching, ("instances", "update"))
        self._check_later_rows()
        if self.formulation == "condensed" and (self.later_rows != "none" or self.later_mixed):
            raise InputError(
                "settings.formulation",
                "condensed with later rows",
                'formulation="condensed" with later_rows="none" and later_mixed=False',
            )
        check_number("settings.soft_weight", self.soft_weight, low=0.0, low_open=True)
        for name in ("soft_quadratic", "qp_backoff", "check_tol", "proj_margin"):
            check_number(f"settings.{name}", getattr(self, name), low=0.0)
        for name in ("later_mixed", "constrain_sets"):
            _check_bool(f"settings.{name}", getattr(self, name))
        weight_matrix(self.Q, None, "settings.Q", definite=False)
        weight_matrix(self.R, None, "settings.R", definite=True)
        if self.Rd is not None:
            weight_matrix(self.Rd, None, "settings.Rd", definite=False)
        if not isinstance(self.osqp, OSQPSettings):
            raise InputError("settings.osqp", self.osqp, "an OSQPSettings")

    def _check_later_rows(self) -> None:
        rows = self.later_rows
        if isinstance(rows, str):
            _check_choice("settings.later_rows", rows, ("all", "none"))
            return
        try:
            sel = np.asarray(rows, dtype=int).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise InputError(
                "settings.later_rows", rows, '"all", "none" or a tuple of row indices'
            ) from exc
        if sel.size and (sel.min() < 0 or np.unique(sel).size != sel.size):
            raise InputError("settings.later_rows", rows, "distinct row indices >= 0")

    def selected_rows(self, k_P: int) -> NDArray[np.intp]:
        """Indices of the P rows carried at steps 2..N, for a P with ``k_P`` rows.

        Parameters
        ----------
        k_P : int
            Number of rows of P.

        Raises
        ------
        InputError
            When an index is not a row of P (field ``settings.later_rows``).
        """
        if self.later_rows == "all":
            return np.arange(k_P)
        if self.later_rows == "none":
            return np.zeros(0, dtype=np.intp)
        sel = np.asarray(self.later_rows, dtype=np.intp).reshape(-1)
        if sel.size and sel.max() >= k_P:
            raise InputError(
                "settings.later_rows", self.later_rows, f"distinct indices 0..{k_P - 1}"
            )
        return sel
