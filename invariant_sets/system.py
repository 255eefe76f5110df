"""The problem class: discrete-time linear systems with a known input and a bounded disturbance.

``z+ = F z + G u + E_a a + E_w w`` with ``u in U = {U_A u <= U_b}``, the known input ``a`` in the
box
``|a_i| <= a_max_i`` (known to the controller before it chooses ``u``), ``w in W = {W_A w <= W_b}``
unknown, and optional mixed constraints ``Y_z z + Y_u u + Y_a a <= Y_b`` that the chosen input must
satisfy at every step. Units are the caller's (scaled) units; this module does not know them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .polytope import Polytope, box_vertices

__all__ = ["W_VERTEX_MAX_DIM", "LinearSystem", "as_system_list"]

#: Largest dimension of W whose support is taken from its vertices (enumerated once) instead of one
#: LP per direction (low-dimensional disturbance sets are the common case: a residual of one or two
#: generalised forces).
W_VERTEX_MAX_DIM = 3


def _mat(x: ArrayLike, name: str, shape: tuple[int | None, int | None]) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1 and shape[1] == 1:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise ValueError(f"{name}: got shape {arr.shape}; allowed: a 2-D array of shape {shape}")
    for got, want in zip(arr.shape, shape, strict=True):
        if want is not None and got != want:
            raise ValueError(f"{name}: got shape {arr.shape}; allowed: shape {shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: got non-finite entries; allowed: finite numbers")
    return arr


def _vec(x: ArrayLike, name: str, size: int | None) -> np.ndarray:
    arr = np.asarray(x, dtype=float).ravel()
    if size is not None and arr.size != size:
        raise ValueError(f"{name}: got length {arr.size}; allowed: length {size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: got non-finite entries; allowed: finite numbers")
    return arr


@dataclass(frozen=True, eq=False, init=False)
class LinearSystem:
    """``z+ = F z + G u + E_a a + E_w w`` with input, known-input, disturbance and mixed sets.

    Parameters
    ----------
    F : array (n, n)
        State matrix.
    G : array (n, m)
        Input matrix.
    E_a : array (n, p)
        Known-input matrix (``p`` may be 0: pass ``np.zeros((n, 0))``).
    a_max : array (p,)
        Half-widths of the known-input box ``|a_i| <= a_max_i`` (caller units, >= 0).
    E_w : array (n, q)
        Disturbance matrix.
    W_A, W_b : arrays (r, q), (r,)
        Disturbance set ``W = {w : W_A w <= W_b}``; must be bounded and non-empty.
    U_A, U_b : arrays (s, m), (s,)
        Input set ``U = {u : U_A u <= U_b}``; must be non-empty.
    Y_z, Y_u, Y_a, Y_b : arrays, optional
        Mixed constraints ``Y_z z + Y_u u + Y_a a <= Y_b`` (all four or none).

    Notes
    -----
    Every attribute is a read-only float array after construction; absent mixed constraints are
    stored as empty arrays of shapes ``(0, n), (0, m), (0, p), (0,)``.
    """

    F: np.ndarray
    G: np.ndarray
    E_a: np.ndarray
    a_max: np.ndarray
    E_w: np.ndarray
    W_A: np.ndarray
    W_b: np.ndarray
    U_A: np.ndarray
    U_b: np.ndarray
    Y_z: np.ndarray
    Y_u: np.ndarray
    Y_a: np.ndarray
    Y_b: np.ndarray
    _W: Polytope = field(init=False, repr=False)
    _W_vertices: np.ndarray | None = field(init=False, repr=False, compare=False)

    def __init__(
        self,
        F: ArrayLike,
        G: ArrayLike,
        E_a: ArrayLike,
        a_max: ArrayLike,
        E_w: ArrayLike,
        W_A: ArrayLike,
        W_b: ArrayLike,
        U_A: ArrayLike,
        U_b: ArrayLike,
        Y_z: ArrayLike | None = None,
        Y_u: ArrayLike | None = None,
        Y_a: ArrayLike | None = None,
        Y_b: ArrayLike | None = None,
    ) -> None:
        # written out (not generated) so that the attributes are typed as the arrays they are
        # after validation, while the optional mixed constraints may be passed as None
        self._validate(F, G, E_a, a_max, E_w, W_A, W_b, U_A, U_b, (Y_z, Y_u, Y_a, Y_b))

    def _validate(
        self,
        F_in: ArrayLike,
        G_in: ArrayLike,
        E_a_in: ArrayLike,
        a_max_in: ArrayLike,
        E_w_in: ArrayLike,
        W_A_in: ArrayLike,
        W_b_in: ArrayLike,
        U_A_in: ArrayLike,
        U_b_in: ArrayLike,
        ys: tuple[ArrayLike | None, ArrayLike | None, ArrayLike | None, ArrayLike | None],
    ) -> None:
        F = _mat(F_in, "F", (None, None))
        n = F.shape[0]
        if F.shape != (n, n):
            raise ValueError(f"F: got shape {F.shape}; allowed: a square (n, n) array")
        G = _mat(G_in, "G", (n, None))
        m = G.shape[1]
        if m < 1:
            raise ValueError("G: got 0 columns; allowed: at least one input")
        E_a = np.asarray(E_a_in, dtype=float)
        if E_a.size == 0:
            E_a = np.zeros((n, 0))
        E_a = _mat(E_a, "E_a", (n, None))
        p = E_a.shape[1]
        a_max = _vec(a_max_in, "a_max", p)
        if np.any(a_max < 0):
            raise ValueError(f"a_max: got {a_max}; allowed: non-negative half-widths")
        E_w = _mat(E_w_in, "E_w", (n, None))
        q = E_w.shape[1]
        W_A = _mat(W_A_in, "W_A", (None, q))
        W_b = _vec(W_b_in, "W_b", W_A.shape[0])
        U_A = _mat(U_A_in, "U_A", (None, m))
        U_b = _vec(U_b_in, "U_b", U_A.shape[0])
        if any(y is not None for y in ys) and not all(y is not None for y in ys):
            raise ValueError(
                "Y_z, Y_u, Y_a, Y_b: got some but not all; allowed: all four or none"
            )
        Y_z_in, Y_u_in, Y_a_in, Y_b_in = ys
        if Y_b_in is not None and np.asarray(Y_b_in).size > 0:
            Y_b = _vec(Y_b_in, "Y_b", None)
            ny = Y_b.size
            Y_z = _mat(np.asarray(Y_z_in, dtype=float), "Y_z", (ny, n))
            Y_u = _mat(np.asarray(Y_u_in, dtype=float), "Y_u", (ny, m))
            Ya = np.asarray(Y_a_in, dtype=float)
            Y_a = np.zeros((ny, 0)) if p == 0 and Ya.size == 0 else _mat(Ya, "Y_a", (ny, p))
        else:
            Y_z, Y_u, Y_a, Y_b = np.zeros((0, n)), np.zeros((0, m)), np.zeros((0, p)), np.zeros(0)
        W = Polytope(W_A, W_b, n=q)
        if not W.is_feasible():
            raise ValueError("W_A, W_b: got an empty disturbance set; allowed: a non-empty one")
        if not W.is_bounded():
            raise ValueError("W_A, W_b: got an unbounded disturbance set; allowed: a bounded one")
        if not Polytope(U_A, U_b, n=m).is_feasible():
            raise ValueError("U_A, U_b: got an empty input set; allowed: a non-empty polytope")
        for name, val in (
            ("F", F), ("G", G), ("E_a", E_a), ("a_max", a_max), ("E_w", E_w), ("W_A", W_A),
            ("W_b", W_b), ("U_A", U_A), ("U_b", U_b), ("Y_z", Y_z), ("Y_u", Y_u), ("Y_a", Y_a),
            ("Y_b", Y_b),
        ):
            val = np.array(val, dtype=float)
            val.setflags(write=False)
            object.__setattr__(self, name, val)
        object.__setattr__(self, "_W", W)
        object.__setattr__(self, "_W_vertices", None)

    # ------------------------------------------------------------------ dimensions
    @property
    def n(self) -> int:
        """State dimension."""
        return int(self.F.shape[0])

    @property
    def m(self) -> int:
        """Input dimension."""
        return int(self.G.shape[1])

    @property
    def p(self) -> int:
        """Known-input dimension."""
        return int(self.E_a.shape[1])

    @property
    def q(self) -> int:
        """Disturbance dimension."""
        return int(self.E_w.shape[1])

    @property
    def W(self) -> Polytope:
        """The disturbance set as a :class:`Polytope`."""
        return self._W

    @property
    def U(self) -> Polytope:
        """The input set as a :class:`Polytope`."""
        return Polytope(self.U_A, self.U_b, n=self.m)

    @property
    def has_mixed(self) -> bool:
        """Whether mixed constraints ``Y`` are present."""
        return bool(self.Y_b.size > 0)

    def a_vertices(self) -> np.ndarray:
        """Vertices of the known-input box, shape (2^p', p) (one empty row when p = 0)."""
        return box_vertices(self.a_max)

    def disturbance_tightening(self, A: np.ndarray) -> np.ndarray:
        """``h_W((A E_w)^T)`` row by row: the worst effect of ``w`` on each row of ``A``."""
        if A.shape[0] == 0:
            return np.zeros(0)
        D = A @ self.E_w
        V = self._w_vertices()
        if V.shape[0]:
            return np.asarray(np.max(D @ V.T, axis=1))
        return self._W.support(D)

    def _w_vertices(self) -> np.ndarray:
        """W's vertices when it has at most :data:`W_VERTEX_MAX_DIM` dimensions (no rows
        otherwise, or when the enumeration fails), computed once: the inner-set iteration asks
        for h_W in thousands of directions, and one LP each cost more than the rest of the
        iteration (docs/invariant_sets.md, "Measured")."""
        if self._W_vertices is None:
            V = np.zeros((0, self.q))
            if self.q <= W_VERTEX_MAX_DIM:
                try:
                    V = self._W.vertices()
                except ValueError:
                    pass  # no verified vertex set: h_W by LP, as for a larger W
            V.setflags(write=False)
            object.__setattr__(self, "_W_vertices", V)
        assert self._W_vertices is not None
        return self._W_vertices

    def step(self, z: ArrayLike, u: ArrayLike, a: ArrayLike, w: ArrayLike) -> np.ndarray:
        """One step of the dynamics."""
        z = np.asarray(z, float)
        out = self.F @ z + self.G @ np.atleast_1d(u) + self.E_w @ np.atleast_1d(w)
        if self.p:
            out = out + self.E_a @ np.atleast_1d(a)
        return np.asarray(out)


def as_system_list(systems: LinearSystem | Sequence[LinearSystem]) -> list[LinearSystem]:
    """Validate a model or a list of models with the same dimensions."""
    if isinstance(systems, LinearSystem):
        return [systems]
    lst = list(systems)
    if not lst or not all(isinstance(s, LinearSystem) for s in lst):
        raise ValueError(
            f"systems: got {type(systems).__name__}; allowed: a LinearSystem or a non-empty list"
        )
    dims = {(s.n, s.m, s.p) for s in lst}
    if len(dims) != 1:
        raise ValueError(f"systems: got models with dimensions (n, m, p) {sorted(dims)}; "
                         "allowed: the same dimensions for every model")
    return lst
