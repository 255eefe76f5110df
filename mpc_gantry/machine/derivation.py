"""Symbolic (sympy) derivation of the high-fidelity gantry equations of motion.

The plant of :mod:`mpc_gantry.machine.plant` integrates equations that are *derived* here from
energies and generalised forces, never transcribed from the papers (whose printed equations came
through PDF conversion). The tests compare the derived terms with the printed ones term by term.

Two Lagrangians are written in Yuan's coordinates ``q = (x_m, y_N, theta)``:

``drives="rigid"`` (Yuan 2019, Y(1)-(3))
    The drive carriages are rigidly attached to the beam at ``-/+ L`` (Y's P1, P2), so they also
    move sideways by ``L sin(theta) theta_dot``; their kinetic energy is
    ``M_i/2 (y_N_dot^2 -/+ 2 L cos(theta) y_N_dot theta_dot + L^2 theta_dot^2)``.
``drives="guided"`` (Garcia-Herreros 2013, G(3))
    The carriages move only along their guides (the flexible joint takes up the rest), with
    velocity ``y_i_dot = y_N_dot -/+ L cos(theta) theta_dot``; their kinetic energy has
    ``L^2 cos^2(theta)`` instead of ``L^2``. The difference is O(theta^2 theta_dot^2).

Common to both: beam centre O' at ``(0, y_N)`` with inertia ``I_N``, head/payload at ``(x_m, -d)``
in the beam frame (Y's P_e) with inertia ``J_h`` (0 for Yuan), potential
``k_r theta^2 + k_s L^2 (1 - cos theta)^2`` (``k_s = 0`` for Garcia), Rayleigh dissipation
``D = (b_x v_x^2 + b_y1 v_1^2 + b_y2 v_2^2 + c_theta theta_dot^2) / 2`` on the slip velocities
``v_x = x_m_dot``, ``v_i = d/dt (y_N -/+ L sin theta)`` (the exact drive velocities, which is how
Y(5)-(6) must be read), drive forces ``k_x u_x``, ``k_y u_i`` and Coulomb forces
``-f_c sgn(v)`` acting along those slip velocities (virtual work gives the generalised forces).

Garcia's native model in ``(X, Theta, Y)`` is derived separately from G's kinematics so that it
can be checked against G(3)-(6) and, in the simplified limit, against G(12)-(15).

The numeric plant uses a module generated from these expressions once
(:func:`write_generated_module`), so importing the plant never runs sympy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import sympy as sp

__all__ = [
    "PARAM_NAMES",
    "sgn",
    "LagrangianModel",
    "EquationsOfMotion",
    "yuan_coordinates_model",
    "garcia_native_model",
    "equations_of_motion",
    "linearisation",
    "generate_module_source",
    "write_generated_module",
]

#: Parameter names of the Yuan-coordinate model, in the order of the generated factories.
PARAM_NAMES: tuple[str, ...] = (
    "Me", "M1", "M2", "Mn", "I_N", "J_h", "L", "d", "b_x", "b_y1", "b_y2", "c_theta", "k_r",
    "k_s", "k_x", "k_y", "f_cx", "f_c1", "f_c2",
)

#: Sign function of the Coulomb friction; replaced by a regularisation in the generated code.
sgn = sp.Function("sgn")


@dataclass(frozen=True)
class LagrangianModel:
    """Energies and generalised forces of a mechanical model.

    Attributes
    ----------
    q, qd, u : tuple of sympy.Symbol
        Generalised coordinates, their rates and the inputs.
    params : dict of str to sympy.Symbol
        Parameter symbols by name.
    T, V, D : sympy.Expr
        Kinetic energy [J], potential energy [J], Rayleigh dissipation function [W/2].
    Q_ext : tuple of sympy.Expr
        Generalised forces of inputs and Coulomb friction (not of D).
    slip : tuple of sympy.Expr
        Slip velocities on which the actuators and the friction act [m/s].
    """

    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    u: tuple[sp.Symbol, ...]
    params: dict[str, sp.Symbol]
    T: sp.Expr
    V: sp.Expr
    D: sp.Expr
    Q_ext: tuple[sp.Expr, ...]
    slip: tuple[sp.Expr, ...]


@dataclass(frozen=True)
class EquationsOfMotion:
    """``M(q) q_dd + h(q, q_d) = Q(q, q_d, u)``.

    Attributes
    ----------
    model : LagrangianModel
    M : sympy.Matrix
        Mass matrix, the Hessian of T in q_d.
    h_cor : sympy.Matrix
        Coriolis/centripetal terms ``d/dt(dT/dq_d) - M q_dd - dT/dq``.
    h_pot : sympy.Matrix
        Potential gradient ``dV/dq``.
    Q : sympy.Matrix
        All non-conservative generalised forces: ``Q_ext - dD/dq_d``.
    """

    model: LagrangianModel
    M: sp.Matrix
    h_cor: sp.Matrix
    h_pot: sp.Matrix
    Q: sp.Matrix

    @property
    def h(self) -> sp.Matrix:
        """Coriolis/centripetal plus potential terms."""
        return self.h_cor + self.h_pot

    def rhs(self) -> sp.Matrix:
        """``Q - h``, so that ``M q_dd = rhs``."""
        return self.Q - self.h


def _rate(expr: sp.Expr, q: Sequence[sp.Symbol], qd: Sequence[sp.Symbol]) -> sp.Expr:
    """Time derivative of an expression of q only."""
    return sum((sp.diff(expr, qi) * qdi for qi, qdi in zip(q, qd, strict=True)), sp.S.Zero)


def _forces_from_slip(
    slip: Sequence[sp.Expr], forces: Sequence[sp.Expr], qd: Sequence[sp.Symbol]
) -> list[sp.Expr]:
    """Virtual work: a force F along a slip velocity v (linear in q_d) gives F dv/dq_d."""
    return [
        sum((f * sp.diff(v, qdj) for v, f in zip(slip, forces, strict=True)), sp.S.Zero)
        for qdj in qd
    ]


def yuan_coordinates_model(drives: str = "rigid") -> LagrangianModel:
    """Lagrangian of the H-gantry in Yuan's coordinates ``(x_m, y_N, theta)``.

    Parameters
    ----------
    drives : {"rigid", "guided"}
        Kinematics of the drive carriages (see the module docstring).

    Returns
    -------
    LagrangianModel
    """
    if drives not in ("rigid", "guided"):
        raise ValueError(f"drives={drives!r}: allowed 'rigid' or 'guided'")
    x, y, th = q = sp.symbols("x_m y_N theta", real=True)
    qd = sp.symbols("xd_m yd_N thetad", real=True)
    u = sp.symbols("u_x u_1 u_2", real=True)
    p = {n: sp.Symbol(n, real=True) for n in PARAM_NAMES}
    L, d = p["L"], p["d"]
    qv = sp.Matrix(q)
    qdv = sp.Matrix(qd)

    def vel(P: sp.Matrix) -> sp.Matrix:
        return P.jacobian(qv) * qdv

    l_ = sp.Symbol("l", real=True)  # carriage half-length: a constant offset, no dynamics
    P1 = sp.Matrix([-L * sp.cos(th) - l_, y - L * sp.sin(th)])
    P2 = sp.Matrix([L * sp.cos(th) + l_, y + L * sp.sin(th)])
    PN = sp.Matrix([0, y])
    Pe = sp.Matrix([x * sp.cos(th) + d * sp.sin(th), y + x * sp.sin(th) - d * sp.cos(th)])
    v1 = _rate(P1[1], q, qd)
    v2 = _rate(P2[1], q, qd)
    if drives == "rigid":
        V1, V2 = vel(P1), vel(P2)
        T_drives = p["M1"] * (V1.T * V1)[0] / 2 + p["M2"] * (V2.T * V2)[0] / 2
    else:
        T_drives = p["M1"] * v1**2 / 2 + p["M2"] * v2**2 / 2
    Ve, VN = vel(Pe), vel(PN)
    T = (
        T_drives
        + p["Mn"] * (VN.T * VN)[0] / 2
        + p["Me"] * (Ve.T * Ve)[0] / 2
        + (p["I_N"] + p["J_h"]) * qd[2] ** 2 / 2
    )
    V = p["k_r"] * th**2 + p["k_s"] * L**2 * (1 - sp.cos(th)) ** 2
    slip = (qd[0], v1, v2)
    D = (p["b_x"] * slip[0] ** 2 + p["b_y1"] * v1**2 + p["b_y2"] * v2**2
         + p["c_theta"] * qd[2] ** 2) / 2
    forces = (
        p["k_x"] * u[0] - p["f_cx"] * sgn(slip[0]),
        p["k_y"] * u[1] - p["f_c1"] * sgn(v1),
        p["k_y"] * u[2] - p["f_c2"] * sgn(v2),
    )
    Q_ext = tuple(sp.expand(e) for e in _forces_from_slip(slip, forces, qd))
    return LagrangianModel(q, qd, u, p, sp.expand(T), V, sp.expand(D), Q_ext, slip)


def garcia_native_model() -> LagrangianModel:
    """Garcia's model in its own coordinates ``(X, Theta, Y)`` from G's kinematics.

    Actuator i sits on its guide at ``X_i = X +/- sin(Theta) L_b/2`` (G(2)); the cross-arm centre
    moves with X; the payload is at ``(X, 0) + Y e_b - d e_n`` with ``e_b = (-sin, cos)``,
    ``e_n = (cos, sin)`` (this placement reproduces G(3)). Inputs are the forces
    ``(F_1, F_2, F_Y)`` [N].

    Returns
    -------
    LagrangianModel
    """
    X, Th, Y = q = sp.symbols("X Theta Y", real=True)
    qd = sp.symbols("Xd Thetad Yd", real=True)
    u = sp.symbols("F_1 F_2 F_Y", real=True)
    names = ("m_b", "m_h", "m_1", "m_2", "J_b", "J_h", "c_g1", "c_g2", "c_y", "c_b1", "c_b2",
             "c_c1", "c_c2", "c_cy", "k_b1", "k_b2", "L_b", "d")
    p = {n: sp.Symbol(n, real=True) for n in names}
    Lb, d = p["L_b"], p["d"]
    X1 = X + sp.sin(Th) * Lb / 2
    X2 = X - sp.sin(Th) * Lb / 2
    e_b = sp.Matrix([-sp.sin(Th), sp.cos(Th)])
    e_n = sp.Matrix([sp.cos(Th), sp.sin(Th)])
    Ph = sp.Matrix([X, 0]) + Y * e_b - d * e_n
    Vh = Ph.jacobian(sp.Matrix(q)) * sp.Matrix(qd)
    v1, v2 = _rate(X1, q, qd), _rate(X2, q, qd)
    T = (p["m_1"] * v1**2 / 2 + p["m_2"] * v2**2 / 2 + p["m_b"] * qd[0] ** 2 / 2
         + p["J_b"] * qd[1] ** 2 / 2 + p["m_h"] * (Vh.T * Vh)[0] / 2 + p["J_h"] * qd[1] ** 2 / 2)
    V = (p["k_b1"] + p["k_b2"]) * Th**2 / 2
    D = (p["c_g1"] * v1**2 + p["c_g2"] * v2**2 + (p["c_b1"] + p["c_b2"]) * qd[1] ** 2
         + p["c_y"] * qd[2] ** 2) / 2
    slip = (v1, v2, qd[2])
    forces = (u[0] - p["c_c1"] * sgn(v1), u[1] - p["c_c2"] * sgn(v2),
              u[2] - p["c_cy"] * sgn(qd[2]))
    Q_ext = tuple(sp.expand(e) for e in _forces_from_slip(slip, forces, qd))
    return LagrangianModel(q, qd, u, p, sp.expand(T), V, sp.expand(D), Q_ext, slip)


def equations_of_motion(model: LagrangianModel) -> EquationsOfMotion:
    """Lagrange's equations ``d/dt(dL/dq_d) - dL/dq + dD/dq_d = Q_ext``.

    Parameters
    ----------
    model : LagrangianModel

    Returns
    -------
    EquationsOfMotion
    """
    q, qd, T = model.q, model.qd, model.T
    M = sp.hessian(T, qd).applyfunc(sp.simplify)
    h_cor = []
    for qdj, qj in zip(qd, q, strict=True):
        p_j = sp.diff(T, qdj)
        term = sum((sp.diff(p_j, qk) * qdk for qk, qdk in zip(q, qd, strict=True)), sp.S.Zero)
        h_cor.append(sp.simplify(sp.expand(term - sp.diff(T, qj))))
    h_pot = [sp.simplify(sp.diff(model.V, qj)) for qj in q]
    Q = [sp.expand(Qe - sp.diff(model.D, qdj)) for Qe, qdj in zip(model.Q_ext, qd, strict=True)]
    return EquationsOfMotion(model, M, sp.Matrix(h_cor), sp.Matrix(h_pot), sp.Matrix(Q))


def linearisation(
    eom: EquationsOfMotion,
) -> tuple[sp.Symbol, sp.Matrix, sp.Matrix, sp.Matrix, sp.Matrix]:
    """Linearise at ``q = (x_bar, 0, 0)``, ``q_d = 0``, ``u = 0`` with Coulomb friction removed.

    Valid for the Yuan-coordinate models, whose first coordinate is x_m.

    Parameters
    ----------
    eom : EquationsOfMotion
        Equations of a Yuan-coordinate model.

    Returns
    -------
    x_bar, M, C, K, B : sympy.Symbol and sympy.Matrix
        The operating-point symbol [m] and ``M q_dd + C q_d + K q = B u`` (3x3 each).
    """
    m = eom.model
    x_bar = sp.Symbol("x_bar", real=True)
    no_coulomb = {m.params[n]: 0 for n in ("f_cx", "f_c1", "f_c2")}
    f = (eom.Q - eom.h).subs(no_coulomb)
    op = {m.q[0]: x_bar, m.q[1]: 0, m.q[2]: 0}
    zero_rates = {qd: 0 for qd in m.qd}
    zero_u = {ui: 0 for ui in m.u}
    at = {**zero_rates, **zero_u}
    M0 = eom.M.subs(zero_rates).subs(op).applyfunc(sp.simplify)
    C0 = (-f.jacobian(sp.Matrix(m.qd))).subs(at).subs(op).applyfunc(sp.simplify)
    K0 = (-f.jacobian(sp.Matrix(m.q))).subs(at).subs(op).applyfunc(sp.simplify)
    B0 = f.jacobian(sp.Matrix(m.u)).subs(at).subs(op).applyfunc(sp.simplify)
    return x_bar, M0, C0, K0, B0


# ----------------------------------------------------------------------------- code generation

_HEADER = '''# ruff: noqa: E501
"""Numeric gantry equations, GENERATED by mpc_gantry.machine.derivation; do not edit.

Regenerate with ``python -m mpc_gantry.machine.derivation``; ``tests/test_plant.py`` checks this
file against a fresh sympy derivation. Each ``make_<drives>`` factory binds the parameters
(names in ``PARAM_NAMES``, SI units) and the Coulomb velocity scale ``v_s`` [m/s] (sign(v) is
replaced by tanh(v / v_s)) and returns plain-Python float closures.
"""

from collections.abc import Callable
from math import cos, sin, tanh
from typing import Any

__all__ = ["PARAM_NAMES", "make_rigid", "make_guided"]

PARAM_NAMES = {names!r}

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]
'''

_SOLVE = """    c00 = m11 * m22 - m12 * m12
    c01 = m02 * m12 - m01 * m22
    c02 = m01 * m12 - m02 * m11
    c11 = m00 * m22 - m02 * m02
    c12 = m01 * m02 - m00 * m12
    c22 = m00 * m11 - m01 * m01
    inv_det = 1.0 / (m00 * c00 + m01 * c01 + m02 * c02)
    return (
        (c00 * r0 + c01 * r1 + c02 * r2) * inv_det,
        (c01 * r0 + c11 * r1 + c12 * r2) * inv_det,
        (c02 * r0 + c12 * r1 + c22 * r2) * inv_det,
    )
"""


class _Hoister:
    """Replace parameter-only subexpressions by constants computed once per factory call."""

    def __init__(self, params: set[sp.Symbol]):
        self.params = params
        self.consts: dict[sp.Expr, sp.Symbol] = {}

    def _const(self, e: sp.Expr) -> sp.Expr:
        if e.is_Atom or not e.free_symbols:
            return e
        if e not in self.consts:
            self.consts[e] = sp.Symbol(f"p{len(self.consts)}")
        return self.consts[e]

    def hoist(self, e: sp.Expr) -> sp.Expr:
        if e.is_Atom:
            return e
        if e.free_symbols <= self.params:
            return self._const(e)
        if e.is_Add or e.is_Mul:
            fixed = [a for a in e.args if a.free_symbols <= self.params]
            rest = [self.hoist(a) for a in e.args if not a.free_symbols <= self.params]
            if len(fixed) > 1:
                fixed = [self._const(e.func(*fixed))]
            else:
                fixed = [self._const(a) for a in fixed]
            return e.func(*fixed, *rest)
        return e.func(*(self.hoist(a) for a in e.args))

    def lines(self, indent: str) -> str:
        from sympy.printing.pycode import pycode

        return "".join(
            f"{indent}{c} = {pycode(e, fully_qualified_modules=False)}\n"
            for e, c in self.consts.items()
        )


def _body(exprs: list[sp.Expr], names: list[str], indent: str) -> str:
    """Python statements that compute ``names = exprs`` with common subexpressions shared."""
    from sympy.printing.pycode import pycode

    subs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), optimizations="basic")
    lines = [f"{indent}{s} = {pycode(e, fully_qualified_modules=False)}" for s, e in subs]
    lines += [
        f"{indent}{n} = {pycode(e, fully_qualified_modules=False)}"
        for n, e in zip(names, reduced, strict=True)
    ]
    return "\n".join(lines) + "\n"


def _typed(names: str) -> str:
    """``"a, b"`` -> ``"a: float, b: float"`` (arguments of the generated functions)."""
    return ", ".join(f"{n.strip()}: float" for n in names.split(","))


def generate_module_source() -> str:
    """Source text of ``mpc_gantry/machine/generated.py`` (deterministic for a sympy version)."""
    out = [_HEADER.format(names=PARAM_NAMES)]
    v_s = sp.Symbol("v_s", positive=True)
    for drives in ("rigid", "guided"):
        eom = equations_of_motion(yuan_coordinates_model(drives))
        m = eom.model
        args = ", ".join(PARAM_NAMES)
        state = "x_m, y_N, theta, xd_m, yd_N, thetad"
        hoister = _Hoister(set(m.params.values()) | {v_s})
        hoist = hoister.hoist
        M = eom.M
        m_exprs = [hoist(M[i, j]) for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))]
        m_names = ["m00", "m01", "m02", "m11", "m12", "m22"]
        rhs = [hoist(e.replace(sgn, lambda a: sp.tanh(a / v_s))) for e in eom.rhs()]
        q_reg = [hoist(e.replace(sgn, lambda a: sp.tanh(a / v_s))) for e in eom.Q]
        _x_bar, M0, C0, K0, B0 = linearisation(eom)
        lin_exprs = [hoist(e) for e in (*M0, *C0, *K0, *B0)]
        lin_names = [f"{k}{i}{j}" for k in "MCKB" for i in range(3) for j in range(3)]
        pot = [hoist(m.V)]
        fn: list[str] = []
        fn.append(f"\n    def accelerations({_typed(state + ', u_x, u_1, u_2')}) -> Vec3:\n")
        fn.append("        " + '"""q_dd [m/s^2, m/s^2, rad/s^2] from the state and inputs."""\n')
        fn.append(_body(m_exprs + rhs, m_names + ["r0", "r1", "r2"], "        "))
        fn.append(_SOLVE.replace("\n    ", "\n        ").replace("    c00", "        c00", 1))
        fn.append(
            f"\n    def mass_matrix({_typed('x_m, y_N, theta')})"
            " -> tuple[float, float, float, float, float, float]:\n"
        )
        fn.append('        """Unique entries (m00, m01, m02, m11, m12, m22) of M(q)."""\n')
        fn.append(_body(m_exprs, m_names, "        "))
        fn.append("        return (m00, m01, m02, m11, m12, m22)\n")
        fn.append(f"\n    def potential({_typed('x_m, y_N, theta')}) -> float:\n")
        fn.append('        """Potential energy [J]."""\n')
        fn.append(_body(pot, ["e"], "        "))
        fn.append("        return e\n")
        fn.append(
            f"\n    def generalised_forces({_typed(state + ', u_x, u_1, u_2')}) -> Vec3:\n"
        )
        fn.append('        """Q (inputs, Coulomb and viscous friction) [N, N, N m]."""\n')
        fn.append(_body(q_reg, ["g0", "g1", "g2"], "        "))
        fn.append("        return (g0, g1, g2)\n")
        fn.append("\n    def linear(x_bar: float) -> tuple[Mat3, Mat3, Mat3, Mat3]:\n")
        fn.append('        """(M, C, K, B) at q = (x_bar, 0, 0), at rest, no Coulomb."""\n')
        fn.append(_body(lin_exprs, lin_names, "        "))
        for k in "MCKB":
            rows = ", ".join(
                "(" + ", ".join(f"{k}{i}{j}" for j in range(3)) + ")" for i in range(3)
            )
            fn.append(f"        {k} = ({rows})\n")
        fn.append("        return M, C, K, B\n")
        out.append(
            f"\n\ndef make_{drives}({_typed(args + ', v_s')}) -> dict[str, Callable[..., Any]]:\n"
        )
        out.append(
            f'    """Closures of the {drives!r}-drive model (see mpc_gantry.machine.derivation)."""'
            "\n\n"
        )
        out.append("    # parameter-only subexpressions, computed once\n")
        out.append(hoister.lines("    "))
        out.extend(fn)
        out.append(
            "\n    return {'accelerations': accelerations, 'mass_matrix': mass_matrix,"
            " 'potential': potential,\n            'generalised_forces': generalised_forces,"
            " 'linear': linear}\n"
        )
    return "".join(out)


def write_generated_module(path: str | Path | None = None) -> Path:
    """Write the generated module atomically (temp file in the same directory, fsync, replace).

    Parameters
    ----------
    path : str or Path, optional
        Target; defaults to ``mpc_gantry/machine/generated.py`` next to this file.

    Returns
    -------
    Path
    """
    target = Path(path) if path is not None else Path(__file__).with_name("generated.py")
    from mpc_gantry.fileio import write_atomic

    return write_atomic(target, generate_module_source())


if __name__ == "__main__":
    print(write_generated_module())
