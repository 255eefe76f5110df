"""An input delay of one sample, or of a fraction of one, as states: the input chosen at ``k``
acts from ``k + 1`` (or from ``k + f``, within the same sample).

For ``z+ = F z + G u_applied + E_a a + E_w w`` where the input applied at ``k`` was chosen at
``k - 1``, the pending input is known to the controller, so it becomes a state, exactly, with no
disturbance: ``x = (z, u_pending)``,

    x+ = [[F, G], [0, 0]] x + [0; I] u + [E_a; 0] a + [E_w; 0] w.

Some known inputs may be delayed the same way (they are fixed one sample before they act, like
another axis' delayed input): their current value becomes a state too, and the known input of the
augmented system is the value that will act next sample. The input set becomes a state constraint
on the pending input (:func:`pending_rows`); mixed rows on ``(z, u_applied, a)`` become rows on the
state. A witness ``u = K z + K_a a`` of the undelayed system gives one of the delayed system by
applying it to the one-step prediction (:func:`delayed_witness`).

A fractional delay ``f`` in ``(0, 1)`` has the same states: over a sample the pending input acts
until the switch at ``f``, the new one after it, so ``G = G_old + G_new`` and the augmented
system only gains the new input's (and the new delayed known inputs') direct effect on ``z+``
(``after_switch``). Its witness applies the undelayed law to the state predicted at the switch
(``to_switch``); when the delayed known inputs switch at the same instants as the input (a
reference whose acceleration steps at ``k + f``), the closed loop sampled at the switches is the
undelayed one exactly.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .system import LinearSystem

__all__ = ["PENDING_ROOM", "delayed_witness", "pending_rows", "with_input_delay"]


def _split(E_a: np.ndarray, delayed: Sequence[int]) -> tuple[list[int], list[int]]:
    p = E_a.shape[1]
    d = sorted({int(i) for i in delayed})
    if any(i < 0 or i >= p for i in d):
        raise ValueError(f"delayed_known: got {list(delayed)}; allowed: indices in 0..{p - 1}")
    return [i for i in range(p) if i not in d], d


def with_input_delay(
    system: LinearSystem, delayed_known: Sequence[int] = (),
    after_switch: tuple[np.ndarray, np.ndarray] | None = None,
) -> LinearSystem:
    """The system with one sample (or a fraction of one) of input delay, pending input (and
    delayed known inputs) as states.

    Parameters
    ----------
    system : LinearSystem
        The undelayed system ``z+ = F z + G u + E_a a + E_w w``.
    delayed_known : sequence of int
        Known-input columns that are fixed one sample before they act.
    after_switch : (ndarray, ndarray), optional
        For a fractional delay: ``(G_new, E_new)``, shapes ``(n, m)`` and
        ``(n, len(delayed_known))``, the parts of ``G`` and of the delayed columns of ``E_a``
        that act after the switch within the sample (the new input's); the pending ones act
        with ``G - G_new`` and ``E_a[:, delayed] - E_new``. Default: zero (a whole sample).

    Returns
    -------
    LinearSystem
        State ``(z, u_pending, a_pending)`` (``n + m + len(delayed_known)``), input ``u`` (acts
        next sample), known input ``(a_now, a_next)``: the undelayed known inputs acting now and
        the delayed ones that will act next sample. ``U`` is unchanged (it bounds the new input;
        :func:`pending_rows` bounds the pending one); the mixed rows move onto the state
        (they constrain the pending input, which acts at the start of the sample; with a
        fractional delay, rows on the new input after the switch are the caller's to add).
    """
    F, G, E_a, E_w = system.F, system.G, system.E_a, system.E_w
    n, m = G.shape
    now, dl = _split(E_a, delayed_known)
    nd = len(dl)
    N = n + m + nd
    G_new, E_new = np.zeros((n, m)), np.zeros((n, nd))
    if after_switch is not None:
        G_new = np.asarray(after_switch[0], float)
        E_new = np.asarray(after_switch[1], float)
        # checked, not reshaped: a reshape would silently accept a transposed matrix
        for name, M, shape in (("G_new", G_new, (n, m)), ("E_new", E_new, (n, nd))):
            if M.shape != shape:
                raise ValueError(f"after_switch {name}: got shape {M.shape}; allowed: {shape}")
    Fx = np.zeros((N, N))
    Fx[:n, :n] = F
    Fx[:n, n:n + m] = G - G_new
    Fx[:n, n + m:] = E_a[:, dl] - E_new
    Gx = np.zeros((N, m))
    Gx[:n] = G_new
    Gx[n:n + m] = np.eye(m)
    Ex = np.zeros((N, len(now) + nd))
    Ex[:n, :len(now)] = E_a[:, now]
    Ex[:n, len(now):] = E_new
    Ex[n + m:, len(now):] = np.eye(nd)
    Ew = np.vstack([E_w, np.zeros((m + nd, E_w.shape[1]))])
    a_max = np.concatenate([system.a_max[now], system.a_max[dl]])
    kw = {}
    if system.Y_b.size:
        ny = system.Y_b.size
        Yz = np.hstack([system.Y_z, system.Y_u, system.Y_a[:, dl]])
        Ya = np.hstack([system.Y_a[:, now], np.zeros((ny, nd))])
        kw = dict(Y_z=Yz, Y_u=np.zeros((ny, m)), Y_a=Ya, Y_b=system.Y_b)
    return LinearSystem(F=Fx, G=Gx, E_a=Ex, a_max=a_max, E_w=Ew, W_A=system.W_A,
                        W_b=system.W_b, U_A=system.U_A, U_b=system.U_b, **kw)


#: Room the pending known inputs' box leaves above the known-input box (relative, plus a floor in
#: caller units): the successor of a pending known input is the known input itself, which fills
#: its box, so a row with no room would leave no margin for an inner set's certification margin
#: (:data:`invariant_sets.tolerances.CERT_MARGIN`) and make every inner set empty. A larger box on
#: a quantity that stays in the smaller one is sound.
PENDING_ROOM = 1e-4


def pending_rows(system: LinearSystem, delayed_known: Sequence[int] = ()
                 ) -> tuple[np.ndarray, np.ndarray]:
    """State-constraint rows of the delayed system: the pending input in ``U`` and the pending
    known inputs in their box (with :data:`PENDING_ROOM`).

    Parameters
    ----------
    system : LinearSystem
        The undelayed system.
    delayed_known : sequence of int
        As for :func:`with_input_delay`.

    Returns
    -------
    A, b : ndarray
        Rows on the delayed state ``(z, u_pending, a_pending)``.
    """
    n, m = system.G.shape
    _, dl = _split(system.E_a, delayed_known)
    nd = len(dl)
    N = n + m + nd
    UA = np.zeros((system.U_A.shape[0], N))
    UA[:, n:n + m] = system.U_A
    AA = np.zeros((2 * nd, N))
    for j in range(nd):
        AA[2 * j, n + m + j], AA[2 * j + 1, n + m + j] = 1.0, -1.0
    ab = np.repeat(system.a_max[dl] * (1.0 + PENDING_ROOM) + PENDING_ROOM, 2)
    return np.vstack([UA, AA]), np.concatenate([system.U_b, ab])


def delayed_witness(
    system: LinearSystem, K: np.ndarray, K_a: np.ndarray, delayed_known: Sequence[int] = (),
    to_switch: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A witness of the delayed system from one of the undelayed system.

    The undelayed law ``u = K z + K_a a`` is applied to the prediction of the state one sample
    ahead, ``z(k+1|k) = F z + G u_pending + E_a a``, with the delayed known inputs' next values
    (known at ``k``) for their columns of ``K_a`` and zero for the others (their next values are
    not known at ``k``; a known input that enters only an uncontrollable coordinate has a zero
    ``K_a`` column anyway).

    Parameters
    ----------
    system : LinearSystem
        The undelayed system.
    K, K_a : ndarray, shapes (m, n), (m, p)
        The undelayed witness.
    delayed_known : sequence of int
        As for :func:`with_input_delay`.
    to_switch : (ndarray, ndarray, ndarray), optional
        For a fractional delay: ``(F_s, G_s, E_s)``, the system from the sample instant to the
        switch (shapes ``(n, n)``, ``(n, m)``, ``(n, p)``), so that the law acts on the state
        predicted where the new input takes over. Default ``(F, G, E_a)`` (a whole sample).

    Returns
    -------
    K_x, K_ax : ndarray
        ``u = K_x x + K_ax a_x`` on the delayed state and known input.
    """
    F, G, E_a = to_switch if to_switch is not None else (system.F, system.G, system.E_a)
    now, dl = _split(system.E_a, delayed_known)
    K = np.asarray(K, float)
    K_a = np.asarray(K_a, float).reshape(K.shape[0], -1)
    K_x = np.hstack([K @ F, K @ G, K @ E_a[:, dl]])
    K_ax = np.hstack([K @ E_a[:, now], K_a[:, dl]])
    return K_x, K_ax
