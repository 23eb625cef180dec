"""Frames belong to the board, not to a session (issue 17), through the daemon over REST
only, checked against the pose the synthetic camera writes into each DNG:

- a session aborted with frames in flight, then a bench shot, then the next session run
  to the end: every capture of the next session holds its own frame; the frames in
  flight went to the aborted session's rejected/, the bench frame to DATA/rejected/;
- a bench shot right before a session start: the session's first dark is a dark;
- a stalled axis (the step check invalidates captures), the daemon SIGKILLed and started
  again: the counts the API gives, live and after the restart, and `btfrig session
  status`'s are the dataset's own replay;
- and the REST state rules seen on the way (409 for a command the state forbids, the
  scene refused during a session, the rig's holder, elapsed_s frozen at the end).

The rig keeps its camera's 1.5 s card write (tests/simrun.quick_rig with write_s=None),
so the camera's buffer holds frames still to come when a session is aborted.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from btfrig.daemon.client import DaemonClient, DaemonError
from btfrig.planning.plan_file import Plan
from btfrig.session import Dataset, read_journal
from btfrig_sim.camera.dng import read_capture_info
from tests.daemon_proc import TOKEN, ServedDaemon
from tests.sessionrun import btfrig, make_plan, small_scheme
from tests.simrun import quick_rig


def serve_with_small_plan(root: Path, rig_path: Path, **rig_options) -> tuple[ServedDaemon, Plan]:
    """A daemon whose DATA/plans/ holds `small` (25 captures), planned for its rig."""
    rig = quick_rig(rig_path, root, **rig_options)
    scheme = small_scheme(root)
    plan_file, plan = make_plan(rig, f"{scheme}:{scheme}", root)
    assert len(plan.captures) == 25
    data = root / "data"
    (data / "plans").mkdir(parents=True)
    shutil.copy(plan_file, data / "plans" / "small.yaml")
    return ServedDaemon(data, rig=rig), plan


@pytest.fixture(scope="module")
def served(tmp_path_factory, rig_path: Path):
    daemon, plan = serve_with_small_plan(tmp_path_factory.mktemp("frames"), rig_path, write_s=None)
    yield daemon, plan
    daemon.stop()


def follow(client: DaemonClient, session: str, until: tuple[str, ...], *, timeout_s: float = 900):
    for event in client.events(last_event_id=0, timeout_s=timeout_s):
        if event.get("session") == session:
            yield event
            if event["type"] in until:
                return


def ended(client: DaemonClient, session: str) -> dict:
    *_, last = follow(client, session, ("session_ended",))
    return last


def pose_of(frame: Path) -> dict:
    return read_capture_info(frame)["simulation"]


def assert_pose(frame: Path, plan: Plan, capture: int, *, turntable_zero: float = 0.0) -> None:
    """The frame shows the capture's pose, lit. The turntable has no switch: a session
    zeroes it where it stands (`turntable_zero`, in the rig's degrees)."""
    seen = pose_of(frame)
    assert seen["light_on"] is True, frame
    for joint, deg in plan.captures[capture].joint_deg.items():
        want = deg + (turntable_zero if joint == "S3" else 0.0)
        assert abs(seen["joint_deg"][joint] - want) < 1e-6, (frame.name, capture, joint, seen["joint_deg"], want)


def turntable_zero(dataset: Path) -> float:
    """Where the turntable stood when the session zeroed it, from its first dark (shot at
    the plan's start pose, S3 = 0)."""
    first = next(r for r in read_journal(dataset / "journal.jsonl").records if r["type"] == "frame_stored")
    assert first["shot"] == "dark:start:0"
    return pose_of(dataset / first["file"])["joint_deg"]["S3"]


def check_every_capture_its_own(dataset: Path, plan: Plan) -> None:
    """Every capture stored once, its frame the pose it was planned for (from the
    session's turntable zero), lit; every dark dark; nothing set aside."""
    zero = turntable_zero(dataset)
    records = read_journal(dataset / "journal.jsonl").records
    stored = [r for r in records if r["type"] == "frame_stored"]
    assert sorted(r["capture"] for r in stored if r["shot"].startswith("capture:")) == list(range(len(plan.captures)))
    for r in stored:
        if r["shot"].startswith("dark:"):
            assert pose_of(dataset / r["file"])["light_on"] is False, r
        else:
            assert_pose(dataset / r["file"], plan, r["capture"], turntable_zero=zero)
    assert not [r for r in records if r["type"] in ("frame_rejected", "invalidated")]
    assert list((dataset / "rejected").iterdir()) == []


def in_flight_shots(dataset: Path) -> list[str]:
    """The shots whose shutter fired and whose frame never came, in firing order."""
    records = read_journal(dataset / "journal.jsonl").records
    fired = [r["shot"] for r in records if r["type"] == "shutter"]
    arrived = {r["shot"] for r in records if r["type"] in ("frame_stored", "frame_corrupt")}
    return [s for s in fired if s not in arrived]


def test_an_aborted_session_a_bench_shot_then_the_next_session_each_frame_its_own(served) -> None:
    daemon, plan = served
    with DaemonClient(daemon.url, token=TOKEN, timeout_s=120) as c:
        c.create_session("small", name="A")
        assert "A" in c._call("GET", "/api/sessions")  # created, never started: listed all the same
        c.start("A")
        for event in follow(c, "A", ("session_ended",)):
            if event["type"] == "frame_stored" and event.get("capture") == 4:
                c.abort("A")
                break
        assert ended(c, "A")["state"] == "aborted"
        owed = in_flight_shots(daemon.data / "A")
        assert owed, "no frame was in flight at the abort: the test does not test the issue"
        assert c.rig()["owed_frames"] == len(owed)
        with pytest.raises(DaemonError) as again:
            c.abort("A")
        assert again.value.status == 409 and "session A is aborted" in again.value.detail
        c.light(True)
        c.shutter()  # a lit bench frame: it would show as a lit "dark" if the next session took it
        c.light(False)
        assert c.rig()["owed_frames"] == len(owed) + 1

        c.create_session("small", name="B")
        c.start("B")
        for event in follow(c, "B", ("frame_stored",)):
            pass
        rig = c.rig()
        assert rig["connected"] and rig["held_by"]["kind"] == "session" and rig["held_by"]["id"] == "B"
        with pytest.raises(DaemonError) as scene:
            c.sim_scene("dark")  # the session's frames must show what it was planned for
        assert scene.value.status == 409 and "session B" in scene.value.detail
        with pytest.raises(DaemonError) as resume:
            c.resume("B")
        assert resume.value.status == 409 and "session B is running: cannot resume it" in resume.value.detail
        assert ended(c, "B")["state"] == "complete"

        check_every_capture_its_own(daemon.data / "B", plan)
        assert c.manifest("B")["status"] == "complete"
        # A's frames in flight went back to A, each the pose of the shot that fired it.
        leftovers = sorted((daemon.data / "A" / "rejected").glob("leftover-*"))
        assert len(leftovers) == len(owed)
        for frame, shot in zip(leftovers, owed):
            assert shot.startswith("capture:")
            assert_pose(frame, plan, int(shot.split(":")[1]))
        bench = sorted((daemon.data / "rejected").glob("bench-*"))
        assert len(bench) == 1 and pose_of(bench[0])["light_on"] is True

        state = c.session("B")
        assert state["state"] == "complete" and state["done"] == 25 and state["elapsed_s"] > 0
        for command in ("pause", "abort", "resume", "start"):
            with pytest.raises(DaemonError) as refused:
                getattr(c, command)("B")
            assert refused.value.status == 409 and "session B is complete" in refused.value.detail
        time.sleep(1.1)  # elapsed_s of an ended session no longer grows
        assert c.session("B")["elapsed_s"] == state["elapsed_s"]
        rig = c.rig()
        assert rig["held_by"] is None and rig["owed_frames"] == 0


def test_a_bench_shot_right_before_a_session_start(served) -> None:
    daemon, plan = served
    with DaemonClient(daemon.url, token=TOKEN, timeout_s=120) as c:
        c.light(True)
        c.shutter()
        c.light(False)
        c.create_session("small", name="C")
        c.start("C")  # the bench frame is still on the camera's card
        for event in follow(c, "C", ("session_ended",)):
            if event["type"] == "frame_stored" and event.get("capture") == 2:
                c.abort("C")
        records = read_journal(daemon.data / "C" / "journal.jsonl").records
        stored = [r for r in records if r["type"] == "frame_stored"]
        assert [r["shot"] for r in stored[:5]] == ["dark:start:0", "dark:start:1", "capture:0", "capture:1",
                                                  "capture:2"]
        zero = turntable_zero(daemon.data / "C")
        for r in stored:
            frame = daemon.data / "C" / r["file"]
            if r["shot"].startswith("dark:"):
                assert pose_of(frame)["light_on"] is False, r
            else:
                assert_pose(frame, plan, r["capture"], turntable_zero=zero)
        assert len(list((daemon.data / "rejected").glob("bench-*"))) == 2


def test_after_a_sigkill_the_counts_are_the_datasets_replay(tmp_path: Path, rig_path: Path) -> None:
    first, plan = serve_with_small_plan(tmp_path, rig_path)
    try:
        with DaemonClient(first.url, token=TOKEN, timeout_s=120) as c:
            c.create_session("small", name="S")
            c.start("S")
            for event in follow(c, "S", ("paused", "session_ended")):
                if event["type"] == "frame_stored" and event.get("capture") == 0:
                    c.sim_fault("stall Y 0.02")  # S2 loses 2 % of its steps: the step check at the end finds it
            assert event["type"] == "paused" and event["code"] == "stall", event
            replay = Dataset(first.data / "S").state()
            live = c.session("S")
    finally:
        first.proc.kill()  # SIGKILL: no stop record, the simulator goes with it
        first.stop()
    done = sorted(int(k.split(":")[1]) for k in replay.stored if k.startswith("capture:"))
    invalidated = [r for r in read_journal(first.data / "S" / "journal.jsonl").records if r["type"] == "invalidated"]
    assert invalidated and len(done) < 25  # captures to retake: the case of the issue
    assert live["done"] == len(done)
    assert [cap["index"] for cap in live["captures"] if cap["status"] == "done"] == done

    status = subprocess.run(btfrig("session", "status", "--json", first.data / "S"), capture_output=True, text=True,
                            timeout=120, check=True)
    assert json.loads(status.stdout)["captures_stored"] == len(done)  # the CLI's count: the same replay

    second = ServedDaemon(first.data, rig=first_rig(tmp_path))
    try:
        with DaemonClient(second.url, token=TOKEN, timeout_s=120) as c:
            after = c.session("S")
            assert after["state"] == "interrupted" and after["done"] == len(done)
            assert [cap["index"] for cap in after["captures"] if cap["status"] == "done"] == done
            assert after["fault"]["kind"] == "stall"
            assert c._call("GET", "/api/sessions/current")["resumable"] == ["S"]
    finally:
        second.stop()


def first_rig(root: Path) -> Path:
    return root / "quick-rig.yaml"  # where quick_rig wrote it
