"""Writing a file so that readers see the old file or the whole new one, never half.

The convention of docs/architecture.md: a temporary name in the same folder, fsync,
rename over the target, fsync the folder so the rename itself survives a power cut.
The temporary name starts with a dot and does not end in the target's suffix, so a
program watching the folder for `*.dng` or `*.yaml` never picks up a half-written file.

Every file the software writes goes through here: `write_atomic` for bytes in hand,
`open_atomic` for writers that want a file object, and `write_pending` +
`commit_pending` for a file written now that must appear later (the synthetic camera's
frame, which appears when the simulated card has written it).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO


@contextlib.contextmanager
def open_atomic(path: str | Path, *, parents: bool = False) -> Iterator[BinaryIO]:
    """A binary file object whose contents replace `path` when the block ends without error.

    The folder must exist unless ``parents=True``. If the block raises, the target is left
    as it was and the temporary file is removed.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> with open_atomic(folder / "notes.txt") as f:
    ...     _ = f.write(b"all or nothing\\n")
    >>> (folder / "notes.txt").read_bytes()
    b'all or nothing\\n'
    """
    path = Path(path)
    if parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    with _pending(path) as (f, tmp):
        yield f
    commit_pending(tmp, path)


@contextlib.contextmanager
def _pending(path: Path) -> Iterator[tuple[BinaryIO, Path]]:
    """A fsynced temporary file beside `path`, removed again if the block raises."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp's 0600 would hide the file from other users
        with os.fdopen(fd, "wb") as f:
            yield f, Path(tmp)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:  # a full disk or bad data must not leave a temporary file behind
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_atomic(path: str | Path, data: bytes, *, parents: bool = False) -> None:
    """Write `data` to `path` atomically. The folder must exist unless ``parents=True``;
    a failure leaves the old file and no temporary file."""
    with open_atomic(path, parents=parents) as f:
        f.write(data)


def write_pending(path: str | Path, data: bytes) -> Path:
    """The first half of `write_atomic`, for a file that must appear later: `data`,
    fsynced under a hidden temporary name beside `path`, which is returned.
    `commit_pending(tmp, path)` puts it in place; a failure leaves no temporary file."""
    path = Path(path)
    with _pending(path) as (f, tmp):
        f.write(data)
    return tmp


def commit_pending(tmp: str | Path, path: str | Path) -> None:
    """The second half: rename the temporary file over `path`, fsync the folder."""
    path = Path(path)
    try:
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def fsync_dir(folder: str | Path) -> None:
    """Make a rename or a new entry in `folder` durable (fsync of the folder itself)."""
    dir_fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
