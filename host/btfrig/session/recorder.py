"""The recorder: the only writer of a session's journal.

Each record is numbered (`seq`), appended whole and fsynced (btfrig.session.journal),
and only then folded into the session's state by the one replay
(btfrig.session.replay.SessionState.apply) and handed back to be published: whatever a
subscriber sees, and whatever the engine acts on, is on disk first.

A record that finds the disk full is written in the room of the disk reserve
(btfrig.session.disk_reserve), and `disk_full` says why, so the engine pauses before
its next shot; when even the reserve is spent, `JournalFull` goes up and nothing of the
record is kept.
"""

from __future__ import annotations

from .disk_reserve import DiskReserve
from .events import make_event
from .journal import Journal, JournalFull
from .replay import SessionState


class Recorder:
    """Records of one run, appended to `journal` and applied to `state`.

    Parameters
    ----------
    journal : Journal
        The session's journal, open for appending.
    records : list of dict
        The journal's records so far; each new record is appended to it too.
    state : SessionState
        Their replay, kept up to date record by record.
    reserve : DiskReserve
        The room kept for the records that say the disk is full.
    """

    def __init__(self, journal: Journal, records: list[dict], state: SessionState, reserve: DiskReserve) -> None:
        self.journal = journal
        self.records = records
        self.state = state
        self.reserve = reserve
        self.disk_full: str | None = None  # the first append that found no room (until taken by the engine)

    def record(self, kind: str, capture: int | None = None, **details: object) -> dict:
        """Writes one record (type `kind`), applies it, returns it. Not thread-safe on
        its own: the engine calls it under its lock."""
        event = make_event(kind, capture, **details)
        event["seq"] = self.state.next_seq
        try:
            self.journal.append(event)
        except JournalFull as exc:
            if not self.reserve.release():
                raise
            self.disk_full = self.disk_full or str(exc)
            self.journal.append(event)  # in the room the reserve gave back
        self.records.append(event)
        self.state.apply(event)
        return event

    def take_disk_full(self) -> str | None:
        """Why the disk is full, once (None if no append has found it so)."""
        message, self.disk_full = self.disk_full, None
        return message

    def close(self) -> None:
        self.journal.close()
