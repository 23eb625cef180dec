"""Capture sessions: the run engine, its journal, the dataset it writes.

Public API (what `btfrig session` and the daemon use)::

    from btfrig.session import Dataset, RunEngine, SessionOptions, WatchedFolder, open_device

    ds = Dataset.create("DATASET", plan_file="plan.yaml", rig_file="rig.yaml")   # new
    ds = Dataset.open("DATASET")                                                 # resume
    device = open_device(ds, spec)          # spec: device_spec("sim" | PORT, firmware=, frames=)
    engine = RunEngine(ds, connect=device.connect, frames=WatchedFolder(device.frames_dir),
                       device=spec, options=SessionOptions(frame_timeout_s=30))
    unsubscribe = engine.subscribe(callback_or_queue)   # every event, as a plain dict
    engine.start()                                      # its own thread; or engine.run() here
    engine.pause(); engine.resume(turntable_deg=None); engine.abort()   # from any thread
    engine.status()                                     # state, captures stored/total, fault, ETA
    engine.wait()                                       # -> "complete" | "aborted" | "failed"
    device.close()

`RunEngine.state` is one of ready, running, pausing, paused, complete, aborted, failed.
A fault pauses the engine (``status()["fault"]`` says what happened and what to do);
`resume()` continues in the same process, and `btfrig session resume DATASET` (a new
`RunEngine` on `Dataset.open`) continues after the process is gone. Events: see
btfrig.session.events; faults: btfrig.session.faults; the dataset's layout:
btfrig.session.dataset; the manifest: btfrig.session.manifest.
"""

from __future__ import annotations

from .dataset import DATASET_FORMAT, Dataset, DatasetError, SessionState, Shot, plan_shots
from .device import CARD_DIR, DeviceError, PortDevice, SimDevice, device_spec, sim_card_camera
from .engine import STATES, RunEngine, SessionOptions
from .events import EventBus, make_event
from .faults import Fault, SessionFault
from .frames import FrameCheck, FrameSource, GPhoto2Source, WatchedFolder, check_frame
from .journal import Journal, JournalError, read_journal
from .manifest import build_manifest, write_manifest


def open_device(dataset: Dataset, spec: dict, *, sim_args: list[str] | None = None) -> "PortDevice | SimDevice":
    """The device of `spec` (see `device_spec`); a simulator writes frames into dataset/incoming,
    or with a camera (``spec["camera"]``) onto its card, dataset/CARD_DIR."""
    if spec["kind"] == "sim":
        if spec.get("camera"):
            card = dataset.root / CARD_DIR
            spec["camera"] = sim_card_camera(spec, card)
            return SimDevice({**spec, "frames": str(card)}, rig_file=dataset.rig_path, frames_dir=card,
                             extra_args=sim_args)
        return SimDevice(spec, rig_file=dataset.rig_path, frames_dir=dataset.incoming, extra_args=sim_args)
    return PortDevice(spec)


def open_frames(dataset: Dataset, spec: dict, device: "PortDevice | SimDevice") -> FrameSource:
    """Where the session's frames come from: the camera through libgphoto2 when the spec
    names one (btfrig.camera.tether, downloading into dataset/incoming), else the folder."""
    if not spec.get("camera"):
        return WatchedFolder(device.frames_dir)
    from btfrig.camera.connection import open_camera
    from btfrig.camera.tether import TetheredCamera

    return TetheredCamera(open_camera(spec["camera"]), dataset.incoming)


__all__ = [
    "DATASET_FORMAT", "Dataset", "DatasetError", "DeviceError", "EventBus", "Fault", "FrameCheck", "FrameSource",
    "GPhoto2Source", "Journal", "JournalError", "PortDevice", "RunEngine", "STATES", "SessionFault",
    "SessionOptions", "SessionState", "Shot", "SimDevice", "WatchedFolder", "build_manifest", "check_frame",
    "device_spec", "make_event", "open_device", "open_frames", "plan_shots", "read_journal", "write_manifest",
]
