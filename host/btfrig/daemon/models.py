"""The bodies the REST API takes and gives, as pydantic models (they make its OpenAPI schema).

Every request body forbids unknown fields, so a misspelt field is a 422 that names it
rather than an option silently ignored.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from btfrig.planning.schemes import SchemeFile

from .names import NAME_MAX, NAME_PATTERN, RESERVED, name_problem

JointId = Literal["S1", "S2", "S3", "S4"]
# The rig file bounds every joint's travel; this only keeps absurd numbers out of the API.
Degrees = Annotated[float, Field(ge=-3600.0, le=3600.0, allow_inf_nan=False)]
Steps = Annotated[int, Field(ge=-(2**31), le=2**31 - 1)]


def _valid_name(name: str) -> str:
    problem = name_problem(name)
    if problem:
        raise ValueError(problem)
    return name


# One rule for every name (names.py): the pattern is in the schema, the taken words are checked.
Name = Annotated[str, Field(min_length=1, max_length=NAME_MAX, pattern=NAME_PATTERN,
                            description=f"letters, digits, '-', '_', single dots between them; not "
                                        f"{', '.join(sorted(RESERVED))}"),
                 AfterValidator(_valid_name)]
# A plan's scheme: a product name or LIGHT:VIEW, each side a named scheme or one sent in `schemes`.
SchemeSpec = Annotated[str, Field(min_length=1, max_length=2 * NAME_MAX + 1,
                                  pattern=r"^[A-Za-z0-9_-]+(\.[A-Za-z0-9_-]+)*(:[A-Za-z0-9_-]+(\.[A-Za-z0-9_-]+)*)?$")]


class Body(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Problem(BaseModel):
    detail: str | list | dict


# --- meta ------------------------------------------------------------------------------
class Health(BaseModel):
    status: Literal["ok"]
    rig_connected: bool
    session: str | None


class Version(BaseModel):
    software: str
    api: str
    firmware: str | None = None


# --- rig -------------------------------------------------------------------------------
class JointState(BaseModel):
    id: JointId
    steps: int | None
    degrees: float | None
    endstop: bool | None = Field(None, description="true when the joint's end-stop is triggered; null where it has none")


class Holder(BaseModel):
    kind: Literal["session", "calibration", "bench"]
    id: str = Field(description="the session's or calibration's name, or the bench call (home, move, shutter...)")
    since: float = Field(description="Unix time the board was lent")


class RigStatus(BaseModel):
    device: str
    connected: bool = Field(description="the board answers: the daemon's bench link read it, or a holder has it")
    busy_with_session: str | None
    held_by: Holder | None = Field(None, description="who holds the board now (null: nobody, the bench is free)")
    owed_frames: int = Field(0, description="frames the camera still owes for shutters already fired; "
                                            "set aside before the next session or calibration starts")
    rig_name: str
    joints: list[JointState]
    light: bool | None = None


class CameraCheckItem(BaseModel):
    key: str
    level: Literal["ok", "warn", "refuse"]
    message: str


class CameraStatus(BaseModel):
    """The camera check (docs/camera.md): now, or the running session's before its first move."""

    configured: bool
    busy_with_session: str | None
    model: str | None
    port: str | None
    trigger: str | None
    settings: dict | None
    check: list[CameraCheckItem]
    refused: bool | None
    error: str | None


class MoveRequest(Body):
    """Move to absolute joint positions: give degrees or steps, for some or all joints."""

    degrees: dict[JointId, Degrees] | None = None
    steps: dict[JointId, Steps] | None = None


class LightRequest(Body):
    on: bool


class ShutterReply(BaseModel):
    shots: int | None = None
    lines: list[str] = []


# --- plans -----------------------------------------------------------------------------
class PlanRequest(Body):
    """A scheme is named, or sent in the request: never a file on the daemon's machine."""

    scheme: SchemeSpec = Field(description="full, btf-a, btf-b, btf-c, btf-r, or LIGHT:VIEW, each side one of "
                                           "ubo81, azari22, filipA, filipB or a name of `schemes`")
    policy: Literal["skip", "shift"] = "shift"
    schemes: Annotated[dict[Name, SchemeFile], Field(max_length=2)] | None = Field(
        None, description="user schemes by name, each the body of a scheme file (docs/sampling-schemes.md): "
                          "`name` and `directions` [{theta, phi}] or `rings` [{theta, phi_count, phi_start}]")


class PlanInfo(BaseModel):
    id: str
    summary: dict


class PlanCapture(BaseModel):
    index: int
    light: tuple[float, float]
    view: tuple[float, float]
    steps: dict[str, int]


class PlanDetail(PlanInfo):
    captures: list[PlanCapture]


# --- sessions --------------------------------------------------------------------------
class SessionRequest(Body):
    plan_id: Name
    name: Name | None = Field(None, description="the dataset folder's name inside --data (default: made from the date)")
    process: bool = Field(False, description="make textures while capturing, as `btfrig session run --process`")
    calibration: Name | None = Field(None, description="with process: the calibration in DATA/calibrations/ "
                                                       "(implies process; default: the one the dataset was processed with)")


class Fault(BaseModel):
    kind: str
    message: str
    action: str = ""


class Prompt(BaseModel):
    id: str
    message: str


class CaptureStatus(BaseModel):
    index: int
    light: tuple[float, float]
    view: tuple[float, float]
    status: Literal["pending", "current", "done"]


class SessionState(BaseModel):
    id: str
    state: str
    scheme: str = ""
    done: int
    total: int
    elapsed_s: float | None = None
    eta_s: float | None = None
    fault: Fault | None = None
    prompt: Prompt | None = None
    last_frame: str | None = None
    last_frame_capture: int | None = None
    process: bool = Field(False, description="textures are made while it captures (docs/sessions.md)")
    captures: list[CaptureStatus] | None = None


class CurrentSession(BaseModel):
    session: SessionState | None
    resumable: list[str] = Field([], description="unfinished datasets in --data that can be resumed")


# --- calibrations ----------------------------------------------------------------------
class CalibrationRequest(Body):
    kind: Literal["geometry", "colour", "flat", "dark"]
    name: Name | None = Field(None, description="the calibration's folder inside DATA/calibrations/ (default: the "
                                                "date); make flat before colour under the same name")
    light_deg: Annotated[float, Field(ge=0.0, le=180.0, allow_inf_nan=False)] | None = Field(
        None, description="light-arm angle for the targets (default: the arm's lowest)")
    shots: Annotated[int, Field(ge=1, le=50)] | None = Field(
        None, description="board poses (geometry, default 10), white cards (2), charts (1) or darks (4)")


class CalibrationState(BaseModel):
    id: str
    kind: str
    state: Literal["running", "done", "refused", "aborted", "failed"]
    out: str
    shots: int
    frames_shot: int
    prompt: Prompt | None = None
    figures: dict | None = Field(None, description="the part's quality figures once it is made")
    refused: str | None = Field(None, description="why the part was not good enough (nothing written)")
    error: str | None = None
    file: str | None = None


class CurrentCalibration(BaseModel):
    calibration: CalibrationState | None


class SceneRequest(Body):
    scene: Annotated[str, Field(min_length=1, max_length=200, pattern=r"^[A-Za-z0-9 .=_-]+$",
                                description="the simulator's scene words, e.g. `charuco holder` or `dark`")]


SIM_FAULT = (r"^(reset|stall [XYZAxyza] [0-9.]{1,8}|endstop [a-z_]{1,8} (open|closed|normal)"
             r"|uart (corrupt|drop) [0-9.]{1,8})$")


class SimFaultRequest(Body):
    fault: Annotated[str, Field(min_length=1, max_length=100, pattern=SIM_FAULT,
                                description="one of the simulated rig's faults (docs/simulator.md): `reset`, "
                                            "`stall AXIS FRACTION`, `endstop LABEL open|closed|normal`, "
                                            "`uart corrupt|drop RATE`")]


# --- datasets --------------------------------------------------------------------------
class DatasetInfo(BaseModel):
    id: str
    status: str
    captures: int
    frames: int


class Accepted(BaseModel):
    ok: bool = True
    detail: str = ""
