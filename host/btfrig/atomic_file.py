"""Writing a file so that readers see the old file or the whole new one, never half.

The convention of docs/architecture.md: a temporary name in the same folder, fsync,
rename over the target, fsync the folder so the rename itself survives a power cut.
The temporary name starts with a dot and does not end in the target's suffix, so a
program watching the folder for `*.dng` or `*.yaml` never picks up a half-written file.

Every file the software writes goes through here: `write_atomic` for bytes in hand,
`open_atomic` for writers that want a file object.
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
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp's 0600 would hide the file from other users
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:  # a full disk or bad data must not leave a temporary file behind
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def write_atomic(path: str | Path, data: bytes, *, parents: bool = False) -> None:
    """Write `data` to `path` atomically. The folder must exist unless ``parents=True``;
    a failure leaves the old file and no temporary file."""
    with open_atomic(path, parents=parents) as f:
        f.write(data)
