"""A typed rig client on the line link: home, move to steps, shoot, light, counts,
settings, end-stops, and a verified run of a session's G-code.

`RigClient` speaks in joint ids (S1..S4) and integer steps; it writes the G-code with
`btfrig.plan_gcode` and checks every effect it asks for: the step counts (`M114`)
after a move has finished, the shutter counter after each `M240`, the light's state,
the settings (`M503`) after they are pushed. A check that fails is repaired (the move
is sent again, the shot retaken if it was not taken) a bounded number of times; a shot
that the host did not ask for stops the run with `LinkError`, so a wrong capture is
never recorded as a good one. Why this is enough is in docs/firmware-protocol.md
("The host's side of the link").
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field
from fractions import Fraction

from btfrig.link.line_protocol import FirmwareError, LinkError, Reply, parse_counts
from btfrig.link.plan_gcode import MICRO, GcodeError, check_rig_settings, degrees_for_steps, firmware_steps, rig_setup_gcode
from btfrig.link.riglink import RigLink
from btfrig.planning.joint_steps import angle_to_steps
from btfrig.rig import Rig

_SHUTTER = re.compile(r"^echo:Shutter:(\d+)")
# M114 / M119 after M18/M84: the axes whose motors were off and that are not homed since.
_MOTORS_OFF = re.compile(r"^echo:Motors off, home first:((?: [XYZA])+)$")
_SETTING_CODES = ("M350", "M730", "M731", "M201", "M203", "M208", "M92")
_WORD = re.compile(r"([A-Z])(-?\d+(?:\.\d+)?)")


@dataclass
class RunReport:
    """What a verified run took: lines, resends per line, re-moves and reshoots."""

    lines: int = 0
    sent: int = 0
    resends: int = 0
    removes: int = 0
    reshoots: int = 0
    retried: int = 0
    shots: list[dict[str, int]] = field(default_factory=list)  # the verified pose of each shot
    wall_s: float = 0.0

    @property
    def resends_per_line(self) -> float:
        return self.resends / self.lines if self.lines else 0.0


class RigClient:
    """The rig as typed calls over a connected `RigLink`."""

    def __init__(self, link: RigLink, rig: Rig, *, retries: int = 4, timeout_s: float = 120.0) -> None:
        self.link = link
        self.rig = rig
        self.retries = retries
        self.timeout_s = timeout_s
        self._letter = {j: joint.gcode_axis for j, joint in rig.joints.items()}
        self._joint = {letter: j for j, letter in self._letter.items()}
        self.expected_shutters: int | None = None
        self.report = RunReport()
        self.motors_off: list[str] = []  # joint ids, from the last M114: untrusted until homed

    # ------------------------------------------------------------------ plumbing
    def _send(self, command: str, *, retry: bool = True) -> Reply:
        """Sends one command; a refusal is retried as a new line (a damaged line can be
        refused where the one sent would not be), and raises once it repeats. Only for
        commands that may run twice harmlessly (all but M240: see `shoot`)."""
        last = None
        for _ in range(self.retries + 1):
            reply = self.link.send(command, timeout_s=self.timeout_s)
            self.report.sent += 1
            self.report.resends += reply.resends
            if not retry or (not reply.refusals and not reply.duplicate):
                return reply
            if reply.refusals and any(w in r for r in reply.refusals
                                      for w in ("stopped", "halted", "Endstop hit", "Homing failed")):
                raise FirmwareError(f"firmware refused line {reply.line_number} ({command!r}): {reply.refusals[0]}", reply)
            if reply.duplicate:
                return reply
            if last is not None and reply.refusals == last.refusals:
                raise FirmwareError(f"firmware refused {command!r} twice: {reply.refusals[0]}", reply)
            last = reply
            self.report.retried += 1
        assert last is not None
        raise FirmwareError(f"firmware refused {command!r} {self.retries + 1} times: {last.refusals[0]}", last)

    def steps_of_move(self, command: str, current: dict[str, int]) -> dict[str, int]:
        """The joint steps a `G0`/`G1` line asks for (absolute), as the firmware rounds them."""
        target = dict(current)
        for letter, text in _WORD.findall(command.split(None, 1)[1] if " " in command else ""):
            joint_id = self._joint.get(letter)
            if joint_id is None:
                continue
            udeg = int(Fraction(text) * MICRO)
            target[joint_id] = firmware_steps(udeg, self.rig.joints[joint_id].steps_per_degree)
        return target

    def move_gcode(self, steps: dict[str, int]) -> str:
        return "G1 " + " ".join(
            self._letter[j] + degrees_for_steps(steps[j], self.rig.joints[j].steps_per_degree, where=j)
            for j in self.rig.joints if j in steps)

    # ------------------------------------------------------------------ queries
    def counts(self) -> dict[str, int]:
        """The live step counts by joint id. Asked again if the reply does not parse."""
        for _ in range(self.retries + 1):
            reply = self._send("M114")
            self.motors_off = [self._joint[a] for ln in reply.lines if (m := _MOTORS_OFF.match(ln))
                               for a in m.group(1).split() if a in self._joint]
            for ln in reply.lines:
                if "Count" in ln:
                    try:
                        by_letter = parse_counts(ln)
                    except LinkError:
                        break
                    if set(by_letter) >= set(self._joint):
                        return {self._joint[a]: v for a, v in by_letter.items() if a in self._joint}
        raise LinkError(f"no usable M114 reply on {self.link.port_name}")

    def shutter_count(self) -> int:
        """The firmware's shutter counter (since boot), from the `M241` report."""
        for _ in range(self.retries + 1):
            reply = self._send("M241")
            for ln in reply.lines:
                m = _SHUTTER.match(ln)
                if m:
                    return int(m.group(1))
        raise LinkError(f"no usable M241 reply on {self.link.port_name}")

    def endstops(self) -> dict[str, bool]:
        """Switch states from `M119`: {"x_min": False, ..., "a_max": True}."""
        reply = self._send("M119")
        out = {}
        for ln in reply.lines:
            name, sep, state = ln.partition(":")
            if sep and state.strip() in ("open", "TRIGGERED"):
                out[name.strip()] = state.strip() == "TRIGGERED"
        return out

    def settings_report(self) -> list[str]:
        return self._send("M503").lines

    # ------------------------------------------------------------------ actions
    def push_settings(self) -> None:
        """Sends the rig file's settings and checks them back with M503."""
        for attempt in range(self.retries + 1):
            for line in rig_setup_gcode(self.rig):
                self._send(line)
            try:
                check_rig_settings(self.rig, self.settings_report())
                return
            except GcodeError:
                if attempt == self.retries:
                    raise

    def home_steps(self) -> dict[str, int]:
        """Where homing leaves each joint: its switch's coordinate, or 0 without one."""
        out = {}
        for j, joint in self.rig.joints.items():
            if joint.endstop is None:
                out[j] = 0
                continue
            out[j] = angle_to_steps(joint, joint.endstop.min_deg if joint.endstop.home == "min" else joint.endstop.max_deg)
        return out

    def home(self) -> dict[str, int]:
        """Homes the joints with switches (`G28`), zeroes the others (`G28 Z P`), checks."""
        want = self.home_steps()
        for _ in range(self.retries + 1):
            self._send("G28")
            if any(joint.endstop is None for joint in self.rig.joints.values()):
                self._send("G28 " + " ".join(self._letter[j] for j, jt in self.rig.joints.items()
                                             if jt.endstop is None) + " P")
            got = self.counts()
            if got == want:
                return got
        raise LinkError(f"homing left the counts at {got}, not {want}")

    def move_to_steps(self, steps: dict[str, int], *, via: list[dict[str, int]] = ()) -> dict[str, int]:
        """Moves (through `via` poses first, e.g. a backlash overshoot), waits for the
        motion to end and checks the counts; moves again while they differ."""
        # Only the joints asked for are named (the firmware checks the soft limits of the
        # named axes only); the others must stay where they are.
        target = {**self.counts(), **steps} if set(steps) != set(self.rig.joints) else dict(steps)
        return self._moves([self.move_gcode(p) for p in [*via, steps]], target)

    def _moves(self, lines: list[str], target: dict[str, int]) -> dict[str, int]:
        got: dict[str, int] = {}
        for attempt in range(self.retries + 1):
            if attempt:
                self.report.removes += 1
            for line in lines:
                self._send(line)
            self._send("M400")
            got = self.counts()
            if got == target:
                return got
        raise LinkError(f"the rig is at {got}, not at {target}, after {self.retries} re-moves "
                        f"on {self.link.port_name}")

    def shoot(self, settle_ms: int, *, pose: dict[str, int] | None = None) -> int:
        """Fires the shutter once and checks the counter went up by exactly one. A shot
        not taken is retaken (after checking the pose again); an extra one stops."""
        if self.expected_shutters is None:
            self.expected_shutters = self.shutter_count()
        want = self.expected_shutters + 1
        for attempt in range(self.retries + 1):
            if attempt:
                self.report.reshoots += 1
                if pose is not None and self.counts() != pose:
                    raise LinkError(f"the pose changed before a retaken shot: {self.counts()} not {pose}")
            # Never retried blindly: whatever the reply, the counter says whether it fired.
            reply = self._send(f"M240 P{settle_ms}", retry=False)
            got = None
            for ln in reply.lines:
                m = _SHUTTER.match(ln)
                if m:
                    got = int(m.group(1))
            if got is None:
                got = self.shutter_count()
            if got == want:
                self.expected_shutters = want
                if pose is not None:
                    self.report.shots.append(dict(pose))
                return got
            if got > want:
                raise LinkError(f"the shutter fired {got - want + 1} times for one M240 (counter {got}, "
                                f"expected {want}): a shot the host did not ask for; stopping")
        raise LinkError(f"the shutter did not fire after {self.retries + 1} tries (counter {got}, expected {want})")

    def dwell(self, ms: int) -> None:
        """Holds the board for `ms` (G4): after a shot, until the exposure is over."""
        self._send(f"G4 P{int(ms)}")

    def light(self, on: bool) -> None:
        want = "echo:Light: on" if on else "echo:Light: off"
        for _ in range(self.retries + 1):
            reply = self._send(f"M355 S{1 if on else 0}")
            if want in reply.lines or want in self._send("M355").lines:
                return
        raise LinkError(f"the light did not switch {'on' if on else 'off'}")

    # ------------------------------------------------------------------ a whole session
    def run_gcode(self, lines: list[str], *, start: dict[str, int] | None = None) -> RunReport:
        """Runs a session's G-code (btfrig.plan_gcode.session_gcode) with every effect
        checked: settings by M503, homing and each pose by M114 before its shot, each
        shot by the shutter counter, the light by its report."""
        t0 = time.monotonic()
        self.report.lines += len(lines)
        pose = dict(start) if start is not None else None
        moves: list[str] = []  # the moves since the last check
        target: dict[str, int] | None = None
        i = 0
        while i < len(lines):
            line = lines[i]
            word = line.split()[0]
            if word in _SETTING_CODES:
                j = i
                while j < len(lines) and lines[j].split()[0] in _SETTING_CODES:
                    j += 1
                self.push_settings()  # every setting line of the block, checked by M503
                i = j
                continue
            if word == "G28":
                j = i
                while j < len(lines) and lines[j].split()[0] == "G28":
                    j += 1
                pose = self.home()
                i = j
                continue
            if word in ("G0", "G1"):
                if pose is None:
                    pose = self.counts()
                    if self.motors_off:
                        # Switched off since they were homed (OctoPrint's cancel script
                        # sends M84): the counts say nothing of where the arms are.
                        raise LinkError(f"the motors of {', '.join(self.motors_off)} were switched off (M18/M84) "
                                        f"since they were homed: home the rig (G28) before moving it")
                target = self.steps_of_move(line, target or pose)
                moves.append(line)
            elif word == "M400":
                if moves and target is not None:
                    pose = self._moves(moves, target)
                    moves = []
                else:
                    self._send(line)
            elif word == "M240":
                settle = int(line.split("P", 1)[1]) if "P" in line else 0
                if moves:
                    raise GcodeError(f"line {i + 1}: M240 before the move's M400 ({line!r})")
                self.shoot(settle, pose=pose)
            elif word == "M355":
                self.light(line.split()[-1] == "S1")
            else:
                self._send(line)
            i += 1
        self.report.wall_s += time.monotonic() - t0
        return self.report
