"""`btfrig rig status|home|move|shutter|light|endstops`: the rig by hand, for the bench.

Each call connects (which resets the board, as opening a Mega's port does), does one
thing through the typed rig client (btfrig.link.rigclient), checks it (counts after a
move, the shutter counter after a shot, the light's report) and prints the result.
`--device sim` starts a simulated rig (the twin, or `--firmware ELF` in simavr) for the
call: its state does not outlive the call. Positions are degrees per joint id
(`S1=10 S4=45`), or steps with `--steps`.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from btfrig.errors import BtfrigError
from btfrig.link.rigclient import RigClient
from btfrig.planning.joint_steps import angle_to_steps, travel_steps
from btfrig.rig import Rig, load_rig
from btfrig.session.device import PortDevice, SimDevice, device_spec

ACTIONS = ("status", "home", "move", "shutter", "light", "endstops")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("rig", help="drive the rig by hand: status, home, move, shutter, light, end-stops",
                              description=__doc__)
    p.add_argument("action", choices=ACTIONS)
    p.add_argument("args", nargs="*", metavar="ARG",
                   help="move: JOINT=DEG ... (e.g. S1=10 S4=45); light: on|off")
    p.add_argument("--device", required=True, metavar="PORT|sim", help="the board's serial port, or `sim` (the twin)")
    p.add_argument("--firmware", metavar="ELF", help="with --device sim: run this firmware ELF in simavr")
    p.add_argument("--rig", metavar="FILE", help="rig file (default: calibration/rigs/azari2017.yaml)")
    p.add_argument("--steps", action="store_true", help="move: the values are integer steps, not degrees")
    p.add_argument("--settle-ms", type=int, metavar="MS", help="shutter: settle time before the shot (default: the rig file's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def parse_targets(rig: Rig, words: list[str], *, steps: bool) -> dict[str, int]:
    """`S1=10 S4=45.5` -> {"S1": steps, "S4": steps}; a one-line error for a bad word."""
    if not words:
        raise BtfrigError("move: give at least one JOINT=VALUE, e.g. S1=10 S4=45")
    out = {}
    for word in words:
        joint_id, sep, text = word.partition("=")
        if not sep or joint_id not in rig.joints:
            raise BtfrigError(f"move: {word!r} is not JOINT=VALUE with JOINT one of {', '.join(rig.joints)}")
        try:
            value = int(text) if steps else float(text)
        except ValueError:
            raise BtfrigError(f"move: {word!r}: {text!r} is not {'an integer' if steps else 'a number'}") from None
        joint = rig.joints[joint_id]
        target = value if steps else angle_to_steps(joint, value)
        lo, hi = travel_steps(joint)
        if not lo <= target <= hi:
            raise BtfrigError(f"move: {word!r} is outside {joint_id}'s travel ({lo}..{hi} steps)")
        out[joint_id] = target
    return out


def act(client: RigClient, args: argparse.Namespace) -> dict:
    rig = client.rig
    if args.action == "status":
        return {"firmware": next((ln for ln in client.link.boot_lines if "firmware" in ln), None),
                "counts": client.counts(), "shutters": client.shutter_count(), "endstops": client.endstops()}
    if args.action == "home":
        return {"counts": client.home()}
    if args.action == "move":
        return {"counts": client.move_to_steps(parse_targets(rig, args.args, steps=args.steps))}
    if args.action == "shutter":
        settle = round(rig.timing.settle_s * 1000) if args.settle_ms is None else args.settle_ms
        return {"shutters": client.shoot(settle)}
    if args.action == "light":
        client.light(args.args == ["on"])
        return {"light": args.args[0]}
    return {"endstops": client.endstops()}


def run(args: argparse.Namespace) -> int:
    try:
        rig = load_rig(args.rig)
        if args.action != "move" and args.action != "light" and args.args:
            raise BtfrigError(f"{args.action} takes no arguments (got {' '.join(args.args)})")
        # Bad input is refused before connecting (which resets the board).
        if args.action == "move":
            parse_targets(rig, args.args, steps=args.steps)
        if args.action == "light" and args.args not in (["on"], ["off"]):
            raise BtfrigError(f"light: say on or off (got {' '.join(args.args) or 'nothing'})")
        with tempfile.TemporaryDirectory(prefix="btfrig-rig-") as tmp:
            spec = device_spec(args.device, firmware=args.firmware, frames=tmp)
            device = (SimDevice(spec, rig_file=rig.path, frames_dir=Path(tmp), camera=False)
                      if spec["kind"] == "sim" else PortDevice(spec))
            try:
                with device.connect() as link:
                    result = act(RigClient(link, rig), args)
            finally:
                device.close()
    except BtfrigError as exc:
        print(f"btfrig rig {args.action}: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            text = " ".join(f"{k}={v}" for k, v in value.items()) if isinstance(value, dict) else value
            print(f"{key}: {text}")
    return 0

