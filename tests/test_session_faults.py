"""Every fault the session runner names, injected through the simulator's own fault
injection (a stalled motor, a stuck switch, a board reset, a pulled cable, UART bytes
corrupted on the wire) or at the camera's folder (a frame that never comes, a file that
does not decode), plus a full disk and the operator's pause, resume and abort.

Each test runs the real engine in its thread (the API the daemon uses) against the twin
on a pty with the synthetic camera tethered to a folder, and checks that the fault is
named, the session pauses (or aborts) with a message, and after the cause is cleared
and the session resumed, the dataset is complete: every capture once, each frame
showing its planned pose.
"""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from btfrig.link.riglink import RigLink
from btfrig.session import Dataset, RunEngine, SessionOptions, WatchedFolder
from btfrig_sim.rigmodel import power_up_steps, rig_model
from btfrig_sim.serve import CameraWorker
from btfrig_sim.twin.rig import TwinRig
from tests.sessionrun import check_complete_dataset, make_plan, small_scheme, wait_until


class TetheredTwin:
    """The twin on a pty, its camera body's exposures rendered by the synthetic camera into a folder."""

    def __init__(self, rig_file: Path, folder: Path, *, start_steps: dict | None = None) -> None:
        self.folder = folder
        self.drop = lambda ev: False  # a camera that misses a shutter when this says so
        self._skip_next = False
        self._skip_frame = None
        self.camera_events: list[dict] = []
        self.twin_events: list[dict] = []  # the rig's own events (camera body included)
        model = rig_model(rig_file)
        self.camera = CameraWorker(model.rig, model, folder, self.camera_events.append, downscale=8)
        self.twin = TwinRig(model, speed=50, start_steps=start_steps, on_event=self._on_event)

    def _on_event(self, ev: dict) -> None:
        kind = ev["ev"]
        self.twin_events.append(ev)
        if kind == "shutter" and self.drop(ev):
            self._skip_next = True  # the exposure this shutter opens never becomes a frame
        if kind == "exposure" and ev.get("k") == 0 and self._skip_next:
            self._skip_frame, self._skip_next = ev["frame"], False
        if kind in ("exposure", "frame_written") and ev.get("frame") == self._skip_frame:
            return
        self.camera.on_event(ev)

    def stop(self) -> dict:
        summary = self.twin.stop()
        self.camera.close()
        return summary


@pytest.fixture(scope="module")
def small_plan(rig_path: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("plan")
    scheme = small_scheme(out, rings=((35.0, 3),))
    plan_file, plan = make_plan(rig_path, f"{scheme}:{scheme}", out)
    assert 4 <= len(plan.captures) <= 12
    return plan_file, plan


class Session:
    """A dataset, a tethered twin and an engine in its thread."""

    def __init__(self, tmp_path: Path, rig_path: Path, plan_file: Path, **options) -> None:
        self.rig_path = rig_path
        self.root = tmp_path / "dataset"
        self.dataset = Dataset.create(self.root, plan_file=plan_file, rig_file=rig_path)
        self.rig = TetheredTwin(rig_path, tmp_path / "camera")
        self.options = SessionOptions(**{"darks": 1, "frame_timeout_s": 20, "quiet_s": 1.0, **options})
        self.events: list[dict] = []
        self.engine = self.new_engine()

    def new_engine(self) -> RunEngine:
        engine = RunEngine(self.dataset, connect=lambda: RigLink(self.rig.twin.path).connect(),
                           frames=WatchedFolder(self.rig.folder), device={"kind": "port", "port": "twin"},
                           options=self.options)
        engine.subscribe(self.events.append)
        return engine

    def on(self, kind: str, action, *, capture: int | None = None, once: bool = True) -> None:
        """Runs action(event) in the engine's thread when an event of `kind` comes."""
        fired = []

        def hook(ev: dict) -> None:
            if ev["type"] == kind and (capture is None or ev.get("capture") == capture) and not (once and fired):
                fired.append(ev)
                action(ev)

        self.engine.subscribe(hook)

    def wait_state(self, *states: str, timeout_s: float = 240) -> str:
        wait_until(lambda: self.engine.state in states, timeout_s, f"state {states}", poll_s=0.05)
        return self.engine.state

    def camera_errors(self) -> list[dict]:
        return [e for e in self.rig.camera_events if e["ev"] == "camera_error"]

    def faults(self) -> list[str]:
        return [e["code"] for e in self.events if e["type"] == "fault"]

    def close(self) -> None:
        if self.engine.state not in ("complete", "aborted", "failed", "suspended"):
            self.engine.abort()
            self.engine.wait(60)
        self.rig.stop()


@pytest.fixture
def session(tmp_path: Path, rig_path: Path, small_plan):
    made = []

    def make(**options) -> Session:
        made.append(Session(tmp_path, rig_path, small_plan[0], **options))
        return made[-1]

    yield make
    for s in made:
        s.close()


def finish(s: Session, plan, **resume) -> None:
    s.engine.resume(**resume)
    assert s.wait_state("complete", "paused") == "complete", s.engine.status()["fault"]
    check_complete_dataset(s.root, plan, darks=1)


def test_a_stalled_motor_is_found_by_the_step_check_and_its_captures_retaken(session, small_plan) -> None:
    s = session(step_check_every=3)
    s.on("shutter", lambda ev: s.rig.twin.stall("X", 0.5), capture=1)
    s.engine.start()
    assert s.wait_state("paused") == "paused"
    fault = s.engine.status()["fault"]
    assert fault["code"] == "stall" and fault["message"].startswith("lost steps: S1 ") and "to retake" in fault["message"]
    assert "binds" in fault["todo"]
    s.rig.twin.stall("X", 0.0)  # the technician fixed the joint
    finish(s, small_plan[1])
    invalidated = [e for e in s.events if e["type"] == "invalidated"]
    assert invalidated and "capture:1" in invalidated[0]["shots"]


def test_a_switch_stuck_closed_is_an_endstop_hit(session, small_plan) -> None:
    s = session()
    # S1 moves down at some point of every plan; its min switch is closed from the start.
    s.on("homed", lambda ev: s.rig.twin.endstop("x_min", "closed"))
    s.engine.start()
    assert s.wait_state("paused") == "paused"
    assert s.engine.status()["fault"]["code"] in ("endstop_hit", "homing_failed"), s.engine.status()["fault"]["message"]
    s.rig.twin.endstop("x_min", "normal")
    finish(s, small_plan[1])
    assert "endstop_hit" in s.faults() or "homing_failed" in s.faults()


def test_a_switch_stuck_open_fails_homing(session, small_plan) -> None:
    s = session()
    s.rig.twin.endstop("a_min", "open")
    s.engine.start()
    assert s.wait_state("paused") == "paused"
    fault = s.engine.status()["fault"]
    assert fault["code"] == "homing_failed" and "endstop not found" in fault["message"]
    # Homing drove the arm far past its dead switch. The technician fixes the switch and
    # lifts the arm back above it with the board off; then resumes.
    steps = s.rig.stop()["steps"]
    steps["A"] = power_up_steps(s.rig.twin.model)["A"]
    s.rig = TetheredTwin(s.rig_path, s.rig.folder, start_steps=steps)
    finish(s, small_plan[1])


def test_a_board_reset_at_rest_pauses_then_homes_again(session, small_plan) -> None:
    s = session()
    s.on("at_pose", lambda ev: s.rig.twin.reset(), capture=2)
    s.engine.start()
    assert s.wait_state("paused") == "paused"
    assert s.engine.status()["fault"]["code"] == "board_reset"
    finish(s, small_plan[1])
    assert sum(e["type"] == "homed" for e in s.events) == 2


def test_a_board_reset_around_a_move_asks_where_the_turntable_stands(session, small_plan) -> None:
    s = session()
    s.on("shutter", lambda ev: s.rig.twin.reset(), capture=2)  # the next command is the next move
    s.engine.start()
    assert s.wait_state("paused") == "paused"
    assert s.engine.status()["fault"]["code"] == "board_reset"
    s.engine.resume()
    wait_until(lambda: (s.engine.status()["fault"] or {}).get("code") == "turntable_unknown", 120,
               "the turntable question", poll_s=0.05)
    assert "--turntable-deg" in s.engine.status()["fault"]["todo"]
    # The technician reads the turntable's angle off its scale.
    z = s.rig.twin.motor_steps()["Z"] / s.rig.twin.model.axis("Z").steps_per_degree
    finish(s, small_plan[1], turntable_deg=float(z))


def test_a_pulled_cable_pauses_until_the_board_is_back(session, small_plan) -> None:
    s = session()
    old = s.rig
    pulled = {}

    def pull(ev: dict) -> None:  # at rest at a pose: the pty goes away under the runner
        pulled["steps"] = old.stop()["steps"]

    s.on("at_pose", pull, capture=3)
    s.engine.start()
    assert s.wait_state("paused") == "paused"
    assert s.engine.status()["fault"]["code"] in ("board_lost", "board_reset")
    # Plugged back in: the same rig, still where the motors stood.
    s.rig = TetheredTwin(s.rig_path, old.folder, start_steps=pulled["steps"])
    finish(s, small_plan[1])


def test_a_frame_that_never_comes_is_retaken(session, small_plan) -> None:
    s = session(frame_timeout_s=10)  # longer than the synthetic camera's worst latency on a busy machine
    missed = []

    # The last capture's trigger is lost: the runner waits for that frame before its
    # lost-step check. Frames are matched by order, so from the count alone (one frame
    # fewer than shutters) any shot fired while others were in flight may be the one
    # the camera ignored: those stored frames are set aside, and the session pauses
    # with the cause; with nothing else in flight it is retaken at once.
    last_shutter = len(small_plan[1].captures) + 1

    def drop(ev: dict) -> bool:
        if not missed and ev.get("count", 0) == last_shutter:
            missed.append(ev)
            return True
        return False

    s.rig.drop = drop
    s.engine.start()
    state = s.wait_state("complete", "paused")
    assert any(e["type"] == "frame_missing" for e in s.events)
    in_flight = next(e["in_flight"] for e in s.events if e["type"] == "shutter" and e["shutter_count"] == last_shutter)
    if in_flight:
        assert state == "paused" and s.faults() == ["camera_skipped"], s.engine.status()
        doubted = next(e for e in s.events if e["type"] == "invalidated")
        assert doubted["reason"] == "camera_skipped" and len(doubted["shots"]) >= 1
        _stored_frames_show_their_own_shots(s, small_plan[1])
        finish(s, small_plan[1])
    else:
        assert state == "complete" and not s.faults(), s.engine.status()
    check_complete_dataset(s.root, small_plan[1], darks=1)


def test_a_camera_that_stays_silent_pauses_the_session_with_what_to_do(session, small_plan) -> None:
    s = session(frame_timeout_s=8, frame_retries=1)
    s.rig.drop = lambda ev: True
    s.engine.start()
    assert s.wait_state("paused") == "paused"
    fault = s.engine.status()["fault"]
    assert fault["code"] == "frame_missing" and "no frame from the camera" in fault["message"]
    assert "tethered" in fault["todo"]
    s.rig.drop = lambda ev: False  # the camera is back
    finish(s, small_plan[1])


def test_a_frame_that_does_not_decode_is_recorded_and_retaken(session, small_plan) -> None:
    s = session()
    bad = []

    def write_garbage(before: int) -> None:  # in its turn, after the frames of earlier shutters
        wait_until(lambda: len(s.rig.camera.written) >= before, 120, "the earlier frames")
        bad[0].write_bytes(b"II*\x00" + b"\x00" * 64)

    def drop(ev: dict) -> bool:
        if not bad and ev.get("count", 0) == 4:  # the camera writes garbage for this shutter
            bad.append(s.rig.folder / "DSC_9000.dng")
            threading.Thread(target=write_garbage, args=(3,), daemon=True).start()
            return True
        return False

    s.rig.drop = drop
    s.engine.start()
    assert s.wait_state("complete", "paused") == "complete", s.engine.status()
    corrupt = [e for e in s.events if e["type"] == "frame_corrupt"]
    assert len(corrupt) == 1 and corrupt[0]["file"].startswith("rejected/")
    assert (s.root / corrupt[0]["file"]).read_bytes()[:4] == b"II*\x00"  # kept, never deleted
    check_complete_dataset(s.root, small_plan[1], darks=1)


def test_a_disk_without_room_pauses_before_the_shutter(session, small_plan) -> None:
    s = session(min_free_bytes=1 << 60)
    s.engine.start()
    assert s.wait_state("paused") == "paused"
    fault = s.engine.status()["fault"]
    assert fault["code"] == "disk_full" and "MiB free" in fault["message"]
    assert not any(e["type"] == "shutter" for e in s.events)
    finish(s, small_plan[1], min_free_bytes=1)


def test_the_operator_pauses_resumes_and_aborts_from_another_thread(session, small_plan) -> None:
    s = session()
    s.on("frame_stored", lambda ev: s.engine.pause())
    s.engine.start()
    assert s.wait_state("paused") == "paused"
    assert s.engine.status()["fault"]["code"] == "operator"
    shot = sum(e["type"] == "shutter" for e in s.events)
    s.engine.abort()
    assert s.wait_state("aborted") == "aborted"
    assert sum(e["type"] == "shutter" for e in s.events) == shot
    assert s.events[-1]["type"] == "stop" and s.events[-1]["exit_status"] == "aborted"
    # The aborted dataset resumes in a new engine (as `btfrig session resume` does).
    s.dataset = Dataset.open(s.root)
    s.engine = s.new_engine()
    s.engine.start()
    assert s.wait_state("complete", "paused") == "complete", s.engine.status()
    check_complete_dataset(s.root, small_plan[1], darks=1)


def test_one_percent_of_the_hosts_bytes_corrupted_loses_or_repeats_no_move(session, small_plan) -> None:
    s = session()
    s.rig.twin.uart_fault("corrupt", 0.01)
    s.engine.start()
    assert s.wait_state("complete", "paused") == "complete", s.engine.status()
    corrupted = [e for e in s.rig.twin.events if e["ev"] == "uart_fault"]
    assert len(corrupted) > 20  # the link really was noisy
    assert s.faults() == []
    # Every move landed exactly (the engine checks each), and no M240 ran twice.
    shutters = [e for e in s.events if e["type"] == "shutter"]
    assert len(shutters) == len(small_plan[1].captures) + 2
    assert s.rig.twin.shutters() == len(shutters)
    check_complete_dataset(s.root, small_plan[1], darks=1)


def _stored_frames_show_their_own_shots(s: Session, plan) -> int:
    """Every frame the journal says is stored shows its shot: the capture's pose lit, a dark unlit."""
    from btfrig_sim.camera.dng import read_capture_info

    by_index = {c.index: c for c in plan.captures}
    stored = s.dataset.state().stored
    for key, rec in stored.items():
        info = read_capture_info(s.root / rec["file"])["simulation"]
        if key.startswith("dark:"):
            assert info["light_on"] is False, (key, rec["file"])
            continue
        cap = by_index[int(key.split(":")[1])]
        assert info["light_on"] is True, key
        for joint, deg in cap.joint_deg.items():
            assert abs(info["joint_deg"][joint] - deg) < 1e-6, (key, joint, info["joint_deg"], cap.joint_deg)
    return len(stored)


def test_a_camera_whose_buffer_is_smaller_than_the_rig_file_says_pauses_with_the_cause(session, small_plan,
                                                                                       tmp_path: Path) -> None:
    from tests.sessionrun import rig_variant

    s = session(frame_timeout_s=8)
    # The rig file says 15 frames; this camera holds one, and its card is slow, so the
    # runner's next shots come while the buffer is full and the camera ignores them.
    small = rig_variant(s.rig_path, tmp_path, "one-frame-buffer", buffer_frames=1, write_s=6.0)
    s.rig.stop()
    s.rig = TetheredTwin(small, s.rig.folder)
    s.engine.start()
    assert s.wait_state("paused") == "paused"
    fault = s.engine.status()["fault"]
    assert fault["code"] == "camera_skipped", fault
    assert "ignored a trigger" in fault["message"] and "camera.buffer_frames is 15" in fault["message"]
    assert "buffer_frames" in fault["todo"]
    ignored = [e for e in s.rig.twin_events if e.get("ev") == "camera_buffer_full"]
    assert ignored, "the camera ignored no trigger: the test did not test"
    # Nothing stored is another shot's frame: the doubtful ones were set aside.
    _stored_frames_show_their_own_shots(s, small_plan[1])
    assert any(e["type"] == "invalidated" and e["reason"] == "camera_skipped" for e in s.events)
    finish(s, small_plan[1], buffer_frames=1)
