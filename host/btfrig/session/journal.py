"""The session journal: append-only JSON Lines, one record a line, fsynced per record.

The journal is the truth of a session while it runs and after it stops; the manifest
(dataset.yaml) is derived from it. A record is written with one `write` of the whole
line, then flushed and fsynced before the caller goes on, so after a crash or a power
cut every record the runner acted on is on disk. The one thing a crash can leave is a
torn last line (a record half written when the power went): `read_journal` drops it
and says so, and `Journal` cuts it off before appending, so the next record starts on a
line of its own. A broken line anywhere else is damage, not a crash, and is an error
naming the file and the line.

A record that cannot be written whole (the disk full, an I/O error) is cut off again
before `append` raises, so a failed append leaves the journal as it was, never a torn
line; a full disk raises `JournalFull`, which the run engine turns into its `disk_full`
pause (btfrig.session.disk_reserve keeps the room that pause needs).
"""

from __future__ import annotations

import errno
import json
import os
import threading
from dataclasses import dataclass
from pathlib import Path

from btfrig.errors import BtfrigError


class JournalError(BtfrigError):
    """The journal cannot be read or written (damaged line, unwritable file)."""


class JournalFull(JournalError):
    """The journal's disk has no room for the next record (nothing of it was kept)."""


@dataclass(frozen=True)
class JournalContents:
    records: list[dict]
    torn_tail: bool  # the last line was incomplete (a crash while writing) and was dropped
    valid_bytes: int  # length of the file up to the end of the last complete record


def read_journal(path: str | Path) -> JournalContents:
    """Every complete record of a journal, in order.

    A last line without its newline, or one that is not valid JSON, is a torn write:
    dropped (``torn_tail``). Any earlier line that is not a JSON object raises
    JournalError naming the file and the line number.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise JournalError(f"{path}: no journal here (is this a btfrig dataset directory?)") from None
    except OSError as exc:
        raise JournalError(f"{path}: cannot read the journal: {exc.strerror or exc}") from None
    records: list[dict] = []
    offset = 0
    torn = False
    lines = data.split(b"\n")
    for number, line in enumerate(lines, start=1):
        last = number == len(lines)
        if last:
            if line.strip():
                torn = True  # no newline after it: the write was cut short
            break
        try:
            record = json.loads(line)
            if not isinstance(record, dict):
                raise ValueError("not a JSON object")
        except ValueError as exc:
            if number == len(lines) - 1 and not any(lines[number:]):
                torn = True  # the last line, complete but garbled (a torn sector)
                break
            raise JournalError(f"{path}:{number}: damaged journal record ({exc}); "
                               "the journal is append-only, so this is not a crash: restore the file") from None
        records.append(record)
        offset += len(line) + 1
    return JournalContents(records, torn, offset)


class Journal:
    """Appends records to `path` (creating it), each fsynced before `append` returns.

    Opening an existing journal cuts off a torn last line first. Safe to call from
    several threads: records are written whole, in the order `append` is called.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        if self.path.exists():
            contents = read_journal(self.path)
            if contents.torn_tail:
                with open(self.path, "r+b") as f:
                    f.truncate(contents.valid_bytes)
                    f.flush()
                    os.fsync(f.fileno())
            self.records_at_open = contents.records
        else:
            self.records_at_open = []
        try:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        except OSError as exc:
            raise JournalError(f"{self.path}: cannot open the journal for appending: {exc.strerror or exc}") from None
        if not self.records_at_open:
            _fsync_dir(self.path.parent)  # the new file's name must survive a power cut too
        self._size = os.fstat(self._fd).st_size

    def append(self, record: dict) -> None:
        line = (json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n").encode()
        with self._lock:
            try:
                written = os.write(self._fd, line)
                while written < len(line):
                    written += os.write(self._fd, line[written:])
                os.fsync(self._fd)
            except OSError as exc:
                self._cut_back()
                if exc.errno in (errno.ENOSPC, errno.EDQUOT):
                    raise JournalFull(f"{self.path}: no room on its disk for the next journal record "
                                      f"({exc.strerror})") from None
                raise JournalError(f"{self.path}: cannot append to the journal: {exc.strerror or exc}") from None
            self._size += len(line)

    def _cut_back(self) -> None:
        """Removes what a failed append wrote of its line (a full disk takes part of it)."""
        try:
            os.ftruncate(self._fd, self._size)
            os.fsync(self._fd)
        except OSError:
            pass  # the file is as the failed write left it; read_journal drops a torn tail

    def close(self) -> None:
        with self._lock:
            if self._fd >= 0:
                os.close(self._fd)
                self._fd = -1

    def __enter__(self) -> "Journal":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
