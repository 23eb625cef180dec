"""The daemon's one rig and its one session at a time.

`Daemon` owns the device (a serial port, or a simulator it starts and keeps for its
lifetime), the plans it made, the session that runs (a `btfrig.session.RunEngine` in its
own thread) and the event hub every web page and lab script follows. The REST routes are
thin: each one calls a method here, and a `Conflict` or `NotFound` raised here becomes a
409 or a 404.

Between sessions the daemon keeps its own link to the board for the bench calls (status,
home, move, shutter, light); a session gets the board to itself, so the daemon closes its
link before the engine connects and the bench calls get 409 while the session runs.
"""

from __future__ import annotations

import threading
from datetime import datetime, timezone
from pathlib import Path

from btfrig.errors import BtfrigError
from btfrig.rig import Rig, load_rig
from btfrig.session import (Dataset, RunEngine, SessionOptions, WatchedFolder, device_spec, read_journal)
from btfrig.session.device import PortDevice, SimDevice

from .calibrations import Calibrations
from .event_hub import EventHub
from .names import name_problem
from .plans import PlanStore, plan_captures
from .prompts import PromptBoard

RUNNING_STATES = ("ready", "running", "pausing", "paused")


class Conflict(BtfrigError):
    """The call cannot be done now (a session runs, one is already running)."""


class NotFound(BtfrigError):
    """No such plan, session or dataset."""


class BadField(ValueError):
    """A well-formed request whose value the rig cannot take (a 422 naming the field)."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(reason)
        self.field = field


class Daemon:
    def __init__(self, *, rig_path: Path | None, device: str, data_dir: Path, firmware: Path | None = None,
                 frames: Path | None = None, options: SessionOptions | None = None) -> None:
        self.rig: Rig = load_rig(rig_path)
        self.rig_path = Path(self.rig.path)
        self.data_dir = Path(data_dir).resolve()
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.hub = EventHub()
        self.plans = PlanStore(self.data_dir / "plans", self.rig)
        self.prompts = PromptBoard(self.hub)
        self.options = options or SessionOptions()
        self.spec = device_spec(device, firmware=firmware,
                                frames=frames if device != "sim" else self.data_dir / ".incoming")
        self.device_name = "simulator" + (" (firmware in simavr)" if firmware else " (twin)") if device == "sim" else device
        self._device: PortDevice | SimDevice | None = None
        self._lock = threading.RLock()  # guards the link, the engine and the fields below
        self._link = None
        self._engine: RunEngine | None = None
        self._session_id: str | None = None
        self._unsubscribe = None
        self._last_frame: tuple[str, int | None] | None = None
        self._done: set[int] = set()
        self._current: int | None = None
        self._light: bool | None = None
        self._pose: dict | None = None  # last verified counts by joint id, from the session's events
        self.calibrations = Calibrations(data_dir=self.data_dir, rig=self.rig, hub=self.hub, prompts=self.prompts,
                                         take_board=self._lend_board, give_back=lambda: None)

    # ------------------------------------------------------------------ lifetime
    def open(self) -> None:
        self._device = self._new_device()
        self.hub.publish({"type": "daemon_started", "device": self.device_name,
                          "resumable": self.resumable()})

    def close(self) -> None:
        """Pauses a running session cleanly (the journal says so), then lets go of the rig."""
        engine = self._engine
        if engine is not None and engine.state in RUNNING_STATES:
            engine.suspend()
            engine.wait(timeout=120)
        if self.calibrations.running():
            self.calibrations.abort(self.calibrations.running())
            self.calibrations.wait(timeout_s=120)
        with self._lock:
            self._close_link()
        if self._device is not None:
            self._device.close()

    def _new_device(self) -> PortDevice | SimDevice:
        if self.spec["kind"] == "sim":
            # With its control channel, so the page or a test can put a calibration target
            # in front of the simulated camera (`POST /api/sim/scene`).
            return SimDevice(self.spec, rig_file=self.rig_path, frames_dir=Path(self.spec["frames"]), control=True)
        return PortDevice(self.spec)

    def _connect(self):
        """A new link to the board (the engine calls this again after a lost board)."""
        return self._device.connect()

    @property
    def device_open(self) -> bool:
        return self._device is not None

    # ------------------------------------------------------------------ the bench link
    def _close_link(self) -> None:
        if self._link is not None:
            try:
                self._link.close()
            finally:
                self._link = None

    def _bench_link(self):
        """The daemon's own link, opened on first use; 409 while a session owns the board."""
        if self.session_running():
            raise Conflict(f"session {self._session_id} is using the rig: pause or abort it first")
        if self.calibrations.running():
            raise Conflict(f"calibration {self.calibrations.running()} is using the rig: finish or abort it first")
        if self._link is None:
            if self._device is None:
                raise Conflict("the daemon has no device open")
            self._link = self._connect()
        return self._link

    def _bench(self, fn):
        """Runs fn(client) on the daemon's own link through the typed, checked rig client."""
        from btfrig.link.rigclient import RigClient

        with self._lock:
            link = self._bench_link()
            try:
                return fn(RigClient(link, self.rig, timeout_s=300))
            except BtfrigError:
                self._close_link()  # a link that failed is reopened next time, from a clean state
                raise

    def rig_status(self) -> dict:
        joints = [{"id": jid, "steps": None, "degrees": None, "endstop": None} for jid in self.rig.joints]
        if not self.session_running() and self._device is not None:
            try:
                counts, switches = self._bench(lambda rig: (rig.counts(), rig.endstops()))
                connected = True
            except BtfrigError:
                counts, switches, connected = {}, {}, False
        else:
            counts, switches, connected = self._pose or {}, {}, self.session_running()
        for j in joints:
            joint = self.rig.joints[j["id"]]
            steps = counts.get(j["id"])
            j["steps"] = steps
            j["degrees"] = None if steps is None else joint.steps_to_degrees(steps)
            letter = joint.gcode_axis.lower()
            if joint.endstop is not None and switches:
                j["endstop"] = bool(switches.get(f"{letter}_min") or switches.get(f"{letter}_max"))
        return {"device": self.device_name, "connected": connected, "busy_with_session": self.running_session_id(),
                "rig_name": self.rig.name, "joints": joints, "light": self._light}

    def home(self) -> dict:
        counts = self._bench(lambda rig: rig.home())
        self.hub.publish({"type": "rig_homed", "counts": counts})
        return {"ok": True, "detail": f"homed at {counts}"}

    def move(self, *, degrees: dict | None, steps: dict | None) -> dict:
        from btfrig.planning.joint_steps import angle_to_steps

        if not degrees and not steps:
            raise BadField("degrees", "give degrees or steps for at least one joint")
        if degrees and steps and set(degrees) & set(steps):
            both = sorted(set(degrees) & set(steps))[0]
            raise BadField(f"steps.{both}", f"joint {both} is given both in degrees and in steps")
        targets: dict[str, int] = dict(steps or {})
        for jid, deg in (degrees or {}).items():
            targets[jid] = angle_to_steps(self.rig.joints[jid], deg)  # the planner's one rounding rule
        for jid, target in targets.items():
            joint = self.rig.joints[jid]
            travel, deg = joint.travel_deg, joint.steps_to_degrees(target)
            if not (travel.min <= deg <= travel.max):
                unit = "degrees" if degrees and jid in degrees else "steps"
                raise BadField(f"{unit}.{jid}", f"{jid}: {deg:g}° is outside its travel {travel.min:g}..{travel.max:g}°")
        counts = self._bench(lambda rig: rig.move_to_steps(targets))  # checked by M114 afterwards
        self.hub.publish({"type": "rig_moved", "counts": counts})
        return {"ok": True, "detail": f"at {counts}"}

    def shutter(self) -> dict:
        settle_ms = round(self.rig.timing.settle_s * 1000)
        shots = self._bench(lambda rig: rig.shoot(settle_ms))  # checked by the shutter counter
        self.hub.publish({"type": "rig_shutter", "shots": shots})
        return {"shots": shots, "lines": []}

    def light(self, on: bool) -> dict:
        self._bench(lambda rig: rig.light(on))  # checked by the firmware's light report
        self._light = on
        self.hub.publish({"type": "rig_light", "on": on})
        return {"ok": True, "detail": f"light {'on' if on else 'off'}"}

    # ------------------------------------------------------------------ calibrations
    def _lend_board(self):
        """The board for a calibration: (connect, camera folder); 409 while a session runs."""
        with self._lock:
            if self.session_running():
                raise Conflict(f"session {self._session_id} is using the rig: a calibration waits for it to end")
            if self._device is None:
                raise Conflict("the daemon has no device open")
            self._close_link()
            return self._connect, self._device.frames_dir

    def sim_scene(self, scene: str) -> dict:
        """What the simulated camera shows (the simulator's `scene` control command)."""
        from btfrig.session.device import DeviceError

        if not isinstance(self._device, SimDevice):
            raise Conflict(f"the device is {self.device_name}, not a simulator: place the target by hand")
        try:
            ack = self._device.control(f"scene {scene}")
        except DeviceError as exc:
            raise BadField("scene", str(exc)) from None
        self.hub.publish({"type": "sim_scene", "scene": ack.get("scene")})
        return {"ok": True, "detail": f"scene {' '.join(scene.split())}"}

    # ------------------------------------------------------------------ sessions
    def session_running(self) -> bool:
        engine = self._engine
        return engine is not None and engine.state in RUNNING_STATES

    def running_session_id(self) -> str | None:
        return self._session_id if self.session_running() else None

    def datasets(self) -> list[Path]:
        # Only folders whose names every route can carry (names.py): a folder the CLI made
        # under another name is not offered, rather than listed and then 404 everywhere.
        return sorted(p.parent for p in self.data_dir.glob("*/journal.jsonl") if name_problem(p.parent.name) is None)

    def resumable(self) -> list[str]:
        """Unfinished sessions in --data, the most recently written first."""
        out = []
        for root in sorted(self.datasets(), key=lambda r: (r / "journal.jsonl").stat().st_mtime_ns, reverse=True):
            if root.name == self._session_id and self.session_running():
                continue
            records = read_journal(root / "journal.jsonl").records
            stops = [r for r in records if r.get("type") == "stop"]
            if not stops or stops[-1].get("exit_status") != "complete":
                out.append(root.name)
        return out

    def create_session(self, plan_id: str, name: str | None) -> str:
        with self._lock:
            if self.session_running():
                raise Conflict(f"session {self._session_id} is running: one session at a time")
            try:
                plan_path = self.plans.path(plan_id)
                self.plans.load(plan_id)
            except KeyError:
                raise NotFound(f"no plan {plan_id!r}") from None
            name = name or datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S") + "-" + plan_id.split("-")[0]
            root = self.data_dir / name
            if root.exists():
                raise Conflict(f"dataset {name!r} exists already in {self.data_dir}: choose another name")
            Dataset.create(root, plan_file=plan_path, rig_file=self.rig_path)
            self.hub.publish({"type": "session_created", "session": name, "plan": plan_id})
            return name

    def _dataset(self, session_id: str) -> Dataset:
        root = self.data_dir / session_id
        if not (root / "journal.jsonl").exists() and not (root / "plan.yaml").exists():
            raise NotFound(f"no session {session_id!r}")
        return Dataset(root)

    def start(self, session_id: str) -> None:
        """Starts a created session, or resumes an unfinished one found in --data."""
        with self._lock:
            if self.session_running():
                raise Conflict(f"session {self._session_id} is running: one session at a time")
            if self.calibrations.running():
                raise Conflict(f"calibration {self.calibrations.running()} is using the rig: finish or abort it first")
            dataset = self._dataset(session_id)
            if dataset.journal_path.exists():
                dataset = Dataset.open(dataset.root)
                if self._finished(dataset):
                    raise Conflict(f"session {session_id} is complete; nothing to resume")
            self._close_link()
            engine = RunEngine(dataset, connect=self._connect,
                               frames=WatchedFolder(self._device.frames_dir), device=self.spec,
                               options=SessionOptions(**self.options.as_dict()))
            self._engine, self._session_id = engine, session_id
            self._done = {int(k.split(":")[1]) for k in dataset.state().stored if k.startswith("capture:")} \
                if dataset.journal_path.exists() else set()
            self._current, self._last_frame = None, None
            self._unsubscribe = engine.subscribe(self._on_session_event)
            engine.start()
            threading.Thread(target=self._watch, args=(engine, session_id), name="session-watch", daemon=True).start()

    def _watch(self, engine: RunEngine, session_id: str) -> None:
        """After the engine's thread ends (its manifest written, the board let go of), one
        `session_ended` event: a client that waits for it reads a settled dataset."""
        state = engine.wait()
        self.hub.publish({"type": "session_ended", "session": session_id, "state": state,
                          "timing": dict(engine.timing), "captures": len(engine.plan.captures)})

    @staticmethod
    def _finished(dataset: Dataset) -> bool:
        records = dataset.records()
        stops = [r for r in records if r.get("type") == "stop"]
        return bool(stops) and stops[-1].get("exit_status") == "complete"

    def _engine_for(self, session_id: str) -> RunEngine:
        if self._session_id != session_id or self._engine is None:
            self._dataset(session_id)  # 404 when it does not exist at all
            raise Conflict(f"session {session_id} is not running in this daemon: start it first")
        return self._engine

    def pause(self, session_id: str) -> None:
        self._engine_for(session_id).pause("operator")

    def resume(self, session_id: str) -> None:
        with self._lock:
            if self._session_id == session_id and self._engine is not None and self._engine.state in RUNNING_STATES:
                self._engine.resume()
                return
        self.start(session_id)  # a session left by an earlier daemon or a stopped engine

    def abort(self, session_id: str) -> None:
        self._engine_for(session_id).abort()

    def _on_session_event(self, event: dict) -> None:
        capture = event.get("capture")
        kind = event.get("type")
        if kind == "frame_stored" and event.get("shot", "").startswith("capture:"):
            self._done.add(int(capture))
            self._last_frame = (event.get("file") or "", capture)
        elif kind in ("move", "at_pose", "shutter") and capture is not None:
            self._current = int(capture)
        if event.get("counts"):
            self._pose = dict(event["counts"])
        if kind == "light":
            self._light = bool(event.get("on"))
        elif kind == "invalidated":
            for key in event.get("shots", []):
                if key.startswith("capture:"):
                    self._done.discard(int(key.split(":")[1]))
        self.hub.publish({**event, "session": self._session_id})

    def _session_pose(self) -> dict | None:
        return self._pose

    def session_state(self, session_id: str, *, with_captures: bool = True) -> dict:
        dataset = self._dataset(session_id)
        rig, plan = dataset.load()
        captures = plan_captures(plan)
        live = self._session_id == session_id and self._engine is not None
        if live:
            status = self._engine.status()
            done = set(self._done)
            state = status["state"]
            fault = status.get("fault")
            elapsed, eta = status.get("elapsed_s"), status.get("eta_s")
            last = self._last_frame
        else:
            records = dataset.records() if dataset.journal_path.exists() else []
            done = {int(r["shot"].split(":")[1]) for r in records
                    if r.get("type") == "frame_stored" and str(r.get("shot", "")).startswith("capture:")}
            stops = [r for r in records if r.get("type") == "stop"]
            state = stops[-1].get("exit_status", "stopped") if stops else ("interrupted" if records else "created")
            if state not in ("complete", "aborted", "failed") and records:
                state = "interrupted" if not stops else state
            fault_rec = next((r for r in reversed(records) if r.get("type") == "fault"), None)
            fault = ({"code": fault_rec.get("code"), "message": fault_rec.get("message"), "todo": fault_rec.get("todo")}
                     if fault_rec and state != "complete" else None)
            elapsed = eta = None
            stored = [r for r in records if r.get("type") == "frame_stored" and str(r.get("shot", "")).startswith("capture:")]
            last = (stored[-1].get("file"), stored[-1].get("capture")) if stored else None
        out = {
            "id": session_id, "state": state, "scheme": plan.scheme, "done": len(done), "total": len(plan.captures),
            "elapsed_s": elapsed, "eta_s": eta,
            "fault": None if not fault else {"kind": fault.get("code") or "fault", "message": fault.get("message") or "",
                                             "action": fault.get("todo") or ""},
            "prompt": self.prompts.current(), "last_frame": last[0] if last else None, "last_frame_capture": last[1] if last else None,
        }
        if with_captures:
            current = self._current if live else None
            out["captures"] = [{"index": c["index"], "light": c["light"], "view": c["view"],
                                "status": "done" if c["index"] in done else
                                ("current" if c["index"] == current else "pending")} for c in captures]
        return out

    def current_session(self) -> dict | None:
        return self.session_state(self._session_id) if self._session_id else None
