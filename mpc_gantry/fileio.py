"""Atomic file writes: a reader sees the old file or the new one, never a half-written one."""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["jsonable", "replace_dir_atomic", "write_atomic", "write_json_atomic"]


def write_atomic(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` through a temp file in the same directory, fsync, replace.

    Parameters
    ----------
    path : path-like
        Target file; its directory is created if needed.
    data : bytes or str
        Content (str is written as UTF-8).

    Returns
    -------
    Path
        The written path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def replace_dir_atomic(out: str | os.PathLike, files: dict[str, bytes]) -> Path:
    """Replace the directory ``out`` as a whole by one holding exactly ``files``.

    Every file is written and fsynced into a temp directory beside ``out``; the old directory
    (if any) is moved aside, the new one renamed in, and the old one deleted. A failure before the
    final rename leaves the old directory untouched and no temp files; if the rename itself fails
    the old directory is put back.

    Parameters
    ----------
    out : path-like
        Target directory.
    files : dict of str to bytes
        File name (no directory part) to content.

    Returns
    -------
    Path
        The target directory.
    """
    out = Path(out).absolute()
    parent = out.parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=parent))
    old: Path | None = None
    try:
        for name, data in files.items():
            with open(tmp / name, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        os.chmod(tmp, 0o755)
        _fsync_dir(tmp)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=parent))
            os.replace(out, old)  # an empty directory is replaced by the old one
        try:
            os.replace(tmp, out)
        except OSError:
            if old is not None:
                os.replace(old, out)
                old = None
            raise
        _fsync_dir(parent)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and old.exists():
            shutil.rmtree(old, ignore_errors=True)
    return out


def jsonable(x: Any) -> Any:
    """Plain JSON data: numpy scalars/arrays to Python, non-finite floats to ``None``.

    Non-finite numbers are not JSON; ``None`` makes the summary schema reject them where a PASS
    needs a number, so a diverged run cannot masquerade as a certified one.

    Parameters
    ----------
    x : Any
        Nested dicts, lists, tuples, numpy arrays and scalars, str, None.

    Returns
    -------
    Any
        The same structure in plain Python types; anything else becomes its ``str``.
    """
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if x is None or isinstance(x, str):
        return x
    return str(x)


def write_json_atomic(path: str | os.PathLike, data: Any, *, indent: int = 1,
                      sort_keys: bool = True) -> Path:
    """Write ``data`` as strict JSON (through :func:`jsonable`) to ``path`` atomically.

    Parameters
    ----------
    path : path-like
        Target file.
    data : Any
        Anything :func:`jsonable` accepts.
    indent : int
        JSON indentation.
    sort_keys : bool
        Sort the keys of every object (stable files, stable hashes).

    Returns
    -------
    Path
        The written path.
    """
    text = json.dumps(jsonable(data), indent=indent, sort_keys=sort_keys, allow_nan=False)
    return write_atomic(path, text + "\n")
