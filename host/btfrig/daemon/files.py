"""Serving files from the data folder, and nothing outside it.

A client names a dataset and a file inside it. Whatever the name says (``..``, an
absolute path, percent-encoded slashes, a symbolic link pointing elsewhere), the file is
served only if its real path, every link resolved, lies inside the data folder.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import HTTPException

from .names import name_problem


def check_name(name: str, what: str = "dataset") -> str:
    """`name` from a route's path, if it is a valid name (names.py); a 404 otherwise, since
    no such thing can exist: the same rule refused it when it was to be made."""
    if name_problem(name) is not None:
        raise HTTPException(status_code=404, detail=f"no {what} {name!r}")
    return name


def inside(root: Path, *parts: str) -> Path:
    """`root/parts...` resolved, or 404 if it is not a file strictly inside `root`."""
    real_root = root.resolve()
    candidate = real_root.joinpath(*parts)
    try:
        real = candidate.resolve(strict=True)
    except (FileNotFoundError, RuntimeError, OSError):  # missing, or a symlink loop
        raise HTTPException(status_code=404, detail=f"no file {'/'.join(parts)!r}") from None
    if real_root not in real.parents or not real.is_file():
        raise HTTPException(status_code=404, detail=f"no file {'/'.join(parts)!r}")
    return real
