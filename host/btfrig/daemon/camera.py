"""The daemon's camera (``btfrig serve --camera gphoto2[:MODEL[@PORT]]``): the check
before a session starts, its frame source, and what ``GET /api/camera`` answers.

While a session runs, the camera is that session's (its frame source holds it open):
``GET /api/camera`` then answers the check the session ran before its first move, as
its journal has it, and does not open the camera a second time.
"""

from __future__ import annotations

from btfrig.errors import BtfrigError


class CameraRefused(BtfrigError):
    """The camera check refused the camera (the message lists what to change)."""


def session_frames(spec: dict, dataset, frames_dir, options) -> object:
    """The frame source of a session the daemon starts: with a camera in `spec`, the
    checked tethered camera (CameraRefused otherwise); else the folder `frames_dir`."""
    from btfrig.camera import CameraError, check_before_session, open_camera
    from btfrig.camera.tether import TetheredCamera
    from btfrig.session import WatchedFolder, plan_shots

    if not spec.get("camera"):
        return WatchedFolder(frames_dir)
    try:
        frames = TetheredCamera(open_camera(spec["camera"]), dataset.incoming)
    except CameraError as exc:
        raise CameraRefused(str(exc)) from None
    rig, plan = dataset.load()
    darks = dataset.state().darks if dataset.journal_path.exists() else options.darks
    try:
        check_before_session(frames, rig, frames_needed=len(plan_shots(plan, darks=darks)), spec=spec)
    except CameraError as exc:  # refused: what to change on the camera
        raise CameraRefused(str(exc)) from None
    options.frame_retries = 1  # a camera that gave no frame is retaken once, then asked why
    return frames


def camera_status(daemon) -> dict:
    """``GET /api/camera``: the camera check now (or the running session's)."""
    from btfrig.camera import CameraError, camera_check, check_report, expected_for, open_camera

    cam = daemon.spec.get("camera")
    out: dict = {"configured": bool(cam), "busy_with_session": daemon.running_session_id(), "model": None,
                 "port": None, "trigger": cam.get("trigger") if cam else None, "settings": None, "check": [],
                 "refused": None, "error": None}
    if not cam:
        out["error"] = "the daemon runs without a camera (start it with --camera gphoto2)"
        return out
    running = out["busy_with_session"]
    if running:  # the session holds the camera: its check, as its journal has it
        from btfrig.session import read_journal

        starts = [r for r in read_journal(daemon.data_dir / running / "journal.jsonl").records
                  if r.get("type") == "start"]
        if starts:
            out.update({k: v for k, v in ((starts[-1].get("device") or {}).get("camera") or {}).items() if k in out})
        return out
    try:
        camera = open_camera(cam)
    except CameraError as exc:
        out["error"] = str(exc)
        return out
    try:
        settings, items = camera_check(camera, expected_for(daemon.rig, frames=0))
        out.update({k: v for k, v in check_report(camera, settings, items).items() if k in out})
    except CameraError as exc:
        out["error"] = str(exc)
    finally:
        camera.close()
    return out
