"""Write the sample plate as DXF (with ezdxf) and as G-code: the same part twice.

The plate (mm): a 200 x 120 rectangle with 10 mm corner radii (an LWPOLYLINE with bulges), four
4 mm round holes near the corners and a 20 mm one (CIRCLEs), a horizontal slot drawn as separate
LINEs and ARCs (shuffled and partly reversed, so the reader has to chain them) and a vertical
slot as a closed LWPOLYLINE with half-circle bulges, and a slot inclined at 30 degrees (a
polyline whose corners are not on the 0.0001 mm grid, so that the G-code words are rounded).

``sample_plate.nc`` is written from what :func:`mpc_gantry.motion.dxf.read_dxf` makes of the
drawing (same contour order, directions and lead-ins), by the small G-code writer below:
coordinates to 0.0001 mm, arcs in centre format with incremental I/J, F in mm/min. Reading both
files back must give the same path to 1 um (tests/test_dxf.py).

Run ``python scenarios/parts/make_sample_plate.py`` to rewrite both files next to this script.
"""

from __future__ import annotations

import math
from pathlib import Path

from ezdxf.filemanagement import new as new_drawing

from mpc_gantry.motion.dxf import read_dxf
from mpc_gantry.motion.part import ArcSegment, PartProgram

__all__ = [
    "CORNER_RADIUS",
    "FEED",
    "HEIGHT",
    "HOLES",
    "LEAD_IN",
    "SLOTS",
    "WIDTH",
    "main",
    "write_dxf",
    "write_gcode",
]

WIDTH, HEIGHT, CORNER_RADIUS = 200.0, 120.0, 10.0  # mm
#: Round holes: (x, y, radius) [mm].
HOLES = ((15.0, 15.0, 4.0), (185.0, 15.0, 4.0), (15.0, 105.0, 4.0), (185.0, 105.0, 4.0),
         (60.0, 60.0, 20.0))
#: Slots: (x0, y0, x1, y1, radius) [mm], centre line from (x0, y0) to (x1, y1).
SLOTS = (
    (110.0, 40.0, 160.0, 40.0, 6.0),
    (140.0, 70.0, 140.0, 100.0, 5.0),
    (95.0, 75.0, 95.0 + 25.0 * math.cos(math.pi / 6), 75.0 + 25.0 * math.sin(math.pi / 6), 4.0),
)
FEED = 0.025  # m/s (1500 mm/min)
LEAD_IN = 0.002  # m


def write_dxf(path: Path) -> None:
    """The plate as a DXF drawing in mm."""
    doc = new_drawing("R2010")
    doc.units = 4  # $INSUNITS: millimetres
    msp = doc.modelspace()
    w, h, r = WIDTH, HEIGHT, CORNER_RADIUS
    b = math.tan(math.pi / 8)  # bulge of a 90 degree corner: tan(sweep / 4)
    outer = [
        (r, 0, 0), (w - r, 0, b), (w, r, 0), (w, h - r, b),
        (w - r, h, 0), (r, h, b), (0, h - r, 0), (0, r, b),
    ]
    msp.add_lwpolyline(outer, format="xyb", close=True)
    for x, y, rad in HOLES:
        msp.add_circle((x, y), rad)
    # slot 1 as separate entities, in a shuffled order, one line reversed
    x0, y0, x1, y1, rad = SLOTS[0]
    msp.add_arc((x0, y0), rad, 90, 270)
    msp.add_line((x0, y0 - rad), (x1, y1 - rad))
    msp.add_line((x0, y0 + rad), (x1, y1 + rad))  # reversed with respect to the cut
    msp.add_arc((x1, y1), rad, 270, 90)
    # slot 2 as a closed polyline with half-circle bulges
    x0, y0, x1, y1, rad = SLOTS[1]
    msp.add_lwpolyline(
        [(x1 - rad, y1, 0), (x0 - rad, y0, 1), (x0 + rad, y0, 0), (x1 + rad, y1, 1)],
        format="xyb", close=True,
    )
    # slot 3, inclined: the same construction along the unit direction u, normal n
    x0, y0, x1, y1, rad = SLOTS[2]
    length = math.hypot(x1 - x0, y1 - y0)
    nx, ny = -(y1 - y0) / length * rad, (x1 - x0) / length * rad
    msp.add_lwpolyline(
        [(x0 + nx, y0 + ny, 1), (x0 - nx, y0 - ny, 0), (x1 - nx, y1 - ny, 1),
         (x1 + nx, y1 + ny, 0)],
        format="xyb", close=True,
    )
    doc.saveas(path)


def _mm(v: float) -> str:
    """A length [m] as mm to 0.0001 mm, without a negative zero."""
    text = f"{v * 1e3:.4f}"
    return "0.0000" if text == "-0.0000" else text


def _xy(p: tuple[float, float]) -> str:
    return f"X{_mm(p[0])} Y{_mm(p[1])}"


def write_gcode(program: PartProgram, path: Path) -> None:
    """``program`` as G-code in mm (G21), absolute (G90), incremental I/J (G91.1)."""
    lines = ["%", "(sample plate: written by make_sample_plate.py from sample_plate.dxf)",
             "G17 G21 G90 G91.1 G94", f"G0 {_xy(program.start)}"]
    feed_set = False
    for move in program.moves:
        if not move.cut:
            lines += [f"G0 {_xy(s.end)}" for s in move.segments]
            continue
        assert move.feed is not None
        lines += [f"; {move.origin}", "M3"]
        for seg in move.segments:
            f = "" if feed_set else f" F{move.feed * 60e3:.0f}"
            feed_set = True
            if isinstance(seg, ArcSegment):
                g = "G3" if seg.sweep > 0 else "G2"
                i, j = _mm(seg.center[0] - seg.start[0]), _mm(seg.center[1] - seg.start[1])
                lines.append(f"{g} {_xy(seg.end)} I{i} J{j}{f}")
            else:
                lines.append(f"G1 {_xy(seg.end)}{f}")
        lines.append("M5")
    lines += ["M2", "%"]
    numbered, k = [], 0
    for ln in lines:
        if not ln.startswith(("%", "(", ";")):
            k += 10
            ln = f"N{k} {ln}"
        numbered.append(ln)
    path.write_text("\n".join(numbered) + "\n", encoding="utf-8")


def main() -> None:
    """Rewrite sample_plate.dxf and sample_plate.nc next to this script."""
    here = Path(__file__).resolve().parent
    write_dxf(here / "sample_plate.dxf")
    program = read_dxf(here / "sample_plate.dxf", feed=FEED, lead_in=LEAD_IN)
    write_gcode(program, here / "sample_plate.nc")


if __name__ == "__main__":
    main()
