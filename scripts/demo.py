"""The main job, end to end on the simulator.

1. `btfrig plan` plans a BTF sampling (default filipA x filipA, 121 captures) on the
   default rig.
2. `btfrig session run --device sim --firmware build/firmware.elf` captures it: the
   session runner starts the real firmware in simavr with the synthetic camera, pushes
   and checks the rig settings, homes, takes darks, and for every capture moves, checks
   the step counts, shoots and stores the checked frame in the dataset (journal,
   manifest, raw/, darks/; docs/sessions.md).
3. Every stored RAW is decoded with rawpy into a contact sheet.
4. Processing (docs/processing.md): `btfrig calibrate geometry|flat|colour --device sim`
   makes a calibration in short sessions on the simulated rig, its prompts answered by
   the scripted technician below (a scene command puts each target in front of the
   camera, then Enter), `btfrig process` turns the dataset into textures.zarr, `btfrig
   export` writes the UBO2003 zip and the .btf.npz into exports/, and
   scripts/processing_accuracy.py compares the textures with the synthetic ground truth.
   A summary JSON is written next to the dataset.

Every stage uses the public commands and modules; nothing here is special to the demo
except this sequencing of them.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import rawpy
import yaml

from btfrig.atomic_file import write_atomic

REPO = Path(__file__).resolve().parents[1]


def btfrig(*args: str) -> list[str]:
    return [sys.executable, "-m", "btfrig.cli", *args]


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


# The technician's answers at each calibration's prompts: on the simulator, a scene
# command places the target (docs/simulator.md), and an empty line confirms.
TECHNICIAN = {
    "geometry": ["scene charuco holder", "", "scene sample", ""],
    "flat": ["scene white holder", ""],
    "colour": ["scene colorchecker holder", ""],
}


def process(dataset: Path, out: Path) -> dict:
    """Calibrate on the simulator, process the dataset, export it, report its accuracy."""
    calibration, exports = out / "calibration", out / "exports"
    for folder in (calibration, exports, out / "calibration-frames"):
        if folder.exists():
            shutil.rmtree(folder)
    for part, answers in TECHNICIAN.items():  # flat before colour: the matrix is relative to the card
        subprocess.run(btfrig("calibrate", part, "--device", "sim", "--out", str(calibration)),
                       input="\n".join(answers) + "\n", text=True, check=True)
    subprocess.run(btfrig("process", str(dataset), "--calibration", str(calibration)), check=True)
    exports.mkdir(parents=True)
    ubo = exports / "btf-ubo2003.zip"
    npz = exports / "btf.btf.npz"
    subprocess.run(btfrig("export", str(dataset), "--format", "ubo2003", "-o", str(ubo), "--quiet"), check=True)
    subprocess.run(btfrig("export", str(dataset), "--format", "npz", "-o", str(npz), "--quiet"), check=True)
    report = out / "processing-accuracy.json"
    subprocess.run([sys.executable, str(REPO / "scripts" / "processing_accuracy.py"), str(dataset), "--json", str(report)],
                   check=True, stdout=subprocess.DEVNULL)
    accuracy = json.loads(report.read_text())
    return {"calibration": str(calibration), "textures": str(dataset / "textures.zarr"), "ubo2003": str(ubo),
            "npz": str(npz), "accuracy": str(report), "captures_processed": accuracy["captures"],
            "rms_texels_max": accuracy["rms_texels_max"], "markers_rms_texels_max": accuracy["markers_rms_texels_max"],
            "delta_e2000_mean": accuracy["delta_e2000_mean"],
            "by_theta_o": accuracy["by_theta_o"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scheme", default="filipA:filipA")
    parser.add_argument("--rig", type=Path, default=REPO / "calibration" / "rigs" / "azari2017.yaml")
    parser.add_argument("--out", type=Path, default=REPO / "build" / "demo")
    parser.add_argument("--twin", action="store_true", help="run on the Python twin instead of simavr")
    args = parser.parse_args(argv)

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    dataset = out / "dataset"
    if dataset.exists():
        shutil.rmtree(dataset)  # the demo starts afresh; a real session would be resumed instead
    plan_file = out / "plan.yaml"
    started = time.monotonic()

    summary = json.loads(subprocess.run(
        btfrig("plan", "--scheme", args.scheme, "--rig", str(args.rig), "--out", str(plan_file),
               "--plot", str(out / "plan.png"), "--json"),
        check=True, capture_output=True, text=True).stdout)
    print(f"demo: planned {summary['captures']} captures ({summary['shifted']} shifted), "
          f"motion {summary['motion_time_s']:.0f} s vs {summary['naive_motion_time_s']:.0f} s naive", file=sys.stderr)

    device = ["--device", "sim"] + ([] if args.twin else ["--firmware", str(REPO / "build" / "firmware.elf")])
    run = subprocess.run(btfrig("session", "run", "--plan", str(plan_file), *device, "--out", str(dataset)))
    if run.returncode != 0:
        raise SystemExit(f"demo: `btfrig session run` ended with code {run.returncode}; "
                         f"`btfrig session status {dataset}` says why")

    manifest = yaml.safe_load((dataset / "dataset.yaml").read_text())
    captures = manifest["captures"]
    raws = [dataset / c["frame"] for c in captures]
    contact_sheet(raws, out / "contact-sheet.png")
    journal = [json.loads(line) for line in (dataset / "journal.jsonl").read_text().splitlines()]
    processing = process(dataset, out)
    result = {
        "scheme": args.scheme,
        "rig": "python twin" if args.twin else "firmware in simavr",
        "captures_planned": summary["captures"],
        "captures_stored": manifest["captures_stored"],
        "darks_stored": sum(d["status"] == "stored" for d in manifest["darks"]),
        "shutter_events": sum(r["type"] == "shutter" for r in journal),
        "raw_files": len(raws),
        "final_counts": captures[-1]["achieved_steps"],
        "plan_motion_time_s": summary["motion_time_s"],
        "wall_time_s": round(time.monotonic() - started, 1),
        "plan": str(plan_file),
        "dataset": str(dataset),
        "contact_sheet": str(out / "contact-sheet.png"),
        "processing": processing,
    }
    write_atomic(out / "summary.json", (json.dumps(result, indent=2) + "\n").encode())
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
