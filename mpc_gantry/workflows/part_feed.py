"""The fastest certified feed of a part: bisection on the feed scale, with a verified answer
(docs/part_programs.md, "The fastest certified feed").

A trial at scale ``s`` multiplies every cut's feed by ``s`` **and** designs the set bank for that
feed: the reference's per-axis speed box becomes ``min(v_max_i, s * F_max)`` (``F_max`` the
largest cut feed), which the rapids then also keep. The bank depends on that box (the force budget
is taken over the sets' speeds, so a faster cut gets a larger W and a larger bound); a bank built
for the machine's full speed would certify every feed below it at the same bound, and the search
would say nothing. A trial passes when the part certifies (PASS) on its own bank. The answer is a
scale whose trial passed, with the trial at 1.1 times it failed (or the machine's speed limit
reached): both are real certifications, kept in ``trials``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mpc_gantry.errors import InputError, NotCertifiableError
from mpc_gantry.motion.part import Move, PartProgram
from mpc_gantry.motion.part_reference import move_feeds
from mpc_gantry.workflows.part_certification import (
    PartCertification,
    certify_part,
    part_of_scenario,
)
from mpc_gantry.workflows.runs import load_scenario_machine
from mpc_gantry.workflows.scenario import Scenario

__all__ = ["ABOVE", "MIN_SCALE", "FeedSearch", "contour_program", "fastest_feed",
           "feed_trial_scenario"]

#: The verified answer's margin: the trial at ABOVE times the answer must fail.
ABOVE = 1.1
#: Smallest feed scale tried: a trial's cost grows with the cut's duration, i.e. as 1 / scale.
MIN_SCALE = 1.0 / 16.0


@dataclass
class FeedSearch:
    """The fastest certified feed of a program (or one contour).

    Attributes
    ----------
    feed : float or None
        Fastest certified feed [m/s] of the cut with the largest programmed feed (the others
        scale with it); None when no feed down to ``MIN_SCALE`` times the program's certifies.
    scale : float or None
        The feed scale of ``feed`` (dimensionless).
    above : float or None
        The feed [m/s] at ``ABOVE`` times ``scale`` that failed; None when ``limited_by`` is the
        machine.
    limited_by : str
        ``"tolerance"`` (the trial above failed), ``"machine speed limit"`` (the feed reached
        the per-axis speed limit and still certified), or ``"not certifiable"``.
    trials : list of dict
        Every trial: ``scale``, ``feed_m_s``, ``verdict``, ``reason``.
    certification : PartCertification or None
        The certificate at ``feed``.
    label : str
        ``"part"`` or the contour's origin.
    """

    feed: float | None
    scale: float | None
    above: float | None
    limited_by: str
    trials: list[dict[str, Any]] = field(default_factory=list)
    certification: PartCertification | None = None
    label: str = "part"

    def to_dict(self) -> dict[str, Any]:
        """``summary.json``'s entry."""
        return {"label": self.label, "feed_m_s": self.feed, "scale": self.scale,
                "above_feed_m_s": self.above, "limited_by": self.limited_by,
                "trials": list(self.trials)}


def feed_trial_scenario(sc: Scenario, program: PartProgram, scale: float,
                        feed: float | None = None) -> tuple[Scenario, float]:
    """The scenario of one trial: the speed box ``min(v_max_i, scale * F_max)``.

    Parameters
    ----------
    sc : Scenario
    program : PartProgram
    scale : float
        Feed scale (dimensionless, > 0).
    feed : float, optional
        The cut feed [m/s] replacing the program's.

    Returns
    -------
    scenario : Scenario
    f_max : float
        The largest cut feed at ``scale`` [m/s].
    """
    feeds = [f for f, m in zip(move_feeds(program, feed, scale), program.moves, strict=True)
             if f is not None and m.cut]
    if not feeds:
        raise InputError("part", program.source, "a program with a cut move")
    f_max = max(feeds)
    v = (min(sc.feed.v_max[0], f_max), min(sc.feed.v_max[1], f_max))
    return dataclasses.replace(sc, feed=dataclasses.replace(sc.feed, v_max=v)), f_max


def _trial(sc: Scenario, program: PartProgram, scale: float, feed: float | None,
           cache_dir: str | Path | None) -> tuple[str, str, PartCertification | None, float]:
    from mpc_gantry.sets import get_pair

    _, policy, offset, _ = part_of_scenario(sc)
    s_t, f_max = feed_trial_scenario(sc, program, scale, feed)
    machine = load_scenario_machine(s_t)
    try:
        pair, _ = get_pair(s_t, machine, cache_dir)
    except NotCertifiableError as exc:
        return "FAIL", f"no verified set pair: {exc}", None, f_max
    pc = certify_part(s_t, program, policy=policy, offset=offset, feed=feed, feed_scale=scale,
                      pair=pair)
    reason = "" if pc.verdict == "PASS" else "; ".join(pc.certification.reasons)
    return pc.verdict, reason, pc, f_max


def fastest_feed(
    sc: Scenario,
    *,
    program: PartProgram | None = None,
    label: str = "part",
    cache_dir: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
    max_trials: int = 40,
) -> FeedSearch:
    """Fastest certified feed of a part scenario's program (or of ``program``).

    Parameters
    ----------
    sc : Scenario
        A ``kind = "part"`` scenario: machine, tolerance, corner policy, placement, the feed.
    program : PartProgram, optional
        The program searched (one contour of the part, say); default the scenario's.
    label : str
        Name of the result.
    cache_dir : path-like, optional
        Set-bank cache (each trial's bank is cached under its own design key).
    progress : callable, optional
        ``progress(message)`` before each trial.
    max_trials : int
        Cap on the number of trials.

    Returns
    -------
    FeedSearch
    """
    prog0, _, _, feed = part_of_scenario(sc)
    prog = program if program is not None else prog0
    _, f1 = feed_trial_scenario(sc, prog, 1.0, feed)
    search = _Search(sc, prog, feed, cache_dir, progress or (lambda msg: None), max_trials,
                     s_max=min(sc.feed.v_max) / f1, label=label)
    return search.solve()


class _Search:
    """The trials of one search, by scale (``s_max``: the scale where the largest cut feed
    reaches the per-axis speed limit; beyond it the feed is capped)."""

    def __init__(self, sc: Scenario, prog: PartProgram, feed: float | None,
                 cache_dir: str | Path | None, say: Callable[[str], None], max_trials: int,
                 s_max: float, label: str):
        self.sc, self.prog, self.feed, self.cache_dir = sc, prog, feed, cache_dir
        self.say, self.max_trials, self.s_max, self.label = say, max_trials, s_max, label
        self.trials: list[dict[str, Any]] = []
        self.results: dict[float, tuple[str, PartCertification | None, float]] = {}

    def run(self, s: float) -> bool:
        """Whether the trial at scale ``s`` (capped at ``s_max``) certifies."""
        s = min(s, self.s_max)
        if s not in self.results:
            if len(self.trials) >= self.max_trials:
                raise InputError("max_trials", self.max_trials,
                                 "enough trials to bracket the feed")
            self.say(f"feed trial {len(self.trials) + 1}: scale {s:.4g}")
            verdict, reason, pc, f = _trial(self.sc, self.prog, s, self.feed, self.cache_dir)
            self.results[s] = (verdict, pc, f)
            self.trials.append({"scale": s, "feed_m_s": f, "verdict": verdict,
                                "reason": reason})
        return self.results[s][0] == "PASS"

    def grow(self, lo: float) -> tuple[float, float] | None:
        """From a passing ``lo``: double until a trial fails; (last passing, failing) scales,
        None when the speed limit is reached passing."""
        while lo < self.s_max:
            nxt = min(lo * 2.0, self.s_max)
            if not self.run(nxt):
                return lo, nxt
            lo = nxt
        return None

    def done(self, lo: float, up: float | None, why: str) -> FeedSearch:
        _, pc, f = self.results[lo]
        above = self.results[up][2] if up is not None else None
        return FeedSearch(feed=f, scale=lo, above=above, limited_by=why, trials=self.trials,
                          certification=pc, label=self.label)

    def solve(self) -> FeedSearch:
        """Bracket, bisect to ``ABOVE``, and verify the answer."""
        if self.run(1.0):
            bracket = self.grow(1.0)
            if bracket is None:
                return self.done(self.s_max, None, "machine speed limit")
            lo, hi = bracket
        else:
            hi = 1.0
            while not self.run(hi / 2.0):
                hi /= 2.0
                if hi <= MIN_SCALE:
                    return FeedSearch(None, None, None, "not certifiable", self.trials, None,
                                      self.label)
            lo = hi / 2.0
        while True:
            while hi > lo * ABOVE:
                mid = math.sqrt(lo * hi)
                if self.run(mid):
                    lo = mid
                else:
                    hi = mid
            up = min(lo * ABOVE, self.s_max)
            if up <= lo:
                return self.done(lo, None, "machine speed limit")
            if not self.run(up):
                return self.done(lo, up, "tolerance")
            # passed above a failure (the verdict is not monotone in the feed): search above
            bracket = self.grow(up)
            if bracket is None:
                return self.done(self.s_max, None, "machine speed limit")
            lo, hi = bracket


def contour_program(program: PartProgram, move: int) -> PartProgram:
    """One cut move of ``program`` as a program of its own (started at rest, no rapids).

    Parameters
    ----------
    program : PartProgram
    move : int
        Index of a cut move.
    """
    if not (isinstance(move, int) and 0 <= move < len(program.moves)):
        raise InputError("move", move, f"a move index in [0, {len(program.moves) - 1}]")
    m: Move = program.moves[move]
    if not m.cut:
        raise InputError("move", move, "the index of a cut move")
    return dataclasses.replace(program, moves=(m,), notes=())
