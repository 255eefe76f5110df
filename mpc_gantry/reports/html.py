"""HTML building blocks shared by the three reports (certification, campaign, identification).

Every report is one self-contained page: the shell of :func:`page` (inline CSS, an optional inline
script, no external resource), tables from :func:`table`, numbers through :func:`fmt_num`, and
every piece of text that did not come from this package through :func:`escape`. The cells
:func:`table` takes are trusted HTML, so escaping happens once, where the text enters.

Public API: :func:`escape`, :func:`fmt_num`, :func:`table`, :func:`ok_cell`, :func:`page`.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["escape", "fmt_num", "ok_cell", "page", "table"]


def escape(x: Any) -> str:
    """``str(x)`` with ``& < > " '`` escaped, safe as element text and as a quoted attribute.

    Parameters
    ----------
    x : Any
        Anything; it is converted with ``str``.

    Returns
    -------
    str
    """
    return html.escape(str(x), quote=True)


def fmt_num(x: Any, scale: float = 1.0, fmt: str = ".4g") -> str:
    """A number for a report cell: ``x * scale`` formatted with ``fmt``.

    ``None`` (a number the summary does not have, e.g. from a diverged run) shows as ``n/a``;
    non-finite values as ``nan``/``inf``; anything that is not a number as its escaped text.

    Parameters
    ----------
    x : Any
        The value, in SI units.
    scale : float
        Factor to the unit shown (e.g. ``1e3`` for metres shown in millimetres).
    fmt : str
        Format specification of :func:`format`.

    Returns
    -------
    str
        Trusted HTML.
    """
    if x is None:
        return "n/a"
    try:
        v = float(x) * scale
    except (TypeError, ValueError):
        return escape(x)
    return format(v, fmt) if math.isfinite(v) else str(v)


def table(header: Sequence[str] | None, rows: Sequence[Sequence[str]],
          num_cols: tuple[int, ...] = ()) -> str:
    """An HTML table.

    Parameters
    ----------
    header : sequence of str or None
        Column headings (trusted HTML); ``None`` for a key/value table without a heading row.
    rows : sequence of sequences of str
        The cells, trusted HTML: escape text with :func:`escape` before.
    num_cols : tuple of int
        Indices of the columns that hold numbers (right-aligned, class ``num``).

    Returns
    -------
    str
    """
    h = "".join(f"<th>{c}</th>" for c in header or ())
    body = []
    for r in rows:
        cells = "".join(
            f'<td class="num">{c}</td>' if i in num_cols else f"<td>{c}</td>"
            for i, c in enumerate(r)
        )
        body.append(f"<tr>{cells}</tr>")
    head = f"<tr>{h}</tr>" if header else ""
    return f"<table>{head}{''.join(body)}</table>"


def ok_cell(ok: bool) -> str:
    """``yes`` (class ``ok``) or a bold ``NO`` (class ``bad``): a check that held or failed."""
    return '<span class="ok">yes</span>' if ok else '<span class="bad">NO</span>'


def page(title: str, body: str, css: str, *, script: str | None = None,
         body_attrs: Mapping[str, str] | None = None) -> str:
    """The whole document: doctype, head with inline style (and script), body.

    Parameters
    ----------
    title : str
        Plain text of ``<title>`` (escaped here).
    body : str
        Trusted HTML of ``<body>``.
    css : str
        The style sheet, inlined so that the page opens offline.
    script : str, optional
        An inline script (no ``src``: the page loads nothing).
    body_attrs : mapping of str to str, optional
        Attributes of ``<body>`` (values escaped here), e.g. the verdict a script can read.

    Returns
    -------
    str
        The document, ending in a newline.
    """
    js = f"<script>{script}</script>" if script is not None else ""
    attrs = "".join(f" {k}='{escape(v)}'" for k, v in (body_attrs or {}).items())
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>{escape(title)}</title><style>{css}</style>{js}</head>"
        f"<body{attrs}>{body}</body></html>\n"
    )
