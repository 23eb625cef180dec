"""The session journal: append-only JSON Lines, one record a line, fsynced per record.

The journal is the truth of a session while it runs and after it stops; the manifest
(dataset.yaml) is derived from it. A record is written with one `write` of the whole
line, then flushed and fsynced before the caller goes on, so after a crash or a power
cut every record the runner acted on is on disk. The one thing a crash can leave is a
torn last line (a record half written when the power went): `read_journal` drops it
and says so, and `Journal` cuts it off before appending, so the next record starts on a
line of its own. A broken line anywhere else is damage, not a crash, and is an error
naming the file and the line.
"""

from __future__ import annotations

import json
import os
import threading
from dataclasses import dataclass
from pathlib import Path

from btfrig.errors import BtfrigError


class JournalError(BtfrigError):
    """The journal cannot be read or written (damaged line, unwritable file)."""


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

    def append(self, record: dict) -> None:
        line = (json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n").encode()
        with self._lock:
            try:
                written = os.write(self._fd, line)
                while written < len(line):
                    written += os.write(self._fd, line[written:])
                os.fsync(self._fd)
            except OSError as exc:
                raise JournalError(f"{self.path}: cannot append to the journal: {exc.strerror or exc}") from None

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
