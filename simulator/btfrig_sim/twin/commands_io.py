"""I/O commands (firmware/src/core/commands_io.cpp): M240 shutter, M241 IR table, M355 light."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .commands_settings import in_range
from .config import RANGES, SHUTTER_MAX_ENTRIES
from .gcode import Command

if TYPE_CHECKING:
    from .machine import FirmwareTwin


def _m241_check(fw: FirmwareTwin, c: Command, letter: str, lo: int, hi: int) -> bool:
    return not c.has_value(letter) or in_range(fw, 241, letter, c, lo, hi, True)


def m240(fw: FirmwareTwin, c: Command) -> None:
    fw.wait_motion()
    if c.has_value("P") and c.integer("P") > 0:
        fw.wait_until(fw.time + c.integer("P") / 1000.0)
    s = fw.settings
    table = [d if d else 1 for d in s.durations_us[: s.count]]
    frame_s = sum(table) / 1e6
    start = fw.time
    for f in range(s.frames):
        end = start + f * (frame_s + s.gap_ms / 1000.0) + frame_s
        fw.wait_until(end)
        fw.shutters_total += f == 0
        fw.emit("ir_frame" if f else "shutter", count=fw.shutters_total, repeat=f > 0,
                durations_us=table, carrier_hz=s.carrier_hz)
        if f == 0:
            fw.camera.trigger(fw.time)  # the camera acts on the first frame it decodes
    fw.shutter_count += 1
    fw.println(f"echo:Shutter:{fw.shutter_count}")


def m241(fw: FirmwareTwin, c: Command) -> None:
    s = fw.settings
    if not any(c.has_value(letter) for letter in "CRGNID"):
        fw.println(f"echo:Shutter:{fw.shutter_count} C{s.carrier_hz} R{s.frames} G{s.gap_ms} T"
                   + ",".join(str(d) for d in s.durations_us[: s.count]))
        return
    if not (_m241_check(fw, c, "C", *RANGES["carrier_hz"]) and _m241_check(fw, c, "R", *RANGES["frames"])
            and _m241_check(fw, c, "G", *RANGES["gap_ms"]) and _m241_check(fw, c, "N", 1, SHUTTER_MAX_ENTRIES)
            and _m241_check(fw, c, "I", 0, SHUTTER_MAX_ENTRIES - 1)
            and _m241_check(fw, c, "D", *RANGES["duration_us"])):
        return
    if c.has_value("I") != c.has_value("D"):
        fw.println("echo:Refused: M241: I and D go together")
        return
    if c.has_value("C"):
        s.carrier_hz = c.integer("C")
    if c.has_value("R"):
        s.frames = c.integer("R")
    if c.has_value("G"):
        s.gap_ms = c.integer("G")
    if c.has_value("N"):
        s.count = c.integer("N")
    if c.has_value("I"):
        s.durations_us[c.integer("I")] = c.integer("D")


def m355(fw: FirmwareTwin, c: Command) -> None:
    if c.has_value("S"):
        fw.light = c.integer("S") != 0
        if fw.light != fw.light_on:
            fw.light_on = fw.light
            fw.emit("light", on=fw.light)
    fw.println(f"echo:Light: {'on' if fw.light else 'off'}")


HANDLERS = {("M", 240): m240, ("M", 241): m241, ("M", 355): m355}
