"""`btfrig camera status|config|capture`: the camera at the bench, through libgphoto2.

`status` runs the camera check a session runs before its first move (docs/camera.md
says what each line means) and exits 2 when the camera would be refused; `config`
prints the camera's configuration as libgphoto2 names it; `capture` fires the camera
from the host over USB and downloads the frame. `--camera gphoto2` takes the first
camera libgphoto2 finds; `gphoto2:MODEL@PORT` names one (e.g. the simulator's card:
`gphoto2:Directory Browse@disk:DIR`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from btfrig.errors import BtfrigError

EXIT_REFUSED = 2


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("camera", help="the camera through libgphoto2: check, config, capture",
                              description=__doc__)
    p.add_argument("action", choices=("status", "config", "capture"))
    p.add_argument("--camera", default="gphoto2", metavar="gphoto2[:MODEL[@PORT]]",
                   help="which camera (default: the first libgphoto2 finds)")
    p.add_argument("--rig", metavar="FILE", help="status: the rig file the settings must match (default: the plan's, "
                                                 "else calibration/rigs/azari2017.yaml)")
    p.add_argument("--plan", metavar="PLAN", help="status: the plan whose frames must fit on the card")
    p.add_argument("--out", metavar="DIR", default=".", help="capture: where the frame is downloaded (default .)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from btfrig.camera import CameraError, open_camera, parse_camera_arg

    try:
        camera = open_camera(parse_camera_arg(args.camera))
    except CameraError as exc:
        return _error(exc)
    try:
        if args.action == "status":
            return _status(camera, args)
        if args.action == "config":
            values = camera.config_values()
            if args.json:
                print(json.dumps({"model": camera.model, "port": camera.port, "config": values}))
            else:
                for name in sorted(values):
                    print(f"{name} = {values[name]}")
            return 0
        return _capture(camera, args)
    except BtfrigError as exc:
        return _error(exc)
    finally:
        camera.close()


def _error(exc: Exception) -> int:
    print(f"btfrig camera: error: {' '.join(str(exc).split())}", file=sys.stderr)
    return 1


def _status(camera, args: argparse.Namespace) -> int:
    from btfrig.camera import camera_check, check_report, expected_for
    from btfrig.planning.plan_file import load_plan
    from btfrig.rig import load_rig

    plan = load_plan(args.plan) if args.plan else None
    rig = load_rig(args.rig or (plan.rig_path if plan else None))
    frames = len(plan.captures) if plan else 0
    settings, items = camera_check(camera, expected_for(rig, frames=frames))
    report = check_report(camera, settings, items)
    if args.json:
        print(json.dumps(report))
    else:
        print(f"camera: {camera.model} at {camera.port or 'usb (auto)'}")
        for item in items:
            print(f"  {item.level.upper():6} {item.message}")
        print("camera check: " + ("REFUSED -- change the camera as said above" if report["refused"] else "ok"))
    return EXIT_REFUSED if report["refused"] else 0


def _capture(camera, args: argparse.Namespace) -> int:
    import gphoto2 as gp

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        folder, name = camera.trigger()
    except gp.GPhoto2Error as exc:
        raise BtfrigError(f"{camera.model} cannot be fired from the host over USB ({exc}); use the rig's IR "
                          "shutter (`btfrig rig shutter`)") from None
    path = camera.download(folder, name, out)
    if args.json:
        print(json.dumps({"camera_file": f"{folder.rstrip('/')}/{name}", "file": str(path)}))
    else:
        print(f"captured {folder.rstrip('/')}/{name} -> {path}")
    return 0
