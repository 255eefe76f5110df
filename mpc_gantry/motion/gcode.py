"""A small modal G-code interpreter for planar cutting programs: ``read_gcode -> PartProgram``.

Written here because no package fits: pygcode is a GPL-3 pre-alpha from 2017, and gcodeparser is
a tokenizer without modal state that reads ``G91.1`` as ``G91``. The dialect is the common core
of RS-274/NGC (LinuxCNC) for one plane; everything else is refused with its line number, the
word and the reason, never skipped (docs/part_programs.md lists every refusal).

Supported
---------
* ``G0`` rapid, ``G1`` line, ``G2``/``G3`` arc clockwise/counter-clockwise: centre format with
  ``I``/``J`` (incremental by default, ``G91.1``; absolute with ``G90.1``), radius format with
  ``R`` (negative ``R``: the arc longer than a half circle), full circles (``I``/``J`` with the
  end equal to the start).
* ``G17`` (the XY plane: the only one), ``G20``/``G21`` inch/mm, ``G90``/``G91`` absolute/
  incremental ``X``/``Y``, ``F`` in units per minute (modal), ``M3``/``M4`` beam on, ``M5`` beam
  off, ``M2``/``M30`` program end, ``N`` line numbers, comments ``( )`` and ``;``, ``%`` lines,
  lines without a G word (the motion mode is modal).
* ``G40``, ``G49``, ``G54``, ``G80``, ``G94`` are accepted because they state the only mode this
  interpreter has (no cutter or length compensation, the one work system, no canned cycle, feed
  per minute).

Conventions: the units must be declared (``G20``/``G21``) before the first length word, since a
factor 25.4 must not be guessed; ``G90`` and ``G91.1`` hold at the start; the start point is set
by the first ``G0`` (absolute ``X`` and ``Y``); a ``G0`` is a rapid with the beam off (as laser
controllers do in laser mode) whatever ``M3`` says; the words of a line take effect in the
RS-274/NGC order (``F``, then ``M3``/``M4``/``M5``, then the modes, then the motion, then
``M2``/``M30``).

Arcs are checked as LinuxCNC does: the distance from the centre to the end may differ from the
distance to the start by at most ``CENTER_ARC_RADIUS_TOLERANCE`` (2 * 0.01 * sqrt 2 mm, or
2 * 0.001 * sqrt 2 inch: the error of rounding every word to 0.01 mm / 0.001 inch), and a radius
``R`` may fall short of half the chord by at most ``RADIUS_TOLERANCE`` (0.00005 inch). Where
LinuxCNC cuts a spiral between the two radii, an accepted arc becomes the exact arc through both
end points nearest to the programmed one (:func:`~mpc_gantry.motion.part.arc_through`); if that
arc lies farther than the limit from the spiral (a long arc with a short chord), the spiral is
followed by arcs of at most 90 degrees (:func:`~mpc_gantry.motion.part.spiral_arcs`), and the arc
is refused only if those are still too far. The bound on the distance is reported in
``PartProgram.max_deviation``.

The interpreter makes one pass over the lines and does constant work per word: linear time.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

from mpc_gantry.errors import InputError
from mpc_gantry.motion.part import (
    LENGTH_UNITS,
    LineSegment,
    Move,
    PartProgram,
    PartSegment,
    Point,
    arc_through,
    spiral_arcs,
)

__all__ = [
    "CENTER_ARC_RADIUS_TOLERANCE",
    "RADIUS_TOLERANCE",
    "FULL_CIRCLE_SNAP",
    "read_gcode",
]

#: Largest |r_end - r_start| [m] of a centre-format arc (LinuxCNC interp_internal.hh defaults).
CENTER_ARC_RADIUS_TOLERANCE: dict[str, float] = {
    "mm": 2 * 0.01 * math.sqrt(2) * 1e-3,
    "inch": 2 * 0.001 * math.sqrt(2) * 0.0254,
}
#: How far [m] a radius R may fall short of half the chord (LinuxCNC RADIUS_TOLERANCE_INCH).
RADIUS_TOLERANCE = 0.00005 * 0.0254
#: An arc whose end is this close [m] to its start is the full circle (1 nm: 100 times finer than
#: the finest word, 0.0001 mm; only incremental rounding produces such a chord).
FULL_CIRCLE_SNAP = 1e-9

_WORD = re.compile(r"([A-Z])([+-]?(?:\d+\.?\d*|\.\d+))")
_LINE = re.compile(r"(?:[A-Z][+-]?(?:\d+\.?\d*|\.\d+))*")
_VALUE_LETTERS = frozenset("XYIJRFN")

# G codes as round(10 * number).
_MOTION = {0: 0, 10: 1, 20: 2, 30: 3}
_ACCEPTED_DEFAULTS = {
    400: "G40",
    490: "G49",
    540: "G54",
    800: "G80",
    940: "G94",
}
_REFUSED_G = {
    40: "G4 (dwell) is not supported: a dwell is not part of the path",
    50: "G5 (splines) is not supported: convert the curve to G1/G2/G3",
    180: "G18 selects the ZX plane; only G17 (the XY plane) is supported",
    190: "G19 selects the YZ plane; only G17 (the XY plane) is supported",
    280: "G28 (go home) is not supported: its target is machine state, not in the program",
    300: "G30 (go to a stored position) is not supported",
    410: "G41 (cutter compensation left) is not supported: program the compensated path",
    420: "G42 (cutter compensation right) is not supported: program the compensated path",
    430: "G43 (tool length offset) is not supported: the path is planar",
    530: "G53 (machine coordinates) is not supported: the program has one work system",
    610: "G61 (exact path) is not supported: path blending modes are not interpreted",
    640: "G64 (path blending) is not supported: it lets the controller leave the path",
    920: "G92 (coordinate offset) is not supported: place the part with the offset instead",
    930: "G93 (inverse-time feed) is not supported: F must be units per minute (G94)",
    950: "G95 (feed per revolution) is not supported: F must be units per minute (G94)",
}
_REFUSED_LETTERS = {
    "Z": "Z is a third axis; the path is planar (X and Y only)",
    "A": "A is a rotary axis; only X and Y are supported",
    "B": "B is a rotary axis; only X and Y are supported",
    "C": "C is a rotary axis; only X and Y are supported",
    "U": "U is an extra axis; only X and Y are supported",
    "V": "V is an extra axis; only X and Y are supported",
    "W": "W is an extra axis; only X and Y are supported",
    "K": "K is the Z offset of an arc centre, used outside G17 only",
    "S": "S (spindle speed / beam power) is not interpreted: power is not part of the path",
    "P": "P (dwell time / arc turns) is not supported",
    "T": "T (tool selection) is not supported",
    "O": "O words (subroutines, loops) are not supported",
    "L": "L is not supported",
    "Q": "Q is not supported",
    "D": "D (cutter compensation) is not supported",
    "H": "H (tool length offset) is not supported",
    "E": "E is not supported",
}
_SUPPORTED = (
    "G0 G1 G2 G3 G17 G20 G21 G40 G49 G54 G80 G90 G91 G90.1 G91.1 G94, "
    "M2 M3 M4 M5 M30, X Y I J R F N"
)


@dataclass
class _Line:
    """The words of one line: value by letter, G and M numbers as round(10 * value)."""

    words: dict[str, tuple[str, float]] = field(default_factory=dict)
    g: list[tuple[str, int]] = field(default_factory=list)
    m: list[tuple[str, int]] = field(default_factory=list)


@dataclass
class _Interpreter:
    source: str
    arc_tolerance: float | None
    units: str | None = None
    first_units: str | None = None
    absolute: bool = True
    ij_absolute: bool = False
    motion: int | None = None
    feed_word: float | None = None
    beam: bool = False
    x: float | None = None
    y: float | None = None
    pos: Point | None = None
    lineno: int = 0
    n_label: str = ""
    moves: list[Move] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    max_deviation: float = 0.0
    ended: bool = False
    # the move being collected: its segments, (cut, feed) and first/last line
    seg: list[PartSegment] = field(default_factory=list)
    key: tuple[bool, float | None] = (False, None)
    first_line: int = 0
    last_line: int = 0

    # ------------------------------------------------------------------ errors and words

    def refuse(self, word: str, allowed: str) -> NoReturn:
        where = f"line {self.lineno}" + (f" ({self.n_label})" if self.n_label else "")
        raise InputError(where, word, allowed, self.source)

    def scale(self, word: str) -> float:
        if self.units is None:
            self.refuse(
                word,
                "a length only after the units are declared: G21 (mm) or G20 (inch) on an "
                "earlier line or this one (a factor 25.4 is not guessed)",
            )
        return LENGTH_UNITS[self.units]

    # ------------------------------------------------------------------ tokenizing

    def strip(self, raw: str) -> str:
        """The line without comments and whitespace; refuses unbalanced parentheses."""
        out: list[str] = []
        i, n = 0, len(raw)
        while i < n:
            j = min((k for k in (raw.find("(", i), raw.find(";", i)) if k >= 0), default=n)
            chunk = raw[i:j]
            if ")" in chunk:
                self.refuse(")", "a ')' only closing a '(' comment")
            out.append(chunk)
            if j == n or raw[j] == ";":
                break
            close = raw.find(")", j + 1)
            if close < 0:
                self.refuse(raw[j:], "a comment closed with ')' on the same line")
            if "(" in raw[j + 1 : close]:
                self.refuse(raw[j:close + 1], "comments without nested '('")
            i = close + 1
        return "".join("".join(out).split())

    def tokenize(self, code: str) -> _Line:
        code = code.upper()
        if _LINE.fullmatch(code) is None:
            pos = 0
            for mt in _WORD.finditer(code):
                if mt.start() != pos:
                    break
                pos = mt.end()
            self.bad_text(code, pos)
        line = _Line()
        for letter, text in _WORD.findall(code):
            word = letter + text
            if letter == "G" or letter == "M":
                value = float(text) * 10.0
                tenth = round(value)
                if abs(value - tenth) > 1e-9:
                    self.refuse(word, f"one of {_SUPPORTED}")
                (line.g if letter == "G" else line.m).append((word, tenth))
                continue
            if letter not in _VALUE_LETTERS:
                why = _REFUSED_LETTERS.get(letter, "not a word of this dialect")
                self.refuse(word, f"{why} (supported: {_SUPPORTED})")
            if letter in line.words:
                self.refuse(word, f"one {letter} word per line (already {line.words[letter][0]})")
            if letter == "N":
                self.n_label = word  # named in any refusal of the rest of the line
            line.words[letter] = (word, float(text))
        return line

    def bad_text(self, code: str, pos: int) -> NoReturn:
        rest = code[pos:]
        ch = rest[:1]
        if ch == "#" or ch == "[":
            why = "parameters and expressions (#, [ ]) are not supported"
        elif ch == "/":
            why = "block delete (/) is not supported"
        elif ch.isalpha():
            why = f"a number after the letter {ch.upper()}"
        else:
            why = f"words of a letter and a number ({_SUPPORTED})"
        self.refuse(rest[:12], why)

    # ------------------------------------------------------------------ modes

    def apply_modes(self, line: _Line) -> int | None:
        """Set the modal state from the G words; return the motion G (0-3) of this line."""
        motion: int | None = None
        groups: dict[str, str] = {}

        def once(group: str, word: str) -> None:
            if group in groups:
                self.refuse(word, f"one {group} word per line (already {groups[group]})")
            groups[group] = word

        for word, tenth in line.g:
            if tenth in _MOTION:
                once("motion", word)
                motion = _MOTION[tenth]
            elif tenth == 170:
                once("plane", word)
            elif tenth in (200, 210):
                once("units", word)
                self.units = "inch" if tenth == 200 else "mm"
                self.first_units = self.first_units or self.units
            elif tenth in (900, 910):
                once("distance mode", word)
                self.absolute = tenth == 900
            elif tenth in (901, 911):
                once("arc distance mode", word)
                self.ij_absolute = tenth == 901
            elif tenth in _ACCEPTED_DEFAULTS:
                continue
            elif tenth in _REFUSED_G:
                self.refuse(word, _REFUSED_G[tenth])
            else:
                self.refuse(word, f"one of {_SUPPORTED}")
        return motion

    def apply_m(self, line: _Line) -> bool:
        """Beam words take effect before the motion; return True for M2/M30 (after it)."""
        beam_word: str | None = None
        end = False
        for word, tenth in line.m:
            if tenth in (30, 40, 50):
                if beam_word is not None:
                    self.refuse(word, f"one of M3/M4/M5 per line (already {beam_word})")
                beam_word = word
                self.beam = tenth != 50
            elif tenth in (20, 300):
                end = True
            else:
                self.refuse(word, f"one of {_SUPPORTED} (M{tenth / 10:g} is not interpreted)")
        return end

    # ------------------------------------------------------------------ motion

    def target(self, line: _Line) -> Point | None:
        """The end point of a motion from the X/Y words [m], or None if there are none."""
        xw, yw = line.words.get("X"), line.words.get("Y")
        if xw is None and yw is None:
            return None
        coords: list[float] = []
        for axis, w, cur in (("X", xw, self.x), ("Y", yw, self.y)):
            if w is None:
                if cur is None:
                    self.refuse(
                        f"{'Y' if axis == 'X' else 'X'} without {axis}",
                        f"both X and Y on the first move: {axis} is not known yet",
                    )
                coords.append(cur)
                continue
            v = w[1] * self.scale(w[0])
            if not self.absolute:
                if cur is None:
                    self.refuse(w[0], f"an absolute {axis} (G90) first: the start is unknown")
                v += cur
            coords.append(v)
        return (coords[0], coords[1])

    def run_motion(self, motion: int | None, line: _Line) -> None:
        has_arc_words = any(k in line.words for k in "IJR")
        mode = motion if motion is not None else self.motion
        if motion is not None:
            self.motion = motion
        end = self.target(line)
        if mode in (2, 3):
            if end is None:
                if motion is not None or has_arc_words:
                    self.refuse(
                        f"G{mode}" if motion is not None else "I/J/R without X/Y",
                        "an arc with its end point: X and/or Y (all axes missing)",
                    )
                return
            self.arc(mode, end, line)
            return
        if has_arc_words:
            w = next(line.words[k][0] for k in "IJR" if k in line.words)
            self.refuse(w, "I, J and R only with G2 or G3")
        if end is None:
            return
        if mode is None:
            self.refuse(
                "X/Y without a motion mode",
                "a G0, G1, G2 or G3 on this or an earlier line before coordinates",
            )
        if mode == 0:
            self.rapid(end)
        else:
            self.line_to(end)

    def set_pos(self, p: Point) -> None:
        self.pos = p
        self.x, self.y = p

    def rapid(self, end: Point) -> None:
        if self.pos is None:
            self.set_pos(end)
            self.notes.append(f"line {self.lineno}: the first G0 sets the start point")
            return
        self.add(LineSegment(self.pos, end), cut=False, feed=None, word="G0")

    def feed(self, word: str) -> float:
        if self.feed_word is None:
            self.refuse(word, "a feed F (units per minute) on this or an earlier line")
        return self.feed_word * self.scale("F") / 60.0

    def start(self, word: str) -> Point:
        if self.pos is None:
            self.refuse(word, "a G0 to an absolute X and Y first: the start point is unknown")
        return self.pos

    def line_to(self, end: Point) -> None:
        start = self.start("G1")
        self.add(LineSegment(start, end), cut=self.beam, feed=self.feed("G1"), word="G1")

    def arc(self, mode: int, end: Point, line: _Line) -> None:
        word = f"G{mode}"
        start = self.start(word)
        feed = self.feed(word)
        direction = 1.0 if mode == 3 else -1.0
        if "R" in line.words:
            if "I" in line.words or "J" in line.words:
                self.refuse(line.words["R"][0], "either R or I/J on an arc, not both")
            segs = [self.arc_r(start, end, direction, line.words["R"])]
        else:
            segs = self.arc_ij(start, end, direction, line)
        for seg in segs:
            self.add(seg, cut=self.beam, feed=feed, word=word)

    def arc_center(self, start: Point, line: _Line) -> Point:
        iw, jw = line.words.get("I"), line.words.get("J")
        if iw is None and jw is None:
            self.refuse("G2/G3 without I, J or R", "an arc centre: I and/or J, or a radius R")
        if self.ij_absolute:
            if iw is None or jw is None:
                self.refuse(
                    (iw or jw or ("", 0.0))[0], "both I and J in absolute arc mode (G90.1)"
                )
            return (iw[1] * self.scale(iw[0]), jw[1] * self.scale(jw[0]))
        ci = iw[1] * self.scale(iw[0]) if iw is not None else 0.0
        cj = jw[1] * self.scale(jw[0]) if jw is not None else 0.0
        return (start[0] + ci, start[1] + cj)

    def arc_ij(
        self, start: Point, end: Point, direction: float, line: _Line
    ) -> list[PartSegment]:
        center = self.arc_center(start, line)
        assert self.units is not None  # a centre was read, so the units are known
        tol = self.arc_tolerance
        if tol is None:
            tol = CENTER_ARC_RADIUS_TOLERANCE[self.units]
        if start != end and math.dist(start, end) < FULL_CIRCLE_SNAP:
            self.notes.append(
                f"line {self.lineno}: end {math.dist(start, end):.2g} m from the start: "
                "cut as the full circle"
            )
            self.max_deviation = max(self.max_deviation, math.dist(start, end))
            end = start
        r1, r2 = math.dist(start, center), math.dist(end, center)
        if min(r1, r2) < 0.1 * tol:
            self.refuse(
                self.arc_words(line), "an arc of nonzero radius (the centre is on an end point)"
            )
        mismatch = abs(r1 - r2)
        if mismatch > tol:
            self.refuse(
                self.arc_words(line),
                f"an end point on the start circle: radius to the end {r2 * 1e3:.6g} mm differs "
                f"from radius to the start {r1 * 1e3:.6g} mm by {mismatch * 1e3:.4g} mm, "
                f"over the limit {tol * 1e3:.4g} mm",
            )
        seg, dev = arc_through(start, end, center, direction)
        segs = [seg]
        if dev > tol:
            # one arc through both ends is too far from the controller's spiral (a long arc
            # with a short chord): follow the spiral with arcs of at most 90 degrees
            segs, dev = spiral_arcs(start, end, center, direction)
            if dev > tol:
                self.refuse(
                    self.arc_words(line),
                    f"an arc close to a circle: arcs through its end points lie {dev * 1e3:.4g} "
                    f"mm from the programmed spiral, over the limit {tol * 1e3:.4g} mm",
                )
            self.notes.append(
                f"line {self.lineno}: cut as {len(segs)} arcs along the controller's spiral "
                f"(radius {r1 * 1e3:.6g} -> {r2 * 1e3:.6g} mm), deviation {dev:.3g} m"
            )
        self.max_deviation = max(self.max_deviation, dev)
        return segs

    def arc_words(self, line: _Line) -> str:
        return " ".join(line.words[k][0] for k in "XYIJ" if k in line.words)

    def arc_r(
        self, start: Point, end: Point, direction: float, rword: tuple[str, float]
    ) -> PartSegment:
        r_prog = rword[1] * self.scale(rword[0])
        if start == end:
            self.refuse(rword[0], "an R arc whose end differs from its start (use I/J for a "
                        "full circle)")
        if r_prog == 0.0:
            self.refuse(rword[0], "a nonzero radius R")
        rad = abs(r_prog)
        half = 0.5 * math.dist(start, end)
        if half - rad > RADIUS_TOLERANCE:
            self.refuse(
                rword[0],
                f"a radius reaching the end point: |R| = {rad * 1e3:.6g} mm is shorter than "
                f"half the chord {half * 1e3:.6g} mm by more than "
                f"{RADIUS_TOLERANCE * 1e3:.4g} mm",
            )
        # LinuxCNC arc_data_r: the centre on the chord's bisector, left of the chord for a
        # short G3 arc (or a long G2 one), right otherwise.
        mx, my = 0.5 * (start[0] + end[0]), 0.5 * (start[1] + end[1])
        ux, uy = (end[0] - start[0]) / (2 * half), (end[1] - start[1]) / (2 * half)
        off = math.sqrt(max(rad * rad - half * half, 0.0))
        side = direction * (1.0 if r_prog > 0 else -1.0)
        center = (mx - side * off * uy, my + side * off * ux)
        seg, dev = arc_through(start, end, center, direction, radius=rad)
        self.max_deviation = max(self.max_deviation, dev)
        return seg

    # ------------------------------------------------------------------ moves

    def add(self, seg: PartSegment, cut: bool, feed: float | None, word: str) -> None:
        if seg.start == seg.end and isinstance(seg, LineSegment):
            self.notes.append(f"line {self.lineno}: zero-length {word} dropped (no motion)")
            return
        key = (cut, feed)
        if self.seg and key != self.key:
            self.flush()
        if not self.seg:
            self.key, self.first_line = key, self.lineno
        self.seg.append(seg)
        self.last_line = self.lineno
        self.set_pos(seg.end)

    def flush(self) -> None:
        if not self.seg:
            return
        cut, feed = self.key
        lines = (
            f"line {self.first_line}"
            if self.first_line == self.last_line
            else f"lines {self.first_line}-{self.last_line}"
        )
        self.moves.append(Move(tuple(self.seg), cut=cut, feed=feed, origin=lines))
        self.seg = []

    def run_line(self, raw: str) -> None:
        self.n_label = ""
        code = self.strip(raw)
        if not code or code == "%":
            return
        line = self.tokenize(code)
        fw = line.words.get("F")
        if fw is not None:
            if not fw[1] > 0.0:
                self.refuse(fw[0], "a feed F > 0 (units per minute)")
            self.feed_word = fw[1]
        end = self.apply_m(line)
        motion = self.apply_modes(line)
        self.run_motion(motion, line)
        self.ended = end


def _read_source(source: str | os.PathLike[str]) -> tuple[str, str]:
    if isinstance(source, str) and "\n" in source:
        return source, "<G-code text>"
    path = Path(source)
    try:
        return path.read_text(encoding="utf-8-sig", errors="strict"), str(path)
    except FileNotFoundError:
        raise InputError(
            "gcode", str(source), "an existing file, or program text with a newline"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError("gcode", str(source), f"a readable UTF-8 text file ({exc})") from None


def read_gcode(
    source: str | os.PathLike[str],
    *,
    arc_tolerance: float | None = None,
    default_units: str | None = None,
) -> PartProgram:
    """Interpret a G-code program into a :class:`~mpc_gantry.motion.part.PartProgram`.

    Parameters
    ----------
    source : str or path-like
        A file, or the program text itself (a ``str`` containing a newline).
    arc_tolerance : float, optional
        Largest |r_end - r_start| of a centre-format arc [m], and largest distance between a
        programmed arc and the exact arc that replaces it. Default
        :data:`CENTER_ARC_RADIUS_TOLERANCE` of the active units (28.3 um in mm, 71.8 um in inch).
    default_units : {"mm", "inch"}, optional
        Units in force before the program's first G20/G21 (default: none; a length before the
        units are declared is refused).

    Returns
    -------
    PartProgram
        Moves in metres; ``feed`` in m/s; ``units`` the first declared.

    Raises
    ------
    InputError
        ``line N``: the word and why it was refused (unsupported word, missing coordinate,
        second plane, arc end off the start circle, ...).
    """
    text, name = _read_source(source)
    if arc_tolerance is not None and not (math.isfinite(arc_tolerance) and arc_tolerance > 0):
        raise InputError("arc_tolerance", arc_tolerance, "a length > 0 in m")
    if default_units is not None and default_units not in ("mm", "inch"):
        raise InputError("default_units", default_units, "'mm' or 'inch'")
    it = _Interpreter(source=name, arc_tolerance=arc_tolerance, units=default_units)
    it.first_units = default_units
    lines = text.splitlines()
    for lineno, raw in enumerate(lines, start=1):
        it.lineno = lineno
        it.run_line(raw)
        if it.ended:
            # RS-274/NGC ignores what follows M2/M30; say how much that is
            rest = sum(1 for r in lines[lineno:] if r.strip() not in ("", "%"))
            if rest:
                it.notes.append(f"line {lineno}: program end; {rest} later lines not run")
            break
    it.flush()
    if not it.moves:
        raise InputError("gcode", name, "a program with at least one move", name)
    return PartProgram(
        moves=tuple(it.moves),
        units=it.first_units or "mm",
        source=name,
        max_deviation=it.max_deviation,
        notes=tuple(it.notes),
    )
