"""The session journal: fsynced append-only JSONL; a torn last line is dropped, damage elsewhere is named."""

from __future__ import annotations

import json
import queue
from pathlib import Path

import pytest

from btfrig.session.events import EventBus
from btfrig.session.journal import Journal, JournalError, read_journal


def test_records_come_back_in_order(tmp_path: Path) -> None:
    with Journal(tmp_path / "j.jsonl") as j:
        for k in range(5):
            j.append({"type": "t", "seq": k})
    got = read_journal(tmp_path / "j.jsonl")
    assert [r["seq"] for r in got.records] == [0, 1, 2, 3, 4] and not got.torn_tail


@pytest.mark.parametrize("tail", [b'{"type": "t", "se', b'{"type": "t", "seq": 2', b'\x00\x00\x00\n'])
def test_a_torn_last_line_is_dropped_and_cut_before_the_next_append(tmp_path: Path, tail: bytes) -> None:
    path = tmp_path / "j.jsonl"
    path.write_bytes(b'{"type":"t","seq":0}\n{"type":"t","seq":1}\n' + tail)
    got = read_journal(path)
    assert [r["seq"] for r in got.records] == [0, 1] and got.torn_tail
    with Journal(path) as j:
        assert [r["seq"] for r in j.records_at_open] == [0, 1]
        j.append({"type": "t", "seq": 2})
    assert [json.loads(line)["seq"] for line in path.read_text().splitlines()] == [0, 1, 2]


def test_damage_before_the_last_line_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "j.jsonl"
    path.write_bytes(b'{"type":"t","seq":0}\nnot json\n{"type":"t","seq":2}\n')
    with pytest.raises(JournalError, match=r"j\.jsonl:2: damaged journal record"):
        read_journal(path)


def test_a_missing_journal_says_what_is_missing(tmp_path: Path) -> None:
    with pytest.raises(JournalError, match="no journal here"):
        read_journal(tmp_path / "nope.jsonl")


def test_subscribers_get_every_event_and_a_failing_one_is_dropped() -> None:
    bus = EventBus()
    got, q = [], queue.Queue()
    bus.subscribe(got.append)
    bus.subscribe(q)

    def broken(ev: dict) -> None:
        raise RuntimeError("subscriber bug")

    bus.subscribe(broken)
    for k in range(3):
        bus.publish({"type": "t", "seq": k})
    assert [e["seq"] for e in got] == [0, 1, 2]
    assert [q.get_nowait()["seq"] for _ in range(3)] == [0, 1, 2]
    assert len(bus.failed) == 1 and isinstance(bus.failed[0][1], RuntimeError)


def test_a_frame_that_leaves_the_folder_between_scan_and_stat_is_skipped(tmp_path) -> None:
    """The engine moves a stored frame out of the folder while the ingest thread polls it:
    the poll must pass over the vanished file, not fail the session (seen in `make demo`)."""
    from btfrig.session.frames import WatchedFolder

    folder = WatchedFolder(tmp_path)
    folder.start()
    frame = tmp_path / "DSC_0001.dng"
    frame.write_bytes(b"x" * 64)
    stale = folder._scan()  # listed by this poll's scan, not yet stat'ed ...
    frame.unlink()  # ... when the engine stores it elsewhere
    folder._scan = lambda: stale
    assert folder.poll() == []
    folder._scan = WatchedFolder._scan.__get__(folder)
    frame.write_bytes(b"y" * 64)  # a new file of that name is still seen, after its size settles
    assert folder.poll() == [] and folder.poll() == [frame]
