"""The daemon's one rig and its one session at a time.

`Daemon` owns the device (a serial port, or a simulator it starts and keeps for its
lifetime), the plans it made, the session that runs (a `btfrig.session.RunEngine` in its
own thread) and the event hub every web page and lab script follows. The REST routes are
thin: each one calls a method here, and a `Conflict` or `NotFound` raised here becomes a
409 or a 404.

The board has one owner (btfrig.daemon.board): it lends the rig to a session
(btfrig.daemon.sessions), a calibration (btfrig.daemon.calibrations) or a bench call
(status, home, move, shutter, light), one at a time, and refuses the others with a 409;
it keeps the daemon's own link for the bench calls and the ledger of frames still owed.
"""

from __future__ import annotations

from pathlib import Path

from btfrig.errors import BtfrigError
from btfrig.rig import Rig, load_rig
from btfrig.session import SessionOptions, device_spec
from btfrig.session.device import CARD_DIR, PortDevice, SimDevice, sim_card_camera

from .board import Board
from .calibrations import Calibrations
from .errors import BadField, Conflict, NotFound
from .event_hub import EventHub
from .plans import PlanStore
from .prompts import PromptBoard
from .sessions import Sessions

__all__ = ["BadField", "Conflict", "Daemon", "NotFound"]  # the errors, for callers that took them from here


class Daemon:
    def __init__(self, *, rig_path: Path | None, device: str, data_dir: Path, firmware: Path | None = None,
                 frames: Path | None = None, options: SessionOptions | None = None, camera: str | None = None) -> None:
        self.rig: Rig = load_rig(rig_path)
        self.rig_path = Path(self.rig.path)
        self.data_dir = Path(data_dir).resolve()
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.hub = EventHub()
        self.plans = PlanStore(self.data_dir / "plans", self.rig)
        self.prompts = PromptBoard(self.hub)
        self.options = options or SessionOptions()
        self.spec = device_spec(device, firmware=firmware, camera=camera,
                                frames=frames if device != "sim" or camera else self.data_dir / ".incoming")
        if camera:  # the camera through libgphoto2 (btfrig.daemon.camera); a simulator's camera writes its card
            self.spec["frames"] = str(self.data_dir / (CARD_DIR if device == "sim" else ".incoming"))
            if device == "sim":
                self.spec["camera"] = sim_card_camera(self.spec, self.data_dir / CARD_DIR)
        self.device_name = "simulator" + (" (firmware in simavr)" if firmware else " (twin)") if device == "sim" else device
        self._device: PortDevice | SimDevice | None = None
        # What the rig was last seen doing: by the bench calls, or by a session's events.
        self.rig_seen: dict = {"counts": None, "light": None}
        self.board = Board(connect=self._connect, frames_dir=Path(self.spec["frames"]),
                           rejected_dir=self.data_dir / "rejected", hub=self.hub,
                           quiet_s=self.options.frame_timeout_s)
        self.sessions = Sessions(data_dir=self.data_dir, rig_path=self.rig_path, plans=self.plans, board=self.board,
                                 hub=self.hub, prompts=self.prompts, options=self.options, device=self.spec,
                                 rig_seen=self.rig_seen)
        self.calibrations = Calibrations(data_dir=self.data_dir, rig=self.rig, hub=self.hub, prompts=self.prompts,
                                         board=self.board)

    # ------------------------------------------------------------------ lifetime
    def open(self) -> None:
        self._device = self._new_device()
        self.hub.publish({"type": "daemon_started", "device": self.device_name,
                          "resumable": self.resumable()})

    def close(self) -> None:
        """Pauses a running session cleanly (the journal says so), then lets go of the rig."""
        self.sessions.close()
        if self.calibrations.running():
            self.calibrations.abort(self.calibrations.running())
            self.calibrations.wait(timeout_s=120)
        self.board.close()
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
        if self._device is None:
            raise Conflict("the daemon has no device open")
        return self._device.connect()

    @property
    def device_open(self) -> bool:
        return self._device is not None

    # ------------------------------------------------------------------ the bench
    def _bench(self, what: str, fn, *, shoots: bool = False):
        """Runs fn(client) as a bench lease, through the typed, checked rig client."""
        from btfrig.link.rigclient import RigClient

        return self.board.bench(what, lambda link: fn(RigClient(link, self.rig, timeout_s=300)),
                                frames_into=self.data_dir / "rejected" if shoots else None)

    def rig_status(self) -> dict:
        """The rig as it is: who holds it, and the counts where they can be known safely
        (a bench read when nobody holds it; a session's last verified counts)."""
        joints = [{"id": jid, "steps": None, "degrees": None, "endstop": None} for jid in self.rig.joints]
        held = self.board.holder()
        counts, switches, connected = {}, {}, False
        if held is None and self._device is not None:
            try:
                counts, switches = self._bench("status", lambda rig: (rig.counts(), rig.endstops()))
                connected = True
                self.rig_seen["counts"] = dict(counts)
            except Conflict:  # someone took the board meanwhile: report them next time
                held = self.board.holder()
            except BtfrigError:
                pass
        if held is not None:
            connected = True  # the holder has the link
            if held.kind == "session":
                counts = self.rig_seen["counts"] or {}
        for j in joints:
            joint = self.rig.joints[j["id"]]
            steps = counts.get(j["id"])
            j["steps"] = steps
            j["degrees"] = None if steps is None else joint.steps_to_degrees(steps)
            letter = joint.gcode_axis.lower()
            if joint.endstop is not None and switches:
                j["endstop"] = bool(switches.get(f"{letter}_min") or switches.get(f"{letter}_max"))
        return {"device": self.device_name, "connected": connected, "busy_with_session": self.running_session_id(),
                "held_by": held.describe() if held is not None else None, "owed_frames": self.board.owed()["frames"],
                "rig_name": self.rig.name, "joints": joints, "light": self.rig_seen["light"]}

    def home(self) -> dict:
        counts = self._bench("home", lambda rig: rig.home())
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
        counts = self._bench("move", lambda rig: rig.move_to_steps(targets))  # checked by M114 afterwards
        self.hub.publish({"type": "rig_moved", "counts": counts})
        return {"ok": True, "detail": f"at {counts}"}

    def shutter(self) -> dict:
        """One bench shot: the shutter counter checks it fired once; its frame is owed to
        the board and set aside (DATA/rejected/bench-*) before the next session or calibration."""
        settle_ms = round(self.rig.timing.settle_s * 1000)
        box = {}

        def shoot(rig) -> int:
            box["shots"] = rig.shoot(settle_ms)
            return 1  # one frame owed

        self._bench("shutter", shoot, shoots=True)
        self.hub.publish({"type": "rig_shutter", "shots": box["shots"]})
        return {"shots": box["shots"], "lines": []}

    def light(self, on: bool) -> dict:
        self._bench("light", lambda rig: rig.light(on))  # checked by the firmware's light report
        self.rig_seen["light"] = on
        self.hub.publish({"type": "rig_light", "on": on})
        return {"ok": True, "detail": f"light {'on' if on else 'off'}"}

    def sim_scene(self, scene: str) -> dict:
        """What the simulated camera shows (the simulator's `scene` control command).
        Refused while a session runs: its frames must show the sample it was planned for."""
        from btfrig.session.device import DeviceError

        if not isinstance(self._device, SimDevice):
            raise Conflict(f"the device is {self.device_name}, not a simulator: place the target by hand")
        held = self.board.holder()
        if held is not None and held.kind == "session":
            raise Conflict(f"session {held.holder} is using the rig: the scene changes only between sessions")
        try:
            ack = self._device.control(f"scene {scene}")
        except DeviceError as exc:
            raise BadField("scene", str(exc)) from None
        self.hub.publish({"type": "sim_scene", "scene": ack.get("scene")})
        return {"ok": True, "detail": f"scene {' '.join(scene.split())}"}

    def sim_fault(self, fault: str) -> dict:
        """A fault of the simulated rig (the simulator's reset, stall, endstop, uart commands)."""
        from btfrig.session.device import DeviceError

        if not isinstance(self._device, SimDevice):
            raise Conflict(f"the device is {self.device_name}, not a simulator: faults are only simulated")
        try:
            self._device.control(fault)
        except DeviceError as exc:
            raise BadField("fault", str(exc)) from None
        self.hub.publish({"type": "sim_fault", "fault": " ".join(fault.split())})
        return {"ok": True, "detail": " ".join(fault.split())}

    # ------------------------------------------------------------------ sessions (btfrig.daemon.sessions)
    def session_running(self) -> bool:
        return self.sessions.running_id() is not None

    def running_session_id(self) -> str | None:
        return self.sessions.running_id()

    def datasets(self) -> list[Path]:
        return self.sessions.datasets()

    def resumable(self) -> list[str]:
        return self.sessions.resumable()

    def create_session(self, plan_id: str, name: str | None, *, process: bool = False,
                       calibration: str | None = None) -> str:
        return self.sessions.create(plan_id, name, process=process, calibration=calibration)

    def start(self, session_id: str) -> None:
        self.sessions.command(session_id, "start")

    def pause(self, session_id: str) -> None:
        self.sessions.command(session_id, "pause")

    def resume(self, session_id: str) -> None:
        self.sessions.command(session_id, "resume")

    def abort(self, session_id: str) -> None:
        self.sessions.command(session_id, "abort")

    def session_state(self, session_id: str, *, with_captures: bool = True) -> dict:
        return self.sessions.session_state(session_id, with_captures=with_captures)

    def current_session(self) -> dict | None:
        """The session this daemon runs, or ran last (its final state)."""
        last = self.sessions.last_id()
        return self.session_state(last) if last else None
