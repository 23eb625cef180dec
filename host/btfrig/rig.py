"""The rig file: typed models of `calibration/rigs/*.yaml` and their loader.

The rig file is the one source of truth for the rig's geometry, gearing, limits and
timing. `load_rig` validates it with pydantic and turns every problem into a
`ConfigError` that names the file, the key path (``joints.S4.gear.pinion_teeth``) and,
where the YAML parser knows it, the line.

Integer microsteps are the truth for a joint position; degrees are derived from them
through the exact rational `Joint.steps_per_degree`, so host and firmware agree to the
step (see docs/firmware-protocol.md, "Units and numbers").
"""

from __future__ import annotations

import hashlib
import math
from fractions import Fraction
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator

from btfrig.config_yaml import read_bytes, validate_yaml
from btfrig.firmware_facts import SETTINGS_RANGES

JOINT_NAMES = ("S1", "S2", "S3", "S4")

# Where the default rig lives: the repository's calibration/rigs, found from this file
# (the package is installed editable, so host/btfrig/../../calibration is the repo's).
DEFAULT_RIG_PATH = Path(__file__).resolve().parents[2] / "calibration" / "rigs" / "azari2017.yaml"

# Every number the rig file accepts is bounded (docs/rig-file.md, "Bounds"): what the
# firmware's settings commands accept where the host pushes the value, a physical
# range elsewhere. Nothing unbounded reaches a Fraction, an array size or a G-code line.
_STEPS_REV = SETTINGS_RANGES["full_steps_per_rev"]
_TEETH = SETTINGS_RANGES["gear_teeth"]
_ANGLE_DEG = tuple(v / 1_000_000 for v in SETTINGS_RANGES["angle_micro"])  # M208, M731: +-2000°
_RATE_DEG = tuple(v / 1_000_000 for v in SETTINGS_RANGES["rate_micro"])  # M201, M203: 1e-6..2000
_SPD_MICRO = SETTINGS_RANGES["steps_per_degree_micro"]
MICROSTEP_SETTINGS = (1, 2, 4, 8, 16, 32, 64, 128, 256)

Length_m = Annotated[float, Field(gt=0, le=100)]
Length_mm = Annotated[float, Field(gt=0, le=10_000)]
Seconds = Annotated[float, Field(ge=0, le=3600)]
Angle = Annotated[float, Field(ge=_ANGLE_DEG[0], le=_ANGLE_DEG[1])]
Rate = Annotated[float, Field(ge=_RATE_DEG[0], le=_RATE_DEG[1])]
Vector3 = Annotated[list[Annotated[float, Field(ge=-1e6, le=1e6)]], Field(min_length=3, max_length=3)]
Name = Annotated[str, Field(max_length=200)]


class _Strict(BaseModel):
    # strict: a quoted "16" is not silently an int, and true is not 1; extra=forbid: a
    # misspelt key is an error instead of a default quietly taking its place;
    # allow_inf_nan=False: .inf and .nan are not numbers of a rig.
    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False)


def _unit(v: list[float]) -> list[float]:
    norm = math.sqrt(sum(c * c for c in v))
    if not norm > 1e-12:
        raise ValueError("must be a non-zero vector")
    return [c / norm for c in v]


class Gear(_Strict):
    driven_teeth: Annotated[int, Field(ge=_TEETH[0], le=_TEETH[1])]
    pinion_teeth: Annotated[int, Field(ge=_TEETH[0], le=_TEETH[1])]


class Travel(_Strict):
    min: Angle
    max: Angle

    @model_validator(mode="after")
    def _ordered(self) -> "Travel":
        if not self.min < self.max:
            raise ValueError(f"min ({self.min}) must be below max ({self.max})")
        return self


class Endstop(_Strict):
    min_deg: Angle
    max_deg: Angle
    home: Literal["min", "max"]
    active_low: bool


class Joint(_Strict):
    name: Name
    gcode_axis: Literal["X", "Y", "Z", "A", "B", "C"]
    ramps_socket: Literal["X", "Y", "Z", "E0", "E1"]
    rotation_axis: Vector3
    motor: Name
    full_steps_per_rev: Annotated[int, Field(ge=_STEPS_REV[0], le=_STEPS_REV[1])]
    microsteps: int  # one of MICROSTEP_SETTINGS (an int: a Literal would take `true` as 1)
    gear: Gear
    travel_deg: Travel
    endstop: Endstop | None
    max_speed_deg_s: Rate
    max_accel_deg_s2: Rate
    backlash_deg: Annotated[float, Field(ge=0, le=10)]
    invert_direction: bool

    _axis_unit: tuple[float, float, float] = PrivateAttr()

    @field_validator("rotation_axis")
    @classmethod
    def _nonzero_axis(cls, v: list[float]) -> list[float]:
        _unit(v)
        return v

    @field_validator("microsteps")
    @classmethod
    def _a_driver_setting(cls, v: int) -> int:
        if v not in MICROSTEP_SETTINGS:
            raise ValueError(f"must be one of {', '.join(map(str, MICROSTEP_SETTINGS))}, got {v}")
        return v

    @model_validator(mode="after")
    def _endstops_outside_travel(self) -> "Joint":
        self._axis_unit = tuple(_unit(self.rotation_axis))  # type: ignore[assignment]
        spd_micro = self.steps_per_degree * 1_000_000
        if not _SPD_MICRO[0] <= spd_micro <= _SPD_MICRO[1]:
            raise ValueError(
                f"full_steps_per_rev × microsteps × gear gives {float(self.steps_per_degree):g} microsteps per degree; "
                f"the firmware takes {_SPD_MICRO[0] / 1e6:g} to {_SPD_MICRO[1] / 1e6:g}")
        if self.backlash_deg >= self.travel_deg.max - self.travel_deg.min:
            raise ValueError(f"backlash_deg ({self.backlash_deg}) must be less than the travel's span")
        es = self.endstop
        if es is not None and not (es.min_deg <= self.travel_deg.min and self.travel_deg.max <= es.max_deg):
            raise ValueError(
                f"endstop [{es.min_deg}, {es.max_deg}] must enclose travel_deg "
                f"[{self.travel_deg.min}, {self.travel_deg.max}]: normal moves must never touch a switch"
            )
        return self

    @property
    def axis(self) -> tuple[float, float, float]:
        """The rotation axis as a unit vector."""
        return self._axis_unit

    @property
    def steps_per_degree(self) -> Fraction:
        """Exact microsteps per degree of joint rotation (through the gear)."""
        return Fraction(
            self.full_steps_per_rev * self.microsteps * self.gear.driven_teeth,
            360 * self.gear.pinion_teeth,
        )

    @property
    def degrees_per_step(self) -> float:
        return float(1 / self.steps_per_degree)

    def steps_to_degrees(self, steps: int) -> float:
        return float(Fraction(int(steps)) / self.steps_per_degree)

    @property
    def target_range_deg(self) -> tuple[float, float]:
        """Where a planned target may lie: the travel, less `backlash_deg` at the bottom.

        Targets are approached from below: a move ending downwards overshoots by the
        backlash and comes back up, and that overshoot must stay inside travel (the
        firmware's soft limits are the travel). In steps, with the overshoot rounded up
        to whole microsteps: `btfrig.planning.joint_steps.target_steps`.
        """
        return (self.travel_deg.min + self.backlash_deg, self.travel_deg.max)


class Kinematics(_Strict):
    sample_chain: Annotated[list[str], Field(min_length=3, max_length=3)]
    light_chain: Annotated[list[str], Field(min_length=1, max_length=1)]


class Camera(_Strict):
    model: Name
    direction: Vector3
    distance_m: Length_m
    focal_length_mm: Length_mm
    exposure_s: Seconds
    exposure_margin_s: Seconds
    buffer_frames: Annotated[int, Field(ge=1, le=256)]
    write_s: Seconds
    shutter: Literal["ml-l3"]
    # The camera check (btfrig.camera) refuses a camera set otherwise; absent: any fixed value.
    iso: Annotated[int, Field(ge=50, le=204800)] | None = None
    aperture_f: Annotated[float, Field(ge=0.7, le=64)] | None = None

    @field_validator("direction")
    @classmethod
    def _nonzero(cls, v: list[float]) -> list[float]:
        _unit(v)
        return v


class Light(_Strict):
    model: Name
    arm_axis: Vector3
    zero_direction: Vector3
    radius_m: Length_m
    min_separation_deg: Annotated[float, Field(ge=0, lt=180)]

    @field_validator("arm_axis", "zero_direction")
    @classmethod
    def _nonzero(cls, v: list[float]) -> list[float]:
        _unit(v)
        return v


class Timing(_Strict):
    settle_s: Annotated[float, Field(ge=0, le=600)]


class Markers(_Strict):
    dictionary: Name
    ids: Annotated[list[Annotated[int, Field(ge=0, le=10_000)]], Field(min_length=4, max_length=4)]
    size_mm: Length_mm


class Sample(_Strict):
    size_mm: Annotated[list[Length_mm], Field(min_length=2, max_length=2)]
    holder_mm: Annotated[list[Length_mm], Field(min_length=2, max_length=2)]
    markers: Markers


class Rig(_Strict):
    """A validated rig file. `joints` is ordered S1..S4."""

    name: Name
    description: Annotated[str, Field(max_length=10_000)]
    kinematics: Kinematics
    joints: dict[str, Joint]
    camera: Camera
    light: Light
    timing: Timing
    sample: Sample

    _path: Path | None = PrivateAttr(default=None)
    _sha256: str = PrivateAttr(default="")

    @field_validator("joints")
    @classmethod
    def _s1_to_s4(cls, v: dict[str, Joint]) -> dict[str, Joint]:
        if set(v) != set(JOINT_NAMES):
            missing = [n for n in JOINT_NAMES if n not in v]
            extra = [n for n in v if n not in JOINT_NAMES]
            raise ValueError(f"joints must be exactly {', '.join(JOINT_NAMES)} (missing {missing}, unexpected {extra})")
        return {n: v[n] for n in JOINT_NAMES}

    @model_validator(mode="after")
    def _consistent(self) -> "Rig":
        chain = list(self.kinematics.sample_chain) + list(self.kinematics.light_chain)
        if sorted(chain) != sorted(JOINT_NAMES):
            raise ValueError(
                f"kinematics: sample_chain + light_chain must name each of {', '.join(JOINT_NAMES)} once, got {chain}"
            )
        axes = [j.gcode_axis for j in self.joints.values()]
        if len(set(axes)) != len(axes):
            raise ValueError(f"joints: gcode_axis letters must be distinct, got {axes}")
        light_joint = self.joints[self.kinematics.light_chain[0]]
        a, b = light_joint.axis, tuple(_unit(self.light.arm_axis))
        if abs(sum(x * y for x, y in zip(a, b)) - 1.0) > 1e-9:
            raise ValueError(
                f"light.arm_axis {self.light.arm_axis} must point the same way as "
                f"joints.{self.kinematics.light_chain[0]}.rotation_axis {light_joint.rotation_axis}"
            )
        return self

    @property
    def path(self) -> Path | None:
        return self._path

    @property
    def sha256(self) -> str:
        """SHA-256 (hex) of the rig file's bytes, so a plan names the exact rig it is for."""
        return self._sha256

    @property
    def light_joint(self) -> str:
        return self.kinematics.light_chain[0]

    @property
    def min_light_angle_deg(self) -> float:
        """Smallest light-to-camera angle: the lens clearance or the arm's reach, whichever binds."""
        j = self.joints[self.light_joint]
        return max(self.light.min_separation_deg, j.target_range_deg[0])

    @property
    def max_light_angle_deg(self) -> float:
        return self.joints[self.light_joint].target_range_deg[1]


# --- loading -------------------------------------------------------------------------


def parse_rig(text: str | bytes, path: Path) -> Rig:
    """Validate rig YAML text; `path` is used in error messages and recorded on the Rig."""
    raw = text if isinstance(text, bytes) else text.encode()
    rig = validate_yaml(raw, path, Rig, what="rig file")
    rig._path = path
    rig._sha256 = hashlib.sha256(raw).hexdigest()
    return rig


def load_rig(path: str | Path | None = None) -> Rig:
    """Load and validate a rig file (default: calibration/rigs/azari2017.yaml).

    Raises `ConfigError` naming the file, the key path and the line.
    """
    p = Path(path) if path is not None else DEFAULT_RIG_PATH
    rig = parse_rig(read_bytes(p, "rig file"), p)
    rig._path = p.resolve()  # plans record where the rig file is, whatever the cwd was
    return rig
