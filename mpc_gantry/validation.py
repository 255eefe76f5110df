"""The one validation helper: numbers checked against a range, refused with an :class:`InputError`
that names the field, the value and what is allowed.

Every layer validates its inputs through :func:`check_number` (and :func:`check_int` for counts),
so that the messages read the same everywhere and a boolean never passes as a number (``True`` is
an ``int`` in Python).
"""

from __future__ import annotations

import math
from typing import Any

from mpc_gantry.errors import InputError

__all__ = ["check_int", "check_number", "is_number"]


def is_number(v: Any) -> bool:
    """True for an ``int`` or ``float`` (numpy scalars included) that is not a ``bool``."""
    if isinstance(v, bool):
        return False
    try:
        import numpy as np

        if isinstance(v, np.bool_):
            return False
        if isinstance(v, np.integer | np.floating):
            return True
    except ImportError:  # pragma: no cover - numpy is a dependency
        pass
    return isinstance(v, int | float)


def _range_words(low: float, high: float, low_open: bool, high_open: bool) -> str:
    if low == -math.inf and high == math.inf:
        return "a finite number"
    if high == math.inf:
        return f"a finite number {'>' if low_open else '>='} {low:g}"
    if low == -math.inf:
        return f"a finite number {'<' if high_open else '<='} {high:g}"
    lb = "(" if low_open else "["
    rb = ")" if high_open else "]"
    return f"a number in {lb}{low:g}, {high:g}{rb}"


def check_number(
    field: str,
    value: Any,
    *,
    unit: str = "",
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
    high_open: bool = False,
    source: str | None = None,
) -> float:
    """Return ``value`` as a float if it is a finite number in the stated range.

    Parameters
    ----------
    field : str
        Dotted name of the field, used in the message (``"machine.Me"``).
    value : Any
        What was given.
    unit : str
        Unit of the number, appended to the message ("kg", "m/s").
    low, high : float
        Range bounds (``-inf``/``inf`` for none); the value must also be finite.
    low_open, high_open : bool
        Exclude the bound itself (``low=0, low_open=True`` is "> 0").
    source : str, optional
        File or object the field came from.

    Returns
    -------
    float

    Raises
    ------
    InputError
        Not a number (a bool is not one), not finite, or outside the range.
    """
    allowed = _range_words(low, high, low_open, high_open) + (f" in {unit}" if unit else "")
    if not is_number(value):
        raise InputError(field, value, allowed, source)
    x = float(value)
    if not math.isfinite(x):
        raise InputError(field, value, allowed, source)
    too_low = x <= low if low_open else x < low
    too_high = x >= high if high_open else x > high
    if too_low or too_high:
        raise InputError(field, value, allowed, source)
    return x


def check_int(
    field: str,
    value: Any,
    *,
    low: int | None = None,
    high: int | None = None,
    source: str | None = None,
) -> int:
    """Return ``value`` as an int if it is an integer (not a bool) in ``[low, high]``.

    Parameters
    ----------
    field : str
        Dotted name of the field.
    value : Any
        What was given.
    low, high : int, optional
        Inclusive bounds.
    source : str, optional
        File or object the field came from.

    Returns
    -------
    int

    Raises
    ------
    InputError
        Not an integer or outside the range.
    """
    if low is not None and high is not None:
        allowed = f"an integer in [{low}, {high}]"
    elif low is not None:
        allowed = f"an integer >= {low}"
    elif high is not None:
        allowed = f"an integer <= {high}"
    else:
        allowed = "an integer"
    ok = is_number(value) and math.isfinite(float(value)) and float(value) == int(value)
    if not ok:
        raise InputError(field, value, allowed, source)
    n = int(value)
    if (low is not None and n < low) or (high is not None and n > high):
        raise InputError(field, value, allowed, source)
    return n
