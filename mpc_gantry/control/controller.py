"""The bounded-error controller: the head-axis MPC, then the beam-axes MPC with the head's force as
a known input, both constrained at step 1 by their verified invariant sets.

Order within a step (docs/theory.md §5 and §8): the head MPC solves first; its first input fixes the
head force ``f_x = kx i_x - bx x_dot_m`` exactly, which the beam MPC receives as a known input at
step 1 (later steps use the head's plan). After the plant step the controller measures the one-step
residual of each axis' discrete model and reports its utilisation of the set ``W`` it was certified
for: above 1 the guarantee does not cover that step.

Encoders only: the controller reads positions, and rebuilds velocities from the last two readings
and the inputs it sent (:class:`~mpc_gantry.control.estimation.DeadbeatVelocity`); the sets hold
this measured state and W bounds its residual (docs/theory.md §5.5).

A fractional computation delay ``f`` (the input chosen at ``k`` acts from ``k + f``; theory §8.6):
the controller tracks the reference run ``f Ts`` late (sampled on the path's chords, so that its
acceleration steps where the input does), the pending input and reference acceleration are
states as with a whole sample, and the known effect of a step is the pending input's share of the
ZOH integral plus the new one's.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from mpc_gantry.control.estimation import DeadbeatVelocity
from mpc_gantry.control.interface import Feedback
from mpc_gantry.control.mpc import AxisMPC, PredictionModel
from mpc_gantry.control.safety import MixedConstraints
from mpc_gantry.control.settings import MPCSettings
from mpc_gantry.machine.parameters import Machine
from mpc_gantry.models.lti import MM_S, UM, beam_state, head_state, rediscretised
from mpc_gantry.motion.reference import Trajectory
from mpc_gantry.sets.compute import AxisSet, SetPair
from mpc_gantry.sets.switching import handover_target

__all__ = ["BoundedErrorMPC", "MPCWeights"]


class MPCWeights(Protocol):
    """What the controller reads from a scenario's MPC section (``workflows.scenario.MPCSpec``).

    Attributes
    ----------
    horizon : int
        Horizon N (steps).
    Q_x, Q_y : float
        Position-error weights of the head and beam axes [1/m^2].
    R_x, R_y : float
        Input weights [1/A^2].
    input_reference : str
        "feedforward": ``R`` weighs the deviation from the nominal model's feedforward input
        along the reference; "zero": the input itself, as Y(22) writes the cost.
    """

    @property
    def horizon(self) -> int: ...

    @property
    def Q_x(self) -> float: ...

    @property
    def R_x(self) -> float: ...

    @property
    def Q_y(self) -> float: ...

    @property
    def R_y(self) -> float: ...

    @property
    def input_reference(self) -> Any: ...


def _mpc_models(axis_set: AxisSet, H: np.ndarray) -> list[PredictionModel]:
    # the systems the sets were computed for (their E_w maps the set's disturbance coordinates)
    return [
        PredictionModel(F=s.F, G=s.G, E_a=s.E_a, E_w=s.E_w, W_A=s.W_A, W_b=s.W_b, H=H)
        for s in axis_set.problem.systems
    ]


def _mixed(axis_set: AxisSet) -> list[MixedConstraints] | None:
    out = []
    for s in axis_set.problem.systems:
        if s.Y_b.size == 0:
            return None
        out.append(MixedConstraints(Y_z=s.Y_z, Y_u=s.Y_u, Y_a=s.Y_a, Y_b=s.Y_b))
    return out


class BoundedErrorMPC:
    """Per-axis MPCs Y(22)/Y(24) on OSQP with the invariant-set constraints of a :class:`SetPair`.

    Parameters
    ----------
    pair : SetPair
        The verified sets (and the models and disturbance sets they were computed for).
    machine : Machine
        The machine (its control parameters give the current limits and force constants).
    mpc_spec : MPCWeights
        Horizon and the SI weights of the scenario (converted here to the scaled units).
    constrained : bool
        ``False`` gives the comparison MPC with the same cost but no set constraints.
    """

    def __init__(
        self, pair: SetPair, machine: Machine, mpc_spec: MPCWeights, constrained: bool = True
    ):
        self.pair = pair
        self.cp = machine.control_params()
        self.constrained = constrained
        self.name = "bounded-error MPC" if constrained else "MPC without sets"
        N = mpc_spec.horizon
        # Weights: Q in 1/m^2 on errors in um -> Q * um^2; R in 1/A^2 unchanged. The tracked
        # output is the position error, the first coordinate (delay states come after the model's)
        self.delay = pair.head.problem.delay
        self.fraction = pair.head.problem.delay_fraction
        if (pair.beam.problem.delay, pair.beam.problem.delay_fraction) != (self.delay,
                                                                           self.fraction):
            raise ValueError("pair: the head and beam sets model different computation delays")
        # the preview index of what the input chosen now meets: the next sample with a whole
        # sample of delay; this one with a fraction (it acts within this sample); the next one
        # with a whole sample plus a fraction (two layers of pending inputs)
        self._lead = self.delay if self.fraction == 0 else self.delay - 1
        hx = np.eye(1, pair.head.problem.n)
        hy = np.eye(1, pair.beam.problem.n)
        # Condensed QP (inputs only): on the real bank it solved 2-3x faster than the sparse form
        # and closer to Clarabel's optimum (docs/mpc.md); both are checked exactly afterwards.
        set_x = MPCSettings(
            N=N, Q=mpc_spec.Q_x * UM**2, R=mpc_spec.R_x, constrain_sets=constrained,
            formulation="condensed",
        )  # fmt: skip
        set_y = MPCSettings(
            N=N, Q=mpc_spec.Q_y * UM**2, R=mpc_spec.R_y, constrain_sets=constrained,
            formulation="condensed",
        )  # fmt: skip
        U_x = (np.array([[1.0], [-1.0]]), np.full(2, self.cp.ix_max))
        U_y = (np.vstack([np.eye(2), -np.eye(2)]), np.full(4, self.cp.iy_max))
        h, b = pair.head, pair.beam
        self.mpc_x = AxisMPC(
            _mpc_models(h, hx), (h.A, h.b), (h.problem.C_A, h.problem.C_b), U_x, set_x,
            Y=_mixed(h),
        )
        # per-segment beam sets: in segment s the step-1 successor must lie in every set it may
        # hand over into (its own and its neighbours', docs/theory.md §7.2), so the exact step-1
        # check holds whichever segment the head is in at the next step
        P_y: Any = (b.A, b.b) if b.segments is None else handover_target(
            b.segments, b.successors, b.problem.C_A, b.problem.C_b)
        self.mpc_y = AxisMPC(
            _mpc_models(b, hy), P_y, (b.problem.C_A, b.problem.C_b), U_y, set_y,
            Y=_mixed(b),
        )
        self.N = N
        self.grid = pair.grid
        # Feedforward targets of the cost (docs/mpc.md): the input that moves each axis's nominal
        # measured-state model from one reference state to the next, by least squares.
        self.feedforward = mpc_spec.input_reference == "feedforward"
        self._pinv_x = np.linalg.pinv(h.problem.models[0].Bd)
        self._pinv_y = [np.linalg.pinv(mod.Bd) for mod in b.problem.models]
        self.est_x = DeadbeatVelocity()
        self.est_y = DeadbeatVelocity()
        self._last: tuple[int, float, np.ndarray, float, int] | None = None
        self._next_k: int | None = None
        # with delay: the inputs commanded last step (acting now) and the head force the beam
        # model uses now (predicted last step); docs/theory.md §8.5
        # the pending inputs, oldest first (one entry per layer): (i_x, (i_1, i_2), f_x)
        self._queue: list[tuple[float, np.ndarray, float]] = []
        # with a fraction: the new inputs' share of each step's ZOH integral (the pending
        # inputs act with the rest), per model
        self._late_x = self._late_y = None
        if self.fraction:
            Ts = h.problem.models[0].Ts
            self._late_x = rediscretised(h.problem.models[0], (1.0 - self.fraction) * Ts)
            self._late_y = [rediscretised(m, (1.0 - self.fraction) * Ts)
                            for m in b.problem.models]

    def reset(self, traj: Trajectory, machine: Machine) -> None:
        """Prepare for a run along ``traj``.

        Parameters
        ----------
        traj : Trajectory
            The reference (SI units).
        machine : Machine
            Unused (the machine was bound at construction); part of the controller protocol.
        """
        self.traj = traj
        self.mpc_x.reset()
        self.mpc_y.reset()
        K = traj.p.shape[0]
        # known-input previews padded with rest at the end
        pad = self.N + 1
        self.a_x = np.concatenate([traj.a[:, 0], np.zeros(pad)])
        self.a_y = np.concatenate([traj.a[:, 1], np.zeros(pad)])
        p_tr, v_tr = traj.p, traj.v
        if self.fraction:
            # the reference run f Ts late: p'_k = (1 - f) p_k + f p_(k-1), the same for the
            # speed, with p_(-1) = p_0 - Ts v_0 (no acceleration before the start); it obeys the
            # models' reference recursion with the acceleration a_(k-1) until the switch and
            # a_k after it (theory §8.6)
            f, Ts = self.fraction, traj.Ts
            p_prev = np.vstack([traj.p[:1] - Ts * traj.v[:1], traj.p[:-1]])
            v_prev = np.vstack([traj.v[:1], traj.v[:-1]])
            p_tr = (1.0 - f) * traj.p + f * p_prev
            v_tr = (1.0 - f) * traj.v + f * v_prev
        self._p_tr, self._v_tr = p_tr, v_tr
        self._last = None
        self._next_k = None
        self._queue = [(0.0, np.zeros(2), 0.0) for _ in range(self.delay)]
        self.K = K
        # reference states in the measured-state coordinates (scaled), at rest after the end
        ext = self.N + 2
        p_ref = np.vstack([p_tr, np.repeat(p_tr[-1:], ext, axis=0)])
        v_ref = np.vstack([v_tr, np.zeros((ext, 2))])
        self._ref_x = np.column_stack([p_ref[:, 0] / UM, v_ref[:, 0] / MM_S])
        zeros = np.zeros(p_ref.shape[0])
        self._ref_y = np.column_stack([p_ref[:, 1] / UM, v_ref[:, 1] / MM_S, zeros, zeros])
        mx = self.pair.head.problem.models[0]
        step_x = self._ref_x[1:] - self._ref_x[:-1] @ mx.Ad.T
        self._ff_x = step_x @ self._pinv_x.T

    @property
    def tracked_reference(self) -> np.ndarray:
        """The reference positions the sets' errors are measured against [m], shape
        ``(K + 1, 2)``: the trajectory's, or with a fractional delay the one run ``f Ts`` late
        (theory §8.6); set by :meth:`reset`."""
        return np.array(self._p_tr)

    def _beam_target(self, k: int, seg: int, f_prev: np.ndarray) -> np.ndarray:
        """Feedforward inputs of the beam over the horizon [A], shape (N, 2).

        Plan entry i acts during step ``k + i + delay`` with the head force the beam model is
        given for that step (``f_prev[i]``) [N].
        """
        j = k + self._lead
        my = self.pair.beam.problem.models[seg]
        ref = self._ref_y[j : j + self.N + 1]
        step_y = ref[1:] - ref[:-1] @ my.Ad.T - np.outer(f_prev, my.Bd_known[:, 0])
        out: np.ndarray = step_y @ self._pinv_y[seg].T
        return out

    def _head_force_preview(self, ix: float, x_dot: float, xi_x: np.ndarray, rx: Any
                            ) -> tuple[float, np.ndarray]:
        """The beam's known head force now and its preview over the horizon [N].

        Without delay the head force of this step is fixed by the head's input just chosen and
        the rebuilt speed. With one sample of delay the beam's known input is the head force of
        the *next* step (its input is the one just chosen), with the head speed predicted from
        the measured state by the nominal model: its error is the head's velocity residual, a
        budget term.
        """
        cp, N = self.cp, self.N
        if self._lead:
            # the force chosen now acts from the next sample on: the head speed predicted there
            # by the nominal model with the inputs acting during this step
            mx = self.pair.head.problem.models[0]
            xi_next = mx.Ad @ xi_x + self._acting_x(None)
            f0 = cp.kx * ix - cp.bx * float(xi_next[1]) * MM_S
            shift = 1
        else:
            # no delay, or a fraction: the force fixed now acts from within this sample, with
            # the speed measured now (its change until k + 1 + f is a budget term)
            f0 = cp.kx * ix - cp.bx * x_dot
            shift = 0
        # the preview from the head plan (held at f0 where the plan is unavailable)
        f_prev = np.full(N, f0)
        if np.all(np.isfinite(rx.u_plan)) and np.all(np.isfinite(rx.z_pred)):
            f_prev[1:] = (cp.kx * rx.u_plan[1:N, 0]
                          - cp.bx * rx.z_pred[1 + shift:N + shift, 1] * MM_S)
        f_bar = self.pair.beam.problem.info["f_bar_N"]
        return f0, np.clip(f_prev, -f_bar, f_bar)

    def _acting(self, new: tuple[float, np.ndarray, float] | None
                ) -> tuple[tuple[float, np.ndarray, float], tuple[float, np.ndarray, float]]:
        """The inputs acting during this step: until the switch, and after it (the same for a
        whole sample). ``new`` is the one chosen now (None while it is not known: then it must
        not act within this step)."""
        q = self._queue
        first = q[0] if q else new
        second = first
        if self.fraction:
            second = q[1] if len(q) > 1 else new
        if first is None or second is None:
            raise RuntimeError("the input chosen now acts within this step; pass it")
        return first, second

    def _acting_x(self, new: tuple[float, np.ndarray, float] | None) -> np.ndarray:
        """The known effect of this step's head inputs on the measured head state (scaled)."""
        (u1, _, _), (u2, _, _) = self._acting(new)
        g: np.ndarray = self.pair.head.problem.models[0].Bd @ np.array([u1])
        if self._late_x is not None:
            # the first input acts until the switch, the second after it (theory §8.6)
            g = g + self._late_x.Bd @ np.array([u2 - u1])
        return g

    def _acting_y(self, new: tuple[float, np.ndarray, float] | None, seg: int) -> np.ndarray:
        """The known effect of this step's beam inputs and head force (scaled)."""
        (_, y1, f1), (_, y2, f2) = self._acting(new)
        my = self.pair.beam.problem.models[seg]
        g: np.ndarray = my.Bd @ y1 + my.Bd_known[:, 0] * f1
        if self._late_y is not None:
            ly = self._late_y[seg]
            g = g + ly.Bd @ (y2 - y1) + ly.Bd_known[:, 0] * (f2 - f1)
        return g

    @staticmethod
    def _head_reading(fb: Feedback) -> np.ndarray:
        return np.array([fb.x_m / UM])

    @staticmethod
    def _beam_reading(fb: Feedback) -> np.ndarray:
        return np.array([fb.y_N / UM, fb.theta / UM])

    def _measured_states(self, fb: Feedback) -> tuple[np.ndarray, np.ndarray]:
        """Measured plant states of both axes at ``fb.k`` (scaled): rebuilt in :meth:`observe`
        after the previous step, or at rest at the first reading."""
        if self._next_k != fb.k:
            # first reading of a run (or a controller driven without observe): at standstill
            self.est_x.start(self.pair.head.problem.models[0], self._head_reading(fb))
            self.est_y.start(self.pair.beam.problem.models[0], self._beam_reading(fb))
        return self.est_x.state, self.est_y.state

    def control(self, fb: Feedback) -> tuple[np.ndarray, dict[str, Any]]:
        """Inputs ``(i_x, i_1, i_2)`` [A] for feedback ``fb`` and what happened.

        Parameters
        ----------
        fb : Feedback
            Measurements at step ``fb.k`` (SI units).
        """
        k = fb.k
        cp, N = self.cp, self.N
        xd, yd = self._p_tr[k]
        vx, vy = self._v_tr[k]
        xi_x, xi_y = self._measured_states(fb)
        x_dot = float(xi_x[1]) * MM_S
        zx = head_state(xd, vx, fb.x_m, x_dot)
        # with delay the reference acceleration acting now is a state and the known input is
        # the previewed one of the next sample, which the input chosen now meets (theory §8.5)
        d = self._lead
        # each layer's reference acceleration: a(k) acting over this whole sample (one sample of
        # delay); a(k - 1) acting until the switch (a fraction); a(k - 1) and a(k) for the two
        # layers of a whole sample plus a fraction
        n = self.delay
        a_idx = [k - n + j + d for j in range(n)]
        ax_p = [float(self.a_x[i]) if i >= 0 else 0.0 for i in a_idx]
        ay_p = [float(self.a_y[i]) if i >= 0 else 0.0 for i in a_idx]
        for (px, _, _), a in zip(self._queue, ax_p, strict=True):
            zx = np.append(zx, [px, a])
        seg = self.grid.segment_of(fb.x_m)
        tx = self._ff_x[k + d : k + d + N] if self.feedforward else None
        rx = self.mpc_x.step(zx, self.a_x[k + d : k + d + N], u_target=tx)
        ix = float(rx.u[0])
        f0, f_prev = self._head_force_preview(ix, x_dot, xi_x, rx)
        a_prev_y = np.column_stack([self.a_y[k + d : k + d + N], f_prev])
        ty = self._beam_target(k, seg, f_prev) if self.feedforward else None
        zy = beam_state(yd, vy, fb.y_N, float(xi_y[1]) * MM_S, fb.theta, float(xi_y[3]) * MM_S,
                        cp.d)
        for (_, py, pf), a in zip(self._queue, ay_p, strict=True):
            zy = np.concatenate([zy, py, [a, pf]])
        ry = self.mpc_y.step(zy, a_prev_y, segment=seg, u_target=ty)
        u = np.array([ix, float(ry.u[0]), float(ry.u[1])])
        events: list[str] = []
        for ax, r in (("x", rx), ("y", ry)):
            if r.recovery:
                events.append(f"step {k}: {ax}-axis recovery law (no safe input: state left set)")
            if r.fallback:
                events.append(f"step {k}: {ax}-axis solver failed ({r.status}); fallback input")
        in_x = self.pair.head.contains(zx)
        # the set of the segment the head is in now (the one handed over into at a crossing)
        in_y = self.pair.beam.contains(zy, segment=seg)
        if not in_x:
            events.append(f"step {k}: head state outside its set")
        if not in_y:
            events.append(f"step {k}: beam state outside its set")
        self._last = (k, ix, u[1:].copy(), f0, seg)
        info = {
            "in_set_x": in_x,
            "in_set_y": in_y,
            "segment": seg,
            "solve_time_x": rx.solve_time_s,
            "solve_time_y": ry.solve_time_s,
            "iter_x": rx.iterations,
            "iter_y": ry.iterations,
            "corrected_x": rx.corrected,
            "corrected_y": ry.corrected,
            "recovery_x": rx.recovery,
            "recovery_y": ry.recovery,
            "margin_x": rx.step1_margin,
            "margin_y": ry.step1_margin,
            "f_x": f0,
            "events": events,
        }
        return u, info

    def observe(self, fb_next: Feedback) -> dict[str, Any]:
        """Residual utilisation of the step just taken.

        Parameters
        ----------
        fb_next : Feedback
            Measurements after the step (SI units).
        """
        if self._last is None:
            raise RuntimeError("observe() called before control()")
        k, ix, iy, f0, seg = self._last
        hx = self.pair.head.problem
        mx = hx.models[0]
        hy = self.pair.beam.problem
        my = hy.models[seg]
        # residual of the measured state: next measured state minus the model's prediction from
        # this one, with the inputs sent (what a machine's log can compute)
        xi_x, xi_y = self.est_x.state, self.est_y.state
        new = (ix, iy.copy(), f0)
        g_x = self._acting_x(new)
        g_y = self._acting_y(new, seg)
        if self.delay:
            self._queue = self._queue[1:] + [new]
        r_x = self.est_x.advance(mx, self._head_reading(fb_next), g_x) - mx.Ad @ xi_x - g_x
        r_y = self.est_y.advance(my, self._beam_reading(fb_next), g_y) - my.Ad @ xi_y - g_y
        self._next_k = fb_next.k
        util_x = hx.residuals[0].utilisation(r_x)
        util_y = hy.residuals[seg].utilisation(r_y)
        events: list[str] = []
        if util_x > 1.0:
            events.append(f"step {k}: head residual {util_x:.2f} x W (outside the certified W)")
        if util_y > 1.0:
            events.append(f"step {k}: beam residual {util_y:.2f} x W (outside the certified W)")
        return {"util_x": util_x, "util_y": util_y, "events": events}
