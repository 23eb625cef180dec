"""A full disk is one clean pause with its cause, found at the first write that fails
(or before a frame that cannot fit is shot), never a run of missing frames, a torn
journal line or a traceback; once there is room, resume completes the session.

The dataset and the camera's folder live on a real small file system (a tmpfs of a
few MiB, mounted for the test; CI runs as root), so every write meets the real ENOSPC.
"""

from __future__ import annotations

import os
import subprocess
import threading
from pathlib import Path

import pytest

from btfrig.session import read_journal
from btfrig.session.disk_reserve import RESERVE_BYTES
from btfrig.session.faults import CommandRefused
from tests.sessionrun import journal_lines, wait_until
from tests.test_session_faults import Session, finish, small_plan  # noqa: F401 (the fixture)


def _mount(args: list[str]) -> None:
    subprocess.run(["mount", *args], check=True, capture_output=True, text=True)


@pytest.fixture
def small_disk(tmp_path: Path):
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root (CI runs as root)")
    mnt = tmp_path / "disk"
    mnt.mkdir()
    try:
        _mount(["-t", "tmpfs", "-o", "size=5m", "tmpfs", str(mnt)])
    except subprocess.CalledProcessError as exc:
        pytest.skip(f"cannot mount a tmpfs here: {exc.stderr.strip()}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


@pytest.fixture
def on_small_disk(small_disk: Path, rig_path: Path, small_plan):  # noqa: F811
    made = []

    def make(**options) -> Session:
        made.append(Session(small_disk, rig_path, small_plan[0], **options))
        return made[-1]

    yield make
    for s in made:
        s.close()


def _thread_errors() -> list:
    errors = []
    previous = threading.excepthook
    threading.excepthook = lambda args: errors.append(args)
    return errors, previous


def test_a_disk_too_small_for_the_session_pauses_once_before_a_frame_is_lost(on_small_disk, small_disk,
                                                                             small_plan) -> None:  # noqa: F811
    s = on_small_disk(min_free_bytes=1, frame_timeout_s=10)  # the technician's `--min-free-mb` near 0
    errors, previous = _thread_errors()
    try:
        s.engine.start()
        assert s.wait_state("paused") == "paused"
    finally:
        threading.excepthook = previous
    fault = s.engine.status()["fault"]
    assert fault["code"] == "disk_full" and "MiB free" in fault["message"], fault
    assert s.faults() == ["disk_full"] and not errors
    # The frames in flight when it paused still had room: every one is written.
    shutters = len([e for e in s.events if e["type"] == "shutter"])
    wait_until(lambda: len(s.rig.camera.written) >= shutters or s.camera_errors(), 120, "the frames in flight")
    assert not s.camera_errors()
    assert not [e for e in s.events if e["type"] == "frame_missing"]
    assert not (s.root / "journal.jsonl").read_text().count('"type":"shutter"') > shutters
    _mount(["-o", "remount,size=64m", str(small_disk)])
    finish(s, small_plan[1])


def test_a_disk_filled_to_the_last_byte_mid_run_pauses_once_with_a_whole_journal(on_small_disk, small_disk,
                                                                                  small_plan) -> None:  # noqa: F811
    _mount(["-o", "remount,size=64m", str(small_disk)])
    s = on_small_disk(min_free_bytes=1, frame_timeout_s=8)
    filler = small_disk / "filler"
    journal_path = s.root / "journal.jsonl"
    filled = []

    def fill(ev: dict) -> None:
        # Another program takes every byte left, at a moment when the journal's last page
        # (a tmpfs page is 4 KiB) has less room than the records of a pause: so whichever
        # write comes first, the journal runs out too and the reserve must take over.
        if filled or ev["type"] != "at_pose" or ev.get("capture") is None:
            return
        if 4096 - journal_path.stat().st_size % 4096 > 450:
            return
        filled.append(ev["capture"])
        with open(filler, "wb") as f:
            try:
                while True:
                    f.write(b"\xff" * 65536)
                    f.flush()
            except OSError:
                pass

    s.engine.subscribe(fill)
    errors, previous = _thread_errors()
    try:
        s.engine.start()
        assert s.wait_state("paused", "complete") == "paused", "the disk was never filled"
    finally:
        threading.excepthook = previous
    # Nothing left but what the reserve gave back.
    assert os.statvfs(small_disk).f_bavail * os.statvfs(small_disk).f_frsize <= RESERVE_BYTES
    fault = s.engine.status()["fault"]
    assert fault["code"] == "disk_full", fault
    assert s.faults() == ["disk_full"] and not errors
    assert not (s.root / ".disk-reserve").exists()  # its room took the records that did not fit
    journal = read_journal(journal_path)
    assert not journal.torn_tail and journal.records[-1]["type"] == "paused"
    assert [r["seq"] for r in journal.records] == list(range(len(journal.records)))
    # Still full: resuming is refused at once, with the cause, and nothing is written.
    lines = journal_lines(s.root)
    with pytest.raises(CommandRefused, match="still has no room"):
        s.engine.resume()
    assert s.engine.state == "paused" and journal_lines(s.root) == lines
    filler.unlink()
    finish(s, small_plan[1])


def test_a_journal_on_a_full_disk_keeps_only_whole_records(small_disk: Path) -> None:
    from btfrig.session.journal import Journal, JournalFull

    path = small_disk / "journal.jsonl"
    journal = Journal(path)
    n = 0
    with pytest.raises(JournalFull, match="no room"):
        while True:  # records of 1 KiB until the disk (5 MiB) is full
            journal.append({"seq": n, "type": "note", "pad": "x" * 1000})
            n += 1
    contents = read_journal(path)
    assert not contents.torn_tail and [r["seq"] for r in contents.records] == list(range(n))
    assert path.stat().st_size == contents.valid_bytes
    journal.close()
