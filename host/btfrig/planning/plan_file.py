"""Plan files: an ordered list of captures with the joint steps that reach them.

A plan describes itself: the rig file it was made for (path and SHA-256), the scheme,
the coincidence policy and, per capture, the requested, target and achieved
directions, the policy's action, the joint degrees and integer microsteps and the
estimated move time. Pairs that could not be planned are listed with the reason.

A plan carries its own identity next to the rig's: `plan_sha256`, the SHA-256 of its
content in a canonical form (`content_sha256`: every key but `plan_sha256` itself, as
compact JSON with sorted keys), so it names the plan whatever the file's layout
(JSON or hand-written YAML, spacing, key order). `save_plan` stamps it and `load_plan`
refuses a file whose content no longer matches it, so a session can pin both the rig
and the plan it ran.

Saved as YAML in JSON layout (one capture a line; JSON is YAML, and the json module
reads the 6561 captures of the full set far faster than PyYAML), atomically
(temporary file, fsync, rename), so a crash never leaves a half-written plan behind.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator

from btfrig.atomic_file import write_atomic
from btfrig.config_yaml import dump_json_yaml, read_bytes, validate_json_or_yaml, yaml_key_lines
from btfrig.errors import ConfigError
from btfrig.planning import joint_steps
from btfrig.rig import JOINT_NAMES, Rig

PLAN_FORMAT = "btfrig-plan/1"
MAX_PLAN_BYTES = 256 << 20  # the full Bonn set is about 4 MB; MAX_PRODUCT_PAIRS captures stay below this
Sha256 = Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]


# A step count the firmware can hold (int32); load_plan refuses anything beyond, and
# Plan.check_rig refuses a step outside the rig's target range.
Steps = Annotated[int, Field(strict=True, ge=-(2**31), le=2**31 - 1)]
Index = Annotated[int, Field(strict=True, ge=0, le=10_000_000)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Directions(_Model):
    """A light and view direction pair, Bonn convention, degrees."""

    theta_i: float
    phi_i: float
    theta_o: float
    phi_o: float

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.theta_i, self.phi_i, self.theta_o, self.phi_o)


def _s1_to_s4(v: dict) -> dict:
    if set(v) != set(JOINT_NAMES):
        raise ValueError(f"must have exactly the keys {', '.join(JOINT_NAMES)}, got {sorted(v)}")
    return {n: v[n] for n in JOINT_NAMES}


class Capture(_Model):
    """One photograph: where to put the joints and what it shows."""

    index: Index
    light_index: Index  # position of the light direction in the light scheme
    view_index: Index  # position of the view direction in the view scheme
    requested: Directions  # as the scheme asks
    target: Directions  # what the rig aims at (requested, or moved by the policy)
    achieved: Directions  # forward kinematics of the integer steps
    action: Literal["none", "shifted"]
    angle_error_deg: float  # larger of the light and view angles between target and achieved
    joint_deg: dict[str, float]  # degrees OF the integer steps (exact ratio), S1..S4
    steps: dict[str, Steps]  # absolute microsteps, the truth of the pose, S1..S4
    move_time_s: float  # move from the previous pose (or the start), settle included

    @field_validator("joint_deg", "steps")
    @classmethod
    def _joint_keys(cls, v: dict) -> dict:
        return _s1_to_s4(v)


class Dropped(_Model):
    """A scheme pair that is not in the plan, and why."""

    light_index: Index
    view_index: Index
    requested: Directions
    reason: Literal["coincident", "too_close_to_lens", "out_of_travel", "singular"]
    joint: str | None = None
    detail: str


class Processing(_Model):
    """How the dataset's frames are to be processed, when the plan asks for other than
    the default (`btfrig process`'s --size 1024, tiles of 256): the sampling study's
    BTF-R halves the texture resolution (docs/study.md)."""

    size: Annotated[int, Field(strict=True, ge=16, le=16384)]  # normtexture side, texels
    tile_size: Annotated[int, Field(strict=True, ge=16, le=16384)]  # the tileable crop's side
    reason: Annotated[str, Field(max_length=2000)] = ""


class Plan(_Model):
    format: Literal["btfrig-plan/1"] = PLAN_FORMAT
    rig_name: str
    rig_path: str
    rig_sha256: Sha256
    plan_sha256: Sha256 | None = None  # content_sha256(); stamped by the planner and save_plan
    scheme: str
    light_scheme: str
    view_scheme: str
    scheme_note: str = ""
    policy: Literal["skip", "shift"]
    approach: Literal["from_below"] = "from_below"  # backlash: every axis ends moving positive
    start_steps: dict[str, Steps]
    captures: list[Capture]
    skipped: list[Dropped]
    unreachable: list[Dropped]
    motion_time_s: float  # our order, settle included
    naive_motion_time_s: float  # light-major lexicographic order, same model
    capture_time_s: float  # exposure + card write, all captures
    total_time_s: float  # motion + capture
    max_angle_error_deg: float
    angle_error_bound_deg: float  # what half a microstep per joint allows
    processing: Processing | None = None  # absent: the processing defaults

    _path: Path | None = PrivateAttr(default=None)  # the file load_plan read, for error messages

    def __eq__(self, other: object) -> bool:
        # The same plan wherever it was read from: compare the fields, not where it came from.
        return isinstance(other, Plan) and self.__dict__ == other.__dict__

    __hash__ = None  # type: ignore[assignment]  (mutable, like any pydantic model)

    @field_validator("start_steps")
    @classmethod
    def _joint_keys(cls, v: dict) -> dict:
        return _s1_to_s4(v)

    def check_rig(self, rig: Rig) -> None:
        """Raise ConfigError unless `rig` is the very rig file this plan was made for and
        every step target lies in its joint's target range (`joint_steps.target_steps`)."""
        if rig.sha256 != self.rig_sha256:
            raise ConfigError(
                f"plan for rig {self.rig_path} (sha256 {self.rig_sha256[:12]}...) does not match rig file "
                f"{rig.path} (sha256 {rig.sha256[:12]}...): plan again for this rig"
            )
        ranges = {n: joint_steps.target_steps(rig.joints[n]) for n in JOINT_NAMES}
        poses = [("start_steps", self.start_steps)] + [(f"captures[{i}].steps", c.steps) for i, c in enumerate(self.captures)]
        for where, steps in poses:
            for n, s in steps.items():
                lo, hi = ranges[n]
                if not lo <= s <= hi:
                    raise ConfigError(
                        f"{self._where(where, n)}: {s} steps is outside the joint's target range [{lo}, {hi}] "
                        f"on rig {rig.path} (travel_deg less the backlash room): plan again for this rig")

    def _where(self, key: str, joint: str) -> str:
        """`FILE:LINE: key.joint` for a plan read from a file, `plan: key.joint` otherwise."""
        if self._path is None:
            return f"plan: {key}.{joint}"
        path_keys: tuple = tuple(int(p) if p.isdigit() else p for p in key.replace("[", ".").replace("]", "").split("."))
        try:
            line = yaml_key_lines(read_bytes(self._path, "plan file", max_bytes=MAX_PLAN_BYTES)).get(path_keys + (joint,))
        except (ConfigError, ValueError, yaml.YAMLError):
            line = None  # the file changed or went away since it was loaded: name it without a line
        return f"{self._path}{f':{line}' if line else ''}: {key}.{joint}"

    def content_sha256(self) -> str:
        """SHA-256 (hex) of the plan's content: every key but `plan_sha256`, canonical JSON."""
        content = self.dumped()
        del content["plan_sha256"]
        text = json.dumps(content, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def dumped(self) -> dict:
        """The plan as JSON data; without `processing` when it is absent, so a plan that
        asks nothing of processing is the same file (and hash) as before that key."""
        content = self.model_dump(mode="json")
        if content.get("processing") is None:
            content.pop("processing", None)
        return content

    def stamped(self) -> "Plan":
        """This plan with `plan_sha256` set to its content's hash."""
        self.plan_sha256 = self.content_sha256()
        return self

    @property
    def shifted(self) -> list[Capture]:
        return [c for c in self.captures if c.action == "shifted"]

    def summary(self) -> dict:
        """The figures `btfrig plan --json` prints."""
        return {
            "scheme": self.scheme,
            "policy": self.policy,
            "rig": self.rig_path,
            "rig_sha256": self.rig_sha256,
            "plan_sha256": self.plan_sha256,
            "captures": len(self.captures),
            "skipped": len(self.skipped),
            "shifted": len(self.shifted),
            "unreachable": len(self.unreachable),
            "motion_time_s": round(self.motion_time_s, 3),
            "naive_motion_time_s": round(self.naive_motion_time_s, 3),
            "motion_time_ratio": round(self.motion_time_s / self.naive_motion_time_s, 4) if self.naive_motion_time_s else None,
            "capture_time_s": round(self.capture_time_s, 3),
            "total_time_s": round(self.total_time_s, 3),
            "max_angle_error_deg": self.max_angle_error_deg,
            "angle_error_bound_deg": self.angle_error_bound_deg,
            "unreachable_reasons": _count(d.reason for d in self.unreachable),
        }


def _count(items) -> dict[str, int]:
    out: dict[str, int] = {}
    for it in items:
        out[it] = out.get(it, 0) + 1
    return out


def save_plan(plan: Plan, path: str | Path) -> None:
    """Write the plan atomically as YAML in JSON layout, one capture a line.

    Any YAML parser reads it (JSON is YAML); `load_plan` reads it through the json
    module, which for the full Bonn set is a hundred times faster than PyYAML.
    """
    plan.stamped()
    write_atomic(path, dump_json_yaml(plan.dumped()).encode(), parents=True)


def load_plan(path: str | Path) -> Plan:
    """Read and validate a plan file (JSON-layout or hand-written YAML).

    Raises ConfigError naming file, key path and line, also when the content does not
    match the plan's own `plan_sha256` (the file was changed after it was planned).
    """
    p = Path(path)
    raw = read_bytes(p, "plan file", max_bytes=MAX_PLAN_BYTES)
    plan = validate_json_or_yaml(raw, p, Plan, what="plan file")
    if plan.plan_sha256 is None:
        raise ConfigError(f"{p}: plan_sha256: missing key: the plan carries no identity of its own; plan again")
    actual = plan.content_sha256()
    if plan.plan_sha256 != actual:
        line = yaml_key_lines(raw).get(("plan_sha256",))
        raise ConfigError(
            f"{p}{f':{line}' if line else ''}: plan_sha256: {plan.plan_sha256[:12]}... does not match the plan's "
            f"content (sha256 {actual}): the file was changed after planning; plan again")
    plan._path = p
    return plan
