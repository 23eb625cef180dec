"""The run engine: it does what a plan says, and survives what goes wrong.

The plan says *what* (poses, in order); the engine does it (Bluesky's plan / RunEngine
split). One run of the engine:

1. connects, pushes the rig file's settings and checks them back (M503), homes
   (a fresh session zeroes the turntable where it stands; a resumed one sets it from
   the journal), switches the light;
2. for each shot not yet stored: moves (approaching from below), checks the `M114`
   counts are exactly the plan's, settles and shoots; the frame is matched when it
   arrives (order, then camera capture time), checked (rawpy decodes it), hashed and
   moved into the dataset, while the rig already moves on. At most
   `camera.buffer_frames` shots wait for their frames, as a DSLR's buffer allows;
3. at the end: checks for lost steps at the home switches, takes the end darks,
   switches the light off.

Every state change is an event (btfrig.session.events), appended to the journal
(fsynced) before the engine acts on it, then offered to subscribers. A fault
(btfrig.session.faults) pauses the engine with a message; `resume()` goes on (homing
again first when the fault needs it), `abort()` stops. The dataset is valid at every
instant: `btfrig session resume` continues from the first shot whose frame is not
stored and checked.

Threads: `start()` runs the engine in its own thread; `pause`, `resume`, `abort`,
`status` and `subscribe` may be called from any thread.
"""

from __future__ import annotations

import collections
import queue
import shutil
import threading
import time
import uuid
from dataclasses import asdict, dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Callable

import btfrig
from btfrig.errors import BtfrigError
from btfrig.link.plan_gcode import (approach_moves, check_rig_settings, degrees_for_steps, g1_steps, rig_setup_gcode,
                                    shutter_lines)
from btfrig.link.line_protocol import BoardReset, LineNoise, LinkError, Reply, joint_counts
from btfrig.link.riglink import RigLink
from btfrig.planning import joint_steps
from btfrig.planning.capture_time import ShutterTiming

from .dataset import Dataset, Shot, plan_shots
from .disk_reserve import DiskReserve, is_disk_full
from .events import EventBus, Subscriber
from .faults import SELF_CLEARING, CommandRefused, Fault, SessionAborted, SessionFault, SourceFault
from .frames import FrameCheck, FrameSource, check_frame
from .journal import JournalError
from .manifest import write_manifest
from .processing_hook import ProcessingHook
from .recorder import Recorder
from .replay import replay
from .states import ENDED, STATES, check_move, next_state


# The dwell the runner sends while it waits long for the camera (see _ping_while_waiting).
WAIT_DWELL_MS = 250
# At most this share of the runner's time goes on rewriting dataset.yaml while it runs.
MANIFEST_COST_SHARE = 0.02


@dataclass
class SessionOptions:
    """How a session runs (all have defaults; the journal records them per run)."""

    darks: int = 2  # dark frames at the start and at the end
    frame_timeout_s: float = 30.0  # wall seconds a shot may wait for its frame (after the one before it)
    frame_retries: int = 2  # shots retaken for a missing or corrupt frame before pausing
    quiet_s: float = 2.0  # after a missing frame: how long no file must arrive before retaking
    buffer_frames: int | None = None  # default: the rig file's camera.buffer_frames, else 15
    min_free_bytes: int | None = None  # pause below this free space (default: buffer's worth of frames + 256 MiB)
    step_check_every: int = 0  # also check for lost steps every N captures (0: at the end only)
    command_timeout_s: float = 120.0  # longest silence from the board during one command
    manifest_every_s: float = 2.0  # rewrite dataset.yaml at most this often while running
    turntable_deg: float | None = None  # resume: where the operator put the turntable (no home switch)
    process: bool = False  # hand each stored frame to the processing pipeline (btfrig.session.processing_hook)
    calibration: str | None = None  # its calibration directory (default: the one the dataset was processed with)
    process_workers: int = 1  # the pipeline's process pool (the capture loop keeps the other cores)

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class _Pending:
    shot: Shot
    attempt: int
    fired: float


class RunEngine:
    """Runs a session's dataset on a rig. See the module docstring.

    Parameters
    ----------
    dataset : Dataset
        A created (`Dataset.create`) or existing (`Dataset.open`) dataset.
    connect : callable
        Returns a connected `RigLink` (called at the start and after a lost board).
    frames : FrameSource
        Where the camera's files appear.
    device : dict, optional
        What the journal remembers as the device (btfrig.session.device.device_spec).
    options : SessionOptions, optional
    """

    def __init__(self, dataset: Dataset, *, connect: Callable[[], RigLink], frames: FrameSource,
                 device: dict | None = None, options: SessionOptions | None = None) -> None:
        self.dataset = dataset
        self.rig, self.plan = dataset.load()
        self._connect = connect
        self.frames = frames
        self.device = device
        self.options = options or SessionOptions()
        records = dataset.records() if dataset.journal_path.exists() else []
        self._records = records
        self._state = replay(records)  # the one replay (btfrig.session.replay); kept up by _emit
        if records:
            self.options.darks = self._state.darks
        self.shots = plan_shots(self.plan, darks=self.options.darks)
        self._shot_by_key = {s.key: s for s in self.shots}
        cam = self.rig.camera
        self.buffer_frames = self.options.buffer_frames or int(getattr(cam, "buffer_frames", 15) or 15)
        self.bus = EventBus()
        self._lock = threading.RLock()
        self._wake = threading.Condition(self._lock)
        self._run_state = "ready"
        self._pause_reason: str | None = None
        self._abort = False
        self._abort_status = "aborted"
        self._resume_overrides: dict = {}
        self._fault: Fault | None = None
        self._link: RigLink | None = None
        self._needs_homing = True
        self._outstanding: collections.deque[_Pending] = collections.deque()
        # The shots fired since the last moment no frame was owed, with how many were in
        # flight as each fired: frames are matched by order, so if the camera ignored one
        # of these triggers, every frame stored for them may be the next shot's.
        self._chain: list[tuple[str, int]] = []
        self._arrivals: "queue.Queue[FrameCheck | BaseException]" = queue.Queue()
        self._ingest_stop = threading.Event()
        self._ingest: threading.Thread | None = None
        self._last_arrival = 0.0
        self._last_ping = 0.0
        self._endstop_report: str | None = None
        self._endstop_seen: list[str] = []  # end-stop reports an allowed command met (the step check)
        self._last_frame: str | None = None
        self._largest_frame = 0
        self._started_at: float | None = None
        self._captures_this_run = 0
        self._shots_this_run = 0
        self._manifest_at = 0.0
        self._thread: threading.Thread | None = None
        self._recorder: Recorder | None = None  # the only writer of the journal, while the run lasts
        self._reserve = DiskReserve(dataset.root)  # room for the records that say the disk is full
        self._disk_full: str | None = None  # the first write that found no room, until it pauses the run
        self._end_reason: str | None = None
        self._processing: ProcessingHook | None = None
        self._fw_shutters: int | None = None  # the firmware's shutter count as last heard (None: unknown)
        self.timing = {"link_s": 0.0, "frame_wait_s": 0.0, "run_s": 0.0}
        self._letters = {jid: j.gcode_axis for jid, j in self.rig.joints.items()}
        # The settle runs as its own dwell before `shoot` is journalled, and M240 fires at
        # once (P0): the one stretch in which a dying runner leaves the journal unsure
        # whether the shutter fired is the IR burst itself, not the settle before it.
        settle_ms = ShutterTiming.from_rig(self.rig).settle_ms
        self._settle_lines = [f"G4 P{settle_ms}"] if settle_ms > 0 else []
        self._shutter_lines = shutter_lines(self.rig, settle_ms=0)

    # ================================================================== public API
    def subscribe(self, subscriber: Subscriber) -> Callable[[], None]:
        """Events from now on go to `subscriber` (a callable or a queue.Queue); returns unsubscribe."""
        return self.bus.subscribe(subscriber)

    def start(self) -> threading.Thread:
        """Runs the engine in a new thread; returns the thread."""
        with self._lock:
            next_state(self._run_state, "start", stopping=self._abort)
            if self._thread is not None:
                raise CommandRefused("cannot start: it has started")
        self._thread = threading.Thread(target=self.run, name="btfrig-session", daemon=True)
        self._thread.start()
        return self._thread

    def wait(self, timeout: float | None = None) -> str:
        """Blocks until the engine thread ends (or timeout); returns the state."""
        if self._thread is not None:
            self._thread.join(timeout)
        return self.state

    @property
    def state(self) -> str:
        return self._run_state

    def pause(self, reason: str = "operator") -> None:
        """Asks the engine to pause after the shot under way (and its frame) is done.
        Refused (CommandRefused, nothing changes) unless it is ready or running
        (btfrig.session.states)."""
        with self._lock:
            new = next_state(self._run_state, "pause", stopping=self._abort)
            self._pause_reason = reason
            self._set_state(new)

    def resume(self, **overrides: object) -> None:
        """Continues a paused engine. Overrides: turntable_deg (where the operator set the
        turntable), or any SessionOptions field."""
        with self._lock:
            new = next_state(self._run_state, "resume", stopping=self._abort)
            if self._run_state == "paused" and self._fault is not None and self._fault.code == "disk_full" \
                    and not self._reserve.ensure():
                # Nothing could be journalled: refuse here, and the run stays paused as it was.
                free = shutil.disk_usage(self.dataset.root).free
                raise CommandRefused(f"resume refused: {self.dataset.root} still has no room "
                                     f"({free / 2**20:.1f} MiB free); free space first")
            self._resume_overrides = dict(overrides)
            self._pause_reason = None
            self._set_state(new)

    def abort(self) -> None:
        """Ends the session as soon as the command under way has ended (exit status
        "aborted"). The dataset stays valid; `btfrig session resume` can still continue it."""
        self._stop_with("aborted")

    def suspend(self) -> None:
        """Like abort, for an operator who means to resume later (exit status "suspended")."""
        self._stop_with("suspended")

    def _stop_with(self, status: str) -> None:
        with self._lock:
            next_state(self._run_state, "abort" if status == "aborted" else "suspend", stopping=self._abort)
            self._abort = True
            self._abort_status = status
            self._wake.notify_all()

    def stored_shots(self) -> dict[str, dict]:
        """The shots stored now by this engine's replay of its journal (`SessionState`:
        invalidated ones are not), each with its `frame_stored` record, oldest first."""
        with self._lock:
            return dict(self._state.stored)

    def status(self) -> dict:
        """A snapshot: state, counts, the current fault, the last frame, times."""
        with self._lock:
            stored = sum(1 for s in self.shots if s.key in self._state.stored and s.kind == "capture")
            total = len(self.plan.captures)
            elapsed = time.monotonic() - self._started_at if self._started_at else 0.0
            eta = None
            if self._captures_this_run and stored < total:
                eta = elapsed / self._captures_this_run * (total - stored)
            return {
                "state": self._run_state,
                "dataset": str(self.dataset.root),
                "captures_total": total,
                "captures_stored": stored,
                "darks_stored": sum(1 for s in self.shots if s.key in self._state.stored and s.kind == "dark"),
                "waiting_frames": len(self._outstanding),
                "last_frame": self._last_frame,
                "fault": self._fault.as_dict() if self._fault else None,
                "elapsed_s": round(elapsed, 3),
                "eta_s": None if eta is None else round(eta, 1),
                "next_seq": self._state.next_seq,
                "reason": self._end_reason,
            }

    # ================================================================== the run
    def run(self) -> str:
        """Runs until complete, aborted or failed (pauses wait inside); returns the state."""
        self._started_at = time.monotonic()
        t0, cpu0 = time.perf_counter(), time.process_time()
        exit_status, reason = "failed", None
        try:
            self._recorder = Recorder(self.dataset.open_journal(), self._records, self._state, self._reserve)
        except JournalError as exc:
            self._end_reason = str(exc)
            with self._lock:
                self._set_state("failed")
            self.frames.close()
            return self._run_state
        if not self._reserve.ensure():
            self._disk_full = f"{self.dataset.root}: no room on the disk for the journal's reserve"
        try:
            self._emit("start", dataset_id=self._dataset_id(), software=btfrig.__version__,
                       plan_sha256=self.dataset.file_sha256("plan.yaml"), rig_sha256=self.rig.sha256,
                       device=self.device or self._state.device, darks=self.options.darks,
                       options=self.options.as_dict(), captures=len(self.plan.captures),
                       resumed=self._state.runs > 0)
            self._start_ingest()
            if self.options.process:
                self._processing = ProcessingHook(self.dataset.root, calibration=self.options.calibration,
                                                  workers=self.options.process_workers, emit=self._emit)
                self._processing.start()
            with self._lock:
                self._set_state("running" if self._run_state == "ready" else self._run_state)
            while True:
                try:
                    self._check_control()
                    self._prepare()
                    self._capture_loop()
                    self._finish()
                    exit_status = "complete"
                    break
                except SessionFault as exc:
                    self._on_fault(exc.fault)
                    self._wait_resume()
        except SessionAborted as exc:
            exit_status, reason = self._abort_status, str(exc)
        except JournalError as exc:  # the journal cannot be written, even in the reserve's room: stop here
            exit_status, reason = "failed", str(exc)
        except Exception as exc:  # anything unforeseen: say what, keep the dataset
            exit_status, reason = "failed", f"{type(exc).__name__}: {exc}"
            raise
        finally:
            self.timing["run_s"] = time.perf_counter() - t0
            self.timing["cpu_s"] = time.process_time() - cpu0  # this process, every thread
            self._shutdown(exit_status, reason)
        return self._run_state

    # ------------------------------------------------------------------ control
    def _check_control(self) -> None:
        with self._lock:
            if self._abort:
                raise SessionAborted("aborted by the operator")
            pausing = self._run_state == "pausing"
        if pausing:
            self._drain_frames()
            self._pause(Fault("operator", f"paused by the operator ({self._pause_reason or 'operator'})"))
            self._wait_resume()

    def _pause(self, fault: Fault) -> None:
        with self._lock:
            self._fault = fault
            self._set_state("paused")
        self._emit("paused", code=fault.code, message=fault.message, todo=fault.todo)
        self._write_manifest(force=True)

    def _wait_resume(self) -> None:
        with self._lock:
            while self._run_state == "paused" and not self._abort:
                self._wake.wait(0.5)
                if self._source_recovered():
                    self._pause_reason = None
                    self._set_state("running")
            if self._abort:
                raise SessionAborted(f"{self._abort_status} by the operator while paused")
            overrides, self._resume_overrides = self._resume_overrides, {}
            if self._fault is not None and self._fault.code == "disk_full":
                self._disk_full = None  # this pause was for it; a disk still full is found again
            self._fault = None
        for key, value in overrides.items():
            if not hasattr(self.options, key):
                raise ValueError(f"resume: unknown option {key!r}")
            setattr(self.options, key, value)
        if overrides.get("buffer_frames"):
            self.buffer_frames = int(overrides["buffer_frames"])
        self._emit("resumed", overrides=overrides)

    def _source_recovered(self) -> bool:
        """A frame source's fault that ends by itself (SELF_CLEARING) has ended."""
        fault = self._fault
        recovered = getattr(self.frames, "recovered", None)
        return bool(fault and fault.code in SELF_CLEARING and recovered and recovered(fault.code))

    def _on_fault(self, fault: Fault) -> None:
        self._emit("fault", code=fault.code, message=fault.message, todo=fault.todo)
        if fault.needs_homing:
            self._needs_homing = True
            if fault.code in ("board_reset", "board_lost"):
                self._close_link()
        if fault.code not in ("frame_missing", "frame_corrupt", "disk_full", "camera_lost", "camera_settings"):
            self._drain_frames(fault_pending=True)
        self._pause(fault)

    # ------------------------------------------------------------------ preparing the rig
    def _prepare(self) -> None:
        if self._link is not None and not self._needs_homing:
            return
        live = None
        if self._link is not None:
            try:
                self._send("M999 S1", allow_stopped=True)  # leave a stopped state (end-stop hit, failed homing)
                # The board did not restart: its counts are where the joints stopped (an
                # end-stop hit stops every joint mid-move), the switchless one included.
                live = self._counts()
            except SessionFault as exc:
                if exc.fault.code not in ("board_lost", "board_reset"):
                    raise
                live = None  # the board went away meanwhile (_send closed the link): connect again
        if self._link is None:
            try:
                self._link = self._connect()
            except (BtfrigError, OSError) as exc:  # LinkError, a simulator that is gone
                raise SessionFault("board_lost", f"cannot connect to the board: {exc}") from None
            if hasattr(self._link, "add_listener"):  # end-stop reports arrive on their own
                self._link.add_listener(self._on_link_line)
            self._emit("connected", port=self._link.port_name, boot=self._link.boot_lines[:3])
            self._fw_shutters = None
            live = self._counts_kept_through_the_connect()
        for line in rig_setup_gcode(self.rig):
            self._send(line)
        try:
            check_rig_settings(self.rig, self._send("M503").lines)
        except BtfrigError as exc:
            raise SessionFault("settings_mismatch", str(exc)) from None
        self._emit("settings_checked", lines=len(rig_setup_gcode(self.rig)))
        if self._fw_shutters is None:
            # The firmware's shutter count (since its boot) without firing: M241 reports it.
            text = self._send("M241").value("echo:Shutter:")
            self._fw_shutters = int(text.split()[0]) if text and text.split()[0].isdigit() else None
        self._home(live)
        self._needs_homing = False

    def _counts_kept_through_the_connect(self) -> dict[str, int] | None:
        """The board's counts, if it provably did not restart since the journal's last
        shutter: no boot banner when the port opened (a board whose auto-reset is off, a
        simulator told so) and its shutter count since boot equal to the journal's. Then
        its count of the switchless turntable is where the turntable stands, even after
        a runner killed in the middle of a move (the board finished the lines it had)."""
        if any(line.startswith("start") for line in self._link.boot_lines):
            return None
        last = next((r.get("shutter_count") for r in reversed(self._records) if r.get("type") == "shutter"), None)
        if not last:
            return None  # no shutter yet: a count of 0 proves nothing
        text = self._send("M241").value("echo:Shutter:")
        count = text.split()[0] if text else ""
        if not count.isdigit() or int(count) != int(last):
            return None
        counts = self._counts()
        self._emit("board_kept_counts", counts=counts, shutter_count=int(count))
        return counts

    def _home(self, live: dict[str, int] | None) -> None:
        s3 = self._turntable_joint()
        state = self._state
        if not state.turntable_zeroed:
            self._send("G28", homing=True)
            if s3:
                self._send("G28 Z P", homing=True)
            zeroed = True
        else:
            z_steps = None
            if s3:
                from_board = live.get(s3) if live and self.options.turntable_deg is None else None
                if from_board is not None and not self._turntable_plausible(s3, from_board):
                    raise SessionFault("turntable_unknown",
                                       f"the board counts {s3} at {from_board} steps, which is not where the journal "
                                       f"left it ({self._turntable_journal_range(s3)}); it has no home switch")
                z_steps = from_board if from_board is not None else self._turntable_steps(s3)
            self._send("G28", homing=True)
            if s3:
                deg = degrees_for_steps(z_steps, self.rig.joints[s3].steps_per_degree, where="turntable")
                self._send(f"G92 {self.rig.joints[s3].gcode_axis}{deg}")
            zeroed = True
        self._emit("homed", counts=self._counts(), turntable_zeroed=zeroed)

    def _turntable_journal_range(self, jid: str) -> str:
        st = self._state
        if st.moving is not None:
            values = sorted(v for v in ({t.get(jid) for t in st.moving.get("targets", [st.moving["to"]])}
                                        | {(st.moving.get("from") or {}).get(jid)}) if v is not None)
            return f"moving between {values[0]} and {values[-1]}" if values else "moving"
        return f"at {st.pose.get(jid)}" if st.pose else "unknown"

    def _turntable_plausible(self, jid: str, steps: int) -> bool:
        """A board count the journal allows: within the move under way, or its last pose."""
        st = self._state
        if st.moving is not None:
            values = [v for v in ({t.get(jid) for t in st.moving.get("targets", [st.moving["to"]])}
                                  | {(st.moving.get("from") or {}).get(jid)}) if v is not None]
            return bool(values) and min(values) <= steps <= max(values)
        return st.pose is None or st.pose.get(jid) in (None, steps)

    def _turntable_joint(self) -> str | None:
        for jid, joint in self.rig.joints.items():
            if joint.endstop is None:
                return jid
        return None

    def _turntable_steps(self, jid: str) -> int:
        """Where the switchless joint stands, from the operator or the journal."""
        joint = self.rig.joints[jid]
        if self.options.turntable_deg is not None:
            steps = joint_steps.angle_to_steps(joint, float(self.options.turntable_deg))
            self.options.turntable_deg = None
            self._emit("turntable_set", joint=jid, steps=steps, by="operator")
            return steps
        st = self._state
        if st.moving is not None:
            before = st.moving.get("from") or {}
            after = st.moving["to"]
            crossing = {t.get(jid) for t in st.moving.get("targets", [after])} | {before.get(jid)}
            if st.board_fault_while_moving and len(crossing - {None}) > 1:
                raise SessionFault("turntable_unknown",
                                   f"the board stopped while {jid} ({joint.name}) moved from {before.get(jid)} to "
                                   f"{after[jid]} steps; it has no home switch")
            if not st.moving.get("sent") and len(crossing - {None}) > 1:
                # The host died while sending the move's lines (the approach's overshoot,
                # then the target): the board ran the lines it had, and the reset on
                # reconnect took its count.
                raise SessionFault("turntable_unknown",
                                   f"the runner stopped while sending the move of {jid} ({joint.name}) from "
                                   f"{before.get(jid)} to {after[jid]} steps; it has no home switch")
            # The host went away (killed, crashed) after the board had the whole move: it ended.
            return int(after[jid])
        if st.pose is not None and jid in st.pose:
            return int(st.pose[jid])
        raise SessionFault("turntable_unknown", f"the journal does not say where {jid} ({joint.name}) stands")

    # ------------------------------------------------------------------ the captures
    def _capture_loop(self) -> None:
        since_check = 0
        while True:
            self._collect(block=False)
            self._check_control()
            shot = self._next_shot(include_end=False)
            if shot is None:
                if self._outstanding:
                    self._collect(block=True)
                    continue
                return
            while len(self._outstanding) >= self.buffer_frames:
                # Moves are still to come, and they move the rig's clock: no dwell here
                # (on a simulator whose idle clock is stopped, a dwell while its camera
                # renders would add rig time the real rig would not spend).
                self._collect(block=True, dwell=False)
            self._check_disk()
            self._take(shot)
            if shot.kind == "capture":
                since_check += 1
                if self.options.step_check_every and since_check >= self.options.step_check_every:
                    self._drain_frames()
                    self._step_check()
                    since_check = 0

    def _finish(self) -> None:
        self._drain_frames()
        if self._next_shot(include_end=False) is not None:
            raise SessionFault("frame_missing", "frames are still missing at the end of the session")
        if any(s.kind == "capture" and s.key not in self._state.stored for s in self.shots):
            return self._capture_loop()
        self._step_check()
        while (shot := self._next_shot(include_end=True)) is not None:
            self._check_control()
            self._check_disk()
            self._take(shot)
            self._drain_frames()
        self._light(False)

    def _next_shot(self, *, include_end: bool) -> Shot | None:
        waiting = {p.shot.key for p in self._outstanding}
        for shot in self.shots:
            if shot.key in self._state.stored or shot.key in waiting:
                continue
            if shot.key.startswith("dark:end:") and not include_end:
                return None
            return shot
        return None

    def _take(self, shot: Shot) -> None:
        if self._state.maybe_fired or self._state.frames_owed > len(self._outstanding):
            # A shutter may have fired that this run never heard (a fault mid-M240): its
            # frame would come after the waiting shots' and before this one's.
            self._drain_frames()
            self._await_leftovers()
        self._light(shot.light)
        self._move_to(shot)
        attempt = self._state.attempts.get(shot.key, 0) + 1
        for line in self._settle_lines:
            self._send(line)
        # Said before the shutter can fire: a run killed after this record and before
        # `shutter` may have left one frame more in the camera than the journal shows.
        before = self._fw_shutters
        self._emit("shoot", capture=shot.capture, shot=shot.key, attempt=attempt, shutter_count_before=before)
        reply = self._send_lines(self._shutter_lines)
        count = reply.value("echo:Shutter:")
        if count is None or not count.strip().isdigit():
            raise SessionFault("firmware_error", f"{shot.key}: the firmware did not report a shutter for "
                                                 f"{self._shutter_lines!r} (lines: {reply.lines[-3:]})")
        count = int(count)
        in_flight = len(self._outstanding)
        if not in_flight:
            self._chain = []
        self._chain.append((shot.key, in_flight))
        # The firmware counts every IR frame it sends: more than one since the last count
        # means shutters this runner did not ask for, whose frames are in the queue too.
        fired = count - before if before is not None and count > before else 1
        self._fw_shutters = count
        now = time.time()
        self._outstanding.append(_Pending(shot, attempt, now))
        self._emit("shutter", capture=shot.capture, shot=shot.key, attempt=attempt, shutter_count=count,
                   in_flight=in_flight, **({"fired": fired} if fired != 1 else {}))
        if fired != 1:
            # Which of the frames now coming is whose cannot be told: none is matched.
            self._retake_waiting()
        self._shots_this_run += 1
        if shot.kind == "capture":
            self._captures_this_run += 1

    def _move_to(self, shot: Shot) -> None:
        pose = self._state.pose
        if pose != shot.steps:  # already there (a dark after a dark): only the counts are checked
            previous = pose if pose is not None else shot.steps
            lines = approach_moves(self.rig, previous, shot.steps, where=shot.key)
            targets = [self._targets_of(line) for line in lines]
            self._emit("move", capture=shot.capture, shot=shot.key, to=shot.steps, targets=targets,
                       **{"from": pose})
            for line in lines:
                self._send(line)
            # Every line of the move is on the board: if the host dies now, the board
            # ends the move on its own (before this record, where it stops is unknown).
            self._emit("move_sent", capture=shot.capture, shot=shot.key)
            self._send("M400")
        counts = self._counts()
        if counts != shot.steps:
            wrong = [f"{j} {counts.get(j)} (plan {shot.steps[j]})" for j in shot.steps if counts.get(j) != shot.steps[j]]
            raise SessionFault("stall", f"{shot.key}: step counts after the move differ from the plan: "
                                        + ", ".join(wrong))
        self._emit("at_pose", capture=shot.capture, shot=shot.key, counts=counts)

    def _targets_of(self, g1: str) -> dict[str, int]:
        return g1_steps(self.rig, g1, {})  # as the firmware rounds them (the link's one rule)

    def _light(self, on: bool) -> None:
        if getattr(self, "_light_on", None) is on:
            return
        self._send("M355 S1" if on else "M355 S0")
        self._light_on = on
        self._emit("light", on=on)

    def _check_disk(self) -> None:
        """Before each shot: a write that found the disk full pauses the run here, and so
        does too little room for the frames in flight and this shot's (whatever the
        margin asked for: a frame that cannot be written is lost)."""
        if self._disk_full is None and not self._reserve.ensure():
            self._disk_full = f"{self.dataset.root}: no room on the disk for the journal's reserve"
        if self._disk_full is not None:
            message, self._disk_full = self._disk_full, None
            raise SessionFault("disk_full", message)
        frame = max(self._largest_frame, 1 << 20)
        need = self.options.min_free_bytes
        if need is None:
            need = self.buffer_frames * frame * 2 + (256 << 20)
        need = max(need, (len(self._outstanding) + 1) * frame)
        for folder in dict.fromkeys((self.dataset.root, Path(self.frames.folder))):
            free = shutil.disk_usage(folder).free
            if free < need:
                raise SessionFault("disk_full", f"{folder}: {free / 2**20:.1f} MiB free, the session keeps "
                                                f"{need / 2**20:.1f} MiB free for the camera's frames")

    def _camera_disk_full(self) -> str | None:
        """Why frames went missing, if the camera's folder (or the dataset's) has no room for one."""
        frame = max(self._largest_frame, 1 << 20)
        for folder in dict.fromkeys((Path(self.frames.folder), self.dataset.root)):
            try:
                free = shutil.disk_usage(folder).free
            except OSError:
                continue
            if free < frame:
                return (f"{folder}: {free / 2**20:.1f} MiB free, less than one frame ({frame / 2**20:.1f} MiB): "
                        "the camera's frames cannot be written")
        return None

    # ------------------------------------------------------------------ lost-step check
    def _step_check(self) -> None:
        """Drives each switched joint onto its home switch with soft limits off and reads
        the count where the firmware stopped (its end-stop hit): with no lost steps that
        is the switch's count. Then homes that joint again."""
        hits, wrong = {}, []
        self._send("M211 S0")
        try:
            for jid, joint in self.rig.joints.items():
                es = joint.endstop
                if es is None:
                    continue
                spd = joint.steps_per_degree
                if es.home == "min":
                    expected = int(Fraction(str(es.min_deg)) * spd // 1)
                    beyond = expected - int(spd * 2)
                else:
                    expected = -int(-Fraction(str(es.max_deg)) * spd // 1)
                    beyond = expected + int(spd * 2)
                counts_before = self._counts()
                target = dict(counts_before)
                target[jid] = beyond
                self._emit("move", shot=None, to=target, targets=[target], purpose="step_check", **{"from": counts_before})
                self._endstop_seen = []
                self._send("G1 " + " ".join(
                    f"{j.gcode_axis}{degrees_for_steps(target[k], j.steps_per_degree, where='step check')}"
                    for k, j in self.rig.joints.items()), allow_stopped=True)
                reply = self._send("M400", allow_stopped=True)
                counts = self._counts()
                reply.lines.extend(self._endstop_seen)
                hit = counts[jid]
                hits[jid] = {"expected": expected, "hit": hit}
                if not any(f"Endstop hit: {joint.gcode_axis}" in ln for ln in reply.lines):
                    wrong.append(f"{jid} ran {abs(beyond - expected)} steps past its switch without a hit")
                elif abs(hit - expected) > 2:
                    wrong.append(f"{jid} met its switch at count {hit}, {hit - expected:+d} steps from where it is ({expected})")
                self._send("M999 S1", allow_stopped=True)
                self._send(f"G28 {joint.gcode_axis}", homing=True)
                self._state.pose = None
                self._emit("at_pose", shot=None, counts=self._counts(), purpose="step_check")
        finally:
            self._send("M211 S1", allow_stopped=True)
        self._emit("step_check", ok=not wrong, hits=hits)
        self._state.pose = self._counts()
        if wrong:
            suspect = self._shots_since_reference()
            self._emit("invalidated", shots=suspect, reason="lost steps")
            raise SessionFault("stall", "lost steps: " + "; ".join(wrong) + f" ({len(suspect)} shots to retake)")

    def _shots_since_reference(self) -> list[str]:
        """Stored shots whose shutter fired after the last homing or passing step check."""
        last_ref = 0
        for r in self._records:
            if r.get("type") == "homed" or (r.get("type") == "step_check" and r.get("ok")):
                last_ref = r["seq"]
        out = []
        for r in self._records:
            if r.get("type") == "shutter" and r["seq"] > last_ref and r["shot"] in self._state.stored:
                if r["shot"] not in out:
                    out.append(r["shot"])
        return out

    # ------------------------------------------------------------------ frames
    def _start_ingest(self) -> None:
        source = self.frames
        if Path(source.folder).resolve() == self.dataset.incoming.resolve():
            # Left in the dataset's own folder by an earlier run (a crash before they
            # were matched): they belong to no shot we can prove, so they are kept aside.
            for path in sorted(p for p in self.dataset.incoming.iterdir() if p.is_file() and not p.name.startswith(".")):
                self._set_aside(path, "leftover")
        starts = [r["time"] for r in self._records if r.get("type") == "start"]
        source.start(newer_than=starts[0] if len(starts) > 1 else None)
        if len(starts) > 1:
            self._unjournaled_frames()
        self._ingest_stop.clear()
        self._ingest = threading.Thread(target=self._ingest_loop, name="btfrig-frames", daemon=True)
        self._ingest.start()
        self._await_leftovers()

    def _await_leftovers(self) -> None:
        """Settles the camera ledger before a new shot can be matched.

        The journal's ledger (`SessionState.frames_owed`, `maybe_fired`) counts, over
        every run so far, the frames the camera may still deliver for shutters this run
        did not fire: the frames a killed or crashed run left in flight (its buffer, its
        card writes), and one more if a run died between deciding to shoot and hearing
        the shutter. Frames arrive in the order they were shot, so each file that comes
        now is one of those: it is set aside (quarantined, never stored) and its shot is
        retaken. The wait ends when every owed frame has come and, if one more may have
        fired, when the camera has been quiet for a frame timeout; a frame still owed
        then never comes (the camera ignored its trigger), which `camera_quiet` records.
        Only then does this run shoot, so no late frame is ever taken for a new shot's.
        """
        owed = self._state.frames_owed - len(self._outstanding)
        if self._outstanding or (owed <= 0 and not self._state.maybe_fired):
            return
        quiet_s = self.options.frame_timeout_s
        quiet_until = max(time.monotonic(), self._last_arrival) + quiet_s
        while self._state.frames_owed > 0 or self._state.maybe_fired:
            if time.monotonic() >= quiet_until:
                self._emit("camera_quiet", owed=self._state.frames_owed, maybe_fired=self._state.maybe_fired,
                           quiet_s=quiet_s)
                break
            with self._lock:
                if self._abort:
                    raise SessionAborted("aborted by the operator")
            try:
                item = self._arrivals.get(timeout=0.05)
            except queue.Empty:
                self._ping_while_waiting()  # (no link yet at a run's start: nothing to ping)
                continue
            if isinstance(item, FrameCheck):
                self._last_arrival = time.monotonic()
                self._reject(item, "leftover", None)
                quiet_until = time.monotonic() + quiet_s

    def _unjournaled_frames(self) -> None:
        """A run killed between moving a file into the dataset and journalling it leaves
        a file the journal does not name: a frame it had taken out of the camera's folder.
        It pays off the ledger like any leftover and is set aside (its shot is retaken)."""
        named = {r["file"] for r in self._records if r.get("file")}
        for folder in (self.dataset.raw, self.dataset.darks, self.dataset.rejected):
            for path in sorted(p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")):
                rel = str(path.relative_to(self.dataset.root))
                if rel in named:
                    continue
                if folder is self.dataset.rejected:
                    # set aside but not journalled: count it only if it was a shot's frame
                    if path.name.split("-", 1)[0] in ("leftover", "corrupt", "unjournaled"):
                        self._emit("frame_rejected", file=rel, reason="unjournaled", camera_file=None)
                    continue
                dest = self.dataset.reject(path, "unjournaled")
                self._emit("frame_rejected", file=str(dest.relative_to(self.dataset.root)), reason="unjournaled",
                           camera_file=None, was=rel)

    def _set_aside(self, path: Path, reason: str) -> None:
        dest = self.dataset.reject(path, reason)
        self._emit("frame_rejected", file=str(dest.relative_to(self.dataset.root)), reason=reason,
                   camera_file=path.name)

    def _ingest_loop(self) -> None:
        while not self._ingest_stop.is_set():
            try:
                paths = self.frames.poll()
                for p in paths:
                    self._arrivals.put(check_frame(p))
            except BaseException as exc:  # handed to the engine thread, which names it
                self._arrivals.put(exc)
            self._ingest_stop.wait(0.02)

    def _collect(self, *, block: bool, dwell: bool = True) -> None:
        """Matches arrived frames; with block, waits for at least one (or a missing-frame timeout)."""
        t0 = time.perf_counter()
        while True:
            try:
                item = self._arrivals.get(timeout=0.05) if block else self._arrivals.get_nowait()
            except queue.Empty:
                if not block:
                    return
                self._check_missing()
                self._ping_while_waiting(dwell=dwell)
                with self._lock:
                    if self._abort:
                        raise SessionAborted("aborted by the operator")
                if not self._outstanding:
                    break
                continue
            self._match(item)
            if block:
                break
        self.timing["frame_wait_s"] += time.perf_counter() - t0
        while True:  # and whatever else is already there
            try:
                self._match(self._arrivals.get_nowait())
            except queue.Empty:
                return

    def _ping_while_waiting(self, *, dwell: bool = True) -> None:
        """Waiting long for the camera, the runner checks now and then that the board is
        still there, so a lost board is found while waiting, not after. With nothing left
        to move (the last frames, frames owed from before a resume) the check is a short
        dwell: on the rig it costs nothing (the host waits anyway), and a simulator whose
        idle clock is stopped (`--speed 0`) lets the camera's card write run on, so the
        last shot's frame still arrives (with M105, which takes no rig time, it never
        did). Otherwise it is M105, which takes no rig time."""
        now = time.monotonic()
        if self._link is None or now - max(self._last_arrival, self._last_ping) < 1.0:
            return
        self._last_ping = now
        self._send(f"G4 P{WAIT_DWELL_MS}" if dwell else "M105")

    def _match(self, item: FrameCheck | BaseException) -> None:
        if isinstance(item, SourceFault):
            return self._source_fault(item)
        if isinstance(item, BaseException):
            raise SessionFault("frame_corrupt", f"reading the camera's folder {self.frames.folder} failed: {item}")
        check = item
        self._last_arrival = time.monotonic()
        hw = self._state.capture_high_water
        if check.capture_ts is not None and hw is not None and check.capture_ts <= hw:
            self._reject(check, "stale", None)
            if self._outstanding:
                # Older than a frame already seen, while shots wait: a stale file, or the
                # camera's clock went back. Either way no waiting shot can be matched
                # for sure: follow the camera's clock and retake them all.
                self._emit("camera_clock", capture_ts=check.capture_ts, previous_ts=hw)
                self._retake_waiting(arrived=1)
            return
        if not self._outstanding:
            return self._reject(check, "unexpected", None)
        pending = self._outstanding.popleft()
        shot = pending.shot
        if not check.decodes:
            dest = self._reject(check, "corrupt", shot, emit=False)
            self._emit("frame_corrupt", capture=shot.capture, shot=shot.key, attempt=pending.attempt,
                       file=str(dest.relative_to(self.dataset.root)), error=check.error, sha256=check.sha256,
                       capture_ts=check.capture_ts)
            if self._state.attempts.get(shot.key, 0) > self.options.frame_retries:
                raise SessionFault("frame_corrupt", f"{shot.key}: {self._state.attempts[shot.key]} frames in a row "
                                                    f"do not decode ({check.error})")
            return
        try:
            dest = self.dataset.store(check.path, shot.store_as)
        except OSError as exc:
            if not is_disk_full(exc):
                raise
            # Left in the camera's folder; the shot is retaken once there is room.
            self._emit("frame_missing", capture=shot.capture, shot=shot.key, attempt=pending.attempt,
                       reason=f"not stored: {exc.strerror}", file=check.path.name)
            raise SessionFault("disk_full", f"{shot.key}: storing {check.path.name} in {self.dataset.root} "
                                            f"failed: {exc.strerror}") from None
        self.frames.forget(check.path)
        self._largest_frame = max(self._largest_frame, check.size)
        self._last_frame = dest.name
        self._emit("frame_stored", capture=shot.capture, shot=shot.key, attempt=pending.attempt,
                   file=str(dest.relative_to(self.dataset.root)), sha256=check.sha256, bytes=check.size,
                   camera_file=check.path.name, capture_time=check.capture_time, capture_ts=check.capture_ts,
                   width=check.width, height=check.height, wait_s=round(time.time() - pending.fired, 3))

    def _source_fault(self, fault: SourceFault) -> None:
        """The frame source's fault (btfrig.session.faults.SourceFault) pauses the run;
        stored frames it names (taken with changed settings) are retaken."""
        names = set(fault.camera_files)
        shots = [r["shot"] for r in self._records if r.get("type") == "frame_stored"
                 and r.get("camera_file") in names and r.get("shot") in self._state.stored]
        if shots:
            self._emit("invalidated", shots=shots, reason=fault.code, camera_files=sorted(names))
        elif names:
            # The frames it names were set aside (leftovers of an earlier run): none is kept.
            self._emit("camera_note", code=fault.code, message=str(fault), camera_files=sorted(names))
            return
        raise SessionFault(fault.code, str(fault))

    def _reject(self, check: FrameCheck, reason: str, shot: Shot | None, *, emit: bool = True) -> Path:
        dest = self.dataset.reject(check.path, reason)
        self.frames.forget(check.path)
        if emit:
            self._emit("frame_rejected", capture=shot.capture if shot else None, shot=shot.key if shot else None,
                       file=str(dest.relative_to(self.dataset.root)), reason=reason, camera_file=check.path.name,
                       capture_ts=check.capture_ts, sha256=check.sha256)
        return dest

    def _check_missing(self) -> None:
        if not self._outstanding:
            return
        oldest = self._outstanding[0]
        started = max(oldest.fired, time.time() - (time.monotonic() - self._last_arrival)) if self._last_arrival else oldest.fired
        if time.time() - started < self.options.frame_timeout_s:
            return
        self._retake_waiting(missing=True)

    def _retake_waiting(self, *, arrived: int = 0, missing: bool = False) -> None:
        """The camera missed a shutter, stopped, or its clock jumped. Files still arriving
        could belong to any of the waiting shots: none is matched; all are retaken. As
        many files as shots were waiting are set aside as they come (`arrived` came
        already), or until none has come for a frame timeout (`quiet_s` at the least)."""
        waiting = list(self._outstanding)
        self._outstanding.clear()
        quiet = max(self.options.quiet_s, self.options.frame_timeout_s)
        quiet_until = time.monotonic() + quiet
        while time.monotonic() < quiet_until and arrived < len(waiting):
            try:
                item = self._arrivals.get(timeout=0.05)
            except queue.Empty:
                continue
            if isinstance(item, BaseException):
                continue
            self._reject(item, "ambiguous", None)
            arrived += 1
            quiet_until = time.monotonic() + quiet
        full = self._camera_disk_full()
        worst = None
        for p in waiting:
            self._emit("frame_missing", capture=p.shot.capture, shot=p.shot.key, attempt=p.attempt,
                       timeout_s=self.options.frame_timeout_s, first=p is waiting[0])
            if self._state.attempts.get(p.shot.key, 0) > self.options.frame_retries:
                worst = p
        if full is not None and waiting:
            raise SessionFault("disk_full", f"no frame for {waiting[0].shot.key}: {full}")
        if missing and arrived < len(waiting):  # some never came (all late ones: a slow camera, no skip)
            self._count_frames_against_shutters(len(waiting) - arrived)
        if worst is not None:
            raise SessionFault("frame_missing", f"{worst.shot.key}: no frame from the camera within "
                                                f"{self.options.frame_timeout_s:g} s, {worst.attempt} shots in a row"
                                                + self._camera_says())

    def _camera_says(self) -> str:
        """What the frame source says about a frame that did not come, where it can ask
        the camera (btfrig.camera.tether: card full, battery, no answer, remote mode)."""
        why = getattr(self.frames, "why_missing", None)
        return f": {why()}" if why else ""

    def _count_frames_against_shutters(self, never_came: int) -> None:
        """Fewer frames came than shutters fired since no frame was last owed: the camera
        ignored a trigger (its buffer was full, or it missed the IR frame). Frames are
        matched by order, so each frame stored for those shots may be a later shot's:
        they are set aside and retaken, and the run pauses with the cause."""
        keys = [key for key, _ in self._chain]
        suspect = [key for key in keys if key in self._state.stored]
        if not suspect:
            return  # only the waiting shots had no frame: nothing stored is in doubt
        most = max(n for _, n in self._chain) + 1
        for key in suspect:
            stored = self._state.stored[key]
            path = self.dataset.root / stored["file"]
            if path.exists():
                dest = self.dataset.reject(path, "suspect")
                self._emit("frame_rejected", capture=stored.get("capture"), shot=key, reason="suspect",
                           file=str(dest.relative_to(self.dataset.root)), was=stored["file"],
                           sha256=stored.get("sha256"))
        self._emit("invalidated", shots=suspect, reason="camera_skipped")
        self._chain = []
        raise SessionFault("camera_skipped", f"the camera gave {len(keys) - never_came} frames for {len(keys)} "
                                             f"shutters ({keys[0]} to {keys[-1]}, up to {most} frames in flight; "
                                             f"the rig file's camera.buffer_frames is {self.buffer_frames}): it "
                                             f"ignored a trigger; {len(suspect)} stored frames may be other shots' "
                                             "and are set aside to be retaken" + self._camera_says())

    def _drain_frames(self, *, fault_pending: bool = False) -> None:
        """Waits until every fired shot has its frame (or is found missing)."""
        while self._outstanding:
            try:
                self._collect(block=True)
            except SessionFault:
                if not fault_pending:
                    raise
                return

    # ------------------------------------------------------------------ the link
    def _send(self, line: str, *, homing: bool = False, allow_stopped: bool = False) -> Reply:
        # (A line the wire garbled into an unknown command is sent again by the link.)
        reply = self._send_once(line, homing=homing, allow_stopped=allow_stopped)
        return self._check_reply(line, reply, allow_stopped=allow_stopped)

    def _send_once(self, line: str, *, homing: bool = False, allow_stopped: bool = False) -> Reply:
        if self._link is None:
            raise SessionFault("board_lost", f"no link to the board while sending {line!r}")
        t0 = time.perf_counter()
        resets = getattr(self._link, "resets", 0)
        try:
            reply = self._link.send(line, timeout_s=self.options.command_timeout_s)
        except BoardReset as exc:
            self._close_link()
            raise SessionFault("board_reset", str(exc)) from None
        except LineNoise as exc:
            self._close_link()
            raise SessionFault("line_noise", str(exc)) from None
        except LinkError as exc:
            text = str(exc)
            self._close_link()
            if "reset" in text:
                raise SessionFault("board_reset", f"{text}") from None
            raise SessionFault("board_lost", text) from None
        finally:
            self.timing["link_s"] += time.perf_counter() - t0
        if getattr(self._link, "resets", 0) != resets:
            # The link renumbered after a reset (or reopened a lost port) on its own: the
            # board has lost its position and homing, whatever this command's reply says.
            self._close_link()
            raise SessionFault("board_reset", f"the board reset (or its port was reopened) around {line!r}")
        return reply

    def _check_reply(self, line: str, reply: Reply, *, allow_stopped: bool) -> Reply:
        lines_seen = list(reply.errors)
        report, self._endstop_report = self._endstop_report, None
        if report:
            lines_seen.insert(0, report)
        for err in lines_seen:
            if "Endstop hit" in err:
                if allow_stopped:
                    self._endstop_seen.append(err)
                    continue
                raise SessionFault("endstop_hit", f"{err.removeprefix('Error:')} during {line!r} (line {reply.line_number})")
            if "Homing failed" in err:
                raise SessionFault("homing_failed", f"{err.removeprefix('Error:')} ({line!r})")
            if "Printer stopped" in err and allow_stopped:
                continue
            if "Z has no endstop, not homed" in err:
                continue
            raise SessionFault("firmware_error", f"the firmware refused {line!r} (line {reply.line_number}): {err}")
        return reply

    def _on_link_line(self, kind: str, line: str) -> None:
        if kind == "endstop":
            self._endstop_report = line

    def _send_lines(self, lines: list[str]) -> Reply:
        """Sends lines; returns the reply of the one that reported the shutter (else the last)."""
        found = None
        for line in lines:
            reply = self._send(line)
            if reply.value("echo:Shutter:") is not None:
                found = reply
        return found or reply

    def _counts(self) -> dict[str, int]:
        # A Count line that does not parse or lacks a joint's axis (a reply the line
        # before's, or one the host misread) is asked for again, never taken half.
        problem = ""
        for _ in range(3):
            reply = self._send("M114", allow_stopped=True)
            lines = [ln for ln in reply.lines if "Count" in ln]
            if not lines:
                problem = f"M114 gave no Count line: {reply.lines}"
                continue
            try:
                return joint_counts(lines[0], self._letters)
            except LinkError as exc:
                problem = str(exc)
        raise SessionFault("firmware_error", f"{problem} (asked 3 times)")

    def _close_link(self) -> None:
        if self._link is not None:
            try:
                self._link.close()
            finally:
                self._link = None
                self._light_on = None

    # ------------------------------------------------------------------ events and shutdown
    def _emit(self, kind: str, capture: int | None = None, **details: object) -> dict:
        with self._lock:
            # The recorder writes it (fsynced) and applies it to the replay's state first.
            # The first record that finds the disk full goes into the reserve's room, with
            # the fault's after it: the run pauses before its next shot.
            event = self._recorder.record(kind, capture, **details)
            self._disk_full = self._disk_full or self._recorder.take_disk_full()
        self.bus.publish(event)
        if kind == "frame_stored" and self._processing is not None:
            self._processing.stored()
        if kind in ("frame_stored", "paused", "stop", "invalidated"):
            self._write_manifest(force=kind != "frame_stored")
        return event

    def _write_manifest(self, *, force: bool) -> None:
        # The manifest is derived from the whole journal, so each rewrite costs in
        # proportion to the session (about 15 ms of CPU and 40 ms of wall at 121
        # captures, measured 2026-12-20; four times that at 484). While
        # running, rewrites are spaced to at least MANIFEST_COST_SHARE⁻¹ times the
        # last one's cost as well as manifest_every_s: at a fixed 2 s interval the
        # rewrites took a large share of the runner's CPU on a long session (estimated).
        now = time.monotonic()
        if not force and now < self._manifest_at:
            return
        try:
            write_manifest(self.dataset, self.rig, self.plan, self._records)
        except OSError as exc:  # derived from the journal: `btfrig session status` rebuilds it
            if not is_disk_full(exc):
                raise
            self._disk_full = self._disk_full or f"{self.dataset.manifest_path}: {exc.strerror}"
            self._manifest_at = now + self.options.manifest_every_s
            return
        done = time.monotonic()
        self._manifest_at = done + max(self.options.manifest_every_s, (done - now) / MANIFEST_COST_SHARE)

    def _set_state(self, new: str) -> None:
        check_move(self._run_state, new)
        self._run_state = new
        self._wake.notify_all()

    def _dataset_id(self) -> str:
        for r in self._records:
            if r.get("type") == "start" and r.get("dataset_id"):
                return r["dataset_id"]
        return str(uuid.uuid4())

    def _shutdown(self, exit_status: str, reason: str | None) -> None:
        self._ingest_stop.set()
        if self._ingest is not None:
            self._ingest.join(timeout=5)
        if self._link is not None and exit_status != "complete":
            try:
                self._link.send("M355 S0", timeout_s=5)  # the light off, whatever happened
            except Exception:
                pass
        self._close_link()
        self.frames.close()
        try:
            if self._processing is not None:
                # What is stored gets processed before the run says it stopped.
                self._processing.finish()
            self._end_reason = reason
            self._emit("stop", exit_status=exit_status, reason=reason,
                       captures_stored=self.status()["captures_stored"], shots_this_run=self._shots_this_run,
                       timing={k: round(v, 4) for k, v in self.timing.items()})
        except JournalError as exc:  # no room even for `stop`: the journal ends at its last whole record
            exit_status, self._end_reason = "failed", str(exc)
        finally:
            # The final state shows only once the journal and the manifest say so.
            with self._lock:
                self._set_state(exit_status if exit_status in ENDED else "failed")
            self._recorder.close()
