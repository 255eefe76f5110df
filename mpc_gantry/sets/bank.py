"""The invariant-set pair of a scenario: problem assembly, disturbance consistency, computation,
independent verification, certified bounds, and the certificate bank on disk.

How the two axes are made consistent (DESIGN section 5)
-------------------------------------------------------
The head axis is disturbed mostly by the beam's rotation (``F_dx ~ -d theta_ddot``), the beam
by the head's reaction (which is *known* here, see :mod:`mpc_gantry.models.lti`). The coupling is made
an explicit contract: the beam set and the beam MPC enforce ``|d theta_ddot| <= w_contract`` as a
mixed state-input constraint (at both ends of the sample, with a margin for what the unknown beam
disturbance adds), and the head set is computed for
``|F_dx| <= w_contract + head_margin + Coulomb``. The beam's known-input box for the head force
``f_x`` is bounded by the head input limit and the largest head speed of the *computed* head set;
the nonlinear terms charged to the margins are bounded from the computed sets afterwards. Each
assumption is checked and reported (:class:`Consistency`).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.linalg import solve_discrete_are
from scipy.optimize import linprog

from invariant_sets.system import LinearSystem
from mpc_gantry import __version__
from mpc_gantry.errors import CacheError, NotCertifiableError
from mpc_gantry.models.budget import Allocation, CertifiedBounds, allocate, certified_bounds
from mpc_gantry.models.disturbance import ResidualSet, residual_set
from mpc_gantry.models.lti import MM_S, UM, AxisModel, SegmentGrid, SwitchedBank

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class AxisProblem:
    """Everything that defines one axis' set computation (scaled units).

    Attributes
    ----------
    axis : str
        ``"x"`` or ``"y"``.
    models : tuple of AxisModel
        One per segment (head: one).
    systems : tuple of invariant_sets.LinearSystem
        The same, as generic systems with ``U``, ``W``, the known-input box and mixed rows.
    residuals : tuple of ResidualSet
        The residual set of each model.
    S_A, S_b : ndarray
        State constraints the set must certify.
    C_A, C_b : ndarray
        Reference domain (not made robust).
    K, K_a : ndarray
        Linear feedback and known-input feedforward for the inner (RPI) set.
    info : dict
        Assumptions, for the report.
    """

    axis: str
    models: tuple[AxisModel, ...]
    systems: tuple
    residuals: tuple[ResidualSet, ...]
    S_A: np.ndarray
    S_b: np.ndarray
    C_A: np.ndarray
    C_b: np.ndarray
    K: np.ndarray
    K_a: np.ndarray
    info: dict = field(default_factory=dict)
    gain_design: tuple = ()


def _box_rows(idx: list[int], half: list[float], n: int) -> tuple[np.ndarray, np.ndarray]:
    A, b = [], []
    for i, h in zip(idx, half, strict=True):
        e = np.zeros(n)
        e[i] = 1.0
        A += [e, -e]
        b += [h, h]
    return np.array(A), np.array(b)


def tracking_gain(
    model: AxisModel, vel_idx: int, ref_idx: int, Q: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """LQR feedback on the tracking error plus exact-as-possible feedforward.

    The reference velocity ``v^d`` is an uncontrollable unit mode of the reduced model, so the LQR
    is designed in coordinates where the plant velocity ``vel_idx`` is replaced by its difference to
    ``v^d`` (index ``ref_idx``); the gains on ``v^d`` and on the known inputs are the least-squares
    cancellations of their one-step effect on the controllable coordinates.

    Returns
    -------
    K : ndarray, shape (m, n)
        ``u = K z + K_a a``.
    K_a : ndarray, shape (m, p)
    """
    n = model.n
    T = np.eye(n)
    T[vel_idx, ref_idx] = -1.0  # zeta = T z
    Ti = np.linalg.inv(T)
    Fz = T @ model.F @ Ti
    Gz = T @ model.G
    Ez = T @ model.E_a
    keep = [i for i in range(n) if i != ref_idx]
    A_c = Fz[np.ix_(keep, keep)]
    B_c = Gz[keep]
    K_c = _dlqr(A_c, B_c, Q, R)
    # effect of v^d on the controllable coordinates, cancelled in least squares
    col_v = Fz[keep, ref_idx]
    k_v = -np.linalg.lstsq(B_c, col_v, rcond=None)[0]
    K_a = -np.linalg.lstsq(B_c, Ez[keep], rcond=None)[0]
    Kz = np.zeros((model.m, n))
    Kz[:, keep] = K_c
    Kz[:, ref_idx] = k_v
    K = Kz @ T
    return K, K_a


def _dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Discrete LQR gain ``u = K x`` (note the sign: ``K = -(R + B'XB)^-1 B'XA``)."""
    X = solve_discrete_are(A, B, Q, R)
    return -np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A)


def head_problem(
    cp, model: AxisModel, alloc: Allocation, v_max: float, a_max: float, w_head: float
) -> AxisProblem:
    """The head-axis set problem.

    Parameters
    ----------
    cp : ControlParams
        Machine parameters.
    model : AxisModel
        Head model.
    alloc : Allocation
        Set constraints from the budget.
    v_max, a_max : float
        Reference limits of the head axis [m/s], [m/s^2].
    w_head : float
        Bound on the continuous head disturbance ``|F_dx|`` [m/s^2].
    """
    q_um = cp.encoder_m / UM
    res = residual_set(model, np.array([w_head]), extra=np.array([q_um, 0.0]))
    U_A = np.array([[1.0], [-1.0]])
    U_b = np.array([cp.ix_max, cp.ix_max])
    sys = LinearSystem(
        F=model.F,
        G=model.G,
        E_a=model.E_a,
        a_max=np.array([a_max]),
        E_w=model.E_w,
        W_A=res.W_A,
        W_b=res.W_b,
        U_A=U_A,
        U_b=U_b,
    )
    v_cap = (v_max + 0.5) / MM_S
    S_A, S_b = _box_rows([0, 1], [alloc.eps_x_set / UM, v_cap], 3)
    C_A, C_b = _box_rows([2], [v_max / MM_S], 3)
    # Weights relative to the input limit (Bryson's rule), so that amperes and newtons machines
    # get the same closed-loop speed: 1 um of error weighs like 1/10 of the input range.
    r = (10.0 / cp.ix_max) ** 2
    K, K_a = tracking_gain(model, 1, 2, np.diag([1.0, 1e-2]), np.array([[r]]))
    return AxisProblem(
        axis="x",
        models=(model,),
        systems=(sys,),
        residuals=(res,),
        S_A=S_A,
        S_b=S_b,
        C_A=C_A,
        C_b=C_b,
        K=K,
        K_a=K_a,
        info={"w_head_m_s2": w_head, "a_max": a_max, "v_max": v_max},
        gain_design=(0, 1, 2, np.diag([1.0, 1e-2]), np.array([[r]])),
    )


def theta_ddot_rows(model: AxisModel, d: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``d * theta_ddot`` at the start and at the end of the sample (nominal, no disturbance), as
    affine functions of ``(z, u, a)`` in scaled units; result in [m/s^2].

    Returns
    -------
    Yz, Yu, Ya : ndarray, shape (2, 5), (2, 2), (2, 2)
    """
    s = model.plant_scale
    row = model.Ac[3] * s  # theta_ddot per scaled plant coordinate
    bu = model.Bc[3]
    bf = model.Bc_known[3, 0]
    # plant xi (y, ydot, th, thdot) from z (e, th, ydot, thdot, v): y does not matter (zero column)
    Pz = np.zeros((4, 5))
    Pz[1, 2] = 1.0
    Pz[2, 1] = 1.0
    Pz[3, 3] = 1.0
    Yz0 = row @ Pz
    Yu0 = bu
    Ya0 = np.array([0.0, bf])
    # end of sample: xi(T) = Ad xi + Bd u + Bk f (scaled)
    YzT = row @ model.Ad @ Pz
    YuT = row @ model.Bd + bu
    YaT = np.array([0.0, row @ model.Bd_known[:, 0] + bf])
    return d * np.vstack([Yz0, YzT]), d * np.vstack([Yu0, YuT]), d * np.vstack([Ya0, YaT])


def _theta_ddot_w_margin(model: AxisModel, res: ResidualSet, w_box: np.ndarray, d: float) -> float:
    """Largest ``d |theta_ddot|`` that the unknown beam disturbance adds at the end of a sample."""
    s = model.plant_scale
    row = model.Ac[3] * s
    direct = float(np.abs(model.Bc_w[3]) @ w_box)
    via_state = 0.0
    for sgn in (1.0, -1.0):
        r = linprog(-sgn * row, A_ub=res.W_A, b_ub=res.W_b, bounds=[(None, None)] * row.size,
                    method="highs")
        if r.status == 0:
            via_state = max(via_state, -r.fun)
    return d * (direct + via_state)


def beam_problem(
    cp,
    bank: SwitchedBank,
    alloc: Allocation,
    v_max: float,
    a_max: float,
    f_bar: float,
    w_contract: float,
    beam_margin: tuple[float, float],
) -> AxisProblem:
    """The beam-axes set problem, one model per segment sharing one set.

    Parameters
    ----------
    cp : ControlParams
    bank : SwitchedBank
    alloc : Allocation
    v_max, a_max : float
        Reference limits of the beam axis [m/s], [m/s^2].
    f_bar : float
        Bound on the known head force ``|f_x|`` [N].
    w_contract : float
        The promise ``|d theta_ddot| <= w_contract`` [m/s^2].
    beam_margin : (float, float)
        Unknown generalised forces ``(F_d1 [N], F_d2 [N m])`` before Coulomb friction.
    """
    w_box = np.array(
        [
            beam_margin[0] + cp.coulomb_y1 + cp.coulomb_y2,
            beam_margin[1] + cp.L * (cp.coulomb_y1 + cp.coulomb_y2),
        ]
    )
    q_um = cp.encoder_m / UM
    extra = np.array([q_um, 0.0, q_um / cp.L / 1.0, 0.0])  # theta from two encoders: q/L [urad]
    systems, residuals = [], []
    w_marg = 0.0
    for mdl in bank.beams:
        res = residual_set(mdl, w_box, extra=extra)
        w_marg = max(w_marg, _theta_ddot_w_margin(mdl, res, w_box, cp.d))
        residuals.append((mdl, res))
    lim = w_contract - w_marg
    if lim <= 0:
        raise NotCertifiableError(
            f"the beam disturbance alone moves d*theta_ddot by {w_marg:.3g} m/s^2, more than "
            f"the contract w_contract = {w_contract:.3g} m/s^2"
        )
    U_A = np.vstack([np.eye(2), -np.eye(2)])
    U_b = np.full(4, cp.iy_max)
    for mdl, res in residuals:
        Yz, Yu, Ya = theta_ddot_rows(mdl, cp.d)
        systems.append(
            LinearSystem(
                F=mdl.F,
                G=mdl.G,
                E_a=mdl.E_a,
                a_max=np.array([a_max, f_bar]),
                E_w=mdl.E_w,
                W_A=res.W_A,
                W_b=res.W_b,
                U_A=U_A,
                U_b=U_b,
                Y_z=np.vstack([Yz, -Yz]),
                Y_u=np.vstack([Yu, -Yu]),
                Y_a=np.vstack([Ya, -Ya]),
                Y_b=np.full(4, lim),
            )
        )
    g = bank.grid
    ey = alloc.eps_y_set / UM
    # |z0 - x theta| <= ey for x in {lo, hi}; x [m] * theta [urad] = um
    rows, rhs = [], []
    for x in (g.lo, g.hi):
        r = np.zeros(5)
        r[0] = 1.0
        r[1] = -x
        rows += [r, -r]
        rhs += [ey, ey]
    Sb_A, Sb_b = _box_rows([1, 2, 3], [alloc.theta_level / UM, (v_max + 0.5) / MM_S, 200.0], 5)
    S_A = np.vstack([np.array(rows), Sb_A])
    S_b = np.concatenate([rhs, Sb_b])
    C_A, C_b = _box_rows([4], [v_max / MM_S], 5)
    centre = bank.beams[len(bank.beams) // 2]
    r = (10.0 / cp.iy_max) ** 2
    K, K_a = tracking_gain(centre, 2, 4, np.diag([1.0, 1.0, 1e-2, 1e-2]), np.eye(2) * r)
    return AxisProblem(
        axis="y",
        models=tuple(bank.beams),
        systems=tuple(systems),
        residuals=tuple(r for _, r in residuals),
        S_A=S_A,
        S_b=S_b,
        C_A=C_A,
        C_b=C_b,
        K=K,
        K_a=K_a,
        gain_design=(
            len(bank.beams) // 2, 2, 4, np.diag([1.0, 1.0, 1e-2, 1e-2]), np.eye(2) * r
        ),
        info={
            "w_box_N_Nm": w_box.tolist(),
            "f_bar_N": f_bar,
            "a_max": a_max,
            "v_max": v_max,
            "theta_ddot_limit_m_s2": lim,
            "theta_ddot_w_margin_m_s2": w_marg,
        },
    )


# ---- computation -------------------------------------------------------------------------


@dataclass(frozen=True)
class AxisSet:
    """One axis' verified set ``C ∩ P`` with the problem it solves.

    Attributes
    ----------
    problem : AxisProblem
    A, b : ndarray
        Facets of ``P`` (scaled units, normalised rows).
    algorithm : str
    status : str
    iterations : int
    facets : tuple of int
        Facet count after each iteration.
    wall_time_s : float
        Computation time [s].
    verification : dict
        The independent verifier's result (``passed``, ``worst_margin``, ``n_lps``...).
    extents : dict
        ``max |z_i|`` over ``C ∩ P`` per coordinate name (scaled units).
    """

    problem: AxisProblem
    A: np.ndarray
    b: np.ndarray
    algorithm: str
    status: str
    iterations: int
    facets: tuple
    wall_time_s: float
    verification: dict
    extents: dict

    @property
    def n_facets(self) -> int:
        """Facets of ``P``."""
        return int(self.b.size)

    def contains(self, z: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether a reduced state lies in ``C ∩ P`` (scaled units)."""
        z = np.asarray(z, float)
        A, b = self.A, self.b
        ok = np.all(A @ z <= b + tol * np.maximum(1.0, np.abs(b)))
        pc = self.problem
        return bool(ok and np.all(pc.C_A @ z <= pc.C_b + tol * np.maximum(1.0, np.abs(pc.C_b))))


def _lp_max(c: np.ndarray, A: np.ndarray, b: np.ndarray) -> float:
    r = linprog(-c, A_ub=A, b_ub=b, bounds=[(None, None)] * c.size, method="highs")
    if r.status != 0:
        raise NotCertifiableError(f"extent LP failed: {r.message}")
    return float(-r.fun)


def set_extent(A: np.ndarray, b: np.ndarray, C_A: np.ndarray, C_b: np.ndarray, c: np.ndarray):
    """``max |c' z|`` over ``{A z <= b} ∩ {C_A z <= C_b}``."""
    AA = np.vstack([A, C_A])
    bb = np.concatenate([b, C_b])
    return max(_lp_max(c, AA, bb), _lp_max(-c, AA, bb))


def compute_axis(
    problem: AxisProblem, algorithm: str, grow_iterations: int, verify_set: bool = True
) -> AxisSet:
    """Compute and independently verify one axis' set.

    Parameters
    ----------
    problem : AxisProblem
    algorithm : str
        ``"rpi"``, ``"grow"`` (RPI seed, then inside-out growth) or ``"max"``.
    grow_iterations : int
        Growth iterations for ``"grow"``.

    Raises
    ------
    NotCertifiableError
        When no verified set results.
    """
    from invariant_sets.polytope import Polytope

    S = Polytope(problem.S_A, problem.S_b)
    C = Polytope(problem.C_A, problem.C_b)
    all_systems = list(problem.systems)
    # Compute with a few models (the ends and the middle of the head range), verify with all:
    # the verifier is the arbiter, and a model that fails it is added before recomputing.
    n_mod = len(all_systems)
    active = sorted({0, n_mod // 2, n_mod - 1})
    t0 = time.perf_counter()
    rounds = 0
    while True:
        rounds += 1
        res = _compute_once(problem, active, S, C, algorithm,
                            grow_iterations)
        P = res.P.minimal(C)
        A, b = np.array(P.A), np.array(P.b)
        if not verify_set:
            # existence trials of the tolerance search only: nothing unverified is ever stored
            ver = {"passed": True, "worst_margin": float("nan"), "message": "not verified"}
            break
        ver = verify(problem, A, b)
        if ver["passed"] or len(active) == n_mod:
            break
        bad = ver.get("worst_model")
        if bad is None or bad in active:
            break
        active = sorted(set(active) | {int(bad)})
    wall = time.perf_counter() - t0
    if not ver["passed"]:
        raise NotCertifiableError(
            f"{problem.axis}-axis set failed independent verification: {ver['message']} "
            f"(worst margin {ver['worst_margin']})"
        )
    ver = ver | {"models_in_computation": active, "computation_rounds": rounds}
    names = problem.models[0].state_names
    extents = {
        nm: set_extent(A, b, problem.C_A, problem.C_b, np.eye(len(names))[i])
        for i, nm in enumerate(names)
    }
    return AxisSet(
        problem=problem,
        A=A,
        b=b,
        algorithm=res.algorithm,
        status=res.status,
        iterations=res.iterations,
        facets=tuple(res.facets),
        wall_time_s=wall,
        verification=ver,
        extents=extents,
    )


def _compute_once(
    problem: AxisProblem, active: list[int], S, C, algorithm: str, grow_iterations: int
):
    from invariant_sets.rci import grow_rci, max_rci, rpi_inner

    systems = [problem.systems[i] for i in active]
    # The feedback is only a witness for the inner set: if the nominal LQR is too aggressive for
    # the input limits (or too soft for the disturbance), try softer and stiffer weightings; if
    # one gain for all models cannot hold them (a wide head range changes the coupling), give
    # each model its own gain and feedforward (the set stays one set, RCI for every model).
    seed = None
    if problem.gain_design:
        mi, vi, ri, Q, R = problem.gain_design
        for per_model in (False, True):
            for scale in (1.0, 10.0, 100.0, 1000.0, 0.1):
                if per_model:
                    gains = [tracking_gain(problem.models[i], vi, ri, Q, R * scale) for i in active]
                    K, K_a = [g[0] for g in gains], [g[1] for g in gains]
                else:
                    K, K_a = tracking_gain(problem.models[mi], vi, ri, Q, R * scale)
                seed = rpi_inner(systems, S, C, K=K, K_a=K_a)
                if seed.status == "converged":
                    seed.info["R_scale"] = scale
                    seed.info["per_model_gains"] = per_model
                    break
            if seed.status == "converged":
                break
    else:
        seed = rpi_inner(systems, S, C, K=problem.K, K_a=problem.K_a)
    res = seed
    if seed.status != "converged" and algorithm != "max":
        raise NotCertifiableError(
            f"{problem.axis}-axis: no inner invariant set for these tolerances "
            f"({seed.status}: {seed.message})"
        )
    if algorithm == "grow" and grow_iterations > 0:
        grown = grow_rci(systems, S, seed, C=C, max_iter=grow_iterations, time_budget_s=120.0)
        if grown.rci and grown.status in ("converged", "stopped"):
            res = grown
    elif algorithm == "max":
        res = max_rci(systems, S, C=C)
        if not res.rci:
            raise NotCertifiableError(f"{problem.axis}-axis: maximal RCI iteration: {res.message}")
    return res


def verify(problem: AxisProblem, A: np.ndarray, b: np.ndarray) -> dict:
    """Run the independent verifier on every model of the axis."""
    from invariant_sets.verify import verify_rci

    out = verify_rci(
        A, b, list(problem.systems), problem.C_A, problem.C_b, problem.S_A, problem.S_b
    )
    return out.to_dict() | {"wall_time_s": float(out.wall_time_s)}


@dataclass(frozen=True)
class Consistency:
    """Whether each assumption one axis' set makes about the other holds, with the numbers.

    Attributes
    ----------
    checks : dict
        ``name -> {"assumed": x, "implied": y, "ok": bool, "unit": str}``.
    """

    checks: dict

    @property
    def ok(self) -> bool:
        """All assumptions hold."""
        return all(c["ok"] for c in self.checks.values())


@dataclass(frozen=True)
class SetPair:
    """The verified head and beam sets of a scenario, and what they certify.

    Attributes
    ----------
    head, beam : AxisSet
    allocation : Allocation
    bounds : CertifiedBounds
    consistency : Consistency
    key : str
        Hash of everything that went into the computation (cache key).
    """

    head: AxisSet
    beam: AxisSet
    allocation: Allocation
    bounds: CertifiedBounds
    consistency: Consistency
    key: str
    grid: SegmentGrid


def design_inputs(scenario, machine) -> dict:
    """Everything the set computation depends on, as plain data (for the cache key)."""
    cp = machine.control_params()
    return {
        "schema": SCHEMA_VERSION,
        "toolbox": __version__,
        "machine": asdict(cp),
        "Ts": scenario.Ts,
        "feed": asdict(scenario.feed),
        "tolerance": asdict(scenario.tolerance),
        "sets": asdict(scenario.sets),
    }


def design_key(scenario, machine) -> str:
    """SHA-256 of :func:`design_inputs`."""
    import hashlib

    blob = json.dumps(design_inputs(scenario, machine), sort_keys=True, default=float).encode()
    return hashlib.sha256(blob).hexdigest()


def compute_pair(
    scenario, machine, eps_x=None, eps_y=None, progress=None, verify_sets: bool = True
) -> SetPair:
    """Compute, verify and cross-check the head and beam sets of a scenario.

    Parameters
    ----------
    scenario : Scenario
    machine : Machine
    eps_x, eps_y : float, optional
        Override the scenario's tracking tolerances [m] (used by the tolerance search).
    progress : callable, optional
        ``progress(message)`` for long steps.

    Raises
    ------
    NotCertifiableError
        When a set does not exist for the tolerances, fails verification, or the axes'
        assumptions about each other do not hold.
    """
    say = progress or (lambda msg: None)
    cp = machine.control_params()
    st = scenario.sets
    tol = scenario.tolerance
    ex = tol.eps_x if eps_x is None else eps_x
    ey = tol.eps_y if eps_y is None else eps_y
    grid = SegmentGrid(st.seg_lo, st.seg_hi, st.seg_count)
    x_abs = max(abs(grid.lo), abs(grid.hi))
    alloc = allocate(ex, ey, st.theta_level, cp.d, cp.L, cp.encoder_m, x_abs)
    bank = SwitchedBank.build(cp, scenario.Ts, grid)
    v_x, v_y = scenario.feed.v_max
    a_x, a_y = scenario.feed.a_max
    w_head = st.w_contract + st.head_margin + cp.coulomb_x / cp.Me
    say("head-axis set")
    head = compute_axis(head_problem(cp, bank.head, alloc, v_x, a_x, w_head), st.algorithm,
                        st.grow_iterations, verify_sets)
    v_head_max = head.extents["x_dot_m"] * MM_S
    f_bar = cp.kx * cp.ix_max + cp.bx * v_head_max
    say(f"beam-axes set ({grid.count} segment models)")
    beam = compute_axis(
        beam_problem(cp, bank, alloc, v_y, a_y, f_bar, st.w_contract, st.beam_margin),
        st.algorithm,
        st.grow_iterations,
        verify_sets,
    )
    consistency = check_consistency(cp, grid, head, beam, st)
    if not consistency.ok:
        bad = [k for k, c in consistency.checks.items() if not c["ok"]]
        raise NotCertifiableError(
            "the axes' sets make assumptions about each other that do not hold: " + ", ".join(bad)
        )
    # ey extent: max |z0 - x theta| at both ends of the range
    ey_max = 0.0
    for x in (grid.lo, grid.hi):
        c = np.zeros(5)
        c[0], c[1] = 1.0, -x
        ey_max = max(ey_max, set_extent(beam.A, beam.b, beam.problem.C_A, beam.problem.C_b, c))
    bounds = certified_bounds(
        e_head_max=head.extents["e_x"] * UM,
        theta_set_max=beam.extents["theta"] * UM,
        ey_set_max=ey_max * UM,
        d=cp.d,
        L=cp.L,
        q=cp.encoder_m,
        x_abs_max=x_abs,
    )
    return SetPair(
        head=head,
        beam=beam,
        allocation=alloc,
        bounds=bounds,
        consistency=consistency,
        key=design_key(scenario, machine),
        grid=grid,
    )


def check_consistency(cp, grid: SegmentGrid, head: AxisSet, beam: AxisSet, st) -> Consistency:
    """Bound the terms each axis charged to its margins from the other axis' computed set.

    Head margin covers ``|x_m| theta_dot^2 + |y_ddot_N| |sin theta|``; the beam margin covers the
    segment mismatch ``Me |x_m - x_bar_m| (|theta_ddot|, |y_ddot_N|)``, the Coriolis terms
    ``2 Me |x_dot_m theta_dot| (1 + |x_m|)``, ``Me d theta_dot^2``, ``Me |sin theta| |x_ddot_m|``
    and the variation of the held head force ``bx |x_ddot_m| Ts`` (times ``d`` on the torque).
    """
    x_abs = max(abs(grid.lo), abs(grid.hi))
    half_seg = 0.5 * (grid.hi - grid.lo) / grid.count
    th = beam.extents["theta"] * UM
    thd = beam.extents["theta_dot"] * MM_S
    xd = head.extents["x_dot_m"] * MM_S
    ydd = (2 * cp.ky * cp.iy_max + (cp.by1 + cp.by2) * 1.0) / cp.Mt  # drive authority bound
    xdd = (cp.kx * cp.ix_max + cp.bx * xd) / cp.Me + st.w_contract
    thdd = st.w_contract / cp.d
    head_terms = x_abs * thd**2 + ydd * abs(math.sin(th))
    f1 = cp.Me * half_seg * thdd + 2 * cp.Me * xd * thd + cp.Me * cp.d * thd**2 + cp.Me * th * xdd
    f2 = (
        cp.Me * half_seg * ydd
        + 2 * cp.Me * xd * thd * x_abs
        + cp.Me * (2 * x_abs * half_seg) * thdd
        + cp.d * cp.bx * xdd * head.problem.models[0].Ts
    )
    checks = {
        "head margin >= nonlinear terms": {
            "assumed": st.head_margin, "implied": head_terms, "unit": "m/s^2",
            "ok": head_terms <= st.head_margin,
        },
        "beam margin F_d1 >= nonlinear terms": {
            "assumed": st.beam_margin[0], "implied": f1, "unit": "N",
            "ok": f1 <= st.beam_margin[0],
        },
        "beam margin F_d2 >= nonlinear terms": {
            "assumed": st.beam_margin[1], "implied": f2, "unit": "N m",
            "ok": f2 <= st.beam_margin[1],
        },
    }
    return Consistency(checks=checks)


# ---- the bank on disk -----------------------------------------------------------------------


def _pair_metadata(pair: SetPair, scenario, machine) -> dict:
    def axis_meta(ax: AxisSet) -> dict:
        return {
            "algorithm": ax.algorithm,
            "status": ax.status,
            "iterations": ax.iterations,
            "facets_per_iteration": list(ax.facets),
            "n_facets": ax.n_facets,
            "wall_time_s": ax.wall_time_s,
            "extents": ax.extents,
            "verification": ax.verification,
            "info": ax.problem.info,
        }

    g = pair.grid
    adjacency = [[s, s + 1] for s in range(g.count - 1)]
    return {
        "design_key": pair.key,
        "design_inputs": design_inputs(scenario, machine),
        "scenario": scenario.name,
        "machine": machine.name,
        "grid": {"lo": g.lo, "hi": g.hi, "count": g.count, "edges": g.edges.tolist()},
        "allocation": asdict(pair.allocation),
        "bounds": asdict(pair.bounds),
        "consistency": pair.consistency.checks,
        "head": axis_meta(pair.head),
        "beam": axis_meta(pair.beam),
        # One beam set shared by every segment model: the set each segment hands over to is the
        # same set, verified for each model, so every adjacent pair is switching-safe.
        "switching": {
            "method": "one beam set verified for every segment model",
            "adjacency_pairs_checked": adjacency,
            "verified": bool(pair.beam.verification["passed"]),
        },
    }


def save_pair(pair: SetPair, directory: str | Path, scenario, machine) -> dict:
    """Write the pair as a certificate bank (one file per model) with a manifest, atomically."""
    from invariant_sets.certificate import write_bank
    from invariant_sets.polytope import Polytope

    entries = []
    for ax in (pair.head, pair.beam):
        pb = ax.problem
        P = Polytope(ax.A, ax.b)
        S = Polytope(pb.S_A, pb.S_b)
        C = Polytope(pb.C_A, pb.C_b)
        for i, (mdl, sys_i) in enumerate(zip(pb.models, pb.systems, strict=True)):
            name = "head" if pb.axis == "x" else f"beam_seg{i:02d}"
            seg = None
            if pb.axis == "y":
                e = pair.grid.edges
                seg = [float(e[i]), float(e[i + 1])]
            entries.append(
                {
                    "name": name,
                    "P": P,
                    "system": sys_i,
                    "S": S,
                    "C": C,
                    "coordinates": list(mdl.state_names),
                    "units": list(mdl.state_units),
                    "metadata": {
                        "axis": pb.axis,
                        "segment": i if pb.axis == "y" else None,
                        "segment_interval_m": seg,
                        "x_bar_m": mdl.x_bar_m,
                        "inputs": list(mdl.input_names),
                        "input_units": list(mdl.input_units),
                        "known_inputs": list(mdl.known_names),
                        "known_units": list(mdl.known_units),
                        "disturbance": list(mdl.residual_names),
                        "disturbance_units": list(mdl.residual_units),
                        "design_key": pair.key,
                        "scenario": scenario.name,
                        "machine": machine.name,
                        "Ts_s": mdl.Ts,
                    },
                    "algorithm": ax.algorithm,
                    "verification": ax.verification,
                }
            )
    return write_bank(directory, entries, bank_metadata=_pair_metadata(pair, scenario, machine))


def _problems_for(scenario, machine, meta: dict):
    """Rebuild the axis problems from the scenario and compare them with what the bank stored."""
    cp = machine.control_params()
    st = scenario.sets
    grid = SegmentGrid(st.seg_lo, st.seg_hi, st.seg_count)
    alloc = Allocation(**meta["allocation"])
    bank = SwitchedBank.build(cp, scenario.Ts, grid)
    v_x, v_y = scenario.feed.v_max
    a_x, a_y = scenario.feed.a_max
    head = head_problem(cp, bank.head, alloc, v_x, a_x, meta["head"]["info"]["w_head_m_s2"])
    beam = beam_problem(cp, bank, alloc, v_y, a_y, meta["beam"]["info"]["f_bar_N"],
                        st.w_contract, st.beam_margin)
    return grid, alloc, head, beam


def load_pair(directory: str | Path, scenario, machine) -> SetPair:
    """Load a bank written by :func:`save_pair` for this scenario and machine.

    Raises
    ------
    CacheError
        The bank is corrupted, of another schema, or stale (computed for other inputs).
    """
    from invariant_sets.certificate import CertificateError, read_bank

    try:
        bank = read_bank(directory)
    except CertificateError as exc:
        raise CacheError(str(exc)) from None
    meta = bank.manifest.get("bank_metadata") or bank.manifest.get("metadata") or {}
    key = design_key(scenario, machine)
    if meta.get("design_key") != key:
        raise CacheError(
            f"{directory}: stale set bank (built for design {str(meta.get('design_key'))[:12]}, "
            f"this scenario needs {key[:12]}); rebuild it with `mpc-gantry sets build`"
        )
    grid, alloc, hp, bp = _problems_for(scenario, machine, meta)
    certs = {c.metadata["caller"]["axis"] + str(c.metadata["caller"]["segment"]): c
             for c in bank.certificates}
    axes = []
    for pb, m in ((hp, meta["head"]), (bp, meta["beam"])):
        idx = [None] if pb.axis == "x" else list(range(len(pb.systems)))
        first = None
        for i, sys_i in zip(idx, pb.systems, strict=True):
            c = certs.get(pb.axis + str(i))
            if c is None:
                raise CacheError(f"{directory}: the bank lacks the {pb.axis}-axis set {i}")
            for name in ("F", "G", "E_a", "E_w", "W_A", "W_b", "U_A", "U_b", "a_max"):
                if not np.allclose(c.arrays[name], getattr(sys_i, name), rtol=1e-10, atol=1e-12):
                    raise CacheError(
                        f"{c.path}: stored {name} differs from the model this toolbox builds "
                        "(stale or edited bank); rebuild it with `mpc-gantry sets build`"
                    )
            if first is None:
                first = c
            elif not (np.array_equal(c.arrays["A"], first.arrays["A"])
                      and np.array_equal(c.arrays["b"], first.arrays["b"])):
                raise CacheError(f"{c.path}: the shared beam set differs between segments")
        axes.append(
            AxisSet(
                problem=pb,
                A=first.arrays["A"],
                b=first.arrays["b"],
                algorithm=m["algorithm"],
                status=m["status"],
                iterations=m["iterations"],
                facets=tuple(m["facets_per_iteration"]),
                wall_time_s=m["wall_time_s"],
                verification=m["verification"],
                extents=m["extents"],
            )
        )
    return SetPair(
        head=axes[0],
        beam=axes[1],
        allocation=alloc,
        bounds=CertifiedBounds(**meta["bounds"]),
        consistency=Consistency(checks=meta["consistency"]),
        key=key,
        grid=grid,
    )


def default_cache_dir() -> Path:
    """Where set banks are cached: ``$MPC_GANTRY_CACHE`` or ``~/.cache/mpc-gantry/sets``."""
    import os

    root = os.environ.get("MPC_GANTRY_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "mpc-gantry" / "sets"


def get_pair(scenario, machine, cache_dir: str | Path | None = None, progress=None,
             rebuild: bool = False) -> tuple[SetPair, str]:
    """The verified set pair of a scenario, from the cache when nothing changed.

    Returns
    -------
    pair : SetPair
    origin : str
        ``"cache"`` or ``"built"`` (and why a cached bank was refused, if it was).
    """
    cache = Path(cache_dir) if cache_dir else default_cache_dir()
    key = design_key(scenario, machine)
    d = cache / f"{scenario.name}-{key[:16]}"
    note = ""
    if d.exists() and not rebuild:
        try:
            return load_pair(d, scenario, machine), "cache"
        except CacheError as exc:
            note = f" (cached bank refused: {exc})"
    pair = compute_pair(scenario, machine, progress=progress)
    d.parent.mkdir(parents=True, exist_ok=True)
    save_pair(pair, d, scenario, machine)
    return pair, "built" + note
