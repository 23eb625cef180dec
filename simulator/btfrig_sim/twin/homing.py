"""G28 (firmware/src/core/homing.cpp): home X, Y and A against their switches.

Per axis: a fast approach towards the home switch for at most 1.5 x the axis's soft
travel span, a 2 degree back-off, a slow re-bump at a quarter of the approach speed
(which is half the axis's M203 speed), then the axis takes its M731 coordinate.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from btfrig_sim.rigmodel import AXIS_ORDER

from .config import HOMING_APPROACH_SPEED_DIVISOR, HOMING_BACKOFF_UDEG, HOMING_REBUMP_SPEED_DIVISOR
from .gcode import Command
from .stepmath import MICRO, c_trunc_div, udeg_to_steps

if TYPE_CHECKING:
    from .machine import FirmwareTwin

def home_move(fw: FirmwareTwin, i: int, udeg: int, speed_deg_s: float, homing: bool) -> bool:
    steps = udeg_to_steps(udeg, fw.ratio(i)) or 0
    delta = [0, 0, 0, 0]
    delta[i] = steps
    fw.set_homing(homing)
    try:
        fw.queue_move(delta, speed_deg_s, homing)
        fw.wait_motion()
    finally:
        hit = fw.homing_hit
        fw.set_homing(False)
        fw.sync_to_steppers()
    return hit


def home_axis(fw: FirmwareTwin, i: int) -> str:
    a = fw.settings.axes[i]
    d = fw.home_dir[i]
    fast = a.max_speed_udeg_s / MICRO / HOMING_APPROACH_SPEED_DIVISOR
    span = a.soft_max_udeg - a.soft_min_udeg
    if not home_move(fw, i, d * (span + c_trunc_div(span, 2)), fast, True):
        return "not found"
    home_move(fw, i, -d * HOMING_BACKOFF_UDEG, fast, False)
    if fw.switch_triggered(i, "max" if d > 0 else "min"):
        return "stuck"
    if not home_move(fw, i, d * 2 * HOMING_BACKOFF_UDEG, fast / HOMING_REBUMP_SPEED_DIVISOR, True):
        return "not found"
    steps = udeg_to_steps(a.home_udeg, a.ratio) or 0
    fw.counts[i] = steps
    fw.planned_steps[i] = steps
    fw.position_udeg[i] = a.home_udeg
    fw.homed |= 1 << i
    fw.motors_off &= ~(1 << i)
    return "homed"


def set_zero(fw: FirmwareTwin, i: int) -> None:
    fw.counts[i] = 0
    fw.planned_steps[i] = 0
    fw.position_udeg[i] = 0
    fw.homed |= 1 << i
    fw.motors_off &= ~(1 << i)


def g28(fw: FirmwareTwin, c: Command) -> None:
    mask = 0
    for i, letter in enumerate(AXIS_ORDER):
        if c.has(letter):
            mask |= 1 << i
    for i, letter in enumerate(AXIS_ORDER):
        if not (mask & (1 << i)) or fw.has_endstop[i] or c.has("P"):
            continue
        fw.println(f"echo:Refused: {letter} has no endstop; use G28 {letter} P to take the present position as zero")
        return
    if not mask:
        for i, letter in enumerate(AXIS_ORDER):
            if fw.has_endstop[i]:
                mask |= 1 << i
            else:
                fw.println(f"echo:{letter} has no endstop, not homed")
    fw.wait_motion()
    for i, letter in enumerate(AXIS_ORDER):
        if not (mask & (1 << i)):
            continue
        if not fw.has_endstop[i]:
            set_zero(fw, i)
            continue
        result = home_axis(fw, i)
        if result == "homed":
            continue
        reason = " endstop still triggered after backing off" if result == "stuck" else " endstop not found"
        fw.println(f"Error:Homing failed: {letter}{reason}")
        fw.enter_stopped()
        return
