"""`btfrig calibrate geometry|colour|flat|dark`: one part of a calibration, shot now or from frames.

    btfrig calibrate KIND --device PORT|sim --out CALIBRATION_DIR [--incoming DIR]
    btfrig calibrate KIND --frames FRAMES  --out CALIBRATION_DIR

With --device, a short session: the rig homes, then the technician is asked to place
each target (ChArUco board clamped on the holder, then the holder back; white card;
ColorChecker; lens cap) and confirms with Enter (q aborts). The rig moves and shoots;
the frames go into CALIBRATION_DIR/frames/ROLE/ and the part is made from them. With a
PORT, the camera's files arrive in --incoming DIR (a tethering tool's download folder).
`--device sim` starts a simulated rig and camera; at each prompt, type a simulator
control command such as `scene charuco holder` to put the target in front of its camera
(docs/simulator.md), then Enter.

With --frames, the part is made from frames shot before, in sub-folders by role:
`charuco/` (the board in several poses) and `home/` (the holder at the home pose) for
geometry; `white/` for flat; `colorchecker/` for colour; `dark/` for dark.

Colour is measured relative to the white card: calibrate flat first. The result and its
quality figures go into CALIBRATION_DIR (docs/processing.md); a part that is not good
enough is refused with the reason (exit status 1), and nothing is written.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from btfrig.errors import BtfrigError

PARTS = ("geometry", "colour", "flat", "dark")
EXIT_REFUSED, EXIT_ERROR = 1, 2


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("calibrate", help="make one part of a calibration (geometry, colour, flat, dark): "
                                                "shoot it now (--device) or from frames (--frames)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("part", choices=PARTS)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--device", metavar="PORT|sim", help="shoot the part now on this board, or `sim`")
    source.add_argument("--frames", type=Path, metavar="FRAMES", help="folder of the part's frames (sub-folders by role)")
    p.add_argument("--out", required=True, type=Path, metavar="CALIBRATION_DIR")
    p.add_argument("--rig", default=None, metavar="FILE", help="rig file (default: the standard rig)")
    p.add_argument("--incoming", type=Path, metavar="DIR", help="with a PORT: the folder the camera's files arrive in")
    p.add_argument("--firmware", metavar="ELF", help="with --device sim: run this firmware ELF in simavr (default: the twin)")
    p.add_argument("--sim-option", action="append", default=[], metavar="ARG",
                   help="with --device sim: one more argument for `btfrig sim serve` (repeatable)")
    p.add_argument("--shots", type=int, metavar="N",
                   help="with --device: board poses (geometry, default 10), white cards (2), charts (1) or darks (4)")
    p.add_argument("--frame-timeout", type=float, default=120.0, metavar="S",
                   help="with --device: seconds a shot waits for its frame (default 120)")
    p.add_argument("--white-albedo", type=float, default=0.9, help="the white card's reflectance (default 0.9)")
    p.add_argument("--light-deg", type=float, default=None, help="light arm angle of the white card and chart frames (default: its smallest)")
    p.add_argument("--json", action="store_true", help="print the part's quality figures as one JSON object")
    p.set_defaults(func=run)


def _frames_by_role(folder: Path) -> dict[str, list[Path]]:
    if not folder.is_dir():
        raise BtfrigError(f"{folder}: no such frames folder")
    return {d.name: sorted(p for p in d.glob("*") if p.is_file() and not p.name.startswith("."))
            for d in folder.iterdir() if d.is_dir()}


def _report(args: argparse.Namespace, path: Path, figures: dict) -> None:
    if args.json:
        print(json.dumps({"part": args.part, "file": str(path), **figures}))
    else:
        shown = {k: v for k, v in figures.items() if not isinstance(v, list) or len(v) <= 3}
        print(f"{args.part}: wrote {path}: " + ", ".join(f"{k} {v}" for k, v in shown.items()))


def run(args: argparse.Namespace) -> int:
    from btfrig.calibrating import make_part
    from btfrig.rig import load_rig

    rig = load_rig(args.rig) if args.rig else load_rig()
    if args.device is None:
        path, figures = make_part(args.part, _frames_by_role(args.frames), args.out, rig, light_deg=args.light_deg,
                                  albedo=args.white_albedo, where=str(args.frames))
        _report(args, path, figures)
        return 0
    try:
        return _session(args, rig)
    except BtfrigError as exc:
        print(f"btfrig calibrate {args.part}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_ERROR


def _session(args: argparse.Namespace, rig) -> int:
    from btfrig.calibrating import CalibrationRunner, ConsolePrompter, plan_for
    from btfrig.calibrating.parts import check_ready
    from btfrig.session import WatchedFolder
    from btfrig.session.device import PortDevice, SimDevice, device_spec

    plan = plan_for(args.part, rig, light_deg=args.light_deg, frames=args.shots)
    check_ready(args.part, args.out)  # before the rig moves: colour needs the flat field
    if args.device != "sim" and (args.firmware or args.sim_option):
        raise BtfrigError("--firmware and --sim-option go with --device sim")
    if args.device != "sim" and args.incoming is None:
        raise BtfrigError(f"--device {args.device}: say where the camera's files arrive with --incoming DIR")
    with tempfile.TemporaryDirectory(prefix="btfrig-calibrate-") as tmp:
        spec = device_spec(args.device, firmware=args.firmware,
                           frames=args.incoming if args.device != "sim" else Path(tmp) / "incoming")
        if spec["kind"] == "sim":
            device = SimDevice(spec, rig_file=rig.path, frames_dir=Path(spec["frames"]), extra_args=args.sim_option,
                               control=True)

            def control(line: str) -> str:
                ack = device.control(line)
                return f"simulator: {ack['command']}: ok"

            prompter = ConsolePrompter(on_line=control)
        else:
            device = PortDevice(spec)
            prompter = ConsolePrompter()
        try:
            prompter.say(f"calibrate {args.part}: {plan.shots} frames in {len(plan.steps)} step(s), into {args.out}")
            runner = CalibrationRunner(plan, rig, connect=device.connect, frames=WatchedFolder(device.frames_dir),
                                       out=args.out, prompter=prompter, frame_timeout_s=args.frame_timeout,
                                       albedo=args.white_albedo)
            result = runner.run()
        finally:
            device.close()
    if args.part == "dark":
        prompter.say("Take the lens cap off the camera.")
    if result.refused:
        print(f"btfrig calibrate {args.part}: refused: {result.refused}", file=sys.stderr)
        if args.json:
            print(json.dumps({"part": args.part, "file": None, "refused": result.refused}))
        return EXIT_REFUSED
    _report(args, result.file, result.figures)
    return 0
