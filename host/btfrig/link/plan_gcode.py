"""A plan as G-code: the lines the session runner sends the firmware, in order.

Every target is the plan's integer steps, written in degrees with 6 decimals from the
exact ratio (steps * den / num, rounded by `joint_steps.round_half_away`). The firmware
parses those 6 decimals exactly and rounds once on the absolute position, by the same
rule, so it lands on the very step the plan asked for; `degrees_for_steps` checks that
round trip for every target.

Axes with backlash approach each target from below (the plan's `approach: from_below`),
by the rule of `joint_steps.approach_via`: a move that would end going down first
overshoots by the joint's backlash, rounded up to whole steps, then comes up.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from fractions import Fraction

from btfrig.planning.capture_time import ShutterTiming, capture_timeline
from btfrig.errors import BtfrigError
from btfrig.link.rig_identity import check_rig_build
from btfrig.planning.joint_steps import approach_via, round_half_away
from btfrig.planning.plan_file import Plan
from btfrig.rig import Rig

MICRO = 1_000_000
_MOVE_WORD = re.compile(r"([A-Z])(-?\d+(?:\.\d+)?)")


class GcodeError(BtfrigError):
    """A step target cannot be written so that the firmware lands on it."""


def firmware_steps(udeg: int, steps_per_degree: Fraction) -> int:
    """What the firmware makes of a micro-degree target (docs/firmware-protocol.md)."""
    return round_half_away(Fraction(udeg) * steps_per_degree / MICRO)


def g1_steps(rig: Rig, line: str, current: dict[str, int]) -> dict[str, int]:
    """The joint steps a `G0`/`G1` line asks for (absolute), as the firmware rounds
    them; joints the line does not name keep their `current` steps. The one rule from
    a move's text to steps, for every reader of the host's own G-code."""
    target = dict(current)
    by_letter = {joint.gcode_axis: jid for jid, joint in rig.joints.items()}
    for letter, text in _MOVE_WORD.findall(line.split(None, 1)[1] if " " in line else ""):
        joint_id = by_letter.get(letter)
        if joint_id is not None:
            udeg = int(Fraction(text) * MICRO)
            target[joint_id] = firmware_steps(udeg, rig.joints[joint_id].steps_per_degree)
    return target


def degrees_for_steps(steps: int, steps_per_degree: Fraction, *, where: str = "") -> str:
    """The 6-decimal degree text that the firmware turns back into exactly `steps`."""
    udeg = round_half_away(Fraction(steps) / steps_per_degree * MICRO)
    if firmware_steps(udeg, steps_per_degree) != steps:
        raise GcodeError(f"{where}: {steps} steps cannot be written in 6 decimals "
                         f"at {steps_per_degree} steps/degree")
    sign = "-" if udeg < 0 else ""
    return f"{sign}{abs(udeg) // MICRO}.{abs(udeg) % MICRO:06d}"


@dataclass(frozen=True)
class CaptureBlock:
    index: int
    lines: list[str]


def setting_decimal(value: float) -> str:
    """A setting as the firmware prints it back: the shortest decimal of its micro-units."""
    micro = round(Fraction(str(value)) * MICRO)
    sign = "-" if micro < 0 else ""
    whole, frac = divmod(abs(micro), MICRO)
    return f"{sign}{whole}" + (f".{frac:06d}".rstrip("0") if frac else "")


def rig_setup_gcode(rig: Rig) -> list[str]:
    """The rig file pushed to the firmware at connect, so the rig file stays the truth:
    microsteps, motor steps and gear, home switch coordinates, travel limits, speeds and
    accelerations. Each line is also what `M503` prints back (after `echo:`), which
    `check_rig_settings` compares."""
    joints = list(rig.joints.values())

    def per_axis(value) -> str:
        return " ".join(f"{j.gcode_axis}{value(j)}" for j in joints)

    homes = " ".join(
        f"{j.gcode_axis}{setting_decimal(j.endstop.min_deg if j.endstop.home == 'min' else j.endstop.max_deg)}"
        for j in joints if j.endstop is not None)
    lines = [f"M350 {per_axis(lambda j: j.microsteps)}"]
    lines += [f"M730 {j.gcode_axis} S{j.full_steps_per_rev} T{j.gear.driven_teeth} P{j.gear.pinion_teeth}"
              for j in joints]
    if homes:
        lines.append(f"M731 {homes}")
    lines += [
        f"M201 {per_axis(lambda j: setting_decimal(j.max_accel_deg_s2))}",
        f"M203 {per_axis(lambda j: setting_decimal(j.max_speed_deg_s))}",
        f"M208 S1 {per_axis(lambda j: setting_decimal(j.travel_deg.min))}",
        f"M208 {per_axis(lambda j: setting_decimal(j.travel_deg.max))}",
    ]
    return lines


def check_rig_settings(rig: Rig, m503_lines: list[str]) -> None:
    """Raise GcodeError unless the firmware's `M503` report holds every setting the rig
    file asks for (the lines of `rig_setup_gcode`), naming the first that differs; and
    RigMismatchError (btfrig.link.rig_identity) if the board was built for a rig with
    other compiled-in wiring (DIR inversion, switches, home sides, switch polarity)."""
    check_rig_build(rig, m503_lines)
    reported = {line.removeprefix("echo:").strip() for line in m503_lines}
    for wanted in rig_setup_gcode(rig):
        if wanted not in reported:
            code = wanted.split()[0] + ("" if not wanted.startswith(("M730", "M208")) else " " + wanted.split()[1])
            got = [r for r in sorted(reported) if r.startswith(code)]
            raise GcodeError(f"rig file {rig.path}: the firmware reports {got or 'nothing'} for {code}, "
                             f"the rig file wants {wanted!r}")


def _move(rig: Rig, steps: dict[str, int], where: str) -> str:
    words = []
    for joint_id, joint in rig.joints.items():
        words.append(joint.gcode_axis + degrees_for_steps(steps[joint_id], joint.steps_per_degree,
                                                          where=f"{where} {joint_id}"))
    return "G1 " + " ".join(words)


def approach_moves(rig: Rig, previous: dict[str, int], target: dict[str, int], *, where: str) -> list[str]:
    """The G1 lines from `previous` to `target` (steps by joint id): a joint with backlash
    that would end moving down first overshoots below the target (`joint_steps.approach_via`),
    then comes up."""
    via = {joint_id: approach_via(joint, previous[joint_id], target[joint_id]) for joint_id, joint in rig.joints.items()}
    overshoot = {joint_id: target[joint_id] if s is None else s for joint_id, s in via.items()}
    needs = any(s is not None for s in via.values())
    lines = [_move(rig, overshoot, where + " (backlash overshoot)")] if needs else []
    lines.append(_move(rig, target, where))
    return lines


def shutter_lines(rig: Rig, *, settle_ms: int | None = None, buffer_wait_ms: int = 0) -> list[str]:
    """After the joints have stopped: (wait for the camera's buffer,) settle, shoot, and
    hold the next move until the exposure is over plus `camera.exposure_margin_s`
    (btfrig.capture_time; docs/firmware-protocol.md, "Exposure hold")."""
    timing = ShutterTiming.from_rig(rig, settle_ms=settle_ms)
    lines = [f"G4 P{buffer_wait_ms}"] if buffer_wait_ms > 0 else []
    lines.append(f"M240 P{timing.settle_ms}")
    if timing.hold_ms > 0:
        lines.append(f"G4 P{timing.hold_ms}")
    return lines


def capture_blocks(plan: Plan, rig: Rig, *, settle_ms: int | None = None) -> list[CaptureBlock]:
    """For each capture: (overshoot,) move, wait for motion, settle, shoot, hold. Where
    the time model says the camera's buffer would be full, wait for its card first."""
    timing = ShutterTiming.from_rig(rig, settle_ms=settle_ms)
    settle = rig.timing.settle_s
    travel = [max(c.move_time_s - settle, 0.0) if c.move_time_s > 0 else 0.0 for c in plan.captures]
    times = capture_timeline(travel, timing)
    previous = dict(plan.start_steps)
    blocks = []
    for cap, when in zip(plan.captures, times):
        lines = approach_moves(rig, previous, cap.steps, where=f"capture {cap.index}")
        lines.append("M400")
        lines += shutter_lines(rig, settle_ms=settle_ms, buffer_wait_ms=round(when.buffer_wait_s * 1000))
        blocks.append(CaptureBlock(cap.index, lines))
        previous = dict(cap.steps)
    return blocks


def session_gcode(plan: Plan, rig: Rig, *, home: bool = True, settle_ms: int | None = None) -> list[str]:
    """The whole job: settings, homing, the start pose, light on, captures, light off."""
    lines = rig_setup_gcode(rig)
    if home:
        lines += ["G28", "G28 Z P"]
    lines.append(_move(rig, plan.start_steps, "start pose"))
    lines += ["M400", "M355 S1"]
    for block in capture_blocks(plan, rig, settle_ms=settle_ms):
        lines += block.lines
    lines += ["M400", "M355 S0"]
    return lines
