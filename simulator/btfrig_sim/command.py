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
    s.add_argument("--camera-slowdown", type=float, default=0.0, metavar="S",
                   help="add S wall seconds to every frame's render, as a slower machine would (tests that "
                        "the simulator does not bill the rig for its own work; default 0)")
    s.add_argument("--camera-config", type=Path, default=None, metavar="JSON",
                   help="with --camera: the simulated body's settings, libgphoto2 widget name -> value, over "
                        "a D750 set up for the rig (btfrig_sim.camera_menu, docs/camera.md)")
    s.add_argument("--realtime", action="store_true", help="simavr: run at real time instead of as fast as possible")
    s.add_argument("--speed", type=float, default=1.0, help="twin: simulated seconds per wall second while idle")
    s.add_argument("--control", action="store_true",
                   help="read control commands from stdin, one per line (scene, sync, status, reset, stall, "
                        "endstop, uart; docs/simulator.md); each is answered by an `ack` event")
    s.set_defaults(func=run)
    t = sub.add_parser("truth", help="write the synthetic fabric's ground-truth BTF as a dataset folder",
                       description="Render the synthetic fabric's BTF straight from its material model (no camera, "
                                   "noise or registration) at every pair of a product, into a new folder of the "
                                   "processed-dataset layout (textures.zarr) that `btfrig.render` reads.")
    t.add_argument("--scheme", default="azari22:azari22", metavar="LIGHT:VIEW",
                   help="the product (LIGHT:VIEW schemes, a product name or scheme files; default azari22:azari22)")
    t.add_argument("--size", type=int, default=256, metavar="N", help="side of the tileable tiles in texels (256)")
    t.add_argument("--texture-size", type=int, default=0, metavar="N",
                   help="also write the whole sample's textures at N x N texels (default: tiles only)")
    t.add_argument("--out", type=Path, required=True, metavar="DIR", help="the new folder")
    t.set_defaults(func=run_truth)


def run(args: argparse.Namespace) -> int:
    from btfrig_sim.serve import serve

    if not (math.isfinite(args.speed) and args.speed >= 0):  # a negative idle clock would run time backwards
        print(f"btfrig sim: error: --speed must be a finite number >= 0, got {args.speed}", file=sys.stderr)
        return 1
    if not (math.isfinite(args.camera_slowdown) and 0 <= args.camera_slowdown <= 600):
        print(f"btfrig sim: error: --camera-slowdown must be 0 to 600 seconds, got {args.camera_slowdown}",
              file=sys.stderr)
        return 1
    try:
        config = None
        if args.camera_config is not None:
            from btfrig.config_yaml import parse_yaml, read_bytes

            path = args.camera_config
            config = parse_yaml(read_bytes(path, "camera config"), path, "camera config")
            def scalars(mapping) -> bool:
                return isinstance(mapping, dict) and all(isinstance(v, (str, int, float)) for v in mapping.values())

            turns = config.get("dial_turns", {}) if isinstance(config, dict) else None
            if not (isinstance(config, dict) and scalars({k: v for k, v in config.items() if k != "dial_turns"})):
                raise BtfrigError(f"{path}: a camera config is one mapping of widget name -> value")
            if not (isinstance(turns, dict) and all(str(k).isdigit() and scalars(v) for k, v in turns.items())):
                raise BtfrigError(f"{path}: dial_turns maps a shot count to widget name -> value")
        return serve(firmware=args.firmware, rig_path=args.rig, camera_dir=args.camera,
                     camera_downscale=args.camera_downscale, realtime=args.realtime, speed=args.speed,
                     camera_slowdown_s=args.camera_slowdown,
                     camera_config=config,
                     control_in=sys.stdin if args.control else None)
    except BtfrigError as exc:
        print(f"btfrig sim: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1


def run_truth(args: argparse.Namespace) -> int:
    from btfrig.planning.schemes import product

    from btfrig_sim.truth import write_truth

    try:
        prod = product(args.scheme)
        pairs = prod.pairs()

        def progress(done: int, total: int) -> None:
            if done == total or done % 50 == 0:
                print(f"truth: {done}/{total}", file=sys.stderr, flush=True)

        out = write_truth(args.out, pairs, size=args.size, texture_size=args.texture_size, product=args.scheme,
                          progress=progress)
    except BtfrigError as exc:
        print(f"btfrig sim: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    print(f"truth: {len(pairs)} captures of {args.scheme} at {args.size}² in {out}")
    return 0
