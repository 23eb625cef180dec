"""Settings commands (firmware/src/core/commands_settings.cpp): M92, M201, M203, M208,
M211, M350, M500-M503, M730, M731."""

from __future__ import annotations

from typing import TYPE_CHECKING

from btfrig_sim.rigmodel import AXIS_ORDER

from .config import RANGES
from .gcode import Command
from .lineproto import printable
from .settings import Settings, default_settings
from .stepmath import MICRO, StepRatio, c_trunc_div, format_fixed, format_micro, ratio_micro

if TYPE_CHECKING:
    from .machine import FirmwareTwin


# ---------------------------------------------------------------------- settings
def in_range(fw: FirmwareTwin, code: int, letter: str, c: Command, lo: int, hi: int, integer: bool) -> bool:
    w = c.words[letter]
    whole = not integer or w.micro % MICRO == 0
    v = c_trunc_div(w.micro, MICRO) if integer else w.micro
    if whole and lo <= v <= hi:
        return True
    bounds = f"{lo}, {hi}" if integer else f"{format_micro(lo)}, {format_micro(hi)}"
    fw.println(f"echo:Refused: M{code} {letter} out of range [{bounds}]: {printable(w.text)}")
    return False


def _any_axis(c: Command) -> bool:
    return any(c.has_value(letter) for letter in AXIS_ORDER)


def _report_axes(fw: FirmwareTwin, code: int, attr: str, skip_z: bool = False) -> None:
    parts = [f"{letter}{format_micro(getattr(fw.settings.axes[i], attr))}"
             for i, letter in enumerate(AXIS_ORDER) if not (skip_z and i == 2)]
    fw.println(f"echo:M{code} " + " ".join(parts))


def _set_axes(fw: FirmwareTwin, c: Command, code: int, attr: str, lo: int, hi: int) -> None:
    for letter in AXIS_ORDER:
        if c.has_value(letter) and not in_range(fw, code, letter, c, lo, hi, False):
            return
    for i, letter in enumerate(AXIS_ORDER):
        if c.has_value(letter):
            setattr(fw.settings.axes[i], attr, c.micro(letter))


def _report_m92(fw: FirmwareTwin, mask: int = 0x0F) -> None:
    parts = [f"{letter}{format_fixed(ratio_micro(fw.settings.axes[i].ratio), 6)}"
             for i, letter in enumerate(AXIS_ORDER) if mask & (1 << i)]
    fw.println("echo:M92 " + " ".join(parts))


def _report_m350(fw: FirmwareTwin) -> None:
    fw.println("echo:M350 " + " ".join(f"{letter}{fw.settings.axes[i].microsteps}"
                                       for i, letter in enumerate(AXIS_ORDER)))


def _report_m730(fw: FirmwareTwin, i: int) -> None:
    a = fw.settings.axes[i]
    fw.println(f"echo:M730 {AXIS_ORDER[i]} S{a.full_steps} T{a.driven} P{a.pinion}")


def _report_m208(fw: FirmwareTwin) -> None:
    fw.println("echo:M208 S1 " + " ".join(f"{letter}{format_micro(fw.settings.axes[i].soft_min_udeg)}"
                                          for i, letter in enumerate(AXIS_ORDER)))
    _report_axes(fw, 208, "soft_max_udeg")


def _report_m211(fw: FirmwareTwin) -> None:
    s = fw.settings.axes
    fw.println(f"echo:Soft endstops: {'On' if fw.settings.soft_limits else 'Off'} Min: "
               + " ".join(f"{letter}{format_micro(s[i].soft_min_udeg)}" for i, letter in enumerate(AXIS_ORDER))
               + " Max: "
               + " ".join(f"{letter}{format_micro(s[i].soft_max_udeg)}" for i, letter in enumerate(AXIS_ORDER)))


def m92(fw: FirmwareTwin, c: Command) -> None:
    if not _any_axis(c):
        return _report_m92(fw)
    ratios: dict[int, StepRatio] = {}
    for i, letter in enumerate(AXIS_ORDER):
        if c.has_value(letter):
            if not in_range(fw, 92, letter, c, *RANGES["steps_per_degree_micro"], False):
                return
            r = StepRatio.from_micro(c.micro(letter))
            if r is None:
                return
            ratios[i] = r
    fw.wait_motion()
    mask = 0
    for i, r in ratios.items():
        fw.settings.axes[i].ratio = r
        mask |= 1 << i
    fw.ratio_changed(mask)


def m350(fw: FirmwareTwin, c: Command) -> None:
    if not _any_axis(c):
        return _report_m350(fw)
    for letter in AXIS_ORDER:
        if c.has_value(letter) and not in_range(fw, 350, letter, c, *RANGES["microsteps"], True):
            return
    fw.wait_motion()
    mask = 0
    for i, letter in enumerate(AXIS_ORDER):
        if c.has_value(letter):
            a = fw.settings.axes[i]
            a.microsteps = c.integer(letter)
            a.ratio = a.gear_ratio()
            mask |= 1 << i
    fw.ratio_changed(mask)


def m730(fw: FirmwareTwin, c: Command) -> None:
    axis = -1
    for i, letter in enumerate(AXIS_ORDER):
        if not c.has(letter):
            continue
        if axis >= 0:
            fw.println("echo:Refused: M730 takes one axis letter")
            return
        axis = i
    setting = c.has_value("S") or c.has_value("T") or c.has_value("P")
    if axis < 0:
        if setting:
            fw.println("echo:Refused: M730 needs an axis letter: M730 A S200 T120 P9")
            return
        for i in range(4):
            _report_m730(fw, i)
        return
    if not setting:
        return _report_m730(fw, axis)
    for letter, key in (("S", "full_steps_per_rev"), ("T", "gear_teeth"), ("P", "gear_teeth")):
        if c.has_value(letter) and not in_range(fw, 730, letter, c, *RANGES[key], True):
            return
    fw.wait_motion()
    a = fw.settings.axes[axis]
    if c.has_value("S"):
        a.full_steps = c.integer("S")
    if c.has_value("T"):
        a.driven = c.integer("T")
    if c.has_value("P"):
        a.pinion = c.integer("P")
    a.ratio = a.gear_ratio()
    fw.ratio_changed(1 << axis)


def m731(fw: FirmwareTwin, c: Command) -> None:
    if not _any_axis(c):
        _report_axes(fw, 731, "home_udeg", skip_z=True)
    elif c.has("Z"):
        fw.println("echo:Refused: M731: Z has no endstop")
    else:
        _set_axes(fw, c, 731, "home_udeg", *RANGES["angle_micro"])


def m201(fw: FirmwareTwin, c: Command) -> None:
    if not _any_axis(c):
        _report_axes(fw, 201, "max_accel_udeg_s2")
    else:
        _set_axes(fw, c, 201, "max_accel_udeg_s2", *RANGES["rate_micro"])


def m203(fw: FirmwareTwin, c: Command) -> None:
    if not _any_axis(c):
        _report_axes(fw, 203, "max_speed_udeg_s")
    else:
        _set_axes(fw, c, 203, "max_speed_udeg_s", *RANGES["rate_micro"])


def m208(fw: FirmwareTwin, c: Command) -> None:
    if not _any_axis(c):
        return _report_m208(fw)
    minima = c.has_value("S") and c.integer("S") == 1
    before = fw.settings.copy()
    _set_axes(fw, c, 208, "soft_min_udeg" if minima else "soft_max_udeg", *RANGES["angle_micro"])
    for i, a in enumerate(fw.settings.axes):
        if a.soft_min_udeg < a.soft_max_udeg:
            continue
        fw.settings = before
        fw.println(f"echo:Refused: M208: {AXIS_ORDER[i]} minimum must be below maximum")
        return


def m211(fw: FirmwareTwin, c: Command) -> None:
    if c.has_value("S"):
        fw.settings.soft_limits = 1 if c.integer("S") else 0
    _report_m211(fw)


def _apply(fw: FirmwareTwin, s: Settings) -> None:
    fw.wait_motion()
    mask = 0
    for i in range(4):
        if fw.settings.axes[i].ratio != s.axes[i].ratio:
            mask |= 1 << i
    fw.settings = s.copy()
    fw.ratio_changed(mask)


def m500(fw: FirmwareTwin, c: Command) -> None:
    fw.eeprom = fw.settings.copy()
    fw.println("echo:Settings stored")


def m501(fw: FirmwareTwin, c: Command) -> None:
    if fw.eeprom is None:
        fw.println("echo:Refused: EEPROM settings invalid (magic, version or CRC); kept the current settings")
        return
    _apply(fw, fw.eeprom)
    fw.println("echo:Settings loaded")


def m502(fw: FirmwareTwin, c: Command) -> None:
    _apply(fw, default_settings(fw.model))
    fw.println("echo:Hardcoded default settings loaded")


def m503(fw: FirmwareTwin, c: Command) -> None:
    s = fw.settings
    _report_m350(fw)
    for i in range(4):
        _report_m730(fw, i)
    overridden = 0
    for i, a in enumerate(s.axes):
        if a.gear_ratio() != a.ratio:
            overridden |= 1 << i
    if overridden:
        _report_m92(fw, overridden)
    _report_axes(fw, 731, "home_udeg", skip_z=True)
    _report_axes(fw, 201, "max_accel_udeg_s2")
    _report_axes(fw, 203, "max_speed_udeg_s")
    _report_m208(fw)
    fw.println(f"echo:M211 S{s.soft_limits}")
    fw.println(f"echo:M241 C{s.carrier_hz} R{s.frames} G{s.gap_ms} N{s.count}")
    for i in range(s.count):
        fw.println(f"echo:M241 I{i} D{s.durations_us[i]}")
    _report_rig(fw)


def _report_rig(fw: FirmwareTwin) -> None:
    """What the build fixed at compile time: for the twin, the rig it was made for."""
    parts = []
    for i, letter in enumerate(AXIS_ORDER):
        joint = fw.model.rig.joints[fw.model.axes[i].joint]
        part = f"{letter} I{int(joint.invert_direction)} H{fw.home_dir[i] if fw.has_endstop[i] else 0}"
        if fw.has_endstop[i]:
            part += f" L{int(joint.endstop.active_low)}"
        parts.append(part)
    fw.println(f"echo:; rig {fw.model.rig.name}: " + " ".join(parts))


HANDLERS = {
    ("M", 92): m92, ("M", 201): m201, ("M", 203): m203, ("M", 208): m208, ("M", 211): m211,
    ("M", 350): m350, ("M", 500): m500, ("M", 501): m501, ("M", 502): m502, ("M", 503): m503,
    ("M", 730): m730, ("M", 731): m731,
}
