"""Exceptions that reach the user.

Every error caused by input (a machine file, a scenario, a path, a set file) is raised as
:class:`InputError` with the field, the offending value and what is allowed, so that the CLI can
print one clear line and exit with code 2 instead of showing a traceback.
"""

from __future__ import annotations

from typing import Any

__all__ = ["CacheError", "InputError", "NotCertifiableError"]


class InputError(ValueError):
    """Bad user input: names the field, the value and what is allowed.

    Parameters
    ----------
    field : str
        Dotted name of the offending field, e.g. ``"machine.Me"`` or ``"path.segments[2]"``.
    value : Any
        The value that was given.
    allowed : str
        What would have been accepted, in words ("a positive number in kg", "one of ...").
    source : str, optional
        The file or object the field came from.
    """

    def __init__(self, field: str, value: Any, allowed: str, source: str | None = None):
        self.field = field
        self.value = value
        self.allowed = allowed
        self.source = source
        where = f" in {source}" if source else ""
        super().__init__(f"{field}{where}: got {value!r}; allowed: {allowed}")


class NotCertifiableError(RuntimeError):
    """A requested tolerance admits no verified invariant set.

    Parameters
    ----------
    message : str
        What failed.
    smallest_certifiable : float or None
        The smallest tolerance the set computation could certify nearby [m], if known.
    """

    def __init__(self, message: str, smallest_certifiable: float | None = None):
        self.smallest_certifiable = smallest_certifiable
        extra = (
            f" (smallest certifiable nearby: {smallest_certifiable * 1e3:.4g} mm)"
            if smallest_certifiable is not None
            else ""
        )
        super().__init__(message + extra)


class CacheError(RuntimeError):
    """A stored set bank or certificate is stale, corrupted or of another schema; it was refused."""
