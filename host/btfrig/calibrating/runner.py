"""Runs a calibration plan on the rig: prompt, move, shoot, collect the frames, make the part.

Like the session engine, the runner talks to the board through the link's typed client
(every move checked by M114, every shot by the shutter counter) and takes the camera's
files from a `FrameSource`. Each frame it keeps goes into CALIBRATION_DIR/frames/ROLE/,
the layout `btfrig calibrate KIND --frames` reads, so a part can be remade later from
the same frames. A frame that does not decode as a RAW, or a shot whose frame never
comes, stops the calibration with an error saying which.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from btfrig.errors import BtfrigError
from btfrig.link.rigclient import RigClient
from btfrig.link.riglink import RigLink
from btfrig.planning.capture_time import ShutterTiming
from btfrig.planning.joint_steps import angle_to_steps, approach_via
from btfrig.processing.errors import CalibrationRefused
from btfrig.rig import Rig
from btfrig.session.frames import FrameSource, check_frame

from .parts import make_part
from .plan import CalibrationPlan
from .prompter import Aborted, Prompter


class CalibrationError(BtfrigError):
    """The calibration could not shoot what its plan asks (a frame missing or not a RAW)."""


@dataclass
class CalibrationResult:
    kind: str
    file: Path | None
    figures: dict
    refused: str | None
    frames: dict[str, list[Path]] = field(default_factory=dict)

    def describe(self) -> dict:
        return {"kind": self.kind, "file": str(self.file) if self.file else None, "figures": self.figures,
                "refused": self.refused, "frames": {r: [str(p) for p in ps] for r, ps in self.frames.items()}}


class CalibrationRunner:
    def __init__(self, plan: CalibrationPlan, rig: Rig, *, connect: Callable[[], RigLink], frames: FrameSource,
                 out: str | Path, prompter: Prompter, on_event: Callable[[dict], None] | None = None,
                 frame_timeout_s: float = 120.0, albedo: float = 0.9,
                 cancelled: Callable[[], bool] = lambda: False) -> None:
        self.plan, self.rig = plan, rig
        self.connect, self.frames, self.prompter = connect, frames, prompter
        self.out = Path(out)
        self.on_event = on_event or (lambda ev: None)
        self.frame_timeout_s = frame_timeout_s
        self.albedo = albedo
        self.cancelled = cancelled  # checked before every move and shot: an abort need not wait for a prompt
        self.timing = ShutterTiming.from_rig(rig)
        self._achieved: dict[str, dict[str, float]] = {}  # role -> joint degrees of its last pose

    def _emit(self, kind: str, **details) -> None:
        self.on_event({"type": kind, "kind": self.plan.kind, **details})

    def run(self) -> CalibrationResult:
        """Shoots every step of the plan, then makes the part (or records why it is refused)."""
        self._emit("calibration_started", plan=self.plan.describe(), out=str(self.out))
        shot: dict[str, list[Path]] = {}
        link = self.connect()
        client = RigClient(link, self.rig)
        try:
            client.push_settings()
            client.home()
            self.frames.start()
            for step in self.plan.steps:
                self.prompter.ask(step.message)
                self._emit("target_confirmed", role=step.role)
                client.light(step.light_on)
                folder = self.out / "frames" / step.role
                shutil.rmtree(folder, ignore_errors=True)  # a rerun replaces this role's frames
                folder.mkdir(parents=True)
                shot[step.role] = []
                for pose in step.poses:
                    counts = self._move(client, pose)
                    self._achieved[step.role] = {j: self.rig.joints[j].steps_to_degrees(s) for j, s in counts.items()}
                    for _ in range(step.frames_per_pose):
                        shot[step.role].append(self._shoot(client, step.role, folder, len(shot[step.role])))
        finally:
            try:
                client.light(False)  # also after an abort or a fault: the lamp is not left burning
            except (BtfrigError, OSError):
                pass  # the board is gone; the error that got us here says so
            self.frames.close()
            link.close()
        self.prompter.say(f"{self.plan.kind}: {self.plan.shots} frame{'s' if self.plan.shots != 1 else ''} shot; computing")
        try:
            path, figures = make_part(self.plan.kind, shot, self.out, self.rig, light_deg=self.plan.light_deg,
                                      albedo=self.albedo, home_joint_deg=self._achieved.get("home"),
                                      where=str(self.out / "frames"))
        except CalibrationRefused as exc:
            reason = " ".join(str(exc).split())
            self._emit("calibration_refused", reason=reason)
            return CalibrationResult(self.plan.kind, None, {}, reason, shot)
        self._emit("calibration_done", file=str(path), figures=figures)
        return CalibrationResult(self.plan.kind, path, figures, None, shot)

    def _check_cancelled(self) -> None:
        if self.cancelled():
            raise Aborted(f"calibration {self.plan.kind}: aborted")

    def _move(self, client: RigClient, pose_deg: dict[str, float]) -> dict[str, int]:
        self._check_cancelled()
        target = {j: angle_to_steps(self.rig.joints[j], deg) for j, deg in pose_deg.items()}
        now = client.counts()
        # The planner's backlash rule: a joint that would end moving down overshoots first.
        via = {j: approach_via(self.rig.joints[j], now[j], target[j]) for j in target}
        overshoot = {j: target[j] if s is None else s for j, s in via.items()}
        return client.move_to_steps(target, via=[overshoot] if overshoot != target else [])

    def _shoot(self, client: RigClient, role: str, folder: Path, index: int) -> Path:
        self._check_cancelled()
        client.shoot(self.timing.settle_ms)
        if self.timing.hold_ms > 0:
            client.dwell(self.timing.hold_ms)  # the exposure is over before anything moves
        source = self._next_frame(role, index)
        check = check_frame(source)
        if not check.decodes:
            raise CalibrationError(f"{source}: the {role} frame {index} is not a RAW the host can read: {check.error}")
        dest = folder / f"{role}-{index:02d}{source.suffix.lower()}"
        shutil.move(str(source), dest)
        self.frames.forget(source)
        self._emit("calibration_frame", role=role, index=index, file=str(dest), sha256=check.sha256)
        self.prompter.say(f"  {role} {index + 1}: {dest.name}")
        return dest

    def _next_frame(self, role: str, index: int) -> Path:
        deadline = time.monotonic() + self.frame_timeout_s
        while time.monotonic() < deadline:
            got = self.frames.poll()
            if got:
                if len(got) > 1:
                    raise CalibrationError(f"{len(got)} frames arrived for one {role} shot ({', '.join(p.name for p in got)}): "
                                           "is another program shooting with this camera?")
                return got[0]
            time.sleep(0.1)
        raise CalibrationError(f"no frame arrived in {self.frames.folder} within {self.frame_timeout_s:.0f} s "
                               f"of the {role} shot {index}: check the camera's tether and its card")
