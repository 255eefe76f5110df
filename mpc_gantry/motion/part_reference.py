"""The sampled reference of a whole part program: every move at its own feed, rapids at the
machine's limits, the corners stopped or blended, and which samples have the beam on
(docs/part_programs.md, "The reference of a part").

Each move is cut into runs at its stops (:mod:`mpc_gantry.motion.corners`); every run is
time-parameterised on its own, rest to rest (:func:`~mpc_gantry.motion.reference.time_parameterise`,
which checks the run's sampled limits and feed), and the runs are joined at rest: the last sample
of one run and the first of the next are the same point, so the Euler velocity there is exactly
zero. A move boundary (a beam change, a feed change) is always such a stop. The velocities and
accelerations of the joined samples are the Euler model's differences of the joined positions;
since both sides of a joint are at rest they equal the runs' own, and the whole reference is
checked again against the per-axis limits and the model (docs/theory.md §2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from mpc_gantry.errors import InputError
from mpc_gantry.motion.corners import CornerPlan, CornerPolicy, plan_corners
from mpc_gantry.motion.limits import FeedLimits
from mpc_gantry.motion.part import PartProgram
from mpc_gantry.motion.paths import Segment, ToolPath
from mpc_gantry.motion.reference import Trajectory, time_parameterise
from mpc_gantry.validation import check_number

__all__ = ["PartReference", "build_part_reference", "move_feeds"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PartReference:
    """The reference of a part program and what each sample belongs to.

    Attributes
    ----------
    program : PartProgram
    offset : (float, float)
        Placement of the program on the bed [m].
    trajectory : Trajectory
        The joined reference; its path is the path followed (blends inserted), its limits the
        per-axis ones (each move's feed was checked on its own runs).
    plans : tuple of CornerPlan
        Per move: its programmed path and its corners.
    feeds : tuple of float or None
        Feed [m/s] each move was time-parameterised with (None: a rapid at the per-axis limits).
    move : ndarray of int, shape (K+1,)
        Move of each sample (the sample shared by two runs belongs to the earlier one).
    beam_on : ndarray of bool, shape (K+1,)
        Samples of a cut move (its rest samples at both ends included: the beam is on there).
    stops : ndarray of int
        Samples at which the reference is at rest at a stopped corner or a move boundary.
    """

    program: PartProgram
    offset: tuple[float, float]
    trajectory: Trajectory
    plans: tuple[CornerPlan, ...]
    feeds: tuple[float | None, ...]
    move: NDArray[np.int64]
    beam_on: NDArray[np.bool_]
    stops: NDArray[np.int64]

    @property
    def contours(self) -> list[int]:
        """Indices of the cut moves (the contours), in order."""
        return [i for i, m in enumerate(self.program.moves) if m.cut]

    def contour_errors(self, tool: FloatArray) -> dict[int, FloatArray]:
        """Distance [m] of each beam-on tool point to its move's programmed path, per contour.

        Parameters
        ----------
        tool : ndarray, shape (K+1, 2)
            Tool points of a run [m], one per reference sample.

        Returns
        -------
        dict of int to ndarray
            Per cut move: the distances of its samples [m] (the programmed path, not the
            blended one: a blend's deviation is part of what is measured).
        """
        q = np.asarray(tool, dtype=float)
        if q.shape != self.trajectory.p.shape:
            raise InputError("tool", q.shape, f"shape {self.trajectory.p.shape} (one per sample)")
        out: dict[int, FloatArray] = {}
        for i in self.contours:
            m = self.move == i
            out[i] = self.plans[i].programmed.distance(q[m])
        return out


def move_feeds(program: PartProgram, feed: float | None = None,
               feed_scale: float = 1.0) -> tuple[float | None, ...]:
    """The feed [m/s] of every move: the program's F, or ``feed`` for every cut, times
    ``feed_scale``; None for the rapids.

    Parameters
    ----------
    program : PartProgram
    feed : float, optional
        Feed of every cut and beam-off feed move [m/s], replacing the program's.
    feed_scale : float
        Factor on every feed (the fastest-feed search varies it), > 0.
    """
    f_over = None if feed is None else check_number("feed", feed, unit="m/s", low=0.0,
                                                    low_open=True)
    scale = check_number("feed_scale", feed_scale, low=0.0, low_open=True)
    out: list[float | None] = []
    for m in program.moves:
        if m.feed is None:
            out.append(None)
        else:
            out.append((f_over if f_over is not None else m.feed) * scale)
    return tuple(out)


def _join(parts: list[FloatArray]) -> FloatArray:
    """Positions of rest-to-rest runs joined at rest: each run's first sample is the previous
    run's last point (dropped), and its leading rest samples take that point bit for bit."""
    out = [parts[0]]
    for p in parts[1:]:
        q = p[1:].copy()
        at_start = np.all(p[1:] == p[0], axis=1)
        # leading rest samples only (a run never returns exactly to its start in between)
        n_rest = int(np.argmin(at_start)) if not np.all(at_start) else at_start.size
        q[:n_rest] = out[-1][-1]
        out.append(q)
    return np.concatenate(out)


def build_part_reference(
    program: PartProgram,
    limits: FeedLimits,
    Ts: float,
    policy: CornerPolicy | None = None,
    *,
    offset: Sequence[float] = (0.0, 0.0),
    feed: float | None = None,
    feed_scale: float = 1.0,
) -> PartReference:
    """The reference of a whole part program placed at ``offset``.

    Parameters
    ----------
    program : PartProgram
    limits : FeedLimits
        Per-axis limits (and an optional overall ``v_path`` cap) [SI]; each move's feed is its
        ``v_path`` (the smaller of the two), rapids run at the per-axis limits.
    Ts : float
        Sampling period [s].
    policy : CornerPolicy, optional
        What the reference does at corners; default: stop at every corner.
    offset : (float, float)
        Placement of the program's origin on the bed [m].
    feed : float, optional
        Feed of every cut [m/s] instead of the program's F.
    feed_scale : float
        Factor on every feed (dimensionless, > 0).

    Returns
    -------
    PartReference

    Raises
    ------
    InputError
        Bad arguments, a path outside ``limits.workspace``, or limits a run cannot meet.
    """
    pol = policy if policy is not None else CornerPolicy()
    Ts_f = check_number("Ts", Ts, unit="s", low=0.0, low_open=True)
    off = (check_number("offset[0]", offset[0], unit="m"),
           check_number("offset[1]", offset[1], unit="m"))
    feeds = move_feeds(program, feed, feed_scale)
    base = replace(limits, v_path=None)
    plans: list[CornerPlan] = []
    pos: list[FloatArray] = []
    arc: list[FloatArray] = []
    s_done = 0.0
    move_of: list[NDArray[np.int64]] = []
    stop_at: list[int] = []
    segments: list[Segment] = []
    n_samples = 0
    factor = 1.0
    for i, m in enumerate(program.moves):
        plan = plan_corners(m.to_toolpath(off), pol)
        plans.append(plan)
        f = feeds[i]
        cap = limits.v_path if f is None else (f if limits.v_path is None
                                                  else min(f, limits.v_path))
        lim_m = replace(base, v_path=cap)
        for run, rp in zip(plan.runs, plan.run_paths(), strict=True):
            tr = time_parameterise(rp, lim_m, Ts_f, pad=(1, 1))
            factor = min(factor, tr.limit_factor)
            p = np.array(tr.p)
            pos.append(p)
            arc.append((tr.s if not n_samples else tr.s[1:]) + s_done)
            s_done += rp.length
            n_new = p.shape[0] - (1 if n_samples else 0)
            move_of.append(np.full(n_new, i, dtype=np.int64))
            n_samples += n_new
            stop_at.append(n_samples - 1)
            segments.extend(run)
    p_all = _join(pos)
    K = p_all.shape[0] - 1
    v = np.zeros_like(p_all)
    a = np.zeros_like(p_all)
    v[:K] = np.diff(p_all, axis=0) / Ts_f
    a[:K] = np.diff(v, axis=0) / Ts_f
    path = ToolPath(segments, corner_tol=pol.angle)
    s = np.minimum(np.concatenate(arc), path.length)
    traj = Trajectory(Ts=Ts_f, t=np.arange(K + 1, dtype=np.float64) * Ts_f, p=p_all, v=v, a=a,
                      s=s, path=path, limits=base, kind="euler", limit_factor=factor)
    traj.check()
    move = np.concatenate(move_of)
    cut = np.array([m.cut for m in program.moves], dtype=bool)
    # each run keeps its own leading and trailing rest samples (the shared one stays with the
    # earlier run), so a cut's rest samples at both ends are beam-on samples of that cut
    beam = cut[move]
    ends = np.array(stop_at, dtype=np.int64)
    return PartReference(program=program, offset=off, trajectory=traj, plans=tuple(plans),
                         feeds=feeds, move=move, beam_on=beam, stops=ends)
