"""What the synthetic camera looks at: the sample on its holder, or a calibration target.

`parse_scene` reads the `scene ...` control command of `btfrig sim serve`
(docs/simulator.md), so a test can answer a calibration prompt ("place the ChArUco
board", "put the lens cap on") by changing what the camera renders:

    scene sample                                  the sample on the holder (the default)
    scene charuco rx=20 ry=-10 z=0.05             a free-standing board at that pose
    scene charuco holder                          the board clamped to the holder
    scene colorchecker | scene white [POSE]       the other targets, posed the same way
    scene dark                                    the lens cap: no light at all

A pose is a rotation rx, ry, rz in degrees (Rx·Ry·Rz, `camera.rotation_xyz`) and an
offset x, y, z in metres from the sample's centre, each 0 unless given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from btfrig.errors import BtfrigError

KINDS = ("sample", "charuco", "colorchecker", "white", "dark")
POSE_KEYS = ("rx", "ry", "rz", "x", "y", "z")


class SceneError(BtfrigError):
    """A `scene` command the camera cannot follow."""


@dataclass(frozen=True)
class Scene:
    """A scene request: `kind`, and for a target its pose or `holder` (clamped to it)."""

    kind: str = "sample"
    holder: bool = False
    pose: dict[str, float] = field(default_factory=dict)  # rx, ry, rz (deg), x, y, z (m)

    def describe(self) -> dict:
        """The scene as a plain dict (for events and the DNG's metadata)."""
        out: dict = {"kind": self.kind}
        if self.holder:
            out["holder"] = True
        if self.pose:
            out["pose"] = dict(self.pose)
        return out


def parse_scene(words: list[str]) -> Scene:
    """`scene` command words after the word `scene` -> Scene; SceneError names the bad word."""
    if not words:
        raise SceneError(f"scene: give one of {', '.join(KINDS)}")
    kind, rest = words[0], words[1:]
    if kind not in KINDS:
        raise SceneError(f"scene: unknown scene {kind!r} (expected one of {', '.join(KINDS)})")
    if kind in ("sample", "dark") and rest:
        raise SceneError(f"scene {kind}: takes no pose, got {' '.join(rest)!r}")
    holder = False
    pose: dict[str, float] = {}
    for word in rest:
        if word == "holder":
            holder = True
            continue
        key, eq, value = word.partition("=")
        if not eq or key not in POSE_KEYS:
            raise SceneError(f"scene {kind}: {word!r} is not holder or KEY=VALUE with KEY in {', '.join(POSE_KEYS)}")
        if key in pose:
            raise SceneError(f"scene {kind}: {key} given twice")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not math.isfinite(number):
            raise SceneError(f"scene {kind}: {key}={value!r} is not a finite number")
        pose[key] = number
    if holder and pose:
        raise SceneError(f"scene {kind}: give either holder or a pose, not both")
    return Scene(kind, holder, pose)
