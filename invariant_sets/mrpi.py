"""Outer ε-approximation of the minimal robust positively invariant (mRPI) set.

Raković, Kerrigan, Kouramas, Mayne (2005), "Invariant approximations of the minimal robust
positively invariant set", IEEE TAC 50(3): for a strictly stable ``A`` and a polytope ``W``
containing the origin in its interior, choose ``s`` and ``α`` with ``A^s W ⊆ α W`` and
``α/(1-α) M(s) <= ε``; then ``F(α, s) = (1-α)^{-1} ⊕_{i<s} A^i W`` is RPI and
``F_∞ ⊆ F(α, s) ⊆ F_∞ ⊕ B_∞(ε)``. The Minkowski sums are formed on vertices (qhull hull after
each term), which suits the low-dimensional sets this is used for.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .polytope import Polytope

__all__ = ["MRPIResult", "mrpi_outer"]


@dataclass(frozen=True)
class MRPIResult:
    """``F(α, s)`` with its parameters."""

    F: Polytope
    alpha: float
    s: int
    eps: float


def mrpi_outer(A: np.ndarray, W: Polytope, eps: float, s_max: int = 500) -> MRPIResult:
    """The set ``F(α, s)`` of Raković et al. (2005) for ``x+ = A x + w``, ``w ∈ W``.

    Parameters
    ----------
    A : array (n, n)
        Strictly stable matrix (spectral radius < 1).
    W : Polytope
        Bounded disturbance set with the origin in its interior (caller units).
    eps : float
        Approximation accuracy in the ∞-norm (caller units), > 0.
    s_max : int
        Largest ``s`` tried.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    if A.shape != (n, n) or W.n != n:
        raise ValueError(f"A: got shape {A.shape}; allowed: ({W.n}, {W.n}) matching W")
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        raise ValueError("A: got spectral radius >= 1; allowed: a strictly stable matrix")
    if eps <= 0:
        raise ValueError(f"eps: got {eps}; allowed: a positive distance")
    if np.any(W.b <= 0):
        raise ValueError("W: got a set without the origin in its interior; allowed: 0 in int W")
    eye = np.eye(n)
    Ai = np.eye(n)
    sum_pos = np.zeros(n)  # Σ_{i<s} h_W(A^iᵀ e_j)
    sum_neg = np.zeros(n)
    s = 0
    for s_try in range(1, s_max + 1):
        sum_pos += W.support((Ai.T @ eye).T)
        sum_neg += W.support((Ai.T @ -eye).T)
        Ai = A @ Ai  # A^s
        alpha = float(np.max(W.support((Ai.T @ W.A.T).T) / W.b))
        M = float(max(sum_pos.max(), sum_neg.max()))
        if alpha < 1.0 and alpha * M / (1.0 - alpha) <= eps:
            s = s_try
            break
    else:
        raise ValueError(f"s_max: got {s_max}; allowed: a larger cap (eps={eps} not reached)")
    Wv = W.vertices()
    V = Wv.copy()
    Ak = np.eye(n)
    for _ in range(1, s):
        Ak = A @ Ak
        terms = Wv @ Ak.T
        V = (V[:, None, :] + terms[None, :, :]).reshape(-1, n)
        V = _hull_points(V)
    F = Polytope.from_vertices(V / (1.0 - alpha))
    return MRPIResult(F=F, alpha=alpha, s=s, eps=eps)


def _hull_points(V: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull

    if V.shape[1] == 1:
        return np.array([[V.min()], [V.max()]])
    return np.asarray(V[ConvexHull(V).vertices])
