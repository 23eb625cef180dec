"""The settings M500/M501/M502/M503 store, load, reset and report (firmware/src/core/settings.*).

The factory defaults come from the rig file, as the firmware's rig_defaults.h does; the
EEPROM is a `Settings` copy (None while blank).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from btfrig import firmware_facts as facts
from btfrig.planning.joint_steps import file_decimal, round_half_away
from btfrig_sim.rigmodel import RigModel

from .config import SHUTTER_MAX_ENTRIES
from .stepmath import MICRO, StepRatio


@dataclass
class AxisSettings:
    full_steps: int
    microsteps: int
    driven: int
    pinion: int
    ratio: StepRatio
    max_speed_udeg_s: int
    max_accel_udeg_s2: int
    soft_min_udeg: int
    soft_max_udeg: int
    home_udeg: int

    def gear_ratio(self) -> StepRatio:
        return StepRatio.from_gear(self.full_steps, self.microsteps, self.driven, self.pinion)


@dataclass
class Settings:
    axes: list[AxisSettings]
    soft_limits: int = 1
    carrier_hz: int = facts.IR_CARRIER_HZ
    frames: int = facts.IR_FRAMES
    gap_ms: int = facts.IR_GAP_MS
    count: int = len(facts.ML_L3_US)
    durations_us: list[int] = field(default_factory=lambda: list(facts.ML_L3_US)
                                    + [0] * (SHUTTER_MAX_ENTRIES - len(facts.ML_L3_US)))

    def copy(self) -> "Settings":
        return replace(self, axes=[replace(a) for a in self.axes], durations_us=list(self.durations_us))


def _udeg(value: float) -> int:
    """A rig file number in micro-units, read as the decimal written there (as M208 sends it)."""
    return round_half_away(file_decimal(value) * MICRO)


def default_settings(model: RigModel) -> Settings:
    """The firmware's compiled-in defaults, which its generator takes from the rig file."""
    axes = []
    for a in model.axes:
        j = model.rig.joints[a.joint]
        home = 0
        if j.endstop is not None:
            home = _udeg(j.endstop.min_deg if j.endstop.home == "min" else j.endstop.max_deg)
        g = j.gear
        axes.append(AxisSettings(j.full_steps_per_rev, j.microsteps, g.driven_teeth, g.pinion_teeth,
                                 StepRatio.from_gear(j.full_steps_per_rev, j.microsteps, g.driven_teeth, g.pinion_teeth),
                                 _udeg(j.max_speed_deg_s), _udeg(j.max_accel_deg_s2),
                                 _udeg(j.travel_deg.min), _udeg(j.travel_deg.max), home))
    return Settings(axes)
