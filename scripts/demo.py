"""The main job, end to end on the simulator.

1. `btfrig plan` plans a BTF sampling (default filipA x filipA, 121 captures) on the
   default rig.
2. `btfrig sim serve --firmware build/firmware.elf --camera DIR` starts the real
   firmware in simavr with the synthetic camera tethered to DIR.
3. The host's RigLink drives the plan's G-code over the pty (homing, moves, M240), as
   it would drive the real board over USB.
4. Every RAW the camera wrote is decoded with rawpy; a contact sheet and a summary
   JSON are written next to them.

Every stage uses the public commands and modules; nothing here is special to the demo
except this sequencing of them. A later session runner replaces step 3.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import rawpy

from btfrig.atomic_file import write_atomic
from btfrig.planning.plan_file import load_plan
from btfrig.link.plan_gcode import check_rig_settings, session_gcode
from btfrig.rig import load_rig
from btfrig.link.riglink import RigLink

REPO = Path(__file__).resolve().parents[1]


def btfrig(*args: str) -> list[str]:
    return [sys.executable, "-m", "btfrig.cli", *args]


def start_simulator(firmware: Path | None, rig: Path, camera_dir: Path) -> tuple[subprocess.Popen, str, list[dict]]:
    """Starts `btfrig sim serve`; returns the process, its pty path and a live event list."""
    rig_args = ["--firmware", str(firmware)] if firmware else ["--twin"]
    proc = subprocess.Popen(btfrig("sim", "serve", *rig_args, "--rig", str(rig), "--camera", str(camera_dir)),
                            stdout=subprocess.PIPE, text=True)
    first = proc.stdout.readline().strip()
    if not first.startswith("serial: "):
        proc.kill()
        raise SystemExit(f"demo: `btfrig sim serve` did not print its serial line (got {first!r})")
    events: list[dict] = []

    def drain() -> None:  # the event stream must be read, or the simulator blocks on a full pipe
        for line in proc.stdout:
            if line.strip():
                events.append(json.loads(line))

    threading.Thread(target=drain, daemon=True).start()
    return proc, first.removeprefix("serial: "), events


def wait_for_captures(events: list[dict], count: int, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while sum(ev.get("ev") == "capture" for ev in events) < count:
        if time.monotonic() > deadline:
            raise SystemExit(f"demo: the camera wrote {sum(ev.get('ev') == 'capture' for ev in events)}"
                             f" of {count} RAW files in {timeout_s:.0f} s")
        time.sleep(0.2)


def contact_sheet(raws: list[Path], out: Path, *, columns: int = 11, thumb: int = 160) -> None:
    """Decodes every RAW through rawpy (camera white balance, sRGB) into one sheet."""
    tiles = []
    for path in raws:
        with rawpy.imread(str(path)) as raw:
            rgb = raw.postprocess(use_camera_wb=True, half_size=True, no_auto_bright=True, output_bps=8)
        h, w = rgb.shape[:2]
        scale = thumb / max(h, w)
        tiles.append(cv2.resize(rgb, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA))
    th, tw = tiles[0].shape[:2]
    rows = -(-len(tiles) // columns)
    sheet = np.zeros((rows * th, columns * tw, 3), np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        sheet[r * th:r * th + tile.shape[0], c * tw:c * tw + tile.shape[1]] = tile
    ok, png = cv2.imencode(".png", cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    if not ok:
        raise SystemExit(f"demo: OpenCV could not encode the contact sheet {out}")
    write_atomic(out, png.tobytes())  # every file the software writes is atomic (docs/architecture.md)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scheme", default="filipA:filipA")
    parser.add_argument("--rig", type=Path, default=REPO / "calibration" / "rigs" / "azari2017.yaml")
    parser.add_argument("--out", type=Path, default=REPO / "build" / "demo")
    parser.add_argument("--twin", action="store_true", help="run on the Python twin instead of simavr")
    args = parser.parse_args(argv)

    out: Path = args.out
    raw_dir = out / "raw"
    raw_dir.mkdir(parents=True, exist_ok=True)
    for old in raw_dir.glob("*.dng"):
        old.unlink()
    plan_file = out / "plan.yaml"
    started = time.monotonic()

    summary = json.loads(subprocess.run(
        btfrig("plan", "--scheme", args.scheme, "--rig", str(args.rig), "--out", str(plan_file),
               "--plot", str(out / "plan.png"), "--json"),
        check=True, capture_output=True, text=True).stdout)
    print(f"demo: planned {summary['captures']} captures ({summary['shifted']} shifted), "
          f"motion {summary['motion_time_s']:.0f} s vs {summary['naive_motion_time_s']:.0f} s naive", file=sys.stderr)

    rig = load_rig(args.rig)
    plan = load_plan(plan_file)
    plan.check_rig(rig)
    firmware = None if args.twin else REPO / "build" / "firmware.elf"
    proc, port, events = start_simulator(firmware, args.rig, raw_dir)
    try:
        with RigLink(port) as link:
            for line in session_gcode(plan, rig):
                reply = link.send(line, timeout_s=120.0)
                if reply.errors:
                    raise SystemExit(f"demo: the firmware refused {line!r}: {reply.errors}")
            counts = link.counts()
            check_rig_settings(rig, link.send("M503").lines)  # the board ran with the rig file's settings
        wait_for_captures(events, len(plan.captures), timeout_s=600.0)
    finally:
        proc.terminate()
        proc.wait(timeout=30)

    last = plan.captures[-1].steps
    expected = {rig.joints[j].gcode_axis: last[j] for j in last}
    if counts != expected:
        raise SystemExit(f"demo: final step counts {counts} differ from the plan's {expected}")
    raws = sorted(raw_dir.glob("DSC_*.dng"))
    contact_sheet(raws, out / "contact-sheet.png")
    result = {
        "scheme": args.scheme,
        "rig": "python twin" if args.twin else "firmware in simavr",
        "captures_planned": len(plan.captures),
        "shutter_events": sum(ev.get("ev") == "shutter" for ev in events),
        "raw_files": len(raws),
        "final_counts": counts,
        "plan_motion_time_s": summary["motion_time_s"],
        "wall_time_s": round(time.monotonic() - started, 1),
        "plan": str(plan_file),
        "raw_dir": str(raw_dir),
        "contact_sheet": str(out / "contact-sheet.png"),
    }
    write_atomic(out / "summary.json", (json.dumps(result, indent=2) + "\n").encode())
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
