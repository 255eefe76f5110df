"""Figures of the reports: creation, PNG rendering and embedding in the page.

The reports draw with matplotlib's object API on the Agg canvas (:func:`new_figure`, then
:func:`figure_png`), never through pyplot: no global figure state, no display needed, safe in
worker processes. A rendered figure travels as a :class:`Plot` and is embedded as a base64
``data:`` URI (:func:`png_data_uri`, :func:`figure_html`), so that the page opens offline.
matplotlib is imported only when a figure is made (the CLI starts faster without it).

Public API: :class:`Plot`, :func:`new_figure`, :func:`figure_png`, :func:`png_data_uri`,
:func:`figure_html`.
"""

from __future__ import annotations

import base64
import io
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mpc_gantry.reports.html import escape

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["Plot", "figure_html", "figure_png", "new_figure", "png_data_uri"]

#: Resolution of every report figure [dots per inch].
DPI = 100


@dataclass(frozen=True)
class Plot:
    """One rendered figure of a report.

    Attributes
    ----------
    id : str
        Stable identifier (``data-plot`` attribute in the HTML, ``plot-<id>`` anchor).
    title : str
        Heading above the figure (plain text).
    caption : str
        What is shown and how to read it (plain text).
    png : bytes
        The rendered image.
    """

    id: str
    title: str
    caption: str
    png: bytes


def new_figure(w: float = 7.5, h: float = 3.6) -> Figure:
    """An empty figure with constrained layout, not attached to pyplot.

    Parameters
    ----------
    w, h : float
        Width and height [in] (at 100 dpi: 100 pixels per inch).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=DPI, layout="constrained")


def figure_png(fig: Figure) -> bytes:
    """Render ``fig`` on an Agg canvas to PNG bytes.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure from :func:`new_figure`.

    Returns
    -------
    bytes
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def png_data_uri(png: bytes) -> str:
    """``data:image/png;base64,...``: the image inside the page, nothing to fetch.

    Parameters
    ----------
    png : bytes
        PNG file content.

    Returns
    -------
    str
    """
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def figure_html(plot: Plot) -> str:
    """A ``<figure>`` with heading, image and caption.

    The ``<img>`` carries ``data-plot="<id>"``, which the certification report's on-load script
    counts to tell a headless browser how many plots decoded.

    Parameters
    ----------
    plot : Plot
        The rendered figure.

    Returns
    -------
    str
        Trusted HTML.
    """
    pid, title = escape(plot.id), escape(plot.title)
    return (
        f'<figure id="plot-{pid}"><h3>{title}</h3>'
        f'<img data-plot="{pid}" alt="{title}" src="{png_data_uri(plot.png)}">'
        f"<figcaption>{escape(plot.caption)}</figcaption></figure>"
    )
