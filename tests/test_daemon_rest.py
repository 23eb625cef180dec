"""The daemon over REST only: a whole filipA × filipA session on the twin, and the errors
a lab PC gets for what it asks wrong."""

from __future__ import annotations

import hashlib
import json
import threading
from pathlib import Path

import httpx
import pytest

from btfrig.daemon.client import DaemonClient, DaemonError
from tests.daemon_proc import TOKEN, ServedDaemon
from tests.simrun import quick_rig

END = ("session_ended",)


@pytest.fixture(scope="module")
def daemon(tmp_path_factory, rig_path: Path):
    root = tmp_path_factory.mktemp("daemon")
    served = ServedDaemon(root / "data", rig=quick_rig(rig_path, root))
    yield served
    served.stop()


@pytest.fixture()
def client(daemon):
    with DaemonClient(daemon.url, token=TOKEN, timeout_s=120) as c:
        yield c


def test_a_whole_session_over_rest_gives_121_checked_frames(daemon, client) -> None:
    plan = client.create_plan("btf-a")
    assert plan["summary"]["captures"] == 121
    session = client.create_session(plan["id"], name="rest-btf-a")
    assert session["state"] == "created" and session["total"] == 121
    followers = [Follower(daemon.url) for _ in range(20)]  # 20 lab PCs and pages watching
    client.start(session["id"])
    with pytest.raises(DaemonError) as second:  # one session at a time
        client.start(session["id"])
    assert second.value.status == 409 and "rest-btf-a" in str(second.value.detail)
    with pytest.raises(DaemonError) as moving:  # the bench cannot move the rig under a session
        client.move(degrees={"S1": 10})
    assert moving.value.status == 409

    events = []
    for ev in client.events(last_event_id=0, until=END, timeout_s=900):
        if ev.get("session") == "rest-btf-a":
            events.append(ev)
    assert events[-1] == {**events[-1], "type": "session_ended", "state": "complete"}
    stop = events[-2]
    assert stop["type"] == "stop" and stop["exit_status"] == "complete", stop
    stored = [e for e in events if e["type"] == "frame_stored" and e["shot"].startswith("capture:")]
    assert sorted(e["capture"] for e in stored) == list(range(121))
    ids = [e["id"] for e in events]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)
    seqs = [e["seq"] for e in events if "seq" in e]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # the journal's numbering: no gap
    for f in followers:  # every follower saw exactly the same events, none missed
        f.thread.join(timeout=120)
        assert f.error is None and f.events == events

    manifest = client.manifest("rest-btf-a")
    assert manifest["format"] == "btfrig-dataset/1" and manifest["status"] == "complete"
    assert manifest["captures_stored"] == 121
    frames = [c for c in manifest["captures"] if c["status"] == "stored"]
    assert len(frames) == 121 and all(len(c["sha256"]) == 64 for c in frames)
    raw = client.frame("rest-btf-a", 0)
    assert hashlib.sha256(raw).hexdigest() == frames[0]["sha256"]
    state = client.session("rest-btf-a")
    assert state["done"] == 121 and state["state"] == "complete"
    assert all(c["status"] == "done" for c in state["captures"])
    thumb = client.http.get("/api/datasets/rest-btf-a/frames/0/thumbnail.jpg")
    assert thumb.status_code == 200 and thumb.content[:2] == b"\xff\xd8"


class Follower:
    """One more client following the event stream in a thread of its own."""

    def __init__(self, url: str) -> None:
        self.events: list[dict] = []
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, args=(url,), daemon=True)
        self.thread.start()

    def _run(self, url: str) -> None:
        try:
            with DaemonClient(url, timeout_s=120) as c:  # reads need no token from this machine
                for ev in c.events(last_event_id=0, until=END, timeout_s=900):
                    if ev.get("session") == "rest-btf-a":
                        self.events.append(ev)
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            self.error = exc


def test_bad_bodies_are_422_naming_the_field(daemon) -> None:
    h = {"Authorization": f"Bearer {TOKEN}"}
    r = httpx.post(daemon.url + "/api/plans", json={"scheme": "btf-a", "polcy": "skip"}, headers=h)
    assert r.status_code == 422 and any(e["field"] == "polcy" for e in r.json()["detail"])
    r = httpx.post(daemon.url + "/api/plans", json={"scheme": "nosuch:scheme"}, headers=h)
    assert r.status_code == 422 and "nosuch" in r.json()["detail"][0]["reason"]
    r = httpx.post(daemon.url + "/api/rig/move", json={"degrees": {"S9": 1}}, headers=h)
    assert r.status_code == 422 and any("S9" in json.dumps(e) or "degrees" in e["field"] for e in r.json()["detail"])
    r = httpx.post(daemon.url + "/api/rig/move", json={"degrees": {"S1": 1e6}}, headers=h)
    assert r.status_code == 422
    r = httpx.post(daemon.url + "/api/sessions", json={"plan_id": "no-such-plan"}, headers=h)
    assert r.status_code == 404 and "no-such-plan" in r.json()["detail"]
    assert httpx.get(daemon.url + "/api/sessions/nope").status_code == 404
    assert httpx.get(daemon.url + "/api/plans/nope/preview.png").status_code == 404


def test_bench_calls_move_the_rig_when_no_session_runs(daemon, client) -> None:
    before = client.rig()
    assert before["connected"] and [j["id"] for j in before["joints"]] == ["S1", "S2", "S3", "S4"]
    client.move(degrees={"S1": 12.5, "S4": 40})
    after = {j["id"]: j for j in client.rig()["joints"]}
    # The nearest microstep: half a step of S1 (1.8° / 16) and of S4 (behind its 9:120 gear).
    assert after["S1"]["degrees"] == pytest.approx(12.5, abs=0.1125 / 2)
    assert after["S4"]["degrees"] == pytest.approx(40, abs=0.1125 * 9 / 120 / 2)
    with pytest.raises(DaemonError) as out_of_travel:
        client.move(degrees={"S1": 85})
    assert out_of_travel.value.status == 422 and "S1" in str(out_of_travel.value.detail)
    assert client.light(True)["ok"] and client.rig()["light"] is True
    client.light(False)


def test_the_openapi_document_in_docs_is_current(daemon, repo: Path) -> None:
    served = httpx.get(daemon.url + "/api/openapi.json").json()
    written = json.loads((repo / "docs" / "rest-api.json").read_text())
    assert served == written, "docs/rest-api.json is stale: run .venv/bin/python scripts/write-openapi.py"
