"""`btfrig sim serve`: a simulated rig on a pty, with the camera on a watched folder.

Starts the firmware in simavr (`--firmware ELF`) or the Python twin (`--twin`), prints
`serial: PATH` as the first line of output, then one JSON line per rig event. With a
camera directory, every shutter event becomes a RAW file written there by the synthetic
camera, posed from the motors' physical positions at that moment, as a tethered camera
drops files into a folder the host watches.
"""

from __future__ import annotations

import json
import queue
import signal
import sys
import threading
from fractions import Fraction
from pathlib import Path
from typing import TextIO

from btfrig.errors import BtfrigError
from btfrig.rig import Rig, load_rig

from .rigmodel import RigModel, rig_model


def joint_degrees(model: RigModel, steps: dict[str, int]) -> dict[str, float]:
    """Physical motor steps (by G-code letter) to joint degrees (by joint id)."""
    return {a.joint: float(Fraction(steps[a.letter]) / a.steps_per_degree) for a in model.axes}


class CameraWorker:
    """Renders captures off the event thread: a frame takes longer than a shutter event."""

    def __init__(self, rig: Rig, model: RigModel, out_dir: Path, out: TextIO, lock: threading.Lock, *,
                 downscale: int = 4) -> None:
        from btfrig_sim.camera import SyntheticCamera  # heavy: only when a camera is asked for

        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:  # say which folder, not a traceback
            raise BtfrigError(f"camera folder {out_dir}: cannot create it: {exc.strerror or exc}") from None
        self.camera = SyntheticCamera(rig, out_dir, seed=0, downscale=downscale)
        self.model = model
        self.light_on = False
        self._jobs: queue.Queue[dict | None] = queue.Queue()
        self._out = out
        self._lock = lock
        self.written: list[Path] = []
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()

    def on_event(self, ev: dict) -> None:
        if ev["ev"] == "light":
            self.light_on = bool(ev["on"])
        elif ev["ev"] == "shutter":
            self._jobs.put({"joint_deg": joint_degrees(self.model, ev["steps"]), "light_on": self.light_on,
                            "sim_time_s": float(ev["t"])})

    def _run(self) -> None:
        while (job := self._jobs.get()) is not None:
            try:
                path = self.camera.capture(job["joint_deg"], job["light_on"], job["sim_time_s"])
            except BtfrigError as exc:
                # A frame that could not be written (full disk, folder removed) is an event
                # the host can see at once, as a real camera's card error would be; the
                # worker stays up for the next shutter.
                record = {"ev": "camera_error", "t": job["sim_time_s"], "error": str(exc)}
            else:
                self.written.append(path)
                record = {"ev": "capture", "t": job["sim_time_s"], "path": str(path)}
            with self._lock:
                print(json.dumps(record), file=self._out, flush=True)

    def close(self) -> None:
        self._jobs.put(None)
        self._thread.join()


def serve(*, firmware: Path | None, rig_path: Path | None, camera_dir: Path | None, realtime: bool = False,
          camera_downscale: int = 4,
          speed: float = 1.0, out: TextIO = sys.stdout, stop: threading.Event | None = None) -> int:
    rig = load_rig(rig_path)
    model = rig_model(rig)
    lock = threading.Lock()
    camera = CameraWorker(rig, model, camera_dir, out, lock, downscale=camera_downscale) if camera_dir else None
    stop = stop or threading.Event()

    # Events from the boot come before the serial line is known; they wait for it,
    # because `serial: PATH` must be the first line.
    pending: list[dict] | None = []

    def on_event(ev: dict) -> None:
        if camera:
            camera.on_event(ev)
        with lock:
            if pending is not None:
                pending.append(ev)
            else:
                print(json.dumps(ev), file=out, flush=True)

    if firmware is not None:
        from .simavr import SimavrRig

        sim = SimavrRig(firmware, model, realtime=realtime, on_event=on_event)
    else:
        from .twin.rig import TwinRig

        sim = TwinRig(model, speed=speed, on_event=on_event)
    with lock:
        print(f"serial: {sim.path}", file=out, flush=True)
        for ev in pending:
            print(json.dumps(ev), file=out)
        out.flush()
        pending = None
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    try:
        stop.wait()
    finally:
        sim.stop()
        if camera:
            camera.close()
    return 0
