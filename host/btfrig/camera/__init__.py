"""A real camera at the bench through libgphoto2 (python-gphoto2, ``btfrig[gphoto]``).

- `connection`: open a camera (auto-detected, or a model and port), read its
  configuration and card, list and download files, fire it over USB;
- `settings`: its settings read from the configuration or a RAW's EXIF, and the camera
  check before the first move;
- `tether`: the session's frame source that downloads every new RAW into the dataset.

`camera_check` is the check as the CLI, the session and ``GET /api/camera`` run it.
docs/camera.md is the technician's side: the D750's set-up and what each message means.
"""

from __future__ import annotations

from .connection import CONFIG_FILE, CameraError, CameraLost, GPhoto2Camera, open_camera, parse_camera_arg
from .settings import CameraSettings, CheckItem, Expected, check_settings, refused, settings_from_config, \
    settings_from_exif

TRIGGERS = ("firmware-ir", "host-usb")


def expected_for(rig, *, frames: int, session_s: float | None = None) -> Expected:
    """What a session on `rig` needs from its camera (the rig file's camera section)."""
    cam = rig.camera
    return Expected(shutter_s=float(cam.exposure_s), frames=int(frames), iso=getattr(cam, "iso", None),
                    aperture_f=getattr(cam, "aperture_f", None), session_s=session_s)


def camera_check(camera: GPhoto2Camera, want: Expected) -> tuple[CameraSettings, list[CheckItem]]:
    """Reads the camera's settings and card, and checks them against `want`."""
    settings = settings_from_config(camera.config_values(), free_bytes=camera.free_bytes())
    return settings, check_settings(settings, want)


class CameraCheckRefused(CameraError):
    """The camera check refused the camera; the message lists what to change on it."""


def check_before_session(frames, rig, *, frames_needed: int, spec: dict, say=None) -> list[CheckItem]:
    """The camera check before a session's first move, as the CLI and the daemon run it.

    Reads the settings of `frames.camera` (a `TetheredCamera`'s) against what the rig
    file and `frames_needed` shots need; `say` (optional) is told every item that is
    not ``ok``. A refusal closes the camera and raises `CameraCheckRefused`; otherwise
    the reading goes into the device record `spec["camera"]` (the journal and the
    manifest keep it) and the frame source learns the settings every frame must carry.
    """
    settings, items = camera_check(frames.camera, expected_for(rig, frames=frames_needed))
    for item in items:
        if say is not None and item.level != "ok":
            say(item)
    bad = refused(items)
    if bad:
        frames.close()
        raise CameraCheckRefused(f"camera check refused {frames.camera.model}: " + "; ".join(i.message for i in bad))
    spec["camera"] = {**spec["camera"], **check_report(frames.camera, settings, items)}
    frames.expect(settings)
    return items


def check_report(camera: GPhoto2Camera, settings: CameraSettings, items: list[CheckItem]) -> dict:
    """The check as one JSON-able record (the manifest's and ``GET /api/camera``'s)."""
    return {"model": camera.model, "port": camera.port, "settings": settings.as_dict(),
            "check": [i.as_dict() for i in items], "refused": bool(refused(items))}


__all__ = [
    "CONFIG_FILE", "CameraCheckRefused", "CameraError", "CameraLost", "CameraSettings", "CheckItem", "Expected", "GPhoto2Camera",
    "TRIGGERS", "camera_check", "check_before_session", "check_report", "check_settings", "expected_for", "open_camera",
    "parse_camera_arg", "refused", "settings_from_config", "settings_from_exif",
]
