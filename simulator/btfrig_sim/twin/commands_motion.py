"""Motion commands (firmware/src/core/commands_motion.cpp): G0/G1, G4, G90/G91, G92,
M17, M18/M84, M114, M119, M400; G28 is in homing."""

from __future__ import annotations

from typing import TYPE_CHECKING

from btfrig_sim.rigmodel import AXIS_ORDER, SWITCH_LABELS

from . import homing
from .gcode import Command
from .lineproto import printable
from .stepmath import c_trunc_div, format_fixed, format_micro, steps_to_deg_e4, udeg_to_steps

if TYPE_CHECKING:
    from .machine import FirmwareTwin


def _out_of_travel(fw: FirmwareTwin, i: int, target: int) -> None:
    a = fw.settings.axes[i]
    fw.println(f"echo:Refused: Out of travel: {AXIS_ORDER[i]} {format_micro(target)} not in "
               f"[{format_micro(a.soft_min_udeg)}, {format_micro(a.soft_max_udeg)}]")


def _bad_value(fw: FirmwareTwin, letter: str, c: Command) -> None:
    text = c.words[letter].text if letter in c.words else ""
    fw.println(f'echo:Refused: Bad value for {letter}: "{printable(text)}"')


def g0_g1(fw: FirmwareTwin, c: Command) -> None:
    if c.has_value("F"):
        if c.micro("F") <= 0:
            return _bad_value(fw, "F", c)
        fw.feed_udeg_min = c.micro("F")
    target = list(fw.position_udeg)
    steps = list(fw.planned_steps)
    for i, letter in enumerate(AXIS_ORDER):
        if not c.has_value(letter):
            continue
        if fw.motors_off >> i & 1:
            # Without holding torque the arm may have moved: its count means nothing.
            fw.println(f"echo:Refused: Motor off: home {letter} first")
            return None
        target[i] = target[i] + c.micro(letter) if fw.relative else c.micro(letter)
        a = fw.settings.axes[i]
        if fw.settings.soft_limits and not (a.soft_min_udeg <= target[i] <= a.soft_max_udeg):
            return _out_of_travel(fw, i, target[i])
        s = udeg_to_steps(target[i], a.ratio)
        if s is None:
            return _bad_value(fw, letter, c)
        steps[i] = s
    delta = [s - p for s, p in zip(steps, fw.planned_steps)]
    fw.queue_move(delta, fw.feed_deg_s())
    fw.position_udeg = target


def g4(fw: FirmwareTwin, c: Command) -> None:
    ms = c.integer("P") if c.has_value("P") else c_trunc_div(c.micro("S"), 1000)
    if ms > 0:
        fw.dwell_until(fw.time + ms / 1000.0)


def g90(fw: FirmwareTwin, c: Command) -> None:
    fw.relative = False


def g91(fw: FirmwareTwin, c: Command) -> None:
    fw.relative = True


def g92(fw: FirmwareTwin, c: Command) -> None:
    fw.wait_motion()
    any_axis = any(c.has_value(letter) for letter in AXIS_ORDER)
    for i, letter in enumerate(AXIS_ORDER):
        if any_axis and not c.has_value(letter):
            continue
        v = c.micro(letter) if any_axis else 0
        s = udeg_to_steps(v, fw.ratio(i))
        if s is None:
            return _bad_value(fw, letter, c)
        fw.position_udeg[i] = v
        fw.planned_steps[i] = fw.counts[i] = s


def _axis_mask(c: Command) -> int:
    mask = 0
    for i, letter in enumerate(AXIS_ORDER):
        if c.has(letter):
            mask |= 1 << i
    return mask or 0x0F


def m17(fw: FirmwareTwin, c: Command) -> None:
    return None


def m18(fw: FirmwareTwin, c: Command) -> None:
    fw.wait_motion()
    fw.homed &= ~_axis_mask(c)
    fw.motors_off |= _axis_mask(c)


def report_motors_off(fw: FirmwareTwin) -> None:
    if fw.motors_off:
        letters = "".join(" " + letter for i, letter in enumerate(AXIS_ORDER) if fw.motors_off >> i & 1)
        fw.println("echo:Motors off, home first:" + letters)


def m114(fw: FirmwareTwin, c: Command) -> None:
    fw.settle_motion()
    deg = " ".join(f"{letter}:{format_fixed(steps_to_deg_e4(fw.planned_steps[i], fw.ratio(i)), 4)}"
                   for i, letter in enumerate(AXIS_ORDER))
    cnt = " ".join(f"{letter}:{fw.counts[i]}" for i, letter in enumerate(AXIS_ORDER))
    fw.println(f"{deg} Count {cnt}")
    report_motors_off(fw)


def m119(fw: FirmwareTwin, c: Command) -> None:
    fw.println("Reporting endstop status")
    for i in (0, 1, 3):
        label = SWITCH_LABELS[AXIS_ORDER[i]]
        for side in ("min", "max"):
            state = "TRIGGERED" if fw.switch_triggered(i, side) else "open"
            fw.println(f"{label}_{side}: {state}")
    report_motors_off(fw)


def m400(fw: FirmwareTwin, c: Command) -> None:
    fw.wait_motion()


HANDLERS = {
    ("G", 0): g0_g1, ("G", 1): g0_g1, ("G", 4): g4, ("G", 28): homing.g28, ("G", 90): g90, ("G", 91): g91,
    ("G", 92): g92, ("M", 17): m17, ("M", 18): m18, ("M", 84): m18, ("M", 114): m114, ("M", 119): m119,
    ("M", 400): m400,
}
