"""`btfrig calibrate geometry|colour|flat|dark`: a calibration part from calibration frames.

    btfrig calibrate geometry --frames FRAMES --out CALIBRATION_DIR
    btfrig calibrate flat     --frames FRAMES --out CALIBRATION_DIR [--white-albedo 0.9] [--light-deg A]
    btfrig calibrate colour   --frames FRAMES --out CALIBRATION_DIR   (after flat)
    btfrig calibrate dark     --frames FRAMES --out CALIBRATION_DIR

FRAMES holds the RAW frames the technician shot for that part, in sub-folders by role:
`charuco/` (the board in several poses) and `home/` (the holder at the home pose, all
joints at 0) for geometry; `white/` (the white card facing the camera at the sample,
lit from --light-deg) for flat; `colorchecker/` (the chart placed and lit like the card)
for colour; `dark/` (lens cap on, the session's exposure) for dark. The result and its
quality figures go into CALIBRATION_DIR (docs/calibration.md); a calibration that is
not good enough is refused with the reason, and nothing is written.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from btfrig.errors import BtfrigError

PARTS = ("geometry", "colour", "flat", "dark")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("calibrate", help="make one part of a calibration (geometry, colour, flat, dark) from its frames",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("part", choices=PARTS)
    p.add_argument("--frames", required=True, type=Path, metavar="FRAMES", help="folder of the part's frames (sub-folders by role)")
    p.add_argument("--out", required=True, type=Path, metavar="CALIBRATION_DIR")
    p.add_argument("--rig", default=None, metavar="FILE", help="rig file (default: the standard rig)")
    p.add_argument("--white-albedo", type=float, default=0.9, help="the white card's reflectance (default 0.9)")
    p.add_argument("--light-deg", type=float, default=None, help="light arm angle of the white card and chart frames (default: its smallest)")
    p.add_argument("--json", action="store_true", help="print the part's quality figures as one JSON object")
    p.set_defaults(func=run)


def _frames(folder: Path, role: str) -> list[Path]:
    d = folder / role
    files = sorted(p for p in d.glob("*") if p.is_file() and not p.name.startswith(".")) if d.is_dir() else []
    if not files:
        raise BtfrigError(f"{d}: no frames (the {role} frames of this calibration go there)")
    return files


def run(args: argparse.Namespace) -> int:
    from btfrig.processing import calibrate as C
    from btfrig.processing.calibration import master_dark_bytes, write_part
    from btfrig.rig import load_rig

    rig = load_rig(args.rig) if args.rig else load_rig()
    light = rig.min_light_angle_deg if args.light_deg is None else args.light_deg
    if args.part == "geometry":
        cal = C.geometry_from_frames(_frames(args.frames, "charuco"), _frames(args.frames, "home")[0], rig)
        payload = cal.to_dict()
        figures = {"rms_px": payload["rms_px"], "views": payload["views"], "coverage": payload["coverage"]}
    elif args.part == "flat":
        payload = C.flat_from_frames(_frames(args.frames, "white"), rig, light_alpha_deg=light, albedo=args.white_albedo)
        figures = {"rms_residual": payload["flat"]["rms_residual"], "light_intensity": payload["light_intensity"]}
    elif args.part == "colour":
        flat_file = args.out / "flat.json"
        if not flat_file.exists():
            raise BtfrigError(f"{flat_file}: missing; the colour matrix is measured relative to the white card: "
                              f"run `btfrig calibrate flat --out {args.out}` first")
        payload = C.colour_from_frames(_frames(args.frames, "colorchecker")[0], json.loads(flat_file.read_text()))
        figures = {"delta_e2000_mean": payload["delta_e2000_mean"], "delta_e2000_max": payload["delta_e2000_max"]}
    else:
        dark = C.dark_from_frames(_frames(args.frames, "dark"))
        payload = master_dark_bytes(dark)
        figures = {"frames": dark.frames, "hot_pixels": int(dark.hot.sum()), "exposure_s": dark.exposure_s}
    path = write_part(args.out, args.part, payload)
    if args.json:
        print(json.dumps({"part": args.part, "file": str(path), **figures}))
    else:
        print(f"{args.part}: wrote {path}: " + ", ".join(f"{k} {v}" for k, v in figures.items()))
    return 0
