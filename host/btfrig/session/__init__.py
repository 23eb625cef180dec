"""Capture sessions: the run engine, its journal, the dataset it writes.

This package's top holds only the session as data (the dataset, its journal, the one
replay of it, the manifest, the faults and events): importing it, or any of those,
never loads the engine, the link or a device, so processing and the daemon's readers
stay off the rig. The engine and the devices are imported by name::

    from btfrig.session import Dataset, WatchedFolder
    from btfrig.session.device import device_spec, open_device, open_frames
    from btfrig.session.engine import RunEngine, SessionOptions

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

`RunEngine.state` is one of ready, running, pausing, paused, complete, suspended, aborted,
failed; the commands allowed in each are the table of btfrig.session.states (a command
it does not allow raises `CommandRefused` and changes nothing).
A fault pauses the engine (``status()["fault"]`` says what happened and what to do);
`resume()` continues in the same process, and `btfrig session resume DATASET` (a new
`RunEngine` on `Dataset.open`) continues after the process is gone. Events: see
btfrig.session.events; faults: btfrig.session.faults; the dataset's layout:
btfrig.session.dataset; what the journal says: btfrig.session.replay; the manifest:
btfrig.session.manifest.
"""

from __future__ import annotations

from .dataset import DATASET_FORMAT, Dataset, DatasetError, Shot, plan_shots
from .events import EventBus, make_event
from .faults import CommandRefused, Fault, SessionFault
from .frames import FrameCheck, FrameSource, GPhoto2Source, WatchedFolder, check_frame
from .journal import Journal, JournalError, read_journal
from .manifest import build_manifest, write_manifest
from .replay import SessionState, Summary, replay, summarize
from .states import STATES

__all__ = [
    "CommandRefused", "DATASET_FORMAT", "Dataset", "DatasetError", "EventBus", "Fault", "FrameCheck", "FrameSource",
    "GPhoto2Source", "Journal", "JournalError", "STATES", "SessionFault", "SessionState", "Shot", "Summary",
    "WatchedFolder", "build_manifest", "check_frame", "make_event", "plan_shots", "read_journal", "replay",
    "summarize", "write_manifest",
]
