"""`btfrig sim serve`: run a simulated rig (the firmware in simavr, or the Python twin).

The simulator adds this subcommand to the `btfrig` CLI through the `btfrig.commands` entry
point (see pyproject.toml), so the host package never imports the simulator.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from btfrig.errors import BtfrigError
from btfrig.rig import DEFAULT_RIG_PATH


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("sim", help="simulated rig: the firmware in simavr or the Python twin",
                              description=__doc__)
    sub = p.add_subparsers(dest="sim_command", required=True, metavar="SUBCOMMAND")
    s = sub.add_parser("serve", help="serve a simulated rig on a pty; prints `serial: PATH` first",
                       description="Serve a simulated rig on a pseudo-terminal. The first output line is "
                                   "`serial: PATH`; then one JSON line per rig event. Stop with Ctrl-C.")
    which = s.add_mutually_exclusive_group()
    which.add_argument("--firmware", type=Path, metavar="ELF",
                       help="run this firmware ELF in the simavr harness (firmware in the loop)")
    which.add_argument("--twin", action="store_true", help="run the Python twin (the default)")
    s.add_argument("--rig", type=Path, default=None, metavar="FILE", help=f"rig file (default: {DEFAULT_RIG_PATH})")
    s.add_argument("--camera", type=Path, default=None, metavar="DIR",
                   help="write a synthetic RAW (DNG) into DIR at every shutter event")
    s.add_argument("--camera-downscale", type=int, choices=(1, 2, 4, 8), default=4, metavar="N",
                   help="photosites binned per pixel side: 4 (default) gives 1504 x 1004, 8 a quick 752 x 502")
    s.add_argument("--camera-config", type=Path, default=None, metavar="JSON",
                   help="with --camera: the simulated body's settings, libgphoto2 widget name -> value, over "
                        "a D750 set up for the rig (btfrig_sim.camera_menu, docs/camera.md)")
    s.add_argument("--realtime", action="store_true", help="simavr: run at real time instead of as fast as possible")
    s.add_argument("--speed", type=float, default=1.0, help="twin: simulated seconds per wall second while idle")
    s.add_argument("--control", action="store_true",
                   help="read control commands from stdin, one per line (scene, sync, status, reset, stall, "
                        "endstop, uart; docs/simulator.md); each is answered by an `ack` event")
    s.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from btfrig_sim.serve import serve

    if not (math.isfinite(args.speed) and args.speed >= 0):  # a negative idle clock would run time backwards
        print(f"btfrig sim: error: --speed must be a finite number >= 0, got {args.speed}", file=sys.stderr)
        return 1
    try:
        config = None
        if args.camera_config is not None:
            from btfrig.config_yaml import parse_yaml, read_bytes

            path = args.camera_config
            config = parse_yaml(read_bytes(path, "camera config"), path, "camera config")
            if not isinstance(config, dict) or not all(isinstance(v, (str, int, float)) for v in config.values()):
                raise BtfrigError(f"{path}: a camera config is one mapping of widget name -> value")
        return serve(firmware=args.firmware, rig_path=args.rig, camera_dir=args.camera,
                     camera_downscale=args.camera_downscale, realtime=args.realtime, speed=args.speed,
                     camera_config=config,
                     control_in=sys.stdin if args.control else None)
    except BtfrigError as exc:
        print(f"btfrig sim: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
