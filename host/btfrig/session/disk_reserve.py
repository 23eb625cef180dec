"""Room kept on the dataset's disk for the records that say the disk is full.

A session that runs its disk full must still journal why it stopped (`fault`,
`paused`, `stop`) and leave a journal without a torn line. The run engine keeps a small
file of its own in the dataset (`.disk-reserve`, 1 MiB: thousands of records) while it
runs. When a journal record finds no room (`btfrig.session.journal.JournalFull`), the
engine deletes the reserve, writes the record in the room it frees and pauses with
`disk_full`; resuming writes the reserve again, so a disk that is still full is refused
before anything else is written.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from btfrig.atomic_file import write_atomic

RESERVE_NAME = ".disk-reserve"
RESERVE_BYTES = 1 << 20


def is_disk_full(exc: BaseException) -> bool:
    """Whether an OSError says the disk (or the user's quota) has no room."""
    return isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT)


class DiskReserve:
    """The reserve file in `folder` (see the module docstring)."""

    def __init__(self, folder: str | Path, *, size: int = RESERVE_BYTES) -> None:
        self.path = Path(folder) / RESERVE_NAME
        self.size = size

    @property
    def held(self) -> bool:
        try:
            return self.path.stat().st_size >= self.size
        except FileNotFoundError:
            return False

    def ensure(self) -> bool:
        """Writes the reserve if it is not there; False if the disk has no room for it."""
        if self.held:
            return True
        try:
            # Real bytes, not a sparse file or fallocate: every file system (tmpfs
            # included) then has the blocks in hand to give back.
            write_atomic(self.path, b"\0" * self.size)
        except OSError as exc:
            if is_disk_full(exc):
                return False
            raise
        return True

    def release(self) -> bool:
        """Deletes the reserve to free its room; False if there was none to free."""
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            return False
        return True
