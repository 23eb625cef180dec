"""What both simulators need to know about a rig, derived once from the rig file.

The simavr harness receives it as key=value settings (no YAML in C); the twin uses the
same objects. End-stop thresholds are integers: a min switch is closed while the motor's
position is at or below floor(min_deg * steps_per_degree), a max switch at or above
ceil(max_deg * steps_per_degree).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from btfrig import firmware_facts as facts
from btfrig.planning.joint_steps import angle_to_steps, file_decimal
from btfrig.rig import Rig, load_rig

from .camera_body import SAMPLES as CAMERA_SAMPLES

def harness_pin(pin: str) -> str:
    """A facts pin ("D54 PF0") as the harness takes it: port letter and bit ("F0")."""
    return pin.split()[1][1:]


# The RAMPS pin map (firmware/facts.yaml, the source of the firmware's hw/pins.h) in the
# harness's form: socket -> STEP, DIR, EN; socket -> MIN, MAX switch inputs (the light
# arm on E0 uses RAMPS's Z_MIN / Z_MAX connectors).
SOCKET_PINS = {s: tuple(harness_pin(p) for p in pins) for s, pins in facts.SOCKET_PINS.items()}
SWITCH_PINS = {s: tuple(harness_pin(p) for p in pins) for s, pins in facts.SWITCH_PINS.items()}
AXIS_ORDER = facts.AXIS_LETTERS
# The label M119 uses for each joint's switches.
SWITCH_LABELS = {letter: letter.lower() for letter in AXIS_ORDER}
IR_PIN = harness_pin(facts.IR_PIN)
LIGHT_PIN = harness_pin(facts.LIGHT_PIN)
ML_L3_US = facts.ML_L3_US


@dataclass(frozen=True)
class AxisModel:
    joint: str              # S1..S4
    letter: str             # X, Y, Z, A
    socket: str
    steps_per_degree: Fraction
    min_steps: int | None   # switch thresholds (None: no switch)
    max_steps: int | None
    dir_invert: bool


@dataclass(frozen=True)
class RigModel:
    rig: Rig
    axes: tuple[AxisModel, ...]  # in G-code order X, Y, Z, A

    def axis(self, letter: str) -> AxisModel:
        for a in self.axes:
            if a.letter == letter:
                return a
        raise KeyError(letter)


def rig_model(rig: Rig | Path | str | None = None) -> RigModel:
    if not isinstance(rig, Rig):
        rig = load_rig(rig)
    axes = []
    for joint_id, joint in rig.joints.items():
        spd = joint.steps_per_degree
        lo = hi = None
        if joint.endstop is not None:
            lo = math.floor(file_decimal(joint.endstop.min_deg) * spd)
            hi = math.ceil(file_decimal(joint.endstop.max_deg) * spd)
        axes.append(AxisModel(joint_id, joint.gcode_axis, joint.ramps_socket, spd, lo, hi, joint.invert_direction))
    axes.sort(key=lambda a: AXIS_ORDER.index(a.letter))
    return RigModel(rig, tuple(axes))


# Where the joints stand when the board powers up, in degrees. The firmware counts from
# zero wherever that is; the light arm cannot stand at 0 (below its switch), so it
# starts at 60 degrees: counts from -50 to +100 degrees are then physically inside travel.
POWER_UP_DEG = {"X": 0, "Y": 0, "Z": 0, "A": 60}


def power_up_steps(model: RigModel) -> dict[str, int]:
    """The motors' power-up positions, by the host's one rounding rule (joint_steps)."""
    return {a.letter: angle_to_steps(model.rig.joints[a.joint], POWER_UP_DEG.get(a.letter, 0)) for a in model.axes}


def harness_settings(model: RigModel, *, start_steps: dict[str, int] | None = None,
                     bounce_us: int = 0) -> dict[str, str]:
    """The key=value settings the C harness reads (simulator/simavr/src/config.h)."""
    out: dict[str, str] = {"mcu": "atmega2560", "frequency": "16000000"}
    active_low = all(j.endstop.active_low for j in model.rig.joints.values() if j.endstop)
    out["endstop.active_low"] = "1" if active_low else "0"
    out["endstop.bounce_us"] = str(bounce_us)
    for a in model.axes:
        step, direction, enable = SOCKET_PINS[a.socket]
        key = f"axis.{a.letter}"
        out[f"{key}.step_pin"], out[f"{key}.dir_pin"], out[f"{key}.en_pin"] = step, direction, enable
        out[f"{key}.dir_invert"] = "1" if a.dir_invert else "0"
        out[f"{key}.switch"] = SWITCH_LABELS[a.letter]
        start = start_steps if start_steps is not None else power_up_steps(model)
        out[f"{key}.start_steps"] = str(start.get(a.letter, 0))
        if a.min_steps is not None and a.socket in SWITCH_PINS:
            out[f"{key}.min_pin"], out[f"{key}.max_pin"] = SWITCH_PINS[a.socket]
            out[f"{key}.min_steps"] = str(a.min_steps)
            out[f"{key}.max_steps"] = str(a.max_steps)
    out["ir.pin"] = IR_PIN
    out["ir.table_us"] = ",".join(str(d) for d in ML_L3_US)
    out["light.pin"] = LIGHT_PIN
    out["light.active_high"] = "1"
    cam = model.rig.camera
    out["camera.exposure_s"] = repr(float(cam.exposure_s))
    out["camera.write_s"] = repr(float(cam.write_s))
    out["camera.buffer_frames"] = str(cam.buffer_frames)
    out["camera.samples"] = str(CAMERA_SAMPLES)
    return out
