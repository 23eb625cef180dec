"""What a calibration session does: the targets the technician places, the rig poses
shot with each, the frames per pose.

Geometry needs the ChArUco board seen at varied orientations across the frame. Rather
than asking the technician to hold the board in a dozen poses (slow, and no two
calibrations alike), the board is clamped on the sample holder once and the rig tilts
it about both of its tilt axes (S1, S2) and turns it (S3): the same poses every time,
so calibrations made months apart are comparable. A second prompt has the holder put
back with its corner markers for one frame at the home pose, which places the camera
in the rig frame. Colour, flat and dark are one target each, at the home pose (the
holder facing the camera), lit from the light arm's lowest angle unless told otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from btfrig.errors import BtfrigError
from btfrig.rig import Rig

KINDS = ("geometry", "colour", "flat", "dark")

# Board tilts (S1, S2) and turns (S3), degrees. Tilts of 20–30° about both axes, with
# the turntable spreading the board's edges around the frame, determine the focal length
# and the distortion (Zhang 2000 needs non-parallel views); beyond ~35° the markers foreshorten.
GEOMETRY_POSES: tuple[tuple[float, float, float], ...] = (
    (0, 0, 0), (25, 0, 0), (-25, 0, 30), (0, 25, 60), (0, -25, 90), (20, 20, 120),
    (-20, 20, 150), (20, -20, 200), (-20, -20, 250), (30, 0, 300),
)

MESSAGES = {
    "charuco": "Clamp the ChArUco board on the sample holder, printed side towards the camera; "
               "keep the lamp on and the room lights as for a session.",
    "home": "Take the board off and put the sample holder back, its four corner markers uncovered.",
    "white": "Clamp the white card on the sample holder, facing the camera (nothing else in the holder).",
    "colorchecker": "Clamp the ColorChecker on the sample holder in place of the white card, facing the camera.",
    "dark": "Put the lens cap on the camera (leave the exposure as it is for sessions).",
}


class PlanError(BtfrigError):
    """A calibration plan that cannot be made for this rig."""


@dataclass(frozen=True)
class Step:
    """One target placed: the prompt, the role its frames play (the --frames sub-folder
    name), the poses (joint degrees by joint id) and frames per pose, the lamp."""

    role: str
    message: str
    poses: tuple[dict[str, float], ...]
    frames_per_pose: int = 1
    light_on: bool = True

    @property
    def shots(self) -> int:
        return len(self.poses) * self.frames_per_pose


@dataclass(frozen=True)
class CalibrationPlan:
    kind: str
    steps: tuple[Step, ...]
    light_deg: float
    options: dict = field(default_factory=dict)

    @property
    def shots(self) -> int:
        return sum(s.shots for s in self.steps)

    def describe(self) -> dict:
        return {"kind": self.kind, "light_deg": self.light_deg, "shots": self.shots,
                "steps": [{"role": s.role, "message": s.message, "poses": [dict(p) for p in s.poses],
                           "frames_per_pose": s.frames_per_pose} for s in self.steps]}


def _pose(rig: Rig, sample: tuple[float, float, float], light_deg: float) -> dict[str, float]:
    chain = rig.kinematics.sample_chain
    pose = {j: 0.0 for j in rig.joints}
    for jid, deg in zip(chain, sample):
        pose[jid] = float(deg)
    pose[rig.light_joint] = float(light_deg)
    for jid, deg in pose.items():
        travel = rig.joints[jid].travel_deg
        if not travel.min <= deg <= travel.max:
            raise PlanError(f"calibration pose {jid}={deg:g}° is outside {jid}'s travel "
                            f"{travel.min:g}..{travel.max:g}° in rig file {rig.path}")
    return pose


def plan_for(kind: str, rig: Rig, *, light_deg: float | None = None, frames: int | None = None,
             geometry_poses=GEOMETRY_POSES) -> CalibrationPlan:
    """The plan of one calibration kind on `rig`. `frames`: white cards or darks to average
    (default 2 and 4), or ChArUco poses to use (default all of `geometry_poses`)."""
    if kind not in KINDS:
        raise PlanError(f"calibration kind {kind!r}: expected one of {', '.join(KINDS)}")
    light = rig.min_light_angle_deg if light_deg is None else float(light_deg)
    if frames is not None and frames < 1:
        raise PlanError(f"--shots must be at least 1, got {frames}")
    home = _pose(rig, (0.0, 0.0, 0.0), light)
    if kind == "geometry":
        chosen = tuple(geometry_poses[:frames] if frames else geometry_poses)
        board = Step("charuco", MESSAGES["charuco"], tuple(_pose(rig, p, light) for p in chosen))
        steps = (board, Step("home", MESSAGES["home"], (home,)))
    elif kind == "flat":
        steps = (Step("white", MESSAGES["white"], (home,), frames_per_pose=frames or 2),)
    elif kind == "colour":
        steps = (Step("colorchecker", MESSAGES["colorchecker"], (home,), frames_per_pose=frames or 1),)
    else:
        # The lamp stays on: behind a lens cap it changes nothing, and a cap left off then
        # shows as light in the frames, which the dark part refuses (a dark lab would hide it).
        steps = (Step("dark", MESSAGES["dark"], (home,), frames_per_pose=frames or 4),)
    return CalibrationPlan(kind, steps, light)
