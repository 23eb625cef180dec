"""SIGTERM pauses a running session cleanly; a daemon started again on the same --data
offers to resume it, never resumes on its own, and resumes it when asked."""

from __future__ import annotations

import time
from pathlib import Path

from btfrig.daemon.client import DaemonClient
from btfrig.session import read_journal
from tests.daemon_proc import TOKEN, ServedDaemon
from tests.simrun import quick_rig


def test_sigterm_pauses_and_a_restarted_daemon_offers_to_resume(tmp_path: Path, rig_path: Path) -> None:
    rig = quick_rig(rig_path, tmp_path)
    data = tmp_path / "data"
    first = ServedDaemon(data, rig=rig)
    try:
        with DaemonClient(first.url, token=TOKEN, timeout_s=120) as c:
            plan = c.create_plan("btf-a")
            c.create_session(plan["id"], name="interrupted")
            c.start("interrupted")
            for ev in c.events(last_event_id=0, timeout_s=600):
                if ev.get("type") == "frame_stored" and ev.get("capture") == 5:
                    break
    finally:
        log = first.stop()
    assert "stopped" in log
    records = read_journal(data / "interrupted" / "journal.jsonl").records
    assert records[-1]["type"] == "stop" and records[-1]["exit_status"] == "suspended"
    stored_before = {r["shot"] for r in records if r["type"] == "frame_stored"}

    second = ServedDaemon(data, rig=rig)
    try:
        assert "unfinished session interrupted" in second.log.read_text()
        with DaemonClient(second.url, token=TOKEN, timeout_s=120) as c:
            current = c.http.get("/api/sessions/current").json()
            assert current["resumable"] == ["interrupted"] and current["session"] is None
            time.sleep(2)  # it does not resume on its own
            assert read_journal(data / "interrupted" / "journal.jsonl").records[-1] == records[-1]
            assert c.session("interrupted")["state"] in ("suspended", "interrupted")
            c.resume("interrupted")
            events = [ev for ev in c.events(last_event_id=0, until=("session_ended",), timeout_s=900)
                      if ev.get("session") == "interrupted"]
        assert events[-1]["state"] == "complete"
        manifest = DaemonClient(second.url).manifest("interrupted")
        assert manifest["status"] == "complete" and manifest["captures_stored"] == 121
        stored = [r["shot"] for r in read_journal(data / "interrupted" / "journal.jsonl").records
                  if r["type"] == "frame_stored"]
        assert len(stored) == len(set(stored))  # every shot stored exactly once across both runs
        assert stored_before <= set(stored)
    finally:
        second.stop()
