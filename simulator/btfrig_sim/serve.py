"""`btfrig sim serve`: a simulated rig on a pty, with the camera on a watched folder.

Starts the firmware in simavr (`--firmware ELF`) or the Python twin (`--twin`), prints
`serial: PATH` as the first line of output, then one JSON line per rig event. With a
camera directory, every shutter event becomes a RAW file written there by the synthetic
camera, posed from the motors' physical positions at that moment, as a tethered camera
drops files into a folder the host watches.

With `--control`, control commands come on stdin, one per line (docs/simulator.md): the rig's faults
(`reset`, `stall`, `endstop`, `uart`), `status`, `sync`, and `scene ...`, which changes what the
camera renders (the sample, a calibration target, the lens cap). Each gets an `ack` event.
"""

from __future__ import annotations

import json
import queue
import signal
import sys
import threading
import time
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Callable, TextIO

from btfrig.errors import BtfrigError
from btfrig.rig import Rig, load_rig

from .rigmodel import RigModel, rig_model
from .scene import Scene, parse_scene

if TYPE_CHECKING:
    from .simavr import SimavrRig
    from .twin.rig import TwinRig


def joint_degrees(model: RigModel, steps: dict[str, int]) -> dict[str, float]:
    """Physical motor steps (by G-code letter) to joint degrees (by joint id)."""
    return {a.joint: float(Fraction(steps[a.letter]) / a.steps_per_degree) for a in model.axes}


class CameraWorker:
    """The synthetic camera behind the simulated camera body's events.

    The simulator decides the timing (btfrig_sim.camera_body): when the shutter opens and
    closes, which poses the rig passed through meanwhile, when the card has the frame.
    This worker renders each exposure off the event thread (a frame takes longer than an
    event) under its hidden `.part` name, and publishes it when the simulator says the
    card has written it, or as soon as it is rendered if that comes later. Rendering is
    the simulator's own work, which a real camera does not do: given the twin's clock
    hold (`hold_clock_with`), the rig's idle clock stops from the end of an exposure
    until its frame is rendered (and published, if the card had it already). The rig's
    commands still take their simulated time; only wall time spent waiting for the host
    stops counting meanwhile, so a host that waits for a frame behind a slow render, or
    that gets less CPU because the render has it, is not billed for it.
    """

    def __init__(self, rig: Rig, model: RigModel, out_dir: Path, emit: Callable[[dict], None], *,
                 downscale: int = 4, config: dict | None = None, slowdown_s: float = 0.0) -> None:
        from btfrig_sim.camera import SyntheticCamera  # heavy: only when a camera is asked for
        from btfrig_sim.camera_menu import CameraMenu

        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:  # say which folder, not a traceback
            raise BtfrigError(f"camera folder {out_dir}: cannot create it: {exc.strerror or exc}") from None
        self.camera = SyntheticCamera(rig, out_dir, seed=0, downscale=downscale)
        self.menu = CameraMenu(rig, out_dir, overrides=config)
        self.model = model
        self.light_on = False
        self.scene = Scene()
        self._open: dict | None = None          # the exposure under way
        self._jobs: queue.Queue[dict | None] = queue.Queue()
        self._emit = emit
        self._lock = threading.Lock()
        self._rendered: dict[int, tuple[Path, dict]] = {}  # frame -> (path, job), awaiting the card
        self._on_card: dict[int, float] = {}    # frames the card wrote before they were rendered
        self._failed: set[int] = set()
        self.written: list[Path] = []
        self._hold: Callable[[], None] = lambda: None  # hold_clock_with() gives the twin's
        self._release: Callable[[], None] = lambda: None
        self._slowdown_s = slowdown_s
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()

    def hold_clock_with(self, hold: Callable[[], None], release: Callable[[], None]) -> None:
        """The rig's idle clock to stop while a frame is rendered (before the first exposure)."""
        self._hold, self._release = hold, release

    def set_scene(self, scene: Scene) -> None:
        """What the following exposures show (one already open keeps its scene)."""
        self.scene = scene

    def on_event(self, ev: dict) -> None:
        kind = ev["ev"]
        if kind == "light":
            self.light_on = bool(ev["on"])
        elif kind == "exposure":
            if ev["k"] == 0:
                if not self.menu.accepts_trigger(float(ev["t"])):
                    # Remote mode has ended (btfrig_sim.camera_menu): the body took no picture.
                    with self._lock:
                        self._failed.add(int(ev["frame"]))
                    self._open = None
                    self._emit({"ev": "camera_ignored", "t": ev["t"], "frame": ev["frame"], "why": "remote mode ended"})
                    return
                self._open = {"frame": ev["frame"], "sim_time_s": float(ev["t"]), "scene": self.scene, "samples": [],
                              "exif": self.menu.exif()}
            job = self._open
            if job is None or job["frame"] != ev["frame"]:
                return  # opened before this camera was listening
            job["samples"].append((joint_degrees(self.model, ev["steps"]), self.light_on))
            if ev["k"] == ev["of"] - 1:
                job["steps_during"] = dict(ev["steps_during"])
                self._open = None
                self._hold()  # until it is rendered: the rig's idle clock waits for the simulator
                self._jobs.put(job)
        elif kind == "frame_written":
            frame, t = int(ev["frame"]), float(ev["t"])
            with self._lock:
                done = self._rendered.pop(frame, None)
                if done is None and frame not in self._failed:
                    self._on_card[frame] = t
            if done is not None:
                self._publish(done[0], done[1], t)

    def _shoot(self, job: dict) -> Path:
        scene: Scene = job["scene"]
        pose = None
        if scene.kind not in ("sample", "dark") and not scene.holder:
            from btfrig_sim.camera import TargetPose

            p = scene.pose
            pose = TargetPose.tilted(p.get("rx", 0.0), p.get("ry", 0.0), p.get("rz", 0.0),
                                     (p.get("x", 0.0), p.get("y", 0.0), p.get("z", 0.0)))
        self.camera.exif_settings = job.get("exif")
        return self.camera.capture_window(scene.kind, job["samples"], job["sim_time_s"], pose=pose,
                                          holder=scene.holder, steps_during=job["steps_during"], publish=False)

    def _publish(self, path: Path, job: dict, t: float) -> None:
        try:
            self.camera.publish(path)
        except BtfrigError as exc:
            self._emit({"ev": "camera_error", "t": t, "frame": job["frame"], "error": str(exc)})
            return
        self.written.append(path)
        self._emit({"ev": "capture", "t": t, "frame": job["frame"], "path": str(path), "scene": job["scene"].kind,
                    "exposure_t": job["sim_time_s"], "moved": any(job["steps_during"].values())})

    def _run(self) -> None:
        while (job := self._jobs.get()) is not None:
            frame = job["frame"]
            try:
                path = self._shoot(job)
                if self._slowdown_s:
                    time.sleep(self._slowdown_s)  # a slower machine's render (--camera-slowdown)
            except BtfrigError as exc:
                # A frame that could not be written (full disk, folder removed) is an event
                # the host can see at once, as a real camera's card error would be; the
                # worker stays up for the next shutter.
                with self._lock:
                    self._failed.add(frame)
                    self._on_card.pop(frame, None)
                self._emit({"ev": "camera_error", "t": job["sim_time_s"], "frame": frame, "error": str(exc)})
                self._release()
                continue
            with self._lock:
                t = self._on_card.pop(frame, None)
                if t is None:
                    self._rendered[frame] = (path, job)
            if t is not None:
                self._publish(path, job, t)
            self._release()  # rendered (and published if the card had it): the rig's clock goes on

    def close(self) -> None:
        self._jobs.put(None)
        self._thread.join()
        # Frames the card never finished when the simulation stopped are lost, as on a
        # camera switched off mid-write: no temporary file stays behind.
        for path, _ in self._rendered.values():
            self.camera.discard(path)


class SimServer:
    """A simulated rig and its tethered camera, as `btfrig sim serve` runs them.

    Every event (the rig's, the camera's, the replies to control commands) goes to
    `emit`, in order. `control(line)` runs one command of the control language
    (docs/simulator.md): the rig's faults, `status`, `sync`, and `scene ...`.
    """

    def __init__(self, *, firmware: Path | None, rig_path: Path | None, camera_dir: Path | None,
                 realtime: bool = False, speed: float = 1.0, camera_downscale: int = 4,
                 emit: Callable[[dict], None], camera_config: dict | None = None,
                 camera_slowdown_s: float = 0.0) -> None:
        rig = load_rig(rig_path)
        self.model = rig_model(rig)
        self._emit = emit
        # The camera first, as it takes a while to build and the board would run meanwhile.
        self.camera = (CameraWorker(rig, self.model, camera_dir, emit, downscale=camera_downscale, config=camera_config,
                                    slowdown_s=camera_slowdown_s) if camera_dir else None)
        if firmware is not None:
            from .simavr import SimavrRig

            self.sim: SimavrRig | TwinRig = SimavrRig(firmware, self.model, realtime=realtime, on_event=self._on_event)
        else:
            from .twin.rig import TwinRig

            self.sim = TwinRig(self.model, speed=speed, on_event=self._on_event)
        self.path = self.sim.path
        if self.camera and hasattr(self.sim, "hold_clock"):
            # The twin's idle clock waits for the renders; simavr's clock is the simulated
            # MCU's own, which no render of ours advances.
            self.camera.hold_clock_with(self.sim.hold_clock, self.sim.release_clock)

    def _on_event(self, ev: dict) -> None:
        if self.camera:
            self.camera.on_event(ev)
        self._emit(ev)

    def control(self, line: str) -> dict:
        """Runs one control command; returns (and emits) its `ack` event."""
        words = line.split()
        ack: dict = {"ev": "ack", "command": " ".join(words), "ok": True}
        try:
            if not words:
                raise BtfrigError("empty control command")
            if words[0] == "scene":
                scene = parse_scene(words[1:])
                if self.camera is None:
                    raise BtfrigError("scene: no camera (start with --camera DIR)")
                self.camera.set_scene(scene)
                ack["scene"] = scene.describe()
            elif words == ["sync"]:
                # every rig event emitted before this command has been emitted before the ack
                ack["t"] = self.sim.sync()
            elif words[0] == "status":
                ack["status"] = self.sim.status()
            elif words[0] in RIG_CONTROL:
                self.sim.control(" ".join(words))
            else:
                raise BtfrigError(f"unknown control command {words[0]!r} (expected scene, sync, status or "
                                  f"one of {', '.join(RIG_CONTROL)})")
        except (BtfrigError, ValueError, KeyError) as exc:
            ack["ok"] = False
            ack["error"] = " ".join(str(exc).split()).strip("'\"")
        self._emit(ack)
        return ack

    def stop(self) -> None:
        self.sim.stop()
        if self.camera:
            self.camera.close()


# Control commands the rig itself takes (the harness's language; the twin speaks it too).
RIG_CONTROL = ("reset", "stall", "endstop", "uart")


def serve(*, firmware: Path | None, rig_path: Path | None, camera_dir: Path | None, realtime: bool = False,
          camera_downscale: int = 4, speed: float = 1.0, out: TextIO = sys.stdout, camera_config: dict | None = None,
          camera_slowdown_s: float = 0.0,
          control_in: TextIO | None = None, stop: threading.Event | None = None) -> int:
    """`btfrig sim serve`: `serial: PATH` first, then one JSON line per event; control
    commands are read from `control_in` one per line (its end stops nothing)."""
    lock = threading.Lock()
    stop = stop or threading.Event()
    # Events from the boot come before the serial line is known; they wait for it,
    # because `serial: PATH` must be the first line.
    pending: list[dict] | None = []

    def emit(ev: dict) -> None:
        with lock:
            if pending is not None:
                pending.append(ev)
            else:
                print(json.dumps(ev), file=out, flush=True)

    server = SimServer(firmware=firmware, rig_path=rig_path, camera_dir=camera_dir, realtime=realtime,
                       speed=speed, camera_downscale=camera_downscale, emit=emit, camera_config=camera_config,
                       camera_slowdown_s=camera_slowdown_s)
    with lock:
        print(f"serial: {server.path}", file=out, flush=True)
        for ev in pending:
            print(json.dumps(ev), file=out)
        out.flush()
        pending = None
    if control_in is not None:
        def read_control() -> None:
            for line in control_in:
                if line.strip() and not stop.is_set():
                    server.control(line)

        threading.Thread(target=read_control, name="control", daemon=True).start()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    try:
        stop.wait()
    finally:
        server.stop()
    return 0
