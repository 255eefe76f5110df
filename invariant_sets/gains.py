"""Linear gains for the closed-loop (inner) invariant set: LQR feedback and known-input feedforward.

They are only witnesses: :func:`~invariant_sets.rci.rpi_inner` computes the invariant set of the
loop ``u = K z + K_a a``, and the verifier then lets each vertex choose its own input.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["feedforward_gain", "lqr_gain"]


def lqr_gain(
    F: np.ndarray, G: np.ndarray, Q: np.ndarray, R: np.ndarray, discount: float = 1.0
) -> np.ndarray:
    """Discrete-time LQR gain ``K`` for ``u = K z`` (note the sign: ``F + G K`` is the loop).

    Reference states (e.g. ``v_ref``, driven only by the known input) are uncontrollable modes on
    the unit circle, for which the Riccati equation has no stabilising solution. Pass
    ``discount < 1`` (e.g. 0.999) to solve the discounted problem ``Σ γ^t (zᵀQz + uᵀRu)``, i.e. the
    DARE for ``(√γ F, √γ G)``: it has a solution, and its ``K`` also contains the (discounted
    optimal) feedforward of those reference states.

    Parameters
    ----------
    F, G : arrays (n, n), (n, m)
        Model (caller units).
    Q, R : arrays (n, n), (m, m)
        State and input weights (symmetric, ``Q >= 0``, ``R > 0``).

    discount : float
        Discount factor ``γ`` in (0, 1].

    Returns
    -------
    ndarray (m, n)
        ``K = -(R + Gᵀ X G)⁻¹ Gᵀ X F`` with ``X`` from :func:`scipy.linalg.solve_discrete_are`
        (on the discounted matrices).
    """
    F = np.asarray(F, float)
    G = np.asarray(G, float)
    Q = np.atleast_2d(np.asarray(Q, float))
    R = np.atleast_2d(np.asarray(R, float))
    n, m = G.shape
    if not 0.0 < discount <= 1.0:
        raise ValueError(f"discount: got {discount}; allowed: a number in (0, 1]")
    F = F * np.sqrt(discount)
    G = G * np.sqrt(discount)
    if F.shape != (n, n):
        raise ValueError(f"F: got shape {F.shape}; allowed: ({n}, {n}) to match G")
    if Q.shape != (n, n) or not np.allclose(Q, Q.T):
        raise ValueError(f"Q: got shape {Q.shape}; allowed: a symmetric ({n}, {n}) matrix")
    if R.shape != (m, m) or np.any(np.linalg.eigvalsh((R + R.T) / 2) <= 0):
        raise ValueError(f"R: got {R}; allowed: a symmetric positive definite ({m}, {m}) matrix")
    try:
        X = scipy.linalg.solve_discrete_are(F, G, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(
            f"F, G: the Riccati equation has no stabilising solution ({exc}); allowed: a "
            "stabilisable pair (F, G) and Q detectable, or discount < 1 for reference states"
        ) from exc
    return -np.linalg.solve(R + G.T @ X @ G, G.T @ X @ F)


def feedforward_gain(
    F: np.ndarray,
    G: np.ndarray,
    E_a: np.ndarray,
    K: np.ndarray,
    Q: np.ndarray | None = None,
    horizon: int = 200,
) -> np.ndarray:
    """Known-input feedforward ``K_a`` minimising the weighted response to a unit impulse in ``a``.

    Minimises ``Σ_{t<horizon} ||Q^{1/2} (F+GK)^t (E_a + G K_a)||_F²`` (closed form, least
    squares), a generic choice when the caller has none from physics.
    """
    A_cl = np.asarray(F, float) + np.asarray(G, float) @ np.asarray(K, float)
    n = A_cl.shape[0]
    Qm = np.eye(n) if Q is None else np.asarray(Q, float)
    X = np.zeros((n, n))
    M = np.eye(n)
    for _ in range(int(horizon)):
        X += M.T @ Qm @ M
        M = A_cl @ M
    G = np.asarray(G, float)
    K_a: np.ndarray = -np.linalg.lstsq(G.T @ X @ G, G.T @ X @ np.asarray(E_a, float),
                                       rcond=None)[0]
    return K_a
