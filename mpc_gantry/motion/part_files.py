"""A part program file read by its extension, and the head range a placed part needs
(docs/part_programs.md, "Scenarios and the command line")."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from mpc_gantry.errors import InputError
from mpc_gantry.motion.dxf import DEFAULT_LEAD_IN, read_dxf
from mpc_gantry.motion.gcode import read_gcode
from mpc_gantry.motion.part import PartProgram
from mpc_gantry.validation import check_number

__all__ = ["PART_EXTENSIONS", "HEAD_MARGIN", "part_kind", "read_part", "head_range"]

#: File extensions of part programs and the reader of each.
PART_EXTENSIONS = {".nc": "gcode", ".gcode": "gcode", ".ngc": "gcode", ".dxf": "dxf"}
#: Margin [m] added on both sides of a part's head extent when a bank's range is chosen from it:
#: the head follows the reference within the certified head error (tens of um) and the judge
#: refuses a run whose head leaves the bank's range; 1 mm is far above that error.
HEAD_MARGIN = 1e-3


def part_kind(path: str | os.PathLike[str], field: str = "part") -> str:
    """``"gcode"`` or ``"dxf"`` from the file's extension.

    Parameters
    ----------
    path : path-like
        The part file.
    field : str
        Name of the field in refusals.

    Raises
    ------
    InputError
        An unknown extension, or no such file.
    """
    p = Path(path)
    kind = PART_EXTENSIONS.get(p.suffix.lower())
    if kind is None:
        raise InputError(field, str(path), f"a part file ending in "
                         f"{', '.join(sorted(PART_EXTENSIONS))}")
    if not p.is_file():
        raise InputError(field, str(path), "an existing part file")
    return kind


def read_part(path: str | os.PathLike[str], *, feed: float | None = None,
              lead_in: float = DEFAULT_LEAD_IN, field: str = "part") -> PartProgram:
    """Read a G-code or DXF part program by its extension.

    Parameters
    ----------
    path : path-like
        ``.nc``, ``.gcode``, ``.ngc`` or ``.dxf``.
    feed : float, optional
        Feed of the cuts [m/s]: required for a DXF (a drawing has no F); a G-code program keeps
        its own F (the feed override is applied when the reference is built).
    lead_in : float
        Lead-in length of a DXF's contours [m].
    field : str
        Name of the field in refusals.

    Returns
    -------
    PartProgram
    """
    kind = part_kind(path, field)
    if kind == "gcode":
        return read_gcode(path)
    if feed is None:
        raise InputError("feed", None, f"a feed in m/s for the drawing {path} (a DXF has no F)")
    return read_dxf(path, feed=check_number("feed", feed, unit="m/s", low=0.0, low_open=True),
                    lead_in=lead_in)


def head_range(program: PartProgram, offset: Sequence[float] = (0.0, 0.0),
               margin: float = HEAD_MARGIN) -> tuple[float, float]:
    """(lo, hi) [m] of the head axis x the placed part needs, widened by ``margin`` [m].

    Parameters
    ----------
    program : PartProgram
    offset : (float, float)
        Placement on the bed [m].
    margin : float
        Added on both sides [m].
    """
    lo, hi = program.bounding_box(offset)
    m = check_number("margin", margin, unit="m", low=0.0)
    return float(lo[0]) - m, float(hi[0]) + m
