"""The output directory of a report, checked before it is replaced as a whole.

The certification and fit reports replace their directory atomically
(:func:`mpc_gantry.fileio.replace_dir_atomic`), deleting what was there; :func:`check_out_dir`
refuses a directory holding anything the report did not write, so a mistyped ``--out`` never
deletes a user's files.

Public API: :func:`check_out_dir`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from mpc_gantry.errors import InputError

__all__ = ["check_out_dir"]


def check_out_dir(out: Path, files: Sequence[str], what: str) -> None:
    """Accept a missing directory or one holding only a previous report's ``files``.

    Parameters
    ----------
    out : Path
        The output directory.
    files : sequence of str
        The file names the report writes (nothing else may be in ``out``).
    what : str
        The report's name in the message, e.g. ``"fit report"``.

    Raises
    ------
    InputError
        ``out`` is a file, or holds other files (the first five are named).
    """
    if out.exists() and not out.is_dir():
        raise InputError("out_dir", str(out), "a directory (this path is a file)")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in files)
        if foreign:
            raise InputError(
                "out_dir", str(out),
                f"a new directory or one holding only a previous {what} ({', '.join(files)}"
                f"); it also holds {foreign[:5]}",
            )
